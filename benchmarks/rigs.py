"""Our rig (parts, skeleton, skinning weights) against the artist rigs in ``rigs/`` (issue 4, Sec. 7).

    python benchmarks/rigs.py [--data ../shared/data] [--markdown PATH] [--models cow cheburashka]

For the cow and the cheburashka, with the automatic part count, with the artist's bone count
(``n_parts`` = number of artist bones that carry weight), both with decompose's defaults (the
hierarchy and the crease cuts), with the automatic count and then the user's refinement of the
skeleton's root part (``modalparts refine OUT --part ROOT``: the body, which the hierarchy keeps whole
on the cow; :func:`refine_root`), and with the automatic count without the hierarchy and the creases
(``hierarchy=False, creases=False``):

- ``1-RI``: our parts (``dec.labels``) vs the argmax of the artist weights, 1 - Rand index over
  vertices (target <= 0.15);
- ``joints``: mean over the artist joints (``.tgf``) of the distance to our nearest joint, relative to
  the bounding-box diagonal (target <= 5%). The ``.tgf`` lists the points of the artist's bone tree,
  every bone's head and, for a bone without children, its end (the cow's hooves, tail tip and muzzle);
  the like-for-like set of ours is the points of our bone tree: the heads and the leaves' ends, every
  joint of skeleton.bvh with its End Sites (the measure the target is read on). The heads alone are
  shown too, a stricter measure that needs a joint at each of the artist's bone ends;
- posing (cow only, every ``poses/cow-k.obj``): per-part least-squares rigid transforms fitted to the
  posed mesh (``fit_bone_transforms(rest, posed, our labels)``), the rest mesh skinned with our weights
  (``pose_vertices``); mean and max vertex distance to the artist's posed mesh over the diagonal.
  For scale: the same with hard weights (one-hot of our labels), and with the artist's weights and a
  rigid fit per artist bone (labels = artist argmax);
- ``rig s``: ``dec.timings["rig"]`` (weights + skeleton).

Formats (see ``rigs/README``): ``.tgf`` = ``i x y z`` joint lines (1-based), ``#``, ``a b`` bone lines;
``.DMAT`` = ASCII ``cols rows`` then column-major values (rows = vertices of the ``.obj`` of the same
name, cols = bones in the ``.tgf`` bone order); ``.Tmat`` = per bone a 4x3 block, row-vector convention.
"""

from __future__ import annotations

import argparse
import io
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path
from types import SimpleNamespace

import numpy as np

import modalparts as mp
from modalparts.export.state import load_state, save_state
from modalparts.evaluation.metrics import rand_distance
from modalparts.pipeline import rig_saved
from modalparts.rigging.skinning import fit_bone_transforms, pose_vertices

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
MODELS = ("cow", "cheburashka")


# ---------------------------------------------------------------------------------------------------------------------
# artist files


def read_obj(path: Path):
    """Vertices and triangles of an OBJ in file order (``v`` and ``f`` lines; ``f a/b/c`` keeps ``a``)."""
    V, F = [], []
    with open(path) as fh:
        for line in fh:
            s = line.split()
            if not s:
                continue
            if s[0] == "v":
                V.append([float(x) for x in s[1:4]])
            elif s[0] == "f":
                idx = [int(x.split("/")[0]) for x in s[1:]]
                idx = [i - 1 if i > 0 else len(V) + i for i in idx]
                F.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    return np.array(V, np.float64), np.array(F, np.int64).reshape(-1, 3)


def read_tgf(path: Path):
    """Joints ``(n, 3)`` and bones ``(b, 2)`` (0-based joint pairs, parent first) of a ``.tgf``."""
    joints, bones, section = [], [], 0
    with open(path) as fh:
        for line in fh:
            s = line.split()
            if not s:
                continue
            if s[0] == "#":
                section += 1
                continue
            if section == 0:
                joints.append((int(s[0]), [float(x) for x in s[1:4]]))
            elif section == 1:
                bones.append([int(s[0]) - 1, int(s[1]) - 1])
    joints.sort()
    return np.array([p for _, p in joints]), np.array(bones, np.int64).reshape(-1, 2)


def read_dmat(path: Path) -> np.ndarray:
    """ASCII libigl ``.DMAT``: ``cols rows`` then the values column by column; returns ``(rows, cols)``."""
    a = open(path).read().split()
    cols, rows = int(a[0]), int(a[1])
    vals = np.array(a[2:], np.float64)
    if vals.size != rows * cols:
        raise ValueError(f"{path.name}: header says {rows}x{cols}, holds {vals.size} values")
    return vals.reshape(cols, rows).T


