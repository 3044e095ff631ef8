"""Hierarchical refinement (Sec. 6.3).

A part P is refined with the fields optimized for it (Sec. 6.1, Eq. 13) and
the clustering of Sec. 5.2 restricted to it; the new parts are refined in
turn. A part is a leaf when the smallest non-zero ``kappa_1`` of its fields
exceeds ``lambda_Nt``, the largest eigenvalue of the global modes ("we cannot
find vector fields from U_Nt whose restriction to P is interesting"), when
its clustering keeps it whole, when it is smaller than `min_points`, or at
`max_depth`; also (not in the paper) when its softest field bends it all
along (no joint) or its split does not stiffen it (the *gain*). Then adjacent
leaves whose union would be a leaf are merged (not in the paper either);
docs/DESIGN.md, "Hierarchical refinement's stops", says why.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..analysis.articulation import eigen_groups, group_end, participation
from ..analysis.energy import ArapOperators, local_rigidity
from ..analysis.rigid_fit import fit_data, nonrigid_fraction
from .clustering import cluster, label_pairs
from .local_modes import LocalFields, fields_at, local_fields, part_forms, reduced_eigenproblem, region_fields

__all__ = ["Node", "refine_part", "hierarchical_refinement", "merge_rigid_neighbours", "nonrigid_fields",
           "relabel_leaves", "settle_count", "smallest_kappa", "softest_participation", "split_gain"]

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
    rigid_share: float = 0.02,
    max_participation: float | None = None,
    iterations: int = 8,
    restarts: bool = True,
    error_quantile: float = 0.99,
):
    """Split one region with its own fields. Returns ``(labels, kappa1)``:
    labels 0..k-1 on the region and -1 elsewhere; ``kappa1`` the smallest
    eigenvalue of Eq. 13 among the region's fields that are not rigid on it.

    Fields rigid on the region up to `rigid_share` of their norm
    (:func:`modalparts.analysis.rigid_fit.nonrigid_fraction`) are dropped: their energy
    in ``H_I`` comes only from the edges that leave the region (docs/DESIGN.md,
    "Hierarchical refinement's stops"). With
    `stop`, a region whose ``kappa1`` exceeds it is returned whole; so is,
    with `max_participation`, a region whose softest field deforms more than
    that share of its points (:func:`modalparts.analysis.articulation.participation`:
    it bends the region all along, there is no joint to cut). `forms`: the
    region's ``(U^T H_I U, U^T S_I U)`` if known (:func:`part_forms`).
    `iterations`, `restarts` and `error_quantile` go to
    :func:`modalparts.segmentation.clustering.cluster`."""
    if forms is None:
        A, S = part_forms(ops, U, np.where(region, 0, -1), 1)
        forms = (A[0], S[0])
    lf = nonrigid_fields(ops, points, U, region, *forms, n_fields=cluster_modes, rigid_share=rigid_share)
    if len(lf.kappa) < 2:
        return np.where(region, 0, -1), None
    kappa1 = float(lf.kappa[0])
    if stop is not None and kappa1 > stop:
        return np.where(region, 0, -1), kappa1
    if max_participation is not None and participation(_softest_errors(lf.rigidity[region], lf.kappa))[0] \
            > max_participation:
        return np.where(region, 0, -1), kappa1
    data = fit_data(points, lf.fields, lf.articulation)
    rig = lf.rigidity @ lf.articulation
    # a region's split has its own tests (the gain, the participation): no knee rule here
    # (docs/DESIGN.md, "The paper's count, made robust")
    cl = cluster(data, rig, graph, lengths, n_parts=n_parts, max_parts=max_parts, allowed=region,
                 iterations=iterations, restarts=restarts, error_quantile=error_quantile, min_knee=None)
    return cl.labels, kappa1


def nonrigid_fields(ops: ArapOperators, points: np.ndarray, U: np.ndarray, region: np.ndarray, A: np.ndarray,
                    S: np.ndarray, *, n_fields: int, rigid_share: float = 0.02) -> LocalFields:
    """:func:`modalparts.segmentation.local_modes.local_fields` of the region without the fields rigid on
    it up to `rigid_share` of their norm (:func:`refine_part` says why); the
    articulation weights renormalized over the fields kept."""
    lf = local_fields(ops, U, region, A, S, n_fields=n_fields)
    if rigid_share <= 0 or not len(lf.kappa):
        return lf
    keep = _nonrigid_on(points, lf.fields, region, rigid_share, eigen_groups(lf.kappa))
    if keep.all():
        return lf
    a = lf.articulation[keep]
    return LocalFields(lf.kappa[keep], lf.fields[:, keep], a / a.min() if len(a) else a, lf.rigidity[:, keep],
                       lf.region)


def _nonrigid_on(points: np.ndarray, Z: np.ndarray, region: np.ndarray, rigid_share: float,
                 groups: np.ndarray | None = None) -> np.ndarray:
    """Which fields (columns of `Z`, (3N, K)) no rigid motion of the region's points
    explains up to `rigid_share` of their norm there (:func:`modalparts.analysis.rigid_fit.nonrigid_fraction`;
    with `groups`, a degenerate eigenspace's fields are kept or dropped together)."""
    idx = np.flatnonzero(region)
    K = Z.shape[1]
    return nonrigid_fraction(points[idx], Z.reshape(-1, 3, K)[idx].reshape(-1, K), groups) >= rigid_share


def softest_participation(ops: ArapOperators, points: np.ndarray, U: np.ndarray, region: np.ndarray, A: np.ndarray,
                          S: np.ndarray, *, n_fields: int, rigid_share: float = 0.02) -> float | None:
    """:func:`modalparts.analysis.articulation.participation` on the region of its softest field
    not rigid on it, among its `n_fields` softest (None if all are rigid):
    what :func:`nonrigid_fields` and its first field's rigidity would give,
    without the other fields' rigidity and articulation weights."""
    kappa, X = reduced_eigenproblem(A, S)
    if not len(kappa):
        return None
    m = group_end(kappa, n_fields)
    g = eigen_groups(kappa[:m])
    idx = np.flatnonzero(region)
    kept = np.flatnonzero(nonrigid_fraction(points[idx], fields_at(U, idx, X[:, :m]), g) >= rigid_share)
    if not len(kept):
        return None
    first = kept[g[kept] == g[kept[0]]]  # the softest kept field's eigenspace
    E = local_rigidity(ops, region_fields(ops, U, region, X[:, first]), mask=region)
    return float(participation(_softest_errors(E[region], kappa[first]))[0])


def _softest_errors(E: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """The Eq. 8 errors ``(n, 1)`` of the softest field: the mean over its
    degenerate eigenspace's fields (columns of `E`, eigenvalues `kappa`), which
    is the eigenspace's whatever basis the solver returned."""
    g = eigen_groups(kappa)
    return E[:, g == g[0]].mean(axis=1, keepdims=True)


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
    min_gain: float = 1.5,
    max_participation: float | None = 0.65,
    merge_gain: float = 10.0,
    error_quantile: float = 0.97,
):
    """Refine every part recursively (Sec. 6.3), then merge what should not have been split.

    A node is a leaf at `max_depth`, below ``2 * min_points`` points, at the paper's stop
    (``kappa_1 > lambda_max``), when its clustering keeps it whole or leaves a part under
    `min_points`, and, not in the paper, when its softest field deforms more than
    `max_participation` of its points (no joint) or its split gains less than `min_gain`
    (:func:`split_gain`); see docs/DESIGN.md, "Hierarchical refinement's stops".

    Parameters
    ----------
    ops : ArapOperators   the shape's operators (:mod:`modalparts.analysis.energy`)
    points : (N, 3) float64
    U : (3N, K) float64   the modes that drive the clustering
    lambda_max : float   ``lambda_Nt``, the largest of their eigenvalues
    labels : (N,) int64   the input parts 0..J-1, the roots of the tree
    graph, lengths : (N, N) sparse   neighbourhood graph and its edge lengths
    max_depth : int, default=3
    min_points : int, default=60   the smallest part a split may leave
    max_parts : int, default=10   the most parts one split may make (10 lets a body lose all its limbs at once)
    cluster_modes : int, default=20   locally optimized fields per part (Eq. 13)
    merge : bool, default=True
        Then merge adjacent leaves whose union would itself be a leaf and whose cut gains less
        than `merge_gain` (:func:`merge_rigid_neighbours`): refinement alone only splits, and the
        result should not depend on the initial count (Fig. 8b).
    forms : two (J, K, K) arrays or None   the input parts' reduced matrices (:func:`part_forms`), if known
    min_gain : float, default=1.5
    max_participation : float or None, default=0.65
    merge_gain : float, default=10.0
    error_quantile : float, default=0.97
        The quantile of the local errors a part's count is chosen on (the whole shape's 0.99: a
        noisy part's highest errors are noise, not its joints).

    A part's clustering runs 4 Lloyd iterations per count and one start (the top level: 8 and two,
    :func:`modalparts.segmentation.clustering.cluster`); the merge and the second boundary pass settle what they leave.

    Returns ``(labels, nodes, forms)``: the final labels ``0..L-1``, the tree
    (roots are the input parts, depth 0; a leaf's ``part`` is its final
    label, shared by merged leaves; -1 for inner nodes) and the final parts'
    reduced matrices, two (L, K, K) arrays.
    """
    J = int(labels.max()) + 1
    A0, S0 = part_forms(ops, U, labels, J) if forms is None else forms
    r = _Refinement(ops, points, U, lambda_max, graph, lengths, max_depth, min_points, max_parts, cluster_modes,
                    min_gain, max_participation, error_quantile)
    nodes: list[Node] = []
    leaves = [leaf for j in range(J) for leaf in _visit(r, nodes, labels == j, None, 0, A0[j], S0[j])]
    final, A, S = _number_leaves(nodes, leaves, len(labels))
    if merge and final.max() > 0:
        merged, A, S = merge_rigid_neighbours(ops, U, final, graph, lambda_max, forms=(A, S), points=points,
                                              max_participation=max_participation, merge_gain=merge_gain)
        relabel_leaves(nodes, final, merged)
        final = merged
    return final, nodes, (A, S)


@dataclass(frozen=True)
class _Refinement:
    """What every node of one :func:`hierarchical_refinement` is refined with (its arguments)."""

    ops: ArapOperators
    points: np.ndarray
    U: np.ndarray
    lambda_max: float
    graph: sp.csr_matrix
    lengths: sp.csr_matrix
    max_depth: int
    min_points: int
    max_parts: int
    cluster_modes: int
    min_gain: float
    max_participation: float | None
    error_quantile: float


def _visit(r: _Refinement, nodes: list[Node], region: np.ndarray, parent: int | None, depth: int, Ar: np.ndarray,
           Sr: np.ndarray) -> list:
    """Visit a new node of the tree, the (N,) mask `region` with reduced matrices `Ar`, `Sr` (K, K):
    append it (and its subtree) to `nodes` and return the leaves under it, ``[(mask, A, S)]``."""
    node = Node(len(nodes), parent, depth, None, int(region.sum()))
    nodes.append(node)
    if depth >= r.max_depth or node.size < 2 * r.min_points:
        return [(region, Ar, Sr)]
    split = _split_node(r, node, region, Ar, Sr)
    if split is None:
        return [(region, Ar, Sr)]
    sub, Ac, Sc = split
    return [leaf for c in range(len(Ac)) for leaf in _visit(r, nodes, sub == c, node.id, depth + 1, Ac[c], Sc[c])]


def _split_node(r: _Refinement, node: Node, region: np.ndarray, Ar: np.ndarray, Sr: np.ndarray):
    """The split test of a node (Sec. 6.3): cluster its region with its own fields (:func:`refine_part`)
    and apply the stop rules; records the node's ``kappa1`` and ``gain``. Returns ``(sub, Ac, Sc)``,
    the (N,) labels 0..k-1 of the children (-1 outside) and their (k, K, K) reduced matrices, or None
    for a leaf."""
    # counts beyond what the part could hold at min_points each are not tried
    top = int(np.clip(node.size // (2 * r.min_points), 2, r.max_parts))
    sub, kappa1 = refine_part(r.ops, r.points, r.U, region, r.graph, r.lengths, max_parts=top,
                              cluster_modes=r.cluster_modes, stop=r.lambda_max, forms=(Ar, Sr),
                              max_participation=r.max_participation, iterations=4, restarts=False,
                              error_quantile=r.error_quantile)
    node.kappa1 = kappa1
    k = int(sub.max()) + 1 if (sub >= 0).any() else 0
    sizes = np.bincount(sub[sub >= 0], minlength=k)
    if kappa1 is None or kappa1 > r.lambda_max or k < 2 or sizes.min() < r.min_points:
        log.debug("hierarchy: node %d depth %d size %d kappa1 %s -> leaf", node.id, node.depth, node.size, kappa1)
        return None
    Ac, Sc = part_forms(r.ops, r.U, sub, k)
    # the children's kappa_1 with every field: a child is stiff only if none of its fields is soft
    node.gain = split_gain(r.points, region, sub, kappa1, [smallest_kappa(Ac[c], Sc[c]) for c in range(k)])
    log.debug("hierarchy: node %d depth %d size %d kappa1 %s gain %.3g -> %s", node.id, node.depth, node.size,
              kappa1, node.gain, "leaf" if node.gain < r.min_gain else f"{k} parts")
    if node.gain < r.min_gain:
        return None
    return sub, Ac, Sc


def _number_leaves(nodes: list[Node], leaves: list, n_points: int):
    """Number the `leaves` (``[(mask, A, S)]``, in the order of the tree's leaves) 0..L-1: set each leaf
    node's ``part`` and return the (n_points,) labels and the leaves' two (L, K, K) reduced matrices."""
    final = np.full(n_points, -1, np.int64)
    for part, (mask, _, _) in enumerate(leaves):
        final[mask] = part
    inner = {n.parent for n in nodes}
    for part, node in enumerate([n for n in nodes if n.id not in inner]):  # the leaves, in the order of `leaves`
        node.part = part
    A = np.array([Ar for _, Ar, _ in leaves])
    S = np.array([Sr for _, _, Sr in leaves])
    return final, A, S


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


def smallest_kappa(A: np.ndarray, S: np.ndarray) -> float | None:
    """``kappa_1`` of Eq. 13 for a region's reduced matrices, every field counted
    (None with fewer than two non-rigid fields)."""
    kappa = reduced_eigenproblem(A, S, vectors=False)
    return float(kappa[0]) if len(kappa) >= 2 else None


def split_gain(points: np.ndarray, region: np.ndarray, sub: np.ndarray, kappa1: float,
               child_kappa: list) -> float:
    """How much the split of `region` into the parts `sub` (0..k-1, -1 outside) stiffens it:
    ``max_c kappa_1(C) s(C) / (kappa_1(P) s(P))``, ``s`` the spread of a part's points
    (the trace of their covariance), so that shrinking a uniformly soft region,
    which raises ``kappa_1`` like ``1 / s``, gains about 1. A child with fewer
    than two non-rigid fields (`child_kappa` None) is rigid: infinite gain."""
    base = kappa1 * _spread(points, region)
    return float(max(np.inf if kc is None else kc * _spread(points, sub == c) / max(base, 1e-300)
                     for c, kc in enumerate(child_kappa)))


def _spread(points: np.ndarray, mask: np.ndarray) -> float:
    """The spread of the points in `mask`, the trace of their covariance: the scale
    that makes ``kappa_1 * s`` free of a region's size (:func:`split_gain`)."""
    return float(points[mask].var(axis=0).sum())


def _pair_gain(points: np.ndarray, labels: np.ndarray, i: int, j: int, ku: float, A: np.ndarray, S: np.ndarray,
               own: dict) -> float:
    """:func:`split_gain` of the union of parts i and j (``kappa_1`` `ku`) cut into
    i and j; `own` caches each part's ``kappa_1`` (a part's entry must go when it changes)."""
    for p in (i, j):
        if p not in own:
            own[p] = smallest_kappa(A[p], S[p])
    region = (labels == i) | (labels == j)
    sub = np.where(labels == i, 0, np.where(labels == j, 1, -1))
    return split_gain(points, region, sub, ku, [own[i], own[j]])


def merge_rigid_neighbours(ops: ArapOperators, U: np.ndarray, labels: np.ndarray, graph: sp.spmatrix,
                           lambda_max: float, *, forms: tuple[np.ndarray, np.ndarray] | None = None,
                           points: np.ndarray | None = None, max_participation: float | None = None,
                           merge_gain: float = 10.0):
    """Merge adjacent parts whose union would be a leaf of :func:`hierarchical_refinement`.

    The union of parts i and j is a leaf when its ``kappa_1`` exceeds
    `lambda_max` (Sec. 6.3) or, with `max_participation` and `points`, when
    its softest field not rigid on it (:func:`nonrigid_fields`) deforms more
    than that share of its points (the cut between them is no joint). With
    `points`, the pair whose cut stiffens least (:func:`split_gain` of the
    union into i and j) goes first; otherwise the most rigid union. Then the
    unions are tested again, until none passes.

    With `points`, a pair whose cut stiffens the union by `merge_gain` or
    more is a joint and stays cut, whatever the tests above say: a union of
    many parts bends all along (docs/DESIGN.md, "Hierarchical refinement's stops").
    The reduced matrices of a union are the sums of its parts' (:func:`part_forms`), so
    ``kappa_1`` and the gain are K x K eigenproblems; the participation needs the union's
    softest field, so it is computed only for the pairs ahead of the merge chosen.

    Parameters
    ----------
    labels : (N,) int64   parts 0..J-1 (-1 for none)
    graph : (N, N) sparse   neighbourhood graph
    forms : two (J, K, K) arrays or None   the parts' reduced matrices, if known
    points : (N, 3) float64 or None

    Returns ``(labels, A, S)``: labels ``0..L-1`` in the order of the input's
    and the merged parts' reduced matrices.
    """
    labels = labels.copy()
    J = int(labels.max()) + 1
    A, S = part_forms(ops, U, labels, J) if forms is None else (forms[0].copy(), forms[1].copy())
    g = sp.coo_matrix(graph)
    own: dict = {}  # kappa_1 of each part, until it changes
    known: dict = {}  # the test of the union of a pair, until one of them changes
    while True:
        pairs = [tuple(p) for p in label_pairs(labels, g.row, g.col).tolist()]
        for p in pairs:
            if p not in known:
                known[p] = _union_test(points, labels, *p, A, S, own, lambda_max, merge_gain, max_participation)
        best = _first_merge(ops, points, U, labels, A, S, pairs, known, max_participation)
        if best is None:
            break
        i, j = best
        log.debug("hierarchy: merge parts %d and %d (kappa1 %.3g, lambda %.3g, gain %.3g)", i, j, known[i, j][0],
                  lambda_max, known[i, j][1])
        labels[labels == j] = i
        A[i] += A[j]
        S[i] += S[j]
        own.pop(i, None)
        known = {p: v for p, v in known.items() if i not in p and j not in p}
    out = np.full(len(labels), -1, np.int64)
    ok = labels >= 0
    kept, out[ok] = np.unique(labels[ok], return_inverse=True)
    return out, A[kept], S[kept]


def _union_test(points: np.ndarray | None, labels: np.ndarray, i: int, j: int, A: np.ndarray, S: np.ndarray,
                own: dict, lambda_max: float, merge_gain: float, max_participation: float | None):
    """The merge test of parts i and j but their participation (:func:`merge_rigid_neighbours`):
    ``(kappa_1 of the union, its gain, whether the union is a leaf)``, None for the last when only the
    participation of its softest field can tell (:func:`_participates`)."""
    ku = smallest_kappa(A[i] + A[j], S[i] + S[j])
    if ku is None:
        return None, np.inf, False  # fewer than two non-rigid fields: left alone
    if points is None:  # the most rigid union first
        return ku, -ku, ku > lambda_max
    gain = _pair_gain(points, labels, i, j, ku, A, S, own)
    if gain >= merge_gain:
        return ku, gain, False  # the cut between them stiffens both: a joint
    if ku > lambda_max or max_participation is None:
        return ku, gain, ku > lambda_max
    return ku, gain, None


def _first_merge(ops: ArapOperators, points: np.ndarray | None, U: np.ndarray, labels: np.ndarray, A: np.ndarray,
                 S: np.ndarray, pairs: list, known: dict, max_participation: float | None):
    """The pair that merges: the passing one of least gain among `pairs` (tests in `known`, completed
    in place), or None. The costly participation is computed only for the pairs ahead of it."""
    for _, p in sorted((known[p][1], p) for p in pairs if known[p][2] is not False):
        if known[p][2] is None:
            known[p] = (*known[p][:2], _participates(ops, points, U, labels, *p, A, S, max_participation))
        if known[p][2]:
            return p
    return None


def _participates(ops: ArapOperators, points: np.ndarray, U: np.ndarray, labels: np.ndarray, i: int, j: int,
                  A: np.ndarray, S: np.ndarray, max_participation: float) -> bool:
    """Whether the softest field not rigid on the union of parts i and j bends it all along."""
    share = softest_participation(ops, points, U, (labels == i) | (labels == j), A[i] + A[j], S[i] + S[j],
                                  n_fields=8)
    return share is not None and share > max_participation


def settle_count(ops: ArapOperators, points: np.ndarray, U: np.ndarray, labels: np.ndarray, graph: sp.csr_matrix,
                 lengths: sp.csr_matrix, n_parts: int, *, forms: tuple[np.ndarray, np.ndarray] | None = None,
                 nodes: list[Node] | None = None, cluster_modes: int = 20, min_points: int = 60):
    """Merge or split the hierarchy's leaves until there are `n_parts` (not in the
    paper: the user's part count, which the hierarchy alone would not keep;
    docs/DESIGN.md, "A part count you give is the result's count").

    Too many parts: the adjacent pair whose cut stiffens their union least
    (:func:`split_gain`; a union with fewer than two non-rigid fields, which
    moves rigidly, first) is merged, one pair at a time. Too few: the softest
    part, by its scale-free stiffness ``kappa_1 * s`` (:func:`split_gain`),
    is split in two by :func:`refine_part`; a part that will not split (its
    clustering keeps it whole, or a half would hold fewer than `min_points`)
    is passed over for the next softest. Pieces of the shape that touch no
    other part are never merged, so the count can stay above `n_parts`;
    when no part splits it stays below (both logged).

    `nodes`, the hierarchy's tree, follows: merged leaves share a part, and
    the halves of a split become children of the leaf that held the part.
    A part held by several merged leaves gets a new root node of its own
    size for its halves, and those leaves become inner nodes without
    children (``part`` -1): their points went to that node.

    Returns ``(labels, A, S)``: labels ``0..n-1`` (a merge moves the last
    id into the freed one; a split's second half takes a new last id) and
    the parts' reduced matrices.
    """
    labels = labels.copy()
    J = int(labels.max()) + 1
    A, S = part_forms(ops, U, labels, J) if forms is None else (forms[0].copy(), forms[1].copy())
    if J > n_parts:
        labels, A, S = _merge_to_count(points, labels, graph, A, S, J, n_parts, nodes)
    elif J < n_parts:
        labels, A, S = _split_to_count(ops, points, U, labels, graph, lengths, A, S, J, n_parts, nodes,
                                       cluster_modes, min_points)
    return labels, A, S


def _merge_to_count(points: np.ndarray, labels: np.ndarray, graph: sp.spmatrix, A: np.ndarray, S: np.ndarray,
                    J: int, n_parts: int, nodes: list[Node] | None):
    """:func:`settle_count`'s merges: while there are more than `n_parts` of the `J` parts, merge the adjacent
    pair of least gain and move the last id into the freed one. Returns ``(labels, A, S)``; `labels` changes
    in place."""
    g = sp.coo_matrix(graph)
    while J > n_parts:
        pairs = [tuple(p) for p in label_pairs(labels, g.row, g.col).tolist()]
        if not pairs:
            log.warning("hierarchy: %d parts, no two adjacent: %d asked", J, n_parts)
            break
        own: dict = {}
        gains = {(i, j): _merge_cost(points, labels, i, j, A, S, own) for i, j in pairs}
        i, j = min(pairs, key=lambda p: (gains[p], p))
        log.debug("hierarchy: to %d parts, merge %d and %d (gain %.3g)", n_parts, i, j, gains[i, j])
        old = labels.copy()
        labels[labels == j] = i
        labels[labels == J - 1] = j  # the last id fills the gap
        A[i] += A[j]
        S[i] += S[j]
        A[j], S[j] = A[J - 1], S[J - 1]
        A, S = A[: J - 1], S[: J - 1]
        J -= 1
        if nodes is not None:
            relabel_leaves(nodes, old, labels)
    return labels, A, S


def _merge_cost(points: np.ndarray, labels: np.ndarray, i: int, j: int, A: np.ndarray, S: np.ndarray,
                own: dict) -> float:
    """The gain of the cut between parts i and j (:func:`_pair_gain`); 0 for a union with fewer
    than two non-rigid fields, which moves rigidly."""
    ku = smallest_kappa(A[i] + A[j], S[i] + S[j])
    return 0.0 if ku is None else _pair_gain(points, labels, i, j, ku, A, S, own)


def _split_to_count(ops: ArapOperators, points: np.ndarray, U: np.ndarray, labels: np.ndarray, graph: sp.csr_matrix,
                    lengths: sp.csr_matrix, A: np.ndarray, S: np.ndarray, J: int, n_parts: int,
                    nodes: list[Node] | None, cluster_modes: int, min_points: int):
    """:func:`settle_count`'s splits: while there are fewer than `n_parts` of the `J` parts, split the softest
    part that splits in two (:func:`_split_softest`); the second half takes a new last id. Returns
    ``(labels, A, S)``; `labels` changes in place."""
    whole: set = set()  # parts that would not split
    while J < n_parts:
        split = _split_softest(ops, points, U, labels, graph, lengths, A, S, J, whole, cluster_modes, min_points)
        if split is None:
            log.warning("hierarchy: %d parts, %d asked: no part splits further into halves of %d points or more "
                        "(--no-hierarchy keeps Sec. 5's count)", J, n_parts, min_points)
            break
        p, sub, sizes = split
        log.debug("hierarchy: to %d parts, split %d (%d + %d points)", n_parts, p, *sizes)
        size = int((labels == p).sum())
        Ac, Sc = part_forms(ops, U, sub, 2)
        labels[sub == 1] = J
        A = np.concatenate([A, Ac[1:]])
        S = np.concatenate([S, Sc[1:]])
        A[p], S[p] = Ac[0], Sc[0]
        if nodes is not None:
            _record_split(nodes, p, J, sub, size)
        J += 1
    return labels, A, S


def _split_softest(ops: ArapOperators, points: np.ndarray, U: np.ndarray, labels: np.ndarray, graph: sp.csr_matrix,
                   lengths: sp.csr_matrix, A: np.ndarray, S: np.ndarray, J: int, whole: set, cluster_modes: int,
                   min_points: int):
    """The softest of the `J` parts by ``kappa_1 * s`` (:func:`split_gain`) that :func:`refine_part` splits into
    two halves of `min_points` or more: ``(part, sub, sizes)``, or None. Parts that do not split join `whole`."""
    kappa = [smallest_kappa(A[p], S[p]) for p in range(J)]
    soft = [np.inf if kp is None else kp * _spread(points, labels == p) for p, kp in enumerate(kappa)]
    for p in sorted(range(J), key=lambda p: (soft[p], p)):
        region = labels == p
        if p in whole or region.sum() < 2 * min_points:
            continue
        sub, _ = refine_part(ops, points, U, region, graph, lengths, n_parts=2, cluster_modes=cluster_modes,
                             forms=(A[p], S[p]), iterations=4, restarts=False)
        sizes = np.bincount(sub[sub >= 0], minlength=2)
        if len(sizes) == 2 and sizes.min() >= min_points:
            return p, sub, sizes
        whole.add(p)  # unchanged until the end: not tried again
    return None


def _record_split(nodes: list[Node], p: int, new: int, sub: np.ndarray, size: int) -> None:
    """The tree after part `p` (of `size` points) split into `p` and `new` (`sub` 0 and 1): the halves
    become children of the leaf that held `p`, or of a new root for the union of merged leaves."""
    holders = [n for n in nodes if n.part == p]
    for n in holders:
        n.part = -1
    if len(holders) == 1:
        top = holders[0]
    else:  # merged leaves: a node for their union holds the halves
        top = Node(len(nodes), None, 0, None, size)
        nodes.append(top)
    for c, part in ((0, p), (1, new)):
        nodes.append(Node(len(nodes), top.id, top.depth + 1, None, int((sub == c).sum()), part=part))
