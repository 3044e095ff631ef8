"""Boundary optimization (Sec. 6.2, Eq. 14).

For every part P_j with ``R_j = max_{i in P_j} l_ij(U)``:
- its kernel ``K_j = {p_i in P_j : l_ij(U) < R_j / 4}`` (Eq. 14);
- its support ``R_j``: the points reached from the kernel by breadth-first
  search without entering another kernel or a point with ``l_ij(U) > 2 R_j``;
- patch groups: parts whose supports overlap. Each set of parts whose
  supports share a point is a group; a group contained in a larger one
  (a pair inside a triple) is dropped, as in the paper.
For each group the points of its parts are clustered again (Sec. 5.2, Lloyd
from the current labels) with the fields optimized for the group's region
(Sec. 6.1) and articulation weights computed there; the rest of the
segmentation is untouched.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..analysis.energy import ArapOperators
from ..analysis.rigid_fit import FitData, assigned_errors, fit_data, fit_parts, local_errors
from .clustering import lloyd
from .local_modes import local_fields, part_forms

__all__ = ["Supports", "kernels_and_supports", "patch_groups", "optimize_boundaries"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Supports:
    """Kernels and supports of the parts (Fig. 5a).

    Attributes
    ----------
    kernel : (N,) int64   part whose kernel holds the point, -1 if none
    support : (N, J) bool   ``support[i, j]``: point i is in the support of part j
    radius : (J,) float64   ``R_j``
    """

    kernel: np.ndarray
    support: np.ndarray
    radius: np.ndarray


def kernels_and_supports(L: np.ndarray, labels: np.ndarray, graph: sp.csr_matrix) -> Supports:
    """Kernels (Eq. 14) and supports from the local errors ``L`` (N, J) of every point to every part."""
    n, J = L.shape
    own = L[np.arange(n), labels]
    R = np.zeros(J)
    np.maximum.at(R, labels, own)
    kernel = np.where(own < R[labels] / 4.0, labels, -1)
    g = sp.csr_matrix(graph)
    support = np.zeros((n, J), bool)
    for j in range(J):  # one breadth-first search per part
        ok = ((kernel == j) | (kernel < 0)) & (L[:, j] <= 2.0 * R[j])
        sub = g[ok][:, ok]
        _, comp = csgraph.connected_components(sub, directed=False)
        idx = np.flatnonzero(ok)
        hit = np.unique(comp[kernel[idx] == j])
        support[idx[np.isin(comp, hit)], j] = True
    return Supports(kernel, support, R)


def patch_groups(support: np.ndarray) -> list[tuple[int, ...]]:
    """Maximal sets of parts whose supports share a point (pairs merged into
    triples and larger where supports meet), sorted."""
    multi = support[support.sum(axis=1) >= 2]
    if not len(multi):
        return []
    sets = {tuple(np.flatnonzero(r)) for r in np.unique(multi, axis=0)}
    groups = [s for s in sets if not any(set(s) < set(t) for t in sets)]
    return sorted(groups, key=lambda s: (len(s), s))


def optimize_boundaries(
    ops: ArapOperators,
    points: np.ndarray,
    U: np.ndarray,
    a: np.ndarray,
    labels: np.ndarray,
    graph: sp.csr_matrix,
    *,
    iterations: int = 8,
    cluster_modes: int | None = None,
    forms: tuple[np.ndarray, np.ndarray] | None = None,
    data: FitData | None = None,
):
    """Re-cluster every patch group with its own fields (Sec. 6.2).

    Parameters
    ----------
    ops : ArapOperators
    points : (N, 3) float64
    U : (3N, K) float64   global modes
    a : (K,) float64   their articulation weights
    cluster_modes : int or None   the lowest modes whose errors define kernels
        and supports (those of the initial clustering); all by default
    labels : (N,) int64   the initial decomposition (every point labelled)
    graph : (N, N) sparse   neighbourhood graph
    forms : (A, S) or None   :func:`modalparts.segmentation.local_modes.part_forms` of `labels`, if known
    data : FitData or None   :func:`modalparts.analysis.rigid_fit.fit_data` of the `cluster_modes` lowest modes,
        if known

    Returns
    -------
    labels : (N,) int64
    supports : Supports   kernels and supports of the initial parts
    groups : list of tuples
    """
    labels = np.asarray(labels).copy()
    J = int(labels.max()) + 1
    nc = U.shape[1] if cluster_modes is None else min(cluster_modes, U.shape[1])
    # kernels and supports from the errors that drove the clustering
    data = fit_data(points, U[:, :nc], a[:nc]) if data is None else data
    L = local_errors(data, fit_parts(data, labels, J))
    sup = kernels_and_supports(L, labels, graph)
    groups = patch_groups(sup.support)
    A, S = part_forms(ops, U, labels, J) if forms is None else forms
    g = sp.csr_matrix(graph)
    for group in groups:
        region = np.isin(labels, group)
        if region.sum() < 12:
            continue
        lf = local_fields(ops, U, region, A[list(group)].sum(0), S[list(group)].sum(0), n_fields=nc)
        if len(lf.kappa) < 2:
            continue
        # the group's own subproblem: its points, fields and graph only
        idx = np.flatnonzero(region)
        K = lf.fields.shape[1]
        gdata = fit_data(points[idx], lf.fields.reshape(-1, 3, K)[idx].reshape(-1, K), lf.articulation)
        gg = g[idx][:, idx]
        local = np.searchsorted(np.asarray(group), labels[idx])
        # seeds: each part's best-fitting kernel point (any of its points if no kernel)
        gX = fit_parts(gdata, local, len(group))
        gL = local_errors(gdata, gX)
        kern = sup.kernel[idx]
        seeds = []
        for k, j in enumerate(group):
            cand = np.flatnonzero(kern == j)
            if not len(cand):
                cand = np.flatnonzero(local == k)
            seeds.append(cand[np.argmin(gL[cand, k])])
        seeds = np.array(seeds)
        before = assigned_errors(gdata, gX, local).sum()
        new, _, err = lloyd(gdata, local, seeds, gg, iterations=iterations)
        if (new < 0).any() or err.sum() > before:
            continue  # keep the old boundary if the local clustering is no better
        labels[idx] = np.asarray(group)[new]
    return labels, sup, groups
