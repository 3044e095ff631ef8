"""File readers: the points, triangles and polygons a mesh or point-cloud file holds.

OBJ, OFF and PLY are parsed here, so the vertices stay in file order and each
polygon's triangles are known; STL and glTF/GLB are read through trimesh, the
glTF's JSON checked and its skinned meshes placed first. :func:`read` is the
one entry point: it picks the reader by suffix and turns every failure into
one :class:`~modalparts.errors.InputError`. Building and validating a
:class:`~modalparts.shape.Shape` from what it returns is ``shape.load``'s job.
"""

from __future__ import annotations

import base64
import io
import json
import logging
import re
import struct
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from .errors import InputError

__all__ = ["read", "up_axis", "MESH_FORMATS", "POINT_FORMATS"]

log = logging.getLogger(__name__)

MESH_FORMATS = (".obj", ".off", ".ply", ".stl", ".gltf", ".glb")
POINT_FORMATS = (".ply", ".xyz", ".pts", ".txt", ".csv", ".npy", ".las", ".laz")


def read(path: Path):
    """The geometry of a mesh or point-cloud file, as the file holds it.

    Meshes: OBJ, OFF (also nOFF, 4OFF), PLY (``face`` polygons and
    ``tristrips``), STL, glTF/GLB (the default scene, node transforms applied;
    skinned meshes as their vertices hold them, sparse accessors, triangle
    fans, quantized positions, morph targets at their default weights, GPU
    instances, Draco-compressed meshes with DracoPy; other required extensions
    that may change the geometry, meshopt among them, are refused). Point
    clouds: PLY without faces, XYZ / PTS / TXT text (the first three columns
    of each row), NPY ``(N, 3)`` (the first three columns of ``(N, K)``),
    LAS / LAZ (a LiDAR scan's points, scaled and offset, with laspy; LAZ also
    with lazrs).

    Parameters
    ----------
    path : Path

    Returns
    -------
    points : (N, 3) array
    faces : (F, 3) int array or None
        Triangles; ``None`` for a point cloud.
    polygon_of : (F,) int64 or None
        Each triangle's face of the file, when the file has polygons of more
        than three vertices (see ``Shape.polygon_of``).

    Raises
    ------
    InputError
        The file is missing, of an unknown format, or unreadable.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"no such file: {path}")
    if path.is_dir():
        raise InputError(f"expected a file, got a directory: {path}")
    if not path.is_file():  # a pipe or a device: reading it waits for a writer
        raise InputError(f"expected a file, got a pipe or a device: {path}")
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
            return _read(path, suffix)
    except InputError:
        raise
    except Exception as exc:  # a parser's own error: report it in one line
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        if not msg or not isinstance(exc, (ValueError, OSError)):  # a slip on bad data: "'POSITION'" says little
            msg = f"malformed or unsupported content ({type(exc).__name__}{': ' * bool(msg)}{msg})"
        raise InputError(f"cannot read {path.name}: {msg}") from None


#: the up axis of the formats that define one: glTF 2.0's is +Y ("glTF defines +Y as up"); OBJ, OFF,
#: PLY and STL have no standard one (files of each are Y-up and Z-up alike) and none is guessed
UP_AXES = {".gltf": (0.0, 1.0, 0.0), ".glb": (0.0, 1.0, 0.0), ".las": (0.0, 0.0, 1.0), ".laz": (0.0, 0.0, 1.0)}


def up_axis(path) -> np.ndarray | None:
    """The up axis ``(3,) float64`` of `path`'s format, where the format defines one
    (glTF/GLB: +Y, which trimesh keeps as the file has it), else None.

    Examples
    --------
    >>> up_axis("robot.glb").tolist(), up_axis("robot.obj")
    ([0.0, 1.0, 0.0], None)
    """
    up = UP_AXES.get(Path(path).suffix.lower())
    return None if up is None else np.array(up)


def _read(path: Path, suffix: str):
    """``(points, faces, polygon_of)`` as the file of that suffix holds them."""
    if suffix == ".npy":
        array = np.load(path, allow_pickle=False)
        if np.iscomplexobj(array):
            raise InputError(f"{path.name} holds complex numbers, not coordinates")
        if array.ndim == 2 and 3 < array.shape[1] < array.shape[0]:  # x y z and more (intensity, normals)
            array = array[:, :3]
        return array, None, None
    if suffix in (".xyz", ".pts", ".txt", ".csv"):
        return _load_text_points(path), None, None
    if suffix in (".las", ".laz"):
        return _load_las(path), None, None
    if suffix in _READERS:
        return _READERS[suffix](path)
    return (*_load_trimesh(path, suffix), None)


def _load_las(path: Path) -> np.ndarray:
    """The points of a LAS or LAZ file (ASPRS LiDAR), in its coordinates (scale and offset applied),
    read with laspy; a LAZ file's compression needs one of laspy's backends (lazrs)."""
    try:
        import laspy
    except ImportError:
        raise InputError(f"reading {path.name} needs laspy (pip install 'modalparts[las]')") from None
    _check_las_header(path)
    # lazrs on one thread: its parallel decoder aborts the process on a damaged file (a Rust panic)
    backend = laspy.LazBackend.Lazrs if laspy.LazBackend.Lazrs.is_available() else None
    try:
        with laspy.open(path, laz_backend=backend) as reader:
            las = reader.read()
    except laspy.errors.LaspyException as exc:
        if "LazBackend" in str(exc) or "decompress" in str(exc):
            raise InputError(f"{path.name} is LAZ-compressed: reading it needs lazrs "
                             "(pip install 'modalparts[las]')") from None
        raise InputError(f"cannot read {path.name}: {exc}") from None
    except (KeyboardInterrupt, SystemExit, InputError):
        raise
    except BaseException as exc:  # noqa: BLE001 - a decoder's panic is a BaseException (pyo3)
        raise InputError(f"cannot read {path.name}: {type(exc).__name__}: {exc}") from None
    return np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)]).astype(np.float64)


#: a LAZ file holds at most this many times its size in points (LASzip compresses 5-20 times)
LAZ_RATIO = 100


def _check_las_header(path: Path) -> None:
    """Refuse a LAS/LAZ public header whose counts the file cannot hold, before laspy reads it: laspy
    reads as many VLRs as the header counts (a damaged count of 4e9 never ends) and allocates its point
    count (21 GB for a file of 400 bytes). The fields are those of LAS 1.0-1.4 (ASPRS)."""
    with open(path, "rb") as fh:
        head = fh.read(375)
    size = path.stat().st_size
    if len(head) < 227 or head[:4] != b"LASF":
        return  # laspy says what is wrong
    header_size, offset, n_vlrs = struct.unpack_from("<HII", head, 94)
    point_format, record = struct.unpack_from("<BH", head, 104)
    n, (evlr_start, n_evlrs) = struct.unpack_from("<I", head, 107)[0], (size, 0)
    if head[24:26] == b"\x01\x04" and header_size >= 255 and len(head) >= 255:  # 1.4: 64-bit counts, EVLRs
        evlr_start, n_evlrs, n64 = struct.unpack_from("<QIQ", head, 235)
        n = max(n, n64)
    room = (size - offset) * (LAZ_RATIO if point_format & 0xC0 else 1)
    n_records = n_vlrs + n_evlrs
    if (not header_size <= offset <= size or n_vlrs * 54 > offset - header_size or n * record > room
            or (n_evlrs and not 0 <= size - evlr_start >= n_evlrs * 60)):
        raise InputError(f"cannot read {path.name}: its header counts {n} points and {n_records} records "
                         f"of variable length, more than its {size} bytes hold")


def _load_text_points(path: Path) -> np.ndarray:
    """The first three values of each row of a text cloud (:func:`_fields`); a first row of one
    value (a .pts count) or of names (``x y z``) is skipped, ``#`` and ``//`` lines are comments.
    All rows at once (:func:`_text_points_at_once`); row by row only to say what is wrong where.
    Double quotes are dropped (a spreadsheet's CSV quotes every value)."""
    fast = _text_points_at_once(_text_bytes(path).replace(b'"', b""))
    return fast if fast is not None else _text_points_by_row(path)


def _text_points_at_once(data: bytes) -> np.ndarray | None:
    """:func:`_load_text_points` of a well-formed file's bytes, or None for the row-by-row reader."""
    body = re.sub(rb"(?m)^[ \t]*(#|//).*$", b"", data) if b"#" in data or b"//" in data else data
    if b"_" in body:  # float() reads '1_0' as 10: refused row by row
        return None
    first = re.search(rb"(?m)^[ \t]*\S.*$", body)
    if first is None:
        return None
    fields = _fields(first.group().decode("utf-8", "replace"))
    if len(fields) == 1 or not all(_is_number(v) for v in fields[:3]):  # a count or column names
        body = body[:first.start()] + body[first.end():]
        first = re.search(rb"(?m)^[ \t]*\S.*$", body)
        if first is None:
            return None
    comma = re.search(rb"(?m)^[^\n]*,[^\n]*$", body[first.start():])  # the first row with a comma decides
    row = (comma or first).group().decode("utf-8", "replace")
    decimal = _decimal_commas(row)
    if decimal and b"." in body:
        return None
    grouped = _thousands(row)
    if not grouped and b"," in body and re.search(rb"(?m)(^|\s)[-+]?\d{1,3}(,\d{3})+\.\d*(\s|$)", body):
        return None  # some later row groups thousands: row by row (:func:`_fields`)
    if b"," in body or b";" in body:
        body = body.replace(b",", b"." if decimal else b"" if grouped else b" ").replace(b";", b" ")
    try:  # numpy's own parser when every row has as many values (the fastest), else row lengths
        table = np.loadtxt(io.BytesIO(body), ndmin=2)
        return table[:, :3] if table.shape[1] >= 3 else None
    except ValueError:
        pass
    try:
        values, start, count = _token_rows(body)
    except ValueError:
        return None
    rows = count > 0
    one = rows & (count == 1)
    rows &= ~(one & (values[np.minimum(start, len(values) - 1)] % 1 == 0))  # a scan's count (a .pts of many)
    if (count[rows] < 3).any():
        return None
    return values[start[rows][:, None] + np.arange(3)]


def _text_points_by_row(path: Path) -> np.ndarray:
    rows, headed = [], False
    with open(path, encoding="utf-8-sig", errors="replace") as fh:  # -sig: a byte-order mark is no text
        for lineno, line in enumerate(fh, 1):
            parts = _fields(line.replace('"', ""))
            if not parts or parts[0].startswith(("#", "//")):
                continue
            if len(parts) < 3:
                if len(parts) == 1 and (parts[0].isdigit() or not rows):
                    continue  # a .pts header with the point count (one per scan)
                raise InputError(f"{path.name}, line {lineno}: expected x y z, got {line.strip()!r}")
            try:
                if any("_" in v for v in parts[:3]):  # float() reads '1_0' as 10
                    raise ValueError
                rows.append([float(v) for v in parts[:3]])
            except ValueError:
                if not rows and not headed:  # a header of column names ("x y z")
                    headed = True
                    continue
                raise InputError(
                    f"{path.name}, line {lineno}: not a number in {line.strip()!r}"
                ) from None
    if not rows:
        raise InputError(f"{path.name} holds no points")
    return np.array(rows)


def _fields(line: str) -> list[str]:
    """The values of a text row of coordinates, separated by blanks, commas or semicolons; where
    they are separated by semicolons or blanks and hold commas but no point ('1,5;2,25;3,0'),
    the commas are decimal commas; where blanks separate numbers whose commas group thousands
    ('1,234.5 -2,345.25 10.0', a spreadsheet's export), the commas are dropped."""
    if _decimal_commas(line):
        return [f.replace(",", ".") for f in re.split(r"[;\s]+", line.strip())]
    if _thousands(line):
        return line.replace(",", "").split()
    return line.replace(",", " ").replace(";", " ").split()


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _decimal_commas(line: str) -> bool:
    """Whether a row's commas are decimal commas (see :func:`_fields`)."""
    return "," in line and "." not in line and len(re.split(r"[;\s]+", line.strip())) >= 3


_GROUPED = re.compile(r"[-+]?\d{1,3}(,\d{3})+(\.\d*)?([eE][-+]?\d+)?")


def _thousands(line: str) -> bool:
    """Whether a row's commas group thousands (see :func:`_fields`): a point in the row, and at least
    three blank-separated values, each a number, some with commas between groups of three digits."""
    fields = line.split()
    return ("," in line and "." in line and len(fields) >= 3
            and all(_GROUPED.fullmatch(f) or ("," not in f and _is_number(f)) for f in fields)
            and any("," in f for f in fields))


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


def _polygons(count: np.ndarray, index: np.ndarray, name: str, points: np.ndarray | None = None):
    """Triangles of polygons given one after another (polygon i: the next
    ``count[i]`` entries of `index`): the fan ``(v0, vj, vj+1)`` of each, in file
    order, and for each triangle its polygon's number (``None`` when every
    polygon is a triangle). A face of one or two vertices is one degenerate
    triangle (its last vertex repeated), so that every face of the file keeps its
    number and gets its line in faces.seg (one of no vertex: at vertex 0). With
    `points`, a polygon whose fan folds (a concave one, a fan triangle facing
    against the polygon) is cut into ears instead (:func:`_ears`)."""
    count = np.asarray(count, np.int64)
    start = np.cumsum(count) - count
    if (count < 3).any():
        log.warning("%s: %d faces of fewer than 3 vertices, each kept as a triangle of zero area", name,
                    int((count < 3).sum()))
        empty = count == 0
        if empty.any():
            index = np.append(index, 0)
            start, count = np.where(empty, len(index) - 1, start), np.maximum(count, 1)
    n = np.maximum(count - 2, 1)
    poly = np.repeat(np.arange(len(count)), n)
    j = _ranges(np.zeros(len(n), np.int64), n)
    base, last = start[poly], start[poly] + count[poly] - 1
    faces = np.column_stack([index[base], index[np.minimum(base + j + 1, last)], index[np.minimum(base + j + 2, last)]])
    if points is not None and (count > 3).any() and len(faces) and 0 <= faces.min() and faces.max() < len(points):
        p = np.asarray(points, np.float64)
        cross = np.cross(p[faces[:, 1]] - p[faces[:, 0]], p[faces[:, 2]] - p[faces[:, 0]])
        normal = np.zeros((len(count), 3))
        np.add.at(normal, poly, cross)  # the polygon's vector area (Newell's), whatever its shape
        folded = np.unique(poly[np.einsum("ij,ij->i", cross, normal[poly]) < 0])
        large = folded[count[folded] > _EARS_UP_TO]
        if len(large):
            log.warning("%s: %d folded polygons of more than %d corners left as fans", name, len(large), _EARS_UP_TO)
        for k in folded[count[folded] <= _EARS_UP_TO]:  # concave polygons only, rare: one ear cutting each
            rows = np.flatnonzero(poly == k)
            corners = index[start[k]:start[k] + count[k]]
            faces[rows] = corners[_ears(p[corners], normal[k])]
    return faces, (None if (count == 3).all() else poly)


#: the most corners a folded polygon is cut into ears for (the cutting takes k^3 steps)
_EARS_UP_TO = 64


def _ears(polygon: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Ear clipping of a simple polygon ``(k, 3)`` (its corners in order) seen along `normal`:
    ``(k - 2, 3)`` corner numbers, each triangle turning as the polygon does. Where no ear is left
    (a self-crossing polygon), the rest is fanned."""
    n = normal / max(np.linalg.norm(normal), 1e-300)
    u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    xy = np.column_stack([polygon @ u, polygon @ np.cross(n, u)])
    left, out = list(range(len(polygon))), []

    def turn(a, b, c):
        return (xy[b, 0] - xy[a, 0]) * (xy[c, 1] - xy[a, 1]) - (xy[b, 1] - xy[a, 1]) * (xy[c, 0] - xy[a, 0])

    while len(left) > 3:
        for m in range(len(left)):
            a, b, c = left[m - 1], left[m], left[(m + 1) % len(left)]
            if turn(a, b, c) <= 0:
                continue  # a reflex corner (or a straight one) is no ear
            inside = [q for q in left if q not in (a, b, c)
                      and turn(a, b, q) >= 0 and turn(b, c, q) >= 0 and turn(c, a, q) >= 0]
            if not inside:
                out.append((a, b, c))
                left.pop(m)
                break
        else:
            break
    out += [(left[0], left[m], left[m + 1]) for m in range(1, len(left) - 1)]
    return np.array(out, np.int64)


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


_BOM = b"\xef\xbb\xbf"


def _text_bytes(path: Path) -> bytes:
    """A text format's bytes without the UTF-8 byte-order mark some editors write first (an
    OBJ's first ``v`` line after it was no vertex line, and every face pointed one vertex off),
    its lines ended by ``\\n`` (old Mac files end them by ``\\r`` alone: one line, no vertex)."""
    data = path.read_bytes()
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    return data[len(_BOM):] if data.startswith(_BOM) else data


def _load_obj(path: Path):
    """OBJ's ``v`` lines (one vertex each, in file order) and ``f`` lines (their
    polygons, triangulated here: trimesh reorders faces and repeats vertices per material)."""
    data = _text_bytes(path)
    if b"\\" in data:  # a line ending in a backslash continues on the next
        data = re.sub(rb"\\[ \t]*\n", b" ", data)
    vlines = re.findall(rb"^[ \t]*v[ \t]([^\r\n#]*)", data, re.M)
    flines = re.findall(rb"^[ \t]*fo?[ \t]([^\r\n#]*)", data, re.M)  # fo: an old spelling of f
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
                 for pattern in (rb"^[ \t]*v[ \t]", rb"^[ \t]*fo?[ \t]")]
        before = np.repeat(np.searchsorted(where[0], where[1]), count)
        idx = np.where(idx < 0, before + idx, idx - 1)
    else:
        idx -= 1
    return (points, *_polygons(count, idx, path.name, points))


def _load_off(path: Path):
    """OFF's vertices and polygons (``n i1 .. in`` per face line, colours after
    them ignored), read here so polygons keep their file order."""
    text = re.sub(rb"#[^\n]*", b"", _text_bytes(path))
    head = re.match(rb"\s*([A-Za-z0-9]*)off", text, re.I)  # [ST][C][N][4][n]OFF, any case
    if head is None:
        raise InputError(f"cannot read {path.name}: not an OFF file (no OFF header)")
    values, start, count = _token_rows(text[head.end():])
    first, count = start[count > 0], count[count > 0]  # the non-empty lines
    if head.group(1).endswith(b"n"):  # nOFF: the dimension first, on a line of its own
        if not len(count) or values[first[0]] != 3:
            raise InputError(f"cannot read {path.name}: an nOFF file of dimension "
                             f"{values[first[0]] if len(count) else '(none)'}, not 3")
        first, count = first[1:], count[1:]
    width = 4 if b"4" in head.group(1) else 3  # 4OFF: homogeneous coordinates
    if len(count) and (count[0] < 2 or (count[1:] == 1).mean() > 0.5):  # a number per line, not a row
        return _off_stream(values[first[0]:], width, path.name)
    if len(count) == 0 or count[0] < 2:
        raise InputError(f"cannot read {path.name}: no vertex and face counts after OFF")
    n_v, n_f = values[first[0]:first[0] + 2]
    if not (np.isfinite([n_v, n_f]).all() and min(n_v, n_f) >= 0 and n_v == int(n_v) and n_f == int(n_f)):
        raise InputError(f"cannot read {path.name}: the vertex and face counts after OFF are "
                         f"{n_v:g} and {n_f:g}, not counts")
    n_v, n_f = int(n_v), int(n_f)
    if len(count) < 1 + n_v + n_f:
        raise InputError(f"cannot read {path.name}: {n_v} vertices and {n_f} faces announced, "
                         f"{len(count) - 1} lines follow")
    vs, vc = first[1:1 + n_v], count[1:1 + n_v]
    if (vc < width).any():
        raise InputError(f"cannot read {path.name}: a vertex line has fewer than {width} coordinates")
    points = values[vs[:, None] + np.arange(3)]
    if width == 4:
        points = points / values[vs + 3][:, None]
    if n_f == 0:
        return points, None, None
    fs, fc = first[1 + n_v:1 + n_v + n_f], count[1 + n_v:1 + n_v + n_f]
    n = _as_index(values[fs], path.name)
    if (n < 0).any() or (fc < n + 1).any():
        raise InputError(f"cannot read {path.name}: a face line holds fewer vertex indices than it announces")
    return (points, *_polygons(n, _as_index(values[_ranges(fs + 1, n)], path.name), path.name, points))


def _off_stream(values: np.ndarray, width: int, name: str):
    """An OFF written as a stream of numbers, not rows (one per line, as some exporters wrap it): the
    counts, the vertices, then each face's corner count and corners (no colours: nothing ends a face)."""
    if len(values) < 2 or not all(v >= 0 and v == int(v) for v in values[:2]):
        raise InputError(f"cannot read {name}: no vertex and face counts after OFF")
    n_v, n_f = int(values[0]), int(values[1])
    for at in (3, 2):  # the edge count is optional in a stream: the faces' corner counts tell
        end = at + width * n_v
        if len(values) < end:
            continue
        coords = values[at:end].reshape(n_v, width)
        points = coords[:, :3] / coords[:, 3:] if width == 4 else coords
        if n_f == 0:
            return points, None, None
        rest = values[end:]
        n = int(rest[0]) if len(rest) and rest[0] == int(rest[0]) else 0
        if n >= 3 and len(rest) >= n_f * (n + 1) and (rest[:n_f * (n + 1):n + 1] == n).all():
            table = _as_index(rest[:n_f * (n + 1)].reshape(n_f, n + 1)[:, 1:], name)
            return (points, *_polygons(np.full(n_f, n), table.ravel(), name, points))
    raise InputError(f"cannot read {name}: a stream of numbers that is not {n_v} vertices and {n_f} faces "
                     "of one corner count")


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def _ply_header(data: bytes, name: str):
    """The format, the elements ``[(name, count, [(property, type, list item type or None)])]``
    and where the body begins."""
    # a line of its own, not a comment's word, in the first megabyte (not in a binary body)
    found = re.search(rb"^[ \t]*end_header[ \t]*\r?$", data[: 1 << 20], re.M)
    if not data.startswith(b"ply") or found is None:
        raise InputError(f"cannot read {name}: not a PLY file (no 'ply' ... 'end_header' header)")
    end = found.start()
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
    """A PLY's vertices and its ``face`` polygons and ``tristrips``, read here (trimesh drops strips
    and reorders faces). Another element of vertex index lists (a scan's ``range_grid``) is an error
    rather than a point cloud."""
    data = path.read_bytes()
    data = data[len(_BOM):] if data.startswith(_BOM) else data  # an editor's byte-order mark before "ply"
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
            faces, poly = _polygons(count, index, path.name, points)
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


