"""Segmentation comparison measures."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["rand_distance"]


def rand_distance(a, b) -> float:
    """1 - Rand index of two labelings of the same elements.

    The Rand index is the fraction of element pairs on which the two
    labelings agree (both together or both apart), from the contingency
    table ``M``: ``RI = 1 - (sum_i C(a_i, 2) + sum_j C(b_j, 2) - 2 sum_ij C(M_ij, 2)) / C(n, 2)``
    with ``a_i, b_j`` the row and column sums. Invariant to relabelling.
    """
    a, b = np.asarray(a).ravel(), np.asarray(b).ravel()
    if a.shape != b.shape:
        raise ValueError(f"labelings differ in length: {a.shape[0]} and {b.shape[0]}")
    n = len(a)
    if n < 2:
        return 0.0
    _, ia = np.unique(a, return_inverse=True)
    _, ib = np.unique(b, return_inverse=True)
    M = sp.coo_matrix((np.ones(n), (ia.ravel(), ib.ravel()))).tocsr()
    M.sum_duplicates()

    def pairs(x):
        x = np.asarray(x, dtype=np.float64)
        return float((x * (x - 1) / 2).sum())

    disagree = pairs(M.sum(axis=1)) + pairs(M.sum(axis=0)) - 2 * pairs(M.data)
    return disagree / (n * (n - 1) / 2)
