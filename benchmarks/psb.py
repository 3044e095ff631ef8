"""Princeton Segmentation Benchmark: modalparts against the human segmentations.

    python benchmarks/psb.py DATA_DIR [--out DIR] [--models 1,81] [--half odd|even] [--jobs N]
                             [--batch] [--parts auto|benchmark] [--reuse] [--markdown PATH] [--input mesh|cloud]
                             [--[no-]hierarchy] [--[no-]creases] [--set KEY=VALUE ...]

DATA_DIR is laid out like ../shared/data/psb-dev: ``off/<id>.off`` and
``seg/<id>/*.seg`` (the human segmentations), optionally ``nSeg-ByModel.txt``
(line i: the benchmark's segment count of model i, for ``--parts benchmark``).
For every model: ``modalparts.decompose`` (automatic part count by default),
our face labels written to ``OUT/seg/<id>.seg``, the four measures of
Chen et al. 2009 (modalparts.evaluation.metrics.evaluate, mean over the humans) and the
humans' own leave-one-out baseline (modalparts.evaluation.metrics.leave_one_out).
Printed: Markdown tables per model, per category (the PSB's blocks of 20 ids)
and overall, modalparts and humans side by side, with seconds per model;
written: a bar chart per measure over the categories, ``OUT/psb_<measure>.png``,
and with ``--markdown`` the same tables in a Markdown file.
``--reuse`` scores existing ``OUT/seg/<id>.seg`` files instead of decomposing again.
``--jobs N`` runs N models at a time (one BLAS thread each); ``--batch`` runs the
decompositions through ``modalparts.batch`` on a local Dask cluster of N workers instead
(results in ``OUT/batch/<id>/`` as ``modalparts batch`` writes them, then scored); ``--half odd`` keeps
the odd ids (the half that thresholds are chosen on), ``--half even`` the other.
``--set KEY=VALUE`` passes a keyword to ``decompose`` (a Python literal).
``--modes-cache DIR`` keeps every model's modes in DIR, keyed by a hash of its
Hessian, so that reruns which change only the later stages skip the eigensolve.
Where ``../shared/peers/cgal_sdf/psb-wide.tsv`` scores a model, CGAL SDF's
1 - Rand index is shown beside ours. ``OUT/rows.json`` keeps every figure.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import platform
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from modalparts import Shape, decompose, load
from modalparts.export import write_seg
from modalparts.evaluation.metrics import evaluate, leave_one_out
from modalparts.pipeline import face_labels_from_vertices

from options import add_flags, given

# PSB 1.0 README: 19 categories of 20 consecutive ids (261-280, Spring, excluded from its study)
CATEGORIES = ("Human", "Cup", "Glasses", "Airplane", "Ant", "Chair", "Octopus", "Table", "Teddy", "Hand", "Plier",
              "Fish", "Bird", "Spring", "Armadillo", "Bust", "Mech", "Bearing", "Vase", "Fourleg")

# (key of modalparts.evaluation.metrics, column title, shown for the humans too)
COLUMNS = (
    ("cut_discrepancy", "CD", True),
    ("hamming", "HD", True),
    ("missing_rate", "Rm", False),
    ("false_alarm_rate", "Rf", False),
    ("rand_distance", "1-RI", True),
    ("gce", "GCE", True),
    ("lce", "LCE", True),
)
CHARTS = (("cut_discrepancy", "Cut Discrepancy"), ("hamming", "Hamming Distance"),
          ("rand_distance", "Rand Index (1 - RI)"), ("gce", "Global Consistency Error"),
          ("lce", "Local Consistency Error"))


CGAL_TSV = Path(__file__).resolve().parents[2] / "shared" / "peers" / "cgal_sdf" / "psb-wide.tsv"


def cgal_scores() -> dict[int, float]:
    """CGAL SDF's 1 - Rand index per model id, where the peer's table has it."""
    if not CGAL_TSV.exists():
        return {}
    rows = [line.split("\t") for line in CGAL_TSV.read_text().splitlines()[1:] if line.strip()]
    return {int(r[0]): float(r[2]) for r in rows}


def category(model_id: int) -> str:
    return CATEGORIES[(model_id - 1) // 20] if 1 <= model_id <= 20 * len(CATEGORIES) else "other"


def say(text: str) -> None:
    sys.stderr.write(text + "\n")
    sys.stderr.flush()


def model_ids(data: Path, wanted: str | None, half: str | None = None) -> list[int]:
    have = sorted(int(p.stem) for p in (data / "off").glob("*.off") if p.stem.isdigit())
    if half:
        have = [i for i in have if i % 2 == (1 if half == "odd" else 0)]
    if not wanted:
        return have
    ids = [int(t) for t in wanted.split(",") if t.strip()]
    missing = [i for i in ids if i not in have]
    if missing:
        raise SystemExit(f"psb.py: no off/<id>.off in {data} for model(s) {', '.join(map(str, missing))}")
    return ids


def target_counts(data: Path) -> list[int]:
    f = data / "nSeg-ByModel.txt"
    return [int(t) for t in f.read_text().split()] if f.exists() else []


def cache_modes(folder: Path) -> None:
    """Make ``decompose`` load the modes of a Hessian seen before from `folder`, and save new ones there."""
    import hashlib
    import pickle

    from modalparts import pipeline

    solve = pipeline.lowest_first

    def cached(H, n_modes, first, **kw):
        h = hashlib.sha1()
        for a in (H.indptr, H.indices, H.data):
            h.update(a.tobytes())
        h.update(repr((H.shape, n_modes, first, kw.get("backend"))).encode())
        path = folder / f"{h.hexdigest()}.pkl"
        if path.exists():
            low, full = pickle.loads(path.read_bytes())
        else:
            low, rest = solve(H, n_modes, first, **kw)
            full = None if rest is None else rest()
            folder.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(pickle.dumps((low, full)))
            tmp.replace(path)
        return low, (None if full is None else lambda: full)

    pipeline.lowest_first = cached


def run_model(data: Path, out: Path, mid: int, *, parts: str, targets: list[int], reuse: bool,
              cloud: bool = False, options: dict | None = None, modes_cache: Path | None = None) -> dict:
    if modes_cache is not None:
        cache_modes(modes_cache)
    shape = load(data / "off" / f"{mid}.off")
    human_files = sorted((data / "seg" / str(mid)).glob("*.seg"))
    humans = [np.loadtxt(p, dtype=np.int64, ndmin=1) for p in human_files]
    seg_path = out / "seg" / f"{mid}.seg"
    seconds = float("nan")
    if reuse and seg_path.exists():
        labels = np.loadtxt(seg_path, dtype=np.int64, ndmin=1)
    else:
        n_parts = None
        if parts == "benchmark":
            if mid - 1 >= len(targets):
                raise SystemExit(f"psb.py: nSeg-ByModel.txt has no count for model {mid}")
            n_parts = targets[mid - 1]
        t = time.perf_counter()
        if cloud:  # the vertices alone, as a point cloud; faces take their vertices' parts
            dec = decompose(Shape(shape.points, None, name=shape.name), n_parts=n_parts, rigging=False,
                            **(options or {}))
            labels = face_labels_from_vertices(shape.faces, dec.labels)
        else:
            dec = decompose(shape, n_parts=n_parts, rigging=False, **(options or {}))
            labels = dec.face_labels
        seconds = time.perf_counter() - t
        write_seg(seg_path, labels)
    t = time.perf_counter()
    ours = evaluate(labels, shape.points, shape.faces, humans)
    human = leave_one_out(humans, shape.points, shape.faces) if len(humans) > 1 else None
    t_eval = time.perf_counter() - t
    return {"cgal": cgal_scores().get(mid),
        "id": mid, "category": category(mid), "faces": len(shape.faces), "parts": len(np.unique(labels)),
        "human_parts": float(np.median([len(np.unique(h)) for h in humans])), "n_humans": len(humans),
        "seconds": seconds, "eval_seconds": t_eval, "ours": ours, "human": human,
    }


def decompose_batch(data: Path, out: Path, ids: list[int], *, parts: str, targets: list[int], cloud: bool,
                    options: dict, modes_cache: Path | None, jobs: int) -> dict[int, float]:
    """Decompose the models `ids` through ``modalparts.batch`` on a local cluster of `jobs` workers and write
    their ``OUT/seg/<id>.seg``; each model's decompose seconds (its summary's total)."""
    from modalparts.batch import batch, local_client

    inputs = {mid: data / "off" / f"{mid}.off" for mid in ids}
    if cloud:  # the vertices alone, as a point cloud file
        (out / "clouds").mkdir(parents=True, exist_ok=True)
        for mid in ids:
            inputs[mid] = out / "clouds" / f"{mid}.npy"
            np.save(inputs[mid], load(data / "off" / f"{mid}.off").points)
    groups: dict[int | None, list[int]] = {}
    for mid in ids:  # one batch per part count (the benchmark's counts differ by model)
        if parts == "benchmark" and mid - 1 >= len(targets):
            raise SystemExit(f"psb.py: nSeg-ByModel.txt has no count for model {mid}")
        groups.setdefault(targets[mid - 1] if parts == "benchmark" else None, []).append(mid)
    seconds, failed = {}, []
    with local_client(jobs) as client:
        if modes_cache is not None:
            client.run(cache_modes, modes_cache)
        for n_parts, group in groups.items():
            root = out / ("batch" if n_parts is None else f"batch-k{n_parts}")
            # the largest models first: the batch orders its tasks by file size
            rows = batch([str(inputs[m]) for m in group], root, client=client, n_parts=n_parts, rigging=False,
                         preview=False, **options)
            for mid, row in zip(group, rows, strict=True):
                if row["status"] != "ok":
                    failed.append(f"{mid}: {row['error']}")
                    continue
                folder = root / row["output"]
                if cloud:
                    shape = load(data / "off" / f"{mid}.off")
                    labels = face_labels_from_vertices(shape.faces, np.loadtxt(folder / "labels.txt", dtype=np.int64))
                else:
                    labels = np.loadtxt(folder / "faces.seg", dtype=np.int64, ndmin=1)
                write_seg(out / "seg" / f"{mid}.seg", labels)
                seconds[mid] = json.loads((folder / "summary.json").read_text())["timings"]["total"]
    if failed:
        raise SystemExit("psb.py: the batch failed on model(s) " + "; ".join(failed))
    return seconds


def fmt(x) -> str:
    return "-" if x is None or not np.isfinite(x) else f"{x:.3f}"


def measure_cells(ours: dict, human: dict | None) -> list[str]:
    cells = []
    for key, _, with_human in COLUMNS:
        cells.append(fmt(ours[key]))
        if with_human:
            cells.append(fmt(human[key] if human else None))
    return cells


def measure_header() -> list[str]:
    head = []
    for _, title, with_human in COLUMNS:
        head += [title, f"{title} humans"] if with_human else [title]
    return head


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def mean_scores(rows: list[dict], side: str) -> dict | None:
    got = [r[side] for r in rows if r[side] is not None]
    if not got:
        return None
    out = {}
    for key, _, _ in COLUMNS:
        x = np.array([g[key] for g in got], dtype=float)
        x = x[np.isfinite(x)]
        out[key] = float(x.mean()) if len(x) else float("nan")
    return out


def group(rows: list[dict]) -> list[tuple[str, list[dict]]]:
    names = [c for c in (*CATEGORIES, "other") if any(r["category"] == c for r in rows)]
    return [(c, [r for r in rows if r["category"] == c]) for c in names]


def mean_seconds(rows):
    s = np.array([r["seconds"] for r in rows], dtype=float)
    s = s[np.isfinite(s)]
    return f"{s.mean():.1f}" if len(s) else "-"


def mean_cgal(rows: list[dict]) -> str:
    x = [r["cgal"] for r in rows if r.get("cgal") is not None]
    return fmt(float(np.mean(x))) if len(x) == len(rows) and x else "-"


def tables(rows: list[dict]) -> str:
    per_model = table(
        ["model", "category", "faces", "parts", "human parts (median)", "humans", "decompose s", *measure_header(),
         "1-RI CGAL SDF"],
        [[str(r["id"]), r["category"], str(r["faces"]), str(r["parts"]), f"{r['human_parts']:g}", str(r["n_humans"]),
          "-" if not np.isfinite(r["seconds"]) else f"{r['seconds']:.1f}",
          *measure_cells(r["ours"], r["human"]), fmt(r.get("cgal"))] for r in rows],
    )
    per_cat = table(
        ["category", "models", "s / model", *measure_header(), "1-RI CGAL SDF"],
        [[c, str(len(g)), mean_seconds(g), *measure_cells(mean_scores(g, "ours"), mean_scores(g, "human")),
          mean_cgal(g)] for c, g in group(rows)],
    )
    halves = [("odd ids", [r for r in rows if r["id"] % 2]), ("even ids", [r for r in rows if not r["id"] % 2])]
    overall = table(
        ["", "models", "s / model", *measure_header(), "1-RI CGAL SDF"],
        [[name, str(len(g)), mean_seconds(g), *measure_cells(mean_scores(g, "ours"), mean_scores(g, "human")),
          mean_cgal(g)] for name, g in [("all models", rows), *halves] if g],
    )
    cats = [(c, g) for c, g in group(rows) if all(r.get("cgal") is not None for r in g)]
    ahead = sum(mean_scores(g, "ours")["rand_distance"] < float(np.mean([r["cgal"] for r in g])) for _, g in cats)
    worst = sorted(rows, key=lambda r: -r["ours"]["rand_distance"])[:10]
    overall += (f"\nAhead of CGAL SDF (1-RI) in {ahead} of {len(cats)} categories. Worst models (1-RI): "
                + ", ".join(f"{r['id']} {r['ours']['rand_distance']:.3f} ({r['parts']} parts)" for r in worst)
                + ".\n") if cats else ""
    return (
        "### Per model\n\n" + per_model
        + "\n### Per category (mean over its models)\n\n" + per_cat
        + "\n### Overall (mean over all models)\n\n" + overall
        + "\nLower is better for every measure. modalparts: mean over each model's human segmentations; "
        "humans: each human segmentation against the other humans of the same model (leave-one-out). "
        "CD, HD/Rm/Rf area-weighted or along edges as in the benchmark's segEval; 1-RI, GCE, LCE count faces. "
        "CD is left out where undefined (a single segment).\n"
    )


def charts(rows: list[dict], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [*group(rows), ("all", rows)]
    names = [c for c, _ in groups]
    ours = [mean_scores(g, "ours") for _, g in groups]
    human = [mean_scores(g, "human") for _, g in groups]
    x = np.arange(len(names))
    paths = []
    for key, title in CHARTS:
        fig, ax = plt.subplots(figsize=(max(4.0, 0.9 * len(names) + 1.5), 3.2), dpi=120)
        ax.bar(x - 0.2, [o[key] for o in ours], 0.4, label="modalparts", color="#d95f02")
        ax.bar(x + 0.2, [h[key] if h else np.nan for h in human], 0.4, label="humans (leave-one-out)",
               color="#7570b3")
        ax.set_xticks(x, names, rotation=30, ha="right")
        ax.set_ylabel(title + " (lower is better)", fontsize=8)
        ax.set_title(f"PSB: {title}", fontsize=10)
        ax.legend(fontsize=7, frameon=False)
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        path = out / f"psb_{key}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    system = f"{platform.system()} {platform.release()}"
    return f"{cpu}, {os.cpu_count()} cores, {system}, Python {platform.python_version()}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", type=Path, metavar="DATA_DIR", help="folder with off/<id>.off and seg/<id>/*.seg")
    ap.add_argument("--out", type=Path, default=Path("psb-out"), help="output folder (default ./psb-out)")
    ap.add_argument("--models", metavar="IDS", help="comma-separated model ids (default: every off/*.off)")
    ap.add_argument("--parts", choices=("auto", "benchmark"), default="auto",
                    help="part count: automatic (default) or nSeg-ByModel.txt's")
    ap.add_argument("--reuse", action="store_true", help="score existing OUT/seg/<id>.seg, do not decompose")
    ap.add_argument("--markdown", type=Path, metavar="PATH", help="also write the tables to this Markdown file")
    ap.add_argument("--input", choices=("mesh", "cloud"), default="mesh",
                    help="decompose the mesh, or its vertices alone as a point cloud (faces labelled from them)")
    ap.add_argument("--modes-cache", type=Path, metavar="DIR", help="reuse the modes of a Hessian seen before")
    ap.add_argument("--half", choices=("odd", "even"), help="only the odd (tuning) or the even (reporting) ids")
    ap.add_argument("--jobs", type=int, default=1, help="models decomposed at a time (default 1)")
    ap.add_argument("--batch", action="store_true",
                    help="decompose through modalparts.batch on a local Dask cluster of --jobs workers")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a decompose keyword, VALUE a Python literal (repeatable)")
    add_flags(ap)
    args = ap.parse_args(argv)
    options = given(args)
    for item in args.set:
        key, _, value = item.partition("=")
        try:
            options[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            options[key] = value
    hierarchy = args.hierarchy is not False
    creases = args.creases is not False
    if not (args.data / "off").is_dir():
        raise SystemExit(f"psb.py: {args.data} has no off/ folder")
    ids = model_ids(args.data, args.models, args.half)
    (args.out / "seg").mkdir(parents=True, exist_ok=True)
    targets = target_counts(args.data)
    rows = []
    t0 = time.perf_counter()
    kw = {"parts": args.parts, "targets": targets, "reuse": args.reuse, "cloud": args.input == "cloud",
          "options": options, "modes_cache": args.modes_cache}
    batch_seconds = {}
    if args.batch and not args.reuse:  # decompose on Dask first, then score the seg files it wrote
        batch_seconds = decompose_batch(args.data, args.out, ids, parts=args.parts, targets=targets,
                                        cloud=args.input == "cloud", options=options, modes_cache=args.modes_cache,
                                        jobs=args.jobs)
        kw.update(reuse=True, modes_cache=None)
    if args.jobs > 1:
        os.environ.update({k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")})
        pool = ProcessPoolExecutor(args.jobs)
        # the largest models first, so that the last ones to finish are short
        order = sorted(ids, key=lambda m: -(args.data / "off" / f"{m}.off").stat().st_size)
        futures = {mid: pool.submit(run_model, args.data, args.out, mid, **kw) for mid in order}
        results = (futures[mid].result() for mid in ids)
    else:
        results = (run_model(args.data, args.out, mid, **kw) for mid in ids)
    for r in results:
        mid = r["id"]
        r["seconds"] = batch_seconds.get(mid, r["seconds"])
        say(f"model {mid} ({r['category']}, {r['faces']} faces): {r['parts']} parts, decompose {fmt(r['seconds'])} s, "
            f"evaluation {r['eval_seconds']:.2f} s; 1-RI {fmt(r['ours']['rand_distance'])} "
            f"(humans {fmt(r['human']['rand_distance'] if r['human'] else None)})")
        rows.append(r)
    (args.out / "rows.json").write_text(json.dumps(rows, indent=1, default=float))
    text = tables(rows)
    sys.stdout.write(text)
    pngs = charts(rows, args.out)
    say(f"{len(rows)} models in {time.perf_counter() - t0:.0f} s; wrote {args.out / 'seg'}/*.seg and "
        + ", ".join(str(p) for p in pngs))
    if args.markdown:
        md = args.markdown
        md.parent.mkdir(parents=True, exist_ok=True)
        command = "python benchmarks/psb.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
        images = "\n".join(f"![{title}]({os.path.relpath(p, md.parent)})" for (_, title), p in zip(CHARTS, pngs,
                                                                                                  strict=True))
        md.write_text(
            f"## Princeton Segmentation Benchmark ({args.input} input"
            f"{'' if hierarchy else ', no hierarchy'}{'' if creases else ', no creases'})\n\n"
            f"Regenerate: `{command}`\n\n"
            f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC; {machine()}; part count: {args.parts}; "
            f"input: {args.input}; hierarchy: {'yes' if hierarchy else 'no'}; "
            f"creases: {'yes' if creases else 'no'}.\n\n"
            + text + "\n" + images + "\n"
        )
        say(f"wrote {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
