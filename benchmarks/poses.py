"""Pose independence: decompose the horse in its 10 poses (identical connectivity)
and compare every pair's labels vertex by vertex (1 - Rand index).

    python benchmarks/poses.py [--data ../shared/data] [--no-refine] [--[no-]hierarchy] [--[no-]creases]

Target (issue 3): any two poses agree to 1 - Rand index <= 0.05.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import modalparts as mp
from modalparts.metrics import rand_distance

from options import add_flags, given

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--no-refine", dest="refine", action="store_false")
    add_flags(ap)
    args = ap.parse_args()
    opts = given(args)
    files = sorted((args.data / "poses" / "horse").glob("*.obj"), key=lambda p: int(p.stem))
    runs = [mp.decompose(mp.load(f), refine=args.refine, rigging=False, **opts) for f in files]
    n = len(runs)
    D = np.array([[rand_distance(a.labels, b.labels) for b in runs] for a in runs])
    p = runs[0].parameters
    print(f"## Pose independence: the horse's {len(files)} poses (refine={args.refine}, hierarchy={p['hierarchy']}, "
          f"creases={p['creases']})\n")
    print("| pose | parts | mean 1 - RI to the other poses | worst |")
    print("|---|---|---|---|")
    for i, (f, r) in enumerate(zip(files, runs, strict=True)):
        others = np.delete(D[i], i)
        print(f"| {f.stem} | {r.n_parts} | {others.mean():.3f} | {others.max():.3f} |")
    iu = np.triu_indices(n, 1)
    print(f"\nall pairs: mean {D[iu].mean():.3f}, worst {D[iu].max():.3f}, "
          f"pairs <= 0.05: {(D[iu] <= 0.05).sum()} of {len(iu[0])}")


if __name__ == "__main__":
    main()
