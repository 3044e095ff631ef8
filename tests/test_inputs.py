"""Input files users really have (issue 19): skinned glTF scenes, Draco glbs,
PLY triangle strips, quad and polygon meshes, a glTF without its buffer. Each
test writes its files itself."""

import json
import logging
import os
import struct
import sys

import numpy as np
import pygltflib
import pytest
import trimesh

from modalparts import InputError, Shape, load
from modalparts.cli import main
from modalparts.export.seg import polygon_labels

from shapes import limb_star

# --- glTF helpers --------------------------------------------------------------------------------------------


def _gltf(arrays):
    """A pygltflib GLTF2 with one buffer holding `arrays` (name -> (array, target)), an accessor each."""
    g = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0"), buffers=[pygltflib.Buffer()])
    blob, index = b"", {}
    types = {1: "SCALAR", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
    codes = {np.dtype(np.float32): pygltflib.FLOAT, np.dtype(np.uint32): pygltflib.UNSIGNED_INT,
             np.dtype(np.uint16): pygltflib.UNSIGNED_SHORT, np.dtype(np.int16): pygltflib.SHORT,
             np.dtype(np.uint8): pygltflib.UNSIGNED_BYTE}
    for name, (a, target) in arrays.items():
        a = np.ascontiguousarray(a)
        width = 1 if a.ndim == 1 else a.shape[1]
        g.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=a.nbytes, target=target))
        acc = pygltflib.Accessor(bufferView=len(g.bufferViews) - 1, componentType=codes[a.dtype], count=len(a),
                                 type=types[width])
        if name.startswith("pos"):
            acc.min, acc.max = a.min(axis=0).tolist(), a.max(axis=0).tolist()
        g.accessors.append(acc)
        index[name] = len(g.accessors) - 1
        blob += a.tobytes() + b"\0" * (-a.nbytes % 4)
    g.buffers[0].byteLength = len(blob)
    return g, blob, index


def _mesh(index, pos, tri, **more):
    attrs = pygltflib.Attributes(POSITION=index[pos], **{k: index[v] for k, v in more.items()})
    return pygltflib.Mesh(primitives=[pygltflib.Primitive(attributes=attrs, indices=index[tri])])


def _skinned_scene():
    """An unskinned box under a node moved by +10 in x, and a skinned sphere whose node sits under an armature
    node of scale 0.0254 (as Blender writes an inch-scaled armature), with its joint under the armature too."""
    box = trimesh.creation.box()
    ball = trimesh.creation.icosphere(subdivisions=2)
    n = len(ball.vertices)
    V, T = pygltflib.ARRAY_BUFFER, pygltflib.ELEMENT_ARRAY_BUFFER
    g, blob, ix = _gltf({
        "pos_box": (box.vertices.astype(np.float32), V), "tri_box": (box.faces.astype(np.uint32).ravel(), T),
        "pos_ball": (ball.vertices.astype(np.float32), V), "tri_ball": (ball.faces.astype(np.uint32).ravel(), T),
        "joints": (np.zeros((n, 4), np.uint16), V), "weights": (np.tile(np.float32([1, 0, 0, 0]), (n, 1)), V),
        # the inverse bind matrix of the one joint: the inverse of its world transform, the armature's scale
        "ibm": (np.diag([1 / 0.0254] * 3 + [1.0]).astype(np.float32).reshape(1, 16), None),
    })
    g.meshes = [_mesh(ix, "pos_box", "tri_box"), _mesh(ix, "pos_ball", "tri_ball", JOINTS_0="joints",
                                                       WEIGHTS_0="weights")]
    g.nodes = [
        pygltflib.Node(name="plain", mesh=0, translation=[10.0, 0.0, 0.0]),
        pygltflib.Node(name="armature", scale=[0.0254] * 3, children=[2, 3]),
        pygltflib.Node(name="body", mesh=1, skin=0),
        pygltflib.Node(name="bone"),
    ]
    g.skins = [pygltflib.Skin(joints=[3], inverseBindMatrices=ix["ibm"])]
    g.scenes, g.scene = [pygltflib.Scene(nodes=[0, 1])], 0
    return g, blob, box, ball


@pytest.mark.parametrize("ext", ["glb", "gltf"])
def test_a_skinned_mesh_is_not_moved_by_its_nodes(tmp_path, ext):
    g, blob, box, ball = _skinned_scene()
    path = tmp_path / f"scene.{ext}"
    if ext == "glb":
        g.set_binary_blob(blob)
        g.save_binary(str(path))
    else:
        (tmp_path / "scene data.bin").write_bytes(blob)
        g.buffers[0].uri = "scene%20data.bin"  # a URI: the space escaped
        g.save_json(str(path))
    s = load(path)
    assert len(s.points) == len(box.vertices) + len(ball.vertices)
    far = s.points[:, 0] > 5.0
    # the box keeps its node's translation; the skinned sphere is where its vertices are, radius 1, not 0.0254
    np.testing.assert_allclose(np.sort(s.points[far], axis=0), np.sort(box.vertices + [10.0, 0.0, 0.0], axis=0),
                               atol=1e-6)
    np.testing.assert_allclose(np.sort(s.points[~far], axis=0), np.sort(ball.vertices, axis=0), atol=1e-6)
    assert len(s.faces) == len(box.faces) + len(ball.faces)


# --- Draco -----------------------------------------------------------------------------------------------------


def _draco_glb(path):
    """A glb whose one primitive is Draco-compressed (the JSON as an encoder writes it; the compressed bytes are
    not real Draco, which the check before decoding never reads)."""
    g = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0"), buffers=[pygltflib.Buffer(byteLength=16)],
                        bufferViews=[pygltflib.BufferView(buffer=0, byteOffset=0, byteLength=16)])
    g.accessors = [pygltflib.Accessor(componentType=pygltflib.FLOAT, count=42, type="VEC3", min=[-1] * 3,
                                      max=[1] * 3),
                   pygltflib.Accessor(componentType=pygltflib.UNSIGNED_SHORT, count=240, type="SCALAR")]
    draco = {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}
    g.meshes = [pygltflib.Mesh(primitives=[pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=0),
                                                               indices=1, extensions=draco)] * 30)]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0)], [pygltflib.Scene(nodes=[0])], 0
    g.extensionsUsed = g.extensionsRequired = ["KHR_draco_mesh_compression"]
    g.set_binary_blob(b"\0" * 16)
    g.save_binary(str(path))


def test_draco_without_dracopy_is_one_line(tmp_path, monkeypatch, capsys):
    path = tmp_path / "squeezed.glb"
    _draco_glb(path)
    monkeypatch.setitem(sys.modules, "DracoPy", None)  # `import DracoPy` raises ImportError
    with pytest.raises(InputError) as err:
        load(path)
    message = str(err.value)
    assert "Draco" in message and "pip install DracoPy" in message and "\n" not in message
    assert main(["-q", "decompose", str(path), "-o", str(tmp_path / "out")]) == 2
    out = capsys.readouterr().err
    assert "failed to process extension" not in out and "Traceback" not in out
    assert len(out.strip().splitlines()) == 1 and "pip install DracoPy" in out


