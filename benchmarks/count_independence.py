"""Independence from the initial part count (the paper's Fig. 8b): start from 5 and from 12 parts.

    python benchmarks/count_independence.py [--data ../shared/data] [--models horse 1] [--counts 5 12]
                                            [--hierarchy-only] [--markdown PATH]

Models: ``horse`` (``DATA/poses/horse/1.obj``), a PSB id (``DATA/psb-dev/off/<id>.off``), ``psb-wide/<id>``,
a file of ``DATA/meshes`` (``horse-48k.ply``), a mesh path, or ``psb-wide``: the first two ids of each
category of ``DATA/psb-wide/ids.txt`` (the 20 models of ``invariance.py``);
default the horse and PSB model 1. For each model and each setting, boundary optimization alone
(``hierarchy=False``) and boundary optimization plus hierarchical refinement of every part
(``hierarchy=True``, Sec. 6.3), ``modalparts.decompose`` runs once per initial count (``initial_parts``
with the hierarchy, ``n_parts`` without; default 5 and 12; ``rng=0``, no rigging). Printed per model and
setting: 1 - Rand index between the two final decompositions over the input vertices
(``modalparts.evaluation.metrics.rand_distance``; target <= 0.05, issue 3), the same for the initial decompositions
of Sec. 5 on the analysis points (for scale), the part counts, and the seconds of the modal analysis
against boundary optimization plus hierarchy (issue 3's speed target: the latter no longer than the former).
The modal analysis is the paper's ``t_g`` (Table 1, "global typical vector fields"): the Hessian's assembly
plus its eigenmodes, ``timings["hessian"] + timings["modes"]``; the eigenmodes alone are shown too.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import modalparts as mp
from modalparts.evaluation.metrics import rand_distance

from invariance import first_ids
from options import add_flags, given

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
TARGET = 0.05


def say(text: str) -> None:
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


def expanded(data: Path, model: str) -> list:
    """`model` as tokens of :func:`model_path`: ``psb-wide`` is the first two ids of each category."""
    if model != "psb-wide":
        return [t for t in model.split(",") if t]
    return [f"psb-wide/{i}" for i in first_ids(data, 2)]


def model_path(data: Path, token: str) -> tuple[str, Path]:
    if (data / "poses" / token / "1.obj").exists():
        return token, data / "poses" / token / "1.obj"
    if token.isdigit():
        return f"psb{token}", data / "psb-dev" / "off" / f"{token}.off"
    wide = token.removeprefix("psb-wide/")
    if wide != token and wide.isdigit():
        return f"wide{wide}", data / "psb-wide" / "off" / f"{wide}.off"
    if (data / "meshes" / token).exists():
        return Path(token).stem, data / "meshes" / token
    return Path(token).stem, Path(token)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--models", nargs="+", default=["horse", "1"])
    ap.add_argument("--counts", nargs=2, type=int, default=[5, 12], metavar=("FEW", "MANY"))
    ap.add_argument("--markdown", type=Path, default=None)
    ap.add_argument("--hierarchy-only", action="store_true",
                    help="only the runs with the hierarchy (initial_parts), the ones the target is about")
    add_flags(ap, ["creases"])  # the hierarchy runs both ways
    args = ap.parse_args(argv)
    opts = given(args, ["creases"])
    few, many = args.counts
    t0 = time.perf_counter()
    lines = [f"| model | hierarchy | 1 - RI final ({few} vs {many}) | 1 - RI initial | parts from {few} | "
             f"parts from {many} | modes s ({few} / {many}) | Hessian + modes s ({few} / {many}) | "
             f"boundary + hierarchy s ({few} / {many}) | "
             f"total s ({few} / {many}) | <= {TARGET:g} |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    results = []
    for token in (t for m in args.models for t in expanded(args.data, m)):
        name, path = model_path(args.data, token)
        if not path.exists():
            raise SystemExit(f"count_independence.py: no {path}")
        shape = mp.load(path)
        for hierarchy in (True,) if args.hierarchy_only else (False, True):
            decs = []
            for n in (few, many):
                say(f"[{name}] hierarchy={hierarchy} n_parts={n} ...")
                count = {"initial_parts": n} if hierarchy else {"n_parts": n}  # the hierarchy settles its own count
                dec = mp.decompose(shape, rng=0, refine=True, hierarchy=hierarchy, rigging=False, **count, **opts)
                say(f"[{name}]   -> {dec.n_parts} parts, {dec.timings['total']:.1f} s")
                decs.append(dec)
            a, b = decs
            final = rand_distance(a.labels, b.labels)
            initial = rand_distance(a.clustering.labels, b.clustering.labels)
            late = [d.timings.get("boundary", 0.0) + d.timings.get("hierarchy", 0.0) for d in decs]
            modal = [d.timings["hessian"] + d.timings["modes"] for d in decs]  # the paper's t_g
            results.append((name, hierarchy, final, late, modal, [d.timings["modes"] for d in decs]))
            lines.append(
                f"| {name} | {'yes' if hierarchy else 'no'} | {final:.3f} | {initial:.3f} | {a.n_parts} | "
                f"{b.n_parts} | {a.timings['modes']:.2f} / {b.timings['modes']:.2f} | "
                f"{modal[0]:.2f} / {modal[1]:.2f} | "
                f"{late[0]:.2f} / {late[1]:.2f} | {a.timings['total']:.1f} / {b.timings['total']:.1f} | "
                f"{'yes' if final <= TARGET else '**no**'} |")
    finals = [r[2] for r in results if r[1]]
    if finals:
        lines += ["", f"With the hierarchy: {sum(f <= TARGET for f in finals)} of {len(finals)} models within "
                  f"{TARGET:g}, mean {sum(finals) / len(finals):.3f}, worst {max(finals):.3f}."]
    lines += ["", f"Targets (issue 3): final 1 - RI between {few} and {many} initial parts <= {TARGET:g}; "
              "boundary + hierarchy no slower than the modal analysis (Hessian + modes):", ""]
    for name, hierarchy, final, late, modal, modes in results:
        speed = all(t <= m for t, m in zip(late, modal, strict=True))
        alone = all(t <= m for t, m in zip(late, modes, strict=True))
        lines.append(f"- {name}, hierarchy={'yes' if hierarchy else 'no'}: 1 - RI {final:.3f} "
                     f"({'met' if final <= TARGET else '**not met**'}); boundary + hierarchy "
                     f"{late[0]:.2f} / {late[1]:.2f} s vs modal analysis {modal[0]:.2f} / {modal[1]:.2f} s "
                     f"({'met' if speed else '**not met**'}; against the eigenmodes alone, {modes[0]:.2f} / "
                     f"{modes[1]:.2f} s: {'also met' if alone else '**not met**'})")
    print("\n".join(lines))
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")
    if args.markdown:
        cmd = "python benchmarks/count_independence.py " + shlex.join(sys.argv[1:] if argv is None else argv)
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        title = "## Independence from the initial part count" + ("" if args.creases is None else
                                                                  ", creases" if args.creases else ", no creases")
        args.markdown.write_text("\n".join([title, "",
                                            f"Regenerate: `{cmd}`", "", *lines]) + "\n")
        say(f"wrote {args.markdown}")


if __name__ == "__main__":
    main()
