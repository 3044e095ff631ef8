"""Robustness (the paper's Fig. 7 and more): perturb a model, decompose again, compare with the clean result.

    python benchmarks/robustness.py [--data ../shared/data] [--models horse 1 81 201] [--out OUT]
                                    [--markdown PATH] [--perturbations NAME ...] [--seed 0] [--batch [--jobs N]]
                                    [--[no-]hierarchy] [--[no-]creases]

Models: ``horse`` (or any ``NAME`` with ``DATA/poses/NAME/1.obj``), a PSB id (``DATA/psb-dev/off/<id>.off``,
scored against its human segmentations too) or a path to a mesh file. Default: the horse and PSB 1, 81, 201.

Perturbations (all seeded by ``--seed``; sizes relative to the bounding-box diagonal ``d``):

- ``noise-0.5``, ``noise-1``, ``noise-2``: Gaussian displacement along the trimesh vertex normals, std
  0.5%, 1%, 2% of ``d``; same vertices, labels compared vertex by vertex.
- ``holes``: 5 random vertices; every vertex within a geodesic (mesh-edge) distance of 2% of ``d`` of one
  of them is removed with its faces; labels compared on the remaining vertices.
- ``resample``: the half of the faces beyond the median along the longest principal axis is subdivided
  once (1-to-4, 4x denser), faces on the border are split in 2 or 3 so the mesh stays conforming (no
  T-junctions); labels carried to the clean vertices by nearest point.
- ``remesh``: quadric simplification to half the vertices with ``fast_simplification``
  (``pip install fast-simplification``); nearest point. ``remesh-subdivide`` (not run by default):
  every face subdivided once.
- ``rigid``: a random rotation, a scale in [1/3, 1/2] or [2, 3] and a translation; labels must agree almost
  exactly.
- ``pose``: the next pose of the same shape (models from ``DATA/poses/NAME``, identical connectivity);
  vertex by vertex.
- ``cloud``: as many points as the mesh has vertices, sampled evenly from the surface
  (``trimesh.sample.sample_surface_even``), no faces; labels carried to the clean vertices by nearest
  sample. For PSB models also to the faces (``modalparts.pipeline.face_labels_from_vertices``) and scored
  against the humans next to the mesh result. ``cloud-vertices`` (not run by default): the mesh's own
  vertices without faces.

Each score is 1 - Rand index (``modalparts.evaluation.metrics.rand_distance``) against the clean result over the
clean vertices that are compared (part ids are arbitrary; the index does not depend on them). Printed:
the table (model x perturbation: 1 - RI, parts clean/perturbed, seconds of the decomposition), the
point-cloud PSB table and the targets of issues 3 and 5; written: ``OUT/robustness_<model>.png`` (a
Fig. 7 grid: every perturbed shape coloured by its parts, matched to the clean colours) and, with
``--markdown``, the same tables as Markdown.

``--batch`` makes every clean and perturbed shape first, writes each to ``OUT/batch-inputs/`` (a mesh as an
OFF file of 17 significant digits, a cloud as .npy: ``modalparts.load`` reads back the same arrays) and
decomposes them all through ``modalparts.batch`` on a local Dask cluster of ``--jobs`` workers (results in
``OUT/batch/<model>-<perturbation>/``), then scores them as without it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import trimesh  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402
from scipy.sparse import csgraph  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

import modalparts as mp  # noqa: E402
from modalparts.export import part_colors  # noqa: E402
from modalparts.evaluation.metrics import rand_distance  # noqa: E402
from modalparts.pipeline import face_labels_from_vertices  # noqa: E402
from modalparts.render import draw_shape, view_frame  # noqa: E402

from options import add_flags, given  # noqa: E402

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
DEFAULT_MODELS = ("horse", "1", "81", "201")
PERTURBATIONS = ("noise-0.5", "noise-1", "noise-2", "holes", "resample", "remesh", "rigid", "pose", "cloud",
                 "remesh-subdivide", "cloud-vertices")
DEFAULT_PERTURBATIONS = PERTURBATIONS[:9]
# (issue, bound) on 1 - RI against the clean result; the point cloud's own target is on the PSB score
TARGETS = {"noise-1": 0.08, "holes": 0.08, "resample": 0.08, "pose": 0.08, "rigid": 0.01}
CLOUD_PSB_TARGET = 0.03


def say(text: str) -> None:
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


@dataclass
class Model:
    name: str
    path: Path
    shape: mp.Shape
    humans: list = field(default_factory=list)  # PSB human face segmentations
    other_pose: Path | None = None


@dataclass
class Perturbed:
    """A perturbed shape and how its labels reach the clean vertices.

    ``kept[j]`` is the clean vertex that perturbed vertex ``j`` is (same point, moved); ``None``: carry
    the labels by nearest point (clean vertex -> nearest perturbed point).
    """

    shape: mp.Shape
    kept: np.ndarray | None
    note: str = ""


@dataclass
class Row:
    model: str
    name: str
    score: float
    compared: int
    parts_clean: int
    parts: int
    seconds: float
    note: str
    dec: object = None
    carried: np.ndarray | None = None  # perturbed labels on the compared clean vertices
    compared_idx: np.ndarray | None = None


def load_model(data: Path, token: str) -> Model:
    pose_dir = data / "poses" / token
    if (pose_dir / "1.obj").exists():
        poses = sorted(pose_dir.glob("*.obj"), key=lambda p: int(p.stem) if p.stem.isdigit() else 10**9)
        return Model(token, poses[0], mp.load(poses[0]), other_pose=poses[1] if len(poses) > 1 else None)
    if token.isdigit():
        path = data / "psb-dev" / "off" / f"{token}.off"
        if not path.exists():
            raise SystemExit(f"robustness.py: no {path}")
        humans = [np.loadtxt(p, dtype=np.int64, ndmin=1)
                  for p in sorted((data / "psb-dev" / "seg" / token).glob("*.seg"))]
        return Model(f"psb{token}", path, mp.load(path), humans=humans)
    path = Path(token)
    if not path.exists():
        raise SystemExit(f"robustness.py: {token!r} is neither a pose folder, a PSB id nor a mesh file")
    return Model(path.stem, path, mp.load(path))


def diagonal(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.ptp(points, axis=0)))


def tri(shape: mp.Shape) -> trimesh.Trimesh:
    return trimesh.Trimesh(shape.points, shape.faces, process=False)


# ---------------------------------------------------------------- perturbations


def noise(fraction: float) -> Callable:
    def run(model: Model, rng: np.random.Generator) -> Perturbed:
        s = model.shape
        n = tri(s).vertex_normals
        eps = rng.normal(0.0, fraction * diagonal(s.points), size=len(s.points))
        return Perturbed(mp.Shape(s.points + eps[:, None] * n, s.faces, name=s.name),
                         np.arange(len(s.points)), f"std {100 * fraction:g}% of d")
    return run


def holes(model: Model, rng: np.random.Generator, *, count: int = 5, radius: float = 0.02) -> Perturbed:
    s = model.shape
    n = len(s.points)
    e = np.concatenate([s.faces[:, [0, 1]], s.faces[:, [1, 2]], s.faces[:, [2, 0]]])
    length = np.linalg.norm(s.points[e[:, 0]] - s.points[e[:, 1]], axis=1)
    G = sp.coo_matrix((length, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    centres = rng.choice(n, size=count, replace=False)
    r = radius * diagonal(s.points)
    dist = csgraph.dijkstra(G, directed=False, indices=centres, limit=r, min_only=True)
    gone = dist <= r
    faces = s.faces[~gone[s.faces].any(axis=1)]
    kept = np.unique(faces)
    remap = np.full(n, -1, dtype=np.int64)
    remap[kept] = np.arange(len(kept))
    return Perturbed(mp.Shape(s.points[kept], remap[faces], name=s.name), kept,
                     f"{count} holes, {len(s.faces) - len(faces)} faces, {n - len(kept)} vertices removed")


def refine_faces(points: np.ndarray, faces: np.ndarray, selected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1-to-4 subdivision of the selected faces, conforming: a face with 1 or 2 split edges is cut into
    2 or 3 triangles, one with 3 into 4. Returns the new points (the old ones first) and faces."""
    n = len(points)
    edges = np.sort(faces[:, [[0, 1], [1, 2], [2, 0]]], axis=2)  # (F, 3, 2): edge k = (v_k, v_k+1)
    key = edges[..., 0] * n + edges[..., 1]
    split = np.unique(key[selected])
    is_split = np.isin(key, split)
    mid = n + np.searchsorted(split, key)  # meaningful where is_split
    new_points = np.concatenate([points, 0.5 * (points[split // n] + points[split % n])])
    ns = is_split.sum(axis=1)
    out = [faces[ns == 0]]
    f3, m3 = faces[ns == 3], mid[ns == 3]
    a, b, c, m0, m1, m2 = f3[:, 0], f3[:, 1], f3[:, 2], m3[:, 0], m3[:, 1], m3[:, 2]
    out += [np.stack(t, axis=1) for t in ((a, m0, m2), (m0, b, m1), (m2, m1, c), (m0, m1, m2))]
    F = np.arange(len(faces))[:, None]
    for count, patterns in ((1, "one"), (2, "two")):
        idx = np.flatnonzero(ns == count)
        if not len(idx):
            continue
        flag = is_split[idx]
        # roll each face so its pattern starts at edge 0: one split edge -> it is edge 0;
        # two -> the unsplit one is edge 2
        r = np.argmax(flag, axis=1) if patterns == "one" else (np.argmin(flag, axis=1) + 1) % 3
        order = (np.arange(3)[None, :] + r[:, None]) % 3
        f = faces[F[idx], order]
        m = mid[F[idx], order]
        a, b, c, m0, m1 = f[:, 0], f[:, 1], f[:, 2], m[:, 0], m[:, 1]
        if patterns == "one":
            out += [np.stack((a, m0, c), axis=1), np.stack((m0, b, c), axis=1)]
        else:
            out += [np.stack(t, axis=1) for t in ((m0, b, m1), (a, m0, m1), (a, m1, c))]
    return new_points, np.concatenate(out).astype(np.int64)


def resample(model: Model, rng: np.random.Generator) -> Perturbed:
    s = model.shape
    axis = view_frame(s.points)[0]
    h = s.points[s.faces].mean(axis=1) @ axis
    points, faces = refine_faces(s.points, s.faces, h > np.median(h))
    return Perturbed(mp.Shape(points, faces, name=s.name), None,
                     f"{len(s.points)} -> {len(points)} vertices, one half 4x denser")


def remesh(model: Model, rng: np.random.Generator) -> Perturbed:
    try:
        import fast_simplification
    except ImportError as exc:
        raise SystemExit("robustness.py: `remesh` needs fast_simplification (pip install fast-simplification)") \
            from exc
    s = model.shape
    points, faces = fast_simplification.simplify(s.points, s.faces, target_reduction=0.5)
    return Perturbed(mp.Shape(np.asarray(points, np.float64), np.asarray(faces, np.int64), name=s.name), None,
                     f"quadric simplification: {len(s.points)} -> {len(points)} vertices")


def remesh_subdivide(model: Model, rng: np.random.Generator) -> Perturbed:
    s = model.shape
    points, faces = refine_faces(s.points, s.faces, np.ones(len(s.faces), dtype=bool))
    return Perturbed(mp.Shape(points, faces, name=s.name), None,
                     f"all faces subdivided: {len(s.points)} -> {len(points)} vertices")


def rigid(model: Model, rng: np.random.Generator) -> Perturbed:
    s = model.shape
    R = Rotation.random(random_state=rng).as_matrix()
    # a scale clearly away from 1: in [1/3, 1/2] or [2, 3]
    scale = float(np.exp(rng.choice([-1.0, 1.0]) * rng.uniform(np.log(2.0), np.log(3.0))))
    t = rng.normal(size=3) * diagonal(s.points)
    return Perturbed(mp.Shape(scale * s.points @ R.T + t, s.faces, name=s.name), np.arange(len(s.points)),
                     f"random rotation, scale {scale:.2f}, translation")


def pose(model: Model, rng: np.random.Generator) -> Perturbed | None:
    if model.other_pose is None:
        return None
    other = mp.load(model.other_pose)
    if len(other.points) != len(model.shape.points):
        return None
    return Perturbed(other, np.arange(len(other.points)), f"pose {model.path.stem} vs {model.other_pose.stem}")


def cloud(model: Model, rng: np.random.Generator) -> Perturbed:
    s = model.shape
    points, _ = trimesh.sample.sample_surface_even(tri(s), len(s.points), seed=rng)
    return Perturbed(mp.Shape(np.asarray(points, np.float64), None, name=s.name), None,
                     f"{len(points)} surface samples, no faces")


def cloud_vertices(model: Model, rng: np.random.Generator) -> Perturbed:
    s = model.shape
    return Perturbed(mp.Shape(s.points, None, name=s.name), np.arange(len(s.points)), "the vertices, no faces")


MAKERS = {
    "noise-0.5": noise(0.005), "noise-1": noise(0.01), "noise-2": noise(0.02), "holes": holes,
    "resample": resample, "remesh": remesh, "rigid": rigid, "pose": pose, "cloud": cloud,
    "remesh-subdivide": remesh_subdivide, "cloud-vertices": cloud_vertices,
}

# ---------------------------------------------------------------- scoring


def carry(model: Model, p: Perturbed, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The compared clean vertices and the perturbed labels on them."""
    if p.kept is not None:
        return p.kept, labels
    _, nn = cKDTree(p.shape.points).query(model.shape.points)
    return np.arange(len(model.shape.points)), labels[nn]


def psb_score(face_labels: np.ndarray, humans: list) -> float:
    return float(np.mean([rand_distance(face_labels, h) for h in humans]))


OPTIONS: dict = {}  # decompose's options given on the command line (the others take decompose's defaults)
FIXED = {"rng": 0, "refine": True, "rigging": False}  # the benchmark's own


def decompose(shape: mp.Shape):
    t = time.perf_counter()
    dec = mp.decompose(shape, **FIXED, **OPTIONS)
    return dec, time.perf_counter() - t


@dataclass
class Batched:
    """A decomposition run through ``modalparts.batch``, read back from its folder: what the scores and the
    pictures use of a ``Decomposition`` (`shape` is the one written)."""

    shape: mp.Shape
    labels: np.ndarray
    face_labels: np.ndarray | None
    n_parts: int
    seconds: float  # the summary's decompose total


def write_input(shape: mp.Shape, path: Path) -> Path:
    """`shape` written to `path` (its suffix replaced) so that ``modalparts.load`` reads back the same arrays:
    a mesh as OFF with 17 significant digits, a cloud as .npy."""
    if shape.faces is None:
        path = path.with_name(path.name + ".npy")
        np.save(path, shape.points)
        return path
    path = path.with_name(path.name + ".off")
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(shape.points)} {len(shape.faces)} 0\n")
        np.savetxt(fh, shape.points, fmt="%.17g")
        np.savetxt(fh, np.column_stack([np.full(len(shape.faces), 3), shape.faces]), fmt="%d")
    return path


def batch_decompose(client, shapes: dict[str, mp.Shape], out: Path, **options) -> dict[str, Batched]:
    """Decompose `shapes` (name -> shape) through ``modalparts.batch`` on the Dask `client`, with `options`
    (decompose's keywords): each shape written to ``<out>-inputs/<name>.off|.npy``, its result to
    ``out/<name>/``. Exits with the errors if any input failed."""
    from modalparts.batch import batch

    inputs = out.with_name(out.name + "-inputs")
    inputs.mkdir(parents=True, exist_ok=True)
    paths = [write_input(shape, inputs / name) for name, shape in shapes.items()]
    rows = batch([str(p) for p in paths], out, client=client, preview=False, **options)
    failed = [f"{name}: {r['error']}" for name, r in zip(shapes, rows, strict=True) if r["status"] != "ok"]
    if failed:
        raise SystemExit("the batch failed on " + "; ".join(failed))
    done = {}
    for (name, shape), row in zip(shapes.items(), rows, strict=True):
        folder = out / row["output"]
        seg = folder / "faces.seg"
        done[name] = Batched(shape, np.loadtxt(folder / "labels.txt", dtype=np.int64, ndmin=1),
                             np.loadtxt(seg, dtype=np.int64, ndmin=1) if seg.exists() else None, int(row["parts"]),
                             json.loads((folder / "summary.json").read_text())["timings"]["total"])
    return done


def perturb(model: Model, names: list[str], seed: int) -> list[tuple[str, Perturbed]]:
    """The perturbed shapes of `model` (those that apply), each seeded by `seed` and its name."""
    made = []
    for name in names:
        p = MAKERS[name](model, np.random.default_rng([seed, PERTURBATIONS.index(name)]))
        if p is None:
            say(f"[{model.name}] {name}: not applicable, skipped")
        else:
            made.append((name, p))
    return made


def decompose_batch(models: list[Model], made: dict[str, list], out: Path, jobs: int) -> dict[str, dict]:
    """Every clean and perturbed shape of `models` through ``modalparts.batch`` on a local cluster of `jobs`
    workers: model name -> {"clean" or a perturbation: (decomposition, seconds)}."""
    from modalparts.batch import local_client

    shapes = {}
    for m in models:
        shapes[f"{m.name}-clean"] = m.shape
        shapes.update({f"{m.name}-{name}": p.shape for name, p in made[m.name]})
    say(f"batch: {len(shapes)} decompositions on {jobs} worker(s) ...")
    with local_client(jobs) as client:
        done = batch_decompose(client, shapes, out, **FIXED, **OPTIONS)
    return {m.name: {name: (done[f"{m.name}-{name}"], done[f"{m.name}-{name}"].seconds)
                     for name in ["clean", *(n for n, _ in made[m.name])]} for m in models}


def run_model(model: Model, made: list[tuple[str, Perturbed]],
              decomposed: dict | None = None) -> tuple[list[Row], dict | None]:
    """Score the perturbed shapes `made` of `model` against its clean result. `decomposed`: "clean" and each
    perturbation's name -> (decomposition, seconds), made beforehand (``--batch``); else decomposed here."""
    say(f"[{model.name}] clean: {len(model.shape.points)} vertices ...")
    clean, secs = decomposed["clean"] if decomposed else decompose(model.shape)
    rows = [Row(model.name, "clean", float("nan"), len(model.shape.points), clean.n_parts, clean.n_parts, secs,
                f"{len(model.shape.points)} vertices", clean, clean.labels, np.arange(len(model.shape.points)))]
    psb = None
    for name, p in made:
        say(f"[{model.name}] {name}: {p.note} ...")
        dec, secs = decomposed[name] if decomposed else decompose(p.shape)
        idx, lab = carry(model, p, dec.labels)
        score = rand_distance(clean.labels[idx], lab)
        rows.append(Row(model.name, name, score, len(idx), clean.n_parts, dec.n_parts, secs, p.note, dec, lab, idx))
        say(f"[{model.name}] {name}: 1 - RI {score:.3f}, {dec.n_parts} parts, {secs:.1f} s")
        if name == "cloud" and model.humans:
            mesh = psb_score(clean.face_labels, model.humans)
            pc = psb_score(face_labels_from_vertices(model.shape.faces, lab), model.humans)
            psb = {"model": model.name, "mesh": mesh, "cloud": pc, "humans": len(model.humans),
                   "cloud_vs_mesh": rand_distance(clean.face_labels, face_labels_from_vertices(model.shape.faces, lab))}
    return rows, psb


# ---------------------------------------------------------------- output


def fmt(x: float) -> str:
    return "-" if not np.isfinite(x) else f"{x:.3f}"


def verdict(ok: bool) -> str:
    return "yes" if ok else "**no**"


def tables(rows: list[Row], psb: list[dict]) -> list[str]:
    lines = ["| model | perturbation | 1 - RI | compared vertices | parts clean / perturbed | seconds | target | met |"
             " what |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        target = TARGETS.get(r.name)
        lines.append(f"| {r.model} | {r.name} | {fmt(r.score)} | {r.compared} | {r.parts_clean} / {r.parts} | "
                     f"{r.seconds:.1f} | {'-' if target is None else f'<= {target:g}'} | "
                     f"{'-' if target is None else verdict(r.score <= target)} | {r.note} |")
    if psb:
        lines += ["", "Point-cloud input on PSB models: mean over the human segmentations of 1 - RI of the face "
                  "labels (the cloud's labels carried to the faces), and the cloud against the mesh result.", "",
                  "| model | humans | mesh 1 - RI | cloud 1 - RI | difference | cloud vs mesh | within 0.03 |",
                  "|---|---|---|---|---|---|---|"]
        for p in psb:
            d = p["cloud"] - p["mesh"]
            lines.append(f"| {p['model']} | {p['humans']} | {p['mesh']:.3f} | {p['cloud']:.3f} | {d:+.3f} | "
                         f"{p['cloud_vs_mesh']:.3f} | {verdict(abs(d) <= CLOUD_PSB_TARGET)} |")
        m, c = np.mean([p["mesh"] for p in psb]), np.mean([p["cloud"] for p in psb])
        lines.append(f"| mean | | {m:.3f} | {c:.3f} | {c - m:+.3f} | "
                     f"{np.mean([p['cloud_vs_mesh'] for p in psb]):.3f} | {verdict(abs(c - m) <= CLOUD_PSB_TARGET)} |")
    lines += ["", "Targets (issues 3 and 5), worst over the models:", ""]
    for name, target in TARGETS.items():
        got = [r.score for r in rows if r.name == name]
        if got:
            lines.append(f"- {name}: worst {max(got):.3f} (target <= {target:g}): {verdict(max(got) <= target)}")
    if psb:
        c = np.mean([p["cloud"] for p in psb]) - np.mean([p["mesh"] for p in psb])
        lines.append(f"- cloud: mean PSB 1 - RI differs from the mesh result's by {c:+.3f} "
                     f"(target within {CLOUD_PSB_TARGET:g}): {verdict(abs(c) <= CLOUD_PSB_TARGET)}")
    return lines


def matched_labels(clean: np.ndarray, carried: np.ndarray, own: np.ndarray) -> np.ndarray:
    """Relabel `own` (the perturbed shape's labels) so its parts take the ids of the clean parts they overlap
    most (on the compared vertices), for matching colours; unmatched parts get new ids."""
    kc, kp = int(clean.max()) + 1, int(own.max()) + 1
    C = sp.coo_matrix((np.ones(len(clean)), (carried, clean)), shape=(kp, kc)).toarray()
    rows, cols = linear_sum_assignment(-C)
    lut = np.full(kp, -1, dtype=np.int64)
    lut[rows] = cols
    free = np.flatnonzero(lut < 0)
    lut[free] = kc + np.arange(len(free))
    return lut[own]


def grid(model: Model, rows: list[Row], path: Path) -> None:
    cols = 4
    nrow = -(-len(rows) // cols)
    fig, axes = plt.subplots(nrow, cols, figsize=(4.2 * cols, 4.0 * nrow), dpi=90, squeeze=False)
    clean = rows[0].dec.labels
    for ax in axes.ravel():
        ax.axis("off")
    for ax, r in zip(axes.ravel(), rows, strict=False):
        s = r.dec.shape
        lab = matched_labels(clean[r.compared_idx], r.carried, r.dec.labels)
        colors = part_colors(int(lab.max()) + 1)[lab]
        title = f"{r.name}: {r.parts} parts" + ("" if r.name == "clean" else f", 1-RI {r.score:.3f}")
        draw_shape(ax, s.points, s.faces, colors, view_frame(s.points), title=title,
                   point_size=None if s.faces is not None else 2.0)
    fig.suptitle(f"{model.name}: robustness (Fig. 7), colours matched to the clean parts", fontsize=12)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--models", nargs="+", default=list(DEFAULT_MODELS),
                    help="horse (DATA/poses/NAME), PSB ids, or mesh paths; commas also separate")
    ap.add_argument("--perturbations", nargs="+", default=list(DEFAULT_PERTURBATIONS), choices=PERTURBATIONS)
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "bench-out")
    ap.add_argument("--markdown", type=Path, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", action="store_true",
                    help="decompose every shape through modalparts.batch on a local Dask cluster of --jobs workers")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="with --batch: worker processes (default: the cores)")
    add_flags(ap)
    args = ap.parse_args(argv)
    OPTIONS.update(given(args))
    tokens = [t for m in args.models for t in m.split(",") if t]
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    all_rows, psb, pictures = [], [], []
    models = [load_model(args.data, token) for token in tokens]
    made = {m.name: perturb(m, args.perturbations, args.seed) for m in models}
    decomposed = decompose_batch(models, made, args.out / "batch", args.jobs) if args.batch else {}
    for model in models:
        rows, p = run_model(model, made[model.name], decomposed.get(model.name))
        all_rows += rows
        if p:
            psb.append(p)
        path = args.out / f"robustness_{model.name}.png"
        grid(model, rows, path)
        pictures.append(path)
        say(f"[{model.name}] wrote {path}")
    lines = tables(all_rows, psb)
    print("\n".join(lines))
    print(f"\ntotal {time.perf_counter() - t0:.0f} s; pictures: {', '.join(map(str, pictures))}")
    if args.markdown:
        cmd = "python benchmarks/robustness.py " + shlex.join(sys.argv[1:] if argv is None else argv)
        opts = ", ".join(k if v else f"no {k}" for k, v in OPTIONS.items())
        head = [f"## Robustness (Fig. 7){f', {opts}' if opts else ''}", "", f"Regenerate: `{cmd}`", "",
                f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.platform()}, "
                f"{platform.processor() or platform.machine()}, modalparts {mp.__version__}", ""]
        rel = args.markdown.resolve().parent
        figs = ["", *[f"![{p.stem}]({os.path.relpath(Path(p).resolve(), rel)})" for p in pictures]]
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text("\n".join(head + lines + figs) + "\n")
        say(f"wrote {args.markdown}")


if __name__ == "__main__":
    main()
