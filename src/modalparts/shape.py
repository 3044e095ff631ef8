"""Input shapes: loading, validation, cleanup and subsampling.

A :class:`Shape` is what the user gave us, indexed exactly like the input
file.  The analysis runs on a cleaned (and, for large inputs, subsampled)
copy; :func:`prepare` builds it together with the map that carries results
back to every input vertex, so every output stays indexed like the input.
"""

from __future__ import annotations

import io
import json
import logging
import re
import struct
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from .errors import InputError, check_int

__all__ = [
    "Shape",
    "Prepared",
    "load",
    "as_shape",
    "mesh_edges",
    "vertex_normals",
    "nearest_seed",
    "spread_sample",
    "prepare",
    "pieces",
    "MESH_FORMATS",
    "POINT_FORMATS",
]

log = logging.getLogger(__name__)

MESH_FORMATS = (".obj", ".off", ".ply", ".stl", ".gltf", ".glb")
POINT_FORMATS = (".ply", ".xyz", ".pts", ".txt", ".npy")
MIN_POINTS = 10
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
    """

    points: np.ndarray
    faces: np.ndarray | None = None
    name: str = "shape"
    polygon_of: np.ndarray | None = None

    def __post_init__(self):
        points, faces = _validate(self.points, self.faces)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "faces", faces)
        object.__setattr__(self, "polygon_of", _check_polygon_of(self.polygon_of, faces))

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
    and PLY are read here so the vertices stay in file order and each polygon's
    triangles are known (:attr:`Shape.polygon_of`); STL and glTF through
    trimesh. Point clouds: PLY without faces, XYZ / PTS / TXT text (the first
    three columns of each row), NPY ``(N, 3)``.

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
    if not path.exists():
        raise InputError(f"no such file: {path}")
    if path.is_dir():
        raise InputError(f"expected a file, got a directory: {path}")
    suffix = path.suffix.lower()
    known = sorted(set(MESH_FORMATS) | set(POINT_FORMATS))
    if suffix not in known:
        raise InputError(
            f"unknown format {suffix or '(no suffix)'!r} of {path.name}; "
            f"supported: {', '.join(known)}"
        )
    try:
        # NaN and overflow met while reading (trimesh's too) go unsaid: the checks of Shape say them
        with np.errstate(all="ignore"):
            points, faces, polygon_of = _read(path, suffix)
    except InputError:
        raise
    except Exception as exc:  # a parser's own error: report it in one line
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        if not msg or not isinstance(exc, (ValueError, OSError)):  # a slip on bad data: "'POSITION'" says little
            msg = f"malformed or unsupported content ({type(exc).__name__}{': ' * bool(msg)}{msg})"
        raise InputError(f"cannot read {path.name}: {msg}") from None
    return Shape(points, faces, name=path.stem, polygon_of=polygon_of)


def _read(path: Path, suffix: str):
    """``(points, faces, polygon_of)`` as the file of that suffix holds them."""
    if suffix == ".npy":
        return np.load(path, allow_pickle=False), None, None
    if suffix in (".xyz", ".pts", ".txt"):
        return _load_text_points(path), None, None
    if suffix in _READERS:
        return _READERS[suffix](path)
    return (*_load_trimesh(path, suffix), None)


def _load_text_points(path: Path) -> np.ndarray:
    rows = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            parts = line.replace(",", " ").split()
            if not parts or parts[0].startswith("#"):
                continue
            if len(parts) < 3:
                if not rows and len(parts) == 1:
                    continue  # a .pts header with the point count
                raise InputError(f"{path.name}, line {lineno}: expected x y z, got {line.strip()!r}")
            try:
                rows.append([float(v) for v in parts[:3]])
            except ValueError:
                raise InputError(
                    f"{path.name}, line {lineno}: not a number in {line.strip()!r}"
                ) from None
    if not rows:
        raise InputError(f"{path.name} holds no points")
    return np.array(rows)


_SPACE = np.zeros(256, bool)
_SPACE[list(b" \t\n\r\x0b\x0c")] = True  # the bytes bytes.split() splits at


def _token_rows(text: bytes, dtype=np.float64):
    """The numbers of each line of `text` at once: ``(values, start, count)``,
    the whitespace-separated values as `dtype` and, per line (empty ones
    included), where its values begin and how many it has."""
    if not text:
        return np.zeros(0, dtype), np.zeros(1, np.int64), np.zeros(1, np.int64)
    b = np.frombuffer(text, np.uint8)
    space = _SPACE[b]
    first = np.flatnonzero(~space & np.concatenate([[True], space[:-1]]))  # each value's first byte
    line = np.searchsorted(np.flatnonzero(b == 10), first)
    count = np.bincount(line, minlength=int((b == 10).sum()) + 1)
    return np.array(text.split(), dtype=dtype), np.cumsum(count) - count, count


def _ranges(first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """``first[i], first[i] + 1, ..., first[i] + count[i] - 1`` for every i, concatenated."""
    count = np.asarray(count, np.int64)
    return np.repeat(np.asarray(first, np.int64) - (np.cumsum(count) - count), count) + np.arange(count.sum())


def _as_index(values: np.ndarray, name: str) -> np.ndarray:
    idx = values.astype(np.int64)
    if (idx != values).any():
        raise InputError(f"{name}: a face holds a vertex index that is not an integer")
    return idx


def _polygons(count: np.ndarray, index: np.ndarray, name: str):
    """Triangles of polygons given one after another (polygon i: the next
    ``count[i]`` entries of `index`): the fan ``(v0, vj, vj+1)`` of each, in file
    order, and for each triangle its polygon's number (``None`` when every
    polygon is a triangle). Faces of fewer than three vertices are left out
    (and not numbered)."""
    count = np.asarray(count, np.int64)
    start = np.cumsum(count) - count
    short = count < 3
    if short.any():
        log.warning("%s: %d faces of fewer than 3 vertices left out", name, int(short.sum()))
        count, start = count[~short], start[~short]
    n = count - 2
    poly = np.repeat(np.arange(len(count)), n)
    j = _ranges(np.zeros(len(n), np.int64), n)
    base = start[poly]
    faces = np.column_stack([index[base], index[base + j + 1], index[base + j + 2]])
    return faces, (None if (count == 3).all() else poly)


def _strips(index: np.ndarray) -> np.ndarray:
    """Triangles of triangle strips, all in one array and separated by -1 (PLY's
    ``tristrips``): each three consecutive indices of a strip, every second one
    turned so the strip keeps one orientation (v0 v1 v2, v2 v1 v3, v2 v3 v4, ...);
    degenerate ones (the joins of strips) dropped."""
    idx = np.asarray(index, np.int64)
    if len(idx) < 3:
        return np.zeros((0, 3), np.int64)
    at = np.arange(len(idx))
    pos = at - np.maximum.accumulate(np.where(idx < 0, at, -1)) - 1  # place in its strip
    tri = np.column_stack([idx[:-2], idx[1:-1], idx[2:]])
    odd = pos[:-2] % 2 == 1
    tri[odd] = tri[odd][:, [1, 0, 2]]
    ok = (tri >= 0).all(axis=1) & (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 2] != tri[:, 0])
    return tri[ok]


def _load_obj(path: Path):
    """OBJ's ``v`` lines (one vertex each, in file order) and ``f`` lines (their
    polygons, triangulated here: trimesh regroups faces by material and sorts
    triangles before quads, and a file of several materials comes back as
    meshes that each repeat the vertices)."""
    data = path.read_bytes()
    vlines = re.findall(rb"^[ \t]*v[ \t]([^\r\n#]*)", data, re.M)
    flines = re.findall(rb"^[ \t]*f[ \t]([^\r\n#]*)", data, re.M)
    values, start, count = _token_rows(b"\n".join(vlines))
    if not vlines:
        raise InputError(f"{path.name} holds no vertices")
    if (count < 3).any():
        raise InputError(f"{path.name}: a 'v' line has fewer than 3 coordinates")
    points = values[start[:, None] + np.arange(3)]
    if not flines:
        return points, None, None
    # a corner is v, v/vt, v//vn or v/vt/vn: keep the v
    idx, _, count = _token_rows(re.sub(rb"/[^ \t\r\n]*", b"", b"\n".join(flines)), np.int64)
    if (idx < 0).any():  # relative to the vertices defined so far
        where = [np.array([m.start() for m in re.finditer(pattern, data, re.M)])
                 for pattern in (rb"^[ \t]*v[ \t]", rb"^[ \t]*f[ \t]")]
        before = np.repeat(np.searchsorted(where[0], where[1]), count)
        idx = np.where(idx < 0, before + idx, idx - 1)
    else:
        idx -= 1
    return (points, *_polygons(count, idx, path.name))


def _load_off(path: Path):
    """OFF's vertices and polygons (``n i1 .. in`` per face line, colours after
    them ignored), read here so polygons keep their file order."""
    text = re.sub(rb"#[^\n]*", b"", path.read_bytes())
    head = re.match(rb"\s*[A-Z0-9]*OFF", text)
    if head is None:
        raise InputError(f"cannot read {path.name}: not an OFF file (no OFF header)")
    values, start, count = _token_rows(text[head.end():])
    first, count = start[count > 0], count[count > 0]  # the non-empty lines
    if len(count) == 0 or count[0] < 2:
        raise InputError(f"cannot read {path.name}: no vertex and face counts after OFF")
    n_v, n_f = (int(v) for v in values[first[0]:first[0] + 2])
    if len(count) < 1 + n_v + n_f:
        raise InputError(f"cannot read {path.name}: {n_v} vertices and {n_f} faces announced, "
                         f"{len(count) - 1} lines follow")
    vs, vc = first[1:1 + n_v], count[1:1 + n_v]
    if (vc < 3).any():
        raise InputError(f"cannot read {path.name}: a vertex line has fewer than 3 coordinates")
    points = values[vs[:, None] + np.arange(3)]
    if n_f == 0:
        return points, None, None
    fs, fc = first[1 + n_v:1 + n_v + n_f], count[1 + n_v:1 + n_v + n_f]
    n = _as_index(values[fs], path.name)
    if (n < 0).any() or (fc < n + 1).any():
        raise InputError(f"cannot read {path.name}: a face line holds fewer vertex indices than it announces")
    return (points, *_polygons(n, _as_index(values[_ranges(fs + 1, n)], path.name), path.name))


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def _ply_header(data: bytes, name: str):
    """The format, the elements ``[(name, count, [(property, type, list item type or None)])]``
    and where the body begins."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise InputError(f"cannot read {name}: not a PLY file (no 'ply' ... 'end_header' header)")
    body = data.index(b"\n", end) + 1 if b"\n" in data[end:] else len(data)
    fmt, elements = None, []

    def kind(word):
        if word not in _PLY_TYPES:
            raise InputError(f"cannot read {name}: unknown PLY type {word!r}")
        return _PLY_TYPES[word]

    for line in data[:end].decode("ascii", "replace").splitlines()[1:]:
        w = line.split()
        if not w or w[0] in ("comment", "obj_info"):
            continue
        if w[0] == "format" and len(w) > 1:
            fmt = w[1]
        elif w[0] == "element" and len(w) == 3 and w[2].isdigit():
            elements.append((w[1], int(w[2]), []))
        elif w[0] == "property" and elements and len(w) == 5 and w[1] == "list":
            elements[-1][2].append((w[4], kind(w[2]), kind(w[3])))
        elif w[0] == "property" and elements and len(w) == 3:
            elements[-1][2].append((w[2], kind(w[1]), None))
        else:
            raise InputError(f"cannot read {name}: unexpected PLY header line {line.strip()!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"cannot read {name}: unknown PLY format {fmt!r}")
    return fmt, elements, body


def _ply_ascii(text: bytes, elements, name: str) -> dict:
    """Every element of an ASCII PLY body, one row per (non-empty) line:
    ``{element: {property: values, or (list values, list lengths)}}``."""
    values, start, count = _token_rows(text)
    start, count = start[count > 0], count[count > 0]
    out, row = {}, 0
    for el, n, props in elements:
        if row + n > len(start):
            raise InputError(f"cannot read {name}: the file ends inside its '{el}' element")
        at, end = start[row:row + n].copy(), start[row:row + n] + count[row:row + n]
        cols = {}
        for prop, _, item in props:  # each property's place in every row at once
            if (at >= end).any():
                raise InputError(f"cannot read {name}: a row of its '{el}' element is too short")
            if item is None:
                cols[prop] = values[at]
                at += 1
            else:
                k = _as_index(values[at], name)
                if (k < 0).any() or (at + 1 + k > end).any():
                    raise InputError(f"cannot read {name}: a list of its '{el}' element is longer than its row")
                cols[prop] = (values[_ranges(at + 1, k)], k)
                at += 1 + k
        out[el], row = cols, row + n
    return out


def _ply_binary(data: bytes, offset: int, elements, order: str, name: str) -> dict:
    """Every element of a binary PLY body, as :func:`_ply_ascii`. Rows of fixed
    size are read at once; an element with lists is read in runs of rows whose
    lists have the same lengths (usually one run: all triangles, or one row of
    strips), each run at once."""
    out = {}
    for el, n, props in elements:
        cols = {prop: [] for prop, _, _ in props}
        done, window = 0, 256
        while done < n:
            fields, at = [], offset  # the layout of the row at `offset`: each list's length in turn
            for prop, kind, item in props:
                if item is None:
                    fields.append((prop, order + kind))
                    at += np.dtype(kind).itemsize
                    continue
                if at + np.dtype(kind).itemsize > len(data):
                    raise InputError(f"cannot read {name}: the file ends inside its '{el}' element")
                k = int(np.frombuffer(data, order + kind, 1, at)[0])
                if k < 0:
                    raise InputError(f"cannot read {name}: a list of its '{el}' element has length {k}")
                fields.append((prop, [("n", order + kind), ("v", order + item, (k,))]))
                at += np.dtype(kind).itemsize + k * np.dtype(item).itemsize
            dt = np.dtype(fields)
            m = min(n - done, window, (len(data) - offset) // dt.itemsize) if dt.itemsize else n - done
            if m < 1:
                raise InputError(f"cannot read {name}: the file ends inside its '{el}' element")
            block = np.frombuffer(data, dt, m, offset)
            same = np.ones(m, bool)
            for prop, _, item in props:
                if item is not None:
                    same &= block[prop]["n"] == block[prop]["n"][0]
            run = m if same.all() else int(np.argmin(same))
            for prop, _, item in props:
                part = block[prop][:run]
                cols[prop].append(part if item is None else (part["v"].reshape(-1), part["n"].astype(np.int64)))
            done, offset = done + run, offset + run * dt.itemsize
            window = 2 * window if run == m else 256
        out[el] = {prop: _joined(cols[prop], item is not None) for prop, _, item in props}
    return out


def _joined(parts: list, is_list: bool):
    if not is_list:
        return np.concatenate(parts) if parts else np.zeros(0)
    if not parts:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate([v for v, _ in parts]), np.concatenate([k for _, k in parts])


def _load_ply(path: Path):
    """A PLY's vertices and its ``face`` polygons and ``tristrips``, read here:
    trimesh drops strips, misreads binary lists of mixed lengths and sorts
    triangles before quads. Another element of vertex index lists (a scan's
    ``range_grid``) is an error rather than a point cloud."""
    data = path.read_bytes()
    fmt, elements, body = _ply_header(data, path.name)
    if fmt == "ascii":
        els = _ply_ascii(data[body:], elements, path.name)
    else:
        els = _ply_binary(data, body, elements, "<" if fmt == "binary_little_endian" else ">", path.name)
    vertex = els.get("vertex", {})
    if not all(c in vertex for c in "xyz"):
        raise InputError(f"cannot read {path.name}: no 'vertex' element with x, y and z")
    points = np.column_stack([np.asarray(vertex[c], np.float64) for c in "xyz"])
    tris, numbers, n_faces, polygons = [], [], 0, False
    for el, n, props in elements:
        lists = [prop for prop, _, item in props if item is not None]
        key = next((p for p in lists if p in ("vertex_indices", "vertex_index")), None)
        if n == 0 or el == "vertex" or (key is None and el not in ("face", "tristrips")):
            continue
        if key is None or el not in ("face", "tristrips"):
            raise InputError(f"cannot read {path.name}: its '{el}' element ({n} rows) is not read as faces "
                             "(only 'face' and 'tristrips' lists of vertex_indices are)")
        index, count = els[el][key]
        index = _as_index(np.asarray(index), path.name)
        if el == "face":
            faces, poly = _polygons(count, index, path.name)
            polygons |= poly is not None
            poly = np.arange(len(faces)) if poly is None else poly
        else:  # the rows of strips, -1 between them as between the strips in a row
            flat = np.full(len(index) + len(count), -1, np.int64)
            flat[_ranges(np.cumsum(count + 1) - (count + 1), count)] = index
            faces = _strips(flat)
            poly = np.arange(len(faces))
        tris.append(faces)
        numbers.append(poly + n_faces)
        n_faces += int(poly.max()) + 1 if len(poly) else 0
    if not tris:
        return points, None, None
    return points, np.concatenate(tris), (np.concatenate(numbers) if polygons else None)


_READERS = {".obj": _load_obj, ".off": _load_off, ".ply": _load_ply}


_DRACO = "KHR_draco_mesh_compression"


def _load_trimesh(path: Path, suffix: str):
    import trimesh

    source, kwargs, draco = path, {}, False
    if suffix in (".gltf", ".glb"):
        source, kwargs, draco = _gltf_source(path, suffix)
    with _each_message_once(logging.getLogger("trimesh")):
        obj = trimesh.load(source, process=False, maintain_order=True, **kwargs)
    if isinstance(obj, trimesh.Scene):
        geoms = [g for g in obj.dump() if hasattr(g, "vertices")]
        if not geoms:
            raise InputError(f"{path.name} holds no geometry")
        meshes = [g for g in geoms if isinstance(g, trimesh.Trimesh)]
        obj = trimesh.util.concatenate(meshes) if meshes else geoms[0]
    vertices = np.asarray(obj.vertices)
    faces = getattr(obj, "faces", None)
    if faces is not None and len(faces) == 0:
        faces = None
    if len(vertices) == 0:
        raise InputError(f"{path.name} holds no vertices")
    if draco and not np.ptp(vertices, axis=0).any():  # trimesh leaves undecoded accessors zero
        raise InputError(f"cannot read {path.name}: its Draco-compressed meshes were not decoded "
                         f"(trimesh {trimesh.__version__}; pip install 'modalparts[draco]')")
    return vertices, faces


@contextmanager
def _each_message_once(logger: logging.Logger):
    """Let `logger` pass each distinct message once (trimesh repeats a warning
    for every primitive of a glTF, by the dozen)."""
    seen = set()

    def once(record):
        key = (record.levelno, record.getMessage())
        if key in seen:
            return False
        seen.add(key)
        return True

    logger.addFilter(once)
    try:
        yield
    finally:
        logger.removeFilter(once)


def _gltf_source(path: Path, suffix: str):
    """What trimesh is to read of a glTF file, after checks of its JSON: the
    file itself, or, when it holds skinned meshes, a copy whose JSON places
    them as glTF does, and whether it needs Draco.

    glTF ignores the transform of a skinned mesh's node and of its parents
    (the joints place the mesh; at rest it is where its vertices are), so
    each skinned mesh moves to a root node of its own without a transform;
    trimesh would apply the node's (an armature's 0.0254 made a character 40
    times too small beside the scene's other meshes)."""
    data = path.read_bytes()
    header, rest = _gltf_json(data, suffix, path.name)
    for buffer in header.get("buffers", []):
        uri = buffer.get("uri")
        if uri and not uri.startswith("data:") and _beside(path, uri) is None:
            raise InputError(f"cannot read {path.name}: its buffer file {uri!r} is missing")
    draco = _needs_draco(header)
    if draco:
        try:
            import DracoPy  # noqa: F401
        except ImportError:
            raise InputError(f"{path.name} is Draco-compressed ({_DRACO}): reading it needs DracoPy "
                             "(pip install DracoPy)") from None
    if not _unskin(header):
        return path, {"resolver": _gltf_resolver(path)}, draco
    text = json.dumps(header).encode()
    if suffix == ".glb":
        text += b" " * (-len(text) % 4)  # chunks are 4-byte aligned
        chunk = struct.pack("<I4s", len(text), b"JSON") + text
        data = struct.pack("<4sII", b"glTF", 2, 12 + len(chunk) + len(rest)) + chunk + rest
    else:
        data = text
    return io.BytesIO(data), {"file_type": suffix[1:], "resolver": _gltf_resolver(path)}, draco


def _beside(path: Path, uri: str) -> Path | None:
    """The file a glTF's relative `uri` names beside it (as written, or percent-decoded as
    URIs are: 'my%20mesh.bin'), or None."""
    for name in (uri, unquote(uri)):
        if (path.parent / name).is_file():
            return path.parent / name
    return None


def _gltf_resolver(path: Path):
    """trimesh's resolver of the files beside a glTF, reading percent-encoded URIs too."""
    import trimesh

    class Resolver(trimesh.resolvers.FilePathResolver):
        def get(self, name):
            found = _beside(path, name)
            return super().get(name if found is None else str(found.relative_to(path.parent)))

    return Resolver(path)


def _gltf_json(data: bytes, suffix: str, name: str):
    """The JSON of a .gltf or .glb, and for a .glb the bytes after its JSON chunk."""
    if suffix == ".gltf":
        return json.loads(data.decode("utf-8-sig")), b""
    if len(data) < 20 or data[:4] != b"glTF":
        raise InputError(f"cannot read {name}: not a binary glTF (no 'glTF' header)")
    size, kind = struct.unpack_from("<I4s", data, 12)
    if kind != b"JSON" or 20 + size > len(data):
        raise InputError(f"cannot read {name}: its first chunk is not the glTF JSON")
    return json.loads(data[20:20 + size].decode("utf-8")), data[20 + size:]


def _needs_draco(header: dict) -> bool:
    """Whether a glTF's meshes can only be read by decoding Draco: the extension
    is required, or a compressed primitive has no uncompressed positions."""
    if _DRACO in header.get("extensionsRequired", []):
        return True
    if _DRACO not in header.get("extensionsUsed", []):
        return False
    accessors = header.get("accessors", [])
    for mesh in header.get("meshes", []):
        for prim in mesh.get("primitives", []):
            at = prim.get("attributes", {}).get("POSITION")
            if _DRACO in prim.get("extensions", {}) and not (
                isinstance(at, int) and 0 <= at < len(accessors) and "bufferView" in accessors[at]
            ):
                return True
    return False


def _unskin(header: dict) -> bool:
    """Move each skinned mesh of the default scene to a new root node without a
    transform (see :func:`_gltf_source`); whether any moved."""
    nodes = header.get("nodes", [])
    if not any("skin" in n and "mesh" in n for n in nodes) or not header.get("scenes"):
        return False
    scene = header["scenes"][header.get("scene", 0)]
    roots = scene.setdefault("nodes", [])
    seen, todo = set(), list(roots)
    while todo:  # the nodes of the scene
        i = todo.pop()
        if i not in seen:
            seen.add(i)
            todo += nodes[i].get("children", [])
    moved = [i for i in sorted(seen) if "skin" in nodes[i] and "mesh" in nodes[i]]
    for i in moved:
        node = nodes[i]
        nodes.append({"name": node.get("name", str(i)), "mesh": node.pop("mesh")})
        node.pop("skin")
        roots.append(len(nodes) - 1)
    return bool(moved)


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


def _merge_duplicates(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """The distinct points of `shape` (quantized at 1e-9 of the diagonal, in the
    file order of their first occurrence) and each input vertex's index among them."""
    points, scale = shape.points, shape.diagonal
    if scale <= 0:
        raise InputError("degenerate geometry: all points coincide")
    keys = np.round((points - points.min(0)) / (scale * 1e-9)).astype(np.int64)
    # one 64-bit hash per row makes a 1-D unique (a 1M-point cloud: 0.3 s, rows 1.4 s); rows of one
    # hash must be one point, else (never seen) the exact unique over rows decides
    h = keys @ np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9], dtype=np.uint64).view(np.int64)
    _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    if not (keys == keys[first[inverse]]).all():
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return points[first[order]], rank[inverse.ravel()]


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
    upoints, merged = _merge_duplicates(shape)
    faces, _ = _clean_faces(upoints, merged[shape.faces], shape.diagonal)
    if len(faces) == 0:
        return every
    n_comp, comp = _components(len(upoints), mesh_edges(faces))
    used = np.zeros(len(upoints), bool)
    used[faces.ravel()] = True
    sizes = np.bincount(comp[used], minlength=n_comp)
    big = np.flatnonzero(sizes >= max(min_component * used.sum(), MIN_POINTS))
    if len(big) < 2:
        return every
    tri = upoints[faces]
    area = np.bincount(comp[faces[:, 0]], np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                                                          axis=1), minlength=n_comp)
    big = big[np.argsort(-area[big], kind="stable")]
    on_input = comp[merged]
    return [np.flatnonzero(on_input == c) for c in big]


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
    upoints, merged_of_input = _merge_duplicates(shape)
    if len(upoints) < len(shape.points):
        notes.append(f"merged {len(shape.points) - len(upoints)} duplicate vertices")
    if len(upoints) < MIN_POINTS:
        raise InputError(f"too few distinct points: {len(upoints)}, at least {MIN_POINTS} are needed")
    faces = None
    if shape.faces is not None:
        faces, n_bad = _clean_faces(upoints, merged_of_input[shape.faces], shape.diagonal)
        if n_bad:
            notes.append(f"dropped {n_bad} degenerate faces")
        if len(faces) == 0:
            raise InputError("degenerate geometry: every face has zero area")

    # analysed vertices: referenced by faces and in large enough components
    keep = np.ones(len(upoints), bool)
    if shape.faces is None and len(upoints) > 2 * MIN_POINTS:
        # a cloud's stray points (a scan's outliers): the 8th neighbour 10 times farther than the
        # median point's. The neighbourhood graph would join each to its 4 nearest points across the
        # gap, long stiff sticks that the modes bend (20 outliers around a capsule gave it a second
        # part). Measured: the PSB, horse and rig models' vertices reach at most 4.0 times. A cloud
        # whose spacing varies more than tenfold would see its sparse region as stray: when more
        # than `min_component` of the points (and 10) look stray, none is taken for one.
        d8 = cKDTree(upoints).query(upoints, k=min(9, len(upoints)), workers=-1)[0][:, -1]
        stray = d8 > 10.0 * np.median(d8)
        if stray.sum() > max(min_component * len(upoints), MIN_POINTS):
            notes.append(f"{int(stray.sum())} points far from the others, too many to be stray: all analysed")
            stray[:] = False
        if stray.any():
            notes.append(f"{int(stray.sum())} stray points (far from every other point): labelled by nearest point")
            keep &= ~stray
    if faces is not None:
        used = np.zeros(len(upoints), bool)
        used[faces.ravel()] = True
        if (~used).sum():
            notes.append(f"{int((~used).sum())} vertices in no face: labelled by nearest point")
        keep &= used
        edges, count = mesh_edges(faces, return_counts=True)
        rim = _on_edges(edges[count == 1], len(upoints))
        n_comp, comp = _components(len(upoints), edges)
        if n_comp > 1:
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
            keep &= ~dropped
    if keep.sum() < MIN_POINTS:
        where = "" if faces is None or n_comp < 2 else f" (in the largest of {int((sizes > 0).sum())} separate pieces)"
        raise InputError(f"too few usable points: {int(keep.sum())}{where}, at least {MIN_POINTS} are needed")
    kept = upoints[keep]
    spread = np.linalg.svd(kept - kept.mean(axis=0), compute_uv=False)
    if spread[1] <= 1e-6 * spread[0]:  # a line has no surface: rotations about it cost nothing
        raise InputError("degenerate geometry: the points lie on a line")

    kept_idx = np.flatnonzero(keep)
    new_of_merged = np.full(len(upoints), -1, np.int64)
    new_of_merged[kept_idx] = np.arange(len(kept_idx))
    apoints = upoints[kept_idx]
    afaces = None
    if faces is not None:
        fk = new_of_merged[faces]
        afaces = fk[(fk >= 0).all(axis=1)]

    # on the cleaned mesh (whole pieces are kept or dropped, so their rims are the same);
    # a subsample's dual triangles have a few spurious rim edges
    boundary = rim[kept_idx] if faces is not None else None
    subsampled = False
    if len(apoints) > max_points:
        subsampled = True
        if afaces is not None:
            apoints, afaces, cell = _voronoi_subsample(apoints, afaces, max_points)
        else:
            apoints, cell = _voxel_subsample(apoints, max_points)
        notes.append(f"analysed on a subsample of {len(apoints)} of {len(kept_idx)} points")
        new_of_merged[kept_idx] = cell
        if boundary is not None:
            on_rim = np.zeros(len(apoints), bool)
            on_rim[cell[boundary]] = True
            boundary = on_rim
    # vertices not analysed take their nearest analysed point
    missing = new_of_merged < 0
    if missing.any():
        _, nearest = cKDTree(apoints).query(upoints[missing], workers=-1)
        new_of_merged[missing] = nearest
    vertex_map = new_of_merged[merged_of_input]
    return Prepared(apoints, afaces, vertex_map, subsampled, notes, boundary)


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
        n = cells.max(axis=0) + 1  # one key per cell, in the order of (x, y, z)
        return cells, (cells[:, 0] * n[1] + cells[:, 1]) * n[2] + cells[:, 2]

    def pick(h):
        cells, key = cells_of(h)
        centre = (cells + 0.5) * h + lo_pt
        d = np.einsum("ij,ij->i", points - centre, points - centre)
        order = np.lexsort((d, key))
        k = key[order]
        first = np.ones(len(order), bool)
        first[1:] = k[1:] != k[:-1]
        return np.sort(order[first])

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


def _voxel_subsample(points: np.ndarray, target: int):
    idx = spread_sample(points, target)
    _, cell = cKDTree(points[idx]).query(points)
    return points[idx], cell.astype(np.int64)


def _voronoi_subsample(points: np.ndarray, faces: np.ndarray, target: int):
    """Subsample a mesh: voxel-grid seeds, geodesic Voronoi cells by
    multi-source Dijkstra along the edges, dual triangles where three cells meet."""
    seeds = spread_sample(points, target)
    edges = mesh_edges(faces)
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
