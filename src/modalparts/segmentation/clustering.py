"""Clustering into near-rigid parts (Sec. 5.2).

Greedy seeding: start with one part per connected component seeded at its
most rigid point (smallest ``E_i(U)``, Eq. 8/11); repeatedly add a seed at
the most rigid point among those whose local error exceeds the average
(``l_ij(U) > l_avg``); after each addition grow all parts from their seeds
by a multi-seed breadth-first search (geodesic Voronoi cells along the
neighbourhood graph, by Dijkstra) and run Lloyd iterations: fit every
part's linearized rigid motions (Eq. 12), move every point to the part that
fits it best, and keep each part connected (a piece cut off from its seed
joins the adjacent part that fits it best). A backward pass then revisits
every count from the next one by merging two adjacent parts, and keeps the
better of the two results (:func:`_merge_sweep`). The part count is chosen at
the sharpest knee of ``log max_i l_i(U)`` as a function of the count (Fig. 4;
the paper's discrete curvature, extended to falls over two counts, see
:func:`choose_count`); by default a robust maximum, the 99th percentile (see
`error_quantile`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..analysis.rigid_fit import FitData, _indicator, assigned_errors, fit_parts, fit_sets, local_errors
from ..errors import InputError, check_int
from ..shape import least_per_label, nearest_seed, spread_sample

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
    peak_error : (M,) float64   the `error_quantile` quantile of ``l_i(U)`` for each
        count (Fig. 4, bottom; the paper's maximum at quantile 1)
    curvature : (M,) float64   knee score of ``log peak_error`` (:func:`choose_count`; NaN at the ends)
    errors : (N,) float64   each point's error against its part
    candidates : dict   part count -> (N,) labels of the sweep at that count
        (before the final full-resolution relaxation)
    """

    labels: np.ndarray
    seeds: np.ndarray
    n_parts: int
    counts: np.ndarray
    peak_error: np.ndarray
    curvature: np.ndarray
    errors: np.ndarray
    candidates: dict = None


def _edge_list(graph: sp.spmatrix):
    """The stored entries of `graph` as ``(rows, cols)``, row by row."""
    g = graph if sp.isspmatrix_csr(graph) else sp.csr_matrix(graph)
    return np.repeat(np.arange(g.shape[0], dtype=np.int64), np.diff(g.indptr)), g.indices.astype(np.int64)