_FACET = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def _load_stl(path: Path):
    """An STL's triangles, three points each as the file stores them. Binary when its size is what
    its facet count says (an ASCII header may begin with 'solid' too), ASCII when it holds ``vertex``
    rows (whatever its solid's name says), else binary with the facets its size holds when the
    count is wrong (said), or refused as truncated; a few bytes after the facets (less than one) are
    padding, said and left."""
    data = path.read_bytes()
    count = struct.unpack_from("<I", data, 80)[0] if len(data) >= 84 else -1
    if count >= 0 and len(data) != 84 + 50 * count:
        text = re.findall(rb"^[ \t]*vertex[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", data, re.MULTILINE | re.IGNORECASE)
        plain = data[len(_BOM):] if data.startswith(_BOM) else data
        if text and plain.lstrip().lower().startswith(b"solid"):
            try:
                corners = np.array(text, dtype=np.float64)
            except ValueError:
                raise InputError(f"cannot read {path.name}: a vertex row of its ASCII STL is not three numbers") \
                    from None
            if len(corners) % 3:
                raise InputError(f"cannot read {path.name}: its ASCII STL has {len(corners)} vertex rows, "
                                 "not three per facet")
            return corners, np.arange(len(corners)).reshape(-1, 3), None
        held = (len(data) - 84) // 50
        if count > 0 and held == count:  # padding after the facets
            log.warning("%s: %d bytes after its %d facets left", path.name, len(data) - 84 - 50 * count, count)
        else:
            if (len(data) - 84) % 50 or held == 0:
                kind = "neither an ASCII STL (no 'solid' with 'vertex' rows) nor" if not text else "not"
                raise InputError(f"cannot read {path.name}: {kind} a binary STL (its header says {count} facets, "
                                 f"{84 + 50 * count} bytes, and it holds {len(data)} bytes)")
            log.warning("%s: its header says %d facets, the file holds %d: all %d read", path.name, count, held, held)
            count = held
    if count <= 0:
        raise InputError(f"{path.name} holds no facets")
    corners = np.frombuffer(data, _FACET, count=count, offset=84)["corners"].reshape(-1, 3).astype(np.float64)
    return corners, np.arange(len(corners)).reshape(-1, 3), None