def test_draco_glb_is_decoded(tmp_path):
    pytest.importorskip("DracoPy")
    ball = trimesh.creation.icosphere(subdivisions=3)
    path = tmp_path / "ball.glb"
    ball.export(path, extension_draco=True)
    assert "KHR_draco_mesh_compression" in json.dumps(pygltflib.GLTF2.load(str(path)).extensionsRequired)
    s = load(path)
    assert len(s.points) == len(ball.vertices) and len(s.faces) == len(ball.faces)
    # Draco quantizes the positions (14 bits over the box here)
    np.testing.assert_allclose(np.sort(s.points, axis=0), np.sort(ball.vertices, axis=0), atol=2e-3)


# --- LiDAR: LAS and LAZ ---------------------------------------------------------------------------------------


def _las(path, points):
    laspy = pytest.importorskip("laspy")
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.offsets, header.scales = points.min(axis=0), [1e-4] * 3
    las = laspy.LasData(header)
    las.x, las.y, las.z = points.T
    las.write(path)
    return path


def test_las_and_laz_scans_are_read(tmp_path):
    # a scan at map coordinates (metres, UTM), stored as scaled integers; LAZ compressed with lazrs
    p, _ = limb_star(4)
    p = 10 * p + [500000.0, 4200000.0, 100.0]
    for suffix in (".las", ".laz"):
        if suffix == ".laz":
            pytest.importorskip("lazrs")
        s = load(_las(tmp_path / f"scan{suffix}", p))
        assert s.faces is None and np.abs(s.points - p).max() <= 1e-4
        np.testing.assert_array_equal(s.up, [0.0, 0.0, 1.0])  # LAS is z-up
    assert main(["-q", "decompose", str(tmp_path / "scan.las"), "-o", str(tmp_path / "out"), "--no-rig"]) == 0
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["n_parts"] == 5  # the body and 4 limbs


def test_las_without_laspy_or_cut_short_is_one_line(tmp_path, monkeypatch, capsys):
    path = _las(tmp_path / "scan.las", limb_star(4)[0])
    (tmp_path / "cut.las").write_bytes(path.read_bytes()[:5000])
    assert main(["-q", "decompose", str(tmp_path / "cut.las"), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot read cut.las" in err[0]
    monkeypatch.setitem(sys.modules, "laspy", None)  # import laspy raises ImportError
    with pytest.raises(InputError, match=r"needs laspy \(pip install 'modalparts\[las\]'\)"):
        load(path)


def test_repeated_trimesh_warnings_come_once(caplog):
    from modalparts.readers import _each_message_once

    logger = logging.getLogger("trimesh")
    with caplog.at_level(logging.WARNING, logger="trimesh"), _each_message_once(logger):
        for _ in range(30):
            logger.warning("failed to process extension KHR_x: no module")
        logger.warning("another")
    assert [r.getMessage() for r in caplog.records] == ["failed to process extension KHR_x: no module", "another"]


# --- PLY triangle strips ---------------------------------------------------------------------------------------

GRID = np.array([[x, y, 0.0] for y in range(3) for x in range(4)])  # 4 x 3 vertices, row after row
# two strips along the rows of the grid's squares, one row each, and a row holding only a degenerate join
STRIPS = [[0, 4, 1, 5, 2, 6, 3, 7], [4, 8, 5, 9, 6, 10, 7, 11], [7, 7, 11, 11]]
# what they draw: every second triangle turned so all face the same way, the join dropped
STRIP_FACES = [[0, 4, 1], [1, 4, 5], [1, 5, 2], [2, 5, 6], [2, 6, 3], [3, 6, 7],
               [4, 8, 5], [5, 8, 9], [5, 9, 6], [6, 9, 10], [6, 10, 7], [7, 10, 11]]


def _ply(path, fmt, vertices, element, rows, count_type="uchar", extra=""):
    """A PLY of `vertices` (float x y z) and one list element `element` of `rows` (property vertex_indices)."""
    order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt)
    ctype = {"uchar": "B", "int": "i"}[count_type]
    head = (f"ply\nformat {fmt} 1.0\ncomment written by a test\nelement vertex {len(vertices)}\n"
            "property float x\nproperty float y\nproperty float z\n"
            f"element {element} {len(rows)}\nproperty list {count_type} int vertex_indices\n{extra}end_header\n")
    if order is None:
        body = "".join(" ".join(f"{c:g}" for c in v) + "\n" for v in vertices)
        body += "".join(f"{len(r)} " + " ".join(map(str, r)) + "\n" for r in rows)
        path.write_bytes(head.encode() + body.encode())
    else:
        body = np.asarray(vertices, f"{order}f4").tobytes()
        body += b"".join(struct.pack(order + ctype, len(r)) + np.asarray(r, f"{order}i4").tobytes() for r in rows)
        path.write_bytes(head.encode() + body)


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_ply_triangle_strips(tmp_path, fmt):
    path = tmp_path / "strips.ply"
    _ply(path, fmt, GRID, "tristrips", STRIPS, count_type="int")
    s = load(path)
    np.testing.assert_array_equal(s.points, GRID)
    np.testing.assert_array_equal(s.faces, STRIP_FACES)
    assert s.polygon_of is None  # each triangle a face
    # one row of strips separated by -1, as scanners write them, draws the same
    _ply(path, fmt, GRID, "tristrips", [STRIPS[0] + [-1] + STRIPS[1] + [-1] + STRIPS[2]], count_type="int")
    np.testing.assert_array_equal(load(path).faces, STRIP_FACES)
    tri = GRID[np.asarray(STRIP_FACES)]
    assert (np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2] < 0).all()  # one orientation


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian"])
def test_ply_faces_that_cannot_be_read_are_said(tmp_path, fmt):
    path = tmp_path / "scan.ply"
    _ply(path, fmt, GRID, "range_grid", [[i] for i in range(len(GRID))])
    with pytest.raises(InputError, match="range_grid"):
        load(path)


# --- quads and polygons ----------------------------------------------------------------------------------------

# a quad, a triangle, a pentagon, a triangle (the last in OBJ with relative indices)
POLYGONS = [[0, 1, 2, 3], [1, 4, 5], [4, 6, 5, 2, 1], [7, 8, 9]]
POLYGON_FACES = [[0, 1, 2], [0, 2, 3], [1, 4, 5], [4, 6, 5], [4, 5, 2], [4, 2, 1], [7, 8, 9]]
POLYGON_OF = [0, 0, 1, 2, 2, 2, 3]
SPOTS = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0], [3, 0.5, 0],
                  [0, 0, 1], [1, 0, 1], [0, 1, 1], [5, 5, 5]], float)


def _write_polygons(path):
    ext = path.suffix
    if ext == ".obj":  # texture coordinates, two materials, a comment, relative indices
        text = "mtllib m.mtl\n" + "".join(f"v {x:g} {y:g} {z:g}\n" for x, y, z in SPOTS) + "vt 0 0\nvt 1 0\nvt 1 1\n"
        text += "usemtl a\nf 1/1 2/2 3/3 4/1\nusemtl b\nf 2//1 5//1 6//1 # a comment\nusemtl a\nf 5 7 6 3 2\n"
        text += "f -4/1/1 -3/2/1 -2/3/1\n"
        path.write_text(text)
        (path.parent / "m.mtl").write_text("newmtl a\nKd 1 0 0\nnewmtl b\nKd 0 1 0\n")
    elif ext == ".off":
        text = f"OFF\n# polygons\n{len(SPOTS)} {len(POLYGONS)} 0\n"
        text += "".join(f"{x:g} {y:g} {z:g}\n" for x, y, z in SPOTS)
        text += "".join(f"{len(p)} " + " ".join(map(str, p)) + " 255 0 0\n" for p in POLYGONS)
        path.write_text(text)
    else:
        _ply(path, path.stem, SPOTS, "face", POLYGONS)


