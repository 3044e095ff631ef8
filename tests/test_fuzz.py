"""A fuzzed corpus of bad and odd inputs (issue 19). Each case writes its input into tmp_path, runs the command
line in-process and must end with exit 0 and a complete result folder (summary.json and every file it lists, no
other file), or exit 2 and exactly one line on stderr (Python warnings counted); never a traceback (main would
raise it here), never exit 1, never a folder of old and new files. Seeded: the same cases every run; ``--slow``
runs ten times as many random ones."""

import json
import os
import struct
import warnings
import zlib

import numpy as np
import pytest
import trimesh
from threadpoolctl import threadpool_limits

from modalparts.cli import main

from shapes import capsule_chain

FAST = ["--modes", "10", "--max-points", "150"]
# test -> seeds in CI (--slow: ten times as many); the cases that fail while loading are cheap, so more of them
SEEDS = {"test_truncated": 45, "test_nonfinite": 30, "test_scale": 16, "test_tiny": 6,
         "test_duplicate_and_flipped_faces": 10, "test_non_manifold": 10, "test_single_triangle": 6, "test_dust": 10,
         "test_many_faces_few_vertices": 3, "test_random_bytes_after_a_header": 90, "test_gltf_fields": 60,
         "test_empty_file": 10, "test_folder_of_odd_inputs": 6, "test_unwritable_output": 4, "test_earlier_result": 8,
         "test_files_that_no_result_wrote_are_kept": 3, "test_separate_objects": 8, "test_fans_of_slivers": 3,
         "test_one_far_point": 8, "test_line_scan": 4, "test_las_damaged": 20}
SLOW = 10


def pytest_generate_tests(metafunc):
    if "seed" in metafunc.fixturenames:
        n = SEEDS[metafunc.function.__name__] * (SLOW if metafunc.config.getoption("--slow") else 1)
        metafunc.parametrize("seed", range(n))


def _rng(name, seed):
    return np.random.default_rng([zlib.crc32(name.encode()), seed])


# --- inputs ----------------------------------------------------------------------------------------------------


def _base(rng):
    """A small closed mesh ``(points, faces)`` of 100 to 300 vertices: a bent tube, a bumpy ball or a torus."""
    kind = rng.integers(3)
    if kind == 0:
        p, f, _ = capsule_chain(int(rng.integers(1, 4)), n_around=8, per_length=8)
    elif kind == 1:
        m = trimesh.creation.icosphere(subdivisions=2)
        p, f = m.vertices * (1 + 0.3 * rng.random((len(m.vertices), 1))), m.faces
    else:
        m = trimesh.creation.torus(1.0, 0.3, major_sections=16, minor_sections=8)
        p, f = m.vertices, m.faces
    return np.asarray(p, np.float64), np.asarray(f, np.int64)


MESH = ["obj", "off", "ply", "binary.ply", "stl", "glb"]
CLOUD = ["xyz", "npy", "ply"]


def _write(path, p, f=None):
    """`p` and the triangles `f` (None: a point cloud) into `path` by its suffix, float64 where the format
    has it (``*.binary.ply``: binary little-endian, ``*.be.ply``: big-endian)."""
    ext, p = path.suffix, np.asarray(p, np.float64)
    with open(path, "wb") as fh:
        if ext in (".obj", ".off", ".xyz"):
            if ext == ".off":
                fh.write(f"OFF\n{len(p)} {0 if f is None else len(f)} 0\n".encode())
            np.savetxt(fh, p, fmt=("v " if ext == ".obj" else "") + "%.17g %.17g %.17g")
            if f is not None:
                np.savetxt(fh, f + (ext == ".obj"), fmt=("f" if ext == ".obj" else "3") + " %d %d %d")
        elif ext == ".ply":
            order = {".binary": "<", ".be": ">"}.get(path.with_suffix("").suffix)
            fmt = {"<": "binary_little_endian", ">": "binary_big_endian", None: "ascii"}[order]
            head = f"ply\nformat {fmt} 1.0\nelement vertex {len(p)}\nproperty double x\nproperty double y\n"
            head += "property double z\n"
            if f is not None:
                head += f"element face {len(f)}\nproperty list uchar int vertex_indices\n"
            fh.write((head + "end_header\n").encode())
            if order is None:
                np.savetxt(fh, p, fmt="%.17g")
                if f is not None:
                    np.savetxt(fh, f, fmt="3 %d %d %d")
            else:
                fh.write(p.astype(order + "f8").tobytes())
                if f is not None:
                    rows = np.zeros(len(f), [("n", "u1"), ("v", order + "i4", 3)])
                    rows["n"], rows["v"] = 3, f
                    fh.write(rows.tobytes())
        elif ext == ".npy":
            np.save(fh, p)
        else:  # stl, glb, gltf: trimesh writes them (float32), warning of NaN in its normals
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fh.write(trimesh.Trimesh(p, f, process=False).export(file_type=ext[1:]))


