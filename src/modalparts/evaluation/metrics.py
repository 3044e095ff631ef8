"""Segmentation comparison measures of the Princeton Segmentation Benchmark.

Chen, Golovinskiy, Funkhouser, "A Benchmark for 3D Mesh Segmentation",
SIGGRAPH 2009, Sec. 4: Cut Discrepancy (4.1), Hamming Distance (4.2), Rand
Index (4.3), Global and Local Consistency Error (4.4). Where the paper leaves
a detail open (weighting, distances, degenerate cases) this module does what
the benchmark's own evaluation program does (``segEval``,
``EvaluationMethods.h`` of the PSB 1.0 sources), so that numbers are
comparable with the published ones; every such choice is stated where it is
made. All measures are dissimilarities: 0 for identical segmentations.

A segmentation is one integer label per face (a Princeton ``.seg`` file).
Labels are compared only for equality: any integers, in any order, with gaps
or negative values, give the same scores (the benchmark assumes 0..k-1).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from ..errors import InputError
from ..shape import check_faces, check_points

__all__ = [
    "MEASURES",
    "rand_distance",
    "hamming_distance",
    "consistency_error",
    "cut_discrepancy",
    "cut_vertices",
    "face_areas",
    "average_radius",
    "evaluate",
    "leave_one_out",
]

#: Keys of the dictionaries returned by :func:`evaluate` and :func:`leave_one_out`.
MEASURES = ("cut_discrepancy", "hamming", "missing_rate", "false_alarm_rate", "rand_distance", "gce", "lce")

_COMBINE = ("benchmark", "paper")


# ---------------------------------------------------------------------------------------------------------------------
# input checks and shared pieces


def _codes(labels, name: str, n: int | None = None) -> tuple[np.ndarray, int]:
    """Labels as compact codes ``0..k-1`` (in sorted label order) and ``k``."""
    x = np.asarray(labels)
    if x.ndim == 2 and x.shape[1] == 1:
        x = x[:, 0]
    if x.ndim != 1:
        raise InputError(f"`{name}` should be one label per face, shape is {x.shape}")
    if n is not None and len(x) != n:
        raise InputError(f"`{name}` has {len(x)} labels, the mesh has {n} faces")
    if x.dtype == bool or not (np.issubdtype(x.dtype, np.integer) or np.issubdtype(x.dtype, np.floating)):
        raise InputError(f"`{name}` must hold integer labels, dtype is {x.dtype}")
    if np.issubdtype(x.dtype, np.floating):
        bad = ~np.isfinite(x) | (x != np.round(x))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"`{name}` must hold integer labels, entry {i} is {x[i]!r}")
    uniq, codes = np.unique(x, return_inverse=True)
    return codes.ravel().astype(np.int64), len(uniq)


def _pair_codes(a, b, *, empty_ok=False):
    a, ka = _codes(a, "a")
    b, kb = _codes(b, "b")
    if len(a) != len(b):
        raise InputError(f"the labelings differ in length: {len(a)} and {len(b)}")
    if not len(a) and not empty_ok:
        raise InputError("the labelings are empty")
    return a, ka, b, kb


def _contingency(a, ka, b, kb, weights=None) -> sp.csr_matrix:
    """``M[i, j]`` = number (or total weight) of faces with label i in `a` and j in `b`."""
    w = np.ones(len(a)) if weights is None else weights
    return sp.csr_matrix((w, (a, b)), shape=(ka, kb))  # duplicates are summed


def _mesh_arrays(vertices, faces):
    v = check_points(vertices, "vertices")
    return v, _face_array(faces, len(v))


def _face_array(faces, n_vertices: int | None = None) -> np.ndarray:
    if np.asarray(faces).size == 0:
        raise InputError(f"`faces` should have shape (F, 3) with F > 0, shape is {np.shape(faces)}")
    return check_faces(faces, n_vertices)


def face_areas(vertices, faces) -> np.ndarray:
    """Triangle areas ``(F,)``: ``|(v1 - v0) x (v2 - v0)| / 2``."""
    v, f = _mesh_arrays(vertices, faces)
    return _areas(v, f)


def _areas(v, f):
    p = v[f]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def average_radius(vertices, faces) -> float:
    """Average distance from a point on the surface to the surface's centroid.

    As the benchmark computes it (GAPS ``R3Mesh::AverageRadius``): the
    area-weighted mean distance of the face centroids ``c_f`` to the
    area-weighted centroid ``c = sum_f A_f c_f / sum_f A_f``,
    ``avgRadius = sum_f A_f |c_f - c| / sum_f A_f``. The normalizer of the
    Cut Discrepancy (Sec. 4.1).
    """
    v, f = _mesh_arrays(vertices, faces)
    return _average_radius(v, f, _areas(v, f))


def _average_radius(v, f, area) -> float:
    total = area.sum()
    if not total > 0:
        raise InputError("the mesh has zero surface area")
    cf = v[f].mean(axis=1)
    c = area @ cf / total
    return float(area @ np.linalg.norm(cf - c, axis=1) / total)


class _FaceEdges:
    """The unique edges of a triangle list and, grouped by edge, the faces around each."""

    def __init__(self, f: np.ndarray, n_vertices: int):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        face_of = np.tile(np.arange(len(f)), 3)
        keep = e[:, 0] != e[:, 1]  # degenerate (i, i) edges are no edges
        e, face_of = e[keep], face_of[keep]
        key = e[:, 0] * n_vertices + e[:, 1]
        order = np.argsort(key, kind="stable")
        key, e, self.face_of = key[order], e[order], face_of[order]
        self.starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        self.edges = e[self.starts]  # (E, 2), i < j

    def cut_vertices(self, codes: np.ndarray) -> np.ndarray:
        lab = codes[self.face_of]
        cut = np.minimum.reduceat(lab, self.starts) != np.maximum.reduceat(lab, self.starts)
        return np.unique(self.edges[cut].ravel())


class _Mesh:
    """What every comparison on one mesh shares: areas, radius, edge graph, face-edge incidence."""

    def __init__(self, vertices, faces):
        v, f = _mesh_arrays(vertices, faces)
        self.vertices, self.faces = v, f
        self.n_faces = len(f)
        self.area = _areas(v, f)
        self.radius = _average_radius(v, f, self.area)
        self.incidence = _FaceEdges(f, len(v))
        i, j = self.incidence.edges.T
        length = np.maximum(np.linalg.norm(v[i] - v[j], axis=1), 1e-300)  # a stored 0 is no edge to csgraph
        self.graph = sp.csr_matrix((length, (i, j)), shape=(len(v), len(v)))

    def distance_to(self, sources: np.ndarray) -> np.ndarray:
        """Shortest-path length along mesh edges from every vertex to the nearest of `sources`."""
        d = csgraph.dijkstra(self.graph, directed=False, indices=sources, min_only=True)
        far = ~np.isfinite(d)
        if far.any():
            # Deviation: on a mesh of several connected components a vertex may not reach the other cut
            # at all (segEval then adds FLT_MAX to its sum); we take the straight-line distance instead.
            d[far] = cKDTree(self.vertices[sources]).query(self.vertices[far])[0]
        return d


class _Seg:
    """One segmentation on a :class:`_Mesh`: codes, cut vertices, distance field to its cut."""

    def __init__(self, mesh: _Mesh, labels, name: str):
        self.codes, self.k = _codes(labels, name, mesh.n_faces)
        self.cut = mesh.incidence.cut_vertices(self.codes)
        self.field = mesh.distance_to(self.cut) if len(self.cut) else None


def _weights(areas, n: int) -> np.ndarray:
    w = np.asarray(areas, dtype=np.float64).ravel()
    if w.shape != (n,):
        raise InputError(f"`areas` has {w.size} values, the labels {n}")
    if not np.isfinite(w).all() or (w < 0).any():
        raise InputError("`areas` must be finite and non-negative")
    return w


# ---------------------------------------------------------------------------------------------------------------------
# the four measures, each from contingency tables


def _rand(count: sp.csr_matrix) -> float:
    n = float(count.data.sum())
    if n < 2:
        return 0.0

    def pairs(x):
        x = np.asarray(x, dtype=np.float64)
        return float((x * (x - 1) / 2).sum())

    disagree = pairs(count.sum(axis=1)) + pairs(count.sum(axis=0)) - 2 * pairs(count.data)
    return max(disagree / (n * (n - 1) / 2), 0.0)


def rand_distance(a, b) -> float:
    """1 - Rand index of two labelings of the same faces (Sec. 4.3).

    The Rand index is the fraction of face pairs on which the labelings agree
    (both together or both apart). From the contingency table ``n_ij`` with
    row and column sums ``a_i, b_j`` over ``N`` faces::

        1 - RI = (sum_i C(a_i, 2) + sum_j C(b_j, 2) - 2 sum_ij C(n_ij, 2)) / C(N, 2)

    Faces are counted, not weighted by area, as in the paper and in segEval
    (whose ``RI /= (nFaces - 1) / 2`` is an integer division, a relative
    difference of about 1/N for an even N; here ``C(N, 2)`` is exact).

    Parameters
    ----------
    a, b : (F,) int
        Labels of the same faces.

    Returns
    -------
    float
        In [0, 1]; 0 for identical segmentations (up to relabelling).

    Examples
    --------
    >>> rand_distance([0, 0, 1, 1], [0, 0, 0, 1])
    0.5
    """
    return _rand(_contingency(*_pair_codes(a, b, empty_ok=True)))


def _hamming(weighted: sp.csr_matrix) -> tuple[float, float, float]:
    total = float(weighted.data.sum())
    if not total > 0:
        raise InputError("the faces have zero total area")
    rm = (total - float(weighted.max(axis=0).toarray().sum())) / total  # segments of S2 against their best in S1
    rf = (total - float(weighted.max(axis=1).toarray().sum())) / total  # segments of S1 against their best in S2
    rm, rf = max(rm, 0.0), max(rf, 0.0)  # rounding
    return 0.5 * (rm + rf), rm, rf


def hamming_distance(a, b, areas=None) -> tuple[float, float, float]:
    """Hamming distance with its missing and false alarm rates (Sec. 4.2).

    Directional Hamming distance (Huang and Dom 1995): every segment of one
    segmentation is matched with the segment of the other that overlaps it
    most (not a one-to-one matching: two segments may pick the same one), and
    what lies outside its match is summed::

        D_H(S1 => S2) = sum_i || R2_i \\ R1_it ||,   it = argmax_k || R2_i ∩ R1_k ||
        Rm = D_H(S1 => S2) / ||S||,   Rf = D_H(S2 => S1) / ||S||,   HD = (Rm + Rf) / 2

    with ``S1 = a`` the segmentation under test, ``S2 = b`` the reference and
    ``|| . ||`` the total area of a set of faces (segEval's measure; the paper
    allows counts or areas). Splitting a reference segment raises Rm, merging
    reference segments raises Rf.

    Parameters
    ----------
    a : (F,) int
        Labels under test.
    b : (F,) int
        Reference labels.
    areas : (F,) float, default=None
        Face areas (:func:`face_areas`); ``None`` counts faces.

    Returns
    -------
    hd, rm, rf : float
        Each in [0, 1].

    Examples
    --------
    >>> hamming_distance([0, 0, 1, 1], [0, 0, 0, 0])  # a splits the one reference segment
    (0.25, 0.5, 0.0)
    """
    a, ka, b, kb = _pair_codes(a, b)
    w = None if areas is None else _weights(areas, len(a))
    return _hamming(_contingency(a, ka, b, kb, w))


def _consistency(count: sp.csr_matrix, weighted: sp.csr_matrix | None = None) -> tuple[float, float]:
    """GCE, LCE from the face-count table and, for segEval's GCEa/LCEa, the area table."""
    c = count.tocoo()
    freq = c.data  # faces in each (i, j) cell: the sums over faces run over cells
    n = float(freq.sum())
    table = count if weighted is None else weighted
    inter = np.asarray(table[c.row, c.col]).ravel()
    size_1 = np.asarray(table.sum(axis=1)).ravel()[c.row]
    size_2 = np.asarray(table.sum(axis=0)).ravel()[c.col]
    with np.errstate(divide="ignore", invalid="ignore"):
        e12 = np.where(size_1 > 0, 1.0 - inter / size_1, 0.0)  # E(S1, S2, f) = |R1 \ R2| / |R1|
        e21 = np.where(size_2 > 0, 1.0 - inter / size_2, 0.0)
    gce = min(float(freq @ e12), float(freq @ e21)) / n
    lce = float(freq @ np.minimum(e12, e21)) / n
    return max(gce, 0.0), max(lce, 0.0)