@pytest.mark.parametrize("name", ["p.obj", "p.off", "ascii.ply", "binary_little_endian.ply"])
def test_polygons_are_triangulated_in_file_order(tmp_path, name):
    path = tmp_path / name
    _write_polygons(path)
    s = load(path)
    np.testing.assert_array_equal(s.points, SPOTS)  # one vertex per v line, materials or not
    np.testing.assert_array_equal(s.faces, POLYGON_FACES)
    np.testing.assert_array_equal(s.polygon_of, POLYGON_OF)


def test_a_triangle_file_has_no_polygons(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=1)
    for ext in ("obj", "off", "ply"):
        ball.export(tmp_path / f"ball.{ext}")
        s = load(tmp_path / f"ball.{ext}")
        assert s.polygon_of is None
        np.testing.assert_array_equal(s.faces, ball.faces)


def test_shape_polygon_of_is_checked():
    p = np.random.default_rng(0).random((12, 3))
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    assert Shape(p, f).polygon_of is None  # as before: points and faces
    assert Shape(p, f, polygon_of=[0, 0, 1]).polygon_of.dtype == np.int64
    with pytest.raises(InputError, match="polygon_of"):
        Shape(p, f, polygon_of=[0, 1])
    with pytest.raises(InputError, match="polygon_of"):
        Shape(p, f, polygon_of=[0, 2, 2])  # polygon 1 has no triangle


def test_polygon_labels_take_the_majority():
    # polygon 0: a tie, its first triangle's label; polygon 2: two of three triangles
    assert polygon_labels(np.array([3, 1, 1, 2, 5, 2, 7]), np.array([0, 0, 1, 2, 2, 2, 3])).tolist() == [3, 1, 2, 7]
    assert polygon_labels(np.array([4, 5]), None).tolist() == [4, 5]


def _quad_tube(path, around=16, along=30):
    """A tube of quads with texture coordinates and two materials, as modelling tools export it."""
    t = np.linspace(0, 2 * np.pi, around, endpoint=False)
    z = np.linspace(0.0, 6.0, along)
    v = np.array([[np.cos(a), np.sin(a), h] for h in z for a in t])
    quads = [[r * around + c, r * around + (c + 1) % around, (r + 1) * around + (c + 1) % around,
              (r + 1) * around + c] for r in range(along - 1) for c in range(around)]
    lines = ["mtllib m.mtl"] + [f"v {x:.6f} {y:.6f} {h:.6f}" for x, y, h in v]
    lines += [f"vt {c / around:.4f} {r / along:.4f}" for r in range(along) for c in range(around)]
    for k, q in enumerate(quads):
        if k % (around * 10) == 0:
            lines.append(f"usemtl {'ab'[k // (around * 10) % 2]}")
        lines.append("f " + " ".join(f"{i + 1}/{i + 1}" for i in q))
    path.write_text("\n".join(lines) + "\n")
    (path.parent / "m.mtl").write_text("newmtl a\nKd 1 0 0\nnewmtl b\nKd 0 1 0\n")
    return v, np.array(quads)


def test_faces_seg_has_one_line_per_polygon(tmp_path):
    v, quads = _quad_tube(tmp_path / "tube.obj")
    out = tmp_path / "out"
    assert main(["-q", "decompose", str(tmp_path / "tube.obj"), "-o", str(out), "--parts", "2", "--modes", "20",
                 "--no-preview", "--no-rig"]) == 0
    labels = np.loadtxt(out / "labels.txt", dtype=int)
    seg = np.loadtxt(out / "faces.seg", dtype=int)
    assert labels.shape == (len(v),)  # one per v line, texture coordinates and materials or not
    assert seg.shape == (len(quads),)  # one per f line
    assert len(np.unique(labels)) == 2
    # each quad takes a label that its corners have
    assert (labels[quads] == seg[:, None]).any(axis=1).all()
    # and so after a refine (modes.npz keeps the polygons)
    assert main(["-q", "refine", str(out), "--part", "0", "--parts", "2", "--no-preview"]) == 0
    assert np.loadtxt(out / "faces.seg", dtype=int).shape == (len(quads),)


# --- a glTF without its buffer ---------------------------------------------------------------------------------


def test_gltf_without_its_bin_names_the_file(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=0)
    g, blob, ix = _gltf({"pos": (ball.vertices.astype(np.float32), pygltflib.ARRAY_BUFFER),
                         "tri": (ball.faces.astype(np.uint32).ravel(), pygltflib.ELEMENT_ARRAY_BUFFER)})
    g.meshes = [_mesh(ix, "pos", "tri")]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0)], [pygltflib.Scene(nodes=[0])], 0
    g.buffers[0].uri = "x.bin"
    g.save_json(str(tmp_path / "nobin.gltf"))
    with pytest.raises(InputError, match=r"cannot read nobin\.gltf: its buffer file 'x\.bin' is missing"):
        load(tmp_path / "nobin.gltf")
    (tmp_path / "x.bin").write_bytes(blob)
    assert len(load(tmp_path / "nobin.gltf").points) == len(ball.vertices)


# --- item 1: a scene of many meshes, most of them small ------------------------------------------------------