_READERS = {".obj": _load_obj, ".off": _load_off, ".ply": _load_ply, ".stl": _load_stl}


_DRACO = "KHR_draco_mesh_compression"
_INSTANCING = "EXT_mesh_gpu_instancing"
_MESHOPT = "EXT_meshopt_compression"
#: the required glTF extensions that the reader honours (Draco with DracoPy), and those that change no
#: geometry (materials, textures, lights); any other required one is refused, as glTF asks of a reader
_READ = {_DRACO, _INSTANCING, "KHR_mesh_quantization"}
_NO_GEOMETRY = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "KHR_lights_", "EXT_lights_", "MSFT_texture_",
                "KHR_xmp", "KHR_animation_pointer")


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
        if meshes:
            obj = trimesh.util.concatenate(meshes)
        else:  # points only: every point set of the scene
            obj = trimesh.PointCloud(np.concatenate([np.asarray(g.vertices) for g in geoms]))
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
    each skinned mesh moves to a root node of its own without a transform,
    where trimesh would apply the node's."""
    data = path.read_bytes()
    header, rest = _gltf_json(data, suffix, path.name)
    for buffer in header.get("buffers", []):
        uri = buffer.get("uri")
        if uri and not uri.startswith("data:") and _beside(path, uri) is None:
            raise InputError(f"cannot read {path.name}: its buffer file {uri!r} is missing")
    scene, scenes = header.get("scene", 0), header.get("scenes", [])
    if scenes and not (isinstance(scene, int) and 0 <= scene < len(scenes)):
        raise InputError(f"cannot read {path.name}: its default scene {scene!r} is not one of its {len(scenes)} "
                         f"scenes")
    _check_extensions(header, path.name)
    draco = _needs_draco(header)
    if draco:
        try:
            import DracoPy  # noqa: F401
        except ImportError:
            raise InputError(f"{path.name} is Draco-compressed ({_DRACO}): reading it needs DracoPy "
                             "(pip install DracoPy)") from None
    moved = _unskin(header)
    rewritten = _as_trimesh_reads(header, lambda: _buffers(header, rest, path))
    moved = _flattened(header) or moved
    if not (moved or rewritten or data.startswith(_BOM)):  # else rewritten (trimesh refuses a BOM)
        return path, {"resolver": _gltf_resolver(path)}, draco
    text = json.dumps(header).encode()
    if suffix == ".glb":
        text += b" " * (-len(text) % 4)  # chunks are 4-byte aligned
        chunk = struct.pack("<I4s", len(text), b"JSON") + text
        data = struct.pack("<4sII", b"glTF", 2, 12 + len(chunk) + len(rest)) + chunk + rest
    else:
        data = text
    return io.BytesIO(data), {"file_type": suffix[1:], "resolver": _gltf_resolver(path)}, draco