def label_pairs(labels: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The distinct pairs ``(i, j)``, ``i < j``, of labels that meet across the
    edges ``rows -> cols`` (labels -1 ignored): ``(P, 2)`` int64, sorted."""
    a, b = labels[rows], labels[cols]
    ok = (a >= 0) & (b >= 0) & (a != b)
    return np.unique(np.sort(np.column_stack([a[ok], b[ok]]), axis=1), axis=0).reshape(-1, 2)


def part_medians(labels: np.ndarray, values: np.ndarray, n_parts: int) -> np.ndarray:
    """The median of `values` ``(n,)`` over each part 0..n_parts-1 of `labels` (-1 ignored):
    ``(n_parts,)``, NaN for an empty part."""
    order = np.argsort(labels, kind="stable")
    start = np.searchsorted(labels[order], np.arange(n_parts + 1))
    return np.array([np.median(values[order[a:b]]) if b > a else np.nan for a, b in pairwise(start)])


#: each part's point of least error, the point the part fits best (-1 ignored; of equal errors the first)
best_points = least_per_label


def _peak(errors: np.ndarray, labels: np.ndarray, counted: np.ndarray, quantile: float):
    """The value the error curve plots (Fig. 4): the `quantile` of the errors of
    the `counted` points with a part; `errors` may hold one row per candidate."""
    use = counted & (labels >= 0)
    if not use.any():
        use = counted
    return np.quantile(errors[..., use], quantile, axis=-1)


def merge_small_parts(labels: np.ndarray, graph: sp.spmatrix, min_size: int) -> np.ndarray:
    """Give the points of every part smaller than `min_size` to the neighbouring
    part they share most graph edges with, then number the parts 0..J-1.

    Lloyd's connectivity rule keeps each seed in its part, so a part can end as
    its seed alone, and a re-clustering can empty one; neither is a part a user
    (or a rig) wants. A small part with no neighbour (a tiny separate piece)
    stays. Labels of -1 are left alone; the remaining ids keep their order.
    """
    def small(lab, J):
        size = np.bincount(lab[lab >= 0], minlength=J)
        return (size > 0) & (size < min_size), size

    return _give_away(labels, sp.csr_matrix(graph), small)


def merge_slivers(labels: np.ndarray, lengths: sp.spmatrix, thickness: np.ndarray, *,
                  depth: float = 0.5) -> np.ndarray:
    """Give every part without an inside to the neighbouring part it shares most edges with,
    then number the parts 0..J-1 (as :func:`merge_small_parts`).

    A part has no inside when none of its points is farther from another part (along the
    edges of `lengths` within it) than `depth` times its median `thickness` (the medial
    radius): a sliver between two boundaries placed side by side at one neck, far shorter
    than it is thick. A limb, a tip or a segment between two joints reaches several radii
    from its cuts.
    """
    g = sp.csr_matrix(lengths)
    rows, cols = _edge_list(g)
    t = np.asarray(thickness, np.float64)

    def shallow(lab, J):
        ok = lab >= 0
        same = ok[rows] & (lab[rows] == lab[cols])
        border = np.zeros(len(lab), bool)
        border[rows[ok[rows] & ok[cols] & ~same]] = True
        inside = sp.csr_matrix((g.data[same], (rows[same], cols[same])), shape=g.shape)
        far = np.full(len(lab), np.inf)  # a part that meets no other: all inside
        if border.any():
            far = csgraph.dijkstra(inside, directed=False, indices=np.flatnonzero(border), min_only=True)
        size = np.bincount(lab[ok], minlength=J)
        reach = np.full(J, -np.inf)
        np.maximum.at(reach, lab[ok], far[ok])
        return (size > 0) & (reach < depth * part_medians(lab, t, J)), size

    return _give_away(labels, g, shallow)


def _give_away(labels: np.ndarray, graph: sp.csr_matrix, select) -> np.ndarray:
    """The parts ``select(labels, J)`` marks (``((J,) bool, (J,) sizes)``) given, the smallest
    first, to the neighbouring part they share most edges with, until none is marked; then the
    parts numbered 0..J-1 in the order of their old ids. A marked part with no neighbour stays."""
    lab = np.asarray(labels, np.int64).copy()
    rows, cols = _edge_list(graph)
    for _ in range(20):
        ok = lab >= 0
        J = int(lab.max()) + 1 if ok.any() else 0
        small, size = select(lab, J)
        if not small.any():
            break
        e = (lab[rows] >= 0) & (lab[cols] >= 0) & (lab[rows] != lab[cols]) & small[np.maximum(lab[rows], 0)]
        if not e.any():
            break
        contact = sp.coo_matrix((np.ones(int(e.sum())), (lab[rows[e]], lab[cols[e]])), shape=(J, J)).tocsr()
        # merge only the smallest marked parts this round, so two marked neighbours do not swap
        target = np.full(J, -1)
        for j in np.flatnonzero(small)[np.argsort(size[small], kind="stable")]:
            row = contact.getrow(j)
            if row.nnz and target[j] < 0:
                t = int(row.indices[np.argmax(row.data)])
                if target[t] < 0:
                    target[j] = t
        moved = target >= 0
        if not moved.any():
            break
        sel = ok & moved[np.maximum(lab, 0)]
        lab[sel] = target[lab[sel]]
    ok = lab >= 0
    _, lab[ok] = np.unique(lab[ok], return_inverse=True)  # keeps the order of the old ids
    return lab


def connected_assign(costs: np.ndarray, seeds: np.ndarray, graph: sp.csr_matrix, *, allowed=None,
                     edges=None) -> np.ndarray:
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
    edges : ``(rows, cols)`` or None   `graph`'s entries row by row, if known (:func:`_edge_list`)

    Returns
    -------
    (N,) int64 labels (-1 outside `allowed`).
    """
    n, J = costs.shape
    lab = np.argmin(costs, axis=1).astype(np.int64)
    if allowed is not None:
        lab[~allowed] = -1
    lab[seeds] = np.arange(J)
    # row by row, so the edges kept below are a CSR matrix as they are
    rows, cols = _edge_list(graph) if edges is None else edges
    head = lab[rows]
    same = (head == lab[cols]) & (head >= 0)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows[same], minlength=n))])
    g = sp.csr_matrix((np.ones(int(indptr[-1])), cols[same], indptr), shape=(n, n))
    _, comp = csgraph.connected_components(g, directed=False)
    good = np.zeros(comp.max() + 1, bool)
    good[comp[seeds]] = True
    ok = good[comp] & (lab >= 0)
    todo = (~ok) & (lab >= 0) if allowed is None else (~ok) & allowed
    lab[~ok] = -1
    out = np.flatnonzero(todo[rows])  # the edges that can still carry a label, shrinking ring by ring
    while todo.any():
        out = out[todo[rows[out]]]
        e = out[lab[cols[out]] >= 0]
        if not len(e):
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
    lab = nearest_seed(lengths, seeds)
    if allowed is not None:
        lab[~allowed] = -1
    return lab


