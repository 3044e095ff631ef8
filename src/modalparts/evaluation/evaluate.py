"""Command line: ``modalparts evaluate PRED.seg MESH HUMAN.seg [HUMAN.seg ...]``.

Scores any tool's face segmentation (a Princeton ``.seg`` file: one integer
label per face, in the mesh file's face order) against human segmentations
with the four measures of the Princeton Segmentation Benchmark
(:mod:`modalparts.evaluation.metrics`) and prints them as a small table, or as JSON.
A folder in place of a human ``.seg`` stands for all the ``.seg`` files in it.
No math here; user errors are :class:`~modalparts.errors.InputError`.
"""

from __future__ import annotations

import json
import logging
import re
import sys
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["add_parser", "run", "read_face_labels", "human_files", "format_table"]

log = logging.getLogger(__name__)

#: (key in the result of :func:`modalparts.evaluation.metrics.evaluate`, row title)
ROWS = (
    ("cut_discrepancy", "Cut Discrepancy"),
    ("hamming", "Hamming Distance"),
    ("missing_rate", "  missing rate Rm"),
    ("false_alarm_rate", "  false alarm rate Rf"),
    ("rand_distance", "Rand Index (1 - RI)"),
    ("gce", "Global Consistency Error"),
    ("lce", "Local Consistency Error"),
)


def add_parser(subparsers):
    """Add the ``evaluate`` command to the sub-parsers of the ``modalparts`` parser.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers`` returned.

    Returns
    -------
    argparse.ArgumentParser
        The new sub-parser.
    """
    p = subparsers.add_parser(
        "evaluate",
        help="score a face segmentation (.seg) against human ones (Princeton benchmark measures)",
        description="Cut Discrepancy, Hamming Distance (Rm, Rf), Rand Index (1 - RI) and Global/Local "
        "Consistency Error of PRED against each human segmentation, averaged over them "
        "(Chen, Golovinskiy, Funkhouser 2009). Lower is better; 0 is identical.",
    )
    p.add_argument("pred", metavar="PRED.seg", help="the segmentation to score: one integer label per face")
    p.add_argument("mesh", metavar="MESH", help="the mesh it labels (OBJ OFF PLY STL glTF GLB), faces in file order")
    p.add_argument("human", metavar="HUMAN.seg", nargs="+",
                   help="reference segmentations, or folders whose .seg files are all used")
    p.add_argument("--cd", choices=("benchmark", "paper"), default="benchmark",
                   help="Cut Discrepancy: one mean over both cuts as the benchmark's code (default), "
                        "or the sum of the two directional means as printed in the paper")
    p.add_argument("--json", action="store_true", help="print the scores as one JSON object")
    return p


