"""Wall-clock and peak memory of ``modalparts decompose`` as a user runs it, beside CGAL's SDF segmentation.

    python benchmarks/speed.py [--data ../shared/data] [--cgal ../cgal/sdf_seg_boostgc] [--out OUT]
                               [--cases 25k 5k horse-48k cloud-1m] [--repeat 1] [-- EXTRA DECOMPOSE OPTIONS]

Cases (issue 18 targets in brackets):
- ``25k``: PSB 281, the armadillo of ``DATA/psb-dev`` (25,273 vertices) [the 20k target: <= 5 s, <= CGAL];
- ``5k``: PSB 1, a human (4,706 vertices) [<= 2 s];
- ``horse-48k``: ``DATA/meshes/horse-48k.ply`` [<= 6 s, <= CGAL];
- ``cloud-1m``: 1,000,000 points sampled from horse-48k's surface, as ``.npy`` [<= 20 s].
Each run is ``modalparts decompose INPUT -o OUT`` in a fresh process (every output written, the preview
included), with ``--backend splu``, the factorization of the default install (``pip install .`` has no
CHOLMOD), unless the extra options name a backend (``-- --backend auto`` for this machine's fastest); the
backend used is a column. Wall-clock from start to exit, peak memory the child's max RSS [<= 2 GB]. The
stage timings are read from ``summary.json``; "outside" is the wall-clock the stages do not account for
(start-up, loading, writing). CGAL (``sdf_seg_boostgc MESH 5 OUT.seg``, one thread) runs on the same meshes
when ``--cgal`` points at a built binary (``../shared/peers/cgal_sdf/build.sh``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
DEFAULT_CGAL = Path(__file__).resolve().parents[2] / "cgal" / "sdf_seg_boostgc"
CASES = ("25k", "5k", "horse-48k", "cloud-1m")
# runs argv[1:] and prints its wall-clock and the child's peak RSS in MB
PROBE = ("import resource, subprocess, sys, time; t = time.perf_counter(); p = subprocess.run(sys.argv[1:]); "
         "w = time.perf_counter() - t; print(w, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0); "
         "sys.exit(p.returncode)")
TARGETS = {"25k": 5.0, "5k": 2.0, "horse-48k": 6.0, "cloud-1m": 20.0}
PSB = {"25k": 281, "5k": 1}  # psb-dev ids


def write_off(path: Path, v: np.ndarray, f: np.ndarray) -> None:
    """A plain OFF file (CGAL's reader takes no comments or colours)."""
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
        np.savetxt(fh, np.asarray(v, np.float64), fmt="%.9g")
        np.savetxt(fh, np.column_stack([np.full(len(f), 3), f]).astype(np.int64), fmt="%d")


def make_inputs(data: Path, work: Path, cases: list[str]) -> dict[str, Path]:
    """The input file of every case, written into `work` (meshes as .off, which CGAL reads too)."""
    import trimesh

    horse = trimesh.load(data / "meshes" / "horse-48k.ply", process=False)
    out = {}
    for case in cases:
        if case == "horse-48k":
            path = work / "horse-48k.off"
            write_off(path, horse.vertices, horse.faces)
        elif case in PSB:  # (a simplified horse is not manifold, and CGAL's reader refuses it)
            path = data / "psb-dev" / "off" / f"{PSB[case]}.off"
        elif case == "cloud-1m":
            pts, _ = trimesh.sample.sample_surface(horse, 1_000_000, seed=0)
            path = work / "cloud-1m.npy"
            np.save(path, np.asarray(pts, np.float64))
        else:
            raise SystemExit(f"speed.py: unknown case {case!r}; choose from {', '.join(CASES)}")
        out[case] = path
    return out


def wall_clock(cmd: list[str]) -> tuple[float, subprocess.CompletedProcess]:
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    return time.perf_counter() - t, proc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--cgal", type=Path, default=DEFAULT_CGAL)
    ap.add_argument("--out", type=Path, default=None, help="keep the outputs here (default: a temporary folder)")
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    ap.add_argument("--repeat", type=int, default=1, help="runs per case; the fastest is reported")
    ap.add_argument("extra", nargs="*", help="options passed to decompose (after --)")
    args = ap.parse_args(argv)
    extra = list(args.extra) if any(a.startswith("--backend") for a in args.extra) else ["--backend", "splu",
                                                                                          *args.extra]
    work = Path(tempfile.mkdtemp(prefix="mp-speed-")) if args.out is None else args.out
    work.mkdir(parents=True, exist_ok=True)
    inputs = make_inputs(args.data, work, args.cases)
    lines = ["| case | vertices | analysed | backend | wall (s) | target | peak MB | modes | clustering | "
             "boundary+hierarchy+creases | rig | outside the stages | CGAL SDF wall (s) | ours / CGAL |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for case, path in inputs.items():
        runs = []
        for r in range(args.repeat):
            out = work / f"{case}-out-{r}"
            # the memory of each case is measured alone: a fresh interpreter that runs only this child
            probe = [sys.executable, "-c", PROBE, "modalparts", "-q", "decompose", str(path), "-o", str(out),
                     *extra]
            proc = subprocess.run(probe, capture_output=True, text=True)
            if proc.returncode != 0:
                raise SystemExit(f"speed.py: {case} failed: {proc.stderr.strip().splitlines()[-1:]}")
            wall, peak = (float(x) for x in proc.stdout.split())
            runs.append((wall, peak, out))
        wall, peak, out = min(runs)
        s = json.loads((out / "summary.json").read_text())
        t = s["timings"]
        later = sum(t.get(k, 0.0) for k in ("boundary", "hierarchy", "creases"))
        cgal = ""
        ratio = ""
        if args.cgal.exists() and path.suffix == ".off":
            cw, cp = wall_clock([str(args.cgal), str(path), "5", str(work / f"{case}-cgal.seg")])
            if cp.returncode == 0:
                cgal, ratio = f"{cw:.1f}", f"{wall / cw:.2f}"
        backend = s.get("parameters", {}).get("backend", "?")
        lines.append(f"| {case} | {s['n_points']} | {s['n_analysis_points']} | {backend} | {wall:.1f} | "
                     f"{TARGETS[case]:g} | {peak:.0f} | {t.get('hessian', 0) + t.get('modes', 0):.1f} | "
                     f"{t.get('clustering', 0):.1f} | {later:.1f} | "
                     f"{t.get('rig', 0):.1f} | {wall - t['total']:.1f} | {cgal} | {ratio} |")
        sys.stderr.write(lines[-1] + "\n")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
