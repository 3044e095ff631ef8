"""Command line: ``modalparts decompose INPUT...``, ``modalparts demo``.

Parses arguments, calls the pipeline and the writers, maps errors to exit
codes (a user's mistake: one line on stderr, exit 2). No math here.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time
import warnings
from contextlib import contextmanager
from importlib import resources
from pathlib import Path

from . import __version__
from .arguments import Parser, add_decompose_options, positive_int
from .batch import add_parser as add_batch_parser
from .batch import expand_inputs, folder_names
from .batch import run as run_batch
from .errors import InputError, ModalPartsError
from .evaluation import evaluate
from .outputs import check_result_folder, earlier_result, staged, write_outputs, write_rig_files

log = logging.getLogger("modalparts")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="modalparts", description="Decompose a deformable shape into near-rigid parts.")
    parser.add_argument("--version", action="version", version=f"modalparts {__version__}")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("-v", "--verbose", action="store_true", help="more detail on stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    p = sub.add_parser("decompose", help="decompose mesh or point cloud files")
    p.add_argument("input", nargs="+",
                   help="mesh (OBJ OFF PLY STL glTF GLB) or point cloud (PLY XYZ PTS NPY) files, or folders of them")
    add_decompose_options(p)
    r = sub.add_parser("refine", help="split one part of an earlier result (reuses OUTDIR/modes.npz)")
    r.add_argument("outdir", help="a folder written by 'modalparts decompose'")
    r.add_argument("--part", type=int, required=True, metavar="ID", help="the part to split")
    r.add_argument("--parts", type=positive_int, metavar="K", help="split into K parts (default: automatic)")
    r.add_argument("--no-preview", action="store_true", help="skip preview.png")
    q = sub.add_parser("pose", help="pose an earlier result's rig by linear blend skinning and render it")
    q.add_argument("outdir", help="a folder written by 'modalparts decompose' (with its rig)")
    how = q.add_mutually_exclusive_group()
    how.add_argument("--rotate", action="append", default=[], metavar="PART:AXIS:DEGREES",
                     help="turn a part's bone (and the parts below it) about its joint; AXIS is x, y, z or a,b,c; "
                          "repeatable")
    how.add_argument("--from", dest="from_mesh", metavar="POSED_MESH",
                     help="fit the rig's bone transforms to a posed mesh of the same connectivity (vertex i the same "
                          "point as the input's vertex i); writes the posed rig as a glb with the pose as an "
                          "animation frame (--glb) and the picture coloured by the error per vertex")
    q.add_argument("--glb", metavar="GLB", help="with --from: the posed rig to write (default OUTDIR/posed.glb)")
    q.add_argument("-o", "--output", metavar="PNG", help="picture to write (default OUTDIR/posed.png)")
    q.add_argument("--mesh", metavar="PLY", help="also write the posed shape as PLY (float64 coordinates)")
    d = sub.add_parser("demo", help="decompose the built-in example (a cow) into ./modalparts-demo/")
    add_decompose_options(d)
    evaluate.add_parser(sub)
    add_batch_parser(sub)
    for command in sub.choices.values():  # also after the command: `modalparts decompose x.ply -q`
        command.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                             help="no progress on stderr")
        command.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS,
                             help="more detail on stderr")
    parser.commands = tuple(sub.choices)  # for the message when none is given
    return parser


@contextmanager
def _warnings_held(quiet: bool):
    """With -q, the warnings of a run held back until it succeeds, then written: a failing run
    says one line, its error (after "only 24 non-trivial modes exist" it would be two)."""
    handler = log.handlers[0] if quiet and log.handlers else None
    records = []

    def hold(record):
        records.append(record)
        return False

    if handler is not None:
        handler.addFilter(hold)
    try:
        yield
    finally:
        if handler is not None:
            handler.removeFilter(hold)
    for record in records:
        handler.handle(record)



def _run_refine(args) -> int:
    import json

    import numpy as np

    from .export import adjacent_parts, part_colors, write_labels, write_ply, write_seg
    from .export.seg import polygon_labels
    from .export.state import load_state, write_state
    from .pipeline import face_labels_from_vertices, refine_saved_part
    from .render import parts_preview

    outdir = Path(args.outdir)
    state_path, summary_path = outdir / "modes.npz", outdir / "summary.json"
    if not state_path.exists() or not summary_path.exists():
        raise InputError(f"{outdir} holds no modes.npz and summary.json from 'modalparts decompose'")
    written = earlier_result(outdir)
    if written is None:
        raise InputError(f"{outdir}: its summary.json is no summary of 'modalparts decompose'")
    check_result_folder(outdir)
    state = load_state(state_path)
    summary = _json(summary_path)
    if summary.get("n_points") != len(state["input_points"]):
        raise InputError(f"{outdir}: modes.npz holds {len(state['input_points'])} vertices, its summary.json "
                         f"{summary.get('n_points')}: they are not of one result; decompose again")
    point_labels, info = refine_saved_part(state, args.part, n_parts=args.parts)
    labels = point_labels[state["vertex_map"]]
    faces = state["input_faces"]
    n_parts = int(point_labels.max()) + 1
    summary["n_parts"] = n_parts
    summary["part_sizes"] = np.bincount(labels, minlength=n_parts).tolist()
    summary.setdefault("refinements", []).append(info)
    with staged(outdir) as (tmp, names):
        write_labels(tmp / "labels.txt", labels)
        names.append("labels.txt")
        if faces is not None:  # per face of the file when the state knows the polygons
            write_seg(tmp / "faces.seg", polygon_labels(face_labels_from_vertices(faces, labels),
                                                        state.get("polygon_of")))
            names.append("faces.seg")
        touching = adjacent_parts(point_labels, state["W"])  # the colours of parts.ply and the preview
        write_ply(tmp / "parts.ply", state["input_points"], faces, part_colors(n_parts, touching)[labels])
        write_state(tmp / "modes.npz", {**state, "point_labels": point_labels})
        names += ["parts.ply", "modes.npz"]
        if "skeleton.json" in written:  # the rig follows the new parts
            from .pipeline import rig_saved

            skin, skel = rig_saved(state, point_labels)
            names += write_rig_files(tmp, state["input_points"], faces, skel, skin)
        if not args.no_preview:
            parts_preview(state["input_points"], faces, labels, tmp / "preview.png", title=summary.get("input", ""),
                          adjacent=touching, up=state["up"])
            names.append("preview.png")
        names.append("summary.json")
        summary["files"] = names
        (tmp / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    log.info("part %d split into parts %s; %d parts in all", info["part"], info["new_parts"], n_parts)
    return 0


def _run_pose(args) -> int:
    from .rigging.skinning import parse_rotation

    outdir = Path(args.outdir)
    need = [outdir / n for n in ("skeleton.json", "weights.npy", "modes.npz", "labels.txt")]
    missing = [p.name for p in need if not p.exists()]
    if missing:
        raise InputError(f"{outdir} lacks {', '.join(missing)}: run 'modalparts decompose' (without --no-rig) first")
    rotations = [parse_rotation(r) for r in args.rotate]
    skel, state, weights, labels = _load_rig(outdir, rotations)
    rest, n_joints = state["input_points"], len(skel["joints"])
    if args.glb and not args.from_mesh:
        raise InputError("--glb writes the rig fitted by --from POSED_MESH; give --from too")
    transforms, posed, error = _pose(args, rest, weights, skel, rotations)
    png = Path(args.output) if args.output else outdir / "posed.png"
    glb = (Path(args.glb) if args.glb else outdir / "posed.glb") if error is not None else None
    _write_pose_files(args, png, glb, state, skel, weights, labels, transforms, posed, error)
    if error is not None:
        sys.stdout.write(f"error of the fitted rig: mean {100 * error.mean():.4f}%, max {100 * error.max():.4f}% "
                         f"of the bounding-box diagonal ({len(rest)} vertices, {n_joints} joints)\n")
        log.info("fitted %d joints to %s; wrote %s, %s", n_joints, args.from_mesh, glb, png)
    else:
        log.info("posed %d vertices with %d rotation(s); wrote %s", len(rest), len(rotations), png)
    return 0


def _json(path: Path) -> dict:
    """A result's JSON file as a dict, or an InputError that says it is damaged."""
    import json

    try:
        value = json.loads(path.read_bytes())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read {path}: {type(exc).__name__}; decompose again") from None
    if not isinstance(value, dict):
        raise InputError(f"cannot read {path}: not the JSON object a result writes; decompose again")
    return value


