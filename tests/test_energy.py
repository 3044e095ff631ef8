import numpy as np
import pytest
import scipy.sparse as sp

from modalparts import arap_energy, arap_hessian, arap_operators, local_rigidity, neighborhood
from modalparts.analysis.modes import rigid_motions


def slow_energy(points, W, u):
    """Eq. 1 by direct minimization over every c_i (np.linalg.lstsq per point)."""
    W = sp.csr_matrix(W)
    u = u.reshape(-1, 3)
    total = 0.0
    for i in range(len(points)):
        js = W.indices[W.indptr[i] : W.indptr[i + 1]]
        ws = W.data[W.indptr[i] : W.indptr[i + 1]]
        rows, rhs = [], []
        for j, w in zip(js, ws, strict=True):
            d = points[i] - points[j]
            # c x d = -[d]x c ; residual sqrt(w) (c x d - u_i + u_j)
            D = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
            rows.append(-np.sqrt(w) * D)
            rhs.append(np.sqrt(w) * (u[i] - u[j]))
        A, b = np.vstack(rows), np.concatenate(rhs)
        c, *_ = np.linalg.lstsq(A, b, rcond=None)
        total += float(np.sum((A @ c - b) ** 2))
    return total


@pytest.mark.parametrize("kind", ["knn", "radius"])
def test_quadratic_form_is_twice_the_energy(kind):
    rng = np.random.default_rng(3)
    p = rng.random((60, 3))
    W = neighborhood(p, kind=kind, k=7)
    H = arap_hessian(p, W)
    for _ in range(3):
        u = rng.standard_normal(3 * len(p))
        e = slow_energy(p, W, u)
        assert abs(u @ (H @ u) - 2 * e) <= 1e-9 * abs(2 * e)
        assert abs(arap_energy(p, W, u) - e) <= 1e-9 * e


def test_local_rigidity_sums_to_energy():
    rng = np.random.default_rng(4)
    p = rng.random((40, 3))
    W = neighborhood(p, kind="knn", k=6)
    U = rng.standard_normal((120, 5))
    E = local_rigidity(arap_operators(p, W), U)
    for k in range(5):
        assert np.isclose(E[:, k].sum(), slow_energy(p, W, U[:, k]), rtol=1e-9)
    assert (E >= 0).all()


def test_hessian_symmetric_psd_with_rigid_null_space():
    rng = np.random.default_rng(5)
    p = rng.random((80, 3))
    W = neighborhood(p, kind="knn", k=8)
    H = arap_hessian(p, W)
    assert abs(H - H.T).max() <= 1e-14 * abs(H).max()
    vals = np.linalg.eigvalsh(H.toarray())
    assert vals.min() >= -1e-10 * vals.max()
    assert np.sum(vals < 1e-9 * vals.max()) == 6
    Z = rigid_motions(p, np.zeros(len(p), int))
    assert np.linalg.norm(H @ Z) <= 1e-10 * vals.max()


def test_six_null_vectors_per_component():
    rng = np.random.default_rng(6)
    p = np.vstack([rng.random((40, 3)), rng.random((40, 3)) + 5.0])
    W = neighborhood(p, kind="knn", k=6)
    vals = np.linalg.eigvalsh(arap_hessian(p, W).toarray())
    assert np.sum(vals < 1e-9 * vals.max()) == 12


def test_collinear_neighbourhoods_use_the_pseudo_inverse():
    # a zig-zag strip: end points have collinear neighbours (rank-2 C_i)
    t = np.linspace(0, 1, 12)
    p = np.column_stack([t, 0.1 * (np.arange(12) % 2), np.zeros(12)])
    W = neighborhood(p, kind="knn", k=3)
    H = arap_hessian(p, W)
    u = np.random.default_rng(0).standard_normal(36)
    assert np.isfinite(H.data).all()
    assert np.isclose(u @ H @ u, 2 * slow_energy(p, W, u), rtol=1e-9)
