"""Articulation scores (Sec. 5.1, Eq. 8-11).

``a(u) = 1 / |sqrt(E(u))|_1`` with ``E(u) = [E_1(u), ..., E_N(u)]`` the local
rigidity errors of Eq. 8; the weight of mode k is ``a_k = a(v_k) / min_k a(v_k)``
(Eq. 10), so the least articulated mode weighs 1. A mode whose energy is
concentrated at a few joints has a small 1-norm and a large weight.
"""

from __future__ import annotations

import numpy as np

from .energy import ArapOperators, local_rigidity

__all__ = ["articulation", "participation", "weighted_rigidity"]


def articulation(ops: ArapOperators, U: np.ndarray, *, mask: np.ndarray | None = None):
    """Articulation weights of the fields `U` and their local rigidity errors.

    Parameters
    ----------
    ops : ArapOperators
    U : (3N, K) float64
        Deformation fields (the modes) as columns.
    mask : (N,) bool or None, default=None
        Restrict the score to these points (Sec. 6.1: "consider only
        rigidity within I").

    Returns
    -------
    a : (K,) float64
        Eq. 10 weights, ``min(a) == 1``.
    rigidity : (N, K) float64
        ``E_i(v_k)`` of Eq. 8 (0 outside `mask`).
    """
    E = local_rigidity(ops, U, mask=mask)
    root = np.sqrt(E if mask is None else E[mask])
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