def consistency_error(a, b, *, areas=None) -> tuple[float, float]:
    """Global and Local Consistency Error (Sec. 4.4; Martin et al. 2001).

    The local refinement error at face ``f``, with ``R(S, f)`` the segment of
    ``S`` holding it, is ``E(S1, S2, f) = |R(S1, f) \\ R(S2, f)| / |R(S1, f)|``;
    over the ``n`` faces::

        GCE = min(sum_f E(S1, S2, f), sum_f E(S2, S1, f)) / n
        LCE = sum_f min(E(S1, S2, f), E(S2, S1, f)) / n

    GCE is 0 when one segmentation refines the other, LCE when they refine
    each other locally, so the one-segment and the one-face-per-segment
    segmentations score 0 against anything (segEval returns 0 for them
    without computing; the formulas give it anyway).

    Parameters
    ----------
    a, b : (F,) int
        Labels of the same faces.
    areas : (F,) float, default=None
        ``None``: ``|.|`` counts faces; segEval's GCE and LCE (the first two
        columns of its ``.CE`` output, the ones the benchmark reports). Face
        areas: segEval's GCEa and LCEa, where ``|.|`` in ``E`` is a total
        area but the sums still run over faces, unweighted, divided by ``n``.

    Returns
    -------
    gce, lce : float
        Each in [0, 1]; ``lce <= gce``.

    Examples
    --------
    >>> consistency_error([0, 0, 1, 1], [0, 0, 0, 0])  # a refines b
    (0.0, 0.0)
    """
    a, ka, b, kb = _pair_codes(a, b)
    count = _contingency(a, ka, b, kb)
    weighted = None if areas is None else _contingency(a, ka, b, kb, _weights(areas, len(a)))
    return _consistency(count, weighted)


