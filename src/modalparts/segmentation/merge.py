"""Parts merged where their boundary is no part boundary (not in the paper).

The automatic count. Sec. 5 over-segments the shape into more parts than it
has (`OVERSEGMENT`), Sec. 6.2 and the crease cuts place every boundary, and
then adjacent parts are merged, one pair at a time, while some boundary is
more likely no part boundary than one. Five measures of a boundary between
parts i and j say how likely it is a part boundary; each is free of the
shape's scale and of its sampling:

- *crease*: the mean concavity factor of the cut's edges (Katz and Tal's
  ``1 / (1 + d / mean d)`` of :func:`modalparts.segmentation.creases.edge_capacities`),
  weighted by their length in units of the local thickness: 1 across a flat
  or convex stretch, small along a concave crease (the minima rule);
- *thickness change*: ``|median log t_i - median log t_j|`` of the two parts'
  local thickness (:mod:`modalparts.segmentation.thickness`): a limb leaves a body;
- *participation* of the union's softest field that is not rigid on it
  (Eq. 13, :func:`modalparts.segmentation.hierarchy.softest_participation`): near 1 when it
  bends the union all along, no joint between the two; low when its
  deformation gathers at a joint;
- *opposed faces* (:func:`opposed_faces`): near 1 when the two parts are the
  two faces of a flat body (its front and back, which bend apart in its low
  modes but no one cuts), near 0 for a limb and its body;
- *roundness* of the union (:func:`union_roundness`): near 1 when the two parts
  together are a round blob (a head cut into its face and its back), small for
  an elongated one (a limb and what it bends against).

``P(boundary) = 1 / (1 + exp(-(w . x + b)))`` with the weights `SUPPORT`,
fitted by logistic regression on the boundaries of the odd ids of
psb-wide against the human segmentations (docs/DESIGN.md, "The automatic
count: over-segment, then merge"). The pair least likely a boundary merges
first; the merges form the hierarchy (a binary tree over the parts of the
over-segmentation).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..evaluation.metrics import rand_distance
from .clustering import part_medians
from .hierarchy import softest_participation
from .local_modes import part_forms

__all__ = ["OVERSEGMENT", "OVERSEGMENTS", "SUPPORT", "BoundaryMeasures", "boundary_measures", "boundary_probability",
           "join_parts", "as_merges", "medoid", "merge_parts", "merge_tree", "opposed_faces", "union_roundness"]

log = logging.getLogger(__name__)

#: the part counts of the over-segmentations that the merge starts from, each merged on its own;
#: the result is their medoid (:func:`medoid`; docs/DESIGN.md, "Several starts, their medoid kept")
OVERSEGMENTS = (14, 16, 18)
#: the smallest of them
OVERSEGMENT = OVERSEGMENTS[0]

#: (crease, thickness change, participation, opposed, roundness) weights and the intercept of P(boundary)
SUPPORT = (-5.62, 0.77, -8.33, -1.5, -2.0, 10.61)


@dataclass(frozen=True)
class BoundaryMeasures:
    """What :func:`boundary_measures` computes once per shape: per edge of the cut
    graph its concavity-weighted cost and its thickness-normalized length, and
    per point the log thickness."""

    edges: np.ndarray  # (E, 2)
    cost: np.ndarray  # (E,) edge_capacities with the thickness
    length: np.ndarray  # (E,) edge length over the thickness there
    log_thickness: np.ndarray  # (n,)
    area: np.ndarray  # (n,) each point's share of the surface
    vector_area: np.ndarray  # (n, 3) that share times its outward normal


def boundary_measures(points: np.ndarray, edges: np.ndarray, cost: np.ndarray,
                      thickness: np.ndarray, normals: np.ndarray | None = None) -> BoundaryMeasures:
    """The per-edge and per-point inputs of the crease, thickness and facing measures.

    `cost` is :func:`modalparts.segmentation.creases.edge_capacities` of `edges` with
    `thickness` (so the crease measure reads the same cuts the creases stage makes);
    `normals` ``(n, 3)`` oriented outwards (without them the facing measures read 0). A
    point's area is the square of its mean edge length."""
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    t = np.asarray(thickness, np.float64)
    L = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    n = len(points)
    deg = np.bincount(edges.ravel(), minlength=n)
    area = (np.bincount(edges.ravel(), weights=np.repeat(L, 2), minlength=n) / np.maximum(deg, 1)) ** 2
    va = np.zeros((n, 3)) if normals is None else area[:, None] * np.asarray(normals, np.float64)
    return BoundaryMeasures(edges, np.asarray(cost, np.float64), L / np.sqrt(t[edges[:, 0]] * t[edges[:, 1]]),
                            np.log(t), area, va)