def _mesh_file(tmp_path, rng, p, f, formats=MESH, stem="in"):
    path = tmp_path / f"{stem}.{rng.choice(formats)}"
    _write(path, p, f)
    return path


# --- running and checking --------------------------------------------------------------------------------------


def _run(argv, capfd):
    """main(argv) -> (exit code, stderr lines); Python warnings count as stderr (the command line prints them).
    One BLAS thread: on inputs this small two threads only wait for each other (a 429-unknown dense eigensolve
    0.02 s on one, 0.07 to 3 s on two cores shared with other work)."""
    with warnings.catch_warnings(record=True) as caught, threadpool_limits(limits=1, user_api="blas"):
        warnings.simplefilter("always")
        code = main(argv)
    err = capfd.readouterr().err.strip().splitlines()
    return code, err + [f"{w.category.__name__}: {w.message}" for w in caught]


def _complete(out):
    """Assert that `out` holds a complete result: summary.json, every file it lists, nothing else."""
    summary = json.loads((out / "summary.json").read_text())
    files = summary["files"]
    assert sorted(p.name for p in out.iterdir()) == sorted(files), (files, list(out.iterdir()))
    assert all((out / n).stat().st_size > 0 for n in files)
    assert len(np.loadtxt(out / "labels.txt", dtype=np.int64, ndmin=1)) == summary["n_points"]
    return summary


def _check(path, out, capfd, *more, expect=(0, 2), options=FAST, preview=False, earlier=False):
    """Decompose `path` into `out`: exit 0 and a complete folder, or exit 2, one line and no result (or, with
    `earlier`, the earlier one)."""
    argv = ["-q", "decompose", str(path), "-o", str(out), *options, *more]
    code, err = _run(argv + ([] if preview else ["--no-preview"]), capfd)
    assert code in expect, (code, err)
    if code == 0:
        _complete(out)
    else:
        assert len(err) == 1 and err[0].startswith("modalparts: error: "), err
        assert earlier or not (out / "summary.json").exists()
        assert not out.is_dir() or not [p for p in out.iterdir() if p.name.startswith(".modalparts-")]
    return code, err


# --- the corpus ------------------------------------------------------------------------------------------------


def test_truncated(tmp_path, capfd, seed):
    """A binary PLY, STL or GLB cut anywhere."""
    rng = _rng("truncated", seed)
    path = _mesh_file(tmp_path, rng, *_base(rng), formats=["binary.ply", "be.ply", "stl", "glb"])
    data = path.read_bytes()
    path.write_bytes(data[: int(rng.integers(0, len(data)))])
    _check(path, tmp_path / "out", capfd)


def test_las_damaged(tmp_path, capfd, seed):
    """A LAS or LAZ scan cut anywhere, or with random bytes over a stretch of it (its header's counts among
    them: a count of 4e9 records had laspy read for ever, one of 1e8 points allocate 21 GB)."""
    laspy = pytest.importorskip("laspy")
    rng = _rng("las", seed)
    p, _ = _base(rng)
    version = "1.4" if seed % 3 == 0 else "1.2"
    header = laspy.LasHeader(point_format=int(rng.choice([0, 3, 6] if version == "1.4" else [0, 3])), version=version)
    header.offsets, header.scales = p.min(axis=0), [1e-5] * 3
    las = laspy.LasData(header)
    las.x, las.y, las.z = p.T
    suffix = ".laz" if seed % 2 == 1 and laspy.LazBackend.detect_available() else ".las"
    path = tmp_path / f"in{suffix}"
    las.write(path)
    data = bytearray(path.read_bytes())
    if rng.random() < 0.5:
        data = data[: int(rng.integers(0, len(data)))]
    else:
        start = int(rng.integers(0, min(len(data), 400)))
        stop = min(len(data), start + int(rng.integers(1, 40)))
        data[start:stop] = rng.integers(0, 256, stop - start, dtype=np.uint8).tobytes()
    path.write_bytes(bytes(data))
    _check(path, tmp_path / "out", capfd)


