"""Input shapes: the Shape type, validation, cleanup and subsampling.

A :class:`Shape` is what the user gave us, indexed exactly like the input
file (:func:`load` reads it with :mod:`modalparts.readers`). The analysis runs
on a cleaned (and, for large inputs, subsampled) copy; :func:`prepare` builds
it together with the map that carries results back to every input vertex, so
every output stays indexed like the input.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from .errors import InputError, check_int
from .readers import MESH_FORMATS, POINT_FORMATS, read, up_axis

__all__ = [
    "Shape",
    "Prepared",
    "load",
    "as_shape",
    "mesh_edges",
    "vertex_normals",
    "nearest_seed",
    "least_per_label",
    "spread_sample",
    "line_spacing",
    "prepare",
    "pieces",
    "outward",
    "MESH_FORMATS",
    "POINT_FORMATS",
]

MIN_POINTS = 10
STRAY_SAMPLE = 20000  # points whose 8th-neighbour distances give the stray test's median
# the range of coordinates computed with: the fourth powers in squared triangle areas overflow from 1e77
# and vanish below a size of 1e-77 (a shape of 1e-85 had "every face has zero area")
MAX_COORDINATE, MIN_SIZE = 1e50, 1e-50


@dataclass(frozen=True, eq=False)
class Shape:
    """A triangle mesh or a point cloud, indexed like its input file.

    Parameters
    ----------
    points : (N, 3) float64
        Vertex or point positions.
    faces : (F, 3) int64 or None
        Triangles (vertex indices) of a mesh; ``None`` for a point cloud.
    name : str, default="shape"
        A label for logs and outputs (the file stem when loaded).
    polygon_of : (F,) int64 or None
        For each triangle the number of the file's face it came from, when the
        file has faces of more than three vertices (the loader splits them into
        triangles); every number ``0..P-1`` has a triangle. ``None`` when each
        triangle is a face of the file. Per-face outputs (``faces.seg``) follow it.
    up : (3,) float64 or None
        The file's up axis, a unit vector, where its format defines one (glTF:
        +Y); ``None`` when it does not (OBJ, OFF, PLY, STL, point files), unless
        given (``decompose(up=)``, ``--up``). The pictures draw it upwards.
    """

    points: np.ndarray
    faces: np.ndarray | None = None
    name: str = "shape"
    polygon_of: np.ndarray | None = None
    up: np.ndarray | None = None

    def __post_init__(self):
        points, faces = _validate(self.points, self.faces)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "faces", faces)
        object.__setattr__(self, "polygon_of", _check_polygon_of(self.polygon_of, faces))
        object.__setattr__(self, "up", _check_up(self.up))

    @property
    def is_mesh(self) -> bool:
        """True when the shape has faces."""
        return self.faces is not None

    @property
    def diagonal(self) -> float:
        """Length of the bounding-box diagonal."""
        return float(np.linalg.norm(np.ptp(self.points, axis=0)))


def check_points(points, name: str = "points") -> np.ndarray:
    """`points` as finite float64 ``(N, 3)``, or an :class:`InputError` naming `name`."""
    try:
        points = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"`{name}` must be numeric, got {exc}") from None
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"`{name}` should have shape (N, 3), shape is {points.shape}")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise InputError(
            f"{int(bad.sum())} of {len(points)} {name} have NaN or infinite coordinates "
            f"(first at index {int(np.flatnonzero(bad)[0])})"
        )
    return points


def check_faces(faces, n_points: int | None = None) -> np.ndarray:
    """`faces` as int64 ``(F, 3)`` indexing ``0..n_points-1`` (any non-negative index if None)."""
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"`faces` should have shape (F, 3), shape is {faces.shape}")
    if not np.issubdtype(faces.dtype, np.integer):
        raise InputError(f"`faces` must hold integers, dtype is {faces.dtype}")
    faces = faces.astype(np.int64)
    top = int(faces.max()) + 1 if n_points is None else n_points
    if faces.min() < 0 or faces.max() >= top:
        raise InputError(f"`faces` index vertices outside 0..{top - 1} (min {faces.min()}, max {faces.max()})")
    return faces


def _validate(points, faces):
    points = check_points(points)
    if len(points) < MIN_POINTS:
        raise InputError(f"too few points: {len(points)}, at least {MIN_POINTS} are needed")
    big = np.abs(points).max()
    if big > MAX_COORDINATE:
        raise InputError(f"coordinates as large as {big:.3g}: beyond {MAX_COORDINATE:g} the computation "
                         "overflows; scale the shape down")
    size = np.linalg.norm(np.ptp(points, axis=0))
    if 0 < size < MIN_SIZE:
        raise InputError(f"the shape spans only {size:.3g}: below {MIN_SIZE:g} the computation underflows; "
                         "scale it up")
    if faces is not None:
        faces = None if np.asarray(faces).size == 0 else check_faces(faces, len(points))
    return np.ascontiguousarray(points), faces


def _check_polygon_of(polygon_of, faces):
    if polygon_of is None:
        return None
    polygon_of = np.asarray(polygon_of)
    n_faces = 0 if faces is None else len(faces)
    if polygon_of.shape != (n_faces,) or not np.issubdtype(polygon_of.dtype, np.integer):
        raise InputError(f"`polygon_of` should hold one integer per face ({n_faces}), "
                         f"got shape {polygon_of.shape} of {polygon_of.dtype}")
    if faces is None:
        return None
    polygon_of = polygon_of.astype(np.int64)
    if polygon_of.min() < 0 or not np.bincount(polygon_of).all():
        raise InputError("`polygon_of` should number the polygons 0..P-1, each with a triangle")
    return polygon_of


def _check_up(up):
    """`up` as a unit ``(3,)`` float64, or None."""
    if up is None:
        return None
    try:
        up = np.asarray(up, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"`up` must be numeric, got {exc}") from None
    length = np.linalg.norm(up) if up.shape == (3,) else np.nan
    if not (np.isfinite(length) and length > 0):
        raise InputError(f"`up` should be a non-zero finite 3-vector, got {up.tolist()!r}")
    return up / length


def as_shape(obj) -> Shape:
    """Return `obj` as a :class:`Shape` (a Shape, a path, or an (N, 3) array)."""
    if isinstance(obj, Shape):
        return obj
    if isinstance(obj, (str, Path)):
        return load(obj)
    return Shape(np.asarray(obj))


def load(path) -> Shape:
    """Read a mesh or a point cloud from disk.

    Meshes: OBJ, OFF, PLY (``face`` polygons and ``tristrips``), STL,
    glTF/GLB (the default scene, node transforms applied; skinned meshes as
    their vertices hold them, Draco-compressed ones with DracoPy). OBJ, OFF
    and PLY keep the vertices in file order and each polygon's triangles are
    known (:attr:`Shape.polygon_of`); STL and glTF are read through trimesh.
    A glTF's up axis, +Y, is :attr:`Shape.up`; the other formats have none.
    Point clouds: PLY without faces, XYZ / PTS / TXT text (the first three
    columns of each row), NPY ``(N, 3)``. The readers are in
    :mod:`modalparts.readers`.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Shape

    Raises
    ------
    InputError
        The file is missing, of an unknown format, unreadable, or holds
        invalid geometry.
    """
    path = Path(path)
    points, faces, polygon_of = read(path)
    # a file name that is not UTF-8 (its bytes kept as surrogates) would break the titles and the JSON
    name = path.stem.encode("utf-8", "surrogateescape").decode("utf-8", "replace")
    return Shape(points, faces, name=name, polygon_of=polygon_of, up=up_axis(path))


def mesh_edges(faces: np.ndarray, *, return_counts: bool = False):
    """Unique undirected edges ``(E, 2)`` (``i < j``) of a triangle list; with
    `return_counts` also how many faces hold each edge (1 on an open boundary)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    e = np.sort(e, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    n = int(e.max()) + 1 if len(e) else 1
    # one int64 sort instead of a row-wise unique
    key, count = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
    edges = np.column_stack([key // n, key % n])
    return (edges, count) if return_counts else edges


def vertex_normals(vertices: np.ndarray, faces: np.ndarray, *, missing=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``(N, 3)`` unit normals: the area-weighted sum of the incident faces' normals.

    A vertex that no face uses (or whose faces cancel) gets `missing`.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # |fn| = 2 * area
    idx = f.ravel()
    n = np.stack([np.bincount(idx, np.repeat(fn[:, a], 3), len(v)) for a in range(3)], 1)
    length = np.linalg.norm(n, axis=1)
    bad = ~(length > 1e-300)
    n[bad] = missing
    length[bad] = 1.0
    return n / length[:, None]


def boundary_vertices(faces: np.ndarray, n_points: int) -> np.ndarray:
    """``(n_points,)`` bool: the vertices on an open boundary (an edge of one face only)."""
    edges, count = mesh_edges(faces, return_counts=True)
    return _on_edges(edges[count == 1], n_points)


def _on_edges(edges: np.ndarray, n_points: int) -> np.ndarray:
    out = np.zeros(n_points, bool)
    out[edges.ravel()] = True
    return out


@dataclass(frozen=True, eq=False)
class Prepared:
    """The analysis domain derived from an input shape.

    Attributes
    ----------
    points : (n, 3) float64
        Analysis points (cleaned, possibly subsampled).
    faces : (f, 3) int64 or None
        Triangles over the analysis points (the cleaned input faces, or the
        dual triangles of the geodesic Voronoi cells of a subsample).
    vertex_map : (N,) int64
        For every input vertex the analysis point it takes its results from.
    subsampled : bool
        Whether the analysis points are a subsample.
    notes : list of str
        What the cleanup did, for the summary.
    boundary : (n,) bool or None
        Analysis points on an open boundary of the cleaned mesh (for a
        subsample: whose cell holds a boundary vertex); None for point clouds.
    """

    points: np.ndarray
    faces: np.ndarray | None
    vertex_map: np.ndarray
    subsampled: bool
    notes: list = field(default_factory=list)
    boundary: np.ndarray | None = None


def _welded(points: np.ndarray, distance: float) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`_merge_duplicates`, points within `distance` of each other (chained) made one: the
    pairs of a k-d tree, not a grid, which would part two copies a grid line falls between."""
    n = len(points)
    pairs = cKDTree(points).query_pairs(distance, output_type="ndarray")
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    n_comp, comp = csgraph.connected_components(graph, directed=False)
    first = np.full(n_comp, n)
    np.minimum.at(first, comp, np.arange(n))
    return _in_file_order(points, first, comp)


def _merge_duplicates(shape: Shape, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """The distinct points of `shape` (quantized at 1e-9 of `scale`, the diagonal of its faces'
    vertices, :func:`_used_diagonal`) and each input vertex's index among them."""
    points = shape.points
    if scale <= 0:
        raise InputError("degenerate geometry: all points coincide")
    keys = np.clip(np.round((points - points.min(0)) / (scale * 1e-9)), 0, 2.0**62).astype(np.int64)
    # one 64-bit hash per row makes a 1-D unique, faster than one over rows; rows of one
    # hash must be one point, else (never seen) the exact unique over rows decides
    h = keys @ np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9], dtype=np.uint64).view(np.int64)
    _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    if not (keys == keys[first[inverse]]).all():
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return _in_file_order(points, first, inverse.ravel())


def _in_file_order(points: np.ndarray, first: np.ndarray, group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The groups of `points` (each point's `group`, each group's `first` point) numbered in the file
    order of their first points: ``(their first points, each point's new group)``."""
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return points[first[order]], rank[group]


#: the weld of a triangle soup (no vertex in two faces), of the diagonal: about 16 float32 roundings
SOUP_TOLERANCE = 1e-6


def _used_diagonal(shape: Shape) -> float:
    """The bounding-box diagonal of the vertices the faces use (of all but the farthest 1% on each
    side for a cloud): a vertex in no face (an exporter's sentinel, a stray origin beside a model at map
    coordinates) or a cloud's outlier is no scale."""
    if shape.faces is None or not len(shape.faces):  # a cloud: the box of all but its farthest points
        lo, hi = np.quantile(shape.points, [0.01, 0.99], axis=0, method="nearest")
        box = float(np.linalg.norm(hi - lo))
        return box if box > 0 else shape.diagonal
    used = np.zeros(len(shape.points), bool)
    used[shape.faces.ravel()] = True
    return float(np.linalg.norm(np.ptp(shape.points[used], axis=0)))


def _clean_faces(points: np.ndarray, faces: np.ndarray, diagonal: float) -> tuple[np.ndarray, int]:
    """`faces` without those that repeat a vertex or have (next to) no area, and how many went."""
    ok = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])
    tri = points[faces]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    ok &= area2 > 1e-14 * diagonal**2
    return faces[ok], int((~ok).sum())


def pieces(shape: Shape, *, min_component: float = 0.01) -> list[np.ndarray]:
    """The separate pieces of a mesh that :func:`prepare` analyses: for each
    connected piece (duplicate vertices merged, degenerate faces left out) of
    at least `min_component` of the used vertices, the indices of its input
    vertices, ascending; the piece of the largest area first. A point cloud, or a mesh of one
    such piece, is one piece of all its vertices."""
    every = [np.arange(len(shape.points))]
    if shape.faces is None:
        return every
    upoints, merged, faces, _, edges, _, _ = _cleaned(shape)
    if faces is None or len(faces) == 0:
        return every
    n_comp, comp = _components(len(upoints), edges)
    used = np.zeros(len(upoints), bool)
    used[faces.ravel()] = True
    sizes = np.bincount(comp[used], minlength=n_comp)
    big = np.flatnonzero(sizes >= max(min_component * used.sum(), MIN_POINTS))
    if len(big) < 2:
        return every
    _CLEANED.pop(shape, None)  # each piece is a shape of its own
    tri = upoints[faces]
    area = np.bincount(comp[faces[:, 0]], np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                                          axis=1), minlength=n_comp)
    big = big[np.argsort(-area[big], kind="stable")]
    on_input = comp[merged]
    return [np.flatnonzero(on_input == c) for c in big]


def outward(shape: Shape) -> Shape:
    """`shape` with its faces turned to agree with their neighbours, and those of each connected piece
    that encloses a negative volume turned round, so that every piece's faces point outwards; `shape`
    itself when no face needs it, or for a point cloud.

    Files whose faces all point inwards (a mirrored export, a flipped scan) or disagree among
    themselves (a polygon soup) are common, and the analysis reads the surface's sides from the face
    order: its thickness measures the ball inside, its creases tell concave from convex. A face is
    turned round by reversing its vertex order (:func:`_agreeing`). The volume is signed about each
    piece's centroid, in the cleaned connectivity (duplicate vertices merged, as :func:`pieces` joins
    an STL's triangles)."""
    if shape.faces is None:
        return shape
    upoints, merged, faces, _, edges, _, scale = _cleaned(shape)
    if faces is None or not len(faces):
        return shape
    f = merged[shape.faces]
    turn = _agreeing(f)
    f[turn] = f[turn][:, ::-1]
    n_comp, comp = _components(len(upoints), edges)
    centre = np.stack([np.bincount(comp, upoints[:, c], n_comp) for c in range(3)], 1)
    local = upoints - (centre / np.bincount(comp, minlength=n_comp)[:, None])[comp]
    fc = comp[f[:, 0]]
    volume = np.bincount(fc, np.einsum("ij,ij->i", local[f[:, 0]], np.cross(local[f[:, 1]], local[f[:, 2]])), n_comp)
    turn ^= (volume < -6e-9 * scale ** 3)[fc]
    if not turn.any():
        return shape
    out = shape.faces.copy()
    out[turn] = out[turn][:, ::-1]
    return Shape(shape.points, out, name=shape.name, polygon_of=shape.polygon_of, up=shape.up)


def _agreeing(faces: np.ndarray) -> np.ndarray:
    """Which faces ``(F, 3)`` to turn round so that every two faces sharing an edge (of exactly two
    faces) run along it in opposite directions: ``(F,)`` bool; in each connected patch the face of
    the lowest index keeps its order. A face is two nodes (as given, turned round) of a graph whose
    edges join the nodes of neighbours that agree; the nodes connected to the patch's first face
    as given are the orientation kept. A patch that cannot agree (a Moebius strip) keeps its faces."""
    F = len(faces)
    a, b = faces.ravel(), faces[:, [1, 2, 0]].ravel()
    face = np.repeat(np.arange(F), 3)
    good = (a != b) & np.repeat((faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                                & (faces[:, 0] != faces[:, 2]), 3)
    key = np.minimum(a, b)[good] * (int(faces.max()) + 1) + np.maximum(a, b)[good]
    order = np.argsort(key)
    key, face, forward = key[order], face[good][order], (a < b)[good][order]
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    pair = start[np.diff(np.r_[start, len(key)]) == 2]  # edges of exactly two faces
    f1, f2 = face[pair], face[pair + 1]
    agree = forward[pair] != forward[pair + 1]
    if agree.all():
        return np.zeros(F, bool)
    src = np.r_[f1, f1 + F]
    dst = np.r_[np.where(agree, f2, f2 + F), np.where(agree, f2 + F, f2)]
    g = sp.coo_matrix((np.ones(len(src)), (src, dst)), shape=(2 * F, 2 * F))
    n, lab = csgraph.connected_components(g, directed=False)
    first = np.full(n, 2 * F)
    np.minimum.at(first, lab[:F], np.arange(F))  # each node set's lowest face as given
    return first[lab[:F]] > first[lab[F:]]


def prepare(shape: Shape, *, max_points: int = 5000, min_component: float = 0.01) -> Prepared:
    """Clean `shape` and reduce it to at most about `max_points` analysis points.

    Cleanup: duplicate vertices are merged, degenerate faces dropped, vertices
    in no face and connected pieces with less than `min_component` of the
    points are left out of the analysis (they take the result of their
    nearest analysed point). A larger input is analysed on a well-spread
    subsample: for meshes the cells of a geodesic Voronoi partition of the
    surface (so the mesh's connectivity, not the Euclidean distance, decides
    which samples are neighbours), for point clouds a voxel-grid sample.

    Parameters
    ----------
    shape : Shape
    max_points : int, default=5000
        Cap on the number of analysis points.
    min_component : float, default=0.01
        Pieces of the surface (mesh components) smaller than this fraction of
        the vertices are not analysed on their own.

    Returns
    -------
    Prepared
    """
    max_points = check_int(max_points, "max_points", 100)
    notes = []
    upoints, merged_of_input, faces, edges = _clean(shape, notes)
    keep = np.ones(len(upoints), bool)
    rim, n_pieces = None, None
    if faces is None and len(upoints) > 2 * MIN_POINTS:
        keep &= ~_stray_points(upoints, min_component, notes)
    if faces is not None:
        keep, rim, n_pieces = _whole_pieces(upoints, faces, keep, min_component, notes, edges)
    _check_usable(upoints[keep], n_pieces)

    kept_idx = np.flatnonzero(keep)
    new_of_merged = np.full(len(upoints), -1, np.int64)
    new_of_merged[kept_idx] = np.arange(len(kept_idx))
    apoints = upoints[kept_idx]
    afaces = None
    if faces is not None:
        fk = new_of_merged[faces]
        afaces = fk[(fk >= 0).all(axis=1)]
    # on the cleaned mesh (whole pieces are kept or dropped, so their rims are the same)
    boundary = rim[kept_idx] if faces is not None else None
    subsampled = len(apoints) > max_points
    if afaces is not None and _fanned(afaces, len(apoints), edges[0] if keep.all() else None):
        apoints = _surface_sample(apoints, afaces, max_points)
        notes.append(f"fans of many triangles about one vertex: analysed on {len(apoints)} points "
                     "sampled from the surface, as a cloud")
        afaces, boundary, subsampled = None, None, True
        new_of_merged[:] = -1  # every vertex takes its nearest sample
    elif subsampled:
        apoints, afaces, cell, boundary = _subsample(apoints, afaces, boundary, max_points,
                                                     edges=edges[0] if faces is not None and keep.all() else None)
        notes.append(f"analysed on a subsample of {len(apoints)} of {len(kept_idx)} points")
        new_of_merged[kept_idx] = cell
    if afaces is None and (thinned := _along_lines(apoints)) is not None:
        notes.append(f"a line scan (its points far closer along lines than across them): analysed on "
                     f"{len(thinned[0])} of {len(apoints)} points, thinned along the lines")
        apoints, cell = thinned
        new_of_merged = np.where(new_of_merged >= 0, cell[np.maximum(new_of_merged, 0)], -1)
        subsampled = True
    vertex_map = _to_nearest(new_of_merged, upoints, apoints)[merged_of_input]
    _CLEANED.pop(shape, None)  # the last that needs it
    return Prepared(apoints, afaces, vertex_map, subsampled, notes, boundary)


def _clean(shape: Shape, notes: list):
    """Merge duplicate vertices and drop degenerate faces (:func:`_cleaned`), saying so in `notes`.

    Returns
    -------
    points : (M, 3) float64
        The distinct points (:func:`_merge_duplicates`).
    merged_of_input : (N,) int64
        Each input vertex's index among them.
    faces : (F', 3) int64 or None
        The faces with area over the distinct points; None for a point cloud.
    edges : ((E, 2) int64, (E,) int64) or None
        Their edges and how many faces hold each (:func:`mesh_edges`).
    """
    upoints, merged_of_input, faces, n_bad, edges, counts, _ = _cleaned(shape)
    if len(upoints) < len(shape.points):
        notes.append(f"merged {len(shape.points) - len(upoints)} duplicate vertices")
    if len(upoints) < MIN_POINTS:
        raise InputError(f"too few distinct points: {len(upoints)}, at least {MIN_POINTS} are needed")
    if n_bad:
        notes.append(f"dropped {n_bad} degenerate faces")
    if faces is not None and len(faces) == 0:
        raise InputError("degenerate geometry: every face has zero area")
    return upoints, merged_of_input, faces, None if faces is None else (edges, counts)


#: the cleanup of the shapes in use, once each (:func:`pieces` and :func:`prepare` both need it;
#: :func:`prepare` lets it go)
_CLEANED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _cleaned(shape: Shape):
    """``(points, merged_of_input, faces, n_bad, edges, edge_counts, scale)`` of `shape`: duplicates merged
    (:func:`_merge_duplicates`), degenerate faces dropped (`n_bad` of them; `faces` None for a cloud,
    and for fewer than ``MIN_POINTS`` points), the mesh's edges and the cleanup's scale (:func:`_used_diagonal`);
    computed once per shape and read-only."""
    hit = _CLEANED.get(shape)
    if hit is None:
        scale = _used_diagonal(shape)
        upoints, merged = _merge_duplicates(shape, scale)
        if shape.faces is not None and len(shape.faces) > 1 and np.bincount(merged[shape.faces].ravel()).max() < 2:
            # no vertex in two faces: a soup whose copies of a vertex an exporter rounded apart (float32)
            upoints, merged = _welded(shape.points, SOUP_TOLERANCE * scale)
        faces, n_bad, edges, counts = None, 0, None, None
        if shape.faces is not None and len(upoints) >= MIN_POINTS:
            faces, n_bad = _clean_faces(upoints, merged[shape.faces], scale)
            edges, counts = mesh_edges(faces, return_counts=True)
        hit = (upoints, merged, faces, n_bad, edges, counts, scale)
        for a in hit:
            if isinstance(a, np.ndarray):
                a.flags.writeable = False
        _CLEANED[shape] = hit
    return hit


def _stray_points(points: np.ndarray, min_component: float, notes: list) -> np.ndarray:
    """``(M,) bool``: a cloud's stray points (a scan's outliers), whose 8th neighbour is 10 times
    farther than the median point's; none when more than `min_component` of the points (and 10)
    look stray. Each would join its nearest points by long stiff edges the modes bend (DESIGN:
    stray points). The median is taken over an even stride of at most ``STRAY_SAMPLE`` points, and
    only points in grid cells (of diagonal the threshold) holding fewer than 9 are queried: the rest
    have 8 neighbours within it."""
    k = min(9, len(points))
    tree = cKDTree(points, balanced_tree=False, compact_nodes=False)
    step = max(1, len(points) // STRAY_SAMPLE)
    limit = 10.0 * np.median(tree.query(points[::step], k=k, workers=-1)[0][:, -1])
    ask = np.arange(len(points))
    cells = np.floor((points - points.min(axis=0)) * (np.sqrt(3) / limit)) if limit > 0 else None
    if cells is not None and np.all(cells.max(axis=0) < 2.0**20):  # else a key could overflow: ask all
        _, of_cell, count = np.unique(_cell_keys(cells.astype(np.int64)), return_inverse=True, return_counts=True)
        ask = ask[count[of_cell] < k]
    stray = np.zeros(len(points), bool)
    stray[ask] = tree.query(points[ask], k=k, workers=-1)[0][:, -1] > limit
    if stray.sum() > max(min_component * len(points), MIN_POINTS):
        notes.append(f"{int(stray.sum())} points far from the others, too many to be stray: all analysed")
        stray[:] = False
    if stray.any():
        notes.append(f"{int(stray.sum())} stray points (far from every other point): labelled by nearest point")
    return stray


def _whole_pieces(points: np.ndarray, faces: np.ndarray, keep: np.ndarray, min_component: float, notes: list,
                  edges=None):
    """The vertices of a mesh to analyse: in a face and in a piece of at least
    `min_component` of them (the largest piece when none is).

    Parameters
    ----------
    points : (M, 3) float64
    faces : (F, 3) int64
    keep : (M,) bool
        The vertices still candidates.
    edges : ((E, 2), (E,)) or None
        :func:`mesh_edges` of `faces` with their counts, if known.

    Returns
    -------
    keep : (M,) bool
    rim : (M,) bool
        The vertices on an open boundary.
    n_pieces : int or None
        How many separate pieces hold kept vertices (before small ones go); None for a mesh of one piece.
    """
    used = np.zeros(len(points), bool)
    used[faces.ravel()] = True
    if (~used).sum():
        notes.append(f"{int((~used).sum())} vertices in no face: labelled by nearest point")
    keep = keep & used
    edges, count = mesh_edges(faces, return_counts=True) if edges is None else edges
    rim = _on_edges(edges[count == 1], len(points))
    n_comp, comp = _components(len(points), edges)
    if n_comp < 2:
        return keep, rim, None
    sizes = np.bincount(comp[keep], minlength=n_comp)
    small = sizes < max(min_component * keep.sum(), MIN_POINTS)
    if small.all():
        small[np.argmax(sizes)] = False
    dropped = small[comp] & keep
    if dropped.any():
        notes.append(
            f"{int(small.sum() - (sizes == 0).sum())} small pieces "
            f"({int(dropped.sum())} vertices) labelled by nearest point"
        )
    return keep & ~dropped, rim, int((sizes > 0).sum())


def _check_usable(kept: np.ndarray, n_pieces: int | None) -> None:
    """Raise an :class:`InputError` unless the points to analyse, ``(n, 3)``, are at least
    ``MIN_POINTS`` and span more than a line (rotations about a line cost nothing)."""
    if len(kept) < MIN_POINTS:
        where = "" if n_pieces is None else f" (in the largest of {n_pieces} separate pieces)"
        raise InputError(f"too few usable points: {len(kept)}{where}, at least {MIN_POINTS} are needed")
    spread = np.linalg.svd(kept - kept.mean(axis=0), compute_uv=False)
    if spread[1] <= 1e-6 * spread[0]:
        raise InputError("degenerate geometry: the points lie on a line")


def _subsample(points: np.ndarray, faces: np.ndarray | None, boundary: np.ndarray | None, target: int, *,
               edges: np.ndarray | None = None):
    """About `target` analysis points: geodesic Voronoi cells of a mesh, a voxel sample of a cloud.

    Parameters
    ----------
    points : (n, 3) float64
    faces : (f, 3) int64 or None
    boundary : (n,) bool or None
        Points on an open boundary.
    target : int
    edges : (E, 2) int64 or None
        :func:`mesh_edges` of `faces`, if known.

    Returns
    -------
    points : (m, 3) float64
    faces : (f', 3) int64 or None
        The dual triangles of the cells.
    cell : (n,) int64
        Each input point's sample.
    boundary : (m,) bool or None
        The samples whose cell holds a boundary point (a subsample's dual
        triangles have a few spurious rim edges).
    """
    if faces is not None:
        points, faces, cell = _voronoi_subsample(points, faces, target, edges)
    else:
        points, cell = _voxel_subsample(points, target)
    if boundary is not None:
        on_rim = np.zeros(len(points), bool)
        on_rim[cell[boundary]] = True
        boundary = on_rim
    return points, faces, cell, boundary


def _to_nearest(index: np.ndarray, points: np.ndarray, analysed: np.ndarray) -> np.ndarray:
    """`index` ``(M,) int64`` with each -1 (a point of ``points (M, 3)`` not analysed) replaced, in
    place, by the index of the nearest of the ``analysed (n, 3)`` points."""
    missing = index < 0
    if missing.any():
        _, nearest = cKDTree(analysed).query(points[missing], workers=-1)
        index[missing] = nearest
    return index


def nearest_seed(graph: sp.spmatrix, seeds: np.ndarray, *, unweighted: bool = False, limit: float = np.inf):
    """For every node, the index (into `seeds`) of its nearest seed along
    `graph` (multi-source Dijkstra; hop counts with `unweighted`), or -1 when
    no seed is within `limit`: ``(n,) int64``."""
    _, _, src = csgraph.dijkstra(graph, directed=False, indices=seeds, unweighted=unweighted, limit=limit,
                                 min_only=True, return_predecessors=True)
    rank = np.full(graph.shape[0], -1, np.int64)
    rank[seeds] = np.arange(len(seeds))
    return np.where(src >= 0, rank[np.maximum(src, 0)], -1)


def _components(n: int, edges: np.ndarray):
    g = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return csgraph.connected_components(g, directed=False)


def canonical_frame(points: np.ndarray) -> np.ndarray:
    """`points` centred and turned into their principal axes, each axis signed
    so that the third moment along it is positive: the same coordinates for
    any rigid motion of the input (up to ties of the principal variances), so
    grids laid over them do not depend on the input's orientation."""
    P = np.asarray(points, np.float64) - np.asarray(points, np.float64).mean(axis=0)
    _, vec = np.linalg.eigh(P.T @ P)
    Q = P @ vec[:, ::-1]
    skew = np.einsum("ij,ij,ij->j", Q, Q, Q)
    return Q * np.where(skew < 0, -1.0, 1.0)


def _cell_keys(cells: np.ndarray) -> np.ndarray:
    """One int64 key per row of non-negative integer voxel coordinates ``(n, 3)``, in (x, y, z) order."""
    n = cells.max(axis=0) + 1
    return (cells[:, 0] * n[1] + cells[:, 1]) * n[2] + cells[:, 2]


def least_per_label(labels: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Per label present in `labels` (-1 ignored), in the order of the labels, the index of its
    least `values` (of equal values the first; NaN counts last), without sorting: Lloyd asks it
    every step, the spread sample once per cell size."""
    idx = np.flatnonzero(labels >= 0)
    if not len(idx):
        return idx
    lab, val = labels[idx], values[idx]
    J = int(lab.max()) + 1
    least = np.full(J, np.inf)
    np.fmin.at(least, lab, val)
    first = np.full(J, len(idx))
    hit = np.flatnonzero(val <= least[lab])
    np.minimum.at(first, lab[hit], hit)
    present = np.bincount(lab, minlength=J) > 0
    none = present & (first == len(idx))
    if none.any():  # a label of NaN values only: its first point
        start = np.full(J, len(idx))
        np.minimum.at(start, lab, np.arange(len(idx)))
        first[none] = start[none]
    return idx[first[present]]


#: a cloud's graph joins the points within BALL x the median distance to the 8th nearest point
#: (:func:`analysis.neighborhood.default_radius`)
BALL = 1.25
#: a cloud's ball must reach this far beyond the spacing across its lines (an even sample of a surface: psb-wide's
#: vertices, spread to 5000, reach 1.75 times at least; a line scan's rings 16 times closer along than across 0.4)
REACH = 1.5


def line_spacing(points: np.ndarray, k: int = 32) -> tuple[float, float]:
    """``(ball, across)``: the default ball radius of a cloud's graph (`BALL` x the median distance to the
    8th nearest point, :func:`analysis.neighborhood.default_radius`) and the median distance from each
    point to its nearest point across its line (more than 60 degrees off the main direction of its 8
    nearest). On an even sample of a surface the ball is about twice as wide; a line scan (rings or
    profiles, as line scanners and slice stacks write) has its points so much closer along its lines
    that a ball holds one line. Where no point across is among the `k` nearest, the `k`-th nearest's
    distance stands for it (a bound)."""
    k = min(k, len(points) - 1)
    d, nn = cKDTree(points).query(points, k=k + 1)
    d, off = d[:, 1:], points[nn[:, 1:]] - points[:, None, :]
    main = np.linalg.eigh(np.einsum("nki,nkj->nij", off[:, :8], off[:, :8]))[1][:, :, -1]
    cos = np.abs(np.einsum("nki,ni->nk", off, main)) / np.maximum(d, np.finfo(float).tiny)
    across = cos < 0.5
    first = np.argmax(across, axis=1)
    gap = np.where(across.any(axis=1), d[np.arange(len(d)), first], d[:, -1])
    return BALL * float(np.median(d[:, min(7, k - 1)])), float(np.median(gap))


def _along_lines(points: np.ndarray):
    """A line scan whose ball cannot reach across its lines (:func:`line_spacing`), thinned along them
    to a voxel sample of cells 0.75 of the spacing across (``(points, cell)`` as
    :func:`_voxel_subsample`), or None when the ball reaches. Else each line is a piece of the graph
    and a part of its own."""
    if len(points) <= 2 * MIN_POINTS:
        return None
    thinned, frame = None, canonical_frame(points)
    frame = frame - frame.min(0)
    for _ in range(8):  # a gap beyond the k nearest is found in steps
        ball, across = line_spacing(points if thinned is None else thinned[0])
        if not REACH * across > ball:
            break
        target = len(np.unique(_cell_keys(np.floor(frame / (0.75 * across)).astype(np.int64))))
        if target <= 2 * MIN_POINTS:
            break
        thinned = _voxel_subsample(points, target)
    return thinned


def spread_sample(points: np.ndarray, target: int) -> np.ndarray:
    """Indices of about `target` well-spread points: one per cell of a voxel
    grid in the points' principal frame (the point nearest its cell's centre),
    the cell size found by bisection. Rigid motions of the input pick the same
    points (:func:`canonical_frame`)."""
    points = canonical_frame(points)
    lo_pt = points.min(0)
    extent = np.ptp(points, axis=0).max()
    lo, hi = extent / 1e4, extent

    def cells_of(h):
        cells = np.floor((points - lo_pt) / h).astype(np.int64)
        return cells, _cell_keys(cells)

    def pick(h):
        cells, key = cells_of(h)
        centre = (cells + 0.5) * h + lo_pt
        d = np.einsum("ij,ij->i", points - centre, points - centre)
        _, cell = np.unique(key, return_inverse=True)
        return np.sort(least_per_label(cell.ravel(), d))  # per cell, the nearest point; of ties the first

    chosen = None  # the bisection counts occupied cells; only the chosen size picks the points
    for _ in range(40):
        h = np.sqrt(lo * hi)
        count = len(np.unique(cells_of(h)[1]))
        if count > target:
            lo = h
        else:
            hi = h
            chosen = h
            if count > 0.95 * target:
                break
    return pick(hi if chosen is None else chosen)


#: a triangulation whose energy's Hessian would be this many times as dense as a regular one's is
#: analysed as a cloud sampled from its surface (:func:`_fanned`)
FAN_DENSITY = 4.0


def _fanned(faces: np.ndarray, n: int, edges: np.ndarray | None = None) -> bool:
    """Whether `faces` fan about vertices of high degree so much that the energy's Hessian, one dense
    block per vertex and its ring, would hold `FAN_DENSITY` times the nonzeros of a regular
    triangulation's (degree 6: 49 blocks per vertex). A CAD export's caps are fans of thousands of
    slivers about one vertex: a cylinder of 8002 vertices took 80 s and 3.5 GB. `edges`: those of `faces`,
    if known."""
    degree = np.bincount((mesh_edges(faces) if edges is None else edges).ravel(), minlength=n).astype(np.float64)
    return float(((degree + 1) ** 2).sum()) > FAN_DENSITY * 49.0 * n


def _surface_sample(points: np.ndarray, faces: np.ndarray, target: int) -> np.ndarray:
    """About `target` points spread evenly over the surface: trimesh's sample of four times as many by
    area (a fixed seed), thinned by :func:`spread_sample`."""
    import trimesh

    dense = trimesh.sample.sample_surface(trimesh.Trimesh(points, faces, process=False), 4 * target, seed=0)[0]
    return np.asarray(dense, np.float64)[spread_sample(dense, target)]


def _voxel_subsample(points: np.ndarray, target: int):
    idx = spread_sample(points, target)
    _, cell = cKDTree(points[idx]).query(points, workers=-1)
    return points[idx], cell.astype(np.int64)


def _voronoi_subsample(points: np.ndarray, faces: np.ndarray, target: int, edges: np.ndarray | None = None):
    """Subsample a mesh: voxel-grid seeds, geodesic Voronoi cells by
    multi-source Dijkstra along the edges (`edges`: :func:`mesh_edges` of `faces`, if known),
    dual triangles where three cells meet."""
    seeds = spread_sample(points, target)
    edges = mesh_edges(faces) if edges is None else edges
    length = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1)
    n = len(points)
    g = sp.coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(n, n)).tocsr()
    cell = nearest_seed(g, seeds)
    if (cell < 0).any():  # unreachable vertices (cannot happen after cleanup)
        _, near = cKDTree(points[seeds]).query(points[cell < 0])
        cell[cell < 0] = near
    dual = cell[faces]
    ok = (dual[:, 0] != dual[:, 1]) & (dual[:, 1] != dual[:, 2]) & (dual[:, 2] != dual[:, 0])
    dual = dual[ok]
    if len(dual):
        dual = np.unique(np.sort(dual, axis=1), axis=0)
    # cell adjacencies that no dual triangle covers are kept as flat triangles
    # (a, b, b): they carry the edge a-b into the 1-ring neighbourhood
    ce = np.sort(cell[edges], axis=1)
    ce = np.unique(ce[ce[:, 0] != ce[:, 1]], axis=0)
    have = mesh_edges(dual) if len(dual) else np.empty((0, 2), np.int64)
    code = ce[:, 0] * len(seeds) + ce[:, 1]
    lonely = ce[~np.isin(code, have[:, 0] * len(seeds) + have[:, 1])]
    if len(lonely):
        dual = np.concatenate([dual, np.column_stack([lonely[:, 0], lonely[:, 1], lonely[:, 1]])])
    return points[seeds], dual.astype(np.int64), cell
