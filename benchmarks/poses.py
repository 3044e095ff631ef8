"""Pose independence: decompose each shape of ``DATA/poses`` (the horse, cat and lion, 9-10 poses
each, identical connectivity) in every pose and compare every pair's labels vertex by vertex
(1 - Rand index).

    python benchmarks/poses.py [--data ../shared/data] [--shapes horse cat lion] [--max-points N]
                               [--jobs N] [--no-refine] [--[no-]hierarchy] [--[no-]creases]

Target (issue 17): any two poses of a shape agree to 1 - Rand index <= 0.05.
"""

from __future__ import annotations

import argparse
import os
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np

import modalparts as mp
from modalparts.evaluation.metrics import rand_distance

from options import add_flags, given

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def _labels(path: Path, options: dict):
    dec = mp.decompose(mp.load(path), rigging=False, **options)
    return dec.labels, dec.n_parts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--shapes", nargs="+", default=["horse", "cat", "lion"])
    ap.add_argument("--max-points", type=int, default=None, help="decompose's analysis cap (default its own)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--no-refine", dest="refine", action="store_false")
    add_flags(ap)
    args = ap.parse_args()
    opts = {**given(args), "refine": args.refine}
    if args.max_points:
        opts["max_points"] = args.max_points
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    print(f"## Pose independence ({', '.join(f'{k}={v}' for k, v in opts.items()) or 'defaults'})\n")
    print("| shape | pose | parts | mean 1 - RI to the other poses | worst |")
    print("|---|---|---|---|---|")
    summary = []
    with ProcessPoolExecutor(args.jobs) as ex:
        for name in args.shapes:
            files = sorted((args.data / "poses" / name).glob("*.obj"), key=lambda p: int(p.stem))
            runs = list(ex.map(partial(_labels, options=opts), files))
            D = np.array([[rand_distance(a, b) for b, _ in runs] for a, _ in runs])
            for i, (f, (_, parts)) in enumerate(zip(files, runs, strict=True)):
                others = np.delete(D[i], i)
                print(f"| {name} | {f.stem} | {parts} | {others.mean():.3f} | {others.max():.3f} |")
            iu = np.triu_indices(len(runs), 1)
            summary.append(f"{name}: all pairs mean {D[iu].mean():.3f}, worst {D[iu].max():.3f}, "
                           f"pairs <= 0.05: {(D[iu] <= 0.05).sum()} of {len(iu[0])}")
    print("\n" + "\n".join(summary))


if __name__ == "__main__":
    main()
