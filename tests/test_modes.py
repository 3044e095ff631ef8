import numpy as np
import pytest

from modalparts import InputError, arap_hessian, compute_modes, neighborhood
from modalparts.analysis.modes import available_backends, lowest_first, rigid_motions

from shapes import capsule_chain


@pytest.fixture(scope="module")
def chain():
    p, f, _ = capsule_chain(3)
    H = arap_hessian(p, neighborhood(p, f))
    return p, H


@pytest.mark.parametrize("backend", available_backends())
def test_residuals_orthogonality_and_order(chain, backend):
    p, H = chain
    m = compute_modes(H, 40, points=p, backend=backend)
    assert m.backend == backend
    assert (np.diff(m.values) >= 0).all() and m.values[0] > 0
    assert (m.residuals <= 1e-8 * m.norm).all()
    assert np.allclose(m.vectors.T @ m.vectors, np.eye(40), atol=1e-8)
    Z = rigid_motions(p, np.zeros(len(p), int))
    assert np.abs(Z.T @ m.vectors).max() < 1e-8


@pytest.mark.parametrize("backend", available_backends())
def test_the_lowest_first_then_the_rest_are_the_modes_of_one_solve(chain, backend):
    """Two solves, the second deflating the first's vectors (the pipeline clusters on the
    first while the second runs): the same eigenpairs as one solve, the first's columns kept."""
    import scipy.linalg as sla

    p, H = chain
    whole = compute_modes(H, 40, points=p, backend=backend)
    low, rest = lowest_first(H, 40, 10, points=p, backend=backend)
    assert rest is not None and low.n_modes == 12
    full = rest()
    assert full.n_modes == 40 and np.array_equal(full.vectors[:, :12], low.vectors)
    np.testing.assert_allclose(full.values, whole.values, rtol=1e-8)
    assert (full.residuals <= 1e-8 * full.norm).all()
    assert np.allclose(full.vectors.T @ full.vectors, np.eye(40), atol=1e-8)
    assert np.degrees(sla.subspace_angles(full.vectors, whole.vectors)).max() < 1e-3
    # one solve where a second would not pay or could not be trusted
    assert lowest_first(H, 40, None, points=p)[1] is None and lowest_first(H, 40, 39, points=p)[1] is None
    q, f, _ = capsule_chain(1, per_length=14, n_around=10)  # solved densely
    assert lowest_first(arap_hessian(q, neighborhood(q, f)), 20, 5, points=q)[1] is None
    q, f, _ = capsule_chain(1, per_length=60, bend=0.0)  # sparse, but round: its pairs are searched among all
    low, rest = lowest_first(arap_hessian(q, neighborhood(q, f)), 20, 5, points=q)
    assert rest is None and low.backend != "dense" and low.n_modes == 20


def test_backends_and_dense_agree(chain):
    p, H = chain
    vals = [compute_modes(H, 20, points=p, backend=b).values for b in available_backends()]
    for v in vals[1:]:
        assert np.allclose(v, vals[0], rtol=1e-8)
    # a small shape goes through the dense path: same lowest values as the sparse one. The
    # round capsule's modes pair up, and single-vector Lanczos returned 11, 12, 16 or 18 of them
    # a partner short, the next mode in its place (modes._missed_partners): for every count
    # the sparse values must be the dense ones
    q, f, _ = capsule_chain(1, per_length=14, n_around=10)
    Hq = arap_hessian(q, neighborhood(q, f))
    import modalparts.analysis.modes as mm

    for n in (11, 12, 16, 18):
        dense = compute_modes(Hq, n, points=q)
        assert dense.backend == "dense"
        old = mm.DENSE_LIMIT
        mm.DENSE_LIMIT = 0
        try:
            sparse = compute_modes(Hq, n, points=q)
        finally:
            mm.DENSE_LIMIT = old
        np.testing.assert_allclose(sparse.values, dense.values, rtol=1e-8)


def test_lanczos_partners_missed_where_no_pair_looks_degenerate():
    """A short wide capsule on the sparse path, as it comes: Lanczos found one mode of
    its second pair and the next mode, so no pair looked degenerate; the lowest three
    modes hold that whole pair."""
    import scipy.linalg as sla

    q, f, _ = capsule_chain(1, per_length=6, n_around=40, bend=0.0)
    H = arap_hessian(q, neighborhood(q, f))
    assert H.shape[0] > 1800  # not the dense path
    Q = sla.null_space(rigid_motions(q, np.zeros(len(q), int)).T)
    exact = np.linalg.eigvalsh(Q.T @ (H @ Q))[:3]
    m = compute_modes(H, 3, points=q)
    assert m.backend != "dense"
    np.testing.assert_allclose(m.values, exact, rtol=1e-8)


