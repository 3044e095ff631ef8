"""Regenerate docs/RESULTS.md: every benchmark of modalparts on ../shared/data, one page.

    python benchmarks/results.py [--data ../shared/data] [--skip speed,robustness,...]

Runs, each in its own process, and collects their Markdown (pictures go to docs/results/):
- ``psb.py``: the Princeton benchmark's four measures on psb-dev, ours and the humans' (mesh input),
  with decompose's defaults (the hierarchy and the crease cuts), then the same with each model's
  vertices as a point cloud, then without both, without the creases and without the hierarchy;
- ``counts.py``: the automatic part count on synthetic shapes of known count;
- ``robustness.py``: the perturbations of the paper's Fig. 7 and more, against the clean result, with the
  defaults, without both (``--no-hierarchy --no-creases``) and without the creases;
- ``count_independence.py``: final decompositions from 5 and 12 initial parts, without and with the hierarchy;
- ``poses.py``: the horse's 10 poses against each other, with the defaults and without both;
- ``rigs.py``: our rig against the artist rigs (cow, cheburashka);
- ``core.py speed``: time and memory at scan scale.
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--skip", default="", help="comma-separated sections to leave out")
    args = ap.parse_args(argv)
    skip = set(filter(None, args.skip.split(",")))
    OUT.mkdir(parents=True, exist_ok=True)
    # the benchmarks run in ROOT: paths relative to it, so the commands they print hold on any machine
    data = os.path.relpath(args.data.resolve(), ROOT)
    out = OUT.relative_to(ROOT)
    # section files beside RESULTS.md, so the pictures they link are relative to docs/
    docs = DOCS.relative_to(ROOT)
    md = {k: docs / f".section-{k}.md" for k in ("psb", "psb_cloud", "psb_plain", "psb_hierarchy", "psb_creases",
                                                  "robustness", "robustness_plain", "robustness_hierarchy",
                                                  "count", "rigs", "counts")}

    def psb(name, *flags):
        return (name, ["benchmarks/psb.py", f"{data}/psb-dev", "--out", str(out / name), *flags,
                       "--markdown", str(md[name])])

    def robustness(name, *flags):
        return (name, ["benchmarks/robustness.py", "--data", data, "--out", str(out / name), *flags,
                       "--markdown", str(md[name])])

    # decompose's defaults first (the hierarchy and the crease cuts), then without them
    jobs = [
        psb("psb"),
        psb("psb_cloud", "--input", "cloud"),
        psb("psb_plain", "--no-hierarchy", "--no-creases"),
        psb("psb_hierarchy", "--no-creases"),
        psb("psb_creases", "--no-hierarchy"),
        ("counts", ["benchmarks/counts.py", "--markdown", str(md["counts"])]),
        robustness("robustness"),
        robustness("robustness_plain", "--no-hierarchy", "--no-creases"),
        robustness("robustness_hierarchy", "--no-creases"),
        ("count", ["benchmarks/count_independence.py", "--data", data, "--markdown", str(md["count"])]),
        ("poses", ["benchmarks/poses.py", "--data", data]),
        ("poses_plain", ["benchmarks/poses.py", "--data", data, "--no-hierarchy", "--no-creases"]),
        ("rigs", ["benchmarks/rigs.py", "--data", data, "--markdown", str(md["rigs"])]),
        ("speed", ["benchmarks/core.py", "speed", "--data", data]),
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
        sections.append(f"{text.strip()}\n\n_({name}: {dt:.0f} s)_\n")
    command = "python benchmarks/results.py" + (f" --skip {args.skip}" if args.skip else "")
    head = (f"# modalparts: results on ../shared/data\n\nRegenerate: `{command}`\n\n"
            f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC; {_machine()}.\n\n")
    (DOCS / "RESULTS.md").write_text(head + "\n".join(sections))
    sys.stderr.write(f"results: wrote {DOCS / 'RESULTS.md'}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