def _load_rig(outdir: Path, rotations: list):
    """An earlier result's rig, checked against `rotations` and its own vertices:
    ``(skeleton dict, state, weights (N, J), labels (N,))``."""

    import numpy as np

    from .export.state import load_state

    skel = _json(outdir / "skeleton.json")
    joints = skel.get("joints")
    if not isinstance(joints, list) or not joints:
        raise InputError(f"{outdir}: its skeleton.json holds no joints; decompose again")
    n_joints = len(joints)
    for part, _, _ in rotations:
        if part >= n_joints:
            raise InputError(f"--rotate names joint {part}, but the rig has joints 0..{n_joints - 1}")
    state = load_state(outdir / "modes.npz")
    rest = state["input_points"]
    try:
        with warnings.catch_warnings():  # an empty labels.txt: said below, not as numpy's warning
            warnings.simplefilter("ignore")
            weights = np.load(outdir / "weights.npy", allow_pickle=False)
            labels = np.loadtxt(outdir / "labels.txt", dtype=np.int64, ndmin=1)
    except Exception as exc:  # noqa: BLE001 - truncated, random bytes, text: one message
        raise InputError(f"{outdir}: cannot read its weights.npy or labels.txt ({type(exc).__name__}); "
                         "decompose again") from None
    if weights.dtype.kind != "f" or not np.isfinite(weights).all():
        raise InputError(f"{outdir}: its weights.npy holds no finite weights; decompose again")
    if weights.shape != (len(rest), n_joints) or labels.shape != (len(rest),):
        raise InputError(f"{outdir}: weights.npy {weights.shape} / labels.txt do not match the "
                         f"{len(rest)} vertices and {n_joints} joints; decompose again")
    return skel, state, weights, labels