def test_a_scene_of_many_small_meshes_under_transformed_nodes(tmp_path):
    """An engine-like assembly: 3 larger parts and 25 small ones (each under 1% of the vertices),
    every one under a node with its own rotation, scale and offset: every file written, every
    vertex labelled. (The assembly of issue 19 left analysis points without a part; this scene
    did not reproduce it before the fix, which gives such points their nearest point's part,
    tests/test_pipeline.py::test_points_left_without_a_part_take_their_nearest_points.)"""
    rng = np.random.default_rng(3)
    scene = trimesh.Scene()
    big = [trimesh.creation.cylinder(radius=0.3, height=2.0, sections=40),
           trimesh.creation.capsule(height=1.5, radius=0.25, count=[16, 16]),
           trimesh.creation.icosphere(subdivisions=2)]
    small = [trimesh.creation.box(extents=rng.uniform(0.05, 0.2, 3)) for _ in range(25)]
    for k, mesh in enumerate(big + small):
        T = trimesh.transformations.random_rotation_matrix(rng.random(3))
        T[:3, :3] *= rng.uniform(0.5, 2.0)
        T[:3, 3] = [3.0 * (k % 6), 3.0 * (k // 6), 0.0]
        scene.add_geometry(mesh, node_name=f"n{k}", transform=T)
    path = tmp_path / "assembly.glb"
    scene.export(path)
    out = tmp_path / "out"
    assert main(["-q", "decompose", str(path), "-o", str(out), "--no-preview"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    labels = np.loadtxt(out / "labels.txt", dtype=int)
    n = sum(len(m.vertices) for m in big + small)
    assert labels.shape == (n,) and labels.min() >= 0
    assert summary["n_parts"] >= 3  # at least one part per large piece
    assert np.load(out / "weights.npy").shape == (n, summary["n_parts"])


def test_the_up_axis_is_the_formats(tmp_path):
    # glTF defines +Y as up; OBJ, OFF, PLY and STL define none, and none is guessed
    box = trimesh.creation.box(extents=[1.0, 2.0, 3.0]).subdivide()  # 26 vertices
    for suffix, up in ((".glb", [0.0, 1.0, 0.0]), (".gltf", [0.0, 1.0, 0.0]), (".obj", None), (".off", None),
                       (".ply", None), (".stl", None)):
        path = tmp_path / f"box{suffix}"
        box.export(path)
        shape = load(path)
        assert (shape.up is None) if up is None else np.array_equal(shape.up, up), suffix
        assert np.allclose(np.ptp(shape.points, axis=0), [1.0, 2.0, 3.0]), suffix  # coordinates as written


# --- valid files that were misread (a probe of odd files as users have them) ---------------------------------


def _ball_texts(ball):
    xyz = ["{:.17g} {:.17g} {:.17g}".format(*v) for v in ball.vertices]
    obj = "".join(f"v {v}\n" for v in xyz) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in ball.faces)
    off = f"OFF\n{len(xyz)} {len(ball.faces)} 0\n" + "".join(f"{v}\n" for v in xyz)
    off += "".join(f"3 {a} {b} {c}\n" for a, b, c in ball.faces)
    cloud = "x y z\n// exported by a scanner\n" + "".join(v.replace(" ", ";") + "\n" for v in xyz)
    return {"m.obj": obj, "m.off": off, "m.xyz": cloud}


def test_a_byte_order_mark_before_the_first_line_is_no_text(tmp_path):
    """Editors write a UTF-8 byte-order mark first: an OBJ whose first line is a vertex lost that
    vertex and every face pointed one vertex off; a .gltf with one was refused. A text cloud's
    header of column names, // comments and ';' separators are read too."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    for name, text in _ball_texts(ball).items():
        (tmp_path / name).write_bytes(b"\xef\xbb\xbf" + text.encode())
        shape = load(tmp_path / name)
        np.testing.assert_allclose(shape.points, ball.vertices)
        assert name == "m.xyz" or np.array_equal(shape.faces, ball.faces)
    g, blob, ix = _gltf({"pos": (ball.vertices.astype(np.float32), pygltflib.ARRAY_BUFFER),
                         "tri": (ball.faces.astype(np.uint32).ravel(), pygltflib.ELEMENT_ARRAY_BUFFER)})
    g.meshes = [_mesh(ix, "pos", "tri")]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0)], [pygltflib.Scene(nodes=[0])], 0
    g.buffers[0].uri = "m.bin"
    (tmp_path / "m.bin").write_bytes(blob)
    g.save_json(str(tmp_path / "m.gltf"))
    (tmp_path / "m.gltf").write_bytes(b"\xef\xbb\xbf" + (tmp_path / "m.gltf").read_bytes())
    assert len(load(tmp_path / "m.gltf").points) == len(ball.vertices)
    # a PLY (ASCII and binary) and an ASCII STL were refused ("not a PLY", "not a binary STL")
    tri = ball.vertices[ball.faces]
    for name, data in (("a.ply", trimesh.exchange.ply.export_ply(ball, encoding="ascii")),
                       ("b.ply", trimesh.exchange.ply.export_ply(ball)),
                       ("c.stl", _stl_ascii(tri, "ball").encode())):
        (tmp_path / name).write_bytes(b"\xef\xbb\xbf" + data)
        assert len(load(tmp_path / name).faces) == len(ball.faces)


def _rare_layouts(ball):
    """name -> (file name, bytes): valid files in layouts that were misread or refused."""
    texts = _ball_texts(ball)
    obj, off = texts["m.obj"], texts["m.off"]
    body = off.split("\n", 1)[1]
    four = "".join(f"{2 * float(x)} {2 * float(y)} {2 * float(z)} 2\n" for x, y, z in ball.vertices)
    ply = trimesh.Trimesh(ball.vertices, ball.faces, process=False).export(file_type="ply", encoding="ascii")
    return {
        "obj, CR-only line ends (old Mac)": ("m.obj", obj.replace("\n", "\r").encode()),
        "obj, CRLF line ends": ("m.obj", obj.replace("\n", "\r\n").encode()),
        "obj, backslash continuations": ("m.obj", obj.replace("f ", "f \\\n  ").replace("v ", "v \\ \n").encode()),
        "off, lowercase header": ("m.off", ("off\n" + body).encode()),
        "off, nOFF with its dimension": ("m.off", ("nOFF\n3\n" + body).encode()),
        "off, 4OFF homogeneous": ("m.off", (f"4OFF\n{len(ball.vertices)} {len(ball.faces)} 0\n" + four
                                           + "\n".join(body.splitlines()[1 + len(ball.vertices):]) + "\n").encode()),
        "off, CR-only": ("m.off", off.replace("\n", "\r").encode()),
        "ply, a comment naming end_header": ("m.ply", ply.replace(b"ply\n", b"ply\ncomment ends at end_header\n", 1)),
    }


@pytest.mark.parametrize("case", list(_rare_layouts(trimesh.creation.icosphere(subdivisions=1))))
def test_rare_text_layouts_are_read(tmp_path, case):
    """Valid layouts from old tools, refused or misread before: lines ended by CR alone (one line, no
    vertex), OBJ's backslash continuations, lowercase 'off', nOFF's dimension line, 4OFF's homogeneous
    coordinates, a PLY comment holding the word end_header (taken for the header's end)."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    name, data = _rare_layouts(ball)[case]
    (tmp_path / name).write_bytes(data)
    shape = load(tmp_path / name)
    np.testing.assert_allclose(shape.points, ball.vertices, atol=1e-7)  # the PLY holds float32
    assert np.array_equal(shape.faces, ball.faces)


def test_an_off_of_another_dimension_and_a_gltf_scene_that_is_not_there_are_said(tmp_path, capsys):
    (tmp_path / "m.off").write_text("nOFF\n4\n1 1 0\n0 0 0 0\n")
    g, blob, ix = _gltf({"pos": (np.eye(3, dtype=np.float32), pygltflib.ARRAY_BUFFER),
                         "tri": (np.arange(3, dtype=np.uint32), pygltflib.ELEMENT_ARRAY_BUFFER)})
    g.meshes = [_mesh(ix, "pos", "tri")]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0)], [pygltflib.Scene(nodes=[0])], 3
    g.set_binary_blob(blob)
    g.save_binary(str(tmp_path / "m.glb"))
    for name, said in (("m.off", "dimension 4"), ("m.glb", "default scene 3 is not one of its 1 scenes")):
        assert main(["-q", "decompose", str(tmp_path / name), "-o", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and said in err[0], err


@pytest.mark.parametrize("container", [".glb", ".gltf"])
def test_gltf_sparse_accessors_are_read_with_their_substitutions(tmp_path, container):
    """trimesh ignores sparse accessors' substitutions: a sphere whose upper half the sparse values
    hold came out a hemisphere, exit 0. The accessors are made plain before trimesh reads them."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    top = np.flatnonzero(ball.vertices[:, 2] > 0).astype(np.uint16)
    base = ball.vertices.astype(np.float32)
    base[top, 2] = 0.0
    g, blob, ix = _gltf({"pos": (base, pygltflib.ARRAY_BUFFER),
                         "tri": (ball.faces.astype(np.uint32).ravel(), pygltflib.ELEMENT_ARRAY_BUFFER),
                         "which": (top, None), "values": (ball.vertices[top].astype(np.float32), None)})
    g.meshes = [_mesh(ix, "pos", "tri")]
    g.accessors[ix["pos"]].sparse = pygltflib.Sparse(  # one bufferView per array, in order
        count=len(top), indices=pygltflib.AccessorSparseIndices(bufferView=ix["which"],
                                                                componentType=pygltflib.UNSIGNED_SHORT),
        values=pygltflib.AccessorSparseValues(bufferView=ix["values"]))
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0)], [pygltflib.Scene(nodes=[0])], 0
    if container == ".glb":
        g.set_binary_blob(blob)
        g.save_binary(str(tmp_path / "m.glb"))
    else:
        g.buffers[0].uri = "m.bin"
        (tmp_path / "m.bin").write_bytes(blob)
        g.save_json(str(tmp_path / "m.gltf"))
    shape = load(tmp_path / f"m{container}")
    np.testing.assert_allclose(shape.points, ball.vertices, atol=1e-6)
    assert np.array_equal(shape.faces, ball.faces)


def test_gltf_triangle_fans_are_read_as_triangles(tmp_path):
    """trimesh drops triangle fans (primitive mode 6): a valid file was 'holds no geometry'. A closed
    bipyramid of two fans, one indexed and one not, is read as its triangles and decomposed."""
    n = 24
    ring = np.column_stack([np.cos(2 * np.pi * np.arange(n) / n), np.sin(2 * np.pi * np.arange(n) / n),
                            np.zeros(n)])
    upper = np.vstack([[0.0, 0.0, 1.5], ring]).astype(np.float32)  # fan order, no indices: 0, 1..n, then 1
    upper = np.vstack([upper, upper[1:2]])
    lower = np.vstack([[0.0, 0.0, -1.5], ring]).astype(np.float32)
    fan = np.r_[0, np.arange(n, 0, -1), n].astype(np.uint32)  # the other way round: outward normals
    g, blob, ix = _gltf({"up": (upper, pygltflib.ARRAY_BUFFER), "low": (lower, pygltflib.ARRAY_BUFFER),
                         "fan": (fan, pygltflib.ELEMENT_ARRAY_BUFFER)})
    g.meshes = [pygltflib.Mesh(primitives=[
        pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=ix["up"]), mode=pygltflib.TRIANGLE_FAN),
        pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=ix["low"]), indices=ix["fan"],
                            mode=pygltflib.TRIANGLE_FAN)])]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0)], [pygltflib.Scene(nodes=[0])], 0
    g.set_binary_blob(blob)
    g.save_binary(str(tmp_path / "m.glb"))
    shape = load(tmp_path / "m.glb")
    assert len(shape.faces) == 2 * n
    tri = shape.points[shape.faces]
    volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6
    area = 0.5 * n * np.sin(2 * np.pi / n)  # the ring's polygon
    np.testing.assert_allclose(volume, 2 * area * 1.5 / 3, rtol=1e-5)  # both cones, outward
    assert main(["-q", "decompose", str(tmp_path / "m.glb"), "-o", str(tmp_path / "out"), "--no-rig",
                 "--no-preview"]) == 0


def test_complex_coordinates_are_said(tmp_path):
    np.save(tmp_path / "c.npy", np.ones((100, 3), np.complex128) * (1 + 2j))
    with pytest.raises(InputError, match="complex numbers"):
        load(tmp_path / "c.npy")


def test_npy_columns_beyond_xyz_are_dropped(tmp_path):
    # a LiDAR array (x y z intensity) or points with normals: the first three columns, as in a text cloud;
    # a transposed (3, N) array is refused, not guessed
    p = np.random.default_rng(0).normal(size=(200, 3))
    for extra in (1, 3):
        np.save(tmp_path / f"k{extra}.npy", np.column_stack([p, np.ones((200, extra))]).astype(np.float32))
        np.testing.assert_allclose(load(tmp_path / f"k{extra}.npy").points, p, rtol=1e-6)
    np.save(tmp_path / "t.npy", p.T.copy())
    with pytest.raises(InputError, match=r"shape \(N, 3\)"):
        load(tmp_path / "t.npy")


def _save_glb(g, blob, path):
    g.set_binary_blob(blob)
    g.save_binary(str(path))
    return path


def _ball_gltf(**more):
    """A sphere's positions (float32) and triangles, with `more` arrays, as :func:`_gltf`."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    arrays = {"pos": (ball.vertices.astype(np.float32), pygltflib.ARRAY_BUFFER),
              "tri": (ball.faces.astype(np.uint32).ravel(), pygltflib.ELEMENT_ARRAY_BUFFER), **more}
    return ball, *_gltf(arrays)


@pytest.mark.parametrize("dtype", [np.int16, np.uint8])
def test_gltf_quantized_positions_are_read_normalized(tmp_path, dtype):
    """KHR_mesh_quantization's normalized integer positions were read as the raw integers: a sphere
    32767 (or 255) times too large, exit 0. They are mapped to [-1, 1] ([0, 1]) as glTF says."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    top = float(np.iinfo(dtype).max)
    unit = ball.vertices if dtype == np.int16 else (ball.vertices + 1) / 2
    q = np.round(unit * top).astype(dtype)
    g, blob, ix = _gltf({"pos": (q, pygltflib.ARRAY_BUFFER),
                         "tri": (ball.faces.astype(np.uint32).ravel(), pygltflib.ELEMENT_ARRAY_BUFFER)})
    g.accessors[ix["pos"]].normalized = True
    g.extensionsUsed = g.extensionsRequired = ["KHR_mesh_quantization"]
    g.meshes = [_mesh(ix, "pos", "tri")]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0, scale=[2.0] * 3)], [pygltflib.Scene(nodes=[0])], 0
    shape = load(_save_glb(g, blob, tmp_path / "m.glb"))
    np.testing.assert_allclose(shape.points, 2 * np.maximum(q / top, -1), atol=1e-6)
    assert np.array_equal(shape.faces, ball.faces)


def test_gltf_morph_targets_are_applied_at_their_default_weights(tmp_path):
    """A mesh's default morph weights (and a node's own) were ignored: the base shape was analysed,
    not the one a viewer shows."""
    ball, g, blob, ix = _ball_gltf(dx=(np.tile(np.float32([[1.0, 0, 0]]), (42, 1)), pygltflib.ARRAY_BUFFER),
                                   dz=(np.tile(np.float32([[0, 0, 1.0]]), (42, 1)), pygltflib.ARRAY_BUFFER))
    g.meshes = [_mesh(ix, "pos", "tri")]
    g.meshes[0].primitives[0].targets = [{"POSITION": ix["dx"]}, {"POSITION": ix["dz"]}]
    g.meshes[0].weights = [0.5, 0.0]
    g.nodes = [pygltflib.Node(mesh=0), pygltflib.Node(mesh=0, translation=[10.0, 0, 0])]
    g.scenes, g.scene = [pygltflib.Scene(nodes=[0, 1])], 0
    _save_glb(g, blob, tmp_path / "m.gltf.glb")
    data = (tmp_path / "m.gltf.glb").read_bytes()  # a node's own weights: pygltflib's Node has no field for them
    size = struct.unpack_from("<I", data, 12)[0]
    header = json.loads(data[20:20 + size])
    header["nodes"][1]["weights"] = [0.0, 2.0]
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 4)
    rest = data[20 + size:]
    (tmp_path / "m.glb").write_bytes(struct.pack("<4sII", b"glTF", 2, 20 + len(text) + len(rest))
                                     + struct.pack("<I4s", len(text), b"JSON") + text + rest)
    shape = load(tmp_path / "m.glb")
    expect = np.vstack([ball.vertices + [0.5, 0, 0], ball.vertices + [10.0, 0, 2.0]])
    np.testing.assert_allclose(np.sort(shape.points, axis=0), np.sort(expect, axis=0), atol=1e-6)


def test_gltf_gpu_instances_are_each_read(tmp_path):
    """EXT_mesh_gpu_instancing's instances were dropped: one sphere read of three."""
    shift = np.float32([[0, 0, 0], [5, 0, 0], [0, 5, 0]])
    ball, g, blob, ix = _ball_gltf(t=(shift, None))
    g.meshes = [_mesh(ix, "pos", "tri")]
    g.extensionsUsed = g.extensionsRequired = ["EXT_mesh_gpu_instancing"]
    g.nodes = [pygltflib.Node(mesh=0, translation=[0, 0, 1.0],
                              extensions={"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": ix["t"]}}})]
    g.scenes, g.scene = [pygltflib.Scene(nodes=[0])], 0
    shape = load(_save_glb(g, blob, tmp_path / "m.glb"))
    expect = np.vstack([ball.vertices + s + [0, 0, 1.0] for s in shift])
    np.testing.assert_allclose(np.sort(shape.points, axis=0), np.sort(expect, axis=0), atol=1e-6)
    assert len(shape.faces) == 3 * len(ball.faces)