def test_which_shapes_can_have_degenerate_eigenspaces():
    from modalparts.analysis.modes import may_be_degenerate

    round_, _, _ = capsule_chain(1, bend=0.0)
    bent, _, _ = capsule_chain(3)
    one = np.zeros(len(round_), int)
    assert may_be_degenerate(round_, one, 1)
    assert not may_be_degenerate(bent, np.zeros(len(bent), int), 1)
    assert may_be_degenerate(bent, np.zeros(len(bent), int), 2)  # identical pieces share their eigenvalues


def test_deterministic(chain):
    p, H = chain
    a = compute_modes(H, 30, points=p, rng=7)
    b = compute_modes(H, 30, points=p, rng=7)
    assert np.array_equal(a.values, b.values) and np.array_equal(a.vectors, b.vectors)


def test_several_components_remove_every_rigid_motion():
    p1, f1, _ = capsule_chain(2)
    p2, f2, _ = capsule_chain(2)
    p = np.vstack([p1, p2 + [0.0, 5.0, 0.0]])
    f = np.vstack([f1, f2 + len(p1)])
    H = arap_hessian(p, neighborhood(p, f))
    m = compute_modes(H, 30, points=p)
    assert m.n_components == 2 and m.nullity == 12
    comp = np.repeat([0, 1], [len(p1), len(p2)])
    Z = rigid_motions(p, comp)
    assert np.abs(Z.T @ m.vectors).max() < 1e-8
    assert m.values[0] > 1e-6 * m.values[-1]
    assert (m.residuals <= 1e-8 * m.norm).all()


@pytest.mark.parametrize("scale", [1e-9, 1.0, 1e9])
def test_rigid_motions_at_any_scale(chain, scale):
    """The energy does not see the scale, nor must the rigid null space: at 1e9 the
    translations fell under the rank cut beside the rotations, and three rigid
    motions were returned as the lowest modes."""
    p, H = chain
    Z = rigid_motions(p * scale, np.zeros(len(p), int))
    assert Z.shape[1] == 6
    np.testing.assert_allclose(Z.T @ Z, np.eye(6), atol=1e-10)
    m = compute_modes(H, 10, points=p * scale)
    assert m.nullity == 6 and m.values[0] > 1e-3 * m.values[-1]
    np.testing.assert_allclose(m.values, compute_modes(H, 10, points=p).values, rtol=1e-8)


def test_bad_parameters(chain):
    p, H = chain
    with pytest.raises(InputError, match="n_modes"):
        compute_modes(H, 0, points=p)
    with pytest.raises(InputError, match="backend"):
        compute_modes(H, 10, points=p, backend="magma")


def test_the_cut_never_splits_a_degenerate_eigenspace():
    """A round capsule's modes pair up with equal eigenvalues, and within a pair the
    solver's basis is arbitrary. Cut inside a pair, the modes' span would depend on
    how the capsule is turned; the pair is dropped whole, and the span of what is
    kept turns with the capsule."""
    from modalparts.analysis.articulation import eigen_groups
    from modalparts.analysis.modes import whole_eigenspaces

    assert whole_eigenspaces(np.array([1.0, 2.0, 2.0, 3.0]), 2) == 1
    assert whole_eigenspaces(np.array([1.0, 2.0, 2.0, 3.0]), 3) == 3
    assert whole_eigenspaces(np.array([2.0, 2.0, 2.0]), 2) == 2  # nothing would be left
    assert whole_eigenspaces(np.array([1.0, 2.0]), 2) == 2  # nothing after the cut to compare with

    p, f, _ = capsule_chain(1, bend=0.0)
    W = neighborhood(p, f)
    full = compute_modes(arap_hessian(p, W), 12, points=p)
    g = eigen_groups(full.values)
    n = int(np.flatnonzero((g[1:] == g[:-1]) & (g[:-1] > 0))[0]) + 1  # a cut after n modes splits a pair
    t = np.deg2rad(40.0)
    R = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(t), -np.sin(t)], [0.0, np.sin(t), np.cos(t)]])
    R = R @ np.array([[np.cos(t), 0.0, np.sin(t)], [0.0, 1.0, 0.0], [-np.sin(t), 0.0, np.cos(t)]])
    q = p @ R.T
    a = compute_modes(arap_hessian(p, W), n, points=p)
    b = compute_modes(arap_hessian(q, neighborhood(q, f)), n, points=q)
    assert a.n_modes == b.n_modes == n - 1
    Va = np.einsum("ij,njk->nik", R, a.vectors.reshape(len(p), 3, -1)).reshape(3 * len(p), -1)
    # same span: the turned modes of the capsule lie in the span of the turned capsule's modes
    residual = Va - b.vectors @ (b.vectors.T @ Va)
    assert np.linalg.norm(residual, axis=0).max() < 1e-5


