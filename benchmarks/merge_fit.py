"""The fit of the merge's P(boundary) (modalparts.segmentation.merge.SUPPORT), reproducible.

    python benchmarks/merge_fit.py ../shared/data/psb-wide [--half odd] [--jobs 2] [--modes-cache DIR]
                                   [--pairs OUT.npz] [--from OUT.npz] [--policy W1,W2,W3,B ...]
                                   [--states DIR]
    python benchmarks/merge_fit.py --score DIR --policy support --policy W1,W2,W3,B ... [--jobs 2]

For every model, ``decompose`` runs as usual, but where it merges the
over-segmentation (``pipeline.merge_parts``) the harness also merges it the
humans' way: the adjacent pair that the fewest human segmentations separate
first (a pair is separated by a human when the two parts' majority labels
differ), while some pair is separated by fewer than half of them. Every pair
seen along the way is one sample: its boundary measures (``merge._pair_measures``)
and the share of humans that separate it. A logistic model of these is fitted
by Newton's method (the targets are shares, not 0/1), its leave-models-out
AUC printed per feature and for the model, and the weights printed in the
form of ``SUPPORT``. ``--pairs`` keeps the samples; ``--from`` fits saved ones.
``--policy`` also collects the pairs met along the merge's own order with those
weights (the pairs a fitted model meets, not only the humans' path).

A good fit of single pairs is not a good greedy merge: ``--states DIR`` saves
what every merge starts from, and ``--score DIR`` reruns the merge alone on
them with each ``--policy`` and prints the mean 1 - RI at the analysis points
(a proxy of ``psb.py``'s, without the final crease cut), to compare weights
in minutes rather than a full run each.
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from modalparts import decompose, load, pipeline
from modalparts.segmentation import merge as merge_mod
from modalparts.segmentation.local_modes import part_forms

sys.path.insert(0, str(Path(__file__).parent))
from psb import cache_modes, model_ids  # noqa: E402

NAMES = ("crease", "thickness change", "participation", "opposed", "roundness")


def vertex_labels(faces: np.ndarray, face_labels: np.ndarray, n: int) -> np.ndarray:
    """A label per vertex: that of one face holding it (-1 where none)."""
    out = np.full(n, -1, np.int64)
    out[faces.ravel()] = np.repeat(face_labels, 3)
    return out


def _majority(labels: np.ndarray, human: np.ndarray, J: int) -> np.ndarray:
    """Per part of `labels`, its most common `human` label."""
    keep = (labels >= 0) & (human >= 0)
    H = int(human.max()) + 1
    counts = np.bincount(labels[keep] * H + human[keep], minlength=J * H).reshape(J, H)
    return counts.argmax(axis=1)


def oracle_pairs(ops, points, U, labels, bm, humans: np.ndarray, weights=None):
    """The humans' merge of `labels` (or, with `weights`, the merge's own with those
    weights): every pair seen, ``(x (m, len(NAMES) + N_EXTRA), y (m,))``, y the share of
    `humans` ``(h, n)`` (labels per point) that separate the pair."""
    labels = np.asarray(labels, np.int64).copy()
    J = int(labels.max()) + 1
    A, S = part_forms(ops, U, labels, J)
    cache: dict = {}
    seen: dict = {}
    while labels.max() > 0:
        pairs, x = merge_mod._pair_measures(bm, labels, ops, points, U, A, S, cache)
        if not len(pairs):
            break
        J = int(labels.max()) + 1
        maj = np.stack([_majority(labels, h, J) for h in humans])  # (h, J)
        y = (maj[:, pairs[:, 0]] != maj[:, pairs[:, 1]]).mean(axis=0)
        ex = extra_measures(bm, labels, points, pairs)
        for q in range(len(pairs)):
            seen[tuple(np.round(x[q], 12))] = (y[q], ex[q])
        score = y if weights is None else merge_mod.boundary_probability(x, weights)
        k = int(np.argmin(score))
        if score[k] >= 0.5:
            break
        labels, A, S = merge_mod.join_parts(labels, A, S, *(int(v) for v in pairs[k]))
    if not seen:
        return np.zeros((0, len(NAMES) + N_EXTRA)), np.zeros(0)
    x = np.array(list(seen.keys()))
    ex = np.array([v[1] for v in seen.values()])
    return np.column_stack([x, ex]), np.array([v[0] for v in seen.values()])


N_EXTRA = 6


def extra_measures(bm, labels, points, pairs):
    """Raw quantities of each pair for candidate measures: crossing edges, their length,
    the two parts' point counts and areas (`bm.area`: squared mean incident edge length per point)."""
    e = bm.edges
    L = np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    J = int(labels.max()) + 1
    ok = labels >= 0
    cnt = np.bincount(labels[ok], minlength=J)
    area = np.bincount(labels[ok], weights=bm.area[ok], minlength=J)
    a, b = labels[e[:, 0]], labels[e[:, 1]]
    cross = (a != b) & (a >= 0) & (b >= 0)
    lo, hi = np.minimum(a[cross], b[cross]), np.maximum(a[cross], b[cross])
    key = lo * J + hi
    pk = pairs[:, 0] * J + pairs[:, 1]
    ncross = np.array([np.count_nonzero(key == k) for k in pk])
    lcross = np.array([L[cross][key == k].sum() for k in pk])
    i, j = pairs[:, 0], pairs[:, 1]
    return np.column_stack([ncross, lcross, cnt[i], cnt[j], area[i], area[j]])


