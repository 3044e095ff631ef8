"""Resolution and start independence on scan-sized meshes (issue 17): the parts at ``--max-points``
6000 and 5000 and from ``--initial-parts`` 10 and 20, each against the parts at 20000 points from the
default start.

    python benchmarks/resolution.py [--data ../shared/data] [--meshes horse-48k.ply armadillo-43k.obj]

Meshes from ``DATA/meshes``; labels compared vertex by vertex (1 - Rand index); target <= 0.05.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
RUNS = ({"max_points": 6000}, {"max_points": 5000}, {"max_points": 20000, "initial_parts": 10},
        {"max_points": 20000, "initial_parts": 20})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--meshes", nargs="+", default=["horse-48k.ply", "armadillo-43k.obj"])
    args = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import modalparts as mp
    from modalparts.evaluation.metrics import rand_distance

    lines = ["| mesh | reference (20000 points) | " + " | ".join(", ".join(f"{k} {v}" for k, v in r.items())
                                                         for r in RUNS) + " |",
             "|---|---|" + "---|" * len(RUNS)]
    for name in args.meshes:
        shape = mp.load(args.data / "meshes" / name)
        t = time.perf_counter()
        ref = mp.decompose(shape, rigging=False, max_points=20000)
        cells = [f"{ref.n_parts} parts, {time.perf_counter() - t:.0f} s"]
        for run in RUNS:
            dec = mp.decompose(shape, rigging=False, **run)
            cells.append(f"{rand_distance(dec.labels, ref.labels):.3f} ({dec.n_parts} parts)")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
        sys.stderr.write(lines[-1] + "\n")
    sys.stdout.write("\n".join(lines) + "\n\nEach cell: 1 - Rand index against the reference, vertex by vertex "
                     "(target <= 0.05; issue 17's resolution and start independence, issue 18's agreement with "
                     "the slow path).\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