def test_most_of_the_modes_asked_for():
    """ARPACK needs a Krylov space of 2 k + 1 vectors inside the non-rigid ones; asked for
    nearly all modes of a shape just past the dense limit, it stopped with "no shifts could
    be applied" (a traceback through the CLI). Such a shape is solved densely."""
    p, f, _ = capsule_chain(1, per_length=30, n_around=16, bend=0.0)
    H = arap_hessian(p, neighborhood(p, f))
    assert H.shape[0] > 1800
    m = compute_modes(H, 5000, points=p)
    assert m.backend == "dense" and m.n_modes >= H.shape[0] - 12
    assert (np.diff(m.values) >= 0).all() and (m.residuals <= 1e-8 * m.norm).all()


def test_subsampled_modes_lie_in_the_span_of_the_full_resolution_ones():
    """What the stages need of the fast path (a subsample, docs/DESIGN.md): the
    fields, not the eigenvalues, whose scale follows the sampling density. The 10
    lowest modes of a subsample of a quarter of the vertices lie within the span of
    the 20 lowest full-resolution modes (averaged over each analysis point's
    vertices); measured 0.987-0.997 for a fifth to three quarters of them."""
    from modalparts import Shape
    from modalparts.shape import prepare

    p, f, _ = capsule_chain(3)
    full = compute_modes(arap_hessian(p, neighborhood(p, f)), 20, points=p)
    prep = prepare(Shape(p, f), max_points=len(p) // 4)
    q, vm = prep.points, prep.vertex_map
    assert prep.subsampled and len(q) < len(p) // 3
    sub = compute_modes(arap_hessian(q, neighborhood(q, prep.faces)), 10, points=q)
    count = np.bincount(vm, minlength=len(q))
    F = full.vectors.reshape(len(p), 3, -1)
    cells = np.stack([np.stack([np.bincount(vm, weights=F[:, c, k], minlength=len(q)) / count for c in range(3)], 1)
                      for k in range(F.shape[2])], axis=-1).reshape(3 * len(q), -1)
    basis, _ = np.linalg.qr(cells)
    cosines = np.linalg.svd(basis.T @ sub.vectors, compute_uv=False)
    assert cosines.min() >= 0.98


@pytest.mark.parametrize("backend", available_backends())
def test_a_process_first_solve_is_its_later_ones(backend):
    """The first factorization in a fresh process rounds as every later one does: CHOLMOD's BLAS,
    loaded at its first import, used to escape the one-thread limit then (on a tube with a degenerate
    pair of bending modes the first run's basis of that pair differed from the second's by 0.34)."""
    import subprocess
    import sys
    from pathlib import Path

    code = (
        "import sys, numpy as np; sys.path.insert(0, sys.argv[1]); from shapes import capsule_chain\n"
        "from modalparts import arap_hessian, compute_modes, neighborhood\n"
        "p, f, _ = capsule_chain(2, bend=0.0, neck=1.0); W = neighborhood(p, f)\n"
        "H = arap_hessian(p, W)\n"
        "a, b = (compute_modes(H, 12, points=p, backend=sys.argv[2]) for _ in range(2))\n"
        "print(np.array_equal(a.vectors, b.vectors), np.array_equal(a.values, b.values))\n")
    out = subprocess.run([sys.executable, "-c", code, str(Path(__file__).parent), backend], capture_output=True,
                         text=True, check=True).stdout.split()
    assert out == ["True", "True"]
