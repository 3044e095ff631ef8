"""Can our rig play the artist's animation? (issue 20)

    python benchmarks/animation.py [--data ../shared/data] [--markdown PATH] [--models cow cheburashka]
                                   [--animals horse cat lion]

For the cow (``rigs/cow/poses``) and the cheburashka (``rigs/cheburashka/poses``): the rest mesh decomposed
with decompose's defaults, with the automatic part count and with ``n_parts`` = the artist's bone count (bones
that carry weight). For every artist pose, every bone's transform is fitted to the posed mesh and the rest mesh
skinned with the rig's weights (:func:`~modalparts.rigging.skinning.pose_vertices`); the error is the distance of each
vertex to the artist's posed vertex, as a share of the rest mesh's bounding-box diagonal (mean and max per pose).
The artist's rig (its weights, its bones) is measured the same way, beside ours. Two fits, the same for both rigs:

- ``Kabsch``: per-bone rigid least squares (:func:`benchmarks.rigs.pose_errors`; each vertex with the bone of its
  largest weight, ours as the artist's);
- ``LBS fit``: :func:`modalparts.rigging.skinning.fit_skinned_transforms`, the rigid bone transforms (rotation and
  translation: what glTF node TRS plays) minimizing the skinned pose's own error, started from the Kabsch fit;
  ``affine`` (its ``rigid=False``: shear and scale allowed, not playable by glTF's TRS) shown in the summary.

The artist's poses are themselves LBS of the artist weights (each ``.Tmat`` reproduces its pose within 0.013% of
the diagonal), so the LBS fit of the artist rig finds them again: its error is ~0 by construction and the
artist's Kabsch figure is the reference the issue's targets were written against.

The bend (issue 20, item 3): the cow's hind leg bent 60 degrees at its knee. The artist bone is the lower
hind leg (the bone whose head is another bone's tail, whose tail ends a limb, lowest tail on the +x side); ours
the joint with a parent nearest to that bone's head. The bone turns about its head, about the axis
perpendicular to the artist bone nearest to a coordinate axis, with every bone below it
(:func:`~modalparts.rigging.skinning.bone_transforms` for ours, the same forward kinematics over the ``.tgf`` tree for
the artist's); reported: the relative change of the closed mesh's volume (trimesh) and the relative change of
edge lengths, mean over the edges with an end that moves (the bent part and the zone where it blends into its
neighbours) and over all edges, and the share of edges stretched or shrunk by more than 10%.

The animals (``poses/horse``, ``poses/cat``, ``poses/lion``, no artist rig): the first pose decomposed with the
defaults, every other pose LBS-fitted the same way. These poses were made by deformation transfer, not by
skinning, so no rig plays them exactly; they show how the rig holds on characters it was not developed on.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import trimesh
from rigs import DEFAULT_DATA, MODELS, edges_of, emit, load_model, pose_errors

import modalparts as mp
from modalparts.rigging.skinning import (
    bone_transforms,
    fit_bone_transforms,
    fit_skinned_transforms,
    pose_vertices,
    rotation_matrix,
)

BEND_DEGREES = 60.0
ANIMALS = ("horse", "cat", "lion")


def pct(x):
    return f"{100 * x:.2f}%"


def kabsch_errors(rest, posed, labels, weights, n, diag):
    """:func:`rigs.pose_errors` (per-part Kabsch, then LBS) and the RMS of the same fit."""
    T = fit_bone_transforms(rest, posed, labels, n_parts=n)
    d = np.linalg.norm(pose_vertices(rest, weights, T) - posed, axis=1) / diag
    return (*pose_errors(rest, posed, labels, weights, n, diag), float(np.sqrt(np.mean(d**2))))


def vertex_errors(rest, posed, weights, diag, *, rigid=True):
    T = fit_skinned_transforms(rest, posed, weights, rigid=rigid)
    d = np.linalg.norm(pose_vertices(rest, weights, T) - posed, axis=1) / diag
    return float(d.mean()), float(d.max()), float(np.sqrt(np.mean(d**2)))


# ---------------------------------------------------------------------------------------------------------------------
# the bend of item 3


def artist_knee(J_art, bones):
    """The lower hind leg: a bone whose head is another bone's tail and whose tail ends a limb; of those
    on the +x side, the one with the lowest tail (y up)."""
    heads, tails = bones[:, 0], bones[:, 1]
    cand = [b for b in range(len(bones)) if heads[b] in tails and tails[b] not in heads and J_art[tails[b], 0] > 0]
    return min(cand, key=lambda b: J_art[tails[b], 1])


def bend_axis(d):
    """The unit axis perpendicular to `d` nearest to the coordinate axis most perpendicular to it."""
    d = d / np.linalg.norm(d)
    e = np.eye(3)[np.argmin(np.abs(d))]
    a = e - (e @ d) * d
    return a / np.linalg.norm(a)


def artist_bend(J_art, bones, b, axis, degrees):
    """Per artist bone the transform of bone `b` turned about its head, with every bone below it."""
    M = np.eye(4)
    R = rotation_matrix(axis, degrees)
    h = J_art[bones[b, 0]]
    M[:3, :3], M[:3, 3] = R, h - R @ h
    moved, grow = {b}, True
    while grow:
        grow = False
        for k in range(len(bones)):
            if k not in moved and any(bones[k, 0] == bones[m, 1] for m in moved):
                moved.add(k)
                grow = True
    A = np.broadcast_to(np.eye(4), (len(bones), 4, 4)).copy()
    A[sorted(moved)] = M
    return A


def cone_volume(points, faces, apex):
    """Signed volume of the cones from `apex` over `faces`: the volume a patch of a closed surface encloses
    as seen from a point inside it (the leg's, seen from its knee)."""
    a, b, c = (points[faces[:, k]] - apex for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6)


def bend_measures(rest, faces, weights, A, moving, leg_volume):
    E = edges_of(faces)
    posed = pose_vertices(rest, weights, A)
    v0 = trimesh.Trimesh(rest, faces, process=False).volume
    v1 = trimesh.Trimesh(posed, faces, process=False).volume
    l0 = np.linalg.norm(rest[E[:, 0]] - rest[E[:, 1]], axis=1)
    ch = np.abs(np.linalg.norm(posed[E[:, 0]] - posed[E[:, 1]], axis=1) / l0 - 1)
    near = moving[E[:, 0]] | moving[E[:, 1]]
    return {"volume": float(v1 / v0 - 1), "leg_volume": float((v1 - v0) / leg_volume),
            "edges_region": float(ch[near].mean()), "edges_all": float(ch.mean()),
            "edges_gt10": float((ch > 0.1).mean()), "region_edges": int(near.sum())}


def bend(shape, W_art, J_art, bones, dec, diag):
    rest, faces = shape.points, shape.faces
    b = artist_knee(J_art, bones)
    head = J_art[bones[b, 0]]
    axis = bend_axis(J_art[bones[b, 1]] - head)
    sk = dec.skeleton.as_dict()
    pos = np.array([j["position"] for j in sk["joints"]])
    has_parent = np.array([j["parent"] is not None for j in sk["joints"]])
    dist = np.where(has_parent, np.linalg.norm(pos - head, axis=1), np.inf)
    j = int(np.argmin(dist))
    Wo = np.asarray(dec.skin_weights, np.float64)
    A_ours = bone_transforms(sk, [(j, axis, BEND_DEGREES)])
    A_art = artist_bend(J_art, bones, b, axis, BEND_DEGREES)
    moved_ours = ~np.all(np.isclose(A_ours, np.eye(4)), axis=(1, 2))
    moved_art = ~np.all(np.isclose(A_art, np.eye(4)), axis=(1, 2))
    leg = np.isin(np.argmax(W_art, axis=1), np.flatnonzero(moved_art))[faces].all(axis=1)
    leg_volume = cone_volume(rest, faces[leg], head)  # the artist's lower leg, seen from its knee
    return {"artist_bone": f"bone {b} (tgf joints {bones[b, 0] + 1}-{bones[b, 1] + 1})",
            "our_joint": f"joint {j} (part {sk['joints'][j]['part']}), {pct(dist[j] / diag)} of the diagonal from "
                         "the artist's knee",
            "axis": np.round(axis, 3).tolist(),
            "ours": bend_measures(rest, faces, Wo, A_ours, Wo[:, moved_ours].sum(axis=1) > 1e-3, leg_volume),
            "artist": bend_measures(rest, faces, W_art, A_art, W_art[:, moved_art].sum(axis=1) > 1e-3, leg_volume)}


# ---------------------------------------------------------------------------------------------------------------------
# one rig against the artist's


def evaluate(name, shape, W_art, J_art, bones, poses, n_parts):
    rest = shape.points
    diag = float(np.linalg.norm(np.ptp(rest, axis=0)))
    t = time.perf_counter()
    dec = mp.decompose(shape, rng=0, n_parts=n_parts)
    wall = time.perf_counter() - t
    Wo = np.asarray(dec.skin_weights, np.float64)
    parts = dec.skeleton.part_of
    if set(parts.tolist()) != set(range(dec.n_parts)):
        raise SystemExit(f"{name}: parts {sorted(set(range(dec.n_parts)) - set(parts.tolist()))} have no joint")
    lab = np.argmax(Wo, axis=1)  # each vertex's strongest joint, as the artist's: the Kabsch fit per joint
    art_lab, B = np.argmax(W_art, axis=1), W_art.shape[1]
    rows = []
    t = time.perf_counter()
    for stem, P, _ in poses:
        rows.append({"pose": stem, "ours_kabsch": kabsch_errors(rest, P, lab, Wo, len(parts), diag),
                     "ours_fit": vertex_errors(rest, P, Wo, diag),
                     "ours_affine": vertex_errors(rest, P, Wo, diag, rigid=False),
                     "art_kabsch": kabsch_errors(rest, P, art_lab, W_art, B, diag),
                     "art_fit": vertex_errors(rest, P, W_art, diag)})
    fit_s = time.perf_counter() - t
    out = {"model": name, "requested": "auto" if n_parts is None else str(n_parts), "K": dec.n_parts,
           "J": len(parts), "decompose_s": wall, "fit_s": fit_s / max(len(poses), 1), "poses": rows}
    if name == "cow":
        out["bend"] = bend(shape, W_art, J_art, bones, dec, diag)
    return out


def animal(name, folder):
    """Our rig of an animal's first pose (automatic count) LBS-fitted to each of its other poses."""
    files = sorted(folder.glob("*.obj"), key=lambda f: int(f.stem))
    rest = np.asarray(trimesh.load(files[0], process=False).vertices, np.float64)
    diag = float(np.linalg.norm(np.ptp(rest, axis=0)))
    dec = mp.decompose(mp.load(files[0]), rng=0)
    Wo = np.asarray(dec.skin_weights, np.float64)
    rows = [(f.stem, vertex_errors(rest, np.asarray(trimesh.load(f, process=False).vertices, np.float64), Wo, diag))
            for f in files[1:]]
    return {"animal": name, "N": len(rest), "K": dec.n_parts, "J": Wo.shape[1], "poses": rows}


# ---------------------------------------------------------------------------------------------------------------------
# report


def report_animals(animals):
    print("### Animals without an artist rig")
    print()
    print("The first pose of each set decomposed (automatic count), our rig LBS-fitted to every other pose "
          "(deformation-transfer poses, not made by skinning: no rig plays them exactly). Error = vertex distance "
          "/ bounding-box diagonal; mean over the poses of the mean, max over the poses of the max.")
    print()
    print("| animal | vertices | parts | joints | LBS fit mean / max | poses with max <= 3% | max per pose |")
    print("|---|---|---|---|---|---|---|")
    for a in animals:
        e = np.array([r[1][:2] for r in a["poses"]])
        per = ", ".join(f"{stem} {100 * m:.1f}" for (stem, _), m in zip(a["poses"], e[:, 1], strict=True))
        print(f"| {a['animal']} | {a['N']} | {a['K']} | {a['J']} | {pct(e[:, 0].mean())} / {pct(e[:, 1].max())} "
              f"| {(e[:, 1] <= 0.03).sum()} of {len(e)} | {per} |")
    print()


def _mm(rows, key):
    a = np.array([r[key] for r in rows])
    return f"{pct(a[:, 0].mean())} / {pct(a[:, 1].max())}"


def _rms(rows, key):
    """Root mean square over all poses' vertices (every pose has the same vertex count)."""
    return pct(np.sqrt(np.mean([r[key][2] ** 2 for r in rows])))


def report(results, notes, animals=()):
    print("## Animation")
    print()
    print("Every artist pose fitted by our rig and by the artist's (its weights, its bones); error = vertex distance "
          "to the artist's pose / bounding-box diagonal. Summary: mean over the poses of the mean error, max over "
          "the poses of the max. `LBS fit` = `fit_skinned_transforms` (rigid bones: rotation + translation, what "
          "glTF TRS plays), started from `Kabsch` (per part); `affine` = the same fit with affine bones. The "
          "artist's poses are LBS of its own weights, so its LBS fit is ~0 by construction; its Kabsch column is "
          "the issue's reference. Targets (issue 20): automatic count mean <= 2x the artist's and max <= 3% on "
          "every pose; artist's bone count mean <= 1.5x the artist's. The LBS fit minimizes the squared error: "
          "it lowers the RMS, the mean and max may move either way.")
    print()
    print("| model | n_parts | parts | ours Kabsch mean / max | ours LBS fit mean / max | ours affine mean / max "
          "| artist Kabsch mean / max | artist LBS fit mean / max | poses with max <= 3% (ours LBS fit) "
          "| ours RMS Kabsch -> LBS fit | fit s / pose |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        ok = sum(p["ours_fit"][1] <= 0.03 for p in r["poses"])
        print(f"| {r['model']} | {r['requested']} | {r['K']} | {_mm(r['poses'], 'ours_kabsch')} | "
              f"{_mm(r['poses'], 'ours_fit')} | {_mm(r['poses'], 'ours_affine')} | {_mm(r['poses'], 'art_kabsch')} | "
              f"{_mm(r['poses'], 'art_fit')} | {ok} of {len(r['poses'])} | {_rms(r['poses'], 'ours_kabsch')} -> "
              f"{_rms(r['poses'], 'ours_fit')} | {r['fit_s']:.1f} |")
    print()
    for r in results:
        print(f"### {r['model']}, n_parts {r['requested']} ({r['K']} parts)")
        print()
        print("| pose | ours Kabsch mean / max | ours LBS fit mean / max | artist Kabsch mean / max "
              "| artist LBS fit mean / max |")
        print("|---|---|---|---|---|")
        for p in r["poses"]:
            print(f"| {p['pose']} | " + " | ".join(f"{pct(p[k][0])} / {pct(p[k][1])}" for k in
                                                   ("ours_kabsch", "ours_fit", "art_kabsch", "art_fit")) + " |")
        print()
    bends = [r for r in results if "bend" in r]
    if bends:
        print(f"### The cow's hind leg bent {BEND_DEGREES:.0f} degrees at the knee")
        print()
        print("| rig | n_parts | bent | volume change | volume change / lower-leg volume "
              "| edge-length change, moving region (edges) "
              "| edge-length change, all edges | edges changed > 10% |")
        print("|---|---|---|---|---|---|---|---|")
        art_done = False
        for r in bends:
            b = r["bend"]
            rigs = [("ours", r["requested"], b["our_joint"], b["ours"])]
            if not art_done:
                rigs.append(("artist", "-", b["artist_bone"], b["artist"]))
                art_done = True
            for who, req, what, m in rigs:
                print(f"| {who} | {req} | {what} | {100 * m['volume']:+.3f}% | {100 * m['leg_volume']:+.1f}% | "
                      f"{pct(m['edges_region'])} "
                      f"({m['region_edges']}) | {pct(m['edges_all'])} | {pct(m['edges_gt10'])} |")
        print()
        print(f"Axis {bends[0]['bend']['axis']} (perpendicular to the artist's bone, nearest to a coordinate axis), "
              "the same for both rigs; each rig turns about its own joint. Lower-leg volume: the cones from the "
              "artist's knee over the faces whose vertices all have their largest artist weight on the bent bones.")
        print()
    if animals:
        report_animals(animals)
    if notes:
        print("### data notes")
        print()
        for n in notes:
            print(f"- {n}")
        print()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--markdown", type=Path, default=None, help="also write the report to this Markdown file")
    ap.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    ap.add_argument("--animals", nargs="*", default=list(ANIMALS), choices=ANIMALS)
    args = ap.parse_args()
    notes, results = [], []
    t0 = time.perf_counter()
    for name in args.models:
        shape, W, J, bones, poses = load_model(args.data / "rigs" / name, name, notes)
        carry = int((W.max(axis=0) > 0).sum())
        notes.append(f"{name}: {len(shape.points)} vertices, {len(bones)} artist bones ({carry} carry weight), "
                     f"{len(poses)} poses")
        for n_parts in (None, carry):
            print(f"[{name}] n_parts={n_parts or 'auto'} ...", flush=True)
            results.append(evaluate(name, shape, W, J, bones, poses, n_parts))
    animals = []
    for name in args.animals:
        print(f"[{name}] ...", flush=True)
        animals.append(animal(name, args.data / "poses" / name))
    notes.append(f"wall time {time.perf_counter() - t0:.0f} s")
    emit(lambda r, n: report(r, n, animals), results, notes, args.markdown)


if __name__ == "__main__":
    main()
