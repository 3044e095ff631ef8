"""decompose(): the one place that chains the stages of the paper.

Deviation from the paper, measured: the initial clustering (Sec. 5.2) is
driven by the lowest ``cluster_modes=20`` of the ``n_modes=100`` modes. The
local error ``l_ij(U)`` summed over all 100 modes with the Eq. 10 weights is
dominated by the many higher modes, which no piecewise rigid motion fits:
inside a part the smallest error is then 60% of the largest (capsule chain,
3 parts), boundaries drift into the joints' necks and the error curve of
Fig. 4 has no knee. With the 20 lowest modes: synthetic chains and stars
at 97-99% of their true parts and with the right automatic count (with all
100: 93-98% at the given count, the automatic count wrong on all five), PSB
dev 1 - Rand 0.153 against 0.230. All modes are still computed, and the
span of all of them is what the locally optimized fields of Sec. 6 use.
"""

from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp
from threadpoolctl import threadpool_limits

from . import __version__
from .articulation import articulation, group_end, weighted_rigidity
from .boundary import kernels_and_supports, optimize_boundaries
from .clustering import cluster, merge_small_parts
from .creases import crease_normals, snap_to_creases
from .energy import arap_hessian, arap_operators
from .errors import InputError, check_int
from .hierarchy import hierarchical_refinement, refine_part, relabel_leaves, settle_count
from .local_modes import part_forms, update_forms
from .modes import compute_modes
from .neighborhood import KINDS, neighborhood
from .result import Decomposition
from .rigid_fit import fit_data, fit_parts, local_errors
from .shape import as_shape, mesh_edges, prepare, vertex_normals
from .skeleton import Skeleton, skeleton
from .weights import association_weights

__all__ = ["decompose", "refine_saved_part", "rig", "rig_saved", "face_labels_from_vertices"]

log = logging.getLogger(__name__)


