"""Clustering into near-rigid parts (Sec. 5.2).

Greedy seeding: start with one part per connected component seeded at its
most rigid point (smallest ``E_i(U)``, Eq. 8/11); repeatedly add a seed at
the most rigid point among those whose local error exceeds the average
(``l_ij(U) > l_avg``); after each addition grow all parts from their seeds
by a multi-seed breadth-first search (geodesic Voronoi cells along the
neighbourhood graph, by Dijkstra) and run Lloyd iterations: fit every
part's linearized rigid motions (Eq. 12), move every point to the part that
fits it best, and keep each part connected (a piece cut off from its seed
joins the adjacent part that fits it best). The part count is chosen where
the discrete curvature of ``log max_i l_i(U)`` as a function of the count
peaks (Fig. 4).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from .errors import InputError
from .rigid_fit import FitData, assigned_errors, fit_parts, local_errors

__all__ = ["Clustering", "cluster", "lloyd", "choose_count", "connected_assign"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class Clustering:
    """Result of :func:`cluster`.

    Attributes
    ----------
    labels : (N,) int64   part per point, 0..n_parts-1
    seeds : (n_parts,) int64
    n_parts : int
    counts : (M,) int64   part counts tried
    max_error : (M,) float64   ``max_i l_i(U)`` for each count (Fig. 4, bottom)
    curvature : (M,) float64   discrete curvature of ``log max_error`` (NaN at the ends)
    errors : (N,) float64   each point's error against its part
    """

    labels: np.ndarray
    seeds: np.ndarray
    n_parts: int
    counts: np.ndarray
    max_error: np.ndarray
    curvature: np.ndarray
    errors: np.ndarray


def _edge_list(graph: sp.spmatrix):
    g = sp.coo_matrix(graph)
    return g.row.astype(np.int64), g.col.astype(np.int64)


def connected_assign(costs: np.ndarray, seeds: np.ndarray, graph: sp.csr_matrix, *, allowed=None) -> np.ndarray:
    """Assign each point to its cheapest part while keeping parts connected.

    Every point first takes ``argmin_j costs[i, j]``; a part keeps only the
    connected piece that holds its seed; the points cut off are then grown
    ring by ring into the adjacent part with the smallest cost.

    Parameters
    ----------
    costs : (N, J) float64
    seeds : (J,) int64   one point of each part; it always stays in its part
    graph : (N, N) sparse   neighbourhood graph
    allowed : (N,) bool or None   points to assign (others get -1)

    Returns
    -------
    (N,) int64 labels (-1 outside `allowed`).
    """
    n, J = costs.shape
    lab = np.argmin(costs, axis=1).astype(np.int64)
    if allowed is not None:
        lab[~allowed] = -1
    lab[seeds] = np.arange(J)
    rows, cols = _edge_list(graph)
    same = (lab[rows] == lab[cols]) & (lab[rows] >= 0)
    g = sp.csr_matrix((np.ones(int(same.sum())), (rows[same], cols[same])), shape=(n, n))
    _, comp = csgraph.connected_components(g, directed=False)
    good = np.zeros(comp.max() + 1, bool)
    good[comp[seeds]] = True
    ok = good[comp] & (lab >= 0)
    todo = (~ok) & (lab >= 0) if allowed is None else (~ok) & allowed
    lab[~ok] = -1
    while todo.any():
        e = todo[rows] & (lab[cols] >= 0)
        if not e.any():
            break  # unreachable from any seed: left unassigned
        i, part = rows[e], lab[cols[e]]
        c = costs[i, part]
        order = np.lexsort((part, c, i))
        i, part = i[order], part[order]
        first = np.ones(len(i), bool)
        first[1:] = i[1:] != i[:-1]
        lab[i[first]] = part[first]
        todo[i[first]] = False
    return lab


def _grow(seeds: np.ndarray, lengths: sp.csr_matrix, allowed=None) -> np.ndarray:
    """Multi-seed breadth-first growth: each point joins the nearest seed along the graph."""
    _, _, src = csgraph.dijkstra(lengths, directed=False, indices=seeds, min_only=True, return_predecessors=True)
    rank = np.full(lengths.shape[0], -1, np.int64)
    rank[seeds] = np.arange(len(seeds))
    lab = np.where(src >= 0, rank[np.maximum(src, 0)], -1)
    if allowed is not None:
        lab[~allowed] = -1
    return lab


def lloyd(
    data: FitData,
    labels: np.ndarray,
    seeds: np.ndarray,
    graph: sp.csr_matrix,
    *,
    iterations: int = 8,
    allowed: np.ndarray | None = None,
    trim: float | None = None,
):
    """Lloyd relaxation of a segmentation under the local errors (Eq. 12).

    Returns ``(labels, seeds, errors)`` with ``errors`` each point's error
    against its own part.
    """
    J = len(seeds)
    core = allowed
    for _ in range(iterations):
        X = fit_parts(data, labels, J, mask=core)
        L = local_errors(data, X)
        if trim is not None:
            # fit the next transforms to each part's core only (the points it
            # fits best), so that points near a misplaced boundary do not
            # drag the fits towards it: a trimmed Lloyd step
            own = np.where(labels >= 0, L[np.arange(len(labels)), np.maximum(labels, 0)], np.inf)
            core = _part_core(own, labels, J, trim)
            if allowed is not None:
                core &= allowed
        new = connected_assign(L, seeds, graph, allowed=allowed)
        # a seed moves to the point of its part that the part fits best
        Lown = np.where(new >= 0, L[np.arange(len(new)), np.maximum(new, 0)], np.inf)
        order = np.lexsort((Lown, new))
        first = np.ones(len(order), bool)
        first[1:] = new[order][1:] != new[order][:-1]
        cand = order[first & (new[order] >= 0)]
        seeds = seeds.copy()
        seeds[new[cand]] = cand
        changed = np.count_nonzero(new != labels)
        labels = new
        if changed == 0:
            break
    X = fit_parts(data, labels, J, mask=allowed)
    return labels, seeds, assigned_errors(data, X, labels)


def _part_core(own: np.ndarray, labels: np.ndarray, J: int, fraction: float) -> np.ndarray:
    """Mask of the `fraction` of each part's points with the smallest errors."""
    order = np.lexsort((own, labels))
    lab = labels[order]
    size = np.bincount(np.maximum(labels, 0)[labels >= 0], minlength=J)
    mask = np.zeros(len(labels), bool)
    pos = np.arange(len(order))
    valid = lab >= 0
    first = np.searchsorted(lab, lab)
    rank = pos - first
    keep = valid & (rank < np.maximum(np.ceil(fraction * size[np.maximum(lab, 0)]), 6))
    mask[order[keep]] = True
    return mask


