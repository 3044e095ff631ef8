"""How long a batch takes on W workers, modelled from the per-task times a real batch measured (issue 21).

    python benchmarks/batch_model.py OUTROOT/index.jsonl [--workers 1 16 256] [--shapes 10000]
                                     [--start 2.1] [--overhead 0.003]

Reads the ``seconds`` of every ``ok`` row of a ``modalparts batch`` index (each task's wall-clock inside
its worker: loading, decompose, writing), e.g. the one ``python benchmarks/psb.py
../shared/data/psb-wide --batch --jobs 2`` leaves in ``OUT/batch/``. For each worker count the
makespan is that of the batch's own schedule (the largest inputs first, a task to whichever worker is
free first), each task costing its measured time plus the engine's per-task overhead, after the start
of the cluster. "A dataset of N shapes" draws N task times from the measured ones (seed 0). The model
assumes one core per worker, as in the measurement, and a file system that keeps up; it does not model
a worker's death or a scheduler far away.
"""

from __future__ import annotations

import argparse
import heapq
import json
import sys
from pathlib import Path

import numpy as np


def makespan(seconds: np.ndarray, workers: int, *, start: float, overhead: float) -> float:
    """Wall-clock of `seconds` tasks, the longest first, on `workers` (list scheduling)."""
    free = [0.0] * min(workers, len(seconds))
    for t in np.sort(seconds)[::-1]:
        heapq.heappush(free, heapq.heappop(free) + float(t) + overhead)
    return start + max(free)


def _clock(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.1f} min" if s < 600 else f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("index", type=Path)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 16, 256])
    ap.add_argument("--shapes", type=int, default=10000, help="the size of the larger, drawn dataset")
    ap.add_argument("--start", type=float, default=2.1, help="seconds to start the cluster (measured: local 2.1)")
    ap.add_argument("--overhead", type=float, default=0.003, help="the engine's seconds per task (measured 0.003)")
    args = ap.parse_args(argv)
    rows = [json.loads(line) for line in args.index.read_text().splitlines() if line.strip()]
    t = np.array([r["seconds"] for r in rows if r["status"] == "ok"], np.float64)
    if not len(t):
        sys.exit(f"batch_model.py: no ok rows in {args.index}")
    drawn = np.random.default_rng(0).choice(t, size=args.shapes, replace=True)
    out = [f"{len(t)} measured tasks: {t.mean():.2f} s each on average ({t.min():.2f}-{t.max():.2f} s), "
           f"{t.sum():.0f} s in all", "",
           "| dataset | " + " | ".join(f"{w} worker{'s' * (w > 1)}" for w in args.workers) + " |",
           "|---|" + "---|" * len(args.workers)]
    for name, times in ((f"the measured {len(t)} shapes", t), (f"{args.shapes:,} shapes like them", drawn)):
        cells = [_clock(makespan(times, w, start=args.start, overhead=args.overhead)) for w in args.workers]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    sys.stdout.write("\n".join(out) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