def test_nonfinite(tmp_path, capfd, seed):
    """NaN and infinite coordinates, in a mesh or a cloud of any format: one line naming them."""
    rng = _rng("nonfinite", seed)
    p, f = _base(rng)
    bad = rng.choice(p.size, int(rng.integers(1, 5)), replace=False)
    p.flat[bad] = rng.choice([np.nan, np.inf, -np.inf], len(bad))
    cloud = rng.random() < 0.3
    path = _mesh_file(tmp_path, rng, p, None if cloud else f, formats=CLOUD if cloud else MESH)
    _, err = _check(path, tmp_path / "out", capfd, expect=(2,))
    assert "NaN or infinite" in err[0]


def test_scale(tmp_path, capfd, seed):
    """Coordinates of 1e-12 and 1e12 (far from the origin, too) decompose as at scale 1; of 1e-80, 1e80 and
    1e200, beyond what float64 squares hold, they are one line."""
    rng = _rng("scale", seed)
    p, f = _base(rng)
    power = rng.choice([-12, 12, -12, 12, -80, 80, 200])
    scale = 10.0 ** power
    shift = rng.choice([0.0, 1.0]) * scale * 10
    cloud = rng.random() < 0.3
    path = _mesh_file(tmp_path, rng, p * scale + shift, None if cloud else f,
                      formats=["xyz", "npy"] if cloud else ["obj", "off", "ply", "binary.ply"])
    _, err = _check(path, tmp_path / "out", capfd, expect=(0,) if abs(power) == 12 else (2,), preview=seed < 2)
    assert abs(power) == 12 or "scale" in err[0]


def test_tiny(tmp_path, capfd, seed):
    """A shape of 10 to 20 points with the default options (70 modes asked of fewer)."""
    rng = _rng("tiny", seed)
    if rng.random() < 0.5:
        m = trimesh.creation.icosahedron()
        p, f = m.vertices * rng.uniform(0.5, 1.5, 3), m.faces
    else:
        p, f = rng.normal(size=(int(rng.integers(10, 21)), 3)), None
    path = _mesh_file(tmp_path, rng, p, f, formats=MESH if f is not None else CLOUD)
    _check(path, tmp_path / "out", capfd, options=[])