def choose_count(counts: np.ndarray, max_error: np.ndarray) -> tuple[int, np.ndarray]:
    """The count at the peak of the discrete curvature of ``log max_error`` (Fig. 4).

    ``curvature[n] = log e[n-1] - 2 log e[n] + log e[n+1]`` (the second
    difference: the count after which the error stops falling steeply).
    Ties go to the smaller count.
    """
    y = np.log(np.maximum(max_error, 1e-300))
    curv = np.full(len(y), np.nan)
    if len(y) >= 3:
        curv[1:-1] = y[:-2] - 2 * y[1:-1] + y[2:]
    if np.all(np.isnan(curv)):
        return int(counts[-1] if len(counts) < 2 else counts[np.argmin(max_error)]), curv
    return int(counts[int(np.nanargmax(curv))]), curv


def cluster(
    data: FitData,
    rigidity: np.ndarray,
    graph: sp.csr_matrix,
    lengths: sp.csr_matrix,
    *,
    n_parts: int | None = None,
    max_parts: int = 20,
    iterations: int = 8,
    allowed: np.ndarray | None = None,
) -> Clustering:
    """Greedy seeding, region growing and Lloyd iterations (Sec. 5.2).

    Parameters
    ----------
    data : FitData
        Fields and weights (:func:`modalparts.rigid_fit.fit_data`).
    rigidity : (N,) float64
        ``E_i(U)`` (Eq. 11 over Eq. 8): where seeds go.
    graph : (N, N) sparse
        Neighbourhood graph (its pattern is used).
    lengths : (N, N) sparse
        The same graph with edge lengths, for region growing.
    n_parts : int or None, default=None
        Part count; ``None`` chooses it from the error curve (Fig. 4).
    max_parts : int, default=20
        Largest count tried when choosing automatically.
    iterations : int, default=8
        Lloyd iterations per count.
    allowed : (N,) bool or None
        Cluster only these points (the others get label -1).

    Returns
    -------
    Clustering
    """
    n = len(rigidity)
    allowed_mask = np.ones(n, bool) if allowed is None else np.asarray(allowed, bool)
    sub = graph.multiply(allowed_mask[:, None]).multiply(allowed_mask[None, :]).tocsr()
    n_comp, comp = csgraph.connected_components(sub, directed=False)
    comps = np.unique(comp[allowed_mask])
    # one seed per component: its most rigid point
    order = np.lexsort((rigidity, comp))
    order = order[allowed_mask[order]]
    first = np.ones(len(order), bool)
    first[1:] = comp[order][1:] != comp[order][:-1]
    seeds = order[first]
    n_min = len(comps)
    if n_parts is not None:
        if not isinstance(n_parts, (int, np.integer)) or n_parts < 1:
            raise InputError(f"`n_parts` must be a positive integer, got {n_parts!r}")
        if n_parts > allowed_mask.sum():
            raise InputError(f"`n_parts`={n_parts} exceeds the {int(allowed_mask.sum())} points")
        if n_parts < n_min:
            log.warning("the shape has %d pieces; using %d parts instead of %d", n_min, n_min, n_parts)
        target = max(n_parts, n_min)
        top = target
    else:
        top = max(max_parts, n_min + 2)
    top = int(min(top, allowed_mask.sum()))
    lsub = lengths.multiply(allowed_mask[:, None]).multiply(allowed_mask[None, :]).tocsr()
    results = []
    labels = _grow(seeds, lsub, allowed_mask)
    while True:
        labels, seeds, err = lloyd(data, labels, seeds, sub, iterations=iterations, allowed=allowed_mask)
        if len(seeds) > n_min:
            # Lloyd stops in local minima: also regrow every part from its
            # seed and relax again; keep whichever has the lower total error
            alt = lloyd(data, _grow(seeds, lsub, allowed_mask), seeds, sub, iterations=iterations,
                        allowed=allowed_mask)
            if alt[2][allowed_mask].sum() < err[allowed_mask].sum():
                labels, seeds, err = alt
        results.append((len(seeds), labels, seeds.copy(), err))
        log.debug("clustering: %d parts, max error %.3g", len(seeds), err[allowed_mask].max())
        if len(seeds) >= top:
            break
        # Sec. 5.2: the new seed has an above-average error and the smallest E_i(U)
        cand = allowed_mask & (err > err[allowed_mask].mean())
        cand[seeds] = False
        if not cand.any():
            break
        idx = np.flatnonzero(cand)
        new = idx[np.argmin(rigidity[idx])]
        # the new part starts as the share of its old part nearer to it than to
        # the old part's seed; the rest of the segmentation is kept (a
        # continuation of the previous count, not a regrowth from scratch)
        old = labels[new]
        inside = labels == old
        pair = _grow(np.array([seeds[old], new]), lsub, inside)
        labels = labels.copy()
        labels[pair == 1] = len(seeds)
        seeds = np.append(seeds, new)
    counts = np.array([r[0] for r in results])
    max_error = np.array([r[3][allowed_mask].max() for r in results])
    if n_parts is None:
        chosen, curv = choose_count(counts, max_error)
    else:
        chosen = counts[-1]
        curv = choose_count(counts, max_error)[1]
    k = int(np.flatnonzero(counts == chosen)[0])
    _, labels, seeds, err = results[k]
    return Clustering(labels, seeds, int(chosen), counts, max_error, curv, err)
