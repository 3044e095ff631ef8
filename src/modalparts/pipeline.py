"""decompose(): the one place that chains the stages of the paper.

The clustering (Sec. 5.2) is driven by the lowest ``cluster_modes=20`` modes, the
boundary optimization (Sec. 6) by the span of all ``n_modes`` (docs/DESIGN.md,
"The clustering driven by the 20 lowest modes").
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from threadpoolctl import threadpool_limits

from . import __version__
from .analysis.articulation import articulation, group_end, weighted_rigidity
from .analysis.energy import arap_hessian, arap_operators
from .analysis.modes import lowest_first
from .analysis.neighborhood import KINDS, neighborhood
from .analysis.rigid_fit import assigned_errors, fit_data, fit_parts, local_errors
from .beside import Beside
from .errors import InputError, check_int
from .evaluation.metrics import face_areas
from .result import Decomposition
from .rigging.roots import limb_roots, root_bonds
from .rigging.skeleton import Skeleton, skeleton
from .rigging.weights import association_weights, neck_blend
from .segmentation.boundary import Supports, kernels_and_supports, optimize_boundaries
from .segmentation.clustering import Clustering, best_points, cluster, lloyd, merge_slivers, merge_small_parts
from .segmentation.creases import crease_normals, dense_normals, edge_capacities, snap_to_creases
from .segmentation.hierarchy import hierarchical_refinement, refine_part, relabel_leaves, settle_count
from .segmentation.local_modes import part_forms, update_forms
from .segmentation.merge import OVERSEGMENT, OVERSEGMENTS, as_merges, boundary_measures, medoid, merge_parts, merge_tree
from .segmentation.thickness import local_thickness
from .shape import MIN_POINTS, Prepared, Shape, as_shape, mesh_edges, outward, pieces, prepare, vertex_normals

__all__ = ["decompose", "refine_saved_part", "rig", "rig_saved", "face_labels_from_vertices"]

log = logging.getLogger(__name__)

#: how the part count is found (:func:`decompose`'s `count`)
COUNTS = ("support", "knee")
#: input samples per analysis point, at most, that a subsampled cloud's crease normals are estimated on
DENSE_SAMPLES = 4


def face_labels_from_vertices(faces: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Each face's part: the label two or three of its vertices share, else its first vertex's."""
    lf = labels[faces]
    out = lf[:, 0].copy()
    m12 = lf[:, 1] == lf[:, 2]
    out[m12] = lf[m12, 1]
    return out


#: the largest ratio of two stiffness values: double precision resolves the low modes of the
#: Hessian up to about 1e16 of conditioning, of which a fine mesh's own takes up to 1e6-1e8
STIFFNESS_RANGE = 1e8


def stiffness_per_point(stiffness, vertex_map: np.ndarray, n_points: int) -> np.ndarray:
    """Average a per-input-vertex stiffness over the input vertices of each analysis point."""
    s = np.asarray(stiffness, dtype=np.float64).ravel()
    if s.shape != vertex_map.shape:
        raise InputError(f"`stiffness` needs one value per input vertex ({len(vertex_map)}), got {s.size}")
    if not np.isfinite(s).all() or (s <= 0).any():
        raise InputError("`stiffness` values must be positive and finite")
    if s.max() > STIFFNESS_RANGE * s.min() or not 1e-100 <= s.min() <= s.max() <= 1e100:
        # the Hessian's own conditioning comes on top: a wider span leaves its low modes to rounding
        raise InputError(f"`stiffness` values span {s.min():.3g} to {s.max():.3g}; give values within a "
                         f"ratio of {STIFFNESS_RANGE:.0e} of each other, between 1e-100 and 1e100")
    total = np.bincount(vertex_map, weights=s, minlength=n_points)
    count = np.bincount(vertex_map, minlength=n_points)
    return total / np.maximum(count, 1)


def _lengths(points: np.ndarray, W: sp.spmatrix) -> sp.csr_matrix:
    c = sp.coo_matrix(W)
    d = np.linalg.norm(points[c.row] - points[c.col], axis=1)
    return sp.csr_matrix((np.maximum(d, 1e-300), (c.row, c.col)), shape=W.shape)


def _stage_cut(shape, prep: Prepared, W) -> dict:
    """:func:`_crease_cut` of `shape` analysed at `prep`."""
    return _crease_cut(shape.points, shape.faces, prep.points, prep.faces, prep.vertex_map, W, prep.subsampled)


def _crease_cut(input_points, input_faces, points, faces, vertex_map, W, subsampled) -> dict:
    """The graph, normals and thickness of :func:`modalparts.segmentation.creases.snap_to_creases` on the
    analysis `points`, as its keyword arguments ``edges`` ``(E, 2)``, ``normals`` ``(n, 3)``
    and ``thickness`` ``(n,)``.

    A mesh cuts along its edges (for a subsample, its cells' adjacencies,
    `faces`) with the normals of its smoothed surface
    (:func:`modalparts.segmentation.creases.crease_normals`; a subsample's faces turned to
    agree with the input's vertex normals averaged over each analysis point's
    input vertices, `vertex_map`). A cloud cuts along its neighbourhood graph `W`
    with unsmoothed normals (smoothing flattens a thin part whose radius graph spans it
    from side to side), those of a subsample estimated on up to
    :data:`DENSE_SAMPLES` input samples per analysis point
    (:func:`modalparts.segmentation.creases.dense_normals`): so that its creases read as a
    mesh's (docs/DESIGN.md, "A cloud's creases read as a mesh's"). The thickness is
    :func:`modalparts.segmentation.thickness.local_thickness` with those normals (for a
    cloud, whose normals' orientation is estimated, without trusting it)."""
    n = len(points)
    if input_faces is not None and faces is not None:
        reference = None
        if subsampled:
            vn = vertex_normals(input_points, input_faces, missing=0.0)  # unused vertices add nothing
            reference = np.stack([np.bincount(vertex_map, weights=vn[:, c], minlength=n) for c in range(3)], axis=1)
        edges = mesh_edges(faces)
        normals = crease_normals(points, edges, faces, reference)
        return {"edges": edges, "normals": normals, "thickness": local_thickness(points, normals, edges)}
    g = sp.triu(sp.coo_matrix(W), k=1).tocoo()
    edges = np.unique(np.column_stack([g.row, g.col]).astype(np.int64), axis=0)
    normals = crease_normals(points, edges, iterations=0)
    if subsampled:  # fewer analysis points than samples
        m = min(len(input_points), DENSE_SAMPLES * n)  # a fixed draw: the same input, the same normals
        take = np.sort(np.random.default_rng(0).choice(len(input_points), m, replace=False))
        normals = dense_normals(np.asarray(input_points)[take], vertex_map[take], normals)
    return {"edges": edges, "normals": normals, "thickness": local_thickness(points, normals, edges, oriented=False)}