def test_duplicate_and_flipped_faces(tmp_path, capfd, seed):
    """Faces given twice, some turned over, vertices repeated and faces on the copies."""
    rng = _rng("duplicates", seed)
    p, f = _base(rng)
    f = np.concatenate([f, f[rng.random(len(f)) < 0.3]])
    turn = rng.random(len(f)) < 0.3
    f[turn] = f[turn][:, ::-1]
    copy = rng.choice(len(p), len(p) // 4, replace=False)  # a copy of some vertices, some faces on it
    f = np.where(np.isin(f, copy) & (rng.random(f.shape) < 0.5), len(p) + np.searchsorted(np.sort(copy), f), f)
    p = np.concatenate([p, p[np.sort(copy)]])
    _check(_mesh_file(tmp_path, rng, p, f), tmp_path / "out", capfd, expect=(0,), preview=seed < 1)


def test_non_manifold(tmp_path, capfd, seed):
    """Fins on edges (three or more faces at an edge) and two meshes touching at one vertex."""
    rng = _rng("nonmanifold", seed)
    p, f = _base(rng)
    fin = f[rng.choice(len(f), int(rng.integers(1, 40)))]
    apex = p[fin].mean(axis=1) + rng.normal(0, 0.3, (len(fin), 3))
    f = np.concatenate([f, np.column_stack([fin[:, :2], len(p) + np.arange(len(fin))])])
    p = np.concatenate([p, apex])
    if rng.random() < 0.5:  # a second copy touching the first at one vertex
        q = p - p[0] + p[0] * 2.0
        f = np.concatenate([f, np.where(f == 0, 0, f + len(p))])
        p = np.concatenate([p, q])
    _check(_mesh_file(tmp_path, rng, p, f), tmp_path / "out", capfd, expect=(0,), preview=seed < 1)


def test_single_triangle(tmp_path, capfd, seed):
    rng = _rng("triangle", seed)
    path = _mesh_file(tmp_path, rng, rng.random((3, 3)), np.array([[0, 1, 2]]))
    _, err = _check(path, tmp_path / "out", capfd, expect=(2,))
    assert "too few" in err[0]


def test_dust(tmp_path, capfd, seed):
    """Dust: many tiny pieces (boxes of 8 vertices), alone or around a mesh."""
    rng = _rng("dust", seed)
    n = int(rng.integers(50, 400))
    box = trimesh.creation.box()  # 8 vertices, 12 faces
    p = (box.vertices[None] * rng.uniform(1e-4, 1e-2, (n, 1, 1)) + rng.uniform(-2, 2, (n, 1, 3))).reshape(-1, 3)
    f = (box.faces[None] + 8 * np.arange(n)[:, None, None]).reshape(-1, 3)
    if rng.random() < 0.5:
        q, g = _base(rng)
        p, f = np.concatenate([q, p]), np.concatenate([g, f + len(q)])
    _check(_mesh_file(tmp_path, rng, p, f), tmp_path / "out", capfd, preview=seed < 1)


def test_separate_objects(tmp_path, capfd, seed):
    """Two to eight separate objects in one mesh or cloud, with or without a count: each is decomposed as a
    piece (a cloud's pieces and a count given for several were one analysis, 6 zero modes per piece, and
    30 objects did not end)."""
    rng = _rng("objects", seed)
    shapes = [_base(rng) for _ in range(int(rng.integers(2, 9)))]
    p = np.vstack([q * rng.uniform(0.4, 1.0) + [4.0 * k, 0.0, 0.0] for k, (q, _) in enumerate(shapes)])
    start = np.cumsum([0] + [len(q) for q, _ in shapes])
    f = np.vstack([g + o for (_, g), o in zip(shapes, start, strict=False)])
    path = _mesh_file(tmp_path, rng, p, f) if rng.random() < 0.5 else _mesh_file(tmp_path, rng, p, None, CLOUD)
    more = ["--parts", str(int(rng.integers(1, 3 * len(shapes))))] if rng.random() < 0.5 else []
    _check(path, tmp_path / "out", capfd, *more, expect=(0,))


def test_fans_of_slivers(tmp_path, capfd, seed):
    """A CAD export's cylinder or cone: caps fanned about one vertex of degree 300 to 1000, slivers between
    (a cylinder of 8002 vertices took 80 s and 3.5 GB)."""
    rng = _rng("fans", seed)
    n = int(rng.integers(300, 1000))
    c = trimesh.creation
    m = c.cylinder(0.3, 4.0, sections=n) if seed % 2 == 0 else c.cone(1.0, 2.0, sections=n)
    _check(_mesh_file(tmp_path, rng, m.vertices, m.faces), tmp_path / "out", capfd, expect=(0,))


def test_one_far_point(tmp_path, capfd, seed):
    """A mesh with one vertex in no face, or a cloud with one point, 1e3 to 1e38 away (an exporter's sentinel,
    an origin beside a model at map coordinates): every face was "zero area", the cloud 2 distinct points."""
    rng = _rng("far", seed)
    p, f = _base(rng)
    far = rng.choice([-1.0, 1.0], 3) * 10.0 ** rng.uniform(3, 38)
    if rng.random() < 0.5:
        p = p + rng.choice([0.0, 1.0]) * np.array([5e5, 4.2e6, 100.0])
        far = far * 0 if rng.random() < 0.3 else far
    cloud = seed % 2 == 1
    path = _mesh_file(tmp_path, rng, np.vstack([p, far]), None if cloud else f, CLOUD if cloud else MESH)
    _check(path, tmp_path / "out", capfd, expect=(0,))


def test_line_scan(tmp_path, capfd, seed):
    """A bent tube scanned as rings, 2 to 20 times closer along each ring than across the rings (a line
    scanner's profiles, a slice stack): each ring was a piece and a part (30 rings, 30 parts)."""
    rng = _rng("lines", seed)
    n_around = int(rng.integers(40, 200))
    p, _, _ = capsule_chain(int(rng.integers(1, 3)), per_length=int(rng.integers(10, 17)), n_around=n_around,
                            joint_width=0.2, neck=0.5)
    n_rings = len(p) // n_around
    p = p @ np.linalg.qr(rng.normal(size=(3, 3)))[0]  # lines in any direction
    _check(_mesh_file(tmp_path, rng, p, None, CLOUD), tmp_path / "out", capfd, "--modes", "10", options=[],
           expect=(0,))
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    # not a part per ring: 10-36 parts of 17-49 rings before (rings 8 to a length of 4 radii: 9 and 13 parts of 19)
    assert summary["n_parts"] <= n_rings / 3, (summary["n_parts"], n_rings)


def test_many_faces_few_vertices(tmp_path, capfd, seed):
    """Ten (or 16, or 30) vertices under a crowd of faces, 300k (1M with --slow), most of them repeated."""
    rng = _rng("crowded", seed)
    n = 1_000_000 if seed >= SEEDS["test_many_faces_few_vertices"] else 300_000
    n_vertices = [10, 16, 30][seed % 3]
    f = rng.integers(0, n_vertices, (n, 3))
    path = _mesh_file(tmp_path, rng, rng.random((n_vertices, 3)), f, formats=["binary.ply", "ply", "obj", "off"])
    _check(path, tmp_path / "out", capfd)


HEADERS = {
    "ply": [b"ply\nformat ascii 1.0\nelement vertex 40\nproperty float x\nproperty float y\nproperty float z\n"
            b"element face 20\nproperty list uchar int vertex_indices\nend_header\n",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 40\nproperty float x\nproperty float y\n"
            b"property float z\nelement face 20\nproperty list uchar int vertex_indices\nend_header\n",
            b"ply\nformat binary_big_endian 1.0\nelement vertex 300\nproperty double x\nproperty double y\n"
            b"property double z\nend_header\n"],
    "off": [b"OFF\n40 20 0\n", b"OFF\n", b"COFF\n12 0 0\n"],
    "obj": [b"# exported\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", b"o x\n"],
    "glb": [b"glTF" + struct.pack("<II", 2, 4000), b"glTF" + struct.pack("<III4s", 2, 4000, 200, b"JSON") + b"{"],
    "stl": [b"solid x\n facet normal 0 0 1\n  outer loop\n", b"\0" * 80 + struct.pack("<I", 30)],
    "xyz": [b"0 0 0\n1 0 0\n"],
}


def test_random_bytes_after_a_header(tmp_path, capfd, seed):
    """A valid header (PLY, OFF, OBJ, GLB, STL, XYZ) and random bytes, or random text of digits and spaces."""
    rng = _rng("garbage", seed)
    ext = list(HEADERS)[seed % len(HEADERS)]
    head = HEADERS[ext][int(rng.integers(len(HEADERS[ext])))]
    n = int(rng.integers(0, 3000))
    if rng.random() < 0.5:
        body = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    else:
        body = bytes(rng.choice(list(b"0123456789 .-e\n\nnan"), n))
    path = tmp_path / f"junk.{ext}"
    path.write_bytes(head + body)
    _check(path, tmp_path / "out", capfd)


def _glb(header, rest):
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 4)
    chunk = struct.pack("<I4s", len(text), b"JSON") + text
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunk) + len(rest)) + chunk + rest


