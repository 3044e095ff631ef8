"""Part boundaries moved onto concave creases (not in the paper).

Modal analysis says *which* parts move rigidly, but a joint bends over a wide band and Sec. 6.2 puts
the cut wherever the two parts' rigid fits cross inside it. People cut at the concave crease where a
limb meets the body (the minima rule). So for every pair of adjacent parts the points within a band
around their boundary are re-cut by a minimum cut of the graph whose edges are cheap across concave
creases (Katz and Tal's fuzzy-region cut, 2003); the points outside the band keep their parts, and
the band is a fraction of the smaller part's extent, so a cut moves along a joint's bending zone but
never through a part. The normals are those of the surface after Taubin smoothing
(:func:`crease_normals`), so that noise does not drown the creases. docs/DESIGN.md, "Boundaries on
concave creases", has the reasons and the figures; docs/EXPERIMENTS.md the scans of the band, the tie
and the smoothing.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from ..shape import vertex_normals
from .clustering import label_pairs

__all__ = ["cloud_normals", "crease_normals", "dense_normals", "edge_capacities", "snap_to_creases", "taubin_smooth"]

log = logging.getLogger(__name__)


def edge_capacities(points: np.ndarray, normals: np.ndarray, edges: np.ndarray, *, convex: float = 0.0,
                    thickness: np.ndarray | None = None) -> np.ndarray:
    """Cut costs of the mesh edges, ``(E,)``: the edge length over ``1 + d / mean(d)``
    with ``d = eta (1 - n_i . n_j)`` the angular distance of the normals at its
    ends, ``eta`` 1 across a concave edge and `convex` across a convex one
    (Katz and Tal 2003): cutting across a concave crease is cheap, across a
    convex ridge nearly as dear as across a flat stretch. With `thickness`
    ``(n,)`` (:func:`modalparts.segmentation.thickness.local_thickness`) the length is
    measured in units of the local thickness, so that a ring around a limb
    costs the same wherever the limb is cut and a thin neck is no cheaper
    than a thick one: only the creases choose (docs/DESIGN.md)."""
    a, b = edges[:, 0], edges[:, 1]
    d = points[b] - points[a]
    length = np.linalg.norm(d, axis=1)
    if thickness is not None:
        length = length / np.sqrt(thickness[a] * thickness[b])
    concave = np.einsum("ij,ij->i", normals[b] - normals[a], d) < 0
    bend = 1.0 - np.einsum("ij,ij->i", normals[a], normals[b])
    # relative to the mean of Katz and Tal's distances (convex bends a tenth):
    # where few edges are concave, sampling noise does not read as creases
    ref = np.where(concave, 1.0, 0.1) * bend
    mean = ref.mean() if len(ref) and ref.mean() > 0 else 1.0
    return length / (1.0 + np.where(concave, 1.0, convex) * bend / mean)


def _distance_to(graph: sp.csr_matrix, inside: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Geodesic distance along `graph` from every point of `inside` to the nearest
    point of `target` through `inside` (inf elsewhere)."""
    keep = inside | target
    idx = np.flatnonzero(keep)
    g = graph[idx][:, idx]
    src = np.flatnonzero(target[idx])
    out = np.full(len(inside), np.inf)
    if not len(src):
        return out
    d = csgraph.dijkstra(g, directed=False, indices=src, min_only=True)
    out[idx] = d
    out[~inside] = np.inf
    return out


def _min_cut(n_band: int, rows: np.ndarray, cols: np.ndarray, cap: np.ndarray) -> np.ndarray:
    """Source side of the minimum cut of a graph on ``n_band + 2`` nodes
    (source ``n_band``, sink ``n_band + 1``), undirected edges ``rows - cols``
    with float capacities `cap`: ``(n_band,) bool``."""
    n = n_band + 2
    scale = 1e5 / max(float(cap.max()), 1e-300)
    c = np.maximum(np.rint(cap * scale), 1).astype(np.int64)
    C = sp.coo_matrix((np.r_[c, c], (np.r_[rows, cols], np.r_[cols, rows])), shape=(n, n)).tocsr()  # sums duplicates
    C.data = np.minimum(C.data, 2**30).astype(np.int32)
    flow = csgraph.maximum_flow(C, n_band, n_band + 1, method="dinic").flow
    residual = (C - flow).tocsr()
    residual.data[residual.data < 0] = 0
    residual.eliminate_zeros()
    reach = csgraph.breadth_first_order(residual, n_band, directed=True, return_predecessors=False)
    side = np.zeros(n, bool)
    side[reach] = True
    return side[:n_band]


