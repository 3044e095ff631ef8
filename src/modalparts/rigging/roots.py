"""Joints where a limb leaves a thicker part (not in the paper).

A part boundary is where the shape bends, but a part may hold more than one
place where it bends: the parts of a quadruped's body end at the knees, and
its upper legs, which swing at the hip, stay in the body's part. A rig with one
bone per part then cannot swing a leg from the body. So the rig gets one more
bone in a part B for each neighbour L that leaves it through a neck: when both
L's median local thickness (:mod:`modalparts.segmentation.thickness`) and the
thickness along the boundary of B with L are at least `ratio` times below B's
median, the points of B nearest that boundary that reach it through points
thinner than B's median become a bone region of their own, between B's bone and
L's (a thigh between the body and the lower leg, up to where the haunch is as
thick as the body, so that the leg swings from the hip). Where B's own split
(Sec. 6.3, with the fields optimized for B) puts its side of the boundary with L
in a piece of its own, that piece is the root instead: the split finds a
shoulder that no thickness contrast shows (a cow's upper front leg is as thick
as its chest). The parts stay as they are; only the rig has the extra joints
(docs/DESIGN.md, "Joints at limb roots").
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

from ..segmentation.clustering import part_medians

__all__ = ["RATIO", "limb_roots", "root_bonds"]

#: how much thinner than a part a neighbour and their boundary must be for the part to get a limb root there
RATIO = 1.5


def _boundaries(labels: np.ndarray, graph: sp.coo_matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every ordered pair (B, L) of adjacent parts and the points of B along the boundary:
    ``(B (P,), L (P,), points of B (M,), their pair (M,))``, sorted by pair."""
    a, b = labels[graph.row], labels[graph.col]
    cross = (a != b) & (a >= 0) & (b >= 0)
    J = int(labels.max()) + 1
    key = a[cross] * J + b[cross]  # the point graph.row of part a faces part b
    keys = np.unique(np.c_[key, graph.row[cross]], axis=0)
    pair_keys, pair = np.unique(keys[:, 0], return_inverse=True)
    return pair_keys // J, pair_keys % J, keys[:, 1], pair


def _root_region(inside: np.ndarray, thin: np.ndarray, seeds: np.ndarray, graph: sp.csr_matrix) -> np.ndarray:
    """The points of `inside` & `thin` connected through them to one of `seeds` ``(n,) bool``."""
    idx = np.flatnonzero(inside & thin)
    out = np.zeros(len(inside), bool)
    if not len(idx):
        return out
    _, comp = csgraph.connected_components(graph[idx][:, idx], directed=False)
    local = np.full(len(inside), -1)
    local[idx] = np.arange(len(idx))
    hit = local[seeds[thin[seeds] & inside[seeds]]]
    out[idx[np.isin(comp, comp[hit])]] = True
    return out


def _nearest_boundary(inside: np.ndarray, seeds: list, graph: sp.csr_matrix) -> np.ndarray:
    """For every point of `inside`, which of the point sets `seeds` is nearest along `graph` (in hops)
    through `inside`: ``(n,)`` int, -1 outside or unreached."""
    idx = np.flatnonzero(inside)
    local = np.full(len(inside), -1)
    local[idx] = np.arange(len(idx))
    starts = np.concatenate([local[s] for s in seeds])
    which = np.repeat(np.arange(len(seeds)), [len(s) for s in seeds])
    _, _, source = csgraph.dijkstra(graph[idx][:, idx], directed=False, indices=starts, unweighted=True,
                                    min_only=True, return_predecessors=True)
    seed_of = np.full(len(idx), -1)
    unique, first = np.unique(starts, return_index=True)  # a point on two boundaries: the first set's
    seed_of[unique] = which[first]
    out = np.full(len(inside), -1)
    reached = source >= 0
    out[idx[reached]] = seed_of[source[reached]]
    return out


def _connected(mask: np.ndarray, graph: sp.csr_matrix) -> bool:
    idx = np.flatnonzero(mask)
    return len(idx) == 0 or csgraph.connected_components(graph[idx][:, idx], directed=False)[0] == 1