def read_tmat(path: Path) -> np.ndarray:
    """``.Tmat``: per bone a 4x3 block (``v' = [v 1] T``); returns ``(b, 4, 4)`` column-vector transforms."""
    T = np.loadtxt(path).reshape(-1, 4, 3)
    A = np.broadcast_to(np.eye(4), (len(T), 4, 4)).copy()
    A[:, :3, :] = np.swapaxes(T, 1, 2)
    return A


def load_model(folder: Path, name: str, notes: list):
    obj, W = folder / f"{name}.obj", read_dmat(folder / f"{name}.DMAT")
    V, F = read_obj(obj)
    try:
        shape = mp.load(obj)
        if shape.points.shape != V.shape or not np.array_equal(shape.points, V):
            raise ValueError(f"mp.load gives {shape.points.shape[0]} vertices, the file {len(V)}")
    except Exception as exc:  # fall back to our own parse so the weights' rows match
        notes.append(f"{name}: mp.load not used ({exc}); parsed {obj.name} here")
        shape = mp.Shape(V, F, name=name)
    if len(W) != len(shape.points):
        raise SystemExit(f"{name}: {len(W)} weight rows for {len(shape.points)} vertices of {obj.name}")
    J, bones = read_tgf(folder / f"{name}.tgf")
    if W.shape[1] != len(bones):
        notes.append(f"{name}: {W.shape[1]} weight columns but {len(bones)} bones in the .tgf")
    poses = []
    for p in sorted((folder / "poses").glob(f"{name}-*.obj"), key=lambda p: int(p.stem.split("-")[-1])):
        P, _ = read_obj(p)
        if P.shape != shape.points.shape:
            notes.append(f"{name}: {p.name} has {len(P)} vertices, the rest mesh {len(shape.points)}: skipped")
            continue
        tm = p.with_suffix(".Tmat")
        poses.append((p.stem, P, read_tmat(tm) if tm.exists() else None))
    return shape, W, J, bones, poses


# ---------------------------------------------------------------------------------------------------------------------
# measures


def nearest(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each row of `a` the distance to the nearest row of `b` and its index."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return d.min(axis=1), d.argmin(axis=1)


def edges_of(faces: np.ndarray) -> np.ndarray:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e[e[:, 0] != e[:, 1]], axis=0)


def weight_stats(W: np.ndarray, edges: np.ndarray) -> dict:
    """Smoothness and sparsity of a weight matrix: L1 jump of the rows across mesh edges, etc."""
    W = np.asarray(W, np.float64)
    jump = np.abs(W[edges[:, 0]] - W[edges[:, 1]]).sum(axis=1)
    return {
        "edge_jump_mean": float(jump.mean()),
        "edge_jump_p99": float(np.percentile(jump, 99)),
        "edge_jump_max": float(jump.max()),
        "edges_jump_gt_0.5": float((jump > 0.5).mean()),
        "hard_rows": float((W.max(axis=1) >= 0.999).mean()),
        "nnz_per_row": float((W > 0.01).sum(axis=1).mean()),
        "row_max_mean": float(W.max(axis=1).mean()),
    }


def pose_errors(rest, posed, labels, weights, n, diag):
    T = fit_bone_transforms(rest, posed, labels, n_parts=n)
    d = np.linalg.norm(pose_vertices(rest, weights, T) - posed, axis=1) / diag
    return float(d.mean()), float(d.max())


def refine_root(dec):
    """``modalparts refine OUT --part ROOT`` on a fresh decomposition: the part of the skeleton's root
    joint (the body; a limb root's joint lies in a part) split with its own fields, the rig made again.
    The user control of the paper's Sec. 6.3 for a body the hierarchy keeps whole; returns the
    attributes :func:`evaluate` reads."""
    with tempfile.TemporaryDirectory() as tmp:
        save_state(Path(tmp) / "modes.npz", dec)
        state = load_state(Path(tmp) / "modes.npz")
    point_labels, _ = mp.refine_saved_part(state, int(dec.skeleton.part_of[dec.skeleton.root]))
    t = time.perf_counter()
    skin, skel = rig_saved(state, point_labels)
    return SimpleNamespace(labels=point_labels[state["vertex_map"]], skin_weights=skin, skeleton=skel,
                           n_parts=int(point_labels.max()) + 1, timings={"rig": time.perf_counter() - t})