def seed_growth(data: FitData, seeds: np.ndarray, graph: sp.csr_matrix, *, hops: int = 3, allowed=None):
    """Region growing driven by the seeds' own rigid motions.

    Every seed's linearized rigid motions (Eq. 12) are fitted to its
    `hops`-ring, and each point joins the connected part whose seed motion
    fits it best (:func:`connected_assign`). Unlike a purely geodesic
    breadth-first search, the parts then meet where the fields stop moving
    rigidly with either seed, not half-way between the seeds.
    """
    ball = nearest_seed(graph, seeds, unweighted=True, limit=hops + 0.5)
    X = fit_parts(data, ball, len(seeds))
    return connected_assign(local_errors(data, X), seeds, graph, allowed=allowed)


def lloyd(
    data: FitData,
    labels: np.ndarray,
    seeds: np.ndarray,
    graph: sp.csr_matrix,
    *,
    iterations: int = 8,
    allowed: np.ndarray | None = None,
):
    """Lloyd relaxation of a segmentation under the local errors (Eq. 12).

    Each step fits every part's linearized rigid motions, then moves every
    point to the part that fits it best (keeping parts connected).

    Returns ``(labels, seeds, errors)`` with ``errors`` each point's error
    against its own part.
    """
    J = len(seeds)
    edges = _edge_list(graph)
    for _ in range(iterations):
        X = fit_parts(data, labels, J, mask=allowed)
        L = local_errors(data, X)
        new = connected_assign(L, seeds, graph, allowed=allowed, edges=edges)
        # a seed moves to the point of its part that the part fits best
        Lown = np.where(new >= 0, L[np.arange(len(new)), np.maximum(new, 0)], np.inf)
        cand = best_points(new, Lown)
        seeds = seeds.copy()
        seeds[new[cand]] = cand
        changed = np.count_nonzero(new != labels)
        labels = new
        if changed == 0:
            break
    X = fit_parts(data, labels, J, mask=allowed)
    return labels, seeds, assigned_errors(data, X, labels)