BIG = [0, 1, 7, 2**31, -1, 1e300, None, "x"]
EDITS = {  # a field of the glTF JSON and the values it may take
    ("accessors", "count"): BIG, ("accessors", "byteOffset"): BIG, ("accessors", "bufferView"): BIG,
    ("accessors", "componentType"): [5120, 5121, 5122, 5123, 5125, 5126, 1],
    ("accessors", "type"): ["SCALAR", "VEC2", "VEC4", "MAT4", "XYZ"],
    ("bufferViews", "byteLength"): BIG, ("bufferViews", "byteOffset"): BIG, ("bufferViews", "byteStride"): BIG,
    ("buffers", "byteLength"): BIG, ("scenes", "nodes"): [[], [0, 0], [5], None],
    ("nodes", "matrix"): [[float("nan")] * 16, [0.0] * 16, [1e300] * 16, [1.0] * 3],
    ("nodes", "scale"): [[0.0] * 3, [1e-300] * 3, [float("inf")] * 3], ("nodes", "children"): [[0], [1], [-1]],
    ("nodes", "mesh"): [1, -1, None], ("meshes", "primitives"): [[], None],
    ("primitives", "mode"): [0, 1, 2, 3, 5, 6, 9], ("primitives", "indices"): [1, 5, None],
    ("primitives", "attributes"): [{}, {"POSITION": 0}, {"POSITION": 9}],
}


