"""Linearized rigid fits per part and local approximation errors (Sec. 5.2, Eq. 12).

A part's linearized rigid motion for a field u is ``T(p) = p + cbar + c x p``
with ``(cbar, c)`` minimizing ``sum_{i in P} |cbar + c x p_i - u_i|^2``. With
``A_i = [I, -[p_i]x]`` (3x6) and ``x = (cbar, c)`` this is a least-squares
problem whose 6x6 normal matrix ``sum_i A_i^T A_i`` depends only on the part,
not on the field: it is formed once per part and shared by all K modes.

The errors ``l_ij(U) = sum_k a_k |A_i x_jk - u_ik|^2`` (Eq. 11-12) for every
point i and every part j are expanded as

    sum_k a_k x_jk^T Q_i x_jk - 2 sum_k a_k (A_i^T u_ik) . x_jk + sum_k a_k |u_ik|^2

with ``Q_i = A_i^T A_i``: two matrix products, (N, 36) x (36, J) and
(N, 6K) x (6K, J), instead of an (N, J, K, 3) array.

Points are expressed in normalized coordinates (centred, unit diagonal)
before fitting; the span of the rigid motions, hence every error, is the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["FitData", "fit_data", "fit_parts", "fit_sets", "local_errors", "assigned_errors", "nonrigid_fraction"]


@dataclass(frozen=True, eq=False)
class FitData:
    """Per-point quantities shared by all fits of one set of fields.

    Attributes
    ----------
    Q : (N, 36)  ``A_i^T A_i`` flattened.
    Rk : (N, 6, K)  ``A_i^T u_ik``.
    unorm : (N,)  ``sum_k a_k |u_ik|^2``.
    a : (K,)
    P : (N, 3) normalized points.
    U : (N, 3, K) fields.
    """

    Q: np.ndarray
    Rk: np.ndarray
    unorm: np.ndarray
    a: np.ndarray
    P: np.ndarray
    U: np.ndarray

    def take(self, idx: np.ndarray) -> FitData:
        """The same fields on the points `idx` only (fits and errors there are unchanged)."""
        return FitData(self.Q[idx], self.Rk[idx], self.unorm[idx], self.a, self.P[idx], self.U[idx])


def _cross(p):
    z = np.zeros(len(p))
    return np.stack(
        [np.stack([z, -p[:, 2], p[:, 1]], 1), np.stack([p[:, 2], z, -p[:, 0]], 1), np.stack([-p[:, 1], p[:, 0], z], 1)],
        1,
    )


def fit_data(points: np.ndarray, U: np.ndarray, a: np.ndarray) -> FitData:
    """Precompute :class:`FitData` for `points` (N, 3), fields `U` (3N, K), weights `a` (K,)."""
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    U = np.asarray(U, dtype=np.float64).reshape(n, 3, -1)
    a = np.asarray(a, dtype=np.float64)
    c = points.mean(axis=0)
    s = np.linalg.norm(np.ptp(points, axis=0)) or 1.0
    P = (points - c) / s
    X = _cross(P)  # [p]x
    A = np.concatenate([np.broadcast_to(np.eye(3), (n, 3, 3)), -X], axis=2)  # (n, 3, 6)
    Q = np.einsum("nai,naj->nij", A, A).reshape(n, 36)
    Rk = np.einsum("nai,nak->nik", A, U)  # (n, 6, K)
    unorm = np.einsum("nak,nak,k->n", U, U, a)
    return FitData(Q, Rk, unorm, a, P, U)


def _indicator(labels: np.ndarray, n_parts: int, mask: np.ndarray | None = None) -> sp.csr_matrix:
    n = len(labels)
    ok = labels >= 0 if mask is None else (labels >= 0) & mask
    idx = np.flatnonzero(ok)
    return sp.csr_matrix((np.ones(len(idx)), (labels[idx], idx)), shape=(n_parts, n))


def fit_parts(data: FitData, labels: np.ndarray, n_parts: int, *, mask: np.ndarray | None = None) -> np.ndarray:
    """Least-squares linearized rigid motions ``x_jk = (cbar, c)`` of every part
    for every field: ``(J, 6, K)``. Points with label -1 (or outside `mask`) are ignored."""
    return fit_sets(data, _indicator(labels, n_parts, mask))


def fit_sets(data: FitData, members: sp.spmatrix) -> np.ndarray:
    """Like :func:`fit_parts` for any sets of points, overlapping or not:
    ``members`` is ``(J, N)``, nonzero where point i belongs to set j."""
    S = sp.csr_matrix(members, dtype=np.float64)
    J = S.shape[0]
    N = (S @ data.Q).reshape(J, 6, 6)
    K = data.Rk.shape[2]
    rhs = (S @ data.Rk.reshape(S.shape[1], 6 * K)).reshape(J, 6, K)
    # a tiny ridge keeps parts of one or two points (or collinear ones) solvable
    tr = np.trace(N, axis1=1, axis2=2)
    N = N + (1e-9 * np.maximum(tr, 1e-12))[:, None, None] * np.eye(6)
    return np.linalg.solve(N, rhs)


def local_errors(data: FitData, X: np.ndarray) -> np.ndarray:
    """``l_ij(U)`` (Eq. 11-12) of every point i against every part j: ``(N, J)``."""
    J, _, K = X.shape
    Xa = X * data.a  # (J, 6, K)
    M = np.einsum("jik,jlk->jil", Xa, X).reshape(J, 36)
    term1 = data.Q @ M.T
    term2 = data.Rk.reshape(len(data.Q), 6 * K) @ Xa.reshape(J, 6 * K).T
    return np.maximum(term1 - 2.0 * term2 + data.unorm[:, None], 0.0)


def assigned_errors(data: FitData, X: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """``l_i,label(i)(U)`` computed directly (no expansion), for points with a label
    (0 for the others). One vectorized evaluation per part."""
    out = np.zeros(len(labels))
    for j in range(X.shape[0]):
        idx = np.flatnonzero(labels == j)
        if not len(idx):
            continue
        P = data.P[idx]
        cbar, c = X[j, :3], X[j, 3:]  # (3, K)
        # Eq. 12: cbar + c x p - u
        d = data.U[idx] - cbar[None]
        d[:, 0] -= c[1][None] * P[:, 2:3] - c[2][None] * P[:, 1:2]
        d[:, 1] -= c[2][None] * P[:, 0:1] - c[0][None] * P[:, 2:3]
        d[:, 2] -= c[0][None] * P[:, 1:2] - c[1][None] * P[:, 0:1]
        out[idx] = np.einsum("nak,nak,k->n", d, d, data.a)
    return out


def _inertia_solve(inertia: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``I^-1 b`` for a points' inertia tensor ``(3, 3)``; its pseudo-inverse for collinear points
    (which turn about their line without moving)."""
    lam_min = np.linalg.eigvalsh(inertia)[0] if np.trace(inertia) > 0 else 0.0
    if lam_min > 1e-10 * np.trace(inertia):
        return np.linalg.solve(inertia, b)
    return np.linalg.pinv(inertia, rcond=1e-10, hermitian=True) @ b