def choose_count(counts: np.ndarray, peak_error: np.ndarray, *, occam: float = 0.1,
                 min_knee: float = 0.1) -> tuple[int, np.ndarray]:
    """The count at the sharpest knee of ``log peak_error`` (Fig. 4).

    With ``y = log peak_error`` and the fall into count n ``d[n] = y[n-1] - y[n]``,
    the knee score is

        score[n] = max(d[n], 0.6 (d[n-1] + d[n])) - d[n+1] - occam * log(n)

    where the two-count term applies only when ``d[n] >= 0.3 d[n-1]`` (the
    fall goes on into n; otherwise the count after a single steep step would
    share its credit).

    The paper's curvature is ``d[n] - d[n+1]``; the two-count fall puts the knee at the end of a
    fall spread over two counts, and ``occam`` gives a near tie to fewer parts (docs/DESIGN.md,
    "The paper's count, made robust"). Ties go to the smaller count. When no score reaches
    `min_knee` the curve has no knee and the first count is returned (one part per piece).

    Parameters
    ----------
    counts : (M,) int64   the part counts, increasing
    peak_error : (M,) float64   the error curve (Fig. 4)
    occam : float, default=0.1   what a knee at count n costs, per ``log(n)``
    min_knee : float, default=0.1   the lowest score that is a knee

    Returns
    -------
    ``(count, score)``: the chosen count and the (M,) float64 knee scores (NaN at the ends).
    """
    y = np.log(np.maximum(peak_error, 1e-300))
    score = np.full(len(y), np.nan)
    if len(y) >= 3:
        d = np.r_[np.nan, y[:-1] - y[1:]]
        fall = d.copy()
        # a fall continued (the last step at least 0.3 of the one before) is scored whole
        two = np.where(d[2:] >= 0.3 * d[1:-1], 0.6 * (d[1:-1] + d[2:]), -np.inf)
        fall[2:] = np.maximum(d[2:], two)
        n = np.maximum(np.asarray(counts, np.float64), 1.0)
        score[1:-1] = fall[1:-1] - d[2:] - occam * np.log(n[1:-1])
    if np.all(np.isnan(score)):
        return int(counts[-1] if len(counts) < 2 else counts[np.argmin(peak_error)]), score
    if np.nanmax(score) < min_knee:
        return int(counts[0]), score
    return int(counts[int(np.nanargmax(score))]), score


def _new_seed(cand, rigidity, lengths, allowed, *, rule="deepest"):
    idx = np.flatnonzero(cand)
    if rule == "rigid":
        return idx[np.argmin(rigidity[idx])]
    good = np.flatnonzero(allowed & ~cand)
    if not len(good):
        return idx[np.argmin(rigidity[idx])]
    dist = csgraph.dijkstra(lengths, directed=False, indices=good, min_only=True)
    d = dist[idx]
    d[~np.isfinite(d)] = -1.0
    best = d >= d.max() * (1 - 1e-9)
    return idx[best][np.argmin(rigidity[idx[best]])]


def _split_off(labels: np.ndarray, seeds: np.ndarray, new: int, lengths: sp.csr_matrix):
    """Region growing of a new seed: the part `new` falls in gives it the share of its points nearer
    (along `lengths`) to `new` than to the part's seed, a new part J; the others are kept, so each count
    continues the previous one. Returns the (N,) labels and the (J+1,) seeds."""
    old = labels[new]
    pair = _grow(np.array([seeds[old], new]), lengths, labels == old)
    labels = labels.copy()
    labels[pair == 1] = len(seeds)
    return labels, np.append(seeds, new)


def _sweep(data, rigidity, sub, lsub, allowed_mask, seeds, counted, n_min, top, iterations, seed_rule, quantile,
           backward, restarts=True):
    """Greedy seeding over the part counts ``len(seeds) .. top``: a list of
    ``(count, labels, seeds, errors)``; with `backward`, improved by
    :func:`_merge_sweep`."""
    results = []
    labels = _grow(seeds, lsub, allowed_mask)
    greedy = seeds.copy()  # the seeds as chosen (Lloyd moves its own copies)
    while True:
        labels, seeds, err = lloyd(data, labels, seeds, sub, iterations=iterations, allowed=allowed_mask)
        if restarts and len(seeds) > n_min:
            # Lloyd stops in local minima: also start from the parts grown by
            # the greedy seeds' own motions, and keep the lower total error
            start = seed_growth(data, greedy, sub, allowed=allowed_mask)
            alt = lloyd(data, start, greedy.copy(), sub, iterations=iterations, allowed=allowed_mask)
            if alt[2][allowed_mask].sum() < err[allowed_mask].sum():
                labels, seeds, err = alt
        results.append((len(seeds), labels, seeds.copy(), err))
        log.debug("clustering: %d parts, max error %.3g", len(seeds), err[allowed_mask].max())
        if len(seeds) >= top:
            break
        # Sec. 5.2: the new seed has an above-average error (see `seed_rule`)
        cand = allowed_mask & (err > err[allowed_mask].mean())
        cand[seeds] = False
        if not cand.any():
            break
        new = _new_seed(cand, rigidity, lsub, allowed_mask, rule=seed_rule)
        labels, seeds = _split_off(labels, seeds, new, lsub)
        greedy = np.append(greedy, new)
    if not backward:
        return results
    return _merge_sweep(data, sub, allowed_mask, results, n_min, iterations, quantile, counted)