def _check_extensions(header: dict, name: str) -> None:
    """An InputError for a glTF that requires an extension the reader does not honour and that
    may change its geometry, or whose buffers are meshopt-compressed (trimesh reads neither)."""
    required = header.get("extensionsRequired", [])
    views = [bv for bv in header.get("bufferViews", []) if isinstance(bv, dict)]
    if _MESHOPT in required or any(_MESHOPT in bv.get("extensions", {}) for bv in views):
        raise InputError(f"cannot read {name}: its buffers are meshopt-compressed ({_MESHOPT}), which the reader "
                         "cannot decode (gltfpack or gltf-transform can write it uncompressed)")
    for ext in required:
        if ext not in _READ and not str(ext).startswith(_NO_GEOMETRY):
            raise InputError(f"cannot read {name}: it requires the glTF extension {ext}, which the reader "
                             "does not support")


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
            found = _beside(path, name)  # also '../shared.bin', which trimesh's own check refuses
            return super().get(name) if found is None else found.read_bytes()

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
    for prim in _primitives(header):
        if _DRACO in prim.get("extensions", {}) and "bufferView" not in _accessor(header, _position(prim)):
            return True
    return False


def _primitives(header: dict):
    """Every primitive of every mesh of a glTF's JSON."""
    for mesh in header.get("meshes", []):
        yield from mesh.get("primitives", [])


