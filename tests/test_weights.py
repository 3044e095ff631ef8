import numpy as np
import pytest
from scipy.optimize import minimize

from modalparts.rigging.weights import simplex_least_squares, smooth_weights


def _objective(Q, q, w):
    return w @ Q @ w - 2 * q @ w


@pytest.mark.parametrize("g", [2, 3, 4, 5])
def test_simplex_least_squares_is_the_exact_minimizer(g):
    rng = np.random.default_rng(g)
    M = 40
    B = rng.normal(size=(M, 7, g))
    Q = np.einsum("mki,mkj->mij", B, B)
    q = rng.normal(size=(M, g)) * 3
    w = simplex_least_squares(Q, q)
    assert (w >= 0).all() and np.allclose(w.sum(axis=1), 1, atol=1e-12)
    cons = ({"type": "eq", "fun": lambda x: x.sum() - 1},)
    for m in range(M):
        ref = minimize(lambda x, m=m: _objective(Q[m], q[m], x), np.full(g, 1 / g), bounds=[(0, 1)] * g,
                       constraints=cons, method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
        assert _objective(Q[m], q[m], w[m]) <= ref.fun + 1e-8 * max(1, abs(ref.fun))


def test_simplex_least_squares_known_cases():
    # target inside the simplex is reproduced; outside, the nearest vertex / edge point
    Q = np.broadcast_to(np.eye(3), (3, 3, 3)).copy()
    q = np.array([[0.2, 0.3, 0.5], [2.0, -1.0, 0.0], [1.0, 1.0, -3.0]])
    w = simplex_least_squares(Q, q)
    np.testing.assert_allclose(w[0], [0.2, 0.3, 0.5], atol=1e-12)
    np.testing.assert_allclose(w[1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(w[2], [0.5, 0.5, 0], atol=1e-12)


def test_smoothing_keeps_partition_of_unity():
    import scipy.sparse as sp

    n = 50
    A = sp.diags([np.ones(n - 1), np.ones(n - 1)], [-1, 1], shape=(n, n)).tocsr()
    w = np.zeros((n, 2))
    w[: n // 2, 0] = 1
    w[n // 2 :, 1] = 1
    s = smooth_weights(w, A, steps=3)
    assert np.allclose(s.sum(axis=1), 1) and (s >= 0).all()
    assert s[0, 0] == 1.0 and 0.2 < s[n // 2, 0] < 0.5  # the ends stay, the step is blurred


def test_association_weights_on_a_chain(chain4):
    p, f, lab, dec = chain4
    w = dec.skin_weights
    assert w.shape == (len(p), 4) and w.dtype == np.float32
    assert (w >= 0).all() and np.allclose(w.sum(axis=1), 1, atol=1e-6)
    assert (w.argmax(axis=1) == dec.labels).mean() > 0.97
    # away from the joints a point follows its own part alone; at the joints parts share it
    mx = w.max(axis=1)
    assert np.median(mx) > 0.99
    assert (mx < 0.8).sum() > 0.02 * len(p)
    shared = np.flatnonzero(mx < 0.8)
    # shared points lie between two parts that are neighbours along the chain
    top2 = np.argsort(w[shared], axis=1)[:, -2:]
    truth_of_part = np.array([np.bincount(lab[dec.labels == j]).argmax() for j in range(4)])
    gap = np.abs(truth_of_part[top2[:, 0]] - truth_of_part[top2[:, 1]])
    assert (gap == 1).mean() > 0.95


def test_neck_blend_spreads_each_joint_by_its_neck_width():
    """On a tube of three regions whose neck radii are 20 and 5 edge lengths, each joint's blend
    zone is as wide as its own neck: the child subtree's weight rises from 10% to 90% over the
    neck's diameter along the tube."""
    import scipy.sparse as sp

    from modalparts.rigging.weights import neck_blend

    L, R = 600, 8  # rings along the tube, points per ring
    idx = np.arange(L * R).reshape(L, R)
    a = np.concatenate([idx[:-1].ravel(), idx.ravel()])
    b = np.concatenate([idx[1:].ravel(), np.roll(idx, -1, axis=1).ravel()])
    A = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(L * R, L * R))
    A = (A + A.T).tocsr()
    ring = idx.ravel() // R
    labels = np.repeat([0, 1, 2], 200)[ring]
    widths = np.where(ring < 300, 20.0, 5.0)
    out = neck_blend(np.eye(3)[labels], labels, np.array([-1, 0, 1]), A, widths, 1.0)
    assert (out >= 0).all() and np.allclose(out.sum(axis=1), 1)
    assert np.allclose(out[ring < 100, 0], 1, atol=1e-3) and np.allclose(out[ring >= 450, 2], 1, atol=1e-6)
    assert (out[ring < 300, 2] < 1e-6).all()  # the thin joint's zone stays at its own joint
    prof = np.array([out[ring == i].mean(axis=0) for i in range(L)])
    for j, neck in [(1, 20.0), (2, 5.0)]:
        d = np.diff(prof[:, j:].sum(axis=1))  # the child subtree's weight rises across its joint
        x = np.arange(L - 1) + 0.5
        m = (d * x).sum() / d.sum()
        assert abs(m - 200 * j + 0.5) < 1
        rise = np.cumsum(d) / d.sum()
        zone = np.interp(0.9, rise, x) - np.interp(0.1, rise, x)
        assert zone == pytest.approx(2 * neck, rel=0.1)


def _tube(L, R=8):
    """A tube of `L` rings of `R` points as a graph, and each point's ring."""
    import scipy.sparse as sp

    idx = np.arange(L * R).reshape(L, R)
    a = np.concatenate([idx[:-1].ravel(), idx.ravel()])
    b = np.concatenate([idx[1:].ravel(), np.roll(idx, -1, axis=1).ravel()])
    A = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(L * R, L * R))
    return (A + A.T).tocsr(), idx.ravel() // R


@pytest.mark.parametrize("limb_root", [False, True])
def test_neck_blend_does_not_blend_siblings_that_touch(limb_root):
    """Two legs touching each other (a crotch) beside the body they hang from: each leg's points
    keep no weight of the other leg, while both blend with the body across their joints. With the
    body split into its own joint and a limb root (one part, two joints: Skeleton.parts), a leg
    under the limb root is still the other leg's sibling, and blends with both body joints."""
    from modalparts.rigging.weights import neck_blend

    A, ring = _tube(300)
    labels = np.repeat([1, 2, 0], 100)[ring]  # leg, leg, body: the legs touch at ring 100
    parents, parts = np.array([-1, 0, 0]), None
    if limb_root:  # joint 3: the body's limb root towards leg 1, holding the body's rings 200-219
        labels[(ring >= 200) & (ring < 220)] = 3
        parents, parts = np.array([-1, 3, 0, 0]), np.array([0, 1, 2, 0])
    J = len(parents)
    out = neck_blend(np.eye(J)[labels], labels, parents, A, np.full(len(labels), 10.0), 1.0, parts=parts)
    assert (out >= 0).all() and np.allclose(out.sum(axis=1), 1)
    assert (out[labels == 1, 2] == 0).all() and (out[labels == 2, 1] == 0).all()
    # leg 2 blends into the body; with the limb root, into that joint of the body (a sibling joint, not a sibling part)
    assert out[(ring >= 195) & (ring < 200), 3 if limb_root else 0].max() > 0.2
    if limb_root:  # the limb root and the body's own joint blend too: they are one part
        assert out[(ring >= 220) & (ring < 225), 3].max() > 0.2


def test_heat_diffuse_is_the_heat_kernel_of_the_walk():
    """The Chebyshev series equals exp(-t (I - P)) column by column, each column at its own time."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import expm_multiply

    from modalparts.rigging.weights import heat_diffuse

    n = 300
    A = sp.random(n, n, density=0.03, random_state=1)
    A = ((A + A.T) > 0).astype(np.float64)
    deg = np.maximum(np.asarray(A.sum(axis=1)).ravel(), 1)
    L = sp.eye(n) - sp.diags(1 / deg) @ A
    V = np.random.default_rng(1).random((n, 3))
    t = np.array([0.0, 4.0, 250.0])
    ref = np.stack([expm_multiply(-tj * L, V[:, j]) for j, tj in enumerate(t)], axis=1)
    out = heat_diffuse(V, A, t)
    assert np.abs(out - ref).max() < 1e-5
    assert np.array_equal(out[:, 0], V[:, 0])  # time 0 leaves a column as it is


def test_skin_of_a_subsample_does_not_reach_across_a_gap():
    """Two sheets 0.1 apart, each its own part along the graph (a paw folded against a chest): an input
    vertex of the lower sheet whose nearest analysis points are all on the upper one keeps its own
    point's weights, though that point weights the upper part a little."""
    import scipy.sparse as sp

    from modalparts.pipeline import _skin

    g = np.stack(np.meshgrid(np.arange(5.0), np.arange(5.0), indexing="ij"), -1).reshape(-1, 2)
    low, up = np.column_stack([g, np.zeros(25)]), np.column_stack([g, np.full(25, 0.1)])
    points = np.vstack([low, up])
    e = np.array([(i, j) for i in range(25) for j in range(i + 1, 25) if np.abs(g[i] - g[j]).sum() == 1])
    e = np.vstack([e, e + 25])  # no edge between the sheets
    graph = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(50, 50)).tocsr()
    graph = graph + graph.T
    weights = np.zeros((50, 2))
    weights[:25] = (0.9, 0.1)
    weights[25:] = (0.0, 1.0)
    # a vertex just below the upper sheet's point 12, whose own (geodesic) cell is the lower point 12
    vertex = np.array([[2.0, 2.0, 0.09]])
    skin = _skin(weights, points, np.array([12]), vertex, True, graph)
    np.testing.assert_allclose(skin, [[0.9, 0.1]], atol=1e-6)