def model_pairs(data: Path, mid: int, modes_cache: Path | None, options: dict,
                policies: tuple = (None,), states: Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Decompose model `mid` and return the samples of its merges (every piece's),
    along the humans' merge order and, for each weights in `policies`, the merge's
    own order with those weights (the pairs a fitted model meets, DAgger-style)."""
    if modes_cache is not None:
        cache_modes(modes_cache)
    shape = load(data / "off" / f"{mid}.off")
    segs = sorted((data / "seg" / str(mid)).glob("*.seg"))
    per_vertex = np.stack([vertex_labels(shape.faces, np.loadtxt(p, dtype=np.int64, ndmin=1), len(shape.points))
                           for p in segs])
    tree = cKDTree(shape.points)
    xs, ys = [], []
    merge = pipeline.merge_parts

    def capture(ops, points, U, labels, bm, **kw):
        _, nearest = tree.query(points)
        if states is not None:  # what the merge starts from, for --search
            states.mkdir(parents=True, exist_ok=True)
            path = states / f"{mid}_{len(xs)}.pkl"
            path.write_bytes(pickle.dumps((ops, points, U, labels, bm, per_vertex[:, nearest])))
        for w in policies:
            x, y = oracle_pairs(ops, points, U, labels, bm, per_vertex[:, nearest], w)
            xs.append(x)
            ys.append(y)
        return merge(ops, points, U, labels, bm, **kw)

    pipeline.merge_parts = capture
    try:
        decompose(shape, rigging=False, **options)
    finally:
        pipeline.merge_parts = merge
    return (np.concatenate(xs) if xs else np.zeros((0, len(NAMES) + N_EXTRA)),
            np.concatenate(ys) if ys else np.zeros(0))


def fit_logistic(X: np.ndarray, y: np.ndarray, ridge: float = 1e-6, iters: int = 50) -> np.ndarray:
    """Weights ``(d + 1,)`` (intercept last) of the logistic model of shares `y`, by Newton's method."""
    Z = np.column_stack([X, np.ones(len(X))])
    w = np.zeros(Z.shape[1])
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-Z @ w))
        g = Z.T @ (p - y) + ridge * w
        H = (Z * (p * (1 - p))[:, None]).T @ Z + ridge * np.eye(len(w))
        step = np.linalg.solve(H, g)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return w


def auc(score: np.ndarray, y: np.ndarray) -> float:
    """Area under the ROC curve of `score` for the labels ``y >= 0.5`` (ties count half)."""
    from scipy.stats import rankdata

    pos = y >= 0.5
    r = rankdata(score)
    n1, n0 = int(pos.sum()), int((~pos).sum())
    return float((r[pos].sum() - n1 * (n1 + 1) / 2) / max(n1 * n0, 1))