def cloud_normals(points: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Unit normals ``(n, 3)`` of a point cloud from its neighbourhood graph `edges`
    ``(E, 2)``: the direction of least variance of each point's neighbours
    (PCA), oriented consistently along a minimum spanning tree of the graph
    weighted by ``1 - |n_i . n_j|`` (Hoppe et al. 1992), then outwards (the
    orientation with the larger mean ``(p - centroid) . n``)."""
    n = len(points)
    a, b = np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]]
    d = points[b] - points[a]
    outer = d[:, :, None] * d[:, None, :]
    cov = np.stack([np.bincount(a, weights=outer[:, r, c], minlength=n) for r in range(3) for c in range(3)], axis=1)
    _, vec = np.linalg.eigh(cov.reshape(n, 3, 3) + 1e-12 * np.eye(3))
    nrm = vec[:, :, 0]
    e0, e1 = edges[:, 0], edges[:, 1]
    dot = np.einsum("ij,ij->i", nrm[e0], nrm[e1])
    g = sp.coo_matrix((1.0 - np.abs(dot) + 1e-9, (e0, e1)), shape=(n, n)).tocsr()
    tree = sp.coo_matrix(csgraph.minimum_spanning_tree(g))
    # a flip across every tree edge whose normals disagree: the parity of the
    # flips on the path from the root of each component, as a path length
    flip = np.einsum("ij,ij->i", nrm[tree.row], nrm[tree.col]) < 0
    big = 4.0 * n
    t = sp.coo_matrix((np.where(flip, big + 1.0, 1.0), (tree.row, tree.col)), shape=(n, n)).tocsr()
    _, comp = csgraph.connected_components(t, directed=False)
    roots = np.unique(comp, return_index=True)[1]
    dist = csgraph.dijkstra(t, directed=False, indices=roots, min_only=True)
    parity = np.floor(dist / big + 1e-9).astype(np.int64) % 2
    nrm = np.where(parity[:, None] == 1, -nrm, nrm)
    sign = np.bincount(comp, weights=np.einsum("ij,ij->i", points - points.mean(axis=0), nrm))
    return nrm * np.where(sign[comp] < 0, -1.0, 1.0)[:, None]


def dense_normals(samples: np.ndarray, cell: np.ndarray, coarse: np.ndarray, *, k: int = 10) -> np.ndarray:
    """Unit normals ``(n, 3)`` of a cloud's analysis points from its denser input `samples`
    ``(m, 3)``: each sample's direction of least variance among its `k` nearest samples
    (PCA), turned to agree with the `coarse` normal ``(n, 3)`` of its analysis point `cell`
    ``(m,)``, then averaged over each analysis point's samples (where it has none, or they
    cancel, the coarse normal stays).

    PCA on the analysis points' own neighbourhood spans a crease and blurs it; on samples
    a few times denser it stays sharp, as a mesh's face normals do (docs/DESIGN.md, "A
    cloud's creases read as a mesh's")."""
    samples = np.asarray(samples, np.float64)
    n = len(coarse)
    if len(samples) <= k:
        return coarse
    _, nn = cKDTree(samples).query(samples, k=k)
    d = samples[nn] - samples[nn].mean(axis=1, keepdims=True)
    nrm = np.linalg.eigh(np.einsum("mki,mkj->mij", d, d))[1][:, :, 0]
    nrm = np.where((np.einsum("ij,ij->i", nrm, coarse[cell]) < 0)[:, None], -nrm, nrm)
    total = np.stack([np.bincount(cell, weights=nrm[:, c], minlength=n) for c in range(3)], axis=1)
    size = np.linalg.norm(total, axis=1, keepdims=True)
    return np.where(size > 1e-9, total / np.maximum(size, 1e-300), coarse)


def taubin_smooth(points: np.ndarray, edges: np.ndarray, iterations: int, *, lamb: float = 0.5,
                  mu: float = -0.53) -> np.ndarray:
    """`points` after `iterations` rounds of Taubin's smoothing along `edges` ``(E, 2)``.

    Each round moves every point by `lamb`, then by `mu`, times its offset to
    the mean of its neighbours: the noise goes, the shape's coarse bends
    (a limb's crease with the body) stay, and unlike plain Laplacian
    smoothing the surface does not shrink (Taubin 1995, "A signal processing
    approach to fair surface design")."""
    x = np.array(points, dtype=np.float64)
    if iterations <= 0:
        return x
    n = len(points)
    A = sp.coo_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])),
                      shape=(n, n)).tocsr()
    A.data[:] = 1.0
    deg = np.asarray(A.sum(axis=1)).ravel()
    P = (sp.diags(1.0 / np.maximum(deg, 1.0)) @ A).tocsr()
    for _ in range(int(iterations)):
        x += lamb * (P @ x - x)
        x += mu * (P @ x - x)
    return x


