"""Skeleton structure (Sec. 7.2, Eq. 16) and the joint hierarchy of a rig.

Parts that share a boundary are neighbours in the patch graph; each edge is
weighted by

    Eq. 16:  w(P_j, P_k) = ( sum_i w(P_j, p_i) w(P_k, p_i) )^-1,

so parts whose association weights overlap most are the cheapest to connect,
and the joint structure is the minimum spanning tree of that graph. Nodes sit
at the barycentres of the parts' kernels, joints at the barycentres of the
boundary curves between connected parts (the midpoints of the graph edges
that cross from one part to the other).

For a rig the tree is rooted at its mass centroid: the part whose removal
leaves the lightest heaviest branch, counting each part's points. That is the
body of an animal or the torso of a character, where animators put the root,
even when a head or a thigh is as large as the torso; on a chain it is the
middle segment. Joint ``j``
belongs to bone region ``j`` (a part, or a limb's root inside a part:
:mod:`modalparts.rigging.roots`): its head is where region ``j`` meets its parent (a root's
head is its node), its tail is its only child's head, its node when it has
several children, or for a leaf the centre of its tip (the cap one joint
radius deep at its far end, :func:`_tip_centres`).
A patch graph in several components (a shape of several pieces) is a forest:
each component gets its own root, its mass centroid by the same rule, and no
bone crosses the empty space between components; ``root`` is the largest
component's (by points), ``roots`` lists them all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

__all__ = ["Skeleton", "skeleton"]


@dataclass(frozen=True, eq=False)
class Skeleton:
    """The rig of a decomposition.

    Attributes
    ----------
    parents : (J,) int64   parent joint of each part's joint, -1 for a root (one per piece)
    root : int   the main root: the largest piece's
    heads : (J, 3) float64   joint positions (where a part meets its parent)
    tails : (J, 3) float64   bone ends
    nodes : (J, 3) float64   kernel barycentres (the paper's MST nodes)
    edges : (E, 2) int64   the minimum spanning tree (Eq. 16), parent first
    edge_weights : (E,) float64   their Eq. 16 weights
    parts : (J,) int64 or None   the part each joint's bone lies in (:mod:`modalparts.rigging.roots`:
        a part may hold the root of a limb as a bone of its own); None: joint j is part j's
    """

    parents: np.ndarray
    root: int
    heads: np.ndarray
    tails: np.ndarray
    nodes: np.ndarray
    edges: np.ndarray
    edge_weights: np.ndarray
    parts: np.ndarray | None = None

    @property
    def part_of(self) -> np.ndarray:
        """The part of each joint, ``(J,)`` int64."""
        return np.arange(len(self.parents)) if self.parts is None else np.asarray(self.parts, np.int64)

    @property
    def own_joints(self) -> np.ndarray:
        """The joint of each part's own bone (its first joint; the limb roots it holds come after), ``(K,)`` int64."""
        return np.unique(self.part_of, return_index=True)[1]

    @property
    def names(self) -> list[str]:
        """``part_k`` for part k's first joint, ``part_k_1``, ``part_k_2`` ... for the limb roots it holds."""
        seen: dict[int, int] = {}
        out = []
        for p in self.part_of.tolist():
            n = seen.get(p, 0)
            seen[p] = n + 1
            out.append(f"part_{p}" if n == 0 else f"part_{p}_{n}")
        return out

    @property
    def roots(self) -> tuple:
        """Every joint without a parent (one per piece), `root` first."""
        return (int(self.root), *(int(r) for r in np.flatnonzero(self.parents < 0) if r != self.root))

    def as_dict(self, names=None) -> dict:
        """The ``skeleton.json`` content: joints with name, position, parent, part and tail, the main root and
        every root."""
        J = len(self.parents)
        names = names or self.names
        part = self.part_of
        joints = [
            {
                "name": names[j],
                "position": [float(v) for v in self.heads[j]],
                "parent": None if self.parents[j] < 0 else int(self.parents[j]),
                "part": int(part[j]),
                "tail": [float(v) for v in self.tails[j]],
                "node": [float(v) for v in self.nodes[j]],
            }
            for j in range(J)
        ]
        return {
            "joints": joints,
            "root": int(self.root),
            "roots": list(self.roots),
            "mst": [{"parts": [int(a), int(b)], "weight": float(w)}
                    for (a, b), w in zip(self.edges, self.edge_weights, strict=True)],
        }


