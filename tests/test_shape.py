import numpy as np
import pytest
import trimesh

from modalparts import InputError, Shape, load, prepare
from modalparts.shape import line_spacing, outward

from shapes import capsule_chain


@pytest.fixture(scope="module")
def tube():
    p, f, _ = capsule_chain(2)
    return p, f


@pytest.mark.parametrize("ext", ["obj", "off", "ply", "stl", "glb", "gltf"])
def test_mesh_formats_roundtrip(tmp_path, tube, ext):
    p, f = tube
    path = tmp_path / f"tube.{ext}"
    trimesh.Trimesh(p, f, process=False).export(path)
    s = load(path)
    assert s.faces is not None and len(s.faces) == len(f)
    # STL stores triangles, not shared vertices: the cleanup merges them again
    prep = prepare(s)
    assert len(prep.points) == len(p)
    assert np.allclose(prep.points[prep.vertex_map], s.points, atol=1e-5)


def test_point_formats(tmp_path):
    p = np.random.default_rng(0).random((50, 3))
    np.save(tmp_path / "a.npy", p)
    np.savetxt(tmp_path / "a.xyz", p)
    (tmp_path / "a.pts").write_text(f"{len(p)}\n" + "\n".join(" ".join(map(str, r)) for r in p))
    trimesh.PointCloud(p).export(tmp_path / "a.ply")
    # a .pts of several scans, each after its count, with intensity and colour (was "line 32: expected x y z")
    scan = "".join(f"{len(q)}\n" + "".join(f"{x} {y} {z} -1204 90 87 76\n" for x, y, z in q) for q in (p[:30], p[30:]))
    (tmp_path / "b.pts").write_text(scan)
    (tmp_path / "c.pts").write_text(scan.replace(" -1204 90 87 76", "", 3))  # rows of 3 and of 7 values
    for name in ["a.npy", "a.xyz", "a.pts", "a.ply", "b.pts", "c.pts"]:
        s = load(tmp_path / name)
        assert s.faces is None
        assert np.allclose(s.points, p, atol=1e-6), name


def test_cleanup_keeps_input_indexing(tube):
    p, f = tube
    # duplicate every vertex of face 0, add a degenerate face and a stray vertex
    dup = p[f[0]]
    p2 = np.vstack([p, dup, [[9.0, 9.0, 9.0]]])
    f2 = np.vstack([f, [len(p), len(p) + 1, len(p) + 2], [0, 0, 1]])
    prep = prepare(Shape(p2, f2))
    assert len(prep.vertex_map) == len(p2)
    assert len(prep.points) == len(p)
    assert np.allclose(prep.points[prep.vertex_map[: len(p) + 3]], p2[: len(p) + 3])
    assert any("duplicate" in n for n in prep.notes) and any("degenerate" in n for n in prep.notes)


def test_subsample_carries_every_vertex(tube):
    p, f = tube
    prep = prepare(Shape(p, f), max_points=400)
    assert prep.subsampled and 300 <= len(prep.points) <= 400
    d = np.linalg.norm(prep.points[prep.vertex_map] - p, axis=1)
    assert d.max() < 0.2 * np.ptp(p, axis=0).max()
    cloud = prepare(Shape(p), max_points=400)
    assert cloud.subsampled and len(cloud.points) <= 400