def _cd(mesh: _Mesh, s1: _Seg, s2: _Seg, combine: str) -> float:
    if s1.field is None or s2.field is None:
        return float("nan")  # segEval writes no CD when a segmentation has no cut
    d12 = s2.field[s1.cut]  # d_G(p, C2) for p in C1
    d21 = s1.field[s2.cut]
    if combine == "benchmark":
        mean = (d12.sum() + d21.sum()) / (len(d12) + len(d21))
    else:
        mean = d12.mean() + d21.mean()
    return float(mean / mesh.radius)


def _check_combine(combine):
    if combine not in _COMBINE:
        raise InputError(f"`combine` must be one of {', '.join(map(repr, _COMBINE))}, got {combine!r}")


def cut_vertices(faces, labels) -> np.ndarray:
    """Sorted indices of the vertices on the cut of a face segmentation.

    A cut edge is an edge whose incident faces do not all carry one label (on
    a manifold edge: its two faces differ); border edges, with one face, are
    never cut. The cut's points are the endpoints of its edges, as in segEval.

    Parameters
    ----------
    faces : (F, 3) int
    labels : (F,) int

    Returns
    -------
    (C,) int64
    """
    f = _face_array(faces)
    codes, _ = _codes(labels, "labels", len(f))
    return _FaceEdges(f, int(f.max()) + 1).cut_vertices(codes)