def crease_normals(points: np.ndarray, edges: np.ndarray, faces: np.ndarray | None = None,
                   reference: np.ndarray | None = None, *, iterations: int = 150) -> np.ndarray:
    """Unit normals ``(n, 3)`` for the crease cuts: those of the surface after
    :func:`taubin_smooth` (`iterations` rounds along `edges`).

    A mesh (`faces`) takes its smoothed faces' area-weighted normals; where
    the faces carry no orientation (the dual triangles of a subsample), each
    face is turned to agree with its corners' `reference` normals. A cloud
    takes :func:`cloud_normals` of the smoothed points (the pipeline smooths
    no cloud: see :func:`modalparts.pipeline._crease_cut`). Smoothed, because raw
    normals under noise drown the creases (docs/EXPERIMENTS.md, "Smoothing against noise").
    """
    x = taubin_smooth(points, edges, iterations)
    if faces is None:
        return cloud_normals(x, edges)
    f = np.asarray(faces, dtype=np.int64)
    if reference is not None:  # a face whose normal disagrees with its corners' is turned over
        fn = np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])
        flip = np.einsum("ij,ij->i", fn, reference[f].sum(axis=1)) < 0
        f = np.where(flip[:, None], f[:, [0, 2, 1]], f)
    return vertex_normals(x, f, missing=0.0)


def snap_to_creases(points: np.ndarray, labels: np.ndarray, edges: np.ndarray, normals: np.ndarray, *,
                    band: float = 0.4, convex: float = 0.0, tie: float = 0.02, only=None,
                    thickness: np.ndarray | None = None) -> np.ndarray:
    """Re-cut the boundary of every pair of adjacent parts at the cheapest
    cut within a band around it (:func:`edge_capacities`).

    For parts i and j, the band holds the points of i within ``band * r`` of
    j and those of j within ``band * r`` of i (geodesic, along `edges`), ``r``
    the smaller of the two parts' extents from their common boundary (the
    largest such distance inside each part). The points of i and j outside
    the band are tied to their parts; the band's points take the side of the
    minimum cut between them. Pairs go in the order of their labels; labels
    (per point, ``-1`` ignored) keep their ids. With `only` (label ids),
    just the pairs with a part among them.

    Each edge's cost grows by up to `tie` (as the square of its distance from
    the old boundary over ``r``) so that equal cuts (a tube of constant
    radius) keep the old place rather than the band's edge.

    The defaults were chosen on psb-dev (docs/EXPERIMENTS.md, "Notes moved from creases.py").
    """
    labels = np.asarray(labels, np.int64).copy()
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    n = len(points)
    if not len(edges) or labels.max() < 1:
        return labels
    cap = edge_capacities(points, normals, edges, convex=convex, thickness=thickness)
    length = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    graph = sp.coo_matrix((np.maximum(length, 1e-300), (edges[:, 0], edges[:, 1])), shape=(n, n))
    graph = (graph + graph.T).tocsr()
    a, b = edges[:, 0], edges[:, 1]
    pairs = label_pairs(labels, a, b)
    if only is not None:
        pairs = pairs[np.isin(pairs, np.asarray(list(only))).any(axis=1)]
    for i, j in pairs.tolist():
        in_i, in_j = labels == i, labels == j
        d_i = _distance_to(graph, in_i, in_j)  # points of i: distance to j
        d_j = _distance_to(graph, in_j, in_i)
        fi, fj = d_i[np.isfinite(d_i)], d_j[np.isfinite(d_j)]
        if not len(fi) or not len(fj):
            continue
        r = band * min(fi.max(), fj.max())
        inband = (d_i <= r) | (d_j <= r)
        bidx = np.flatnonzero(inband)
        if len(bidx) < 3:
            continue
        node = np.full(n, -1, np.int64)
        node[in_i & ~inband] = len(bidx)  # the source: i outside the band
        node[in_j & ~inband] = len(bidx) + 1  # the sink: j outside the band
        node[bidx] = np.arange(len(bidx))
        na, nb = node[a], node[b]
        use = (na >= 0) & (nb >= 0) & (na != nb) & (inband[a] | inband[b])
        # ties (a uniform tube) go to the old place: costs grow slightly away from it
        near = np.minimum(d_i, d_j)  # each point's distance from the other part
        off = 0.5 * (near[a[use]] + near[b[use]])
        w = cap[use] * (1.0 + tie * np.minimum(off / max(r, 1e-300), 1.0) ** 2)
        side = _min_cut(len(bidx), na[use], nb[use], w)
        labels[bidx] = np.where(side, i, j)
    return labels