def test_gltf_fields(tmp_path, capfd, seed):
    """A glb or glTF of a mesh, one to three fields of its JSON changed: counts, offsets, component types,
    indices, primitive modes, node transforms (NaN, zero, huge), a node its own child, missing nodes."""
    rng = _rng("gltf", seed)
    p, f = _base(rng)
    glb = trimesh.Trimesh(p, f, process=False).export(file_type="glb")
    n = struct.unpack_from("<I", glb, 12)[0]
    header, rest = json.loads(glb[20:20 + n]), glb[28 + n:]
    keys = list(EDITS)
    for k in rng.choice(len(keys), int(rng.integers(1, 4)), replace=False):
        (where, field), values = keys[k], EDITS[keys[k]]
        items = header["meshes"][0]["primitives"] if where == "primitives" else header[where]
        item = items[int(rng.integers(len(items)))] if items else {}
        item[field] = values[int(rng.integers(len(values)))]
    if rng.random() < 0.5:
        path = tmp_path / "odd.glb"
        path.write_bytes(_glb(header, struct.pack("<I4s", len(rest), b"BIN\0") + rest))
    else:
        (tmp_path / "odd.bin").write_bytes(rest)
        for b in header["buffers"]:
            b["uri"] = "odd.bin"
        path = tmp_path / "odd.gltf"
        path.write_text(json.dumps(header))
    _check(path, tmp_path / "out", capfd)


SUFFIXES = ["obj", "off", "ply", "stl", "gltf", "glb", "xyz", "pts", "txt", "npy"]


def test_empty_file(tmp_path, capfd, seed):
    path = tmp_path / f"empty.{SUFFIXES[seed % len(SUFFIXES)]}"
    path.write_bytes(b"")
    _check(path, tmp_path / "out", capfd, expect=(2,))


def test_unwritable_output(tmp_path, capfd, seed):
    """An output that is a file, lies under a file, or is a folder without write permission."""
    rng = _rng("unwritable", seed)
    path = _mesh_file(tmp_path, rng, *_base(rng), formats=["obj", "ply"])
    (tmp_path / "file").write_text("x")
    out = [tmp_path / "file", tmp_path / "file" / "out", tmp_path / "locked", tmp_path / "locked" / "out"][seed % 4]
    (tmp_path / "locked").mkdir()
    (tmp_path / "locked").chmod(0o500)
    try:
        # root writes anyway: then a complete result
        _check(path, out, capfd, "--no-rig", expect=(0, 2) if os.geteuid() == 0 and "locked" in str(out) else (2,))
    finally:
        (tmp_path / "locked").chmod(0o700)


def _inodes(out):
    return {p.name: p.stat().st_ino for p in out.iterdir()}