def _merge_sweep(data, graph, allowed_mask, results, n_min, iterations, quantile, counted):
    """The backward pass of the sweep: every count's segmentation is also
    reached from the next count's by merging the two adjacent parts whose
    union fits best (lowest `quantile` error after the merge), relaxed by
    Lloyd; of the two, the one with the lower `quantile` error is kept.

    The forward pass alone leaves local minima, bumps that Fig. 4's curvature reads as knees
    (docs/DESIGN.md, "The paper's count, made robust").
    """
    by_count = {r[0]: r for r in results}
    counts = sorted(by_count)
    rows, cols = _edge_list(graph)
    counted = allowed_mask & counted
    for n in counts[::-1][1:]:
        if n + 1 not in by_count or n < n_min:
            continue
        _, labels, seeds, err = by_count[n + 1]
        pairs = label_pairs(labels, rows, cols)
        if not len(pairs):
            continue
        S = _indicator(labels, n + 1)
        union = (S[pairs[:, 0]] + S[pairs[:, 1]]).tocsr()
        L = local_errors(data, fit_sets(data, union))  # (N, pairs)
        merged = np.where(union.toarray() > 0, L.T, err[None, :])
        i, j = pairs[int(np.argmin(_peak(merged, labels, counted, quantile)))]
        lab = np.where(labels == j, i, labels)
        lab[lab > j] -= 1
        new = lloyd(data, lab, np.delete(seeds, j), graph, iterations=iterations, allowed=allowed_mask)
        if _peak(new[2], new[0], counted, quantile) < _peak(by_count[n][3], by_count[n][1], counted, quantile):
            by_count[n] = (n, *new)
    return [by_count[c] for c in counts]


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
    seed_rule: str = "deepest",
    coarse: int | None = 4000,
    error_quantile: float = 0.99,
    counted: np.ndarray | None = None,
    restarts: bool = True,
    min_knee: float | None = 0.1,
) -> Clustering:
    """Greedy seeding, region growing and Lloyd iterations over the part counts, and the knee (Sec. 5.2).

    Parameters
    ----------
    data : FitData   fields and weights (:func:`modalparts.analysis.rigid_fit.fit_data`)
    rigidity : (N,) float64   ``E_i(U)`` (Eq. 11 over Eq. 8): where seeds go
    graph, lengths : (N, N) sparse   the neighbourhood graph (its pattern) and its edge lengths (region growing)
    n_parts : int or None, default=None   part count; ``None`` chooses it from the error curve (Fig. 4)
    max_parts : int, default=20   largest count tried when choosing automatically
    iterations : int, default=8   Lloyd iterations per count
    allowed : (N,) bool or None   cluster only these points (the others get label -1)
    seed_rule : {"deepest", "rigid"}, default="deepest"
        Where a new seed goes among the points of above-average error: ``"rigid"`` (the paper's) at the
        smallest ``E_i(U)`` (the tips); ``"deepest"`` farthest along the graph from the below-average ones.
    coarse : int or None, default=4000
        With more points than 1.5 x this, the sweep (and the error curve) runs on a well-spread subsample
        of this size and only the chosen count is relaxed on every point; ``None``: at full resolution.
    error_quantile : float, default=0.99
        The quantile of the points' errors ``l_i(U)`` that Fig. 4 plots; 1.0 is the paper's maximum,
        which jumps when one thin feature is cut off (docs/DESIGN.md, "The paper's count, made robust").
    counted : (N,) bool or None
        The points whose errors make the curve and decide, in the backward pass, which merge is kept
        (default: every allowed point); the clustering still covers every point.
    restarts : bool, default=True   at every count also relax the parts grown from the greedy seeds' motions
        and keep the better (Lloyd stops in local minima); ``False`` halves the cost.
    min_knee : float or None, default=0.1
        With the automatic count, a curve whose best knee scores less keeps its first count, one part
        per piece (:func:`choose_count`); None always takes the best knee.

    Returns
    -------
    Clustering
    """
    if not 0.0 < float(error_quantile) <= 1.0:
        raise InputError(f"`error_quantile` must be in (0, 1], got {error_quantile!r}")
    if allowed is not None and not np.all(allowed):
        return _cluster_region(data, rigidity, graph, lengths, np.flatnonzero(allowed), n_parts=n_parts,
                               max_parts=max_parts, iterations=iterations, seed_rule=seed_rule, coarse=coarse,
                               error_quantile=error_quantile, counted=counted, restarts=restarts, min_knee=min_knee)
    n = len(rigidity)
    allowed_mask = np.ones(n, bool) if allowed is None else np.asarray(allowed, bool)
    counted = allowed_mask.copy() if counted is None else allowed_mask & np.asarray(counted, bool)
    if not counted.any():
        counted = allowed_mask.copy()
    sub = graph.multiply(allowed_mask[:, None]).multiply(allowed_mask[None, :]).tocsr()
    seeds = _component_seeds(rigidity, sub, allowed_mask)
    n_min = len(seeds)
    top = _top_count(n_parts, max_parts, n_min, int(allowed_mask.sum()))
    lsub = lengths.multiply(allowed_mask[:, None]).multiply(allowed_mask[None, :]).tocsr()
    problem = (data, rigidity, sub, lsub, allowed_mask, seeds, counted)  # what the sweep runs on
    sample = cell = None
    if coarse is not None and int(allowed_mask.sum()) > 1.5 * coarse:
        sample, cell, problem = _coarse_problem(*problem, coarse)
    results = _sweep(*problem, n_min, top, iterations, seed_rule, error_quantile, n_parts is None, restarts)
    curve = problem[-1]
    counts = np.array([r[0] for r in results])
    peak_error = np.array([_peak(r[3], r[1], curve, error_quantile) for r in results])
    best, curv = choose_count(counts, peak_error, min_knee=-np.inf if min_knee is None else min_knee)
    chosen = best if n_parts is None else int(counts[-1])
    labels, seeds, err, candidates = _chosen_result(data, results, chosen, sample, cell, sub, allowed_mask,
                                                    iterations)
    return Clustering(labels, seeds, int(chosen), counts, peak_error, curv, err, candidates)