def report(X: np.ndarray, y: np.ndarray, groups: np.ndarray, names=NAMES, folds: int = 5) -> np.ndarray:
    """Print each measure's AUC, the model's leave-models-out AUC, and the weights fitted on all."""
    for k, name in enumerate(names):
        print(f"  {name}: AUC {auc(X[:, k], y):.3f}")
    fold = np.unique(groups, return_inverse=True)[1] % folds
    pred = np.empty(len(y))
    for f in range(folds):
        w = fit_logistic(X[fold != f], y[fold != f])
        pred[fold == f] = X[fold == f] @ w[:-1] + w[-1]
    w = fit_logistic(X, y)
    print(f"  logistic, {folds}-fold by model: AUC {auc(pred, y):.3f}; "
          f"{len(y)} pairs of {len(np.unique(groups))} models, {int((y >= 0.5).sum())} separated")
    print("  SUPPORT = (" + ", ".join(f"{v:.2f}" for v in w) + ")")
    return w


def greedy_labels(state, weights, cache: dict) -> np.ndarray:
    """The merge of a saved state with `weights` (``merge.merge_parts``; `cache` keeps the
    participations across calls)."""
    ops, points, U, labels, bm, _ = state
    return merge_mod.merge_parts(ops, points, U, labels, bm, weights=weights, cache=cache)[0]


def state_scores(paths: list, policies: list) -> np.ndarray:
    """``(len(paths), len(policies), 2)``: per saved state and weights, the mean 1 - RI
    of the merge (over the humans, at the analysis points) and its part count."""
    from modalparts.evaluation.metrics import rand_distance

    out = np.zeros((len(paths), len(policies), 2))
    for a, path in enumerate(paths):
        state, cache = pickle.loads(path.read_bytes()), {}
        for b, w in enumerate(policies):
            labels = greedy_labels(state, w, cache)
            out[a, b] = np.mean([rand_distance(labels, h) for h in state[5]]), int(labels.max()) + 1
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("data", type=Path, nargs="?")
    ap.add_argument("--half", choices=("odd", "even"), default="odd")
    ap.add_argument("--models", help="comma-separated ids (default: the half's)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--modes-cache", type=Path)
    ap.add_argument("--max-points", type=int, default=5000)
    ap.add_argument("--pairs", type=Path, help="save the samples here (.npz)")
    ap.add_argument("--from", dest="saved", type=Path, help="fit the samples saved by --pairs")
    ap.add_argument("--policy", action="append", default=[], metavar="W1,W2,W3,B",
                    help="also collect the pairs along the merge with these weights (repeatable; 'support': SUPPORT)")
    ap.add_argument("--states", type=Path, help="save what each merge starts from here (.pkl per model)")
    ap.add_argument("--score", type=Path, metavar="DIR", help="score the weights of --policy on the states in DIR")
    args = ap.parse_args(argv)
    if args.score is not None:
        paths = sorted(args.score.glob("*.pkl"))
        ws = [merge_mod.SUPPORT if p == "support" else tuple(float(v) for v in p.split(",")) for p in args.policy]
        with ProcessPoolExecutor(args.jobs) as ex:
            res = np.concatenate(list(ex.map(state_scores, [paths[k::args.jobs] for k in range(args.jobs)],
                                             [ws] * args.jobs)))
        for b, p in enumerate(args.policy):
            print(p, f"mean 1-RI {res[:, b, 0].mean():.4f}", f"parts {res[:, b, 1].mean():.2f}")
        return 0
    if args.saved is not None:
        z = np.load(args.saved)
        report(z["x"][:, :len(NAMES)], z["y"], z["model"])
        return 0
    if args.data is None:
        ap.error("DATA_DIR or --from is needed")
    ids = model_ids(args.data, args.models, args.half)
    options = {"max_points": args.max_points}
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    policies = (None,) + tuple(merge_mod.SUPPORT if p == "support" else tuple(float(v) for v in p.split(","))
                               for p in args.policy)
    with ProcessPoolExecutor(args.jobs) as ex:
        res = list(ex.map(model_pairs, [args.data] * len(ids), ids, [args.modes_cache] * len(ids),
                          [options] * len(ids), [policies] * len(ids), [args.states] * len(ids)))
    x = np.concatenate([r[0] for r in res])
    y = np.concatenate([r[1] for r in res])
    model = np.concatenate([np.full(len(r[1]), m) for m, r in zip(ids, res, strict=True)])
    if args.pairs is not None:
        np.savez(args.pairs, x=x, y=y, model=model)
    report(x[:, :len(NAMES)], y, model)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