def _pose(args, rest, weights, skel, rotations: list):
    """The bone transforms ``(J, 4, 4)``, fitted to ``--from``'s mesh or from the rotations, the
    posed vertices ``(N, 3)`` and, fitted, each vertex's error ``(N,)`` over the diagonal (else None)."""
    import numpy as np

    from .rigging.skinning import bone_transforms, fit_skinned_transforms, pose_vertices

    if not args.from_mesh:
        transforms = bone_transforms(skel, rotations)
        return transforms, pose_vertices(rest, weights, transforms), None
    target = _read_posed(Path(args.from_mesh), len(rest))
    transforms = fit_skinned_transforms(rest, target, weights)
    posed = pose_vertices(rest, weights, transforms)
    diag = float(np.linalg.norm(np.ptp(rest, axis=0))) or 1.0
    return transforms, posed, np.linalg.norm(posed - target, axis=1) / diag


def _write_pose_files(args, png: Path, glb: Path | None, state, skel, weights, labels, transforms, posed, error):
    """The picture `png`, ``--mesh``'s PLY and the fitted rig `glb`, each written beside its
    target and renamed once all exist."""
    from .export import adjacent_parts, part_colors, write_ply
    from .render import render_error, render_pose

    rest, faces = state["input_points"], state["input_faces"]
    named = [("-o", png, ".png")] + ([("--mesh", Path(args.mesh), ".ply")] if args.mesh else []) \
        + ([("--glb", glb, ".glb")] if glb else [])
    targets = [target for _, target, _ in named]
    for option, target, suffix in named:
        if target.suffix.lower() != suffix:
            raise InputError(f"cannot write {target}: {option} names a {suffix} file")
        if not target.parent.is_dir():
            raise InputError(f"cannot write {target}: no folder {target.parent}")
        if target.is_dir():
            raise InputError(f"cannot write {target}: it is a folder")
    tmps = [_temp_beside(t) for t in targets]
    tmp_png = tmps[0]
    try:
        if error is None:
            render_pose(tmp_png, posed, faces, labels, rest, skeleton=skel, transforms=transforms,
                        title=" ".join(args.rotate) or "rest pose", up=state["up"])
        else:
            render_error(tmp_png, posed, faces, error, title=f"fitted to {Path(args.from_mesh).name}", up=state["up"])
        if args.mesh:
            touching = adjacent_parts(state["point_labels"], state["W"])  # as parts.ply
            write_ply(tmps[1], posed, faces, part_colors(int(labels.max()) + 1, touching)[labels], double=True)
        if glb:
            from .export.gltf import write_rig_glb

            write_rig_glb(tmps[-1], rest, faces, skel, weights, pose=transforms)
        for tmp, target in zip(tmps, targets, strict=True):
            os.replace(tmp, target)
    finally:
        for t in tmps:
            if t.exists():
                t.unlink()