def _skin(weights: np.ndarray, analysis_points: np.ndarray, vertex_map: np.ndarray, input_points: np.ndarray,
          subsampled: bool, graph: sp.spmatrix) -> np.ndarray:
    """Skin weights per input vertex, float32 rows summing to 1: its analysis
    point's weights, or, for a subsampled input, the inverse-distance blend of
    that point and those of its 4 nearest analysis points that are its
    neighbours along the analysis `graph` and whose dominant part it weights
    too. So the skin stays smooth without reaching across a gap (a paw folded
    against a chest is near in space, far along the surface) or to parts that
    do not touch it."""
    if not subsampled or len(analysis_points) < 4:
        out = weights[vertex_map]
    else:
        from scipy.spatial import cKDTree

        x = np.asarray(input_points, np.float64)
        d, nn = cKDTree(analysis_points).query(x, k=4, workers=-1)
        g = sp.coo_matrix(graph)
        n = np.int64(len(analysis_points))
        edges = np.unique(np.concatenate([g.row * n + g.col, g.col * n + g.row, [np.iinfo(np.int64).max]]))
        key = vertex_map[:, None].astype(np.int64) * n + nn
        ok = edges[np.searchsorted(edges, key)] == key  # neighbours along the graph (the last key ends the search)
        ok &= weights[vertex_map[:, None], np.argmax(weights, axis=1)[nn]] > 0
        # the own point first (the one of the 4 it may be is counted as such), then the others
        d = np.column_stack([np.linalg.norm(x - analysis_points[vertex_map], axis=1), d])
        w = 1.0 / np.maximum(d, 1e-12 * (np.ptp(x, axis=0).max() or 1.0))
        w[:, 1:] *= ok & (nn != vertex_map[:, None])
        nn = np.column_stack([vertex_map, nn])
        blend = sp.csr_matrix((w.ravel(), nn.ravel(), np.arange(0, nn.size + 1, 5)), shape=(len(w), len(weights)))
        out = (blend @ weights) / w.sum(axis=1, keepdims=True)  # sparse: no (N, 5, J) array of a large cloud
    out = out.astype(np.float32, copy=False)
    return out / out.sum(axis=1, keepdims=True)


def _min_part_size(n: int) -> int:
    """Smallest part kept: 0.2% of the analysis points, at least 8."""
    return max(8, int(0.002 * n))