def _position(prim: dict):
    """A primitive's POSITION accessor index (None where it has none)."""
    return prim.get("attributes", {}).get("POSITION")


def _accessor(header: dict, index) -> dict:
    """Accessor `index` of a glTF's JSON, or ``{}`` where there is none such."""
    accessors = header.get("accessors", [])
    return accessors[index] if isinstance(index, int) and 0 <= index < len(accessors) else {}


#: glTF's accessor component types and element widths
_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_FAN, _STRIP = 6, 5


class _Appended:
    """New accessors for a glTF's JSON, their arrays in one new buffer of a ``data:`` URI (made by
    :meth:`close`); `buffers` gives the file's buffers' bytes, read once when first needed."""

    def __init__(self, header: dict, buffers):
        self.header, self._buffers, self._data, self.blob = header, buffers, None, bytearray()
        self.buffer, self._made = None, {}

    @property
    def data(self) -> list:
        if self._data is None:
            self._data = self._buffers()
        return self._data

    def plain(self, array: np.ndarray, like: dict) -> int:
        """A new accessor over a new view of `array`, its other fields `like`'s; its index."""
        h = self.header
        if self.buffer is None:
            h.setdefault("buffers", []).append({})
            self.buffer = len(h["buffers"]) - 1
        views = h.setdefault("bufferViews", [])
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        views.append({"buffer": self.buffer, "byteOffset": len(self.blob), "byteLength": array.nbytes})
        self.blob.extend(array.tobytes())
        accessor = {k: v for k, v in like.items() if k not in ("sparse", "byteOffset", "bufferView", "normalized")}
        h["accessors"].append({**accessor, "bufferView": len(views) - 1, "count": len(array)})
        self._made[len(h["accessors"]) - 1] = array
        return len(h["accessors"]) - 1

    def array(self, index: int) -> np.ndarray:
        """Accessor `index`'s values, those of an accessor made here as they were given."""
        return self._made[index] if index in self._made else _accessor_array(self.header, self.data, index)

    def floats(self, index: int) -> np.ndarray:
        """Accessor `index` as float32 values (normalized integers mapped to [-1, 1] or [0, 1])."""
        a = self.header["accessors"][index]
        x = self.array(index)
        if a.get("normalized") and x.dtype.kind in "iu":
            top = float(np.iinfo(x.dtype).max)
            return np.maximum(x / top, -1.0).astype(np.float32)
        return x.astype(np.float32)

    def positions(self, values: np.ndarray, like: dict) -> int:
        """A new float VEC3 position accessor of `values`, with its min and max."""
        v = np.ascontiguousarray(values, np.float32)
        meta = {k: like[k] for k in ("name",) if k in like}
        return self.plain(v, {**meta, "componentType": 5126, "type": "VEC3", "min": v.min(axis=0).tolist(),
                              "max": v.max(axis=0).tolist()})

    def close(self) -> bool:
        if self.buffer is None:
            return False
        self.header["buffers"][self.buffer] = {
            "byteLength": len(self.blob), "uri": "data:application/octet-stream;base64," + base64.b64encode(
                self.blob).decode()}
        return True


