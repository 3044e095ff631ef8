"""Speed, memory and PSB quality of the core pipeline (issue: Sections 4-5).

    python benchmarks/core.py [speed] [psb] [--data ../shared/data]

speed: each case runs in its own process (peak memory = its max RSS):
  - horse-48k mesh end to end (analysed on ~19.5k points), modes / decompose timings
  - PSB 281 (armadillo, 25k vertices)
  - a 1M-point input: the horse subdivided to 776k-vertex mesh, and 1M points sampled from it
psb: mean over each model's human segmentations of 1 - Rand index of faces.seg,
     automatic part count.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_DATA = HERE.parents[1] / "shared" / "data"

CASE = r"""
import json, resource, sys, time
import numpy as np, trimesh
import modalparts as mp
kind, path, backend, plain = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4] == "1"
t0 = time.perf_counter()
if kind == "mesh":
    shape = mp.load(path)
elif kind == "subdivided":
    m = trimesh.load(path, process=False)
    v, f = trimesh.remesh.subdivide(m.vertices, m.faces)
    v, f = trimesh.remesh.subdivide(v, f)
    shape = mp.Shape(v, f, name="subdivided")
elif kind == "cloud":
    m = trimesh.load(path, process=False)
    pts, _ = trimesh.sample.sample_surface(m, 1_000_000, seed=0)
    shape = mp.Shape(pts, None, name="cloud")
t_load = time.perf_counter() - t0
dec = mp.decompose(shape, backend=backend, **({"hierarchy": False, "creases": False} if plain else {}))
print(json.dumps({"n_input": len(shape.points), "n_analysis": len(dec.prepared.points), "n_parts": dec.n_parts,
                  "load_s": t_load, "backend": dec.modes.backend,
                  "timings": dec.timings, "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6}))
"""


def run_case(kind, path, backend="auto", plain=False):
    """One decompose in its own process: decompose's defaults, or with `plain` no hierarchy and no creases."""
    r = subprocess.run([sys.executable, "-c", CASE, kind, str(path), backend, "1" if plain else "0"],
                       capture_output=True, text=True)
    if r.returncode:
        return {"error": r.stderr.strip().splitlines()[-1]}
    return json.loads(r.stdout.strip().splitlines()[-1])


def speed(data: Path):
    print("## speed (2-core machine; each case in its own process)")
    print("| case | input points | analysed | parts | modes s | clustering s | boundary s | hierarchy s | creases s | "
          "rig s | decompose s | peak GB |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    horse = data / "meshes" / "horse-48k.ply"
    cases = [
        ("horse-48k mesh", "mesh", horse),
        ("horse-48k mesh, --no-hierarchy --no-creases", "mesh-plain", horse),
        ("horse-48k mesh, SuperLU fallback", "mesh-splu", horse),
        ("PSB 281 armadillo", "mesh", data / "psb-dev" / "off" / "281.off"),
        ("horse subdivided (776k-vertex mesh)", "subdivided", horse),
        ("1M points sampled from the horse", "cloud", horse),
    ]
    for name, kind, path in cases:
        backend = "splu" if kind.endswith("-splu") else "auto"
        r = run_case(kind.split("-")[0], path, backend, plain=kind.endswith("-plain"))
        if "error" in r:
            print(f"| {name} | failed: {r['error']} |")
            continue
        t = r["timings"]
        cols = [f"{t[k]:.1f}" if k in t else "-" for k in ("modes", "clustering", "boundary", "hierarchy", "creases",
                                                            "rig")]
        print(f"| {name} | {r['n_input']} | {r['n_analysis']} | {r['n_parts']} | {' | '.join(cols)} | "
              f"{t['total']:.1f} | {r['peak_gb']:.2f} |", flush=True)

def psb(data: Path):
    import modalparts as mp
    from modalparts.evaluation.metrics import rand_distance as one_minus_rand

    root = data / "psb-dev"
    targets = (root / "nSeg-ByModel.txt").read_text().split()
    print("## PSB dev models, automatic part count (1 - Rand index, mean over human segmentations)")
    print("| model | vertices | parts | benchmark count | 1 - RI | human-vs-human 1 - RI | seconds |")
    print("|---|---|---|---|---|---|---|")
    scores = []
    for off in sorted((root / "off").glob("*.off"), key=lambda p: int(p.stem)):
        shape = mp.load(off)
        t = time.perf_counter()
        dec = mp.decompose(shape)
        dt = time.perf_counter() - t
        segs = [np.loadtxt(s, dtype=int) for s in sorted((root / "seg" / off.stem).glob("*.seg"))]
        score = float(np.mean([one_minus_rand(dec.face_labels, s) for s in segs]))
        hh = [one_minus_rand(a, b) for i, a in enumerate(segs) for b in segs[i + 1 :]]
        scores.append(score)
        tc = targets[int(off.stem) - 1] if int(off.stem) - 1 < len(targets) else "?"
        print(f"| {off.stem} | {len(shape.points)} | {dec.n_parts} | {tc} | {score:.3f} | {np.mean(hh):.3f} "
              f"| {dt:.1f} |", flush=True)
    print(f"| mean | | | | {np.mean(scores):.3f} | | |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("what", nargs="*", default=["speed", "psb"])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = ap.parse_args()
    if "speed" in args.what:
        speed(args.data)
    if "psb" in args.what:
        psb(args.data)


if __name__ == "__main__":
    main()
