"""Pictures of what was computed (PNG, matplotlib, no screen needed).

``preview.png``: the parts, the local rigidity of Fig. 3, the error curve
and its knee score of Fig. 4, and a few modes of Fig. 2 (the shape displaced
along the mode, coloured by the displacement's magnitude). Views are
orthographic (:func:`view_frame`): with the file's up axis (glTF's +Y) drawn
upwards and the front seeing the most surface, else along the shape's
thinnest principal axis.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.figure  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import TriMesh  # noqa: E402
from matplotlib.ticker import FuncFormatter, NullFormatter  # noqa: E402
from matplotlib.tri import Triangulation  # noqa: E402

from .errors import InputError  # noqa: E402
from .export.ply import adjacent_parts, part_colors  # noqa: E402
from .rigging.skinning import joint_tree  # noqa: E402

__all__ = ["view_frame", "draw_shape", "preview", "parts_preview", "render_pose", "draw_bones"]

MAX_DRAWN_FACES = 60000
#: an input with more faces, or a cloud with more points, is drawn in the preview from its analysis
#: shape (a panel is ~400 pixels wide)
PREVIEW_FACES = 20000
PREVIEW_POINTS = 50000


def view_frame(points: np.ndarray, up=None, *, faces: np.ndarray | None = None) -> np.ndarray:
    """The frame of the "front" view (the "back" one is it turned about screen-y).

    Without `up`: the points' principal axes, the longest across the screen
    and the thinnest the depth, signs fixed by the world axes. With `up` (the
    file's up axis, :attr:`modalparts.Shape.up`): screen-y is `up`, and the
    depth is the one of the two horizontal principal axes of the points that
    the most surface faces (the larger ``sum_f area_f max(0, n_f . d)`` over
    both signs; without `faces` the one of least spread: the widest
    silhouette), turned to the side more surface faces (:func:`_front`).

    Parameters
    ----------
    points : (N, 3) float
    up : (3,) float or None, default=None
    faces : (F, 3) int or None, default=None
        Triangles of `points`, oriented outwards; used only with `up`.

    Returns
    -------
    (3, 3) float64
        Rows: screen-x, screen-y and depth (towards the viewer), right-handed.

    Examples
    --------
    >>> box = np.array([[x, y, z] for x in (0, 4) for y in (0, 9) for z in (0, 1)], float)
    >>> view_frame(box, up=(0, 1, 0)).round(6).tolist()
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    q = np.asarray(points, np.float64)
    q = q - q.mean(axis=0)
    if up is None:
        return _principal_frame(q)
    u = np.asarray(up, np.float64) / np.linalg.norm(up)
    # a basis (h1, h2) of the horizontal plane: h1 the world axis after up's largest component (+Z for +Y up)
    ref = np.roll(np.eye(3)[np.argmax(np.abs(u))], 1)
    h1 = ref - (ref @ u) * u
    h1 /= np.linalg.norm(h1)
    h2 = np.cross(u, h1)
    flat = q[:: max(1, len(q) // 20000)] @ np.stack([h1, h2]).T
    _, vec = np.linalg.eigh(flat.T @ flat)  # ascending spread
    axes = vec.T @ np.stack([h1, h2])  # (2, 3): the least spread axis first
    depth = _front(np.asarray(points, np.float64), faces, axes, h1, h2)
    return np.stack([np.cross(u, depth), u, depth])


def _principal_frame(q: np.ndarray) -> np.ndarray:
    """The view of a shape without an up axis: rows e1, e2 (the two largest
    principal axes of the centred points `q`) and their cross product."""
    _, _, vt = np.linalg.svd(q[:: max(1, len(q) // 20000)], full_matrices=False)
    e1, e2 = vt[0], vt[1]
    if e2 @ np.array([0.0, 1.0, 0.0]) < 0 and abs(e2[1]) >= abs(e2[2]):
        e2 = -e2
    elif abs(e2[2]) > abs(e2[1]) and e2[2] < 0:
        e2 = -e2
    if e1 @ np.array([1.0, 0.0, 0.0]) < 0:
        e1 = -e1
    return np.stack([e1, e2, np.cross(e1, e2)])


def _front(points, faces, axes, h1, h2) -> np.ndarray:
    """The view direction (towards the viewer) among ``±axes[0], ±axes[1]``
    (horizontal, the least spread first): the axis facing the most surface,
    and its sign to the side facing more of it (by more than 1%: a closed
    surface faces both alike). Ties go to the first axis, and the sign to
    positive along h1, then h2 (+Z first for +Y up: glTF's front)."""
    d = axes.copy()
    if faces is not None and len(faces):
        f = np.asarray(faces, np.int64)
        fn = np.cross(points[f[:, 1]] - points[f[:, 0]], points[f[:, 2]] - points[f[:, 0]])  # 2 area n
        along = fn @ d.T  # (F, 2)
        facing = np.stack([np.maximum(along, 0).sum(axis=0), np.maximum(-along, 0).sum(axis=0)])  # (+, -) x axis
        best = facing.max(axis=0)
        k = 1 if best[1] > best[0] * (1 + 1e-9) else 0
        plus, minus = facing[:, k]
        if max(plus, minus) > 1.01 * min(plus, minus):
            return d[k] if plus > minus else -d[k]
    else:
        k = 0
    c = np.array([d[k] @ h1, d[k] @ h2])
    sign = np.sign(c[0]) if abs(c[0]) > 1e-9 else np.sign(c[1])
    return d[k] * (sign or 1.0)


def draw_shape(ax, points, faces, colors, frame, *, title=None, point_size=None):
    """Draw a mesh (depth-sorted, shaded triangles) or a point cloud into `ax`."""
    P = points @ frame.T
    colors = np.asarray(colors, dtype=float)
    if colors.max() > 1.0:
        colors = colors / 255.0
    if faces is not None and len(faces) and len(faces) <= MAX_DRAWN_FACES:
        f = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
        tri = P[f]
        nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        shade = 0.35 + 0.65 * np.abs(nrm[:, 2]) / np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)
        fc = colors[f].mean(axis=1) * shade[:, None]
        order = np.argsort(tri[:, :, 2].mean(axis=1))
        ax.add_collection(_flat_triangles(tri[order, :, :2], np.clip(fc[order], 0, 1)), autolim=False)
        P = tri.reshape(-1, 3)  # the limits: a vertex in no face (a sentinel far away) is not drawn
    else:
        order = np.argsort(P[:, 2])
        # marker areas that cover a panel's silhouette (4000 / n was faint)
        s = point_size or max(0.5, min(12.0, 30000.0 / len(P)))
        ax.scatter(P[order, 0], P[order, 1], c=np.clip(colors[order], 0, 1), s=s, linewidths=0)
    pad = 0.03 * np.ptp(P[:, :2], axis=0).max()
    ax.set_xlim(P[:, 0].min() - pad, P[:, 0].max() + pad)
    ax.set_ylim(P[:, 1].min() - pad, P[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.axis("off")
    if title:
        ax.set_title(title, fontsize=10, y=1.0)  # a fixed place: no tight bbox of every axis


def _flat_triangles(tri: np.ndarray, colors: np.ndarray) -> TriMesh:
    """Triangles ``(F, 3, 2)`` in one flat colour each ``(F, 3)``, drawn in their order: one
    Gouraud mesh whose corners share their triangle's colour, drawn in one call (a
    PolyCollection makes a Path per triangle, most of a preview's time)."""
    xy = tri.reshape(-1, 2)
    mesh = TriMesh(Triangulation(xy[:, 0], xy[:, 1], np.arange(len(xy)).reshape(-1, 3)))
    mesh.set_facecolor(np.repeat(colors, 3, axis=0))
    return mesh


def _save(fig, path) -> None:
    """Write `fig` as PNG and close it; zlib level 3: about half the default's time, files 10% larger."""
    fig.savefig(path, pil_kwargs={"compress_level": 3})
    plt.close(fig)


def _scalar_colors(v, cmap="viridis"):
    v = np.asarray(v, float)
    lo, hi = np.quantile(v, [0.02, 0.98])
    return matplotlib.colormaps[cmap](np.clip((v - lo) / max(hi - lo, 1e-300), 0, 1))[:, :3]


def preview(dec, path, *, n_show_modes: int = 4) -> None:
    """Write the preview PNG of a :class:`~modalparts.Decomposition`."""
    shape, prep = dec.shape, dec.prepared
    # without an up axis the analysis points' frame (as before); with one the input's oriented faces pick the front
    frame = view_frame(prep.points) if shape.up is None else view_frame(shape.points, shape.up, faces=shape.faces)
    rows = 2 + (dec.boundary is not None) + (dec.skeleton is not None)
    fig = plt.figure(figsize=(16, 9 + 4 * (rows - 2)), dpi=100)
    # fixed margins: matplotlib's tight layout measures every title and tick first (a third of the time)
    gs = fig.add_gridspec(rows, 4, height_ratios=[1.25, 1, 1, 1][:rows], left=0.01, right=0.955, bottom=0.01,
                          top=0.97, wspace=0.18, hspace=0.16)
    colors = part_colors(dec.n_parts, adjacent_parts(dec.point_labels, dec.weights))
    if shape.faces is not None:
        big = len(shape.faces) > PREVIEW_FACES and prep.faces is not None
    else:
        # a cloud's analysed points where it has more (stray points far off would shrink the panels)
        big = len(shape.points) > PREVIEW_POINTS or len(prep.points) < len(shape.points)
    pts, faces, lab = (prep.points, prep.faces, dec.point_labels) if big else (shape.points, shape.faces, dec.labels)
    _both_sides(fig, [gs[0, 0], gs[0, 1]], pts, faces, lab, colors, frame, f"{shape.name}: {dec.n_parts} parts")

    ax = fig.add_subplot(gs[0, 2])
    rig = np.log10(np.maximum(dec.rigidity, 1e-300))
    draw_shape(ax, prep.points, prep.faces, _scalar_colors(-rig, "RdYlBu_r"), frame)
    ax.set_title("local rigidity (Fig. 3): red = rigid", fontsize=10, y=1.0)

    ax = fig.add_subplot(gs[0, 3])
    # a file of several pieces: the error curve and the modes are its largest piece's (by area)
    main = dec.pieces[0] if dec.pieces else dec
    of = f" (largest of {len(dec.pieces)} pieces)" if dec.pieces else ""
    c = main.clustering
    ax.semilogy(c.counts, c.peak_error, "o-", color="C0", ms=3)
    # plain "1e-2" decade labels: the default's mathtext parser costs 0.1 s to set up
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"1e{np.log10(v):.0f}"))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.axvline(c.n_parts, color="C3", lw=1, ls="--")
    ax.set_xlabel("parts")
    ax.set_ylabel("local error (99th percentile)", color="C0")
    ax2 = ax.twinx()
    ax2.plot(c.counts, c.curvature, "s-", color="C1", ms=3)
    ax2.set_ylabel("knee score of log error", color="C1")
    final = "" if main.n_parts == c.n_parts else f", final {main.n_parts}"
    given = dec.parameters.get("initial_parts")
    start = given or dec.parameters.get("n_parts")
    support = dec.parameters.get("count") == "support"
    how = "given" if start is not None else ("over-segmented into" if support else "chosen")
    if support and given not in (None, c.n_parts):  # the start kept: a split of the one given, or one above it
        how = f"given {given}, {'split into' if c.n_parts > max(c.counts) else 'kept'}"
    ax.set_title(f"error curve (Fig. 4): {how} {c.n_parts}{final}{of}", fontsize=10, y=1.0)

    m, mp_ = main.modes, main.prepared
    diag = float(np.linalg.norm(np.ptp(mp_.points, axis=0)))
    # the three lowest modes and one from the middle of the spectrum
    show = list(range(min(3, m.n_modes)))
    if m.n_modes > 3:
        show.append(m.n_modes // 3)
    for col, k in enumerate(show[:n_show_modes]):
        ax = fig.add_subplot(gs[1, col])
        v = m.field(k)
        mag = np.linalg.norm(v, axis=1)
        disp = mp_.points + v * (0.08 * diag / max(mag.max(), 1e-300))
        draw_shape(ax, disp, mp_.faces, _scalar_colors(mag, "magma"), frame)
        where = " of the largest piece" if dec.pieces else " (Fig. 2)"
        ax.set_title(f"mode {k + 1}{where}: lambda={m.values[k]:.3g}, a={main.articulation[k]:.2f}", fontsize=9, y=1.0)
    if dec.boundary is not None:
        _boundary_row(fig, gs, dec, frame)
    if dec.skeleton is not None:
        _rig_row(fig, gs[rows - 1, :], dec, frame, big)
    _save(fig, path)


def _boundary_row(fig, gs, dec, frame):
    """Fig. 5: the initial parts, their kernels and supports, the optimized parts."""
    prep, sup = dec.prepared, dec.boundary["supports"]
    n0 = int(dec.clustering.labels.max()) + 1
    c0 = part_colors(max(n0, dec.n_parts)) / 255.0
    ax = fig.add_subplot(gs[2, 0])
    draw_shape(ax, prep.points, prep.faces, c0[dec.clustering.labels], frame, title="initial parts (Sec. 5)")
    ax = fig.add_subplot(gs[2, 1])
    col = np.full((len(prep.points), 3), 0.93)
    col[sup.support.sum(axis=1) >= 2] = 0.55  # where supports overlap: the patch groups' ground
    k = sup.kernel >= 0
    col[k] = c0[sup.kernel[k]]
    draw_shape(ax, prep.points, prep.faces, col, frame, title="kernels (colour), support overlaps (grey), Fig. 5")
    ax = fig.add_subplot(gs[2, 2])
    merged = "the merge" if dec.parameters.get("count") == "support" else "the hierarchy (Sec. 6.3)"
    steps = ([merged] if dec.hierarchy else []) + \
        (["creases"] if "creases" in dec.timings else [])
    what = f"\nthen {' and '.join(steps)}" if steps else ""
    final = part_colors(dec.n_parts, adjacent_parts(dec.point_labels, dec.weights)) / 255.0  # as the top row
    draw_shape(ax, prep.points, prep.faces, final[dec.point_labels], frame,
               title=f"after boundary optimization: {len(dec.boundary['groups'])} groups{what}")


def _rig_row(fig, spec, dec, frame, big):
    """Sec. 7: the skeleton over the parts, the association weights as blended part colours, and where
    they blend (the largest weight of each vertex)."""
    sub = spec.subgridspec(1, 3)
    shape = dec.shape
    colors = part_colors(dec.n_parts, adjacent_parts(dec.point_labels, dec.weights)) / 255.0
    if big:  # as the top row: the analysis points stand in for a huge mesh
        pts, faces = dec.prepared.points, dec.prepared.faces
        w = dec.skin_weights[np.unique(dec.prepared.vertex_map, return_index=True)[1]]
        lab = dec.point_labels
    else:
        pts, faces, w, lab = shape.points, shape.faces, dec.skin_weights, dec.labels
    tree = joint_tree(dec.skeleton.as_dict())
    ax = fig.add_subplot(sub[0, 0])
    roots = ", ".join(tree.names[r] for r in tree.roots)
    draw_shape(ax, pts, faces, 0.55 + 0.45 * colors[lab], frame,
               title=f"skeleton (Sec. 7.2): {len(tree.parents)} bones, root{'s' * (len(tree.roots) > 1)} {roots}")
    draw_bones(ax, tree, None, frame)
    ax = fig.add_subplot(sub[0, 1])
    # a limb root's bone takes its part's colour, darkened, so that it shows where it blends
    part_of = dec.skeleton.part_of
    shade = np.full((len(part_of), 1), 0.6)
    shade[dec.skeleton.own_joints] = 1.0
    joint_colors = colors[part_of] * shade
    draw_shape(ax, pts, faces, np.clip(w @ joint_colors, 0, 1), frame, title="association weights (Sec. 7.1), blended")
    ax = fig.add_subplot(sub[0, 2])
    # a fixed range: with nearly every weight 1 the quantiles' range was empty and all dark
    largest = matplotlib.colormaps["viridis"](np.clip((w.max(axis=1) - 0.5) / 0.5, 0, 1))[:, :3]
    draw_shape(ax, pts, faces, largest, frame, title="largest weight per vertex (yellow 1, dark 0.5 or less: shared)")


def parts_preview(points, faces, labels, path, *, title="", adjacent=None, up=None) -> None:
    """A picture of a labelling alone, from both sides (used after `refine`); `adjacent`: the
    pairs of touching parts that deal the colours (:func:`modalparts.export.ply.part_colors`;
    by default those of the faces); `up`: the file's up axis (:func:`view_frame`)."""
    n = int(labels.max()) + 1
    if adjacent is None and faces is not None and len(faces):
        e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        adjacent = np.unique(np.sort(labels[e], axis=1), axis=0)
    colors = part_colors(n, adjacent)
    drawn = faces if faces is not None and len(faces) <= MAX_DRAWN_FACES else None
    fig = plt.figure(figsize=(14, 6), dpi=100)
    gs = fig.add_gridspec(1, 2, left=0.01, right=0.99, bottom=0.01, top=0.93, wspace=0.05)
    frame = view_frame(points, up, faces=faces)
    _both_sides(fig, [gs[0, 0], gs[0, 1]], points, drawn, labels, colors, frame, f"{title}: {n} parts")
    _save(fig, path)


def back_view(frame: np.ndarray) -> np.ndarray:
    """The view from behind: `frame` turned half a turn about its screen-y axis."""
    return frame * np.array([[-1.0], [1.0], [-1.0]])


def _both_sides(fig, specs, points, faces, labels, colors, frame, title) -> None:
    """The parts from the front and from the back (turned about screen-y); the
    title names the parts that neither view shows (a flat cap under a figure)."""
    back = back_view(frame)
    seen = set()
    for fr in (frame, back):
        seen |= set(_visible_labels(points, faces, labels, fr).tolist())
    hidden = sorted(set(range(len(colors))) - seen)
    note = ""
    if hidden:
        note = f"; part{'s' if len(hidden) > 1 else ''} {', '.join(map(str, hidden))} not in view"
    for spec, fr, side in zip(specs, (frame, back), ("front", "back"), strict=True):
        ax = fig.add_subplot(spec)
        draw_shape(ax, points, faces, colors[labels], fr)
        ax.set_title(f"{title} ({side}{note})", fontsize=11, y=1.0)


def _visible_labels(points, faces, labels, frame, *, pixels: int = 200) -> np.ndarray:
    """The labels drawn on top somewhere in a view along `frame`'s depth axis: the
    view drawn as a panel is (depth-sorted), each label in a colour of its own,
    without antialiasing, on a `pixels`-wide raster, and the colours read back."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    P = points @ frame.T
    ids = np.arange(int(labels.max()) + 1) + 1  # one colour per label, 0 left for the background
    code = np.stack([ids % 256, ids // 256 % 256, np.zeros_like(ids)], axis=1) / 255.0
    fig = matplotlib.figure.Figure(figsize=(pixels / 100, pixels / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    if faces is not None and len(faces):
        tri = P[faces]
        order = np.argsort(tri[:, :, 2].mean(axis=1))
        ax.add_collection(_flat_triangles(tri[order, :, :2], code[labels[faces[order, 0]]]), autolim=False)
        P = tri.reshape(-1, 3)  # as drawn (draw_shape)
    else:
        order = np.argsort(P[:, 2])
        ax.scatter(P[order, 0], P[order, 1], c=code[labels[order]], s=4.0, linewidths=0, antialiased=False)
    ax.set_xlim(P[:, 0].min(), P[:, 0].max())
    ax.set_ylim(P[:, 1].min(), P[:, 1].max())
    ax.set_aspect("equal")
    ax.axis("off")
    canvas.draw()
    rgb = np.asarray(canvas.buffer_rgba())[..., :3].reshape(-1, 3).astype(np.int64)
    rgb = rgb[rgb[:, 2] == 0]  # the white background has blue
    seen = np.unique(rgb[:, 0] + 256 * rgb[:, 1]) - 1
    return seen[(seen >= 0) & (seen <= labels.max())]


def render_pose(path, vertices, faces, labels, rest_vertices=None, *, skeleton=None, transforms=None,
                title: str = "", up=None) -> None:
    """Write a PNG of a posed shape, parts coloured, beside its rest pose.

    Parameters
    ----------
    path : str or path-like
        Where the PNG goes.
    vertices : (N, 3) float
        Posed positions.
    faces : (F, 3) int or None
        Triangles; None (or more than ``render.MAX_DRAWN_FACES``) draws points.
    labels : (N,) int
        Part of each vertex (colours as in ``parts.ply``).
    rest_vertices : (N, 3) float, default=None
        When given, the rest pose is drawn on the left, seen from the same side.
    skeleton : dict, default=None
        When given, its bones are drawn over the shapes (posed with `transforms`
        on the posed side).
    transforms : (J, 4, 4) float, default=None
        The joints' transforms of the pose; identity when None.
    title : str, default=""
        Prefix of the panels' titles.
    up : (3,) float or None, default=None
        The file's up axis, drawn upwards (:func:`view_frame`).
    """
    V = np.asarray(vertices, dtype=np.float64)
    lab = np.asarray(labels, dtype=np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or lab.shape != (len(V),) or (lab.size and lab.min() < 0):
        raise InputError(f"`vertices` (N, 3) and `labels` (N,) >= 0 expected, shapes are {V.shape} and {lab.shape}")
    if rest_vertices is not None and np.shape(rest_vertices) != V.shape:
        raise InputError(f"`rest_vertices` should have shape {V.shape}, shape is {np.shape(rest_vertices)}")
    colors = part_colors(int(lab.max()) + 1)[lab]
    panels = [(V, "posed", transforms)]
    if rest_vertices is not None:
        panels.insert(0, (np.asarray(rest_vertices, dtype=np.float64), "rest", None))
    frame = view_frame(panels[0][0], up, faces=faces)
    tree = joint_tree(skeleton) if skeleton is not None else None
    fig, axes = plt.subplots(1, len(panels), figsize=(7 * len(panels), 6.5), dpi=100, squeeze=False)
    for ax, (pts, side, A) in zip(axes[0], panels, strict=True):
        draw_shape(ax, pts, faces, colors, frame, title=f"{title}{': ' if title else ''}{side}")
        if tree is not None:
            draw_bones(ax, tree, A, frame)
    fig.tight_layout()
    _save(fig, path)


def render_error(path, points, faces, error, *, title: str, up=None) -> None:
    """Write a PNG of a fitted pose coloured by the error per vertex (`error` ``(N,)``,
    a share of the diagonal), from the front and from the back, with a colour bar. The
    vertex of the largest error is ringed in the view that shows it (by depth, the side
    it faces), so the maximum the title reports can be found; `up` as in :func:`view_frame`."""
    from matplotlib.colors import Normalize

    norm = Normalize(0.0, max(float(error.max()), 1e-12))
    colors = matplotlib.colormaps["viridis"](norm(error))[:, :3]
    frame = view_frame(points, up, faces=faces)
    back = back_view(frame)
    worst = int(np.argmax(error))
    # the worst vertex is ringed where it is nearer the viewer than the shape's middle depth
    facing = [float((points[worst] - points.mean(axis=0)) @ fr[2]) for fr in (frame, back)]
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), dpi=100)
    for ax, fr, side, depth in zip(axes, (frame, back), ("front", "back"), facing, strict=True):
        draw_shape(ax, points, faces, colors, fr, title=side)
        if depth >= max(facing):
            x, y = points[worst] @ fr[:2].T
            ax.plot([x], [y], "o", ms=14, mfc="none", mec="r", mew=2.0, zorder=7)
    fig.suptitle(f"{title}: error mean {100 * error.mean():.3g}%, max {100 * error.max():.3g}% of the diagonal "
                 "(red ring)", fontsize=11)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=list(axes), shrink=0.7, label="error / diagonal")
    _save(fig, path)


def draw_bones(ax, tree, A, frame) -> None:
    """Draw the bones (parent head to head, leaf head to tail) of `tree`
    (:class:`modalparts.rigging.skinning.JointTree`) moved by transforms `A` (or at rest)."""
    J = len(tree.parents)
    A = np.broadcast_to(np.eye(4), (J, 4, 4)) if A is None else np.asarray(A, dtype=np.float64)
    # a joint's head moves with its own transform (it is the rotation's fixed point), its tail too
    heads = np.einsum("jab,jb->ja", A[:, :3, :3], tree.heads) + A[:, :3, 3]
    tails = np.einsum("jab,jb->ja", A[:, :3, :3], tree.tails) + A[:, :3, 3]
    has_child = np.zeros(J, bool)
    has_child[tree.parents[tree.parents >= 0]] = True
    kids = np.flatnonzero(tree.parents >= 0)
    segs = [(heads[tree.parents[k]], heads[k]) for k in kids]
    segs += [(heads[k], tails[k]) for k in np.flatnonzero(~has_child)]
    for a, b in segs:
        s = np.stack([a, b]) @ frame[:2].T
        ax.plot(s[:, 0], s[:, 1], "-", color="k", lw=1.5, zorder=5)
    h = heads @ frame[:2].T
    ax.plot(h[:, 0], h[:, 1], "o", ms=4, mfc="w", mec="k", zorder=6)