def _cluster_region(data: FitData, rigidity: np.ndarray, graph: sp.spmatrix, lengths: sp.spmatrix,
                    idx: np.ndarray, *, counted: np.ndarray | None, **options) -> Clustering:
    """:func:`cluster` of the points `idx` ((n,) int64) as a problem of their own, lifted back
    to all N points (labels -1 and errors NaN elsewhere): a region's cost follows its size (Sec. 6.2-6.3)."""
    n = len(rigidity)
    graph, lengths = sp.csr_matrix(graph), sp.csr_matrix(lengths)
    c = cluster(data.take(idx), rigidity[idx], graph[idx][:, idx], lengths[idx][:, idx],
                counted=None if counted is None else counted[idx], **options)

    def lift(x, fill):
        out = np.full(n, fill, dtype=x.dtype)
        out[idx] = x
        return out

    cand = {k: lift(v, -1) for k, v in c.candidates.items()}
    return Clustering(lift(c.labels, -1), idx[c.seeds], c.n_parts, c.counts, c.peak_error, c.curvature,
                      lift(c.errors, np.nan), cand)


def _component_seeds(rigidity: np.ndarray, graph: sp.csr_matrix, allowed: np.ndarray) -> np.ndarray:
    """The first seeds (Sec. 5.2): one per connected piece of the allowed points, its most rigid
    point (smallest `rigidity`, (N,)); (pieces,) int64, in the order of the pieces' labels."""
    _, comp = csgraph.connected_components(graph, directed=False)
    order = np.lexsort((rigidity, comp))
    order = order[allowed[order]]
    first = np.ones(len(order), bool)
    first[1:] = comp[order][1:] != comp[order][:-1]
    return order[first]