def _tree_centroid(T: sp.csr_matrix, start: int, size: np.ndarray) -> int:
    """The node of `start`'s tree whose removal leaves the lightest heaviest
    branch (branch weight = points of its parts); ties go to the larger part."""
    order, pred = csgraph.breadth_first_order(T, start, directed=False)
    sub = size.astype(float).copy()
    for v in order[:0:-1]:  # children before parents: subtree masses
        sub[pred[v]] += sub[v]
    total = sub[start]
    heaviest = total - sub  # the branch above each node
    for v in order[1:]:
        heaviest[pred[v]] = max(heaviest[pred[v]], sub[v])
    cand = order[np.argsort(heaviest[order], kind="stable")]
    best = cand[heaviest[cand] <= heaviest[cand[0]] * (1 + 1e-9)]
    return int(best[np.argmax(size[best])])


def _barycentres(points: np.ndarray, labels: np.ndarray, mask: np.ndarray, J: int):
    """Per part (labels 0..J-1), the barycentre of its points in `mask` and their
    count: ``((J, 3), (J,))``; a part with none gets the origin and count 0."""
    cnt = np.bincount(labels[mask], minlength=J)
    sums = np.stack([np.bincount(labels[mask], weights=points[mask, c], minlength=J) for c in range(3)], axis=1)
    return sums / np.maximum(cnt, 1)[:, None], cnt


def _tip_centres(points: np.ndarray, labels: np.ndarray, heads: np.ndarray, parents: np.ndarray,
                 g: sp.coo_matrix) -> np.ndarray:
    """The centre of each part's tip, ``(J, 3)``: the barycentre of its points
    within ``rho`` of its farthest extent from its head, ``rho`` the joint
    ring's radius (the mean distance from the head of the part's points that
    touch its parent; 0 for a part without one, whose tip is then its
    farthest point), at most the reach less ``rho`` (a stub shorter than two
    radii would take in its ring and end at its middle). For a limb that is
    the cap at its end, and its centre lies on the limb's axis, inside, where
    a rigger ends the bone: the farthest point itself is on the surface, off
    the axis."""
    J = len(heads)
    r = np.linalg.norm(points - heads[labels], axis=1)
    rows, cols = g.row, g.col
    on_ring = np.zeros(len(points), bool)
    has_parent = parents[labels[rows]] >= 0
    on_ring[rows[has_parent & (labels[cols] == parents[labels[rows]])]] = True
    cnt = np.bincount(labels[on_ring], minlength=J)
    rho = np.bincount(labels[on_ring], weights=r[on_ring], minlength=J) / np.maximum(cnt, 1)
    reach = np.zeros(J)
    np.maximum.at(reach, labels, r)
    depth = np.clip(np.minimum(rho, reach - rho), 0.0, None)  # a stub shorter than two radii: not its ring
    return _barycentres(points, labels, r >= reach[labels] - depth[labels], J)[0]


def _patch_tree(points: np.ndarray, labels: np.ndarray, weights: np.ndarray, g: sp.coo_matrix, J: int, bonds,
                closed=None):
    """The patch graph (parts adjacent along `g`) and its minimum spanning tree under Eq. 16:
    ``(T (J, J) symmetric, ea, eb, ew (E,) the adjacent pairs and their weights, bary (E, 3)
    the barycentres of their boundaries)``; the pairs of `bonds` cost less than any other, and the
    other pairs of a `closed` part more than any other."""
    a, b = labels[g.row], labels[g.col]
    cross = a < b
    mid = 0.5 * (points[g.row[cross]] + points[g.col[cross]])
    ukey, inv = np.unique(a[cross] * J + b[cross], return_inverse=True)
    inv = inv.ravel()
    bsum = np.zeros((len(ukey), 3))
    np.add.at(bsum, inv, mid)
    bary = bsum / np.bincount(inv, minlength=len(ukey))[:, None]
    ea, eb = ukey // J, ukey % J
    overlap = np.einsum("nj,nj->j", weights[:, ea], weights[:, eb]) if len(ukey) else np.zeros(0)
    # Eq. 16; a pair whose weights never overlap is still adjacent, at a large cost
    ew = 1.0 / np.maximum(overlap, 1e-12 * max(float(overlap.max(initial=0.0)), 1e-300))
    if bonds is not None and len(bonds) and len(ukey):
        pairs = np.sort(np.asarray(bonds, np.int64).reshape(-1, 2), axis=1)
        bonded = np.isin(ukey, pairs[:, 0] * J + pairs[:, 1])
        if closed is not None:  # taken only where nothing else joins the tree
            ew[(np.isin(ea, closed) | np.isin(eb, closed)) & ~bonded] = 1e9 * ew.max()
        ew[bonded] = 1e-9 * ew.min()
    T = csgraph.minimum_spanning_tree(sp.coo_matrix((ew, (ea, eb)), shape=(J, J)).tocsr())
    return (T + T.T).tocsr(), ea, eb, ew, bary