def _as_trimesh_reads(header: dict, buffers) -> bool:
    """Rewrite in place what of a glTF's meshes trimesh would misread without a word, so that it
    reads it right, the new arrays in a buffer of a ``data:`` URI: positions or indices in sparse
    accessors (it ignores the substitutions) and normalized (quantized) positions (it reads the
    raw integers) become plain floats, triangle fans (mode 6: dropped) triangles, morph targets
    are applied at the default weights (it shows the base shape), primitives that share their
    positions become one (it copies the vertices per primitive: labels per copy, not per vertex
    of the file), and EXT_mesh_gpu_instancing's instances become nodes (it draws one). `buffers`
    gives the file's buffers' bytes (called only if needed). Whether anything changed."""
    new = _Appended(header, buffers)
    changed = _instanced(header, new)
    _dense(header, new)
    _morphed(header, new)
    _merged_primitives(header, new)
    return new.close() or changed


def _dense(header: dict, new: _Appended) -> None:
    """Sparse or normalized positions, sparse indices and fans, as plain accessors."""
    dense: dict = {}
    for prim in _primitives(header):
        if _DRACO in prim.get("extensions", {}):
            continue  # decoded by trimesh with DracoPy
        pos, idx = _position(prim), prim.get("indices")
        a = _accessor(header, pos)
        if "sparse" in a or (a.get("normalized") and a.get("componentType") != 5126):
            if pos not in dense:
                dense[pos] = new.positions(new.floats(pos), a)
            prim["attributes"]["POSITION"] = dense[pos]
        if "sparse" in _accessor(header, idx):
            if idx not in dense:
                dense[idx] = new.plain(_accessor_array(header, new.data, idx), header["accessors"][idx])
            prim["indices"] = dense[idx]
        if prim.get("mode") in (_FAN, _STRIP):
            if "indices" in prim:
                run = new.array(prim["indices"]).ravel().astype(np.uint32)  # sparse ones made plain above
            else:
                run = np.arange(_accessor(header, _position(prim)).get("count", 0), dtype=np.uint32)
            k = max(len(run) - 2, 0)
            if prim["mode"] == _FAN:
                tri = np.column_stack([np.full(k, run[:1]), run[1:-1], run[2:]])
            else:  # a strip's every other triangle runs the other way round
                odd = np.arange(k) % 2 == 1
                tri = np.column_stack([np.where(odd, run[1:k + 1], run[:k]), np.where(odd, run[:k], run[1:k + 1]),
                                       run[2:k + 2]])
            prim["indices"] = new.plain(tri.ravel(), {"componentType": 5125, "type": "SCALAR"})
            prim["mode"] = 4


