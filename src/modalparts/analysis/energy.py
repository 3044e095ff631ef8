"""The as-rigid-as-possible energy (Eq. 1), its exact Hessian (Eq. 2-7) and
the local rigidity errors (Eq. 8).

With ``d_ij = p_i - p_j`` and ``delta_ij = u_i - u_j`` the energy is

    E(u) = sum_i min_{c_i} sum_{j in N_i} w_ij |c_i x d_ij - delta_ij|^2     (Eq. 1)

The inner minimum is a 3x3 least-squares problem: with
``C_i = sum_j w_ij [d_ij]x^T [d_ij]x = sum_j w_ij (|d_ij|^2 I - d_ij d_ij^T)``
(the corrected Eq. 6: the printed ``sum_j w_ij d_ij d_ij^T`` drops the
``|d_ij|^2 I`` term) and ``b_i = -sum_j w_ij [d_ij]x delta_ij = (G u)_i``,

    E(u) = sum_ij w_ij |delta_ij|^2 - sum_i b_i^T C_i^+ b_i
         = u^T (2 L (x) I3 - G^T C^+ G) u,

so that the Hessian (Eq. 7, Eq. 2 applied to the quadratic form Eq. 3) is
``H = 4 L (x) I3 - 2 G^T C^+ G`` and ``u^T H u = 2 E(u)``. (The paper writes
the form without the factor 2 that a Hessian carries; eigenvectors are the
same either way.) ``C^+`` is the pseudo-inverse: a point whose neighbours are
collinear has a rank-2 ``C_i``, and ``b_i`` then lies in its range, so the
minimum is still exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["ArapOperators", "arap_operators", "arap_hessian", "arap_energy", "local_rigidity"]


@dataclass(frozen=True, eq=False)
class ArapOperators:
    """The pieces of Eq. 3 for one point set and neighbourhood.

    Attributes
    ----------
    rows, cols : (m,) int64
        Directed edges ``i -> j`` (both directions of every neighbour pair).
    w : (m,) float64
        ``w_ij`` per directed edge.
    d : (m, 3) float64
        ``p_i - p_j`` per directed edge.
    G : (3N, 3N) scipy.sparse.csr_matrix
        ``b = G u`` (the ``B^T`` of Eq. 3, up to sign).
    scatter : (N, m) scipy.sparse.csr_matrix
        Sums per-edge values into their source points (``w_ij`` folded in).
    Cpinv : (N, 3, 3) float64
        Pseudo-inverses of the ``C_i`` of Eq. 6 (corrected).
    """

    rows: np.ndarray
    cols: np.ndarray
    w: np.ndarray
    d: np.ndarray
    G: sp.csr_matrix
    Cpinv: np.ndarray
    scatter: sp.csr_matrix

    @property
    def n(self) -> int:
        return len(self.Cpinv)


def _cross_blocks(v: np.ndarray) -> np.ndarray:
    """``[v]x`` for each row of ``v`` (m, 3) -> (m, 3, 3)."""
    z = np.zeros(len(v))
    return np.stack(
        [
            np.stack([z, -v[:, 2], v[:, 1]], axis=1),
            np.stack([v[:, 2], z, -v[:, 0]], axis=1),
            np.stack([-v[:, 1], v[:, 0], z], axis=1),
        ],
        axis=1,
    )


def _block_sparse(bi: np.ndarray, bj: np.ndarray, blocks: np.ndarray, n: int) -> sp.csr_matrix:
    """Assemble 3x3 `blocks` at block positions (bi, bj) into a (3n, 3n) matrix."""
    r = (3 * bi)[:, None, None] + np.arange(3)[None, :, None]
    c = (3 * bj)[:, None, None] + np.arange(3)[None, None, :]
    r, c = np.broadcast_arrays(r, c)
    return sp.csr_matrix((blocks.ravel(), (r.ravel(), c.ravel())), shape=(3 * n, 3 * n))


def arap_operators(points: np.ndarray, W: sp.spmatrix) -> ArapOperators:
    """Precompute ``G`` and ``C^+`` of the energy (Eq. 3-6) for `points` and weights `W`."""
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    coo = sp.coo_matrix(W)
    rows, cols, w = coo.row.astype(np.int64), coo.col.astype(np.int64), coo.data.astype(np.float64)
    d = points[rows] - points[cols]
    # Eq. 6, corrected: C_i = sum_j w_ij (|d_ij|^2 I - d_ij d_ij^T)
    outer = w[:, None, None] * (
        np.einsum("m,ab->mab", np.einsum("ma,ma->m", d, d), np.eye(3)) - d[:, :, None] * d[:, None, :]
    )
    C = np.zeros((n, 3, 3))
    np.add.at(C, rows, outer)
    vals, vecs = np.linalg.eigh(C)
    tol = 1e-10 * np.maximum(vals[:, -1:], 1e-300)
    inv = np.where(vals > tol, 1.0 / np.where(vals > tol, vals, 1.0), 0.0)
    Cpinv = np.einsum("nab,nb,ncb->nac", vecs, inv, vecs)
    # b_i = -sum_j w_ij [d_ij]x (u_i - u_j): diagonal block -[s_i]x with
    # s_i = sum_j w_ij d_ij, off-diagonal blocks +w_ij [d_ij]x
    s = np.zeros((n, 3))
    np.add.at(s, rows, w[:, None] * d)
    bi = np.concatenate([np.arange(n), rows])
    bj = np.concatenate([np.arange(n), cols])
    blocks = np.concatenate([-_cross_blocks(s), _cross_blocks(w[:, None] * d)])
    G = _block_sparse(bi, bj, blocks, n)
    m = len(rows)
    scatter = sp.csr_matrix((w, (rows, np.arange(m))), shape=(n, m))
    return ArapOperators(rows, cols, w, d, G, Cpinv, scatter)


def arap_hessian(points: np.ndarray, W: sp.spmatrix, *, ops: ArapOperators | None = None) -> sp.csr_matrix:
    """The exact Hessian of the ARAP energy (Eq. 7 with the corrected Eq. 6).

    Parameters
    ----------
    points : (N, 3) float64
    W : (N, N) sparse
        Symmetric neighbourhood weights (:func:`modalparts.analysis.neighborhood`).

    Returns
    -------
    H : (3N, 3N) scipy.sparse.csr_matrix
        Symmetric positive semi-definite, DOF order ``x0, y0, z0, x1, ...``,
        with ``u^T H u = 2 E(u)``; the rigid motions of each connected
        component are in its null space.

    Examples
    --------
    >>> import numpy as np
    >>> from modalparts import neighborhood, arap_hessian
    >>> p = np.random.default_rng(0).random((30, 3))
    >>> H = arap_hessian(p, neighborhood(p, kind="knn", k=6))
    >>> H.shape, abs(H - H.T).max() < 1e-12
    ((90, 90), True)
    """
    if ops is None:
        ops = arap_operators(points, W)
    n = ops.n
    Wc = sp.csr_matrix(W)
    L = sp.diags(np.asarray(Wc.sum(axis=1)).ravel()) - Wc
    Cp = _block_sparse(np.arange(n), np.arange(n), ops.Cpinv, n)
    H = 4.0 * sp.kron(L, sp.eye(3), format="csr") - 2.0 * (ops.G.T @ (Cp @ ops.G))
    H = 0.5 * (H + H.T)
    H.sum_duplicates()
    H.eliminate_zeros()
    return H.tocsr()


def arap_energy(points: np.ndarray, W: sp.spmatrix, u: np.ndarray) -> float:
    """E(u) of Eq. 1, evaluated by minimizing over each c_i directly (slow; a reference)."""
    return float(local_rigidity(arap_operators(points, W), np.asarray(u).reshape(-1, 1)).sum())


def local_rigidity(ops: ArapOperators, U: np.ndarray, *, chunk: int | None = None,
                   mask: np.ndarray | None = None) -> np.ndarray:
    """Local rigidity errors E_i(u) (Eq. 8) for each column of `U`.

    ``E_i(u) = min_c sum_j w_ij |c x d_ij - u_i + u_j|^2``: point i's share of
    E(u), so that ``sum_i E_i(u) = E(u)``. (Eq. 8 as printed omits w_ij; we keep
    it, as the text calls E_i "the contribution of this point to the global
    energy".)

    Parameters
    ----------
    ops : ArapOperators
    U : (3N, K) float64
        Deformation fields as columns.
    mask : (N,) bool or None, default=None
        Evaluate only these points (the others get 0); the cost follows the
        mask's size.

    Returns
    -------
    (N, K) float64, non-negative.
    """
    U = np.asarray(U, dtype=np.float64)
    if U.ndim == 1:
        U = U[:, None]
    if mask is not None:
        return _masked_rigidity(ops, U, np.asarray(mask, bool))
    n, K = ops.n, U.shape[1]
    if chunk is None:  # as many fields as keep a per-edge (m, 3, k) array near 48 MB, 16 to 64
        chunk = int(np.clip(6_000_000 // max(3 * len(ops.rows), 1), 16, 64))
    out = np.zeros((n, K))
    for k0 in range(0, K, chunk):
        Uk = U[:, k0 : k0 + chunk].reshape(n, 3, -1)
        delta = Uk[ops.rows] - Uk[ops.cols]  # (m, 3, k)
        first = ops.scatter @ np.einsum("mak,mak->mk", delta, delta)
        # b_i^T C_i^+ b_i: one batched 3x3 product per point
        b = (ops.G @ U[:, k0 : k0 + chunk]).reshape(n, 3, -1)
        second = (np.matmul(ops.Cpinv, b) * b).sum(axis=1)
        out[:, k0 : k0 + chunk] = np.maximum(first - second, 0.0)
    return out


def _masked_rigidity(ops: ArapOperators, U: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """:func:`local_rigidity` on the points of `mask` only, summed over their own edges:
    ``b_i = sum_j w_ij (u_i - u_j) x d_ij`` is ``(G u)_i`` without slicing `G` or the scatter
    (slicing them cost more than the sums on a region of the merge). The per-edge arrays
    are ``(3K, e)``, edges last: with the few fields of a merge, an ``(e, 3, K)`` layout made
    numpy loop over ``K`` at a time."""
    n, K = ops.n, U.shape[1]
    pts = np.flatnonzero(mask)
    edges = np.flatnonzero(mask[ops.rows])
    rows, cols = ops.rows[edges], ops.cols[edges]
    local = np.cumsum(mask) - 1  # a masked point's row among `pts`
    scatter = sp.csr_matrix((ops.w[edges], (local[rows], np.arange(len(edges)))), shape=(len(pts), len(edges)))
    Uk = U.reshape(n, 3 * K)
    delta = np.ascontiguousarray((np.take(Uk, rows, axis=0) - np.take(Uk, cols, axis=0)).T)  # (3K, e)
    x, y, z = delta[:K], delta[K : 2 * K], delta[2 * K :]
    dx, dy, dz = np.take(ops.d, edges, axis=0).T
    first = scatter @ (x * x + y * y + z * z).T
    b = (scatter @ np.vstack([y * dz - z * dy, z * dx - x * dz, x * dy - y * dx]).T).reshape(-1, 3, K)
    second = (np.matmul(np.take(ops.Cpinv, pts, axis=0), b) * b).sum(axis=1)
    out = np.zeros((n, K))
    out[pts] = np.maximum(first - second, 0.0)
    return out