def test_gltf_primitives_sharing_their_positions_give_one_label_per_vertex(tmp_path):
    """A mesh split into two primitives (by material) over one position accessor: its vertices were
    read once per primitive, 84 labels for 42 vertices."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    half = len(ball.faces) // 2
    g, blob, ix = _gltf({"pos": (ball.vertices.astype(np.float32), pygltflib.ARRAY_BUFFER),
                         "a": (ball.faces[:half].astype(np.uint32).ravel(), pygltflib.ELEMENT_ARRAY_BUFFER),
                         "b": (ball.faces[half:].astype(np.uint32).ravel(), pygltflib.ELEMENT_ARRAY_BUFFER)})
    attrs = pygltflib.Attributes(POSITION=ix["pos"])
    g.meshes = [pygltflib.Mesh(primitives=[pygltflib.Primitive(attributes=attrs, indices=ix["a"], material=0),
                                           pygltflib.Primitive(attributes=attrs, indices=ix["b"], material=1)])]
    g.materials = [pygltflib.Material(), pygltflib.Material()]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0)], [pygltflib.Scene(nodes=[0])], 0
    shape = load(_save_glb(g, blob, tmp_path / "m.glb"))
    np.testing.assert_allclose(shape.points, ball.vertices, atol=1e-6)
    assert np.array_equal(shape.faces, ball.faces)


@pytest.mark.parametrize("case", ["strips", "morphed"])
def test_gltf_strips_and_morphed_primitives_sharing_their_positions_give_one_label_per_vertex(tmp_path, case):
    """The same split as triangle strips (mode 5), or with morph targets at non-zero default weights:
    each primitive's vertices were still read as a copy of their own."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    half = len(ball.faces) // 2
    if case == "strips":  # each face a strip of its own, its three vertices (one triangle, even: as given)
        runs = [ball.faces[:half].ravel(), ball.faces[half:].ravel()]
        runs = [np.concatenate([np.r_[f, f[-1], f[-1]] for f in r.reshape(-1, 3)]) for r in runs]  # degenerate joins
    else:
        runs = [ball.faces[:half].ravel(), ball.faces[half:].ravel()]
    arrays = {"pos": (ball.vertices.astype(np.float32), pygltflib.ARRAY_BUFFER),
              "a": (runs[0].astype(np.uint32), pygltflib.ELEMENT_ARRAY_BUFFER),
              "b": (runs[1].astype(np.uint32), pygltflib.ELEMENT_ARRAY_BUFFER),
              "up": (np.tile(np.float32([0, 0, 1]), (len(ball.vertices), 1)), pygltflib.ARRAY_BUFFER)}
    g, blob, ix = _gltf(arrays)
    attrs = pygltflib.Attributes(POSITION=ix["pos"])
    mode = pygltflib.TRIANGLE_STRIP if case == "strips" else pygltflib.TRIANGLES
    targets = [{"POSITION": ix["up"]}] if case == "morphed" else None
    g.meshes = [pygltflib.Mesh(primitives=[pygltflib.Primitive(attributes=attrs, indices=ix[k], material=m, mode=mode,
                                                               targets=targets) for m, k in enumerate("ab")],
                               weights=[0.5] if case == "morphed" else None)]
    g.materials = [pygltflib.Material(), pygltflib.Material()]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0)], [pygltflib.Scene(nodes=[0])], 0
    shape = load(_save_glb(g, blob, tmp_path / "m.glb"))
    np.testing.assert_allclose(shape.points, ball.vertices + ([0, 0, 0.5] if case == "morphed" else 0), atol=1e-6)
    assert np.array_equal(shape.faces[np.abs(np.ptp(shape.faces, axis=1)) > 0], ball.faces) or case == "strips"
    assert trimesh.Trimesh(shape.points, shape.faces).volume > 0