def _morphed(header: dict, new: _Appended) -> None:
    """Each mesh's morph targets applied to its positions at its default weights (a node's own
    weights give that node a copy of the mesh morphed by them)."""
    meshes = header.get("meshes", [])
    for node in header.get("nodes", []):
        m = node.get("mesh")
        if "weights" in node and isinstance(m, int) and 0 <= m < len(meshes) \
                and list(node["weights"]) != list(meshes[m].get("weights", [])):
            meshes.append({**json.loads(json.dumps(meshes[m])), "weights": list(node["weights"])})
            node["mesh"] = len(meshes) - 1
    for mesh in meshes:
        w = np.asarray(mesh.get("weights", []), np.float64)
        if not w.size or not w.any():
            continue
        done: dict = {}  # primitives that share their positions and targets share the morphed ones
        for prim in mesh.get("primitives", []):
            targets, pos = prim.get("targets", []), _position(prim)
            if not targets or pos is None:
                continue
            key = (pos, tuple(t.get("POSITION") for t in targets))
            if key not in done:
                p = new.floats(pos).astype(np.float64)
                for weight, target in zip(w, targets, strict=False):
                    if weight and target.get("POSITION") is not None:
                        p += weight * new.floats(target["POSITION"])
                done[key] = new.positions(p, header["accessors"][pos])
            prim["attributes"]["POSITION"] = done[key]
            prim.pop("targets")
        mesh.pop("weights")


def _merged_primitives(header: dict, new: _Appended) -> None:
    """A mesh's triangle primitives that share one position accessor (a mesh split by material)
    made one primitive, so that its vertices are read once."""
    for mesh in header.get("meshes", []):
        prims = mesh.get("primitives", [])
        groups: dict = {}
        for k, prim in enumerate(prims):
            if prim.get("mode", 4) == 4 and _position(prim) is not None and _DRACO not in prim.get("extensions", {}):
                groups.setdefault(_position(prim), []).append(k)
        drop = set()
        for pos, ks in groups.items():
            if len(ks) < 2:
                continue
            n = _accessor(header, pos).get("count", 0)
            tri = [(new.array(prims[k]["indices"]).ravel() if "indices" in prims[k]
                    else np.arange(n)).astype(np.uint32) for k in ks]
            prims[ks[0]]["indices"] = new.plain(np.concatenate(tri), {"componentType": 5125, "type": "SCALAR"})
            drop.update(ks[1:])
        if drop:
            mesh["primitives"] = [p for k, p in enumerate(prims) if k not in drop]


def _instanced(header: dict, new: _Appended) -> bool:
    """EXT_mesh_gpu_instancing: each instance of a node's mesh as a child node of its own, with
    the instance's translation, rotation and scale (in the node's frame, as the extension says)."""
    nodes = header.get("nodes", [])
    changed = False
    for node in list(nodes):
        ext = node.get("extensions", {}).get(_INSTANCING)
        if not isinstance(ext, dict) or "mesh" not in node:
            continue
        attrs = ext.get("attributes", {})
        trs = {k: new.floats(attrs[k]).astype(np.float64) for k in ("TRANSLATION", "ROTATION", "SCALE") if k in attrs}
        count = min((len(v) for v in trs.values()), default=0)
        mesh = node.pop("mesh")
        node["extensions"].pop(_INSTANCING)
        for i in range(count):  # one node per instance: the JSON's own unit, not a hot path
            child = {"mesh": mesh}
            for key, field in (("TRANSLATION", "translation"), ("ROTATION", "rotation"), ("SCALE", "scale")):
                if key in trs:
                    child[field] = trs[key][i].tolist()
            nodes.append(child)
            node.setdefault("children", []).append(len(nodes) - 1)
        changed = True
    return changed