def test_bad_inputs(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load(tmp_path / "missing.obj")
    (tmp_path / "a.foo").write_text("x")
    with pytest.raises(InputError, match="unknown format"):
        load(tmp_path / "a.foo")
    (tmp_path / "bad.off").write_text("OFF\nthis is not an off file\n")
    with pytest.raises(InputError, match="bad.off"):
        load(tmp_path / "bad.off")
    p = np.random.default_rng(0).random((30, 3))
    p[4, 1] = np.nan
    np.save(tmp_path / "nan.npy", p)
    with pytest.raises(InputError, match="NaN"):
        load(tmp_path / "nan.npy")
    with pytest.raises(InputError, match="too few points"):
        Shape(np.zeros((3, 3)))
    with pytest.raises(InputError, match="shape"):
        Shape(np.zeros((30, 2)))
    with pytest.raises(InputError, match="coincide"):
        prepare(Shape(np.ones((30, 3))))
    t = np.linspace(0.0, 1.0, 40)
    with pytest.raises(InputError, match="on a line"):
        prepare(Shape(np.column_stack([t, 2 * t, 1e-9 * np.sin(9 * t)])))
    prepare(Shape(np.column_stack([t, np.cos(7 * t), np.zeros_like(t)])))  # planar is a shape
    with pytest.raises(InputError, match="on a line"):  # a line with one stray point is a line
        prepare(Shape(np.vstack([np.column_stack([t, 2 * t, 0 * t]), [[50.0, 50.0, 50.0]]])))
    flat = np.random.default_rng(3).random((30, 3))
    flat[:3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]  # a face on a line, the shape off it
    with pytest.raises(InputError, match="zero area"):
        prepare(Shape(flat, np.array([[0, 1, 2]])))
    q = np.random.default_rng(0).random((30, 3))
    with pytest.raises(InputError, match="outside"):
        Shape(q, np.array([[0, 1, 99]]))
    with pytest.raises(InputError, match="zero area"):
        prepare(Shape(q, np.array([[0, 1, 1], [2, 2, 3]])))
    (tmp_path / "t.xyz").write_text("1 2\n")
    with pytest.raises(InputError, match="line 1"):
        load(tmp_path / "t.xyz")
    with pytest.raises(InputError, match="max_points"):
        prepare(Shape(q), max_points=5)


def test_spread_sample_ignores_the_orientation():
    from modalparts.shape import spread_sample

    from shapes import rigid_motion

    rng = np.random.default_rng(0)
    p = rng.normal(size=(5000, 3)) * [3.0, 2.0, 1.0]
    a = spread_sample(p, 500)
    assert 400 < len(a) <= 500
    assert np.array_equal(a, spread_sample(rigid_motion(p, scale=2.5), 500))


def test_boundary_vertices_of_open_and_closed_meshes():
    from modalparts.shape import boundary_vertices

    quad = np.array([[0, 1, 2], [0, 2, 3]])  # a square: every vertex on its rim
    np.testing.assert_array_equal(boundary_vertices(quad, 5), [True, True, True, True, False])
    sphere = trimesh.creation.icosphere(2)
    assert not boundary_vertices(sphere.faces, len(sphere.vertices)).any()
    holed = sphere.faces[1:]  # one face removed: its three vertices are the hole's rim
    np.testing.assert_array_equal(np.flatnonzero(boundary_vertices(holed, len(sphere.vertices))),
                                  np.sort(sphere.faces[0]))


@pytest.mark.parametrize("sample", [20000, 50])
def test_stray_points_are_those_of_the_definition(monkeypatch, sample):
    """The grid shortcut and the strided median flag the points whose 8th neighbour is 10 times
    farther than the median point's, as a query of every point does (a dense patch, 30 outliers)."""
    from scipy.spatial import cKDTree

    import modalparts.shape as shape_module

    rng = np.random.default_rng(3)
    patch = np.c_[rng.random((6000, 2)), 0.01 * rng.random(6000)]
    far = rng.normal(size=(30, 3)) * 3 + 2
    near = patch[:5] + [0, 0, 0.05]  # loose but not stray: within 10 median spacings
    points = np.vstack([patch, far, near])
    monkeypatch.setattr(shape_module, "STRAY_SAMPLE", sample)
    notes = []
    got = shape_module._stray_points(points, 0.01, notes)
    d8 = cKDTree(points).query(points, k=9)[0][:, -1]
    assert np.array_equal(got, d8 > 10 * np.median(d8))
    assert got[6000:6030].all() and not got[6030:].any() and "30 stray points" in notes[0]


@pytest.mark.parametrize("dust", [False, True])
def test_prepare_after_pieces_is_prepare_alone(tube, dust):
    """:func:`pieces` and :func:`prepare` share one cleanup of a shape: prepare reads the same
    after pieces as alone (duplicates, a degenerate face, with and without a piece too small to
    analyse, which decides whether the subsample reuses the edges), and lets the shared cleanup go."""
    import modalparts.shape as shape_module
    from modalparts.shape import pieces

    p, f = tube
    points = np.vstack([p, p[:1]] + ([p[:3] * 0.01 + 5.0] if dust else []))
    faces = np.vstack([f, [[0, len(p), 1]], [[0, 1, 1]]] + ([len(p) + 1 + np.array([[0, 1, 2]])] if dust else []))
    shapes = [Shape(points, faces) for _ in range(2)]
    assert len(pieces(shapes[0])) == 1
    first, alone = prepare(shapes[0], max_points=200), prepare(shapes[1], max_points=200)
    for a, b in [(first.points, alone.points), (first.faces, alone.faces), (first.vertex_map, alone.vertex_map)]:
        assert np.array_equal(a, b)
    assert first.notes == alone.notes and any("degenerate" in n for n in first.notes)
    assert not any(s in shape_module._CLEANED for s in shapes)


def test_outward_turns_only_the_pieces_that_point_inwards():
    ball = trimesh.creation.icosphere(2)
    far = ball.vertices + [5.0, 0.0, 0.0]
    n = len(ball.vertices)
    both = Shape(np.vstack([ball.vertices, far]), np.vstack([ball.faces, ball.faces[:, ::-1] + n]), name="two",
                 up=[0.0, 1.0, 0.0])
    fixed = outward(both)
    assert fixed is not both and fixed.name == "two" and np.allclose(fixed.up, [0, 1, 0])
    assert np.array_equal(fixed.faces[: len(ball.faces)], ball.faces)  # the outward piece as it was
    assert np.array_equal(fixed.faces[len(ball.faces):], ball.faces + n)
    assert outward(fixed) is fixed and outward(Shape(ball.vertices)).faces is None
    # an STL's triangles share no vertex: the pieces are those of the merged duplicates
    soup = ball.vertices[ball.faces[:, ::-1]].reshape(-1, 3)
    turned = outward(Shape(soup, np.arange(len(soup)).reshape(-1, 3)))
    assert trimesh.Trimesh(turned.points, turned.faces, process=True).volume > 0
    # faces that disagree with their neighbours: each turned, the piece then outwards
    rng = np.random.default_rng(0)
    mixed = ball.faces.copy()
    some = rng.random(len(mixed)) < 0.3
    mixed[some] = mixed[some][:, ::-1]
    assert np.array_equal(outward(Shape(ball.vertices, mixed)).faces, ball.faces)
    assert np.array_equal(outward(Shape(ball.vertices, mixed[:, ::-1])).faces, ball.faces)
    # an open hemisphere, inside out, at any offset
    cap = ball.faces[ball.vertices[ball.faces].mean(axis=1)[:, 2] > 0]
    half = outward(Shape(ball.vertices + 1e6, cap[:, ::-1]))
    assert np.array_equal(half.faces, cap)


def test_fans_of_slivers_are_analysed_as_a_sample_of_the_surface():
    # a CAD export's cylinder: each cap a fan about one vertex, the side slivers from cap to cap (8002
    # vertices took 80 s and 3.5 GB, the Hessian one dense block per fan); a regular mesh is not sampled
    m = trimesh.creation.cylinder(radius=0.3, height=4, sections=300)
    prep = prepare(Shape(m.vertices, m.faces), max_points=1000)
    assert prep.faces is None and prep.subsampled and 900 <= len(prep.points) <= 1000
    assert any("sampled from the surface" in n for n in prep.notes)
    d = np.linalg.norm(prep.points[prep.vertex_map] - m.vertices, axis=1)
    assert d.max() < 0.1  # every vertex takes a sample near it
    side = np.abs(prep.points[:, 2]) < 1.9
    assert side.mean() > 0.8  # by area: the side holds most of the surface, and no vertex but on the caps
    for regular in (trimesh.creation.cylinder(radius=0.3, height=1, sections=64), trimesh.creation.icosphere(3)):
        assert prepare(Shape(regular.vertices, regular.faces)).faces is not None


def test_a_line_scan_is_thinned_along_its_lines():
    # rings of a tube 16 times closer along each ring than across the rings (a line scanner's profiles):
    # a ball of a dozen points holds one ring, so each ring was a piece and a part of its own
    a = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    rings = np.concatenate([np.column_stack([np.full(200, x), 0.4 * np.cos(a), 0.4 * np.sin(a)])
                            for x in np.linspace(0, 6, 30)])
    ball, across = line_spacing(rings)
    assert across > 3 * ball
    prep = prepare(Shape(rings))
    assert prep.subsampled and any("line scan" in n for n in prep.notes)
    assert 300 <= len(prep.points) <= 1500
    ball, across = line_spacing(prep.points)
    assert across < ball  # the ball reaches across the lines
    assert np.linalg.norm(prep.points[prep.vertex_map] - rings, axis=1).max() < 0.25
    # even samples are left as they are: random points of a sphere, a mesh's vertices
    x = np.random.default_rng(0).normal(size=(3000, 3))
    x /= np.linalg.norm(x, axis=1)[:, None]
    assert len(prepare(Shape(x)).points) == 3000
    p, f, _ = capsule_chain(2)  # its rings are closer than its points around them: a mesh is not thinned
    assert len(prepare(Shape(p, f)).points) == len(p)


def test_a_soup_rounded_apart_is_welded():
    # an STL from CAD: every triangle its own three vertices, the copies rounded apart (float32, 1e-7):
    # nothing merged at 1e-9 of the diagonal ("too few usable points: 3 (in the largest of 1416 pieces)")
    p, f, _ = capsule_chain(2)
    tri = p[f].reshape(-1, 3).astype(np.float32).astype(np.float64)
    tri += np.random.default_rng(0).normal(0, 1e-7, tri.shape)
    prep = prepare(Shape(tri, np.arange(len(tri)).reshape(-1, 3)))
    assert len(prep.points) == len(p) and len(prep.faces) == len(f)
    np.testing.assert_allclose(prep.points[prep.vertex_map], tri, atol=1e-6)