def test_gltf_point_meshes_are_all_read_and_a_parent_folders_buffer_found(tmp_path):
    """Two meshes of points only: the first alone was read. A .gltf whose buffer is '../m.bin' was
    refused (trimesh's resolver keeps to the file's folder)."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    p = ball.vertices.astype(np.float32)
    g, blob, ix = _gltf({"pos": (p, pygltflib.ARRAY_BUFFER), "pos2": (p + 3, pygltflib.ARRAY_BUFFER)})
    g.meshes = [pygltflib.Mesh(primitives=[pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=ix[k]),
                                                               mode=pygltflib.POINTS)]) for k in ("pos", "pos2")]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0), pygltflib.Node(mesh=1)], [pygltflib.Scene(nodes=[0, 1])], 0
    (tmp_path / "sub").mkdir()
    g.buffers[0].uri = "../m.bin"
    (tmp_path / "m.bin").write_bytes(blob)
    g.save_json(str(tmp_path / "sub" / "m.gltf"))
    shape = load(tmp_path / "sub" / "m.gltf")
    assert shape.faces is None
    np.testing.assert_allclose(np.sort(shape.points, axis=0), np.sort(np.vstack([p, p + 3]), axis=0), atol=1e-6)


@pytest.mark.parametrize("case", ["unknown", "meshopt"])
def test_gltf_required_extensions_that_change_geometry_are_said(tmp_path, capsys, case):
    """A required extension the reader does not honour was ignored without a word (glTF asks a reader
    to refuse it); meshopt-compressed buffers ended in an IndexError or 'all points coincide'.
    A required extension of materials only is read."""
    ball, g, blob, ix = _ball_gltf()
    g.meshes = [_mesh(ix, "pos", "tri")]
    g.nodes, g.scenes, g.scene = [pygltflib.Node(mesh=0)], [pygltflib.Scene(nodes=[0])], 0
    g.extensionsUsed = g.extensionsRequired = ["KHR_materials_unlit"]
    assert len(load(_save_glb(g, blob, tmp_path / "ok.glb")).points) == len(ball.vertices)
    if case == "unknown":
        g.extensionsUsed = g.extensionsRequired = ["EXT_acme_warp"]
    else:
        g.extensionsUsed = ["EXT_meshopt_compression"]
        g.bufferViews[0].extensions = {"EXT_meshopt_compression": {"buffer": 0, "byteLength": 10, "count": 42,
                                                                   "byteStride": 12, "mode": "ATTRIBUTES"}}
    _save_glb(g, blob, tmp_path / "m.glb")
    assert main(["-q", "decompose", str(tmp_path / "m.glb"), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    said = "EXT_acme_warp" if case == "unknown" else "meshopt"
    assert len(err) == 1 and said in err[0], err


def _stl_ascii(tri: np.ndarray, name: str, upper: bool = False) -> str:
    rows = [f"solid {name}"]
    for t in tri:
        corners = (f"      vertex {x:.17g} {y:.17g} {z:.17g}" for x, y, z in t)
        rows += ["  facet normal 0 0 0", "    outer loop", *corners, "    endloop", "  endfacet"]
    text = "\n".join(rows + [f"endsolid {name}", ""])
    return text.upper() if upper else text


@pytest.mark.parametrize("name", ["vertex group", "part 1 facet 2", "UPPER"])
def test_ascii_stl_whatever_its_solid_is_named(tmp_path, name):
    """An ASCII STL whose solid's name held the word 'vertex' was refused with trimesh's parser
    error; its vertex rows are what it holds (upper-case keywords too)."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    tri = ball.vertices[ball.faces]
    (tmp_path / "m.stl").write_text(_stl_ascii(tri, name, upper=name == "UPPER"))
    shape = load(tmp_path / "m.stl")
    np.testing.assert_allclose(shape.points, tri.reshape(-1, 3))
    assert np.array_equal(shape.faces, np.arange(3 * len(tri)).reshape(-1, 3))


