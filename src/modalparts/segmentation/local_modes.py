"""Locally optimized deformation fields (Sec. 6.1, Eq. 13).

For a region of interest I, the fields of the span of the global modes U
with the least energy inside I, whatever they do elsewhere (they are
computed on I and its neighbours only unless asked for everywhere):

    U^T H_I U x = kappa U^T S_I U x                                   (Eq. 13)

with ``H_I`` the Hessian of ``E_I(u) = sum_{i in I} E_i(u)`` (the energy terms
of the points of I, Eq. 1/8) and ``S_I`` the selection of the points of I.
Both reduced matrices are additive over points, so they are formed once per
part (:func:`part_forms`) and summed for any union of parts.

Choices the paper leaves open:
- ``U^T S_I U`` is singular when I is small (fewer than K/3 points, or
  fields that vanish on I): the problem is solved on the range of that
  matrix (eigenvalues above 1e-10 of its largest), so every field has unit
  norm on I.
- Fields rigid on I (``kappa`` below 1e-6 of the largest ``kappa``) carry no
  information about a partition of I and would get an unbounded articulation
  weight; they are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..analysis.articulation import articulation, group_end
from ..analysis.energy import ArapOperators

__all__ = ["LocalFields", "part_forms", "update_forms", "reduced_eigenproblem", "local_fields", "region_fields",
           "fields_at"]


@dataclass(frozen=True, eq=False)
class LocalFields:
    """Fields optimized for a region.

    Attributes
    ----------
    kappa : (M,) float64   generalized eigenvalues, ascending (``kappa_1`` first)
    fields : (3N, M) float64   ``z_k = U x_k``, unit norm on the region; 0 beyond the
        region's neighbours (:func:`region_fields`)
    articulation : (M,) float64   Eq. 10 weights computed on the region only
    rigidity : (N, M) float64   Eq. 8 errors of the fields
    region : (N,) bool
    """

    kappa: np.ndarray
    fields: np.ndarray
    articulation: np.ndarray
    rigidity: np.ndarray
    region: np.ndarray


def part_forms(ops: ArapOperators, U: np.ndarray, labels: np.ndarray, n_parts: int):
    """Per part j the reduced matrices ``U^T H_Pj U`` and ``U^T S_Pj U``: two (J, K, K) arrays.

    ``U^T H_I U = 2 [sum_{i in I, j in N_i} w_ij dU_ij^T dU_ij - sum_{i in I} B_i^T C_i^+ B_i]``
    with ``dU_ij = U_i - U_j`` (3 x K) and ``B_i = (G U)_i`` (Eq. 3-7). The
    edge sum is expanded into Gram matrices of the part and its one-ring,
    ``sum_{i in I} (d_i U_i^T U_i - U_i^T V_i - V_i^T U_i) + sum_j c_j U_j^T U_j`` with
    ``d_i = sum_j w_ij``, ``V_i = sum_j w_ij U_j`` and ``c_j = sum_{i in I} w_ij``,
    so every point costs a few rank-3 updates instead of one per edge; with
    ``C_i^+ = L_i L_i^T`` every term is a Gram matrix ``X^T X``.
    """
    n = ops.n
    K = U.shape[1]
    U3 = U.reshape(n, 3, K)
    Wm = sp.csr_matrix((ops.w, (ops.rows, ops.cols)), shape=(n, n))
    # every per-point array below covers the labelled points only, sorted by
    # part, so the cost follows the parts' size and not the shape's
    pts = np.flatnonzero(labels >= 0)
    pts = pts[np.argsort(labels[pts], kind="stable")]
    start = np.searchsorted(labels[pts], np.arange(n_parts + 1))
    rows3 = (3 * pts[:, None] + np.arange(3)).ravel()
    Wp = Wm[pts]
    deg = np.maximum(np.asarray(Wp.sum(axis=1)).ravel(), 1e-300)
    # C^+ = L L^T per point, so the B term is a Gram matrix too
    cw, cv = np.linalg.eigh(ops.Cpinv[pts])
    LB = np.einsum("nba,nbk->nak", cv * np.sqrt(np.maximum(cw, 0.0))[:, None, :],
                   (ops.G[rows3] @ U).reshape(-1, 3, K))
    # sum_{i in P} d_i U_i^T U_i - U_i^T V_i - V_i^T U_i = sum d_i Y_i^T Y_i - V_i^T V_i / d_i, Y_i = U_i - V_i / d_i
    sd = np.sqrt(deg)[:, None, None]
    Vd = (Wp @ U3.reshape(n, 3 * K)).reshape(-1, 3, K) / sd
    Y = sd * U3[pts] - Vd
    ind = sp.csr_matrix((np.ones(len(pts)), (labels[pts], pts)), shape=(n_parts, n))
    C = (ind @ Wm).tocsr()  # c_j of every part
    A = np.zeros((n_parts, K, K))
    S = np.zeros((n_parts, K, K))

    def gram(X):  # X^T X through one symmetric rank-k product
        return X.T @ X

    for j in range(n_parts):
        lo, hi = start[j], start[j + 1]
        if lo == hi:
            continue
        ring = C.indices[C.indptr[j] : C.indptr[j + 1]]
        rc = np.sqrt(C.data[C.indptr[j] : C.indptr[j + 1]])[:, None, None]
        A[j] = (gram(Y[lo:hi].reshape(-1, K)) - gram(Vd[lo:hi].reshape(-1, K))
                + gram((rc * U3[ring]).reshape(-1, K)) - gram(LB[lo:hi].reshape(-1, K)))
        S[j] = gram(U3[pts[lo:hi]].reshape(-1, K))
    return 2.0 * A, S


def update_forms(ops: ArapOperators, U: np.ndarray, A: np.ndarray, S: np.ndarray, old: np.ndarray,
                 new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The forms of :func:`part_forms` for labels `new`, from those of labels `old`.

    Both forms are sums over a part's points of per-point terms, so only the
    points whose label changed are recomputed: their terms leave their old
    part and join their new one. Falls back to :func:`part_forms` when most
    points changed.
    """
    old, new = np.asarray(old), np.asarray(new)
    J = int(new.max()) + 1
    moved = old != new
    if moved.mean() > 0.3:
        return part_forms(ops, U, new, J)
    K = A.shape[1]
    A2, S2 = np.zeros((J, K, K)), np.zeros((J, K, K))
    keep = min(J, len(A))
    A2[:keep], S2[:keep] = A[:keep], S[:keep]
    if moved.any():
        Jo = max(J, len(A))
        Ao, So = part_forms(ops, U, np.where(moved, old, -1), Jo)
        An, Sn = part_forms(ops, U, np.where(moved, new, -1), J)
        A2 -= Ao[:J]
        S2 -= So[:J]
        A2 += An
        S2 += Sn
    return A2, S2