def _read_posed(path: Path, n: int):
    """The points of a posed mesh for ``pose --from``: read like an input, `n` of them."""
    from .shape import load

    if not path.exists():
        raise InputError(f"no such file: {path}")
    points = load(path).points
    if len(points) != n:
        raise InputError(f"{path.name} has {len(points)} vertices, the rig's rest shape {n}: --from needs a posed "
                         "mesh of the same connectivity")
    return points


def _temp_beside(path: Path) -> Path:
    """A hidden name in `path`'s folder with its suffix (writers choose the format by it)."""
    return path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")


def _read_stiffness(path):
    import numpy as np

    p = Path(path)
    if not p.exists():
        raise InputError(f"no such stiffness file: {p}")
    try:
        with warnings.catch_warnings():  # an empty file: said below, not as numpy's warning
            warnings.simplefilter("ignore")
            values = np.load(p, allow_pickle=False) if p.suffix.lower() == ".npy" else np.loadtxt(p, ndmin=1)
    except ValueError as exc:
        raise InputError(f"cannot read stiffness file {p.name}: {exc}") from None
    if not np.size(values):
        raise InputError(f"stiffness file {p.name} holds no values")
    return np.asarray(values, dtype=float).ravel()


def _import_writers(preview: bool) -> None:
    """Import the modules that write the outputs (run in a thread)."""
    import importlib

    try:
        for name in ("modalparts.export", "modalparts.export.gltf") + (("modalparts.render",) if preview else ()):
            importlib.import_module(name)
    except Exception:  # noqa: BLE001 - the writer's own import reports it, in one line
        pass


def _run_decompose(args, input_path: Path, outdir: Path) -> int:
    with _warnings_held(args.quiet):
        return _decompose_one(args, input_path, outdir)


def _decompose_one(args, input_path: Path, outdir: Path) -> int:
    from .pipeline import decompose
    from .shape import load

    t = time.perf_counter()
    _check_writable(outdir)
    check_result_folder(outdir, [input_path])
    shape = load(input_path)
    loaded = time.perf_counter() - t
    log.info("loaded %s: %d points, %s faces", input_path.name, len(shape.points),
             "no" if shape.faces is None else len(shape.faces))
    stiffness = _read_stiffness(args.stiffness) if args.stiffness else None
    # the writers' imports (matplotlib the largest, 0.3 s) load beside the eigensolve, whose
    # factorized solves leave the interpreter to other threads
    threading.Thread(target=_import_writers, args=(not args.no_preview,), daemon=True).start()
    dec = decompose(
        shape,
        stiffness=stiffness,
        n_modes=args.modes,
        n_parts=args.parts,
        initial_parts=args.initial_parts,
        max_parts=args.max_parts,
        count=args.count,
        neighborhood_kind=args.neighborhood,
        radius=args.radius,
        k=args.k,
        max_points=args.max_points,
        backend=args.backend,
        cluster_modes=args.cluster_modes,
        refine=args.refine,
        hierarchy=args.hierarchy,
        creases=args.creases,
        rigging=args.rigging,
        up=args.up,
        rng=args.seed,
    )
    dec.timings["load"] = loaded
    files = write_outputs(dec, outdir, preview=not args.no_preview)
    log.info("%d parts; wrote %s in %s (%.1f s)", dec.n_parts, ", ".join(f.name for f in files), outdir,
             time.perf_counter() - t)
    return 0


def _inputs(names: list[str], output: str | None) -> list[tuple[Path, Path]]:
    """(input file, result folder) of each input of a run over several files or folders, as
    ``modalparts batch`` finds and names them (:func:`modalparts.batch.expand_inputs`: a folder
    gives its files of a known suffix, sorted; :func:`~modalparts.batch.folder_names`: the stem,
    ``stem-2`` ... for a stem seen before): in OUTDIR, or without -o ``<name>_parts`` beside each
    input, the names apart among the inputs of one folder."""
    paths = expand_inputs(names, exclude=output)
    if not paths:
        raise InputError(f"no mesh or point cloud files in {', '.join(names)}")
    if output:
        return list(zip(paths, [Path(output) / n for n in folder_names(paths)], strict=True))
    jobs = {}
    for parent in dict.fromkeys(p.parent for p in paths):
        mine = [p for p in paths if p.parent == parent]
        jobs.update((p, parent / f"{n}_parts") for p, n in zip(mine, folder_names(mine), strict=True))
    return [(p, jobs[p]) for p in paths]