def _buffers(header: dict, rest: bytes, path: Path) -> list:
    """The bytes of each of a glTF's buffers: a .glb's BIN chunk (the buffer without a URI), ``data:``
    URIs decoded, the files beside it."""
    out = []
    for buffer in header.get("buffers", []):
        uri = buffer.get("uri")
        if uri is None:
            size = struct.unpack_from("<I", rest, 0)[0] if len(rest) >= 8 else 0
            out.append(rest[8:8 + size])
        elif uri.startswith("data:"):
            out.append(base64.b64decode(uri[uri.index(",") + 1:]))
        else:
            out.append(_beside(path, uri).read_bytes())
    return out


def _accessor_array(header: dict, buffers: list, index: int) -> np.ndarray:
    """Accessor `index`'s elements ``(count, width)`` as stored (its sparse substitutions made)."""
    a = header["accessors"][index]
    dtype, width = np.dtype(_COMPONENTS[a["componentType"]]), _WIDTHS[a["type"]]
    out = np.zeros((a["count"], width), dtype)
    if "bufferView" in a:
        out[:] = _view_rows(header, buffers, a["bufferView"], a.get("byteOffset", 0), a["count"], dtype, width)
    if "sparse" in a:
        s = a["sparse"]
        which = _view_rows(header, buffers, s["indices"]["bufferView"], s["indices"].get("byteOffset", 0),
                           s["count"], np.dtype(_COMPONENTS[s["indices"]["componentType"]]), 1).ravel()
        out[which] = _view_rows(header, buffers, s["values"]["bufferView"], s["values"].get("byteOffset", 0),
                                s["count"], dtype, width)
    return out


def _view_rows(header: dict, buffers: list, view: int, offset: int, count: int, dtype, width: int) -> np.ndarray:
    """`count` elements of `width` `dtype` values from bufferView `view`, `offset` bytes in."""
    bv = header["bufferViews"][view]
    row = width * dtype.itemsize
    stride = bv.get("byteStride") or row
    data = buffers[bv["buffer"]]
    start = bv.get("byteOffset", 0) + offset
    if count and (start + (count - 1) * stride + row > min(len(data), bv.get("byteOffset", 0) + bv["byteLength"])):
        raise ValueError(f"an accessor of bufferView {view} runs past its end")
    raw = np.frombuffer(data, np.uint8, count=(count - 1) * stride + row if count else 0, offset=start)
    return np.lib.stride_tricks.as_strided(raw, (count, row), (stride, 1)).copy().view(dtype).reshape(count, width)


#: node chains deeper than this are flattened before trimesh reads them (its scene graph takes
#: seconds at 400 levels and minutes at 2000)
_DEEP = 32


def _node_matrix(node: dict) -> np.ndarray:
    """A glTF node's local transform (4, 4): its matrix, or T R S of its translation, rotation
    (quaternion x, y, z, w, normalized as trimesh reads the shallower trees; a zero one turns
    nothing) and scale."""
    from scipy.spatial.transform import Rotation

    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T  # stored column by column
    q = np.asarray(node.get("rotation", [0.0, 0.0, 0.0, 1.0]), np.float64)
    m = np.eye(4)
    if np.linalg.norm(q) > 0:
        m[:3, :3] = Rotation.from_quat(q).as_matrix()
    m[:3, :3] *= np.asarray(node.get("scale", [1.0, 1.0, 1.0]), np.float64)
    m[:3, 3] = node.get("translation", [0.0, 0.0, 0.0])
    return m


def _scene_nodes(header: dict) -> list:
    """The default scene's nodes, each once, as ``(index, world matrix (4, 4), depth)`` (roots at
    depth 1); empty for a file without scenes. The JSON's own units, not geometry: a loop."""
    nodes, scenes = header.get("nodes", []), header.get("scenes", [])
    if not scenes:
        return []
    todo = [(i, np.eye(4), 1) for i in scenes[header.get("scene", 0)].get("nodes", [])
            if isinstance(i, int) and 0 <= i < len(nodes)]
    out, seen = [], set()
    while todo:
        i, parent, depth = todo.pop()
        if i in seen:
            continue
        seen.add(i)
        world = parent @ _node_matrix(nodes[i])
        out.append((i, world, depth))
        todo += [(c, world, depth + 1) for c in nodes[i].get("children", []) if isinstance(c, int)
                 and 0 <= c < len(nodes)]
    return out


def _flattened(header: dict) -> bool:
    """When the default scene's node tree is deeper than `_DEEP`, every node with a mesh becomes a
    root node of its own with its world matrix (what the tree gives it); whether it was."""
    walked, nodes = _scene_nodes(header), header.get("nodes", [])
    if max((depth for _, _, depth in walked), default=0) <= _DEEP:
        return False
    roots = []
    for i, world, _ in sorted((w for w in walked if "mesh" in nodes[w[0]]), key=lambda w: w[0]):
        nodes.append({"name": nodes[i].get("name", str(i)), "mesh": nodes[i]["mesh"],
                      "matrix": world.T.ravel().tolist()})
        roots.append(len(nodes) - 1)
    header["scenes"][header.get("scene", 0)]["nodes"] = roots
    return True


def _unskin(header: dict) -> bool:
    """Move each skinned mesh of the default scene to a new root node without a
    transform (see :func:`_gltf_source`); whether any moved."""
    nodes = header.get("nodes", [])
    if not any("skin" in n and "mesh" in n for n in nodes) or not header.get("scenes"):
        return False
    roots = header["scenes"][header.get("scene", 0)].setdefault("nodes", [])
    seen = {i for i, _, _ in _scene_nodes(header)}
    moved = [i for i in sorted(seen) if "skin" in nodes[i] and "mesh" in nodes[i]]
    for i in moved:
        node = nodes[i]
        nodes.append({"name": node.get("name", str(i)), "mesh": node.pop("mesh")})
        node.pop("skin")
        roots.append(len(nodes) - 1)
    return bool(moved)