def face_labels_from_vertices(faces: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Each face's part: the label two or three of its vertices share, else its first vertex's."""
    lf = labels[faces]
    out = lf[:, 0].copy()
    m12 = lf[:, 1] == lf[:, 2]
    out[m12] = lf[m12, 1]
    return out


def stiffness_per_point(stiffness, vertex_map: np.ndarray, n_points: int) -> np.ndarray:
    """Average a per-input-vertex stiffness over the input vertices of each analysis point."""
    s = np.asarray(stiffness, dtype=np.float64).ravel()
    if s.shape != vertex_map.shape:
        raise InputError(f"`stiffness` needs one value per input vertex ({len(vertex_map)}), got {s.size}")
    if not np.isfinite(s).all() or (s <= 0).any():
        raise InputError("`stiffness` values must be positive and finite")
    total = np.bincount(vertex_map, weights=s, minlength=n_points)
    count = np.bincount(vertex_map, minlength=n_points)
    return total / np.maximum(count, 1)


def _lengths(points: np.ndarray, W: sp.spmatrix) -> sp.csr_matrix:
    c = sp.coo_matrix(W)
    d = np.linalg.norm(points[c.row] - points[c.col], axis=1)
    return sp.csr_matrix((np.maximum(d, 1e-300), (c.row, c.col)), shape=W.shape)


def _crease_cut(input_points, input_faces, points, faces, vertex_map, W, subsampled) -> dict:
    """The graph and band of :func:`modalparts.creases.snap_to_creases` on the
    analysis `points`, as its keyword arguments ``edges`` ``(E, 2)``,
    ``normals`` ``(n, 3)`` and ``band``.

    A mesh cuts along its edges (for a subsample, its cells' adjacencies,
    `faces`) with the normals of its smoothed surface
    (:func:`modalparts.creases.crease_normals`; a subsample's faces turned to
    agree with the input's vertex normals averaged over each analysis point's
    input vertices, `vertex_map`), in a band of 0.25 of the smaller part's
    extent (the scan in snap_to_creases). A cloud cuts along its
    neighbourhood graph `W` with unsmoothed normals, in a band of 0.3.

    Why a cloud's band is wider: its graph is wider than a mesh's one-ring
    (about 12 neighbours against 6), and its joints bend over a wider zone,
    so its Sec. 6 boundaries lie farther out along a limb than the mesh's,
    beyond the crease that a quarter of the extent reaches. Measured: PSB 1,
    81 and 201 sampled as clouds against the humans 0.118 / 0.038 / 0.158
    with 0.25, 0.121 / 0.038 / 0.058 with 0.3 (their meshes 0.080 / 0.032 /
    0.063), so the cloud/mesh gap went from +0.046 to +0.014; 0.35 and 0.4
    gave +0.018 and +0.021. The 9 PSB models as clouds of their vertices:
    0.134 -> 0.132. The 0.3 was chosen on the three clouds that measure the
    gap (the vertex clouds are a second, mixed check), and it follows the
    input's kind, not its graph: a mesh analysed with a k-NN neighbourhood
    keeps 0.25, untested."""
    n = len(points)
    if input_faces is not None and faces is not None:
        reference = None
        if subsampled:
            vn = vertex_normals(input_points, input_faces, missing=0.0)  # unused vertices add nothing
            reference = np.stack([np.bincount(vertex_map, weights=vn[:, c], minlength=n) for c in range(3)], axis=1)
        edges = mesh_edges(faces)
        return {"edges": edges, "normals": crease_normals(points, edges, faces, reference), "band": 0.25}
    g = sp.triu(sp.coo_matrix(W), k=1).tocoo()
    edges = np.unique(np.column_stack([g.row, g.col]).astype(np.int64), axis=0)
    # no smoothing: a cloud's radius graph spans thin parts from side to side, and smoothing
    # flattens them (PSB 201 as a cloud: 0.158 against the humans unsmoothed, 0.201 after 150 rounds)
    return {"edges": edges, "normals": crease_normals(points, edges, iterations=0), "band": 0.3}


def _skin(weights: np.ndarray, analysis_points: np.ndarray, vertex_map: np.ndarray, input_points: np.ndarray,
          subsampled: bool) -> np.ndarray:
    """Skin weights per input vertex, float32 rows summing to 1: its analysis
    point's weights, or, for a subsampled input, the inverse-distance blend of
    its 4 nearest analysis points, counting only those whose dominant part the
    vertex's own point weights too, so the skin stays smooth without reaching
    across to parts that do not touch it."""
    if not subsampled or len(analysis_points) < 4:
        out = weights[vertex_map]
    else:
        from scipy.spatial import cKDTree

        d, nn = cKDTree(analysis_points).query(input_points, k=4)
        own = weights[vertex_map]
        w = 1.0 / np.maximum(d, 1e-12 * (np.ptp(input_points, axis=0).max() or 1.0))
        dom = np.argmax(weights[nn], axis=2)
        w = w * (np.take_along_axis(own, dom, axis=1) > 0)
        w[:, 0] += (w.sum(axis=1) == 0)
        out = np.einsum("nk,nkj->nj", w, weights[nn]) / w.sum(axis=1, keepdims=True)
    out = out.astype(np.float32)
    return out / out.sum(axis=1, keepdims=True)


def _min_part_size(n: int) -> int:
    """Smallest part kept: 0.2% of the analysis points, at least 8."""
    return max(8, int(0.002 * n))


def rig(points: np.ndarray, W: sp.spmatrix, U: np.ndarray, a: np.ndarray, labels: np.ndarray, *,
        n_fields: int = 20, ops=None, timings: dict | None = None,
        forms: tuple[np.ndarray, np.ndarray] | None = None, data=None) -> tuple[np.ndarray, Skeleton]:
    """Association weights (Sec. 7.1) and skeleton (Sec. 7.2) of a decomposition's analysis points.

    Kernels and supports are those of the final parts, from the errors of the
    `n_fields` lowest modes (the ones that drive the clustering). Seconds of
    each stage go to `timings` (keys ``weights``, ``skeleton``) when given;
    `forms` are the parts' reduced matrices and `data` the :func:`fit_data` of
    the `n_fields` lowest modes, if already known.
    Returns ``(weights (n, J), Skeleton)``.
    """
    t = time.perf_counter()
    ops = arap_operators(points, W) if ops is None else ops
    J = int(labels.max()) + 1
    nc = min(n_fields, U.shape[1])
    data = fit_data(points, U[:, :nc], a[:nc]) if data is None else data
    sup = kernels_and_supports(local_errors(data, fit_parts(data, labels, J)), labels, W)
    weights = association_weights(ops, points, U, labels, sup, W, n_fields=nc, forms=forms)
    t1 = time.perf_counter()
    skel = skeleton(points, labels, weights, sup.kernel, W)
    if timings is not None:
        timings["weights"] = t1 - t
        timings["skeleton"] = time.perf_counter() - t1
    return weights, skel


def decompose(
    shape,
    *,
    n_modes: int = 100,
    n_parts: int | None = None,
    initial_parts: int | None = None,
    max_parts: int = 20,
    neighborhood_kind: str = "auto",
    radius: float | None = None,
    k: int = 10,
    max_points: int = 20000,
    backend: str = "auto",
    refine: bool = True,
    hierarchy: bool = True,
    creases: bool = True,
    cluster_modes: int | None = 20,
    stiffness=None,
    rigging: bool = True,
    rng=0,
) -> Decomposition:
    """Decompose a shape into near-rigid parts (Sections 4-5 of the paper).

    Parameters
    ----------
    shape : Shape, path or (N, 3) array
    n_modes : int, default=100
        Non-trivial modes used (``N_t``).
    n_parts : int or None, default=None
        Part count of the result; ``None`` picks it at the sharpest knee of
        the error curve (Fig. 4), and the hierarchy settles it. Given, it is
        Section 5's count too, and after the hierarchy its leaves are merged
        or split until there are `n_parts`
        (:func:`modalparts.hierarchy.settle_count`): the hierarchy alone
        ends near the same count from any start, whatever was asked (the
        cow asked for 15 parts gave 10). The count can fall short when no
        part splits or a later stage empties one, and stay above it when
        pieces of the shape cannot merge (logged).
    initial_parts : int or None, default=None
        Section 5's count, from which the hierarchy starts (default
        `n_parts`, else the automatic count): the paper's Fig. 8b runs from
        5 and from 12 (``benchmarks/count_independence.py``). Needs
        `hierarchy` and `refine`.
    max_parts : int, default=20
        Largest count tried when ``n_parts`` is None.
    neighborhood_kind : {"auto", "ring", "radius", "knn"}, default="auto"
    radius : float or None, default=None
        Ball radius for ``"radius"`` (default from the point spacing).
    k : int, default=10
        Neighbour count for ``"knn"``.
    max_points : int, default=20000
        Larger inputs are analysed on a well-spread subsample of about this size.
    backend : {"auto", "cholmod", "splu"}, default="auto"
        Sparse factorization of the eigensolver.
    cluster_modes : int or None, default=20
        How many of the lowest modes drive the initial clustering (Sec. 5.2);
        ``None`` uses all (the paper). The boundary optimization uses the
        span of all modes. See the module docstring for why.
    hierarchy : bool, default=True
        Refine every part hierarchically (Sec. 6.3): a part is split with
        its own fields while its ``kappa_1`` is below ``lambda_Nt``, its
        softest field has a joint and the split stiffens it; then adjacent
        parts whose union would stop the refinement are merged
        (:func:`modalparts.hierarchy.hierarchical_refinement`). Without it
        the result depends on the initial count (the horse from 5 and from
        12 initial parts: 1 - RI 0.37 apart; with it 0.02).
    creases : bool, default=True
        After Section 6 (with `refine`), move every boundary between two
        parts onto the cheapest cut, across concave creases, within a band
        around it (:func:`modalparts.creases.snap_to_creases`; not in the
        paper). PSB dev 1 - Rand: 0.143 -> 0.096 with `hierarchy` (0.160 ->
        0.120 without); the PSB models as clouds of their vertices 0.165 ->
        0.132. A cloud's Sec. 6 boundaries lie farther from the creases, so
        its band is wider (:func:`_crease_cut`).
    stiffness : (N,) float or None, default=None
        Per input vertex, a positive factor on the energy weights of its
        edges (the paper's Sec. 9): below 1 softens, e.g. at a joint the
        decomposition should cut.
    refine : bool, default=True
        Section 6: optimize the boundaries between parts (Sec. 6.2) and, with
        `hierarchy`, refine them (Sec. 6.3); ``False`` gives the initial
        decomposition of Sec. 5.
    rng : int or numpy.random.Generator, default=0

    Returns
    -------
    Decomposition
    """
    t_start = time.perf_counter()
    shape = as_shape(shape)
    if neighborhood_kind not in KINDS:
        raise InputError(f"unknown neighborhood kind {neighborhood_kind!r}; choose one of {', '.join(KINDS)}")
    # parameters are checked before the expensive stages, not after them
    max_parts = check_int(max_parts, "max_parts", 2)
    check_int(n_modes, "n_modes", 1)
    if n_parts is not None:
        check_int(n_parts, "n_parts", 1)
    if initial_parts is not None:
        check_int(initial_parts, "initial_parts", 1)
        if not (hierarchy and refine):
            raise InputError("initial_parts (--initial-parts) is where the hierarchy starts and needs it: not with "
                             "hierarchy=False or refine=False (--no-hierarchy, --no-refine); there n_parts is the "
                             "count")
    if cluster_modes is not None:
        check_int(cluster_modes, "cluster_modes", 1)
    seed = rng if isinstance(rng, (int, np.integer)) else None
    rng = np.random.default_rng(rng)
    timings = {}

    t = time.perf_counter()
    prep = prepare(shape, max_points=max_points)
    for note in prep.notes:
        log.info("input: %s", note)
    point_stiffness = None
    if stiffness is not None:
        point_stiffness = stiffness_per_point(stiffness, prep.vertex_map, len(prep.points))
    W = neighborhood(prep.points, prep.faces, kind=neighborhood_kind, radius=radius, k=k, stiffness=point_stiffness)
    ops = arap_operators(prep.points, W)
    H = arap_hessian(prep.points, W, ops=ops)
    timings["hessian"] = time.perf_counter() - t
    log.info("hessian: %d points, %d nonzeros, %.2f s", len(prep.points), H.nnz, timings["hessian"])

    log.info("modes: computing %d eigenmodes ...", n_modes)
    modes = compute_modes(H, n_modes, points=prep.points, rng=rng, backend=backend)
    timings["modes"] = modes.seconds

    # the stages after the eigensolve multiply many small matrices: one BLAS
    # thread each (measured on the cow, 11.7k points, with the other core busy:
    # the rig 12.7 s with two threads, 2.2 s with one)
    limiter = threadpool_limits(limits=1, user_api="blas")
    try:
        params = {"n_modes": int(modes.n_modes), "n_parts": n_parts, "initial_parts": initial_parts,
                  "max_parts": max_parts, "neighborhood": neighborhood_kind, "radius": radius, "k": k,
                  "max_points": max_points,
                  "backend": modes.backend, "refine": refine, "hierarchy": hierarchy, "creases": creases,
                  "cluster_modes": cluster_modes,
                  "stiffness": stiffness is not None, "rigging": rigging, "seed": seed, "version": __version__}
        return _after_modes(shape, prep, W, ops, modes, params, timings, t_start)
    finally:
        limiter.restore_original_limits()


def _after_modes(shape, prep, W, ops, modes, params: dict, timings: dict, t_start: float) -> Decomposition:
    """Sections 5-7 on computed modes (called by :func:`decompose`, with its parameters in `params`)."""
    n_parts, max_parts, cluster_modes = params["n_parts"], params["max_parts"], params["cluster_modes"]
    refine, hierarchy, rigging = params["refine"], params["hierarchy"], params["rigging"]
    t = time.perf_counter()
    a, E = articulation(ops, modes.vectors, values=modes.values)
    nc = modes.n_modes if cluster_modes is None else min(cluster_modes, modes.n_modes)
    nc = group_end(modes.values, nc)  # a degenerate eigenspace is taken whole
    rigidity = weighted_rigidity(E[:, :nc], a[:nc])
    data = fit_data(prep.points, modes.vectors[:, :nc], a[:nc])
    lengths = _lengths(prep.points, W)
    counted = None
    if prep.boundary is not None and prep.boundary.any():
        # the error curve leaves out the points at an open boundary and their
        # neighbours: their neighbourhoods are cut, their local errors are
        # artefacts of the hole, not articulation (a holed PSB 81 chose 10
        # parts instead of 11 without this)
        near = prep.boundary | (np.asarray(sp.csr_matrix(W) @ prep.boundary.astype(np.float64)).ravel() > 0)
        counted = ~near
    start = n_parts if params.get("initial_parts") is None else params["initial_parts"]
    cl = cluster(data, rigidity, W, lengths, n_parts=start, max_parts=max_parts, counted=counted)
    timings["clustering"] = time.perf_counter() - t
    log.info("clustering: %d parts in %.2f s", cl.n_parts, timings["clustering"])

    point_labels = cl.labels
    boundary = None
    forms = None  # U^T H_P U and U^T S_P U of the parts of `forms_labels`, shared by Sec. 6.2 and Sec. 7.1
    if refine and cl.n_parts > 1:
        t = time.perf_counter()
        forms, forms_labels = part_forms(ops, modes.vectors, cl.labels, cl.n_parts), cl.labels
        point_labels, sup, groups = optimize_boundaries(ops, prep.points, modes.vectors, a, cl.labels, W,
                                                        cluster_modes=nc, forms=forms, data=data)
        boundary = {"supports": sup, "groups": groups}
        timings["boundary"] = time.perf_counter() - t
        changed = int(np.count_nonzero(point_labels != cl.labels))
        log.info("boundary: %d patch groups, %d points moved, %.2f s", len(groups), changed, timings["boundary"])
    # parts of a seed alone, or emptied by a re-clustering, join their neighbours
    point_labels = merge_small_parts(point_labels, W, _min_part_size(len(prep.points)))
    nodes = None  # the hierarchy's tree
    if hierarchy and refine:
        t = time.perf_counter()
        if forms is not None:
            forms = update_forms(ops, modes.vectors, *forms, forms_labels, point_labels)
        point_labels, nodes, forms = hierarchical_refinement(
            ops, prep.points, modes.vectors, float(modes.values[nc - 1]), point_labels, W, lengths, cluster_modes=nc,
            forms=forms,
        )
        if n_parts is not None and int(point_labels.max()) + 1 != n_parts:
            before = point_labels
            point_labels, *settled = settle_count(ops, prep.points, modes.vectors, point_labels, W, lengths, n_parts,
                                                  forms=forms, nodes=nodes, cluster_modes=nc)
            forms = tuple(settled)
            log.info("hierarchy: %d parts settled to %d", int(before.max()) + 1, int(point_labels.max()) + 1)
        forms_labels = point_labels
        if point_labels.max() > 0:
            # the boundaries between leaves of different parents, or of merged
            # leaves, were never optimized together: Sec. 6.2 once more
            point_labels, _, _ = optimize_boundaries(ops, prep.points, modes.vectors, a, point_labels, W,
                                                     cluster_modes=nc, forms=forms, data=data)
            point_labels = merge_small_parts(point_labels, W, _min_part_size(len(prep.points)))
            relabel_leaves(nodes, forms_labels, point_labels)
        timings["hierarchy"] = time.perf_counter() - t
        log.info("hierarchy: %d parts, %d nodes, %.2f s", int(point_labels.max()) + 1, len(nodes),
                 timings["hierarchy"])
    if params.get("creases") and refine and point_labels.max() > 0:
        t = time.perf_counter()
        before = point_labels
        point_labels = snap_to_creases(prep.points, point_labels, **_crease_cut(
            shape.points, shape.faces, prep.points, prep.faces, prep.vertex_map, W, prep.subsampled))
        point_labels = merge_small_parts(point_labels, W, _min_part_size(len(prep.points)))
        if nodes is not None:
            relabel_leaves(nodes, before, point_labels)
        timings["creases"] = time.perf_counter() - t
        log.info("creases: %d points moved, %.2f s", int(np.count_nonzero(before != point_labels)),
                 timings["creases"])
    tree = None if nodes is None else [n.as_dict() for n in nodes]
    skin = skel = None
    if rigging:
        t = time.perf_counter()
        if forms is not None:  # only the points whose part changed since are recomputed
            forms = update_forms(ops, modes.vectors, *forms, forms_labels, point_labels)
        pw, skel = rig(prep.points, W, modes.vectors, a, point_labels, n_fields=nc, ops=ops, timings=timings,
                       forms=forms, data=data)
        skin = _skin(pw, prep.points, prep.vertex_map, shape.points, prep.subsampled)
        timings["rig"] = time.perf_counter() - t
        log.info("rig: weights and %d-joint skeleton in %.2f s", len(skel.parents), timings["rig"])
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
        articulation=a,
        rigidity=rigidity,
        clustering=cl,
        parameters=params,
        timings=timings,
    )


def refine_saved_part(state: dict, part: int, *, n_parts: int | None = None, max_parts: int = 8):
    """Split one part of a saved decomposition (``modes.npz``) with the fields
    optimized for it (Sec. 6.1) and the clustering of Sec. 5.2 restricted to
    it, without recomputing the global modes (the paper's interactive refinement).

    Returns ``(point_labels, info)``: the analysis points' new labels (the
    first sub-part keeps the id `part`, the others get new ids at the end)
    and a dict with ``part``, ``new_parts`` and ``kappa1``.
    """
    labels = np.asarray(state["point_labels"]).copy()
    n_old = int(labels.max()) + 1
    check_int(part, "part", 0, f"a part id in 0..{n_old - 1}")
    if part >= n_old:
        raise InputError(f"`part` must be a part id in 0..{n_old - 1}, got {part!r}")
    region = labels == part
    if region.sum() < 12:
        raise InputError(f"part {part} has only {int(region.sum())} points; too few to split")
    points, W = state["points"], state["W"]
    ops = arap_operators(points, W)
    sub, kappa1 = refine_part(ops, points, state["vectors"], region, W, _lengths(points, W), n_parts=n_parts,
                              max_parts=max_parts, cluster_modes=int(state["cluster_modes"]))
    sub = merge_small_parts(sub, W, _min_part_size(len(points)))
    k = int(sub.max()) + 1
    new_ids = [part] + list(range(n_old, n_old + k - 1))
    labels[region] = np.asarray(new_ids)[sub[region]]
    if state.get("creases") and k > 1:
        # the new boundaries, like the saved ones, onto the creases nearby
        cut = _crease_cut(state["input_points"], state["input_faces"], points, state.get("faces"),
                          state["vertex_map"], W, bool(state["subsampled"]))
        moved = snap_to_creases(points, labels, only=new_ids, **cut)
        if all((moved == p).any() for p in new_ids):
            labels = moved
    return labels, {"part": int(part), "new_parts": new_ids, "kappa1": kappa1}


def rig_saved(state: dict, point_labels: np.ndarray) -> tuple[np.ndarray, Skeleton]:
    """Weights per input vertex (float32) and skeleton for new labels of a saved decomposition."""
    points, W = state["points"], state["W"]
    pw, skel = rig(points, W, state["vectors"], state["articulation"], point_labels,
                   n_fields=int(state["cluster_modes"]))
    return _skin(pw, points, state["vertex_map"], state["input_points"], state["subsampled"]), skel