def cut_discrepancy(a, b, vertices, faces, *, combine="benchmark") -> float:
    """Cut Discrepancy (Sec. 4.1): how far apart the cuts of two segmentations lie.

    With ``C1, C2`` the cut vertices (:func:`cut_vertices`), ``d_G`` the
    distance along the surface and ``d_G(p, C) = min_{q in C} d_G(p, q)``::

        DCD(S1 => S2) = mean_{p in C1} d_G(p, C2)

    Distances: shortest paths along the mesh edges, weighted by edge length,
    from all vertices of a cut at once (multi-source Dijkstra, scipy
    ``csgraph``). This is exactly segEval's ``ComputeDistancesFromVertices``;
    the paper says geodesic, which edge paths overestimate by a few percent.
    The normalizer ``avgRadius`` is :func:`average_radius`.

    Parameters
    ----------
    a, b : (F,) int
        Labels of the faces.
    vertices : (V, 3) float
    faces : (F, 3) int
    combine : {"benchmark", "paper"}, default="benchmark"
        ``"benchmark"``: one mean over the points of both cuts,
        ``(sum_C1 d_G(p, C2) + sum_C2 d_G(p, C1)) / (|C1| + |C2|) / avgRadius``,
        what segEval computes and the published numbers use. ``"paper"``: the
        formula as printed, ``(DCD(S1 => S2) + DCD(S2 => S1)) / avgRadius``
        (about twice as large, both directions weighted equally).

    Returns
    -------
    float
        >= 0, or NaN when either segmentation has no cut (a single segment):
        the measure is undefined there and segEval writes no value.

    Examples
    --------
    >>> v = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]]
    >>> f = [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]]
    >>> cut_discrepancy([0, 0, 1, 1], [7, 7, 3, 3], v, f)
    0.0
    """
    _check_combine(combine)
    mesh = _Mesh(vertices, faces)
    return _cd(mesh, _Seg(mesh, a, "a"), _Seg(mesh, b, "b"), combine)


