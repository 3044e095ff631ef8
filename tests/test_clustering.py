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


def _tube(length=2.0, radius=0.25, step=0.02, around=24):
    """Points on a cylinder's side along z and their ring-and-axis graph with edge lengths."""
    import scipy.sparse as sp

    z = np.arange(0.0, length + 1e-9, step)
    a = np.linspace(0.0, 2 * np.pi, around, endpoint=False)
    p = np.stack(np.broadcast_arrays(radius * np.cos(a)[None], radius * np.sin(a)[None], z[:, None]), -1)
    idx = np.arange(p.shape[0] * around).reshape(p.shape[0], around)
    pairs = np.concatenate([np.column_stack([idx.ravel(), np.roll(idx, -1, axis=1).ravel()]),
                            np.column_stack([idx[:-1].ravel(), idx[1:].ravel()])])
    p = p.reshape(-1, 3)
    d = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
    g = sp.coo_matrix((d, (pairs[:, 0], pairs[:, 1])), shape=(len(p), len(p)))
    return p, (g + g.T).tocsr()


def test_a_sliver_at_a_neck_goes_and_a_short_tip_stays():
    """A ring two rows wide between two parts has no inside and joins a neighbour; a tip
    about its own radius long stays; the same at a thousand times the size."""
    from modalparts.segmentation.clustering import merge_slivers

    p, g = _tube()
    z = p[:, 2]
    labels = np.select([z < 1.0, z < 1.03, z < 1.75], [0, 1, 2], 3)  # 1: the sliver; 3: a tip 0.25 long
    thickness = np.full(len(p), 0.25)
    for scale in (1.0, 1000.0):
        out = merge_slivers(labels, g * scale, thickness * scale)
        assert out.max() + 1 == 3
        assert len(np.unique(out[labels == 1])) == 1 and out[labels == 1][0] in (out[labels == 0][0],
                                                                                 out[labels == 2][0])
        assert len({out[labels == 0][0], out[labels == 2][0], out[labels == 3][0]}) == 3


def test_best_points_are_each_parts_least_error_point():
    # per part present (in id order) the point of least error: of equal errors the first,
    # NaN after every number (a part of NaN only: its first point), label -1 ignored
    from modalparts.segmentation.clustering import best_points

    labels = np.array([2, 0, 2, 0, 3, -1, 0, 3, 5, 2, 5])
    errors = np.array([1.0, 3.0, 0.5, 1.0, np.nan, -9.0, 1.0, np.nan, np.inf, 0.5, np.inf])
    assert best_points(labels, errors).tolist() == [3, 2, 4, 8]
    rng = np.random.default_rng(0)
    for _ in range(200):  # against the definition: a sort by (part, error, index)
        lab = rng.integers(-1, 6, 40)
        err = rng.integers(0, 3, 40).astype(float)
        err[rng.random(40) < 0.2] = np.nan
        order = np.lexsort((np.arange(40), err, lab))
        first = np.r_[True, lab[order][1:] != lab[order][:-1]] & (lab[order] >= 0)
        assert best_points(lab, err).tolist() == order[first].tolist()
    assert best_points(np.full(3, -1), np.zeros(3)).tolist() == []