def _labelled(points: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """`labels` with every point a stage left without a part (-1: a piece of the
    graph no seed reached) given its nearest labelled point's part."""
    free = labels < 0
    if not free.any() or free.all():
        return labels if not free.all() else np.zeros_like(labels)
    from scipy.spatial import cKDTree

    log.info("labels: %d points without a part take their nearest point's", int(free.sum()))
    out = labels.copy()
    out[free] = labels[~free][cKDTree(points[~free]).query(points[free])[1]]
    return out


def _region_splitter(ops, points: np.ndarray, U: np.ndarray, W: sp.spmatrix, lengths: sp.csr_matrix,
                     n_fields: int, min_size: int):
    """``split(region, forms=None)``: Sec. 6.3's split of one region ``(n,) bool`` with its own
    fields (:func:`modalparts.segmentation.hierarchy.refine_part`, its own count, one Lloyd
    start), pieces under `min_size` merged into their neighbours; labels on the region, -1 elsewhere."""
    def split(region: np.ndarray, forms=None, max_parts: int = 6) -> np.ndarray:
        sub, _ = refine_part(ops, points, U, region, W, lengths, cluster_modes=n_fields, forms=forms,
                             max_parts=max_parts, restarts=False)
        return merge_small_parts(sub, W, min_size)

    return split


def _part_splitter(ops, points: np.ndarray, U: np.ndarray, W: sp.spmatrix, lengths: sp.csr_matrix,
                   labels: np.ndarray, n_fields: int, forms, min_size: int):
    """``split(part)`` for :func:`modalparts.rigging.roots.limb_roots`: :func:`_region_splitter`
    on one part of `labels` (its reduced matrices taken from `forms` where known)."""
    split_region = _region_splitter(ops, points, U, W, lengths, n_fields, min_size)

    def split(part: int) -> np.ndarray:
        own = None if forms is None else (forms[0][part], forms[1][part])
        return split_region(labels == part, own)

    return split


def rig(points: np.ndarray, W: sp.spmatrix, U: np.ndarray, a: np.ndarray, labels: np.ndarray, *,
        n_fields: int = 20, ops=None, timings: dict | None = None,
        forms: tuple[np.ndarray, np.ndarray] | None = None, data=None,
        thickness: np.ndarray | None = None, lengths: sp.csr_matrix | None = None) -> tuple[np.ndarray, Skeleton]:
    """Association weights (Sec. 7.1) and skeleton (Sec. 7.2) of a decomposition's analysis points.

    With the local `thickness` ``(n,)``, a part gets one more bone for each thinner limb that
    leaves it, where the part's own split or a neck shows its root
    (:func:`modalparts.rigging.roots.limb_roots`: a thigh between the body and the lower leg);
    the skeleton's ``parts`` say which part each joint lies in, and each joint's blend zone is
    as wide as its neck (:func:`modalparts.rigging.weights.neck_blend`).
    Kernels and supports are those of the bone regions, from the errors of the
    `n_fields` lowest modes (the ones that drive the clustering). Seconds of
    each stage go to `timings` (keys ``weights``, ``skeleton``) when given;
    `forms` are the parts' reduced matrices, `data` the :func:`fit_data` of
    the `n_fields` lowest modes and `lengths` the graph's edge lengths, if already known.
    Returns ``(weights (n, J), Skeleton)``, a column per joint.
    """
    t = time.perf_counter()
    ops = arap_operators(points, W) if ops is None else ops
    part_of, bonds, closed = None, None, None
    nc = min(n_fields, U.shape[1])
    if thickness is not None and labels.max() >= 0:
        min_size = _min_part_size(len(points))
        lengths = _lengths(points, W) if lengths is None else lengths
        split = _part_splitter(ops, points, U, W, lengths, labels, nc, forms, min_size)
        regions, part_of, limb_of = limb_roots(labels, W, thickness, min_size=min_size, split=split)
        if forms is not None:
            forms = update_forms(ops, U, *forms, labels, regions)
        labels, bonds, closed = regions, root_bonds(part_of, limb_of), np.flatnonzero(limb_of >= 0)
    J = int(labels.max()) + 1
    data = fit_data(points, U[:, :nc], a[:nc]) if data is None else data
    sup = kernels_and_supports(local_errors(data, fit_parts(data, labels, J)), labels, W)
    weights = association_weights(ops, points, U, labels, sup, W, n_fields=nc, forms=forms)
    t1 = time.perf_counter()
    skel = skeleton(points, labels, weights, sup.kernel, W, bonds=bonds, closed=closed)
    if len(bonds if bonds is not None else ()):  # some part holds a limb root
        skel = dataclasses.replace(skel, parts=part_of)
    t2 = time.perf_counter()
    if thickness is not None:
        weights = neck_blend(weights, labels, skel.parents, W, thickness, float(np.linalg.norm(ops.d, axis=1).mean()),
                             parts=skel.parts)
    if timings is not None:
        timings["weights"] = (t1 - t) + (time.perf_counter() - t2)
        timings["skeleton"] = t2 - t1
    return weights, skel


def decompose(shape, *, n_modes: int = 70, n_parts: int | None = None, initial_parts: int | None = None,
              max_parts: int = 20, neighborhood_kind: str = "auto", radius: float | None = None, k: int = 10,
              max_points: int = 5000, backend: str = "auto", refine: bool = True, hierarchy: bool = True,
              creases: bool = True, cluster_modes: int | None = 20, count: str = "support", stiffness=None,
              rigging: bool = True, up=None, rng=0) -> Decomposition:
    """Decompose a shape into near-rigid parts (Sections 4-7 of the paper).

    Parameters
    ----------
    shape : Shape, path or (N, 3) array
    n_modes : int, default=70   non-trivial modes used (``N_t``; docs/DESIGN.md, "70 modes")
    n_parts : int or None, default=None
        The result's part count; ``None`` finds it (`count`), each separate piece of a mesh as if
        alone. Given, the merge stops at it (``"support"``) or the hierarchy's leaves are merged or
        split to it (``"knee"``); a later stage that empties a part, or pieces that cannot merge,
        leave it short or above (logged).
    initial_parts : int or None, default=None
        Sec. 5's count: the over-segmentation the merge starts from (``"support"``; default: each
        of :data:`modalparts.segmentation.merge.OVERSEGMENTS`, their merges' medoid kept, or with
        `n_parts` the first of them). Given K, K and the two above it spaced as those are; under
        the first, its parts split up to them by Sec. 6.3. So the merge ends near the same parts
        from any start. With ``"knee"``: the hierarchy's start.
    max_parts : int, default=20   largest count the knee is looked for among (``"knee"``)
    neighborhood_kind : {"auto", "ring", "radius", "knn"}, default="auto"
    radius : float or None   ball radius of ``"radius"`` (default: from the point spacing)
    k : int, default=10   neighbour count of ``"knn"``
    max_points : int, default=5000   larger inputs are analysed on a well-spread subsample this size
    backend : {"auto", "cholmod", "splu"}, default="auto"   the eigensolver's sparse factorization
    cluster_modes : int or None, default=20   lowest modes that drive Sec. 5.2 (``None``: all, the paper's)
    count : {"support", "knee"}, default="support"
        ``"support"``: over-segment, place the boundaries (Sec. 6.2, creases), merge adjacent parts
        while their boundary is more likely none (:mod:`modalparts.segmentation.merge`; not in the
        paper). ``"knee"``: the knee of Fig. 4 and, with `hierarchy`, Sec. 6.3's refinement.
    hierarchy : bool, default=True   the merge's tree (``"support"``) or Sec. 6.3 (``"knee"``)
    creases : bool, default=True
        Move every boundary onto the cheapest cut across concave creases near it
        (:func:`modalparts.segmentation.creases.snap_to_creases`; not in the paper).
    stiffness : (N,) float or None
        Per input vertex, a positive factor on its edges' energy weights (Sec. 9): below 1 softens.
    refine : bool, default=True   Sec. 6.2's boundary optimization (and Sec. 6.3 with ``"knee"``)
    rigging : bool, default=True   association weights and skeleton (Sec. 7)
    up : (3,) float or None, default=None
        The axis the pictures draw upwards, in place of the shape's own (:attr:`Shape.up`: glTF's +Y,
        none for the other formats, whose pictures then follow the shape's principal axes). The
        parts do not depend on it.
    rng : int or numpy.random.Generator, default=0

    Returns
    -------
    Decomposition
    """
    t_start = time.perf_counter()
    options = {k: v for k, v in locals().items() if k not in ("shape", "t_start")}
    shape = as_shape(shape)
    if up is not None:
        shape = dataclasses.replace(shape, up=up)
    shape = _outward(shape)
    max_parts, count = _checked_options(options)
    groups = pieces(shape)
    if len(groups) > 1:
        return _by_piece(shape, groups, options, t_start)
    if initial_parts is None and len(shape.points) < SMALL_PIECE and count == "support":
        return _too_small_to_merge(shape, options)
    seed = rng if isinstance(rng, (int, np.integer)) else None
    rng = np.random.default_rng(rng)
    timings = {}
    # one BLAS thread throughout: the second core runs a forked stage (docs/DESIGN.md, "One BLAS thread")
    limiter = threadpool_limits(limits=1, user_api="blas")
    try:
        prep, W, ops, H = _hessian_stage(shape, options, timings)
        if shape.faces is None and (groups := _cloud_pieces(prep, W)) is not None:  # a cloud's separate pieces
            return _by_piece(shape, groups, options, t_start)
        log.info("modes: computing %d eigenmodes ...", n_modes)
        # the clustering's modes first, the others beside it (docs/DESIGN.md, "The modes in two solves")
        low, rest = lowest_first(H, n_modes, cluster_modes, points=prep.points, rng=rng, backend=backend)
        dec = _after_modes(shape, prep, W, ops, low, rest, {**options, "max_parts": max_parts, "count": count},
                           timings, t_start, seed=seed)
    finally:
        limiter.restore_original_limits()
    return _count_said(dec, n_parts)


def _count_said(dec: Decomposition, n_parts: int | None) -> Decomposition:
    """`dec`, with a warning when its count is not the `n_parts` asked for."""
    if n_parts is not None and dec.n_parts != n_parts:
        log.warning("%d parts where %d were asked: %s", dec.n_parts, n_parts,
                    "parts too small to keep joined their neighbours" if dec.n_parts < n_parts
                    else "the file's separate pieces are a part each at least")
    return dec


def _checked_options(options: dict) -> tuple[int, str]:
    """Check :func:`decompose`'s `options` before the expensive stages; returns
    ``(max_parts, count)``, `count` ``"knee"`` (Sec. 5's) without the hierarchy."""
    kind = options["neighborhood_kind"]
    if kind not in KINDS:
        raise InputError(f"unknown neighborhood kind {kind!r}; choose one of {', '.join(KINDS)}")
    max_parts = check_int(options["max_parts"], "max_parts", 2)
    check_int(options["n_modes"], "n_modes", 1)
    if options["n_parts"] is not None:
        check_int(options["n_parts"], "n_parts", 1)
    count = options["count"]
    if count not in COUNTS:
        raise InputError(f"unknown count {count!r}; choose one of {', '.join(COUNTS)}")
    with_hierarchy = options["hierarchy"] and options["refine"]
    if not with_hierarchy:
        count = "knee"  # the merge is the support count's hierarchy: without it, Sec. 5 counts
    if options["initial_parts"] is not None:
        check_int(options["initial_parts"], "initial_parts", 1)
        if not with_hierarchy:
            raise InputError("initial_parts (--initial-parts) is where the hierarchy starts and needs it: not with "
                             "hierarchy=False or refine=False (--no-hierarchy, --no-refine); there n_parts is the "
                             "count")
    if options["cluster_modes"] is not None:
        check_int(options["cluster_modes"], "cluster_modes", 1)
    return max_parts, count


def _hessian_stage(shape: Shape, options: dict, timings: dict):
    """The analysis points (:func:`prepare`), their neighbourhood graph `W` (Eq. 1), the ARAP
    operators and Hessian `H` (Eq. 7); returns ``(prep, W, ops, H)``, seconds in ``timings["hessian"]``."""
    t = time.perf_counter()
    prep = prepare(shape, max_points=options["max_points"])
    for note in prep.notes:
        log.info("input: %s", note)
    point_stiffness = None
    if options["stiffness"] is not None:
        point_stiffness = stiffness_per_point(options["stiffness"], prep.vertex_map, len(prep.points))
    W = neighborhood(prep.points, prep.faces, kind=options["neighborhood_kind"], radius=options["radius"],
                     k=options["k"], stiffness=point_stiffness)
    ops = arap_operators(prep.points, W)
    H = arap_hessian(prep.points, W, ops=ops)
    timings["hessian"] = time.perf_counter() - t
    log.info("hessian: %d points, %d nonzeros, %.2f s", len(prep.points), H.nnz, timings["hessian"])
    return prep, W, ops, H


def _parameters(options: dict, modes, *, seed) -> dict:
    """The parameters a :class:`Decomposition` records: :func:`decompose`'s, as used (`options`
    with `max_parts` and `count` as checked)."""
    o = options
    return {"n_modes": int(modes.n_modes), "n_parts": o["n_parts"], "initial_parts": o["initial_parts"],
            "max_parts": o["max_parts"], "neighborhood": o["neighborhood_kind"], "radius": o["radius"], "k": o["k"],
            "max_points": o["max_points"],
            "backend": modes.backend, "refine": o["refine"], "hierarchy": o["hierarchy"], "creases": o["creases"],
            "cluster_modes": o["cluster_modes"], "count": o["count"],
            "stiffness": o["stiffness"] is not None, "rigging": o["rigging"], "seed": seed, "version": __version__}


def _after_modes(shape, prep, W, ops, low, rest, options: dict, timings: dict, t_start: float, *,
                 seed) -> Decomposition:
    """Sections 5-7 (called by :func:`decompose`, with its parameters in `options`): the clustering
    on the `low` modes while ``rest()`` (:func:`modalparts.analysis.modes.lowest_first`; None when
    `low` are all) computes all of them beside it, then the stages after it on all."""
    later = None if rest is None else Beside(lambda: _beside_clustering(rest, shape, prep, W, ops))
    lengths = _lengths(prep.points, W)
    clustered = None
    nc = _cluster_fields(low.values, options["cluster_modes"])
    if later is None or nc < low.n_modes:  # the eigenspace at the cut ends within `low`
        clustered = _clustered(prep, W, ops, low, nc, lengths, options, timings)
    t = time.perf_counter()
    modes, cache, scores = low, {}, None
    if later is not None:
        modes, cache["cut"], scores = later.result()
    timings["modes"] = low.seconds + time.perf_counter() - t  # the wall-clock the modes were waited for
    nc_all = _cluster_fields(modes.values, options["cluster_modes"])
    if clustered is None or nc_all != nc or not np.array_equal(modes.vectors[:, :nc], low.vectors[:, :nc]):
        if clustered is not None:  # Lanczos missed one of the lowest the first time
            log.info("modes: the lowest %d changed with the others; clustering again", nc)
        nc = nc_all
        clustered = _clustered(prep, W, ops, modes, nc, lengths, options, timings)
    a, rigidity, data, cl = clustered
    params = _parameters(options, modes, seed=seed)
    stage = _Stage(shape, prep, W, ops, modes, a, nc, data, lengths, timings, cache)
    parts = _support_parts if params["count"] == "support" else _knee_parts
    point_labels, boundary, tree, forms, forms_labels, cl = parts(stage, cl, params)
    point_labels = _labelled(prep.points, point_labels)
    skin = skel = None
    if params["rigging"]:
        skin, skel = _rig_stage(stage, point_labels, forms, forms_labels)
    labels = point_labels[prep.vertex_map]
    flabels = face_labels_from_vertices(shape.faces, labels) if shape.faces is not None else None
    timings["total"] = time.perf_counter() - t_start
    params = {**params, "cluster_modes": nc}
    return Decomposition(
        shape=shape,
        labels=labels,
        face_labels=flabels,
        n_parts=int(point_labels.max()) + 1,
        prepared=prep,
        point_labels=point_labels,
        weights=W,
        boundary=boundary,
        hierarchy=tree,
        skin_weights=skin,
        skeleton=skel,
        modes=modes,
        articulation=_reported_articulation(ops, modes, a, scores),
        rigidity=rigidity,
        clustering=cl,
        parameters=params,
        timings=timings,
    )


def _cluster_fields(values: np.ndarray, cluster_modes: int | None) -> int:
    """How many of the lowest modes drive the clustering: `cluster_modes` (None: all), up to the
    end of the eigenspace it cuts into (a degenerate eigenspace is taken whole)."""
    nc = len(values) if cluster_modes is None else min(cluster_modes, len(values))
    return group_end(values, nc)


def _clustered(prep: Prepared, W, ops, modes, nc: int, lengths, options: dict, timings: dict):
    """Sec. 5 on the `nc` lowest `modes`: ``(a (nc,), rigidity (n,), FitData, Clustering)``, seconds
    added to ``timings["clustering"]``. The articulation weights are those of the fields that drive it,
    the least articulated of them weighing 1 (every stage after uses these `nc` only)."""
    t = time.perf_counter()
    a, E = articulation(ops, modes.vectors[:, :nc], values=modes.values[:nc])
    data = fit_data(prep.points, modes.vectors[:, :nc], a)
    rigidity = weighted_rigidity(E, a)
    cl = cluster(data, rigidity, W, lengths, n_parts=_initial_count(_graph_pieces(W), options),
                 max_parts=options["max_parts"],
                 counted=_counted(prep, W))
    timings["clustering"] = timings.get("clustering", 0.0) + time.perf_counter() - t
    log.info("clustering: %d parts in %.2f s", cl.n_parts, time.perf_counter() - t)
    return a, rigidity, data, cl


def _beside_clustering(rest, shape, prep: Prepared, W, ops):
    """What is computed beside the clustering (:func:`_after_modes`): all the modes (``rest()``),
    the crease cut the stages after it need (geometry only) and every mode's Eq. 10 score
    (:func:`_reported_articulation`)."""
    modes = rest()
    return modes, _stage_cut(shape, prep, W), articulation(ops, modes.vectors, values=modes.values)[0]


def _reported_articulation(ops, modes, a: np.ndarray, scores: np.ndarray | None = None) -> np.ndarray:
    """Every mode's articulation weight ``(K,)`` on the scale of `a`, the weights of the
    fields that drove the parts (which it holds as they are); `scores`, every mode's Eq. 10
    weight on any scale, if known."""
    k = len(a)
    if k == modes.n_modes:
        return a
    score = articulation(ops, modes.vectors, values=modes.values)[0] if scores is None else scores
    out = score * (a[0] / score[0])
    out[:k] = a
    return out


def _counted(prep: Prepared, W: sp.spmatrix) -> np.ndarray | None:
    """The points the error curve of Sec. 5.2 counts ``(n,) bool``: all but those at an open
    boundary and their neighbours, whose cut neighbourhoods make errors of their own
    (docs/DESIGN.md, "The paper's count, made robust"); None for a closed shape."""
    if prep.boundary is None or not prep.boundary.any():
        return None
    near = prep.boundary | (np.asarray(sp.csr_matrix(W) @ prep.boundary.astype(np.float64)).ravel() > 0)
    return ~near


def _graph_pieces(W: sp.spmatrix) -> tuple[int, int]:
    """The connected pieces of the analysis graph: ``(large, small)``, those of at least
    :data:`SMALL_PIECE` points and those of fewer (each one part, as if alone)."""
    _, comp = csgraph.connected_components(W, directed=False)
    sizes = np.bincount(comp)
    large = int((sizes >= SMALL_PIECE).sum())
    return large, len(sizes) - large


def _initial_count(pieces: tuple[int, int], params: dict) -> int | None:
    """The count Sec. 5's sweep goes up to: with ``count="support"`` the largest over-segmentation
    the merge starts from (:func:`_oversegments`, every piece of the file over-segmented as it
    would be alone, `pieces` those of :func:`_graph_pieces`) or a smaller `initial_parts` (split
    later, :func:`_split_start`); else `initial_parts` or `n_parts`."""
    if params["count"] == "support":
        k = params.get("initial_parts")
        if params["n_parts"] is not None:  # one start for a given count
            return k or _oversegment(OVERSEGMENT, pieces, params)
        counts = _oversegments(pieces, params)
        return k if k is not None and k < counts[0] else counts[-1]  # fewer are split (_split_start)
    return params["n_parts"] if params.get("initial_parts") is None else params["initial_parts"]


def _oversegment(count: int, pieces: tuple[int, int], params: dict) -> int:
    """An over-segmentation's part count: `count` per large piece of the graph and one per small
    piece (`pieces`, :func:`_graph_pieces`; a cloud of many small blobs is no reason for
    18 parts each), at least `n_parts`."""
    large, small = pieces
    return max(count * large + small, 1, params["n_parts"] or 0)


def _rig_stage(st: _Stage, point_labels: np.ndarray, forms, forms_labels) -> tuple[np.ndarray, Skeleton]:
    """Sec. 7 on the final parts: skin weights per input vertex ``(N, J) float32`` and the skeleton,
    seconds in ``timings["rig"]``."""
    t = time.perf_counter()
    if forms is not None:  # only the points whose part changed since are recomputed
        forms = update_forms(st.ops, st.modes.vectors, *forms, forms_labels, point_labels)
    pw, skel = rig(st.prep.points, st.W, st.modes.vectors, st.a, point_labels, n_fields=st.nc, ops=st.ops,
                   timings=st.timings, forms=forms, data=st.data, thickness=st.crease_cut()["thickness"],
                   lengths=st.lengths)
    skin = _skin(pw, st.prep.points, st.prep.vertex_map, st.shape.points, st.prep.subsampled, st.W)
    st.timings["rig"] = time.perf_counter() - t
    log.info("rig: weights and %d-joint skeleton in %.2f s", len(skel.parents), st.timings["rig"])
    return skin, skel


#: at most this many pieces of a file are analysed on their own (the largest);
#: the others take the parts of their nearest analysed point
MAX_PIECES = 32
#: a piece of fewer vertices is one part: too small for the over-segmentation
#: the merge starts from (14 parts of at least 8 points each)
SMALL_PIECE = OVERSEGMENT * 8


def _too_small_to_merge(shape: Shape, options: dict) -> Decomposition:
    """:func:`decompose` of a shape of too few points for the over-segmentation the merge starts
    from: one part, as a small piece, or the count given, swept to directly (the knee's path)."""
    if options["n_parts"] is None:
        log.info("input: %d points, fewer than %d: one part", len(shape.points), SMALL_PIECE)
        return decompose(shape, **{**options, "n_parts": 1, "count": "knee"})
    return decompose(shape, **{**options, "count": "knee"})


def _outward(shape: Shape) -> Shape:
    """:func:`modalparts.shape.outward`, logged when it turns faces round."""
    turned = outward(shape)
    if turned is not shape:
        log.info("input: faces that point inwards turned outwards (%d of %d)",
                 int(np.any(turned.faces != shape.faces, axis=1).sum()), len(shape.faces))
    return turned


def _by_piece(shape, groups: list, options: dict, t_start: float) -> Decomposition:
    """:func:`decompose` of a mesh of several pieces (:func:`modalparts.shape.pieces`):
    each piece as if it were alone (its energy is independent of the others'
    anyway; the budget of analysis points, the modes and the merge then are
    too), the results side by side."""
    if len(groups) > MAX_PIECES:
        log.info("input: %d pieces; the %d largest are analysed, the others labelled by nearest point",
                 len(groups), MAX_PIECES)
        groups = groups[:MAX_PIECES]
    subs = []
    stiffness = options["stiffness"]
    n, faces = len(shape.points), shape.faces
    shapes = [Shape(shape.points[idx], None if faces is None else _faces_within(faces, idx, n),
                    name=f"{shape.name}#{k + 1}") for k, idx in enumerate(groups)]
    counts = _allotted(options["n_parts"], shapes)
    for k, (idx, piece) in enumerate(zip(groups, shapes, strict=True)):
        opts = {**options, "stiffness": None if stiffness is None else np.asarray(stiffness).ravel()[idx],
                "n_parts": counts[k]}
        if len(idx) < SMALL_PIECE:
            opts.update(initial_parts=None)  # one part (decompose's rule for a small shape)
        log.info("piece %d of %d: %d vertices", k + 1, len(groups), len(idx))
        subs.append(decompose(piece, **opts))
    return _stitch(shape, groups, subs, t_start)


def _cloud_pieces(prep: Prepared, W: sp.spmatrix) -> list | None:
    """The separate pieces of a point cloud: the input points of each connected piece of its
    analysis graph `W` of at least 1% of the analysis points (as :func:`modalparts.shape.pieces`
    finds a mesh's), the largest first; None for fewer than two. Each piece's own rigid motions
    are zero modes of one analysis: 30 separate objects leave 174 of them, and no low mode."""
    n_comp, comp = csgraph.connected_components(W, directed=False)
    if n_comp < 2:
        return None
    sizes = np.bincount(comp)
    big = np.flatnonzero(sizes >= max(0.01 * len(comp), MIN_POINTS))
    if len(big) < 2:
        return None
    big = big[np.argsort(-sizes[big], kind="stable")]
    on_input = comp[prep.vertex_map]
    return [np.flatnonzero(on_input == c) for c in big]


def _allotted(n_parts: int | None, shapes: list) -> list:
    """A count given for a file of several pieces, shared among the `shapes` of its pieces by their
    surface area (their points' share for a cloud), largest remainders first, one part each at least
    and one per 8 points at most (a large plate of few vertices); None for each without a count."""
    if n_parts is None:
        return [None] * len(shapes)
    size = np.array([face_areas(s.points, s.faces).sum() if s.faces is not None else len(s.points) for s in shapes])
    cap = np.array([max(1, len(s.points) // 8) for s in shapes])
    ideal = n_parts * size / size.sum()
    k = np.clip(np.floor(ideal), 1, cap).astype(np.int64)
    while k.sum() < n_parts and (k < cap).any():
        k[np.argmax(np.where(k < cap, ideal - k, -np.inf))] += 1
    while k.sum() > n_parts and (k > 1).any():
        k[np.argmin(np.where(k > 1, ideal - k, np.inf))] -= 1
    return [int(c) for c in k]


def _faces_within(faces: np.ndarray, idx: np.ndarray, n: int) -> np.ndarray:
    """The `faces` (over `n` vertices) whose corners are all in `idx`, renumbered to
    positions in `idx`."""
    new = np.full(n, -1, np.int64)
    new[idx] = np.arange(len(idx))
    f = new[faces]
    return f[(f >= 0).all(axis=1)]


def _offsets(sizes) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


def _stitch(shape, groups: list, subs: list, t_start: float) -> Decomposition:
    """One :class:`Decomposition` of `shape` from those of its pieces `subs`
    (input vertices `groups`): analysis points, parts and joints numbered piece
    after piece. `modes` and `articulation` are the largest piece's (the first);
    `pieces` holds every piece's own decomposition."""
    po = _offsets([len(d.prepared.points) for d in subs])
    jo = _offsets([d.n_parts for d in subs])
    points = np.concatenate([d.prepared.points for d in subs])
    vertex_map = np.full(len(shape.points), -1, np.int64)
    for g, d, o in zip(groups, subs, po, strict=False):
        vertex_map[g] = d.prepared.vertex_map + o
    missing = vertex_map < 0
    if missing.any():
        from scipy.spatial import cKDTree

        vertex_map[missing] = cKDTree(points).query(shape.points[missing], workers=-1)[1]
    notes = [f"{len(subs)} separate pieces, each analysed as if alone"]
    notes += [f"piece {k + 1}: {note}" for k, d in enumerate(subs) for note in d.prepared.notes]
    if missing.any():
        notes.append(f"{int(missing.sum())} vertices in no analysed piece: labelled by nearest point")
    faces, rims = None, None
    meshed = [(d, o) for d, o in zip(subs, po, strict=False) if d.prepared.faces is not None]
    if meshed:  # (a piece of fans is analysed as a cloud: shape._fanned)
        faces = np.concatenate([d.prepared.faces + o for d, o in meshed])
        rims = np.concatenate([np.zeros(len(d.prepared.points), bool) if d.prepared.boundary is None
                               else d.prepared.boundary for d in subs])
    prep = Prepared(points, faces, vertex_map, any(d.prepared.subsampled for d in subs), notes, rims)
    point_labels = np.concatenate([d.point_labels + o for d, o in zip(subs, jo, strict=False)])
    labels = point_labels[vertex_map]
    J = int(jo[-1])
    skin, skel = None, None
    if all(d.skin_weights is not None for d in subs):
        skin, ids = _stitch_skins(len(shape.points), groups, [d.skin_weights for d in subs])
        skel = _stitch_skeletons([d.skeleton for d in subs], ids, [np.arange(a, b) for a, b in pairwise(jo)])
        skin[np.flatnonzero(missing), skel.own_joints[labels[missing]]] = 1.0
    timings = {}
    for d in subs:
        for key, v in d.timings.items():
            timings[key] = timings.get(key, 0.0) + v
    timings["total"] = time.perf_counter() - t_start
    main = subs[0]
    return Decomposition(
        shape=shape, labels=labels, face_labels=face_labels_from_vertices(shape.faces, labels), n_parts=J,
        prepared=prep, point_labels=point_labels, weights=sp.block_diag([d.weights for d in subs], format="csr"),
        boundary=_stitch_boundary(subs, jo), hierarchy=_stitch_trees(subs, jo), skin_weights=skin,
        skeleton=skel,
        modes=main.modes, articulation=main.articulation, rigidity=np.concatenate([d.rigidity for d in subs]),
        clustering=_stitch_clusterings([d.clustering for d in subs], po),
        parameters={**main.parameters, "pieces": len(subs)},
        timings=timings, pieces=tuple(subs),
    )


def _stitch_clusterings(cls: list, po: np.ndarray) -> Clustering:
    """The pieces' initial parts side by side; the error curve is the largest piece's."""
    jo = _offsets([c.n_parts for c in cls])
    main = cls[0]
    return Clustering(
        labels=np.concatenate([c.labels + o for c, o in zip(cls, jo, strict=False)]),
        seeds=np.concatenate([c.seeds + o for c, o in zip(cls, po, strict=False)]), n_parts=int(jo[-1]),
        counts=main.counts, peak_error=main.peak_error, curvature=main.curvature,
        errors=np.concatenate([c.errors for c in cls]), candidates={},
    )


def _stitch_boundary(subs: list, jo: np.ndarray) -> dict | None:
    """The pieces' Sec. 6.2 supports and patch groups side by side (None unless every piece has them)."""
    if any(d.boundary is None for d in subs):
        return None
    sups = [d.boundary["supports"] for d in subs]
    kernel = np.concatenate([np.where(s.kernel >= 0, s.kernel + o, -1) for s, o in zip(sups, jo, strict=False)])
    support = sp.block_diag([sp.csr_matrix(s.support) for s in sups]).toarray().astype(bool)
    groups = [[int(p) + int(o) for p in g] for d, o in zip(subs, jo, strict=False) for g in d.boundary["groups"]]
    return {"supports": Supports(kernel, support, np.concatenate([s.radius for s in sups])), "groups": groups}


def _stitch_trees(subs: list, jo: np.ndarray) -> list | None:
    """The pieces' hierarchies as one forest, node ids and parts renumbered (None unless every piece has one)."""
    if any(d.hierarchy is None for d in subs):
        return None
    out, base = [], 0
    for d, o in zip(subs, jo, strict=False):
        for node in d.hierarchy:
            n = dict(node, id=node["id"] + base)
            if node.get("parent") is not None and node["parent"] >= 0:
                n["parent"] = node["parent"] + base
            if "children" in node:
                n["children"] = [c + base for c in node["children"]]
            if node.get("part", -1) >= 0:
                n["part"] = node["part"] + int(o)
            out.append(n)
        base += len(d.hierarchy)
    return out


def _stitch_skins(n: int, rows: list, skins: list) -> tuple[np.ndarray, list]:
    """The pieces' skin weights side by side, ``(n, J)`` float32, piece k's on its input vertices
    `rows[k]`, and each piece's joint ids in it."""
    ko = _offsets([w.shape[1] for w in skins])
    skin = np.zeros((n, int(ko[-1])), np.float32)
    for r, w, o in zip(rows, skins, ko, strict=False):
        skin[r, o:o + w.shape[1]] = w
    return skin, [np.arange(a, b) for a, b in pairwise(ko)]


def _stitch_skeletons(skels: list, ids: list, part_ids: list) -> Skeleton | None:
    """The pieces' skeletons as one forest, piece k's joint j numbered ``ids[k][j]`` and its
    part p ``part_ids[k][p]``: each piece keeps its own root and bones (no bone across the
    empty space between pieces); the first piece's root is the main one."""
    if any(s is None for s in skels):
        return None
    J = int(sum(len(m) for m in ids))
    parents, parts = np.full(J, -1, np.int64), np.zeros(J, np.int64)
    heads, tails, nodes = (np.zeros((J, 3)) for _ in range(3))
    for s, m, pid in zip(skels, ids, part_ids, strict=True):
        parents[m] = np.where(s.parents >= 0, m[np.maximum(s.parents, 0)], -1)
        heads[m], tails[m], nodes[m], parts[m] = s.heads, s.tails, s.nodes, pid[s.part_of]
    edges = np.concatenate([m[s.edges] for s, m in zip(skels, ids, strict=True)]).astype(np.int64).reshape(-1, 2)
    return Skeleton(parents, int(ids[0][skels[0].root]), heads, tails, nodes, edges,
                    np.concatenate([s.edge_weights for s in skels]).astype(np.float64),
                    None if np.array_equal(parts, np.arange(J)) else parts)


@dataclass(frozen=True)
class _Stage:
    """What the stages after the clustering share (built by :func:`_after_modes`)."""

    shape: object
    prep: object
    W: sp.csr_matrix
    ops: object
    modes: object
    a: np.ndarray
    nc: int
    data: object
    lengths: sp.csr_matrix
    timings: dict
    cache: dict = dataclasses.field(default_factory=dict)

    def crease_cut(self) -> dict:
        """:func:`_crease_cut` of the analysis points, computed once (or beside the clustering)."""
        if "cut" not in self.cache:
            self.cache["cut"] = _stage_cut(self.shape, self.prep, self.W)
        return self.cache["cut"]

    def small_merged(self, labels: np.ndarray) -> np.ndarray:
        return merge_small_parts(labels, self.W, _min_part_size(len(self.prep.points)))

    def optimize(self, labels: np.ndarray, forms=None):
        """Sec. 6.2 on `labels`: ``(labels, supports, groups)``."""
        return optimize_boundaries(self.ops, self.prep.points, self.modes.vectors, self.a, labels, self.W,
                                   cluster_modes=self.nc, forms=forms, data=self.data)


def _support_parts(st: _Stage, cl, params: dict):
    """The automatic count by merging (:mod:`modalparts.segmentation.merge`): every
    over-segmentation of :func:`_starts` merged on its own (:func:`_merged`), their medoid
    kept (:func:`modalparts.segmentation.merge.medoid`). Returns what :func:`_after_modes`
    needs: ``(labels, boundary, tree, forms, forms_labels, clustering)``, the clustering with
    the kept start's labels."""
    P = st.prep.points
    cut = st.crease_cut()
    cost = edge_capacities(P, cut["normals"], cut["edges"], thickness=cut["thickness"])
    bm = boundary_measures(P, cut["edges"], cost, cut["thickness"], cut["normals"])
    counts = _oversegments(_graph_pieces(st.W), params)
    if params.get("initial_parts") is not None and params["n_parts"] is None and cl.n_parts < counts[0]:
        starts = _split_start(st, cl.labels, counts)
    else:
        starts = _starts(cl, counts, params)
    # Sec. 6.2 on the first start only: the others merge from their Sec. 5 boundaries (moved onto
    # the creases), which costs less and makes them differ more (docs/DESIGN.md, "Several starts");
    # those others run beside the first on another core where one is free (modalparts.beside)
    rest = starts[1:]
    others = Beside(lambda: [_merged(st, start, bm, params, optimize=False) for _, start in rest]) if rest else None
    runs = [_merged(st, starts[0][1], bm, params)]
    if others is not None:
        t = time.perf_counter()
        runs += others.result()
        if others.forked:  # the child's stage times stayed in the child: the wait is what the merge added
            st.timings["hierarchy"] = st.timings.get("hierarchy", 0.0) + time.perf_counter() - t
    k = medoid([r[0] for r in runs]) if len(runs) > 1 else 0
    labels, boundary, merges, leaf_sizes = runs[k]
    count, start = starts[k]
    if len(runs) > 1:
        log.info("merge: from %s parts into %s; the medoid, from %d, kept",
                 ", ".join(str(c) for c, _ in starts), ", ".join(str(int(r[0].max()) + 1) for r in runs), count)
    if count != cl.n_parts:
        cl = _clustering_at(st.data, cl, count, start)
    return labels, boundary, merge_tree(len(leaf_sizes), merges, leaf_sizes, labels), None, None, cl


def _split_start(st: _Stage, labels: np.ndarray, counts) -> list:
    """A start of fewer parts than the merge needs, grown by Sec. 6.3: round after round, every
    part (largest first) split with its own fields (:func:`_region_splitter`, never past the next
    of `counts`) until none splits or the largest of `counts` is reached. Returns ``[(count, (n,)
    labels)]``, the split at each of `counts` (or where it stopped), relaxed by Lloyd on the whole
    shape as the sweep's counts are; so the merge, not the start, decides the count
    (docs/DESIGN.md, "A start you give is merged as the default's are")."""
    split = _region_splitter(st.ops, st.prep.points, st.modes.vectors, st.W, st.lengths, st.nc,
                             _min_part_size(len(labels)))
    labels = labels.copy()
    whole = np.zeros(len(labels), bool)  # points of parts that did not split
    first = n = int(labels.max()) + 1
    pending, reached = sorted(counts), []
    while pending:
        sizes = np.bincount(labels[~whole & (labels >= 0)], minlength=n)
        todo = np.flatnonzero(sizes)[np.argsort(-sizes[sizes > 0], kind="stable")]
        if not len(todo):
            break
        for p in todo:
            region = labels == p
            sub = split(region, max_parts=min(6, pending[0] - n + 1))
            if sub.max() < 1:
                whole |= region
                continue
            labels[sub > 0] = n + sub[sub > 0] - 1
            n += int(sub.max())
            if n >= pending[0]:
                reached.append((n, labels.copy()))
                pending = [c for c in pending if c > n]
                if not pending:
                    break
    if pending and (not reached or reached[-1][0] < n):  # no part splits any more: the split as it ended
        reached.append((n, labels))
    log.info("merge: the start of %d parts split into %s", first, ", ".join(str(c) for c, _ in reached))
    out = []
    for c, lab in reached:
        out.append((c, lloyd(st.data, lab, _own_fit(st.data, lab, c)[1], st.W)[0]))
    return out


def _oversegments(pieces: tuple[int, int], params: dict) -> list:
    """The counts of the over-segmentations the merge starts from: each of
    :data:`~modalparts.segmentation.merge.OVERSEGMENTS` per large piece of the graph
    (:func:`_oversegment`); with `initial_parts` K above the first of them (and no `n_parts`),
    the same spacing from K."""
    counts = sorted({_oversegment(c, pieces, params) for c in OVERSEGMENTS})
    k = params.get("initial_parts")
    if k is not None and params["n_parts"] is None and k > counts[0]:
        counts = [k + c - counts[0] for c in counts]
    return counts


def _starts(cl, counts: list, params: dict) -> list:
    """The over-segmentations the merge starts from, ``[(count, (n,) labels)]``: the
    clustering's own when `n_parts` is given (a count given is merged to from one start, as
    measured in docs/DESIGN.md, "A part count you give"), else its sweep's `counts`
    (:func:`_oversegments`) that it reached."""
    if params["n_parts"] is not None or not cl.candidates:
        return [(cl.n_parts, cl.labels)]
    starts = [(c, cl.labels if c == cl.n_parts else cl.candidates[c]) for c in counts if c in cl.candidates]
    return starts or [(cl.n_parts, cl.labels)]


def _own_fit(data, labels: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The `count` parts `labels` fitted: each point's error against its own part ``(n,)`` and
    the point each part fits best ``(count,)``, its seed."""
    errors = assigned_errors(data, fit_parts(data, labels, count), labels)
    return errors, best_points(labels, errors)


def _clustering_at(data, cl, count: int, labels: np.ndarray):
    """`cl` with the sweep's parts at `count` (`labels`): their errors against their own part
    and as seeds the point each part fits best (:func:`_own_fit`)."""
    errors, seeds = _own_fit(data, labels, count)
    return dataclasses.replace(cl, labels=labels, n_parts=int(count), seeds=seeds, errors=errors)


def _merged(st: _Stage, labels: np.ndarray, bm, params: dict, *, optimize: bool = True):
    """One start merged: Sec. 6.2 on the over-segmentation `labels` (with `optimize`; without,
    the boundary returned is None), its boundaries onto the creases, the merge, the creases once
    more, parts without an inside given to a neighbour
    (:func:`~modalparts.segmentation.clustering.merge_slivers`). Returns ``(labels, boundary,
    merges, leaf_sizes)``; seconds added to ``timings["boundary"]``, ``["creases"]`` and
    ``["hierarchy"]``."""
    P, timings = st.prep.points, st.timings
    boundary = None
    t = time.perf_counter()
    if params["refine"] and labels.max() > 0 and optimize:
        labels, sup, groups = st.optimize(labels)
        boundary = {"supports": sup, "groups": groups}
    labels = st.small_merged(labels)
    t1 = time.perf_counter()
    cut = st.crease_cut()
    if params["creases"] and labels.max() > 0:
        labels = st.small_merged(snap_to_creases(P, labels, **cut))
    t2 = time.perf_counter()
    n_leaves = int(labels.max()) + 1
    leaf_sizes = np.bincount(labels[labels >= 0], minlength=n_leaves)
    labels, merges = merge_parts(st.ops, P, st.modes.vectors, labels, bm, n_parts=params["n_parts"])
    if params["creases"] and merges and labels.max() > 0:
        snapped = st.small_merged(snap_to_creases(P, labels, **cut))
        if snapped.max() == labels.max():  # a part emptied by the re-cut keeps its old boundary
            labels = snapped
    # slivers left at necks go, unless the count is the user's
    slim = labels if params["n_parts"] is not None else merge_slivers(labels, st.lengths, cut["thickness"])
    if slim.max() < labels.max():
        labels, more = as_merges(labels, slim)
        merges = merges + more
    t3 = time.perf_counter()
    for key, dt in (("boundary", t1 - t), ("creases", t2 - t1), ("hierarchy", t3 - t2)):
        timings[key] = timings.get(key, 0.0) + dt
    log.info("merge: %d parts into %d, %.2f s", n_leaves, int(labels.max()) + 1, t3 - t2)
    return labels, boundary, merges, leaf_sizes


def _knee_parts(st: _Stage, cl, params: dict):
    """The paper's count: Sec. 5's knee (`cl`), Sec. 6.2, the hierarchy of Sec. 6.3
    with its stop rules, the user's count settled, the creases. Returns what
    :func:`_after_modes` needs: ``(labels, boundary, tree, forms, forms_labels, clustering)``."""
    n_parts, refine, hierarchy = params["n_parts"], params["refine"], params["hierarchy"]
    ops, U, P, W, nc, timings = st.ops, st.modes.vectors, st.prep.points, st.W, st.nc, st.timings
    point_labels, boundary = cl.labels, None
    forms = forms_labels = None  # U^T H_P U and U^T S_P U of the parts of `forms_labels`
    if refine and cl.n_parts > 1:
        t = time.perf_counter()
        forms, forms_labels = part_forms(ops, U, cl.labels, cl.n_parts), cl.labels
        point_labels, sup, groups = st.optimize(cl.labels, forms)
        boundary = {"supports": sup, "groups": groups}
        timings["boundary"] = time.perf_counter() - t
        changed = int(np.count_nonzero(point_labels != cl.labels))
        log.info("boundary: %d patch groups, %d points moved, %.2f s", len(groups), changed, timings["boundary"])
    # parts of a seed alone, or emptied by a re-clustering, join their neighbours
    point_labels = st.small_merged(point_labels)
    nodes = None  # the hierarchy's tree
    if hierarchy and refine:
        t = time.perf_counter()
        if forms is not None:
            forms = update_forms(ops, U, *forms, forms_labels, point_labels)
        point_labels, nodes, forms = hierarchical_refinement(
            ops, P, U, float(st.modes.values[nc - 1]), point_labels, W, st.lengths, cluster_modes=nc, forms=forms,
        )
        if n_parts is not None and int(point_labels.max()) + 1 != n_parts:
            before = point_labels
            point_labels, *settled = settle_count(ops, P, U, point_labels, W, st.lengths, n_parts, forms=forms,
                                                  nodes=nodes, cluster_modes=nc)
            forms = tuple(settled)
            log.info("hierarchy: %d parts settled to %d", int(before.max()) + 1, int(point_labels.max()) + 1)
        forms_labels = point_labels
        if point_labels.max() > 0:
            # the boundaries between leaves of different parents, or of merged
            # leaves, were never optimized together: Sec. 6.2 once more
            point_labels, _, _ = st.optimize(point_labels, forms)
            point_labels = st.small_merged(point_labels)
            relabel_leaves(nodes, forms_labels, point_labels)
        timings["hierarchy"] = time.perf_counter() - t
        log.info("hierarchy: %d parts, %d nodes, %.2f s", int(point_labels.max()) + 1, len(nodes),
                 timings["hierarchy"])
    if params.get("creases") and refine and point_labels.max() > 0:
        t = time.perf_counter()
        before = point_labels
        point_labels = st.small_merged(snap_to_creases(P, point_labels, **st.crease_cut()))
        if nodes is not None:
            relabel_leaves(nodes, before, point_labels)
        timings["creases"] = time.perf_counter() - t
        log.info("creases: %d points moved, %.2f s", int(np.count_nonzero(before != point_labels)),
                 timings["creases"])
    tree = None if nodes is None else [n.as_dict() for n in nodes]
    return point_labels, boundary, tree, forms, forms_labels, cl


def _piece_state(state: dict, k: int) -> tuple[dict, np.ndarray]:
    """Piece k of a saved state (:mod:`modalparts.export.state`) as a state of
    one piece, and the input vertices it holds (those whose analysis point is
    in it); its labels keep their global ids."""
    lo, hi = (int(v) for v in state["piece_points"][k:k + 2])
    K = int(np.isfinite(state["values"][k]).sum())
    held = np.flatnonzero((state["vertex_map"] >= lo) & (state["vertex_map"] < hi))
    faces = state["input_faces"]
    if faces is not None:
        faces = _faces_within(faces, held, len(state["input_points"]))
    pf = state.get("faces")
    if pf is not None:
        pf = pf[(pf >= lo).all(axis=1) & (pf < hi).all(axis=1)] - lo
    sub = {**state, "points": state["points"][lo:hi], "W": state["W"][lo:hi, lo:hi].tocsr(),
           "vectors": state["vectors"][3 * lo:3 * hi, :K], "values": state["values"][k, :K],
           "articulation": state["articulation"][k, :K], "cluster_modes": int(state["cluster_modes"][k]),
           "point_labels": state["point_labels"][lo:hi], "vertex_map": state["vertex_map"][held] - lo,
           "input_points": state["input_points"][held], "input_faces": faces, "faces": pf}
    return sub, held


def refine_saved_part(state: dict, part: int, *, n_parts: int | None = None, max_parts: int = 8):
    """Split one part of a saved decomposition (``modes.npz``) with the fields
    optimized for it (Sec. 6.1) and the clustering of Sec. 5.2 restricted to
    it, without recomputing the global modes (the paper's interactive
    refinement); in a file of several pieces, with the modes of the part's piece.

    Returns ``(point_labels, info)``: the analysis points' new labels (the
    first sub-part keeps the id `part`, the others get new ids at the end)
    and a dict with ``part``, ``new_parts`` and ``kappa1``.
    """
    labels = np.asarray(state["point_labels"]).copy()
    n_old = int(labels.max()) + 1
    check_int(part, "part", 0, f"a part id in 0..{n_old - 1}")
    if part >= n_old:
        raise InputError(f"`part` must be a part id in 0..{n_old - 1}, got {part!r}")
    k = int(np.searchsorted(state["piece_points"], np.flatnonzero(labels == part)[0], side="right")) - 1
    st, _ = _piece_state(state, k)
    lo = int(state["piece_points"][k])
    ids, local = np.unique(st["point_labels"], return_inverse=True)  # the piece's parts as 0..j-1
    region = local == np.searchsorted(ids, part)
    if region.sum() < 12:
        raise InputError(f"part {part} has only {int(region.sum())} points; too few to split")
    points, W = st["points"], st["W"]
    ops = arap_operators(points, W)
    sub, kappa1 = refine_part(ops, points, st["vectors"], region, W, _lengths(points, W), n_parts=n_parts,
                              max_parts=max_parts, cluster_modes=st["cluster_modes"])
    sub = merge_small_parts(sub, W, _min_part_size(len(points)))
    n_new = int(sub.max()) + 1
    new_ids = [part] + list(range(n_old, n_old + n_new - 1))
    glob = np.concatenate([ids, new_ids[1:]])  # local id -> global id
    local[region] = np.concatenate([[np.searchsorted(ids, part)], len(ids) + np.arange(n_new - 1)])[sub[region]]
    if st.get("creases") and n_new > 1:
        # the new boundaries, like the saved ones, onto the creases nearby
        cut = _crease_cut(st["input_points"], st["input_faces"], points, st.get("faces"), st["vertex_map"], W,
                          bool(st["subsampled"]))
        mine = [int(np.searchsorted(ids, part))] + list(range(len(ids), len(glob)))
        moved = snap_to_creases(points, local, only=mine, **cut)
        if all((moved == p).any() for p in mine):
            local = moved
    labels[lo:lo + len(points)] = glob[local]
    return labels, {"part": int(part), "new_parts": new_ids, "kappa1": kappa1}


def rig_saved(state: dict, point_labels: np.ndarray) -> tuple[np.ndarray, Skeleton]:
    """Weights per input vertex (float32, a column per joint) and skeleton for new labels of a
    saved decomposition, each piece of the file rigged with its own modes."""
    skins, skels, parts, rows = [], [], [], []
    for k in range(len(state["piece_points"]) - 1):
        st, held = _piece_state(state, k)
        lo = int(state["piece_points"][k])
        glob, local = np.unique(point_labels[lo:lo + len(st["points"])], return_inverse=True)
        cut = _crease_cut(st["input_points"], st["input_faces"], st["points"], st.get("faces"), st["vertex_map"],
                          st["W"], bool(st["subsampled"]))
        pw, skel = rig(st["points"], st["W"], st["vectors"], st["articulation"], local,
                       n_fields=st["cluster_modes"], thickness=cut["thickness"])
        skins.append(_skin(pw, st["points"], st["vertex_map"], st["input_points"], st["subsampled"], st["W"]))
        skels.append(skel)
        parts.append(glob)
        rows.append(held)
    skin, ids = _stitch_skins(len(state["input_points"]), rows, skins)
    return skin, _stitch_skeletons(skels, ids, parts)