# ---------------------------------------------------------------------------------------------------------------------
# against several references


def _scores(mesh: _Mesh, s1: _Seg, s2: _Seg, combine: str) -> dict:
    count = _contingency(s1.codes, s1.k, s2.codes, s2.k)
    hd, rm, rf = _hamming(_contingency(s1.codes, s1.k, s2.codes, s2.k, mesh.area))
    gce, lce = _consistency(count)
    return {
        "cut_discrepancy": _cd(mesh, s1, s2, combine),
        "hamming": hd,
        "missing_rate": rm,
        "false_alarm_rate": rf,
        "rand_distance": _rand(count),
        "gce": gce,
        "lce": lce,
    }


def _mean(rows: list[dict]) -> dict:
    out = {}
    for key in MEASURES:
        x = np.array([r[key] for r in rows], dtype=np.float64)
        x = x[np.isfinite(x)]  # an undefined CD is left out, as segEval leaves it out of its files
        out[key] = float(x.mean()) if len(x) else float("nan")
    return out


def _references(segmentations, what: str) -> list:
    if isinstance(segmentations, np.ndarray) and segmentations.ndim == 1:
        raise InputError(f"`{what}` must be a list of segmentations, got one array of labels")
    refs = list(segmentations)
    if not refs:
        raise InputError(f"`{what}` is empty: give at least one segmentation")
    return refs