@pytest.mark.parametrize("wrong", [-10, 10, "cut", "padded"])
def test_binary_stl_whose_count_is_wrong(tmp_path, capsys, wrong):
    """A binary STL whose header's facet count is off was 'holds no geometry': the facets its size holds
    are read, with a warning; a file cut inside a facet is refused, naming the count and the size. A
    byte or two after the facets (an exporter's padding) are left (was refused as not an STL)."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    tri = ball.vertices[ball.faces].astype(np.float32)
    facets = np.zeros(len(tri), [("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    facets["v"] = tri
    count = len(tri) + (wrong if isinstance(wrong, int) else 0)
    body = facets.tobytes()[:-7] if wrong == "cut" else facets.tobytes() + b"\n\0" * (wrong == "padded")
    (tmp_path / "m.stl").write_bytes(b"solid exported".ljust(80, b" ") + struct.pack("<I", count) + body)
    if wrong == "cut":
        assert main(["-q", "decompose", str(tmp_path / "m.stl"), "-o", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"says {count} facets" in err[0], err
        return
    shape = load(tmp_path / "m.stl")
    np.testing.assert_allclose(shape.points, tri.reshape(-1, 3))


@pytest.mark.parametrize("row", ["{:.4f};{:.4f};{:.4f}", "{:.4f}\t{:.4f}\t{:.4f}", "{:.4f} {:.4f} {:.4f}"])
def test_text_points_with_decimal_commas(tmp_path, row):
    """'101,2941;200,0000;285,1704' was read as six numbers, the first three kept: a wrong cloud
    without a word. Separated by semicolons or blanks, commas with no point in the row are decimal."""
    p = np.random.default_rng(0).normal(size=(50, 3)) * 100
    (tmp_path / "m.xyz").write_text("".join(row.format(*q).replace(".", ",") + "\n" for q in p))
    np.testing.assert_allclose(load(tmp_path / "m.xyz").points, np.round(p, 4))
    (tmp_path / "n.xyz").write_text("".join("{:.0f},{:.0f},{:.0f}\n".format(*q) for q in p))  # commas between
    np.testing.assert_allclose(load(tmp_path / "n.xyz").points, np.round(p))
    # a first row without a comma ("0;0;0", the origin) decided nothing: the commas after were separators
    (tmp_path / "o.xyz").write_text(row.format(0, 0, 0).replace(".0000", "") + "\n" + (tmp_path / "m.xyz").read_text())
    np.testing.assert_allclose(load(tmp_path / "o.xyz").points, np.vstack([[0, 0, 0], np.round(p, 4)]))
    (tmp_path / "u.xyz").write_text("1 2 3\n1_0 2 3\n4 5 6\n")  # float() reads '1_0' as 10
    with pytest.raises(InputError, match="line 2: not a number"):
        load(tmp_path / "u.xyz")


def test_text_points_in_quotes(tmp_path):
    """A spreadsheet's CSV quotes every value ('"1.5","2.25","3"'): it was refused ("not a number")."""
    p = np.random.default_rng(0).normal(size=(50, 3)) * 100
    rows = ['"{:.4f}","{:.4f}","{:.4f}"'.format(*q) for q in p]
    (tmp_path / "m.csv").write_text('"x","y","z"\n' + "\n".join(rows) + "\n")
    (tmp_path / "r.xyz").write_text("\n".join(rows[:10] + ['"1,234.5" "2" "3"'] + rows[10:]) + "\n")
    np.testing.assert_allclose(load(tmp_path / "m.csv").points, np.round(p, 4))
    np.testing.assert_allclose(load(tmp_path / "r.xyz").points[10], [1234.5, 2, 3])


@pytest.mark.parametrize("first", ["grouped", "plain"])
def test_text_points_with_thousands_separators(tmp_path, first):
    """'5,377.191 4,867.895 640.423' (millimetres from a spreadsheet) was read as 5, 377.191, 4: a wrong
    cloud without a word. Blanks between numbers whose commas group thousands: the commas are dropped,
    also where only a later row groups them."""
    p = np.random.default_rng(0).normal(size=(50, 3)) * 3000
    p[0] = [1.5, -2.25, 3.0] if first == "plain" else p[0]
    (tmp_path / "m.xyz").write_text("".join("{:,.3f} {:,.3f} {:,.3f}\n".format(*q) for q in p))
    assert "," in (tmp_path / "m.xyz").read_text()
    np.testing.assert_allclose(load(tmp_path / "m.xyz").points, np.round(p, 3))


@pytest.mark.parametrize("short", [0, 1, 2])
def test_faces_of_fewer_than_three_vertices_keep_their_line_in_faces_seg(tmp_path, short):
    """A face of two vertices (or one, or none) was left out, so faces.seg had one line fewer than the
    file has faces and every later line was one face off. It is a triangle of zero area now."""
    from shapes import capsule_chain

    p, f, _ = capsule_chain(2)
    half = len(f) // 2
    rows = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in p] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f[:half]]
    if short:
        rows.append("f " + " ".join(str(v + 1) for v in f[half][:short]))
        path = tmp_path / "m.obj"
        path.write_text("\n".join(rows + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f[half:]]) + "\n")
    else:  # PLY alone writes a face of no vertex
        head = ["ply", "format ascii 1.0", f"element vertex {len(p)}", "property double x", "property double y",
                "property double z", f"element face {len(f) + 1}", "property list uchar int vertex_indices",
                "end_header"]
        body = ([f"{x:.17g} {y:.17g} {z:.17g}" for x, y, z in p] + [f"3 {a} {b} {c}" for a, b, c in f[:half]]
                + ["0"] + [f"3 {a} {b} {c}" for a, b, c in f[half:]])
        path = tmp_path / "m.ply"
        path.write_text("\n".join(head + body) + "\n")
    assert main(["-q", "decompose", str(path), "-o", str(tmp_path / "out"), "--no-rig", "--no-preview"]) == 0
    seg = np.loadtxt(tmp_path / "out" / "faces.seg", dtype=np.int64)
    assert len(seg) == len(f) + 1
    whole = np.loadtxt(tmp_path / "out" / "labels.txt", dtype=np.int64)
    after = np.r_[seg[:half], seg[half + 1:]]  # the file's other faces: their own labels, in their own lines
    assert (after == whole[f[:, 0]]).mean() > 0.95


