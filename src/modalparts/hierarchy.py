"""Hierarchical refinement (Sec. 6.3).

A part P is refined with the fields optimized for it (Sec. 6.1, Eq. 13) and
the clustering of Sec. 5.2 restricted to it; the new parts are refined in
turn. A part is a leaf when the smallest non-zero ``kappa_1`` of its fields
exceeds ``lambda_Nt``, the largest eigenvalue of the global modes ("we cannot
find vector fields from U_Nt whose restriction to P is interesting"), when
its clustering keeps it whole, when it is smaller than `min_points`, or at
`max_depth`, or when its split does not stiffen it (the *gain* test). Then
adjacent leaves whose union would be a leaf are merged. The gain test and the
merge are not in the paper; :func:`hierarchical_refinement` says why.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .clustering import cluster, label_pairs
from .energy import ArapOperators
from .local_modes import local_fields, part_forms, reduced_eigenproblem
from .rigid_fit import fit_data

__all__ = ["Node", "refine_part", "hierarchical_refinement", "merge_rigid_neighbours", "relabel_leaves",
           "smallest_kappa", "split_gain"]

log = logging.getLogger(__name__)


@dataclass
class Node:
    """A part of the hierarchy. ``part`` is its final label (-1 for inner nodes)."""

    id: int
    parent: int | None
    depth: int
    kappa1: float | None
    size: int
    part: int = -1
    gain: float | None = None  # of the split tried here (:func:`split_gain`); None if none was

    def as_dict(self) -> dict:
        return {
            "id": self.id,
            "parent": self.parent,
            "depth": self.depth,
            "kappa1": self.kappa1,
            "size": self.size,
            "part": self.part,
            "gain": None if self.gain is None or not np.isfinite(self.gain) else float(self.gain),
        }


def refine_part(
    ops: ArapOperators,
    points: np.ndarray,
    U: np.ndarray,
    region: np.ndarray,
    graph: sp.csr_matrix,
    lengths: sp.csr_matrix,
    *,
    n_parts: int | None = None,
    max_parts: int = 6,
    cluster_modes: int = 20,
    stop: float | None = None,
    forms: tuple[np.ndarray, np.ndarray] | None = None,
    floor: float = 0.0,
):
    """Split one region with its own fields. Returns ``(labels, kappa1)``:
    labels 0..k-1 on the region and -1 elsewhere; ``kappa1`` the smallest
    non-zero eigenvalue of Eq. 13 on the region. With `stop`, a region whose
    ``kappa1`` exceeds it is returned whole without clustering. `forms`: the
    region's ``(U^T H_I U, U^T S_I U)`` if known (:func:`part_forms`); `floor`:
    fields with ``kappa <= floor`` are dropped as nearly rigid on the region
    (:mod:`modalparts.local_modes`)."""
    if forms is None:
        A, S = part_forms(ops, U, np.where(region, 0, -1), 1)
        forms = (A[0], S[0])
    lf = local_fields(ops, U, region, *forms, n_fields=cluster_modes, floor=floor)
    if len(lf.kappa) < 2:
        return np.where(region, 0, -1), None
    kappa1 = float(lf.kappa[0])
    if stop is not None and kappa1 > stop:
        return np.where(region, 0, -1), kappa1
    data = fit_data(points, lf.fields, lf.articulation)
    rig = lf.rigidity @ lf.articulation
    cl = cluster(data, rig, graph, lengths, n_parts=n_parts, max_parts=max_parts, allowed=region)
    return cl.labels, kappa1


def hierarchical_refinement(
    ops: ArapOperators,
    points: np.ndarray,
    U: np.ndarray,
    lambda_max: float,
    labels: np.ndarray,
    graph: sp.csr_matrix,
    lengths: sp.csr_matrix,
    *,
    max_depth: int = 3,
    min_points: int = 60,
    max_parts: int = 10,
    cluster_modes: int = 20,
    merge: bool = True,
    forms: tuple[np.ndarray, np.ndarray] | None = None,
    floor: float = 0.0,
    min_gain: float = 2.0,
):
    """Refine every part recursively (Sec. 6.3), then merge what should not have been split.

    A split is kept only if it stiffens (not in the paper): its
    :func:`split_gain`, the largest ratio of a child's scale-free stiffness
    ``kappa_1 * s`` (``s`` the spread of the points, the trace of their
    covariance) to the parent's, must reach `min_gain`. With the paper's stop
    alone soft bodies were cut down to a fixed fraction of the shape's size
    (PSB 161, the teddy, went from 7 parts to 41, 181 from 6 to 27, 381 from
    6 to 30): ``kappa_1`` of a uniformly soft region grows as it shrinks,
    until it passes ``lambda_Nt``, while ``kappa_1 * s`` stays near; a cut at
    an articulation makes it jump (40-170 where the teddy's and the hand's
    limbs come off, 0.2-1.9 where their bodies were sliced). The children's
    ``kappa_1`` are read without the floor (a child is stiff only if none of
    its fields is soft); `max_parts` is 10 so that a body with many limbs
    can lose them all in one split (with 6 the cow's first split was front
    against back, gain 0.25). Measured on the 9 PSB models
    (``benchmarks/psb.py --hierarchy``, mean 1 - RI): the paper's stop
    0.173, with the floor and the gain test 0.136; the rules tried on the
    way are in docs/EXPERIMENTS.md. Uniform capsules of a chain are still
    halved (a rod's bending gains about 4), as with the paper's stop.

    With `merge`, adjacent leaves whose union would itself stop the
    refinement (``kappa_1`` of the union above `lambda_max`) are merged
    (:func:`merge_rigid_neighbours`). Refinement alone only splits, so a
    start with too many parts stays too fine: the paper's claim that the
    hierarchy converges to one result from 5 or from 12 initial parts
    (Fig. 8b) needs both directions (``benchmarks/count_independence.py``).

    `forms` are the input parts' reduced matrices (:func:`part_forms`), if
    known; each split forms its children's in one pass over its points.
    `floor` is passed to the fields of every split and to the merge
    (:mod:`modalparts.local_modes`; the pipeline uses 0.3 ``lambda_1``).

    Returns ``(labels, nodes, forms)``: the final labels ``0..L-1``, the tree
    (roots are the input parts, depth 0; a leaf's ``part`` is its final
    label, shared by merged leaves; -1 for inner nodes) and the final parts'
    reduced matrices, two (L, K, K) arrays.
    """
    nodes: list[Node] = []
    J = int(labels.max()) + 1
    A0, S0 = part_forms(ops, U, labels, J) if forms is None else forms

    def visit(region, parent, depth, Ar, Sr):
        """The leaves under a new node of the tree: ``[(mask, A, S)]``."""
        node = Node(len(nodes), parent, depth, None, int(region.sum()))
        nodes.append(node)
        if depth >= max_depth or node.size < 2 * min_points:
            return [(region, Ar, Sr)]
        # counts beyond what the part could hold at min_points each are not tried
        top = int(np.clip(node.size // (2 * min_points), 2, max_parts))
        sub, kappa1 = refine_part(ops, points, U, region, graph, lengths, max_parts=top,
                                  cluster_modes=cluster_modes, stop=lambda_max, forms=(Ar, Sr), floor=floor)
        node.kappa1 = kappa1
        k = int(sub.max()) + 1 if (sub >= 0).any() else 0
        sizes = np.bincount(sub[sub >= 0], minlength=k)
        if kappa1 is None or kappa1 > lambda_max or k < 2 or sizes.min() < min_points:
            log.debug("hierarchy: node %d depth %d size %d kappa1 %s -> leaf", node.id, depth, node.size, kappa1)
            return [(region, Ar, Sr)]
        Ac, Sc = part_forms(ops, U, sub, k)
        # the children's kappa_1 without the floor: a child is stiff only if none of its fields is soft
        node.gain = split_gain(points, region, sub, kappa1, [smallest_kappa(Ac[c], Sc[c]) for c in range(k)])
        log.debug("hierarchy: node %d depth %d size %d kappa1 %s gain %.3g -> %s", node.id, depth, node.size,
                  kappa1, node.gain, "leaf" if node.gain < min_gain else f"{k} parts")
        if node.gain < min_gain:
            return [(region, Ar, Sr)]
        return [leaf for c in range(k) for leaf in visit(sub == c, node.id, depth + 1, Ac[c], Sc[c])]

    leaves = [leaf for j in range(J) for leaf in visit(labels == j, None, 0, A0[j], S0[j])]
    final = np.full(len(labels), -1, np.int64)
    for part, (mask, _, _) in enumerate(leaves):
        final[mask] = part
    inner = {n.parent for n in nodes}
    for part, node in enumerate([n for n in nodes if n.id not in inner]):  # the leaves, in the order of `leaves`
        node.part = part
    leaf_forms = [(Ar, Sr) for _, Ar, Sr in leaves]
    A = np.array([f[0] for f in leaf_forms])
    S = np.array([f[1] for f in leaf_forms])
    if merge and final.max() > 0:
        merged, A, S = merge_rigid_neighbours(ops, U, final, graph, lambda_max, forms=(A, S), floor=floor)
        relabel_leaves(nodes, final, merged)
        final = merged
    return final, nodes, (A, S)


def relabel_leaves(nodes: list[Node], old: np.ndarray, new: np.ndarray) -> None:
    """Point the leaves' ``part`` from labels `old` to labels `new` (per point): each
    old part goes to the new part holding most of its points."""
    k0, k1 = int(old.max()) + 1, int(new.max()) + 1
    ok = (old >= 0) & (new >= 0)
    table = np.bincount(old[ok] * k1 + new[ok], minlength=k0 * k1).reshape(k0, k1)
    to = table.argmax(axis=1)
    for node in nodes:
        if node.part >= 0:
            node.part = int(to[node.part])


def smallest_kappa(A: np.ndarray, S: np.ndarray, *, floor: float = 0.0) -> float | None:
    """``kappa_1`` of Eq. 13 for a region's reduced matrices, as :func:`refine_part`
    reads it (None with fewer than two non-rigid fields)."""
    kappa, _ = reduced_eigenproblem(A, S, floor=floor)
    return float(kappa[0]) if len(kappa) >= 2 else None


def split_gain(points: np.ndarray, region: np.ndarray, sub: np.ndarray, kappa1: float,
               child_kappa: list) -> float:
    """How much the split of `region` into the parts `sub` (0..k-1, -1 outside) stiffens it:
    ``max_c kappa_1(C) s(C) / (kappa_1(P) s(P))``, ``s`` the spread of a part's points
    (the trace of their covariance), so that shrinking a uniformly soft region,
    which raises ``kappa_1`` like ``1 / s``, gains about 1. A child with fewer
    than two non-rigid fields (`child_kappa` None) is rigid: infinite gain."""
    def spread(mask):
        return float(points[mask].var(axis=0).sum())

    base = kappa1 * spread(region)
    return float(max(np.inf if kc is None else kc * spread(sub == c) / max(base, 1e-300)
                     for c, kc in enumerate(child_kappa)))


def merge_rigid_neighbours(ops: ArapOperators, U: np.ndarray, labels: np.ndarray, graph: sp.spmatrix,
                           lambda_max: float, *, forms: tuple[np.ndarray, np.ndarray] | None = None,
                           floor: float = 0.0):
    """Merge adjacent parts whose union is a leaf of Sec. 6.3 (``kappa_1 > lambda_max``).

    The pair with the largest ``kappa_1`` (the most rigid union) goes first,
    then the unions are tested again, until none passes. The reduced matrices
    of a union are the sums of its parts' (:func:`part_forms`), so each test
    is one K x K eigenproblem. `forms`: the parts' reduced matrices, if known;
    `floor`: as in :func:`refine_part`.
    Returns ``(labels, A, S)``: labels ``0..L-1`` in the order of the input's
    and the merged parts' reduced matrices.
    """
    labels = labels.copy()
    J = int(labels.max()) + 1
    A, S = part_forms(ops, U, labels, J) if forms is None else (forms[0].copy(), forms[1].copy())
    g = sp.coo_matrix(graph)
    known: dict = {}  # kappa_1 of the union of a pair, until one of them changes
    while True:
        pairs = [tuple(p) for p in label_pairs(labels, g.row, g.col).tolist()]
        for i, j in pairs:
            if (i, j) not in known:
                known[i, j] = smallest_kappa(A[i] + A[j], S[i] + S[j], floor=floor)
        # a union with fewer than two non-rigid fields (kappa None) is left alone
        passing = [(known[p], p) for p in pairs if known[p] is not None and known[p] > lambda_max]
        if not passing:
            break
        k, (i, j) = max(passing)
        log.debug("hierarchy: merge parts %d and %d (kappa1 %.3g > %.3g)", i, j, k, lambda_max)
        labels[labels == j] = i
        A[i] += A[j]
        S[i] += S[j]
        known = {p: v for p, v in known.items() if i not in p and j not in p}
    out = np.full(len(labels), -1, np.int64)
    ok = labels >= 0
    kept, out[ok] = np.unique(labels[ok], return_inverse=True)
    return out, A[kept], S[kept]