def evaluate(pred_face_labels, mesh_vertices, mesh_faces, human_face_labels_list, *, combine="benchmark") -> dict:
    """Score a face segmentation against human ones with the benchmark's four measures.

    Each measure compares `pred_face_labels` (``S1``, under test) with every
    human segmentation (``S2``, the reference) and is averaged over them, as
    the benchmark does per model.

    Parameters
    ----------
    pred_face_labels : (F,) int
        One label per face of the mesh.
    mesh_vertices : (V, 3) float
    mesh_faces : (F, 3) int
    human_face_labels_list : sequence of (F,) int
        The reference segmentations, at least one.
    combine : {"benchmark", "paper"}, default="benchmark"
        How Cut Discrepancy joins its two directions (:func:`cut_discrepancy`).

    Returns
    -------
    dict
        The keys of :data:`MEASURES`: ``cut_discrepancy`` (mean over the
        references where it is defined; NaN if `pred` has a single segment),
        ``hamming`` with ``missing_rate`` (Rm) and ``false_alarm_rate`` (Rf),
        area-weighted; ``rand_distance`` (1 - Rand index), ``gce`` and ``lce``,
        face counts; and ``n_references``.

    Raises
    ------
    InputError
        A label list has not one entry per face, or the mesh is invalid.

    Examples
    --------
    >>> v = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [1, 1, 0], [2, 1, 0]]
    >>> f = [[0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4]]
    >>> r = evaluate([5, 5, 7, 7], v, f, [[0, 0, 1, 1], [0, 0, 0, 0]])
    >>> r["rand_distance"], r["hamming"], r["cut_discrepancy"], r["n_references"]
    (0.3333333333333333, 0.125, 0.0, 2)
    """
    _check_combine(combine)
    refs = _references(human_face_labels_list, "human_face_labels_list")
    mesh = _Mesh(mesh_vertices, mesh_faces)
    pred = _Seg(mesh, pred_face_labels, "pred_face_labels")
    humans = [_Seg(mesh, h, f"human_face_labels_list[{i}]") for i, h in enumerate(refs)]
    out = _mean([_scores(mesh, pred, h, combine) for h in humans])
    out["n_references"] = len(humans)
    return out


def leave_one_out(human_face_labels_list, vertices, faces, *, combine="benchmark") -> dict:
    """The human baseline: each human segmentation scored against the others.

    Every human segmentation in turn is scored like a prediction by
    :func:`evaluate` against all the others, and the scores are averaged over
    the humans. For the symmetric measures this is the mean over all pairs of
    humans, which the benchmark's ``groupSegEval`` reports; Rm and Rf get both
    directions of every pair, so they come out equal.

    Parameters
    ----------
    human_face_labels_list : sequence of (F,) int
        At least two segmentations of the mesh.
    vertices : (V, 3) float
    faces : (F, 3) int
    combine : {"benchmark", "paper"}, default="benchmark"
        As in :func:`cut_discrepancy`.

    Returns
    -------
    dict
        The keys of :data:`MEASURES`, and ``n_references`` (the number of humans).
    """
    _check_combine(combine)
    refs = _references(human_face_labels_list, "human_face_labels_list")
    if len(refs) < 2:
        raise InputError(f"leave-one-out needs at least two segmentations, got {len(refs)}")
    mesh = _Mesh(vertices, faces)
    segs = [_Seg(mesh, h, f"human_face_labels_list[{i}]") for i, h in enumerate(refs)]
    n = len(segs)
    pair = {}
    for i in range(n):  # a loop over pairs of segmentations (<= 20 x 20), not over faces
        for j in range(i + 1, n):
            s = _scores(mesh, segs[i], segs[j], combine)
            pair[i, j] = s
            pair[j, i] = {**s, "missing_rate": s["false_alarm_rate"], "false_alarm_rate": s["missing_rate"]}
    out = _mean([_mean([pair[i, j] for j in range(n) if j != i]) for i in range(n)])
    out["n_references"] = n
    return out
