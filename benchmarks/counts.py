"""The automatic part count (Fig. 4) on synthetic shapes whose true count is known.

    python benchmarks/counts.py [--markdown PATH]

Shapes, built by ``tests/shapes.py``: capsule chains of 3-6 segments (straight-ish, the default bend of
35 degrees), chains of 3, 4 and 5 bent by -20 to 70 degrees, and point-cloud stars of 3-6 limbs around a
body (true count: limbs + 1). Each is decomposed with the automatic count (``modalparts.decompose``,
``refine=False``: the count is chosen in Sec. 5) and printed: the true count, the chosen count, the
agreement of the labels with the truth (best matching, fraction of points), the five highest knee
scores of the error curve (``modalparts.segmentation.clustering.choose_count``) and the log error at every count up
to 10. The margin (best score minus the runner-up) says how near a wrong choice was.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import modalparts as mp  # noqa: E402
from shapes import agreement, capsule_chain, limb_star  # noqa: E402


def shapes():
    for n in (3, 4, 5, 6):
        p, f, lab = capsule_chain(n)
        yield f"chain {n}", mp.Shape(p, f), n, lab
    for n, bend in ((4, 60.0), (4, -20.0), (4, 10.0), (5, 40.0), (3, 70.0)):
        p, f, lab = capsule_chain(n, bend=bend)
        yield f"chain {n}, bend {bend:g}", mp.Shape(p, f), n, lab
    for n in (3, 4, 5, 6):
        p, lab = limb_star(n)
        yield f"star {n} (cloud)", mp.Shape(p), n + 1, lab


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--markdown", type=Path, help="also write the table to this Markdown file")
    args = ap.parse_args(argv)
    lines = ["| shape | true | chosen | agreement | margin | top knee scores | log error, counts 1-10 |",
             "|---|---|---|---|---|---|---|"]
    right = 0
    total = 0
    t0 = time.perf_counter()
    for name, shape, want, truth in shapes():
        dec = mp.decompose(shape, refine=False, rigging=False)
        c = dec.clustering
        score = np.where(np.isfinite(c.curvature), c.curvature, -np.inf)
        top = np.argsort(-score, kind="stable")[:5]
        margin = score[top[0]] - score[top[1]]
        logs = " ".join(f"{v:.2f}" for n, v in zip(c.counts, np.log(c.peak_error)) if n <= 10)
        ok = dec.n_parts == want
        right += ok
        total += 1
        lines.append(f"| {name} | {want} | {dec.n_parts}{'' if ok else ' **wrong**'} | "
                     f"{agreement(dec.labels, truth):.3f} | {margin:.2f} | "
                     + ", ".join(f"{c.counts[i]}: {score[i]:.2f}" for i in top) + f" | {logs} |")
        sys.stderr.write(f"{name}: true {want}, chosen {dec.n_parts}\n")
    lines += ["", f"{right} of {total} counts right, {time.perf_counter() - t0:.0f} s.",
              "", "Command: `python benchmarks/counts.py" + (f" {shlex.join(argv)}`" if argv else "`")]
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        args.markdown.write_text("## Automatic part count on synthetic shapes\n\n" + text + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
