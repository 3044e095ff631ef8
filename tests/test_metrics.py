import numpy as np
import pytest

from modalparts.metrics import rand_distance


def test_hand_made_cases():
    assert rand_distance([0, 0, 1, 1], [5, 5, 7, 7]) == 0.0
    # together in a: pairs 01, 23; in b: 01, 02, 12 -> they disagree on 02, 12, 23: 3 of 6
    a, b = [0, 0, 1, 1], [0, 0, 0, 1]
    assert rand_distance(a, b) == pytest.approx(0.5)
    assert rand_distance(np.zeros(10), np.arange(10)) == 1.0


def test_relabelling_invariance():
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, 5, 300), rng.integers(0, 4, 300)
    perm = rng.permutation(5)
    assert rand_distance(a, b) == pytest.approx(rand_distance(perm[a], b))
    assert rand_distance(a, b) == pytest.approx(rand_distance(b, a))
