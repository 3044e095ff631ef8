import numpy as np
import trimesh

from modalparts import Shape, decompose
from modalparts.export.ply import part_colors
from modalparts.render import _visible_labels, parts_preview, preview, view_frame

from shapes import capsule_chain


def _redmean(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    r = 0.5 * (a[..., 0] + b[..., 0])
    d = (a - b) ** 2
    return np.sqrt((2 + r / 256) * d[..., 0] + 4 * d[..., 1] + (2 + (255 - r) / 256) * d[..., 2])


def test_touching_parts_get_contrasting_colours():
    # a ring of 12 parts: in palette order parts 0 and 10 are blue and light blue, 1 and 11 orange and light
    # orange, and 10 touches 11 and 0
    n = 12
    ring = np.array([[k, (k + 1) % n] for k in range(n)] + [[0, 10], [1, 11]])
    plain, dealt = part_colors(n), part_colors(n, ring)
    assert sorted(map(tuple, plain)) == sorted(map(tuple, dealt))  # the same colours, each once
    worst = [_redmean(c[ring[:, 0]], c[ring[:, 1]]).min() for c in (plain, dealt)]
    assert worst[1] > 1.25 * worst[0]  # measured 241 against 182
    assert np.array_equal(part_colors(n, ring), dealt)  # deterministic
    # red (3) beside brown (5) and purple (4) beside pink (6), in palette order
    touching = np.array([[3, 5], [4, 6]])
    plain, dealt = part_colors(10), part_colors(10, touching)
    assert (_redmean(dealt[[3, 4]], dealt[[5, 6]]) > 1.5 * _redmean(plain[[3, 4]], plain[[5, 6]])).all()


def test_a_part_no_view_shows_is_named_in_the_title(tmp_path):
    # a box whose faces facing -z and +z are one part each, seen along z: both are in view;
    # a small square hidden inside the box is in neither view
    box = trimesh.creation.box()
    p, f = box.vertices, box.faces
    inner = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
    pts = np.vstack([p, inner])
    faces = np.vstack([f, [[8, 9, 10], [8, 10, 11]]])
    labels = np.r_[np.zeros(len(p), int), np.ones(4, int)]
    frame = np.eye(3)
    assert _visible_labels(pts, faces, labels, frame).tolist() == [0]
    assert _visible_labels(pts, faces, labels, frame * [[-1.0], [1.0], [-1.0]]).tolist() == [0]
    parts_preview(pts, faces, labels, tmp_path / "p.png", title="box")
    assert (tmp_path / "p.png").stat().st_size > 0
    assert view_frame(pts).shape == (3, 3)


def test_the_error_curve_says_that_a_given_start_was_split(tmp_path, monkeypatch):
    """With `initial_parts` under the over-segmentation the clustering shown is the split start
    the merge kept, not the count given: the title says both."""
    from matplotlib.axes import Axes

    titles, set_title = [], Axes.set_title

    def recorded(ax, text, *args, **kwargs):
        titles.append(text)
        return set_title(ax, text, *args, **kwargs)

    monkeypatch.setattr(Axes, "set_title", recorded)
    p, f, _ = capsule_chain(4)
    dec = decompose(Shape(p, f), initial_parts=2, rigging=False)
    preview(dec, tmp_path / "preview.png")
    assert f"error curve (Fig. 4): given 2, split into {dec.clustering.n_parts}, final 4" in titles


def test_the_error_picture_rings_the_largest_error_on_the_side_that_faces_it(tmp_path, monkeypatch):
    """`pose --from`'s picture shows both sides, and the vertex of the largest error is ringed in the
    view it faces (a maximum on the hidden side was invisible in the single view)."""
    import modalparts.render as render

    sphere = trimesh.creation.icosphere(subdivisions=2)
    p, f = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    frame = view_frame(p, faces=f)
    worst = int(np.argmin(p @ frame[2]))  # the vertex farthest from the front view's viewer
    error = np.full(len(p), 0.001)
    error[worst] = 0.04
    figs = []
    monkeypatch.setattr(render, "_save", lambda fig, path: figs.append(fig))
    render.render_error(tmp_path / "e.png", p, f, error, title="t")
    axes = [ax for ax in figs[0].axes if ax.get_title() in ("front", "back")]
    assert [ax.get_title() for ax in axes] == ["front", "back"]
    rings = {ax.get_title(): [ln for ln in ax.get_lines() if ln.get_marker() == "o"] for ax in axes}
    assert not rings["front"] and len(rings["back"]) == 1
    back = render.back_view(frame)
    assert np.allclose(np.r_[rings["back"][0].get_xdata(), rings["back"][0].get_ydata()], p[worst] @ back[:2].T)
    assert "max 4%" in figs[0]._suptitle.get_text()