def reduced_eigenproblem(A: np.ndarray, S: np.ndarray, *, vectors: bool = True):
    """Eq. 13 in the span of the modes: ``(kappa, X)`` with ``A X = S X diag(kappa)``,
    ascending, on the range of `S`, without the fields rigid on the region
    (the choices of the module docstring). Without `vectors`, ``kappa`` only."""
    A = 0.5 * (A + A.T)
    S = 0.5 * (S + S.T)
    b, V = np.linalg.eigh(S)
    keep = b > 1e-10 * max(b[-1], 1e-300)
    T = V[:, keep] / np.sqrt(b[keep])
    M = T.T @ A @ T
    if vectors:
        kappa, Y = np.linalg.eigh(M)
    else:
        kappa = np.linalg.eigvalsh(M)
    ok = kappa > 1e-6 * max(abs(kappa).max(), 1e-300)
    return (kappa[ok], (T @ Y)[:, ok]) if vectors else kappa[ok]


def local_fields(
    ops: ArapOperators,
    U: np.ndarray,
    region: np.ndarray,
    A: np.ndarray,
    S: np.ndarray,
    *,
    n_fields: int | None = None,
    with_articulation: bool = True,
    everywhere: bool = False,
) -> LocalFields:
    """Solve Eq. 13 for a region given its reduced matrices.

    Parameters
    ----------
    ops : ArapOperators
    U : (3N, K) float64   global modes
    region : (N,) bool   the region I
    A, S : (K, K) float64   ``U^T H_I U`` and ``U^T S_I U`` (sums of :func:`part_forms`)
    n_fields : int or None   keep this many lowest fields (default: all)
    with_articulation : bool, default=True   also the articulation weights and local
        rigidity on the region (otherwise weights of 1 and ``rigidity`` None)
    everywhere : bool, default=False   the fields ``U x_k`` on the whole shape; by default
        only on the region and its neighbours, 0 elsewhere (:func:`region_fields`), which is
        all that the fits and the rigidity on the region read

    Returns
    -------
    LocalFields
    """
    kappa, X = reduced_eigenproblem(A, S)
    if n_fields is not None:
        m = group_end(kappa, n_fields)  # a degenerate eigenspace is taken whole
        kappa, X = kappa[:m], X[:, :m]
    region = np.asarray(region, bool)
    Z = U @ X if everywhere else region_fields(ops, U, region, X)
    if not with_articulation:
        return LocalFields(kappa, Z, np.ones(len(kappa)), None, region)
    a, E = articulation(ops, Z, mask=region, values=kappa)
    return LocalFields(kappa, Z, a, E, region)


def region_fields(ops: ArapOperators, U: np.ndarray, region: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``U X`` on the points of `region` and their neighbours (what the fields'
    fits and local rigidity there read), 0 elsewhere: the cost follows the
    region's size, not the shape's."""
    region = np.asarray(region, bool)
    reach = region.copy()
    reach[ops.cols[region[ops.rows]]] = True
    n, M = ops.n, X.shape[1]
    if reach.mean() > 0.5:  # most of the shape: one product, no copy of U's rows
        Z = (U @ X).reshape(n, 3, M)
        Z[~reach] = 0.0
        return Z.reshape(3 * n, M)
    idx = np.flatnonzero(reach)
    Z = np.zeros((n, 3, M))
    Z[idx] = fields_at(U, idx, X).reshape(-1, 3, M)
    return Z.reshape(3 * n, M)


def fields_at(U: np.ndarray, idx: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``U X`` on the points `idx` only, ``(3 len(idx), M)``: their rows of `U` ``(3N, K)`` gathered first."""
    return np.take(U.reshape(len(U) // 3, 3, -1), idx, axis=0).reshape(3 * len(idx), -1) @ X