def nonrigid_fraction(points: np.ndarray, U: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
    """For each field (column of `U`, (3n, K), on `points` (n, 3)) the share of its
    squared norm that no linearized rigid motion of all the points explains:
    0 for a field rigid on them, 1 for one orthogonal to every rigid motion.
    With `groups` (K,) (:func:`modalparts.analysis.articulation.eigen_groups`), each
    field gets its eigenspace's share (the sums of the residuals and norms over
    the group's fields), the same for any basis of it.

    About the points' centroid the translations and the rotations are orthogonal, so the
    explained part is ``|sum u|^2 / n + b^T I^-1 b`` with ``b = sum p x u`` and ``I`` the
    points' inertia tensor (:func:`fit_parts`' normal equations, block-diagonal there), with
    no per-point fit."""
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    V = np.asarray(U, dtype=np.float64).reshape(n, 3, -1)
    s = np.linalg.norm(np.ptp(points, axis=0)) or 1.0
    P = (points - points.mean(axis=0)) / s
    inertia = (P * P).sum() * np.eye(3) - P.T @ P
    t = V.sum(axis=0)  # (3, K)
    b = np.stack([P[:, 1] @ V[:, 2] - P[:, 2] @ V[:, 1], P[:, 2] @ V[:, 0] - P[:, 0] @ V[:, 2],
                  P[:, 0] @ V[:, 1] - P[:, 1] @ V[:, 0]])  # (3, K): sum_i p_i x u_i
    explained = (t * t).sum(axis=0) / n + (b * _inertia_solve(inertia, b)).sum(axis=0)
    norm = np.einsum("nak,nak->k", V, V)
    resid = np.maximum(norm - explained, 0.0)
    if groups is not None:
        resid, norm = np.bincount(groups, weights=resid)[groups], np.bincount(groups, weights=norm)[groups]
    return resid / np.maximum(norm, 1e-300)
