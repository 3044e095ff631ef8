"""The preview's view frame (issue 19, item 6): the file's up axis drawn upwards (glTF's +Y), the front
chosen from the shape; files without an up axis drawn as before."""

import numpy as np
import pytest
import trimesh

from modalparts import InputError, Shape, load
from modalparts.render import parts_preview, view_frame

X, Y, Z = np.eye(3)


def _figure() -> trimesh.Trimesh:
    """A figure standing along +Y (2.5 tall): a torso wide in x and thin in z, a head, arms, legs, and
    feet and a nose towards +z."""
    parts = []

    def box(extents, at):
        b = trimesh.creation.box(extents=extents)
        b.apply_translation(at)
        parts.append(b)

    def rod(radius, height, at):
        c = trimesh.creation.cylinder(radius=radius, height=height, sections=12)
        c.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, X))  # along y
        c.apply_translation(at)
        parts.append(c)

    box([0.8, 1.0, 0.3], [0.0, 1.5, 0.0])
    head = trimesh.creation.icosphere(2, radius=0.22)
    head.apply_translation([0.0, 2.25, 0.0])
    parts.append(head)
    box([0.08, 0.08, 0.15], [0.0, 2.25, 0.25])
    for x in (-0.22, 0.22):
        rod(0.1, 1.0, [x, 0.5, 0.0])
        box([0.18, 0.08, 0.35], [x, 0.04, 0.1])
    for x in (-0.52, 0.52):
        rod(0.07, 0.9, [x, 1.5, 0.0])
    return trimesh.util.concatenate(parts)


def _lying(mesh):
    lying = mesh.copy()
    lying.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, Z))  # its height along +x
    return lying


def _frame_of(shape):
    return view_frame(shape.points, shape.up, faces=shape.faces)


def _is_frame(frame):
    return frame.shape == (3, 3) and np.allclose(frame @ frame.T, np.eye(3)) and np.isclose(np.linalg.det(frame), 1)


def test_a_standing_glb_figure_is_drawn_upright_from_the_front(tmp_path):
    _figure().export(tmp_path / "figure.glb")
    shape = load(tmp_path / "figure.glb")
    assert np.array_equal(shape.up, Y)
    frame = _frame_of(shape)
    assert _is_frame(frame)
    assert np.allclose(frame[1], Y)  # screen-y is the file's up
    # the front looks at the wide torso, from +z (its surface is closed: glTF's front breaks the tie)
    assert np.allclose(frame[2], Z)
    assert np.allclose(frame[0], X)
    # before: the principal axes put the figure's height across the screen
    assert abs(view_frame(shape.points)[0] @ Y) > 0.99


def test_a_figure_lying_in_a_glb_is_drawn_with_y_up(tmp_path):
    _lying(_figure()).export(tmp_path / "lying.glb")
    shape = load(tmp_path / "lying.glb")
    assert np.ptp(shape.points, axis=0).argmax() == 0  # its longest axis is x
    frame = _frame_of(shape)
    assert np.allclose(frame[1], Y)
    assert abs(frame[2] @ Z) > 0.999  # still facing its torso (the feet tilt the principal axes by 0.4 degrees)


def test_a_figure_in_an_obj_has_no_up_and_is_drawn_as_before(tmp_path):
    mesh = _lying(_figure())
    mesh.export(tmp_path / "lying.obj")
    shape = load(tmp_path / "lying.obj")
    assert shape.up is None
    frame = _frame_of(shape)
    assert _is_frame(frame)
    assert np.array_equal(frame, view_frame(shape.points))  # faces play no part without an up axis
    assert abs(frame[0] @ X) > 0.99  # the principal axes: the longest across the screen
    parts_preview(shape.points, shape.faces, np.zeros(len(shape.points), int), tmp_path / "p.png", title="obj")
    assert (tmp_path / "p.png").stat().st_size > 0


@pytest.mark.parametrize("turn", [0.0, 0.5, 2.0])
def test_the_front_of_a_thin_wide_box_looks_at_its_large_face(turn):
    box = trimesh.creation.box(extents=[4.0, 3.0, 0.2])  # its large faces face +-z
    R = trimesh.transformations.rotation_matrix(turn, Y)[:3, :3]  # turned about the up axis
    points = box.vertices @ R.T
    normal = R @ Z
    for faces in (box.faces, None):  # a mesh: by the facing area; a cloud: the axis of least spread
        frame = view_frame(points, Y, faces=faces)
        assert _is_frame(frame)
        assert np.allclose(frame[1], Y)
        assert abs(frame[2] @ normal) > 1 - 1e-9, (turn, faces is None)