def test_earlier_result(tmp_path, capfd, seed):
    """An output folder holding an earlier result: a failing run leaves it as it was, a succeeding one
    replaces every file (a result without the rig or the preview leaves none of the earlier's)."""
    rng = _rng("earlier", seed)
    good = _mesh_file(tmp_path, rng, *_base(rng), formats=["obj", "ply"], stem="good")
    out = tmp_path / "out"
    _check(good, out, capfd, expect=(0,), preview=seed % 2 == 0)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = tmp_path / "bad.ply"
    bad.write_bytes(HEADERS["ply"][1] + rng.integers(0, 256, 100, dtype=np.uint8).tobytes())
    _check(bad, out, capfd, expect=(2,), earlier=True)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    _complete(out)
    old = _inodes(out)
    p, f = _base(rng)
    other = _mesh_file(tmp_path, rng, p, f, stem="other")
    _check(other, out, capfd, *(["--no-rig"] if seed % 3 else []), expect=(0,), preview=seed % 4 == 1)
    assert not set(old.items()) & set(_inodes(out).items())  # every file is new


def test_files_that_no_result_wrote_are_kept(tmp_path, capfd, seed):
    """A folder that holds the input itself, or the user's own files of a result's names (a rig.glb, a
    parts.ply) and no result of ours: exit 2, one line, every file as it was; other files stay beside a result."""
    rng = _rng("foreign", seed)
    p, _ = _base(rng)
    folder = tmp_path / "work"
    folder.mkdir()
    mine = folder / "weights.npy"  # a cloud whose name is one of a result's
    np.save(mine, p)
    case = seed % 3
    if case:
        (folder / ["rig.glb", "parts.ply"][case - 1]).write_bytes(b"the user's own")
    before = {q.name: q.read_bytes() for q in folder.iterdir()}
    _check(mine, folder, capfd, "--no-rig", expect=(2,))
    assert {q.name: q.read_bytes() for q in folder.iterdir()} == before
    (folder / "notes.txt").write_text("kept")
    other = _mesh_file(tmp_path, rng, *_base(rng), stem="other")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("kept")
    code, err = _run(["-q", "decompose", str(other), "-o", str(tmp_path / "out"), *FAST, "--no-preview"], capfd)
    assert code == 0, err
    assert (tmp_path / "out" / "notes.txt").read_text() == "kept" and (tmp_path / "out" / "summary.json").exists()


def test_folder_of_odd_inputs(tmp_path, capfd, seed):
    """A folder of good, bad and odd files: a complete result for each that succeeds, one line for each that
    fails, exit 2 if any did."""
    rng = _rng("folder", seed)
    folder = tmp_path / "in"
    folder.mkdir()
    p, f = _base(rng)
    q = p.copy()
    q[0, 0] = np.nan
    _write(folder / "good.obj", p, f)
    _write(folder / "good.ply", p * 1e-12, f)  # the same stem: a second folder
    _write(folder / "nan.off", q, f)
    (folder / "empty.stl").write_bytes(b"")
    (folder / "notes.md").write_text("not an input")
    (folder / "sub.obj").mkdir()  # a folder: not an input
    every = ["empty.stl", "good.obj", "good.ply", "nan.off"]
    files = sorted(str(n) for n in rng.choice(every, int(rng.integers(1, 5)), replace=False))
    for name in set(every) - set(files):
        (folder / name).unlink()
    code, err = _run(["-q", "decompose", str(folder), "-o", str(tmp_path / "out"), *FAST, "--no-preview"], capfd)
    failed = [n for n in files if not n.startswith("good")]
    assert code == (2 if failed else 0), err
    assert len(err) == len(failed) and all(line.startswith("modalparts: error: ") for line in err), err
    out = tmp_path / "out"
    results = sorted(p.name for p in out.iterdir()) if out.exists() else []
    names = {"good.obj": "good", "good.ply": "good-2" if "good.obj" in files else "good"}
    assert results == sorted(names[n] for n in files if n in names), results
    for name in results:
        _complete(tmp_path / "out" / name)


def test_a_folder_without_inputs(tmp_path, capfd):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "sub.obj").mkdir()
    code, err = _run(["-q", "decompose", str(tmp_path / "in"), "-o", str(tmp_path / "out")], capfd)
    assert code == 2 and len(err) == 1 and "no mesh or point cloud files in" in err[0], err