def evaluate(name, shape, W_art, J_art, bones, poses, n_parts, notes, options=None):
    rest = shape.points
    diag = float(np.linalg.norm(np.ptp(rest, axis=0)))
    art_labels = np.argmax(W_art, axis=1)
    B = W_art.shape[1]
    t = time.perf_counter()
    options = dict(options or {})
    then_refine = options.pop("refine_root", False)
    row = {"model": name, "requested": ("auto" if n_parts is None else str(n_parts))
           + "".join(f", {'' if v else 'no '}{k}" for k, v in options.items())
           + (", then refine the root part" if then_refine else "")}
    try:
        dec = mp.decompose(shape, rng=0, n_parts=n_parts, **options)
        if then_refine:
            dec = refine_root(dec)
    except Exception as exc:  # the rig stage failed: keep the parts-only measures
        msg = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"
        dec = mp.decompose(shape, rng=0, n_parts=n_parts, rigging=False, **options)
        wall = time.perf_counter() - t
        size = np.bincount(dec.labels, minlength=dec.n_parts)
        row.update(K=dec.n_parts, J=0, rig_s=float("nan"), total_s=wall, ri=rand_distance(dec.labels, art_labels),
                   error=msg, diagnostics=[
                       f"decompose with the rig FAILED: {msg}; parts-only run (rigging=False) measured instead",
                       f"part sizes (vertices, by id): {size.tolist()}; "
                       f"empty parts {np.flatnonzero(size == 0).tolist()}"])
        return row
    wall = time.perf_counter() - t
    sk = dec.skeleton
    K = dec.n_parts
    Wo = np.asarray(dec.skin_weights, np.float64)
    parts = np.array([j["part"] for j in sk.as_dict()["joints"]])  # joint j -> part (column j = joint j)
    row.update(K=K, J=len(sk.parents), rig_s=float(dec.timings.get("rig", float("nan"))), total_s=wall)
    row["ri"] = rand_distance(dec.labels, art_labels)
    row["ri_wargmax"] = rand_distance(np.argmax(Wo, axis=1), art_labels)
    d_h, i_h = nearest(J_art, sk.heads)
    leaf = ~np.isin(np.arange(len(sk.parents)), sk.parents)
    allj = np.concatenate([sk.heads, sk.tails[leaf]])  # every joint of skeleton.bvh, End Sites included
    d_a, _ = nearest(J_art, allj)
    row["joint_heads"] = float(d_h.mean() / diag)
    row["joint_heads_max"] = float(d_h.max() / diag)
    row["joint_all"] = float(d_a.mean() / diag)
    row["joint_all_max"] = float(d_a.max() / diag)
    row["joint_ours_to_art"] = float(nearest(sk.heads, J_art)[0].mean() / diag)
    # posing
    if poses:
        hard = np.eye(K)[dec.labels]
        rows = []
        for stem, P, _ in poses:
            T = fit_bone_transforms(rest, P, dec.labels, n_parts=K)
            d = np.linalg.norm(pose_vertices(rest, Wo, T[parts]) - P, axis=1) / diag
            rows.append((stem, float(d.mean()), float(d.max()), *pose_errors(rest, P, dec.labels, hard, K, diag),
                         *pose_errors(rest, P, art_labels, W_art, B, diag)))
        row["poses"] = rows
    # diagnostics
    diagn = []
    size = np.bincount(dec.labels, minlength=K)
    root = int(sk.root)
    rp = parts[root]
    in_root = art_labels[dec.labels == rp]
    share = np.bincount(in_root, minlength=B) / max(len(in_root), 1)
    children = set(bones[:, 1].tolist())
    art_root = [j for j in range(len(J_art)) if j not in children]
    art_root_bones = [b for b in range(len(bones)) if bones[b, 0] in art_root]
    diagn.append(f"root: joint {root} (part {rp}, {size[rp]} of {len(rest)} vertices = {size[rp] / len(rest):.0%}, "
                 f"largest part); its vertices are {share.max():.0%} artist bone {int(share.argmax())} "
                 f"(joints {bones[share.argmax(), 0] + 1}-{bones[share.argmax(), 1] + 1}); artist root = tgf joint "
                 f"{[j + 1 for j in art_root]} (bones {art_root_bones}); our root head is "
                 f"{np.linalg.norm(sk.heads[root] - J_art[art_root[0]]) / diag:.1%} of the diagonal from it")
    part_sizes = sorted(size.tolist(), reverse=True)
    if (size < 10).any():
        diagn.append(f"parts with < 10 vertices: {np.flatnonzero(size < 10).tolist()} "
                     f"(sizes {size[size < 10].tolist()})")
    diagn.append(f"part sizes (vertices): {part_sizes}; artist bone sizes: "
                 f"{sorted(np.bincount(art_labels, minlength=B).tolist(), reverse=True)}")
    C = np.zeros((K, B), int)
    np.add.at(C, (dec.labels, art_labels), 1)
    split = {b: np.flatnonzero(C[:, b] >= 0.15 * C[:, b].sum()).tolist() for b in range(B)}
    split = {b: v for b, v in split.items() if len(v) > 1}
    merged = {k: np.flatnonzero(C[k] >= 0.15 * C[k].sum()).tolist() for k in range(K) if C[k].sum() >= 10}
    merged = {k: v for k, v in merged.items() if len(v) > 1}
    diagn.append(f"artist bones split over several of our parts (each >= 15% of the bone): {split or 'none'}; "
                 f"our parts spanning several artist bones (each >= 15% of the part): {merged or 'none'}")
    # how much of 1-RI is granularity: each of our parts relabelled by the artist bone holding most of it
    # (our extra cuts inside one bone undone), and each artist bone by our part holding most of it
    diagn.append(f"granularity: 1-RI {row['ri']:.3f}; with our parts that lie mostly in one artist bone merged "
                 f"{rand_distance(C.argmax(axis=1)[dec.labels], art_labels):.3f}; with the artist bones that lie "
                 f"mostly in one part of ours merged {rand_distance(dec.labels, C.argmax(axis=0)[art_labels]):.3f}")
    worst = np.argsort(-d_h)[:4]
    diagn.append("farthest artist joints from our heads: " + ", ".join(
        f"tgf {j + 1} at {d_h[j] / diag:.1%} (nearest head = joint {i_h[j]})" for j in worst))
    depth = np.zeros(len(sk.parents), int)
    for j in range(len(sk.parents)):
        k = j
        while sk.parents[k] >= 0:
            k = sk.parents[k]
            depth[j] += 1
    diagn.append(f"our tree: parents {sk.parents.tolist()}, depth max {depth.max()}, "
                 f"root children {int((sk.parents == root).sum())}")
    # weights
    E = edges_of(shape.faces)
    wo, wa = weight_stats(Wo, E), weight_stats(W_art, E)
    diagn.append("weights ours / artist: " + ", ".join(f"{k} {wo[k]:.3g} / {wa[k]:.3g}" for k in wo))
    dis = float((np.argmax(Wo, axis=1) != dec.labels).mean())
    rs = Wo.sum(axis=1)
    diagn.append(f"our weights: dtype {dec.skin_weights.dtype}, min {Wo.min():.3g}, row sums in "
                 f"[{rs.min():.6f}, {rs.max():.6f}], argmax != our label on {dis:.1%} of vertices, "
                 f"1-RI(argmax weights, artist) {row['ri_wargmax']:.3f}")
    joint_of_part = np.full(K, -1)
    joint_of_part[parts] = np.arange(len(parts))
    if (joint_of_part >= 0).all():
        own = Wo[np.arange(len(rest)), joint_of_part[dec.labels]]
        diagn.append(f"weight of a vertex's own part: mean {own.mean():.3f}, <0.5 on {(own < 0.5).mean():.1%}")
    # joint bone-length sanity: a head outside the mesh's bounding box?
    lo, hi = rest.min(0), rest.max(0)
    out = [(j, p) for j, p in enumerate(np.concatenate([sk.heads, sk.tails]))
           if (p < lo - 1e-9 * diag).any() or (p > hi + 1e-9 * diag).any()]
    if out:
        diagn.append(f"{len(out)} heads/tails outside the bounding box")
    row["diagnostics"] = diagn
    return row