def test_the_front_is_the_side_an_open_surface_faces():
    box = trimesh.creation.box(extents=[4.0, 3.0, 1.0])
    back = box.faces[box.face_normals @ Z < -0.5]  # only its two triangles facing -z
    sheet = box.vertices[np.unique(back)]
    cloud = np.vstack([sheet, sheet + [0.0, 0.0, -0.1]])  # a cloud thin along z
    assert np.allclose(view_frame(box.vertices, Y, faces=back)[2], -Z)  # not the tie-break's +z
    assert np.allclose(view_frame(box.vertices, Y, faces=box.faces)[2], Z)  # closed: the tie-break
    assert np.allclose(np.abs(view_frame(cloud, Y)[2]), Z)


def test_the_frame_is_deterministic_and_follows_the_up_axis(tmp_path):
    mesh = _figure()
    p, f = mesh.vertices, mesh.faces
    first = view_frame(p, Y, faces=f)
    assert np.array_equal(first, view_frame(p, Y, faces=f))
    order = np.random.default_rng(0).permutation(len(p))  # the vertices and faces in another order
    rank = np.argsort(order)
    assert np.allclose(view_frame(p[order], Y, faces=rank[f][::-1]), first)
    # the same figure turned as a whole, its up axis with it: the same picture
    R = trimesh.transformations.rotation_matrix(0.7, [1.0, 2.0, 3.0])[:3, :3]
    turned = view_frame(p @ R.T, R @ Y, faces=f)
    assert np.allclose(turned[1], R @ Y)
    assert np.allclose(np.abs(turned[2] @ (R @ Z)), 1)
    # an up axis that is not a unit vector is one
    assert np.allclose(view_frame(p, 3 * Y, faces=f), first)


def test_shape_up_is_checked():
    points = np.random.default_rng(1).normal(size=(20, 3))
    assert Shape(points).up is None
    assert np.array_equal(Shape(points, up=[0, 0, 2]).up, Z)
    for bad in ([0, 0, 0], [1, 2], [np.nan, 1, 0], "up"):
        with pytest.raises(InputError, match="`up`"):
            Shape(points, up=bad)


def test_refine_and_pose_draw_the_saved_up_axis(tmp_path):
    """modes.npz keeps the file's up axis, so `refine` and `pose` draw a glb as `decompose` did."""
    from modalparts.cli import main
    from modalparts.export.state import load_state

    _figure().export(tmp_path / "figure.glb")
    _figure().export(tmp_path / "figure.obj")
    for name in ("figure.glb", "figure.obj"):
        out = tmp_path / name.replace(".", "_")
        assert main(["-q", "decompose", str(tmp_path / name), "-o", str(out), "--parts", "3"]) == 0
        up = load_state(out / "modes.npz")["up"]
        assert (up is None) == name.endswith(".obj")
        if up is not None:
            assert np.allclose(up, Y)
        assert main(["-q", "pose", str(out), "--rotate", "1:z:30"]) == 0
        assert (out / "posed.png").exists()


def test_up_given_on_the_command_line_stands_an_obj_figure_up(tmp_path):
    """An OBJ has no up axis, so its standing figure is drawn lying (its height across the screen);
    ``--up y`` says which axis is up: saved for `refine` and `pose`, drawn upwards, the parts the same."""
    from modalparts import decompose
    from modalparts.cli import main
    from modalparts.export.state import load_state

    _figure().export(tmp_path / "figure.obj")
    runs = {}
    for up in (None, "y", "-z"):
        out = tmp_path / f"out_{up}"
        assert main(["-q", "decompose", str(tmp_path / "figure.obj"), "-o", str(out), "--parts", "3",
                     *([f"--up={up}"] if up else [])]) == 0
        runs[up] = (load_state(out / "modes.npz")["up"], np.loadtxt(out / "labels.txt"))
    assert runs[None][0] is None
    assert np.allclose(runs["y"][0], Y) and np.allclose(runs["-z"][0], -Z)
    assert np.array_equal(runs["y"][1], runs[None][1]) and np.array_equal(runs["-z"][1], runs[None][1])
    shape = load(tmp_path / "figure.obj")
    assert abs(view_frame(shape.points)[0] @ Y) > 0.99  # without it: lying
    assert np.allclose(view_frame(shape.points, runs["y"][0], faces=shape.faces)[1], Y)
    # the Python API: decompose's `up` overrides the shape's
    assert np.allclose(decompose(shape, n_parts=2, rigging=False, up=(0, 0, 1)).shape.up, Z)


@pytest.mark.parametrize("bad", ["w", "xy", "+-y", ""])
def test_a_bad_up_is_one_line_and_exit_2(tmp_path, capsys, bad):
    from modalparts.cli import main

    _figure().export(tmp_path / "figure.obj")
    with pytest.raises(SystemExit) as exit_:
        main(["decompose", str(tmp_path / "figure.obj"), "-o", str(tmp_path / "o"), f"--up={bad}"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--up" in err[0] and "expected an axis" in err[0]
    assert not (tmp_path / "o").exists()
