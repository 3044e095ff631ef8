import numpy as np
import pytest

from modalparts import InputError, neighborhood

from shapes import capsule_chain


def test_ring_weights_follow_eq1():
    p, f, _ = capsule_chain(2)
    W = neighborhood(p, f)
    assert abs(W - W.T).max() == 0
    deg = np.diff(W.indptr)
    i, j = W.nonzero()
    assert np.allclose(W[i, j].A1, 1.0 / (deg[i] + deg[j]))
    assert W.diagonal().max() == 0


@pytest.mark.parametrize("kind", ["radius", "knn"])
def test_point_graphs_are_symmetric_and_cover_every_point(kind):
    p = np.random.default_rng(0).random((300, 3))
    W = neighborhood(p, kind=kind, k=6)
    assert abs(W - W.T).max() == 0
    assert np.diff(W.indptr).min() >= 4


def test_bad_parameters():
    p = np.random.default_rng(0).random((30, 3))
    with pytest.raises(InputError, match="unknown neighborhood kind"):
        neighborhood(p, kind="geodesic")
    with pytest.raises(InputError, match="needs a mesh"):
        neighborhood(p, kind="ring")
    with pytest.raises(InputError, match="radius"):
        neighborhood(p, kind="radius", radius=-1.0)
    with pytest.raises(InputError, match="`k`"):
        neighborhood(p, kind="knn", k=1)
    with pytest.raises(InputError, match="stiffness"):
        neighborhood(p, kind="knn", stiffness=np.ones(3))