def test_old_fo_faces_and_a_pipe(tmp_path, capsys):
    """OBJ's old 'fo' face lines were ignored (the mesh ran as a cloud); a named pipe of a known suffix
    waited for a writer until killed. The faces are read; the pipe is said in one line."""
    ball = trimesh.creation.icosphere(subdivisions=1)
    rows = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in ball.vertices]
    (tmp_path / "m.obj").write_text("\n".join(rows + [f"fo {a + 1} {b + 1} {c + 1}" for a, b, c in ball.faces]))
    assert np.array_equal(load(tmp_path / "m.obj").faces, ball.faces)
    os.mkfifo(tmp_path / "pipe.obj")
    assert main(["-q", "decompose", str(tmp_path / "pipe.obj"), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pipe" in err[0], err


def test_gltf_mesh_under_a_deep_node_chain_is_placed_in_time(tmp_path):
    """A mesh under a chain of 2000 nodes took trimesh's scene graph past two minutes (400 levels: 8 s);
    a chain this deep is flattened to the mesh's world transform first."""
    ball, g, blob, ix = _ball_gltf()
    g.meshes = [_mesh(ix, "pos", "tri")]
    depth = 2000
    turn = trimesh.transformations.quaternion_about_axis(np.radians(0.5), [0, 0, 1])  # w, x, y, z
    g.nodes = [pygltflib.Node(children=[k + 1], translation=[0.01, 0.0, 0.0], rotation=list(turn[[1, 2, 3, 0]]))
               for k in range(depth)] + [pygltflib.Node(mesh=0, scale=[2.0, 2.0, 2.0])]
    g.scenes, g.scene = [pygltflib.Scene(nodes=[0])], 0
    world = np.eye(4)
    step = trimesh.transformations.translation_matrix([0.01, 0, 0]) @ trimesh.transformations.quaternion_matrix(turn)
    for _ in range(depth):
        world = world @ step
    expect = trimesh.transform_points(2.0 * ball.vertices, world)
    shape = load(_save_glb(g, blob, tmp_path / "m.glb"))
    np.testing.assert_allclose(shape.points, expect, atol=1e-5)


@pytest.mark.parametrize("first", range(6))
def test_a_concave_polygon_is_cut_into_triangles_inside_it(tmp_path, first):
    """A concave polygon was fanned from its first corner: a triangle outside it, facing the other way
    (an L-shaped cap of area 3 read as 4.5). Its triangles now cover it once, all facing as it does."""
    L = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], np.float64)
    L = np.roll(L, -first, axis=0)  # every corner once the fan's root
    tilt = trimesh.transformations.rotation_matrix(0.7, [1, 1, 0])[:3, :3]
    p = np.column_stack([L, np.zeros(6)]) @ tilt.T
    (tmp_path / "m.obj").write_text("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in p) + "f 1 2 3 4 5 6\n")
    from modalparts.readers import read

    points, faces, polygon_of = read(tmp_path / "m.obj")  # six points: too few for a Shape
    tri = points[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal = tilt[:, 2]
    assert len(faces) == 4 and np.allclose(cross @ normal, np.abs(cross @ normal))  # none flipped
    assert np.isclose(0.5 * (cross @ normal).sum(), 3.0)
    assert np.array_equal(polygon_of, np.zeros(4))


@pytest.mark.parametrize("layout", ["plain", "header", "count", "comments", "six", "ragged", "decimal", "commas"])
def test_text_clouds_read_at_once_as_row_by_row(tmp_path, layout):
    """A text cloud is parsed at once (row by row, a scan's million rows took seconds); each layout the
    rows reader knows gives the same points."""
    from modalparts.readers import _text_bytes, _text_points_at_once, _text_points_by_row

    p = np.random.default_rng(1).normal(size=(40, 3))
    rows = [f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in p]
    if layout == "six":
        rows = [r + " 0.1 0.2 0.3" for r in rows]
    if layout == "ragged":
        rows = [r + (" 7" if k % 2 else "") for k, r in enumerate(rows)]
    if layout == "decimal":
        rows = [r.replace(".", ",").replace(" ", ";") for r in rows]
    if layout == "commas":
        rows = [r.replace(" ", ", ") for r in rows]
    if layout == "comments":
        rows = ["# made by hand", *rows[:20], "// half way", *rows[20:]]
    head = {"header": ["x y z"], "count": [str(len(p))]}.get(layout, [])
    (tmp_path / "m.xyz").write_text("\n".join(head + rows) + "\n")
    fast = _text_points_at_once(_text_bytes(tmp_path / "m.xyz"))
    assert fast is not None
    np.testing.assert_array_equal(fast, _text_points_by_row(tmp_path / "m.xyz"))
    np.testing.assert_allclose(fast, np.round(p, 6))


def test_an_off_whose_counts_are_no_counts_is_said(tmp_path, capsys):
    # a corrupted header "-5 F 0": every line of the file was read as a point, exit 0
    ball = trimesh.creation.icosphere(subdivisions=1)
    body = "".join(f"{x} {y} {z}\n" for x, y, z in ball.vertices)
    body += "".join(f"3 {a} {b} {c}\n" for a, b, c in ball.faces)
    for counts, said in ((f"-5 {len(ball.faces)} 0", "are -5 and 80, not counts"),
                         (f"{len(ball.vertices)}.5 {len(ball.faces)} 0", "are 42.5 and 80, not counts"),
                         (f"inf {len(ball.faces)} 0", "are inf and 80, not counts")):
        (tmp_path / "m.off").write_text(f"OFF\n{counts}\n" + body)
        assert main(["-q", "decompose", str(tmp_path / "m.off"), "-o", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert said in err and len(err.splitlines()) == 1


def test_an_off_of_one_number_per_line(tmp_path, capsys):
    # some exporters wrap an OFF at every number: "no vertex and face counts after OFF" (exit 2)
    ball = trimesh.creation.icosphere(subdivisions=1)
    numbers = [*ball.vertices.ravel(), *np.column_stack([np.full(len(ball.faces), 3), ball.faces]).ravel()]
    for counts in ([len(ball.vertices), len(ball.faces), 0], [len(ball.vertices), len(ball.faces)]):
        (tmp_path / "m.off").write_text("OFF\n" + "".join(f"{v:.17g}\n" for v in [*counts, *numbers]))
        shape = load(tmp_path / "m.off")
        np.testing.assert_allclose(shape.points, ball.vertices)
        assert np.array_equal(shape.faces, ball.faces)
    (tmp_path / "m.off").write_text("OFF\n" + "".join(f"{v:.17g}\n" for v in [42, 80, 0, *numbers[:-4]]))
    assert main(["-q", "decompose", str(tmp_path / "m.off"), "-o", str(tmp_path / "out")]) == 2
    assert "a stream of numbers that is not 42 vertices and 80 faces" in capsys.readouterr().err