def read_face_labels(path, n_faces: int | None = None, mesh_name: str = "the mesh",
                     polygon_of: np.ndarray | None = None) -> np.ndarray:
    """Read a ``.seg`` file: one integer per line (``3`` or ``3.0``).

    Parameters
    ----------
    path : str or Path
    n_faces : int, default=None
        If given, the number of labels the file must hold: one per triangle.
    mesh_name : str, default="the mesh"
        How the error message names the mesh.
    polygon_of : (n_faces,) int64 or None
        Each triangle's face of the file (``Shape.polygon_of``): a file of one label per face
        of the file (a polygon mesh's faces.seg) is read too, each label given to its triangles.

    Returns
    -------
    (F,) int64

    Raises
    ------
    InputError
        The file is missing or unreadable, holds something other than one
        integer per line, or has not `n_faces` labels (nor one per face of the file).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"no such file: {path}" if not path.exists() else f"expected a file, got a directory: {path}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # numpy's "empty input file"
            try:  # integers exactly (a float holds them to 2^53 only), else '3.0' as 3
                values = np.loadtxt(path, dtype=np.int64, ndmin=1)
            except (ValueError, OverflowError):
                values = np.loadtxt(path, dtype=np.float64, ndmin=1)
    except (ValueError, UnicodeDecodeError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"cannot read {path}: expected one integer label per line ({msg})") from None
    if values.ndim != 1:
        raise InputError(f"cannot read {path}: expected one label per line, found {values.shape[1]} columns")
    bad = np.zeros(len(values), bool)
    if values.dtype.kind == "f":  # beyond 2^53 a float is no longer each integer
        bad = ~np.isfinite(values) | (values != np.round(values)) | (np.abs(values) >= 2.0**53)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{path}: line {i + 1} holds {values[i]:g}, not an integer label")
    values = values.astype(np.int64)
    polygons = None if polygon_of is None else int(np.max(polygon_of)) + 1
    if polygons is not None and len(values) == polygons != n_faces:
        return values[polygon_of]
    if n_faces is not None and len(values) != n_faces:
        faces = f"{n_faces} faces" if polygons is None else f"{polygons} faces ({n_faces} triangles)"
        raise InputError(f"{path} has {len(values)} labels, but {mesh_name} has {faces}")
    return values


def _natural_key(path: Path):
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def human_files(paths) -> list[Path]:
    """The ``.seg`` files named by `paths`: files as given, folders expanded to their ``*.seg`` (sorted).

    Raises
    ------
    InputError
        A path does not exist, or a folder holds no ``.seg`` file.
    """
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*.seg"), key=_natural_key)
            if not found:
                raise InputError(f"no .seg files in folder {p}")
            out.extend(found)
        elif p.exists():
            out.append(p)
        else:
            raise InputError(f"no such file or folder: {p}")
    return out


def format_table(scores: dict, title: str = "") -> str:
    """The scores of :func:`modalparts.evaluation.metrics.evaluate` as a two-column text table."""
    width = max(len(name) for _, name in ROWS)
    lines = [title] if title else []
    lines.append(f"{'measure':<{width}}  score")
    for key, name in ROWS:
        v = scores[key]
        lines.append(f"{name:<{width}}  {'undefined' if not np.isfinite(v) else f'{v:.4f}'}")
    return "\n".join(lines) + "\n"


def run(args) -> int:
    """Run ``modalparts evaluate`` with the parsed `args`; write the scores to stdout.

    Returns
    -------
    int
        0. Every user error raises :class:`~modalparts.errors.InputError`
        (the command line shows it in one line and exits with 2).
    """
    from ..shape import load
    from .metrics import evaluate

    mesh_path = Path(args.mesh)
    shape = load(mesh_path)
    if shape.faces is None:
        raise InputError(f"{mesh_path} holds no faces; a .seg file labels the faces of a mesh")
    n_faces = len(shape.faces)
    mesh_name = f"{mesh_path.name}"
    pred = read_face_labels(args.pred, n_faces, mesh_name, shape.polygon_of)
    files = human_files(args.human)
    humans = [read_face_labels(f, n_faces, mesh_name, shape.polygon_of) for f in files]
    log.info("scoring %s against %d human segmentation%s of %s (%d faces)", Path(args.pred).name, len(files),
             "" if len(files) == 1 else "s", mesh_name, n_faces)
    scores = evaluate(pred, shape.points, shape.faces, humans, combine=args.cd)
    if args.json:
        out = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in scores.items()}
        out.update(pred=str(args.pred), mesh=str(mesh_path), references=[str(f) for f in files], cd=args.cd)
        sys.stdout.write(json.dumps(out, indent=1) + "\n")
    else:
        title = (f"{Path(args.pred).name} against {len(files)} segmentation{'' if len(files) == 1 else 's'} "
                 f"of {mesh_name} ({n_faces} faces), mean over the references; lower is better")
        sys.stdout.write(format_table(scores, title))
        if not np.isfinite(scores["cut_discrepancy"]):
            sys.stdout.write("(Cut Discrepancy is undefined when a segmentation has a single segment)\n")
    return 0
