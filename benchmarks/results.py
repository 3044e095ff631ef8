"""Regenerate docs/RESULTS.md: every benchmark of modalparts on ../shared/data, one page.

    python benchmarks/results.py [--data ../shared/data] [--skip speed,robustness,...]

Runs, each in its own process, and collects their Markdown (pictures go to docs/results/):
- ``psb.py``: the Princeton benchmark's measures on psb-wide, the odd ids (where thresholds are
  chosen) and the even ids (where they are reported), ours, the humans' and CGAL SDF's 1 - RI;
  then psb-dev as a mesh and as its vertices alone (a point cloud);
- ``invariance.py``: mirror, pieces, mesh vs cloud, start, noise, holes, resampling on psb-wide models;
- ``counts.py``: the automatic part count on synthetic shapes of known count;
- ``robustness.py``: the perturbations of the paper's Fig. 7 and more, against the clean result;
- ``count_independence.py``: final decompositions from 5 and 12 initial parts;
- ``resolution.py``: horse-48k and armadillo-43k at 6000 and 5000 analysis points and from 10 and 20
  initial parts, against 20000 points;
- ``poses.py``: the horse's 10 poses against each other;
- ``rigs.py`` and ``animation.py``: our rig against the artist rigs (cow, cheburashka), their parts,
  joints and weights, and the artist's poses played by each;
- ``speed.py``: the command's wall-clock and peak memory as a user runs it (beside CGAL SDF where built).
The page starts with the command, the date and the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DEFAULT_DATA = ROOT.parent / "shared" / "data"
DOCS = ROOT / "docs"
OUT = DOCS / "results"


def _machine() -> str:
    import numpy
    import scipy

    try:
        import sksparse  # noqa: F401

        chol = "CHOLMOD (scikit-sparse)"
    except ImportError:
        chol = "SuperLU (no scikit-sparse)"
    cpu = platform.processor() or platform.machine()
    return (f"{platform.system()} {platform.release()}, {cpu}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}, {chol}")


def _run(name: str, argv: list[str]) -> tuple[str, float]:
    t = time.perf_counter()
    r = subprocess.run([sys.executable, *argv], capture_output=True, text=True, cwd=ROOT)
    dt = time.perf_counter() - t
    sys.stderr.write(f"results: {name} finished in {dt:.0f} s (exit {r.returncode})\n")
    if r.returncode:
        tail = "\n".join(r.stderr.strip().splitlines()[-5:])
        return f"**{name} failed** (exit {r.returncode}):\n\n```\n{tail}\n```\n", dt
    return r.stdout, dt


#: a heading per section, its benchmark's own headings one level down
TITLES = {"psb_odd": "psb-wide, odd ids (where every threshold is chosen)", "psb_even": "psb-wide, even ids (reported)",
          "psb": "psb-dev (9 models)", "psb_cloud": "psb-dev, each model's vertices as a point cloud",
          "invariance": "Invariances on 20 psb-wide models (`benchmarks/invariance.py`)",
          "counts": "Synthetic shapes of known count", "robustness": "Robustness (the paper's Fig. 7 and more)",
          "count": "Independence from the start",
          "resolution": "The analysis resolution (`benchmarks/resolution.py`)", "poses": "Poses",
          "rigs": "Rigs against the artists'",
          "animation": "The artists' animations played by each rig", "speed": "Speed (`benchmarks/speed.py`)"}


def titled(name: str, text: str) -> str:
    """`text` under the heading of section `name`, its own ``##`` headings made ``###``."""
    body = "\n".join("#" + line if line.startswith("## ") else line for line in text.splitlines())
    return f"## {TITLES.get(name, name)}\n\n{body}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--skip", default="", help="comma-separated sections to leave out")
    ap.add_argument("--cgal", help="CGAL SDF's segmentation program, for speed.py's side-by-side times")
    args = ap.parse_args(argv)
    skip = set(filter(None, args.skip.split(",")))
    OUT.mkdir(parents=True, exist_ok=True)
    # the benchmarks run in ROOT: paths relative to it, so the commands they print hold on any machine
    data = os.path.relpath(args.data.resolve(), ROOT)
    out = OUT.relative_to(ROOT)
    # section files beside RESULTS.md, so the pictures they link are relative to docs/
    docs = DOCS.relative_to(ROOT)
    md = {k: docs / f".section-{k}.md" for k in ("psb_odd", "psb_even", "psb", "psb_cloud", "robustness", "count",
                                                  "rigs", "counts", "animation")}

    def psb(name, data_dir, *flags):
        return (name, ["benchmarks/psb.py", f"{data}/{data_dir}", "--out", str(out / name), *flags,
                       "--markdown", str(md[name])])

    jobs = [
        psb("psb_odd", "psb-wide", "--half", "odd", "--jobs", "2"),
        psb("psb_even", "psb-wide", "--half", "even", "--jobs", "2"),
        psb("psb", "psb-dev"),
        psb("psb_cloud", "psb-dev", "--input", "cloud"),
        ("invariance", ["benchmarks/invariance.py", "--data", data, "--jobs", "2"]),
        ("counts", ["benchmarks/counts.py", "--markdown", str(md["counts"])]),
        ("robustness", ["benchmarks/robustness.py", "--data", data, "--out", str(out / "robustness"),
                        "--markdown", str(md["robustness"])]),
        ("count", ["benchmarks/count_independence.py", "--data", data, "--hierarchy-only", "--models", "horse", "1",
                   "horse-48k.ply", "armadillo-43k.obj", "psb-wide",
                   "--markdown", str(md["count"])]),
        ("resolution", ["benchmarks/resolution.py", "--data", data]),
        ("poses", ["benchmarks/poses.py", "--data", data]),
        ("rigs", ["benchmarks/rigs.py", "--data", data, "--markdown", str(md["rigs"])]),
        ("animation", ["benchmarks/animation.py", "--data", data, "--markdown", str(md["animation"])]),
        ("speed", ["benchmarks/speed.py", "--data", data, *(["--cgal", args.cgal] if args.cgal else [])]),
    ]
    sections = []
    for name, cmd in jobs:
        if name in skip:
            continue
        text, dt = _run(name, cmd)
        section = ROOT / md[name] if name in md else None
        if section is not None and section.exists():
            if not text.startswith("**"):
                text = section.read_text()
            section.unlink()
        sections.append(f"{titled(name, text.strip())}\n\n_({name}: {dt:.0f} s)_\n")
    command = "python benchmarks/results.py" + (f" --skip {args.skip}" if args.skip else "")
    head = (f"# modalparts: results on ../shared/data\n\nRegenerate: `{command}`\n\n"
            f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC; {_machine()}.\n\n")
    (DOCS / "RESULTS.md").write_text(head + "\n".join(sections))
    sys.stderr.write(f"results: wrote {DOCS / 'RESULTS.md'}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