# ---------------------------------------------------------------------------------------------------------------------
# report


def pct(x):
    return f"{100 * x:.2f}%"


def report(rows, notes):
    print("## Our rig vs the artist rigs (rigs/)")
    print()
    print("Targets: 1-RI <= 0.15; mean artist-joint to our nearest joint <= 5% of the bounding-box diagonal, "
          "read on the points of our bone tree (heads + leaf ends, as the .tgf lists the artist's heads and "
          "leaf ends; heads alone shown too). "
          "Posing: mean over the cow's poses of the mean vertex error, max over the poses of the max error, "
          "both / diagonal.")
    print()
    print("| model | n_parts | parts | 1-RI | joints: heads mean (max) | joints: heads + leaf ends (BVH) mean (max) "
          "| pose LBS ours mean / max | pose hard ours mean / max | pose artist W + rigid fit mean / max | rig s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            cells = [r["model"], r["requested"], str(r["K"]), f"{r['ri']:.3f}"] + ["rig failed"] * 5 + ["-"]
            print("| " + " | ".join(cells) + " |")
            continue
        cells = [r["model"], r["requested"], str(r["K"]), f"{r['ri']:.3f}",
                 f"{pct(r['joint_heads'])} ({pct(r['joint_heads_max'])})",
                 f"{pct(r['joint_all'])} ({pct(r['joint_all_max'])})"]
        if "poses" in r:
            p = np.array([x[1:] for x in r["poses"]])
            for c in (0, 2, 4):
                cells.append(f"{pct(p[:, c].mean())} / {pct(p[:, c + 1].max())}")
        else:
            cells += ["-", "-", "-"]
        cells.append(f"{r['rig_s']:.2f}")
        print("| " + " | ".join(cells) + " |")
    print()
    for r in rows:
        if "poses" not in r:
            continue
        print(f"### posing per pose: {r['model']}, n_parts {r['requested']} ({r['K']} parts)")
        print()
        print("| pose | LBS ours mean / max | hard ours mean / max | artist W + rigid fit mean / max |")
        print("|---|---|---|---|")
        for stem, *e in r["poses"]:
            print(f"| {stem} | {pct(e[0])} / {pct(e[1])} | {pct(e[2])} / {pct(e[3])} | {pct(e[4])} / {pct(e[5])} |")
        print()
    print("### diagnostics")
    print()
    for r in rows:
        if "error" in r:
            print(f"- **{r['model']}, n_parts {r['requested']}** ({r['K']} parts; {r['total_s']:.1f} s wall)")
        else:
            print(f"- **{r['model']}, n_parts {r['requested']}** ({r['K']} parts, {r['J']} joints; decompose "
                  f"{r['total_s']:.1f} s wall; our heads to nearest artist joint mean {pct(r['joint_ours_to_art'])})")
        for d in r["diagnostics"]:
            print(f"  - {d}")
    if notes:
        print()
        print("### data notes")
        print()
        for n in notes:
            print(f"- {n}")


def emit(report, rows, notes, markdown) -> None:
    """Print `report(rows, notes)` after a blank line, and write it to `markdown` if given."""
    buf = io.StringIO()
    with redirect_stdout(buf):
        report(rows, notes)
    print()
    print(buf.getvalue(), end="")
    if markdown:
        markdown.write_text(buf.getvalue())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--markdown", type=Path, default=None, help="also write the report to this Markdown file")
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    args = ap.parse_args()
    notes, rows = [], []
    for name in args.models:
        folder = args.data / "rigs" / name
        shape, W, J, bones, poses = load_model(folder, name, notes)
        carry = int((W.max(axis=0) > 0).sum())
        argmax_bones = int(np.bincount(W.argmax(1), minlength=W.shape[1]).astype(bool).sum())
        diag = float(np.linalg.norm(np.ptp(shape.points, axis=0)))
        notes.append(f"{name}: {len(shape.points)} vertices, {len(J)} tgf joints, {len(bones)} bones, "
                     f"{W.shape[1]} weight columns ({carry} carry weight, {argmax_bones} are some vertex's argmax), "
                     f"bbox diagonal {diag:.4g}, {len(poses)} poses")
        for stem, P, A in poses:
            if A is not None and len(A) == W.shape[1]:
                err = np.linalg.norm(pose_vertices(shape.points, W, A) - P, axis=1).max() / diag
                notes.append(f"{name}: {stem}.obj = LBS of the artist weights with {stem}.Tmat up to {pct(err)} "
                             f"of the diagonal (max vertex)")
        for n_parts, options in ((None, {}), (carry, {}), (None, {"refine_root": True}),
                                 (None, {"hierarchy": False, "creases": False})):
            print(f"[{name}] decompose n_parts={n_parts or 'auto'} {options or 'defaults'} ...", flush=True)
            rows.append(evaluate(name, shape, W, J, bones, poses if name == "cow" else [], n_parts, notes,
                                 options=options))
    emit(report, rows, notes, args.markdown)


if __name__ == "__main__":
    main()