def boundary_probability(x: np.ndarray, weights=SUPPORT) -> np.ndarray:
    """P(boundary) of the measures `x` ``(P, 5)`` (crease, thickness change, participation, opposed faces,
    roundness)."""
    w = np.asarray(weights[:-1], np.float64)
    return 1.0 / (1.0 + np.exp(-(np.asarray(x, np.float64) @ w + weights[-1])))


def opposed_faces(bm: BoundaryMeasures, labels: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """How much parts i and j face away from each other, per pair ``(P,)``:
    ``-a_i . a_j / (|A_i| |A_j|)``, with ``a`` a part's vector area (the sum of its
    points' area times outward normal) and ``|A|`` its area. Near 1 for the two faces of a
    flat plate, near 0 for a limb and its body (a limb's vector area is only the small one
    of its cut), negative for two patches facing the same way."""
    J = int(labels.max()) + 1
    ok = labels >= 0
    area = np.bincount(labels[ok], weights=bm.area[ok], minlength=J)
    va = np.stack([np.bincount(labels[ok], weights=bm.vector_area[ok, c], minlength=J) for c in range(3)], axis=1)
    i, j = pairs[:, 0], pairs[:, 1]
    return -np.einsum("ij,ij->i", va[i], va[j]) / np.maximum(area[i] * area[j], 1e-300)


def union_roundness(bm: BoundaryMeasures, points: np.ndarray, labels: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """How round the union of parts i and j is, per pair ``(P,)``: ``sqrt(l3 / l1)`` of the
    area-weighted covariance of its points (eigenvalues ``l1 >= l2 >= l3``). 1 for a ball's
    surface, near 0 for a long or a flat union: a cut through a round blob bends nothing."""
    J = int(labels.max()) + 1
    ok = labels >= 0
    lab, x, a = labels[ok], points[ok], bm.area[ok]
    x = x - x.mean(axis=0)  # moments about the shape's centre: no cancellation far from the origin
    m0 = np.bincount(lab, weights=a, minlength=J)
    m1 = np.stack([np.bincount(lab, weights=a * x[:, c], minlength=J) for c in range(3)], axis=1)
    m2 = np.stack([np.bincount(lab, weights=a * x[:, c] * x[:, d], minlength=J) for c in range(3) for d in range(3)],
                  axis=1).reshape(J, 3, 3)
    i, j = pairs[:, 0], pairs[:, 1]
    w = np.maximum(m0[i] + m0[j], 1e-300)
    mean = (m1[i] + m1[j]) / w[:, None]
    cov = (m2[i] + m2[j]) / w[:, None, None] - mean[:, :, None] * mean[:, None, :]
    ev = np.linalg.eigvalsh(cov)
    return np.sqrt(np.maximum(ev[:, 0], 0.0) / np.maximum(ev[:, 2], 1e-300))


def _pair_measures(bm: BoundaryMeasures, labels: np.ndarray, ops, points, U, A, S, cache: dict):
    """The adjacent pairs ``(P, 2)`` of `labels` and their measures ``(P, 5)``; a
    pair's participation is kept in `cache` under the two parts' contents."""
    e = bm.edges
    J = int(labels.max()) + 1
    a, b = labels[e[:, 0]], labels[e[:, 1]]
    cross = (a != b) & (a >= 0) & (b >= 0)
    lo, hi = np.minimum(a[cross], b[cross]), np.maximum(a[cross], b[cross])
    keys, inv = np.unique(lo * J + hi, return_inverse=True)
    pairs = np.column_stack([keys // J, keys % J])
    crease = np.bincount(inv, weights=bm.cost[cross]) / np.maximum(np.bincount(inv, weights=bm.length[cross]), 1e-300)
    order = np.argsort(labels, kind="stable")
    start = np.searchsorted(labels[order], np.arange(J + 1))
    median = part_medians(labels, bm.log_thickness, J)
    x = np.empty((len(pairs), 5))
    x[:, 3] = opposed_faces(bm, labels, pairs)
    x[:, 4] = union_roundness(bm, points, labels, pairs)
    for q, (i, j) in enumerate(pairs.tolist()):
        # a part is known by its first point and its size (labels move, contents do not)
        key = (int(order[start[i]]), int(start[i + 1] - start[i]), int(order[start[j]]), int(start[j + 1] - start[j]))
        if key not in cache:
            share = softest_participation(ops, points, U, (labels == i) | (labels == j), A[i] + A[j], S[i] + S[j],
                                          n_fields=8)
            cache[key] = 1.0 if share is None else share
        x[q, :3] = (crease[q], abs(median[i] - median[j]), cache[key])
    return pairs, x


def merge_parts(ops, points: np.ndarray, U: np.ndarray, labels: np.ndarray, bm: BoundaryMeasures, *,
                n_parts: int | None = None, forms=None, weights=SUPPORT, cache: dict | None = None):
    """Merge adjacent parts, the pair least likely a part boundary first.

    Parameters
    ----------
    ops : ArapOperators
    points : (n, 3) float64
    U : (3n, K) float64   the global modes (their span gives each union's fields, Eq. 13)
    labels : (n,) int64   parts 0..J-1 (-1: none)
    bm : BoundaryMeasures
    n_parts : int or None, default=None
        Merge until this many parts are left; None: while some pair's
        P(boundary) is below 0.5.
    forms : ((J, K, K), (J, K, K)) or None   the parts' reduced matrices, if known
    weights : (6,) the model of :func:`boundary_probability`
    cache : dict or None   the unions' participations, kept across calls on the same start

    Returns
    -------
    labels : (n,) int64   0..L-1, in the order of the input's ids
    merges : list of (i, j, p)   part ids at the time of each merge (j into i) and its P(boundary)
    """
    labels = np.asarray(labels, np.int64).copy()
    J = int(labels.max()) + 1
    A, S = part_forms(ops, U, labels, J) if forms is None else (forms[0].copy(), forms[1].copy())
    cache = {} if cache is None else cache
    merges = []
    while labels.max() > 0 and (n_parts is None or labels.max() + 1 > n_parts):
        pairs, x = _pair_measures(bm, labels, ops, points, U, A, S, cache)
        if not len(pairs):
            break
        p = boundary_probability(x, weights)
        k = int(np.argmin(p))
        if n_parts is None and p[k] >= 0.5:
            if log.isEnabledFor(logging.DEBUG):
                left = (f"{i}-{j} ({', '.join(f'{v:.2f}' for v in x[q])}): P {p[q]:.2f}"
                        for q, (i, j) in enumerate(pairs.tolist()))
                log.debug("merge: stops; the pairs left: %s", "; ".join(left))
            break
        i, j = (int(v) for v in pairs[k])
        log.debug("merge: parts %d and %d (crease %.2f, thickness change %.2f, participation %.2f, "
                  "opposed %.2f, roundness %.2f): P %.2f", i, j, *x[k], p[k])
        merges.append((i, j, float(p[k])))
        labels, A, S = join_parts(labels, A, S, i, j)
    return labels, merges


def join_parts(labels: np.ndarray, A: np.ndarray, S: np.ndarray, i: int, j: int):
    """Part `j` merged into part `i` (``i < j``): the labels renumbered in place and the
    parts' reduced matrices ``(J, K, K)`` summed, ``(labels, A, S)``."""
    labels[labels == j] = i
    labels[labels > j] -= 1
    A[i] += A[j]
    S[i] += S[j]
    return labels, np.delete(A, j, axis=0), np.delete(S, j, axis=0)


def as_merges(labels: np.ndarray, coarser: np.ndarray):
    """The merges, one pair at a time as :func:`merge_parts` lists them (``(i, j, None)``: no
    P(boundary)), that turn `labels` into `coarser`, whose every part is a union of parts of
    `labels`; returns ``(coarser numbered as those merges leave it, merges)``."""
    labels = np.asarray(labels, np.int64)
    J = int(labels.max()) + 1
    cur = np.arange(J)
    ok = labels >= 0
    group = np.zeros(J, np.int64)
    group[labels[ok]] = np.asarray(coarser)[ok]
    merges = []
    for g in np.unique(group):
        ids = np.flatnonzero(group == g)
        for other in ids[1:]:
            i, j = int(cur[ids[0]]), int(cur[other])
            merges.append((i, j, None))
            cur[cur == j] = i
            cur[cur > j] -= 1
    return np.where(ok, cur[np.maximum(labels, 0)], -1), merges


def merge_tree(n_leaves: int, merges: list, leaf_sizes, labels: np.ndarray) -> list[dict]:
    """The hierarchy of the merges, nodes in the fields of :class:`modalparts.segmentation.hierarchy.Node`
    (``id, parent, depth, kappa1, size, part, gain``) and ``children`` and ``p``
    (the merge's P(boundary)). Nodes 0..n_leaves-1 are the parts of the
    over-segmentation (`leaf_sizes`), each merge adds one; the nodes that are
    the final parts (`labels`) carry ``part`` and those below them ``-1``: the
    finer cuts the merge undid, which a user can take back (``refine``)."""
    nodes = [{"id": k, "parent": None, "children": [], "p": None, "size": int(leaf_sizes[k])} for k in range(n_leaves)]
    alive = list(range(n_leaves))  # node of each current part id
    for i, j, p in merges:
        kids = [alive[i], alive[j]]
        node = {"id": len(nodes), "parent": None, "children": kids, "p": p,
                "size": nodes[kids[0]]["size"] + nodes[kids[1]]["size"]}
        for c in kids:
            nodes[c]["parent"] = node["id"]
        nodes.append(node)
        alive[i] = node["id"]
        del alive[j]
    final = np.bincount(np.asarray(labels)[np.asarray(labels) >= 0], minlength=len(alive))
    for node in nodes:
        node.update(depth=0, kappa1=None, part=-1, gain=None)
    for part, k in enumerate(alive):  # the final boundaries moved once more (creases): their sizes
        nodes[k].update(part=part, size=int(final[part]))
    for node in reversed(nodes):  # parents come after their children
        for c in node["children"]:
            nodes[c]["depth"] = node["depth"] + 1
    return nodes


def medoid(labelings: list) -> int:
    """The index of the labeling nearest all the others: the least sum of 1 - Rand index
    (:func:`modalparts.evaluation.metrics.rand_distance`) to them, the first on a tie.

    The merges from several over-segmentations differ where one boundary's P(boundary) is
    near 0.5; the medoid is the outcome most of them agree with, and it is one of them,
    so its parts, boundaries and hierarchy are whole.

    Parameters
    ----------
    labelings : list of (n,) int   labels of the same points

    Examples
    --------
    >>> medoid([np.array([0, 0, 1, 1]), np.array([0, 0, 0, 1]), np.array([0, 0, 1, 1])])
    0
    """
    m = len(labelings)
    d = np.zeros((m, m))
    for a in range(m):
        for b in range(a + 1, m):
            d[a, b] = d[b, a] = rand_distance(labelings[a], labelings[b])
    return int(np.argmin(d.sum(axis=1)))