def skeleton(points: np.ndarray, labels: np.ndarray, weights: np.ndarray, kernel: np.ndarray,
             graph: sp.spmatrix, *, bonds: np.ndarray | None = None, closed: np.ndarray | None = None) -> Skeleton:
    """Patch graph, its MST (Eq. 16) and the joint hierarchy.

    Parameters
    ----------
    points : (N, 3) float64
    labels : (N,) int64   parts 0..J-1
    weights : (N, J) float64   association weights (Sec. 7.1)
    kernel : (N,) int64   part whose kernel holds the point, -1 if none (Sec. 6.2)
    graph : (N, N) sparse   neighbourhood graph
    bonds : (P, 2) int64 or None   adjacent parts the tree must join (a limb root's to its part and
        its limb, :func:`modalparts.rigging.roots.root_bonds`): their edges go first
    closed : (R,) int64 or None   parts joined only by their `bonds` where the tree allows (the limb
        roots: body, root, limb, and nothing else hangs from a root)

    Returns
    -------
    Skeleton
    """
    points = np.asarray(points, np.float64)
    labels = np.asarray(labels)
    J = int(labels.max()) + 1
    size = np.bincount(labels, minlength=J)
    # nodes: kernel barycentres (the part's barycentre if its kernel is empty)
    nodes, cnt = _barycentres(points, labels, kernel == labels, J)
    empty = cnt == 0
    nodes[empty] = _barycentres(points, labels, np.ones(len(labels), bool), J)[0][empty]
    g = sp.coo_matrix(graph)
    T, ea, eb, ew, bary = _patch_tree(points, labels, weights, g, J, bonds, closed)
    joint_at = {(int(x), int(y)): bary[i] for i, (x, y) in enumerate(zip(ea, eb, strict=True))}
    # roots: the mass centroid of each component's tree (a forest: one root per piece); the largest's is the main
    n_comp, comp = csgraph.connected_components(T, directed=False)
    main = np.bincount(comp, weights=size).argmax()
    comp_roots = [_tree_centroid(T, int(np.flatnonzero(comp == c)[0]), size)
                  for c in [main, *(c for c in range(n_comp) if c != main)]]
    root = comp_roots[0]
    parents = np.full(J, -1, np.int64)
    heads = nodes.copy()
    order_all = []
    for r in comp_roots:
        order, pred = csgraph.breadth_first_order(T, r, directed=False)
        order_all.extend(order.tolist())
        for j in order[1:]:
            p = int(pred[j])
            parents[j] = p
            heads[j] = joint_at[(min(p, j), max(p, j))]
    # tails
    children = [[] for _ in range(J)]
    for j in range(J):
        if parents[j] >= 0:
            children[parents[j]].append(j)
    tails = nodes.copy()
    tips = _tip_centres(points, labels, heads, parents, g)
    for j in range(J):
        if len(children[j]) == 1:
            tails[j] = heads[children[j][0]]
        elif not children[j]:
            tails[j] = tips[j]
        if np.linalg.norm(tails[j] - heads[j]) < 1e-9 * (np.ptp(points, axis=0).max() or 1.0):
            tails[j] = heads[j] + np.array([0.0, 0.0, 1e-3 * (np.ptp(points, axis=0).max() or 1.0)])
    edges = np.array([[parents[j], j] for j in order_all if parents[j] >= 0], np.int64).reshape(-1, 2)
    wmap = {(int(x), int(y)): w for x, y, w in zip(ea, eb, ew, strict=True)}
    edge_w = np.array([wmap[(min(p, c), max(p, c))] for p, c in edges], np.float64)
    return Skeleton(parents, root, heads, tails, nodes, edges, edge_w)
