"""The batch's speed-up and its engine's overhead, as a user waits for them (issue 21).

    python benchmarks/batch_speed.py [--data ../shared/data/psb-wide/off] [--every 1] [--jobs 2]
                                     [--out DIR] [--tiny 20]

1. The same inputs (every ``--every``-th file of ``--data``) one after another, ``modalparts decompose
   FILES -o OUT/seq --no-preview --no-rig`` in one process, then ``modalparts batch @list -o OUT/batch
   --jobs N`` with the same options: both wall-clocks, their ratio [target >= 1.8x on 2 cores for
   psb-wide's 161], and whether every ``labels.txt`` is the same.
2. The engine's overhead per task: ``--tiny`` copies of a 182-vertex tube (``n_modes=10``) through
   ``modalparts.batch`` on a started one-worker cluster, after one warm-up task: the wall-clock less
   the tasks' own seconds, per task [target < 0.5 s].
3. The modelled wall-clock on 1, 16 and 256 workers from the batch's per-task times
   (``batch_model.py``).
"""

from __future__ import annotations

import argparse
import filecmp
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_DATA = HERE.parents[1] / "shared" / "data" / "psb-wide" / "off"
FLAGS = ("--no-preview", "--no-rig")


def _wall(argv: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def overhead(n: int, root: Path) -> float:
    """Seconds of engine per task: `n` tiny inputs on a started one-worker cluster, after a warm-up."""
    sys.path.insert(0, str(HERE.parent / "tests"))
    from modalparts.batch import batch, local_client

    from shapes import revolution  # noqa: PLC0415 - the tests' own small shapes

    p, f = revolution(np.linspace(0.0, 2.0, 15), np.full(15, 0.2), n_around=12)
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in p] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    files = []
    for k in range(n + 1):
        files.append(root / "tiny" / f"t{k}.obj")
        files[-1].parent.mkdir(parents=True, exist_ok=True)
        files[-1].write_text("\n".join(lines) + "\n")
    with local_client(1) as client:
        batch([str(files[0])], root / "tiny-out", client=client, preview=False, rigging=False, n_modes=10)
        t = time.perf_counter()
        rows = batch([str(q) for q in files[1:]], root / "tiny-out", client=client, preview=False, rigging=False,
                     n_modes=10)
        wall = time.perf_counter() - t
    return (wall - sum(r["seconds"] for r in rows)) / n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--tiny", type=int, default=20)
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="batch-speed-"))
    out.mkdir(parents=True, exist_ok=True)
    files = sorted(args.data.glob("*.off"), key=lambda q: (len(q.stem), q.stem))[::args.every]
    listing = out / "inputs.txt"
    listing.write_text("\n".join(str(q) for q in files) + "\n")
    seq = _wall(["modalparts", "decompose", *map(str, files), "-o", str(out / "seq"), *FLAGS])
    bat = _wall(["modalparts", "batch", f"@{listing}", "-o", str(out / "batch"), "--jobs", str(args.jobs), *FLAGS])
    same = all(filecmp.cmp(out / "seq" / q.stem / "labels.txt", out / "batch" / q.stem / "labels.txt", shallow=False)
               for q in files)
    per_task = overhead(args.tiny, out)
    rows = [json.loads(line) for line in (out / "batch" / "index.jsonl").read_text().splitlines() if line.strip()]
    t = np.array([r["seconds"] for r in rows if r["status"] == "ok"])
    sys.stdout.write(
        f"{len(files)} inputs of {args.data}\n"
        f"one after another (modalparts decompose): {seq:.1f} s\n"
        f"modalparts batch --jobs {args.jobs}: {bat:.1f} s, {seq / bat:.2f}x [target >= 1.8x]; "
        f"labels {'the same' if same else 'DIFFERENT'}\n"
        f"engine overhead per task ({args.tiny} tiny inputs, one worker): {per_task * 1000:.0f} ms [target < 500 ms]\n"
        f"tasks: {t.mean():.2f} s each on average, {t.sum():.0f} s in all\n\n")
    from batch_model import main as model  # noqa: PLC0415

    model([str(out / "batch" / "index.jsonl")])
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
