"""Articulation scores (Sec. 5.1, Eq. 8-11).

``a(u) = 1 / |sqrt(E(u))|_1`` with ``E(u) = [E_1(u), ..., E_N(u)]`` the local
rigidity errors of Eq. 8; the weight of mode k is ``a_k = a(v_k) / min_k a(v_k)``
(Eq. 10), so the least articulated mode weighs 1. A mode whose energy is
concentrated at a few joints has a small 1-norm and a large weight.
"""

from __future__ import annotations

import numpy as np

from .energy import ArapOperators, local_rigidity

__all__ = ["articulation", "eigen_groups", "group_end", "participation", "weighted_rigidity"]

#: eigenvalues closer than this (relative) span one eigenspace: exactly degenerate pairs of
#: a symmetric shape differ by ~1e-16, the closest distinct ones of the PSB, horse and rig
#: models measured by 2.4e-4 (the cow's mirror-image legs)
DEGENERATE_RTOL = 1e-5


def eigen_groups(values: np.ndarray, rtol: float = DEGENERATE_RTOL) -> np.ndarray:
    """Group ids ``(K,)`` of ascending eigenvalues: consecutive values within `rtol`
    (relative) of each other share an eigenspace. Within a degenerate eigenspace
    the eigensolver's basis is arbitrary (it turns with a rigid motion or a
    rescaling of the input), so what is computed per field must be computed
    per group to be a property of the shape."""
    v = np.asarray(values, np.float64)
    if len(v) < 2:
        return np.zeros(len(v), np.int64)
    gap = np.diff(v) > rtol * np.maximum(np.abs(v[1:]), 1e-300)
    return np.concatenate([[0], np.cumsum(gap)]).astype(np.int64)


def group_end(values: np.ndarray, n: int, rtol: float = DEGENERATE_RTOL) -> int:
    """`n` moved up to the end of the eigenspace that holds field ``n - 1``, so that a
    cut after the `n` lowest fields never splits a degenerate eigenspace."""
    g = eigen_groups(values, rtol)
    n = int(min(max(n, 0), len(g)))
    if n == 0 or n == len(g):
        return n
    return int(np.searchsorted(g, g[n - 1], side="right"))


def articulation(ops: ArapOperators, U: np.ndarray, *, mask: np.ndarray | None = None,
                 values: np.ndarray | None = None):
    """Articulation weights of the fields `U` and their local rigidity errors.

    Parameters
    ----------
    ops : ArapOperators
    U : (3N, K) float64
        Deformation fields (the modes) as columns.
    mask : (N,) bool or None, default=None
        Restrict the score to these points (Sec. 6.1: "consider only
        rigidity within I").
    values : (K,) float64 or None, default=None
        The fields' eigenvalues, ascending. Given, the fields of one degenerate
        eigenspace (:func:`eigen_groups`) share one weight, that of the mean of
        their errors ``E_i`` (the eigenspace's, whatever basis the solver
        returned). Every use of the weights sums ``a_k`` times a quadratic form
        of ``v_k``, which is then independent of that basis: a straight capsule
        gave 3 parts or 1 depending on its scale and orientation before.

    Returns
    -------
    a : (K,) float64
        Eq. 10 weights, ``min(a) == 1``.
    rigidity : (N, K) float64
        ``E_i(v_k)`` of Eq. 8 (0 outside `mask`).
    """
    E = local_rigidity(ops, U, mask=mask)
    Ei = E if mask is None else E[mask]
    if values is not None:
        if len(values) != E.shape[1]:
            raise ValueError(f"{len(values)} eigenvalues for {E.shape[1]} fields")
        g = eigen_groups(values)
        if g[-1] + 1 < len(g):  # some eigenspace holds several fields: the mean of their errors
            size = np.bincount(g)
            Ei = ((Ei @ np.eye(len(size))[g]) / size)[:, g]
    root = np.sqrt(Ei)
    norm1 = root.sum(axis=0)
    norm1 = np.maximum(norm1, 1e-300 + 1e-12 * norm1.max())
    score = 1.0 / norm1  # Eq. 9
    return score / score.min(), E  # Eq. 10


def weighted_rigidity(rigidity: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``E_i(U) = sum_k a_k E_i(v_k)`` (Eq. 11), per point: low = locally rigid (Fig. 3)."""
    return rigidity @ a


def participation(rigidity: np.ndarray) -> np.ndarray:
    """The share of the points that carry each field's deformation, in (0, 1]:
    ``(sum_i sqrt E_i)^2 / (n sum_i E_i)`` over the rows of `rigidity` (n, K),
    the Eq. 8 errors of the points considered. 1 when every point deforms
    alike, m / n when m points carry it all: Eq. 9's 1-norm of ``sqrt E``,
    made free of the field's scale. A column without deformation gives 1."""
    E = np.maximum(np.asarray(rigidity, np.float64), 0.0)
    n = max(E.shape[0], 1)
    total = E.sum(axis=0)
    root = np.sqrt(E).sum(axis=0)
    return np.where(total > 0, root**2 / (n * np.maximum(total, 1e-300)), 1.0)