def _run_many(args) -> int:
    """Decompose each of several inputs into its own result folder, going on after a failure; at
    the end one line per failed input, and exit 2 if any failed."""
    if args.output:
        _check_writable(Path(args.output))
    jobs = _inputs(args.input, args.output)
    failed = []
    for path, outdir in jobs:
        try:
            _run_decompose(args, path, outdir)
        except (ModalPartsError, OSError, MemoryError) as exc:
            failed.append(f"{path}: {_message(exc)}")
    log.info("%d of %d inputs decomposed", len(jobs) - len(failed), len(jobs))
    for line in failed:
        sys.stderr.write(f"modalparts: error: {line}\n")
    return 2 if failed else 0


def _check_writable(outdir: Path) -> None:
    """An InputError before any work when `outdir` cannot be written: it or a folder above it is a
    file, or the nearest existing folder above it denies writing."""
    near = outdir
    while not os.path.lexists(near) and near.parent != near:
        near = near.parent
    if not near.is_dir():
        raise InputError(f"cannot write {outdir}: {near} is not a folder")
    if not os.access(near, os.W_OK | os.X_OK):
        raise InputError(f"cannot write {outdir}: no permission to write in {near}")


def _message(exc: BaseException) -> str:
    """The one line that tells the user what went wrong."""
    if isinstance(exc, MemoryError):
        return "out of memory; try a smaller --max-points"
    if isinstance(exc, OSError):
        return f"{exc.strerror or exc}: {exc.filename or ''}"
    return str(exc)


class ProgressBar(logging.StreamHandler):
    """On a terminal, the batch's line per finished input becomes one bar redrawn in place (done,
    failed, remaining, the time left); an input's error and every other line are printed above it."""

    WIDTH = 30

    def __init__(self, stream):
        super().__init__(stream)
        self.bar = ""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            p = getattr(record, "progress", None)
            out = "\r\x1b[K"  # back to the line's start, the bar erased
            if p is None or not p["ok"]:
                out += self.format(record) + "\n"
            if p is not None:
                k = self.WIDTH * p["finished"] // max(p["total"], 1)
                self.bar = (f"[{'#' * k}{'.' * (self.WIDTH - k)}] {p['finished']}/{p['total']} | done "
                            f"{p['finished'] - p['failed']}, failed {p['failed']}, remaining "
                            f"{p['total'] - p['finished']}" + (f", {p['eta']}" if p["eta"] else ""))
                if p["finished"] >= p["total"]:
                    out += self.bar + "\n"
                    self.bar = ""
            self.stream.write(out + self.bar)
            self.flush()
        except Exception:  # noqa: BLE001 - logging's own contract
            self.handleError(record)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO
    bar = args.command == "batch" and not args.verbose and sys.stderr.isatty()
    handler = ProgressBar(sys.stderr) if bar else logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("modalparts: %(message)s"))
    root = logging.getLogger("modalparts")
    before = (root.handlers[:], root.level, root.propagate)  # put back on return: main() may run in-process
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False
    try:
        return _command(parser, args)
    finally:
        root.handlers[:], root.propagate = before[0], before[2]
        root.setLevel(before[1])  # (setLevel, not the attribute: the loggers' level cache is cleared)


def _command(parser, args) -> int:
    """`args`' command run: its exit status, errors as one line on stderr."""
    if args.command is None:
        sys.stderr.write(f"modalparts: error: no command given: one of {', '.join(parser.commands)} (see --help)\n")
        return 2
    try:
        if args.command == "evaluate":
            return evaluate.run(args)
        if args.command == "batch":
            return run_batch(args)
        if args.command == "demo":
            src = resources.files("modalparts") / "data" / "cow.off"
            with resources.as_file(src) as path:
                outdir = Path(args.output or "modalparts-demo")
                return _run_decompose(args, Path(path), outdir)
        if args.command == "refine":
            return _run_refine(args)
        if args.command == "pose":
            return _run_pose(args)
        input_path = Path(args.input[0])
        if len(args.input) > 1 or input_path.is_dir():
            return _run_many(args)
        outdir = Path(args.output) if args.output else input_path.parent / f"{input_path.stem}_parts"
        if not input_path.exists():
            raise InputError(f"no such file: {input_path}")
        return _run_decompose(args, input_path, outdir)
    except KeyboardInterrupt:
        sys.stderr.write("modalparts: interrupted\n")
        return 130
    except (ModalPartsError, OSError, MemoryError) as exc:
        sys.stderr.write(f"modalparts: error: {_message(exc)}\n")
        return 1 if isinstance(exc, MemoryError) else 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
