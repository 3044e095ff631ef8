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
:func:`hierarchical_refinement` says why.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .articulation import eigen_groups, group_end, participation
from .clustering import cluster, label_pairs
from .energy import ArapOperators, local_rigidity
from .local_modes import LocalFields, local_fields, part_forms, reduced_eigenproblem, region_fields
from .rigid_fit import fit_data, nonrigid_fraction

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
    (:func:`modalparts.rigid_fit.nonrigid_fraction`) are dropped: a
    combination of global modes can move the region rigidly and put its
    deformation just outside, so that its energy in ``H_I`` comes only from
    the edges that leave the region; it says nothing about a partition of
    the region (the relative cut of :mod:`modalparts.local_modes` misses
    them: on PSB's teddy the body's softest fields, at 0.004-0.07
    ``lambda_1``, were such, and so were the four at 0.3-1.2 ``lambda_1`` of
    the horse's part holding its legs, and the limb star's body's). With
    `stop`, a region whose ``kappa1`` exceeds it is returned whole; so is,
    with `max_participation`, a region whose softest field deforms more than
    that share of its points (:func:`modalparts.articulation.participation`:
    it bends the region all along, there is no joint to cut). `forms`: the
    region's ``(U^T H_I U, U^T S_I U)`` if known (:func:`part_forms`).
    `iterations`, `restarts` and `error_quantile` go to
    :func:`modalparts.clustering.cluster`."""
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
    # a region's split has its own tests (the gain, the participation): no knee rule here (with it,
    # PSB 1 as a cloud lost a split and scored 0.163 against the humans instead of 0.111)
    cl = cluster(data, rig, graph, lengths, n_parts=n_parts, max_parts=max_parts, allowed=region,
                 iterations=iterations, restarts=restarts, error_quantile=error_quantile, min_knee=None)
    return cl.labels, kappa1


def nonrigid_fields(ops: ArapOperators, points: np.ndarray, U: np.ndarray, region: np.ndarray, A: np.ndarray,
                    S: np.ndarray, *, n_fields: int, rigid_share: float = 0.02) -> LocalFields:
    """:func:`modalparts.local_modes.local_fields` of the region without the fields rigid on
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
    explains up to `rigid_share` of their norm there (:func:`modalparts.rigid_fit.nonrigid_fraction`;
    with `groups`, a degenerate eigenspace's fields are kept or dropped together)."""
    idx = np.flatnonzero(region)
    K = Z.shape[1]
    return nonrigid_fraction(points[idx], Z.reshape(-1, 3, K)[idx].reshape(-1, K), groups) >= rigid_share


def softest_participation(ops: ArapOperators, points: np.ndarray, U: np.ndarray, region: np.ndarray, A: np.ndarray,
                          S: np.ndarray, *, n_fields: int, rigid_share: float = 0.02) -> float | None:
    """:func:`modalparts.articulation.participation` on the region of its softest field
    not rigid on it, among its `n_fields` softest (None if all are rigid):
    what :func:`nonrigid_fields` and its first field's rigidity would give,
    without the other fields' rigidity and articulation weights."""
    kappa, X = reduced_eigenproblem(A, S)
    if not len(kappa):
        return None
    m = group_end(kappa, n_fields)
    Z = region_fields(ops, U, region, X[:, :m])
    g = eigen_groups(kappa[:m])
    kept = np.flatnonzero(_nonrigid_on(points, Z, region, rigid_share, g))
    if not len(kept):
        return None
    first = kept[g[kept] == g[kept[0]]]  # the softest kept field's eigenspace
    E = local_rigidity(ops, Z[:, first], mask=region)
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

    Besides the paper's stop (``kappa_1 > lambda_Nt``), two tests, not in the
    paper, each measured:

    - *Joint*: a part whose softest field deforms more than `max_participation`
      of its points (:func:`modalparts.articulation.participation`) is a leaf:
      that field bends the part all along. Fields rigid on the part are
      dropped first (:func:`refine_part`). The halves of a test capsule read
      0.74-0.75; parts cut at joints 0.20-0.59 (the cow's body 0.20, PSB 1's
      torso 0.43, its legs at the knees 0.58).
    - *Gain*: a split is kept only if it stiffens: its :func:`split_gain`,
      the largest ratio of a child's scale-free stiffness ``kappa_1 * s``
      (``s`` the spread of the points, the trace of their covariance) to the
      parent's, reaches `min_gain`. ``kappa_1`` of a uniformly soft region
      grows as the region shrinks, until it passes ``lambda_Nt``, while
      ``kappa_1 * s`` stays near; a cut at an articulation makes it jump
      (40-170 where the teddy's and the hand's limbs come off, 0.2-1.9 where
      their bodies were sliced).

    With the paper's stop alone, soft bodies were cut down to a fixed
    fraction of the shape's size (PSB 161, the teddy, went from 7 parts to
    41, 181 from 6 to 27, 381 from 6 to 30) and capsules were halved.
    `max_parts` is 10 so that a body with many limbs can lose them all in one
    split (with 6 the cow's first split was front against back). Measured on
    the 9 PSB models (``benchmarks/psb.py``, mean 1 - RI; docs/EXPERIMENTS.md
    has the rules tried on the way): the paper's stop 0.173, these tests
    0.147, with the merge bound below 0.143, the automatic count without the
    hierarchy 0.160.

    With `merge`, adjacent leaves whose union would itself be a leaf and
    whose cut stiffens them by less than `merge_gain`
    (:func:`merge_rigid_neighbours`) are merged. Refinement alone only
    splits, so a start with too many parts stays too fine: the paper's claim
    that the hierarchy converges to one result from 5 or from 12 initial
    parts (Fig. 8b) needs both directions (``benchmarks/count_independence.py``).

    `forms` are the input parts' reduced matrices (:func:`part_forms`), if
    known; each split forms its children's in one pass over its points.

    A part's clustering runs 4 Lloyd iterations per count and one start
    (the top level: 8 and two, :func:`modalparts.clustering.cluster`); the
    merge and the second boundary pass settle what they leave. Measured:
    boundary optimization plus hierarchy from 5 initial parts 3.0 -> 2.0 s
    on the horse, 1.5 -> 1.0 s on PSB 1; PSB 0.1437 -> 0.1434; 5 against 12
    initial parts 0.026 / 0.027 -> 0.027 / 0.030.

    A part's count is chosen on the `error_quantile` quantile of the local
    errors (:func:`modalparts.clustering.cluster`), 0.97 where the whole
    shape's takes 0.99: a noisy part's highest errors are noise, not its
    joints. Measured, PSB 1 with 1% noise against its clean result (the
    torso's split at 0.99 put the pelvis and both hips in one leaf) and the
    horse's and PSB 1's results from 5 against 12 initial parts: 0.99 gave
    0.120 and 0.027 / 0.030; 0.98 0.017 and 0.027 / 0.033; 0.97 0.024 and
    0.017 / 0.021; 0.96 0.024 and 0.026 / 0.010; but 0.95 and 0.985 each
    broke the horse (0.079, 0.078) and 0.985 PSB 1 (0.119), as did a
    quantile scaled to leave out as many points as the whole shape's. The
    PSB mean stays 0.1436 (0.1434 at 0.99).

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
                                  cluster_modes=cluster_modes, stop=lambda_max, forms=(Ar, Sr),
                                  max_participation=max_participation, iterations=4, restarts=False,
                                  error_quantile=error_quantile)
        node.kappa1 = kappa1
        k = int(sub.max()) + 1 if (sub >= 0).any() else 0
        sizes = np.bincount(sub[sub >= 0], minlength=k)
        if kappa1 is None or kappa1 > lambda_max or k < 2 or sizes.min() < min_points:
            log.debug("hierarchy: node %d depth %d size %d kappa1 %s -> leaf", node.id, depth, node.size, kappa1)
            return [(region, Ar, Sr)]
        Ac, Sc = part_forms(ops, U, sub, k)
        # the children's kappa_1 with every field: a child is stiff only if none of its fields is soft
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
        merged, A, S = merge_rigid_neighbours(ops, U, final, graph, lambda_max, forms=(A, S), points=points,
                                              max_participation=max_participation, merge_gain=merge_gain)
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
    than that share of its points (the cut between them
    is no joint: 0.74 across the halves of a test capsule, 0.46-0.50 across
    the capsules' joints). With `points`, the pair whose cut stiffens least
    (:func:`split_gain` of the union into i and j) goes first; otherwise the
    most rigid union. Then the unions are tested again, until none passes.

    With `points`, a pair whose cut stiffens the union by `merge_gain` or
    more is a joint and stays cut, whatever the tests above say: a union of
    many parts bends all along. Without this bound PSB 1 with 0.5% noise
    merged its torso, arms and head (unions at ``kappa_1`` 0.001-0.003
    ``lambda_max``, gains 280-1200) and scored 0.19 against its clean result,
    PSB 201 resampled fell from 5 parts to 2 (0.38), and PSB 1 as a cloud
    scored 0.24 against the humans (mesh 0.095). The merges of clean results
    gain 0.74-0.85, those of a test capsule's halves up to 5.3, so a lower
    bound (3 was tried) keeps halved capsules. The gain alone is no
    merge test: the pairs of a good split into many parts can each gain
    little. The reduced matrices of a union are the sums of
    its parts' (:func:`part_forms`), so ``kappa_1`` and the gain are K x K
    eigenproblems; the participation needs the union's softest field
    (:func:`softest_participation`), so it is computed only for the pairs
    whose gain is at most that of the merge chosen. Measured on PSB 1 from 5
    initial parts: 9 participations instead of 62, the merge 0.31 -> 0.18 s.
    `forms`: the parts' reduced matrices, if known.
    Returns ``(labels, A, S)``: labels ``0..L-1`` in the order of the input's
    and the merged parts' reduced matrices.
    """
    labels = labels.copy()
    J = int(labels.max()) + 1
    A, S = part_forms(ops, U, labels, J) if forms is None else (forms[0].copy(), forms[1].copy())
    g = sp.coo_matrix(graph)
    own: dict = {}  # kappa_1 of each part, until it changes

    def union_test(i, j):
        """(kappa_1 of the union, its gain, whether the union is a leaf: None if
        only the participation of its softest field can tell, :func:`participates`)."""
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

    def participates(i, j):
        """Whether the union's softest field not rigid on it bends it all along."""
        share = softest_participation(ops, points, U, (labels == i) | (labels == j), A[i] + A[j], S[i] + S[j],
                                      n_fields=8)
        return share is not None and share > max_participation

    known: dict = {}  # the test of the union of a pair, until one of them changes
    while True:
        pairs = [tuple(p) for p in label_pairs(labels, g.row, g.col).tolist()]
        for p in pairs:
            if p not in known:
                known[p] = union_test(*p)
        # the pair that merges is the passing one of least gain: the costly
        # participation is computed only for the pairs ahead of it
        best = None
        for _, p in sorted((known[p][1], p) for p in pairs if known[p][2] is not False):
            if known[p][2] is None:
                known[p] = (*known[p][:2], participates(*p))
            if known[p][2]:
                best = p
                break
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


def settle_count(ops: ArapOperators, points: np.ndarray, U: np.ndarray, labels: np.ndarray, graph: sp.csr_matrix,
                 lengths: sp.csr_matrix, n_parts: int, *, forms: tuple[np.ndarray, np.ndarray] | None = None,
                 nodes: list[Node] | None = None, cluster_modes: int = 20, min_points: int = 60):
    """Merge or split the hierarchy's leaves until there are `n_parts` (not in the
    paper: the user's part count, which the hierarchy alone would not keep).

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
    g = sp.coo_matrix(graph)
    own: dict = {}
    gains: dict = {}
    while J > n_parts:
        pairs = [tuple(p) for p in label_pairs(labels, g.row, g.col).tolist()]
        if not pairs:
            log.warning("hierarchy: %d parts, no two adjacent: %d asked", J, n_parts)
            break
        for i, j in pairs:
            if (i, j) not in gains:
                ku = smallest_kappa(A[i] + A[j], S[i] + S[j])
                gains[i, j] = 0.0 if ku is None else _pair_gain(points, labels, i, j, ku, A, S, own)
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
        own, gains = {}, {}
    whole: set = set()  # parts that would not split
    while J < n_parts:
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
                break
            whole.add(p)  # unchanged until the end: not tried again
        else:
            log.warning("hierarchy: %d parts, %d asked: no part splits further into halves of %d points or more "
                        "(--no-hierarchy keeps Sec. 5's count)", J, n_parts, min_points)
            break
        log.debug("hierarchy: to %d parts, split %d (%d + %d points)", n_parts, p, *sizes)
        Ac, Sc = part_forms(ops, U, sub, 2)
        labels[sub == 1] = J
        A = np.concatenate([A, Ac[1:]])
        S = np.concatenate([S, Sc[1:]])
        A[p], S[p] = Ac[0], Sc[0]
        if nodes is not None:
            holders = [n for n in nodes if n.part == p]
            for n in holders:
                n.part = -1
            if len(holders) == 1:
                top = holders[0]
            else:  # merged leaves: a node for their union holds the halves
                top = Node(len(nodes), None, 0, None, int(region.sum()))
                nodes.append(top)
            for c, part in ((0, p), (1, J)):
                nodes.append(Node(len(nodes), top.id, top.depth + 1, None, int((sub == c).sum()), part=part))
        J += 1
    return labels, A, S