def limb_roots(labels: np.ndarray, graph: sp.spmatrix, thickness: np.ndarray, *, min_size: int,
               ratio: float = RATIO, split=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rig's bone regions: the parts, and a limb root in a part wherever a thinner neighbour leaves it.

    Parameters
    ----------
    labels : (n,) int64   parts 0..K-1 of the analysis points
    graph : (n, n) sparse   their neighbourhood graph
    thickness : (n,) float64   local thickness (:func:`modalparts.segmentation.thickness.local_thickness`)
    min_size : int   a root region of fewer points is not made
    ratio : float   how much thinner than the part's median the limb's (and, for a root grown by
        thickness, the boundary's) must be
    split : callable or None
        ``split(part)``: that part's own split into pieces, ``(n,)`` int64 (-1 outside the part). A
        limb's root is then the piece holding most of the part's side of their boundary, unless that
        piece is the part's largest or also touches another limb; where there is none, the root grown
        by thickness.

    Returns
    -------
    regions : (n,) int64   0..J-1: region k < K is what is left of part k, regions K.. are the roots
    part_of : (J,) int64   the part each region lies in
    limb_of : (J,) int64   for a root, the limb it leads to (-1 for the parts)
    """
    labels = np.asarray(labels, np.int64)
    K = int(labels.max()) + 1
    csr = sp.csr_matrix(graph)
    log_t = np.log(np.asarray(thickness, np.float64))
    median = part_medians(labels, log_t, K)
    size = np.bincount(labels[labels >= 0], minlength=K)
    B, L, pts, pair = _boundaries(labels, sp.coo_matrix(graph))
    neck = np.array([np.median(log_t[pts[pair == q]]) for q in range(len(B))])
    thinner = median[B] - median[L] >= np.log(ratio)
    necked = thinner & (median[B] - neck >= np.log(ratio))
    regions, part_of, limb_of = labels.copy(), list(range(K)), [-1] * K

    def add(b: int, limb: int, root: np.ndarray) -> bool:
        n_root = int(root.sum())
        if n_root < min_size or n_root > size[b] // 2 or not _connected((regions == b) & ~root, csr):
            return False
        regions[root] = len(part_of)
        part_of.append(b)
        limb_of.append(int(limb))
        return True

    for b in np.unique(B[thinner]).tolist():
        mine = np.flatnonzero(thinner & (B == b))  # in the order of L
        found = set()
        if split is not None and size[b] >= 2 * min_size:
            for k, root in _split_roots(split(b), [pts[pair == q] for q in mine]).items():
                if add(b, L[mine[k]], root):
                    found.add(int(mine[k]))
        grown = [q for q in np.flatnonzero(necked & (B == b)).tolist() if q not in found]
        if not grown:
            continue
        nearest = _nearest_boundary(labels == b, [pts[pair == q] for q in grown], csr)
        thin = log_t < median[b]  # a root runs up to where the shape is as thick as B's middle
        for k, q in enumerate(grown):
            add(b, L[q], _root_region((regions == b) & (nearest == k), thin, pts[pair == q], csr))
    return regions, np.asarray(part_of, np.int64), np.asarray(limb_of, np.int64)


def _split_roots(pieces: np.ndarray, seeds: list) -> dict:
    """For each point set of `seeds` (a limb's boundary, in the split part), the piece of `pieces`
    holding most of it, ``{index: (n,) bool}``, where that piece is not the part's largest, holds at
    least half of the set and no point of another set."""
    n = int(pieces.max()) + 1
    if n < 2:
        return {}
    core = int(np.argmax(np.bincount(pieces[pieces >= 0], minlength=n)))
    touch = np.array([np.bincount(pieces[s][pieces[s] >= 0], minlength=n) for s in seeds])
    out = {}
    for k, c in enumerate(touch):
        s = int(np.argmax(c))
        if s != core and 2 * c[s] >= len(seeds[k]) and not np.delete(touch[:, s], k).any():
            out[k] = pieces == s
    return out


def root_bonds(part_of: np.ndarray, limb_of: np.ndarray) -> np.ndarray:
    """The pairs of regions the skeleton must join, ``(P, 2)``: each root to its part and to its
    limb (body, root, limb), so that the limb swings from the root and the root from the body."""
    r = np.flatnonzero(np.asarray(limb_of) >= 0)
    return np.concatenate([np.c_[part_of[r], r], np.c_[r, limb_of[r]]]).astype(np.int64).reshape(-1, 2)