def _top_count(n_parts: int | None, max_parts: int, n_min: int, n_allowed: int) -> int:
    """The largest part count the sweep tries: `n_parts` (checked, at least the `n_min` pieces),
    or with ``None`` `max_parts` (at least two above the pieces); at most `n_allowed` points."""
    if n_parts is not None:
        n_parts = check_int(n_parts, "n_parts", 1)
        if n_parts > n_allowed:
            raise InputError(f"`n_parts`={n_parts} exceeds the {n_allowed} points")
        if n_parts < n_min:
            log.warning("the shape has %d pieces; using %d parts instead of %d", n_min, n_min, n_parts)
        top = max(n_parts, n_min)
    else:
        top = max(max_parts, n_min + 2)
    return int(min(top, n_allowed))


def _coarse_problem(data: FitData, rigidity: np.ndarray, graph: sp.csr_matrix, lengths: sp.csr_matrix,
                    allowed: np.ndarray, seeds: np.ndarray, counted: np.ndarray, coarse: int):
    """The sweep's problem on a subsample: `coarse` well-spread allowed points, each the centre of a
    geodesic Voronoi cell, cells adjacent when their points are.

    Returns ``(sample, cell, problem)``: the (m,) points, the (N,) cell of every point (-1 outside
    `allowed`), and the arguments of :func:`cluster`'s problem on the cells: FitData, (m,) rigidity,
    (m, m) graph and edge lengths, (m,) allowed (all), the seeds' cells, (m,) counted.
    """
    sample = np.flatnonzero(allowed)[spread_sample(data.P[allowed], coarse)]
    cell = _grow(sample, lengths, allowed)
    ce = label_pairs(cell, *_edge_list(graph))
    m = len(sample)
    cg = sp.coo_matrix((np.ones(len(ce)), (ce[:, 0], ce[:, 1])), shape=(m, m))
    cg = (cg + cg.T).tocsr()
    dl = np.linalg.norm(data.P[sample][ce[:, 0]] - data.P[sample][ce[:, 1]], axis=1)
    cl = sp.coo_matrix((np.maximum(dl, 1e-300), (ce[:, 0], ce[:, 1])), shape=(m, m))
    cl = (cl + cl.T).tocsr()
    cdata = FitData(data.Q[sample], data.Rk[sample], data.unorm[sample], data.a, data.P[sample], data.U[sample])
    curve = counted[sample] if counted[sample].any() else np.ones(m, bool)
    return sample, cell, (cdata, rigidity[sample], cg, cl, np.ones(m, bool), cell[seeds], curve)


def _chosen_result(data: FitData, results: list, chosen: int, sample: np.ndarray | None, cell: np.ndarray | None,
                   graph: sp.csr_matrix, allowed: np.ndarray, iterations: int):
    """The sweep's result at the `chosen` count on every point: ``(labels, seeds, errors, candidates)``.

    After a sweep on the subsample (`sample`, `cell` from :func:`_coarse_problem`), every count's
    labels go to every point through its cell and the chosen count is relaxed at full resolution.
    """
    k = int(np.flatnonzero(np.array([r[0] for r in results]) == chosen)[0])
    if sample is None:
        _, labels, seeds, err = results[k]
        return labels, seeds, err, {r[0]: r[1] for r in results}
    candidates = {r[0]: np.where(cell >= 0, r[1][np.maximum(cell, 0)], -1) for r in results}
    labels, seeds = candidates[chosen], sample[results[k][2]]
    labels, seeds, err = lloyd(data, labels, seeds, graph, iterations=iterations, allowed=allowed)
    return labels, seeds, err, candidates
