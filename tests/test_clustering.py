"""The automatic part count (Fig. 4): the knee score of the error curve."""

import numpy as np

from modalparts.segmentation.clustering import choose_count


def _curve(falls):
    """Counts 1..n and an error curve whose log falls by `falls` from count to count."""
    y = -np.cumsum(np.r_[0.0, falls])
    return np.arange(1, len(y) + 1), np.exp(y)


def test_a_single_steep_step_is_the_knee():
    counts, e = _curve([0.1, 0.1, 2.0, 0.1, 0.1, 0.1, 0.1])
    assert choose_count(counts, e)[0] == 4


def test_a_fall_over_two_counts_is_chosen_at_its_end():
    # falls into 4 and 5: 1.6 then 0.8, then flat. The second difference peaks at 4
    # (1.6 - 0.8 > 0.8 - 0.15); the fall ends at 5
    counts, e = _curve([0.1, 0.1, 1.6, 0.8, 0.15, 0.1, 0.1])
    y = np.log(e)
    second = y[:-2] - 2 * y[1:-1] + y[2:]
    assert counts[1:-1][np.argmax(second)] == 4
    n, score = choose_count(counts, e)
    assert n == 5
    assert np.isnan(score[0]) and np.isnan(score[-1])


def test_a_near_tie_goes_to_the_simpler_decomposition():
    # knees at 3 and at 8, the one at 8 sharper by 0.05: log(8/3) * 0.1 = 0.098 decides
    counts, e = _curve([0.1, 1.0, 0.1, 0.1, 0.1, 0.1, 1.05, 0.1, 0.1])
    assert choose_count(counts, e)[0] == 3
    assert choose_count(counts, e, occam=0.0)[0] == 8


def test_the_count_after_a_single_steep_step_gets_no_share_of_it():
    # a steep fall into 4, nothing into 5, the error rising after: the knee is 4
    counts, e = _curve([0.1, 0.1, 1.0, 0.0, -0.5, 0.1, 0.1])
    assert choose_count(counts, e)[0] == 4


def test_a_curve_without_a_knee_keeps_the_first_count():
    # an even fall (a sphere's): every score is the occam charge below zero-ish, no knee
    counts, e = _curve([0.05] * 12)
    assert choose_count(counts, e)[0] == 1
    counts, e = _curve([0.05, 0.05, 0.2, 0.05, 0.05])  # a knee of 0.15 - 0.1 log 4 < 0.1
    assert choose_count(counts, e)[0] == 1
    assert choose_count(counts, e, min_knee=-np.inf)[0] == 4
    # counts that start at 3 (three pieces): the first count, one part each
    assert choose_count(counts + 2, e)[0] == 3
