"""Invariances of the parts (issue 17) on psb-wide models: mirror, pieces, mesh vs cloud, start, perturbations.

    python benchmarks/invariance.py [--data ../shared/data] [--per-category 2] [--jobs 2]
                                    [--max-points 5000] [--cloud-points 100000] [--modes-cache DIR]
                                    [--only pieces,mirror,...] [--batch [--out DIR]]

Models: the first ``--per-category`` ids of every category of ``psb-wide/ids.txt`` (20 by default). Each
is decomposed (automatic count, no rig) as given and
- ``mirror``: reflected through x = 0 (faces turned), labels compared vertex by vertex;
- ``cloud``: ``--cloud-points`` points sampled evenly from its surface, no faces; labels carried to the
  mesh's vertices by nearest sample;
- ``start10``, ``start20``: from ``initial_parts=10`` and ``20`` instead of the default over-segmentation
  (14); a start below a shape's count caps it (the merge only merges);
- ``noise``, ``holes``, ``resample``: ``benchmarks/robustness.py``'s ``noise-1`` (1% of the diagonal along
  the normals), ``holes`` and ``resample`` (one half 4x denser), seeded by the model id;
- ``pieces``: written into one file with the next model of the list, side by side 10% of the larger
  diagonal apart, with the same options; each piece's labels against the model decomposed alone.
Each score is 1 - Rand index (``modalparts.evaluation.metrics.rand_distance``) between the two label sets over the
mesh's vertices; targets (issue 17): mirror <= 0.02, pieces <= 0.02, cloud <= 0.05, start <= 0.05,
perturbations <= 0.08.

By default each model runs in a process of a pool of ``--jobs``. ``--batch`` makes every shape first, writes
them to ``OUT/batch-inputs/`` (``benchmarks/robustness.py``'s ``write_input``: the same arrays read back) and
decomposes them through ``modalparts.batch`` on a local Dask cluster of ``--jobs`` workers, one batch per set
of options (``OUT/batch/``, ``OUT/batch-start10/``, ``OUT/batch-start20/``), then scores them as without it.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path

import numpy as np

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
TARGETS = {"mirror": 0.02, "pieces": 0.02, "cloud": 0.05, "start10": 0.05, "start20": 0.05, "noise": 0.08,
           "holes": 0.08, "resample": 0.08}


def _load(data: Path, mid: int):
    import modalparts as mp

    return mp.load(data / "psb-wide" / "off" / f"{mid}.off")


def _run(shape, options: dict, **kw):
    import modalparts as mp

    return mp.decompose(shape, rigging=False, **options, **kw)


def variants(data: Path, mid: int, partner: int, cloud_points: int, wanted) -> dict:
    """The shapes that model `mid` is compared on (`wanted`'s, and ``base``): name -> (shape, extra decompose
    options, carry), carry mapping the shape's labels to (the model's compared vertices, their labels)."""
    import trimesh
    from scipy.spatial import cKDTree

    import modalparts as mp

    sys.path.insert(0, str(Path(__file__).parent))
    import robustness

    shape = _load(data, mid)
    p, f = shape.points, shape.faces
    every = np.arange(len(p))

    def same(labels):
        return every, labels

    out = {"base": (shape, {}, same)}
    if "mirror" in wanted:
        out["mirror"] = (mp.Shape(p * [-1.0, 1.0, 1.0], f[:, ::-1]), {}, same)
    if "cloud" in wanted:
        samples, _ = trimesh.sample.sample_surface_even(trimesh.Trimesh(p, f, process=False), cloud_points, seed=0)
        nearest = cKDTree(samples).query(p)[1]
        out["cloud"] = (mp.Shape(np.asarray(samples, np.float64)), {}, lambda labels: (every, labels[nearest]))
    for start in (10, 20):
        if f"start{start}" in wanted:
            out[f"start{start}"] = (shape, {"initial_parts": start}, same)
    model = robustness.Model(str(mid), data, shape)
    for name, maker in (("noise", "noise-1"), ("holes", "holes"), ("resample", "resample")):
        if name in wanted:
            perturbed = robustness.MAKERS[maker](model, np.random.default_rng(mid))
            out[name] = (perturbed.shape, {}, partial(robustness.carry, model, perturbed))
    if "pieces" in wanted:
        other = _load(data, partner)
        q = other.points - other.points.min(axis=0)
        diag = max(np.linalg.norm(np.ptp(p, axis=0)), np.linalg.norm(np.ptp(q, axis=0)))
        q = q + [p[:, 0].max() + 0.1 * diag, p[:, 1].min(), p[:, 2].min()]
        out["pieces"] = (mp.Shape(np.vstack([p, q]), np.vstack([f, other.faces + len(p)])), {},
                         lambda labels: (every, labels[: len(p)]))
    return out


def score(mid: int, shapes: dict, decomposed: dict) -> dict:
    """The row of model `mid`: its `shapes` (see :func:`variants`) and their decompositions (name -> labels,
    parts) compared with the base one."""
    from modalparts.evaluation.metrics import rand_distance

    base, parts = decomposed["base"]
    row = {"id": mid, "parts": parts, "cloud_parts": decomposed["cloud"][1] if "cloud" in decomposed else "",
           **dict.fromkeys(TARGETS, np.nan)}
    for name, (_, _, carry) in shapes.items():
        if name != "base":
            compared, carried = carry(decomposed[name][0])
            row[name] = rand_distance(carried, base[compared])
    return row


def one_model(data: Path, mid: int, partner: int, options: dict, cloud_points: int, cache, only=None) -> dict:
    """The comparisons (`only` those named, else all) of one model and its pair with `partner`."""
    if cache is not None:
        sys.path.insert(0, str(Path(__file__).parent))
        from psb import cache_modes

        cache_modes(cache)
    shapes = variants(data, mid, partner, cloud_points, set(TARGETS) if only is None else set(only))
    decomposed = {}
    for name, (shape, extra, _) in shapes.items():
        dec = _run(shape, options, **extra)
        decomposed[name] = dec.labels, dec.n_parts
    return score(mid, shapes, decomposed)


def batch_models(data: Path, ids: list[int], options: dict, cloud_points: int, cache, only, out: Path,
                 jobs: int) -> list[dict]:
    """:func:`one_model` of every model of `ids`, the decompositions through ``modalparts.batch`` on a local
    cluster of `jobs` workers: one batch per set of extra options, results under `out`."""
    sys.path.insert(0, str(Path(__file__).parent))
    import robustness

    from modalparts.batch import local_client

    wanted = set(TARGETS) if only is None else set(only)
    shapes = {m: variants(data, m, ids[(k + 1) % len(ids)], cloud_points, wanted) for k, m in enumerate(ids)}
    groups: dict[tuple, dict] = {}  # extra options -> {"<id>-<name>": shape}
    for m, named in shapes.items():
        for name, (shape, extra, _) in named.items():
            groups.setdefault(tuple(sorted(extra.items())), {})[f"{m}-{name}"] = shape
    decomposed = {}
    with local_client(jobs) as client:
        if cache is not None:
            from psb import cache_modes

            client.run(cache_modes, cache)
        for extra, group in groups.items():
            folder = out / ("batch" + "".join(f"-start{v}" for k, v in extra if k == "initial_parts"))
            done = robustness.batch_decompose(client, group, folder, rigging=False, **options, **dict(extra))
            decomposed.update({key: (d.labels, d.n_parts) for key, d in done.items()})
    return [score(m, named, {name: decomposed[f"{m}-{name}"] for name in named}) for m, named in shapes.items()]


def first_ids(data: Path, per_category: int) -> list[int]:
    """The first `per_category` ids of every category of ``DATA/psb-wide/ids.txt``, category by category."""
    cats: dict[str, list[int]] = {}
    for line in (data / "psb-wide" / "ids.txt").read_text().split("\n"):
        if line.strip():
            mid, cat = line.split()
            cats.setdefault(cat, []).append(int(mid))
    return [m for ms in cats.values() for m in ms[:per_category]]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--per-category", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--max-points", type=int, default=5000)
    ap.add_argument("--cloud-points", type=int, default=100_000)
    ap.add_argument("--modes-cache", type=Path, default=None)
    ap.add_argument("--only", default=None, help=f"comma-separated measures among {','.join(TARGETS)} (default all)")
    ap.add_argument("--batch", action="store_true",
                    help="decompose through modalparts.batch on a local Dask cluster of --jobs workers")
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "bench-out" / "invariance",
                    help="with --batch: the folder of its inputs and results (default: bench-out/invariance in the "
                         "system's temporary folder)")
    args = ap.parse_args(argv)
    only = None if args.only is None else args.only.split(",")
    if only is not None and not set(only) <= set(TARGETS):
        ap.error(f"--only: unknown measure in {args.only!r}")
    ids = first_ids(args.data, args.per_category)
    options = {"max_points": args.max_points}
    if args.batch:
        rows = batch_models(args.data, ids, options, args.cloud_points, args.modes_cache, only, args.out, args.jobs)
    else:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        with ProcessPoolExecutor(args.jobs) as ex:
            futures = [ex.submit(one_model, args.data, m, ids[(k + 1) % len(ids)], options, args.cloud_points,
                                 args.modes_cache, only) for k, m in enumerate(ids)]
            rows = [fu.result() for fu in futures]
    keys = list(TARGETS) if only is None else only
    lines = []
    lines.append("| model | parts | cloud parts | " + " | ".join(keys) + " |")
    lines.append("|---|---|---|" + "---|" * len(keys))
    for r in rows:
        scores = " | ".join(f"{r[k]:.3f}" for k in keys)
        lines.append(f"| {r['id']} | {r['parts']} | {r['cloud_parts']} | {scores} |")
    lines.append("| mean | | | " + " | ".join(f"{np.mean([r[k] for r in rows]):.3f}" for k in keys) + " |")
    lines.append("| worst | | | " + " | ".join(f"{np.max([r[k] for r in rows]):.3f}" for k in keys) + " |")
    lines.append("| within target | | | " + " | ".join(f"{sum(r[k] <= TARGETS[k] for r in rows)}/{len(rows)}"
                                               for k in keys) + " |")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
