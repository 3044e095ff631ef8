"""The files of a result folder, written atomically (what `modalparts decompose`, `refine` and
`batch` write): the parts, the modes, the rig and the preview, summary.json last."""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from .beside import Beside
from .errors import InputError

__all__ = ["RESULT_FILES", "check_result_folder", "earlier_result", "staged", "write_outputs", "write_rig_files"]

log = logging.getLogger("modalparts")


# every file 'decompose' and 'refine' write into a result folder
RESULT_FILES = ("labels.txt", "faces.seg", "parts.ply", "modes.npz", "weights.npy", "skeleton.json", "rig.glb",
                "skeleton.bvh", "rig.txt", "preview.png", "summary.json")


def earlier_result(outdir: Path) -> set[str] | None:
    """The files an earlier result in `outdir` wrote, as its summary.json lists them; None when
    `outdir` holds no result of ours (no summary.json, or one that is not ours)."""
    try:
        summary = json.loads((Path(outdir) / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or not {"version", "n_parts"} <= summary.keys():
        return None
    files = summary.get("files")
    if not isinstance(files, list):  # a result written before summaries listed their files
        return set(RESULT_FILES)
    return set(RESULT_FILES) & {f for f in files if isinstance(f, str)}


def check_result_folder(outdir: Path, inputs=()) -> None:
    """An InputError, before any work, when writing a result into `outdir` would overwrite a
    file that is not an earlier result's: a file of a result's name in a folder that holds no
    result of ours (nor the staging folder of a write of ours cut short), or one of the `inputs`
    (paths) themselves."""
    outdir = Path(outdir)
    if not outdir.is_dir():
        return
    ours = earlier_result(outdir) or set()
    if next(outdir.glob(".modalparts-*"), None) is not None:  # a write of ours cut short: its files are ours
        ours = set(RESULT_FILES)
    foreign = sorted(n for n in RESULT_FILES if os.path.lexists(outdir / n) and n not in ours)
    if foreign:
        raise InputError(f"{outdir} holds {', '.join(foreign)}, which no earlier result of modalparts wrote; "
                         "choose another output folder")
    for path in inputs:
        if Path(path).name in RESULT_FILES and Path(path).resolve().parent == outdir.resolve():
            raise InputError(f"the result would overwrite its input {Path(path).name}; choose another output folder")


@contextmanager
def staged(outdir: Path):
    """A temporary folder inside `outdir` and the list of file names written there. When the
    block succeeds the files move into `outdir`, summary.json last (an earlier one is removed
    first, so a half-updated folder never looks complete, and so are the earlier result's files
    that this one does not write: a run without the rig leaves no old rig beside the new parts;
    a file that no earlier result listed is never removed); the folder is removed either way."""
    tmp = Path(tempfile.mkdtemp(prefix=".modalparts-", dir=outdir))
    names: list[str] = []
    try:
        yield tmp, names
        stale = (earlier_result(outdir) or set()) - set(names)
        summary, earlier = outdir / "summary.json", tmp / ".earlier-summary.json"
        if summary.exists():
            os.replace(summary, earlier)  # kept aside: put back if nothing could be moved
        files = [n for n in names if n != "summary.json"]
        for k, name in enumerate(files + ["summary.json"]):
            if name == "summary.json":
                for old in stale:
                    (outdir / old).unlink(missing_ok=True)
            try:
                os.replace(tmp / name, outdir / name)
            except OSError as exc:
                if k == 0 and earlier.exists():  # nothing moved: the earlier result is whole again
                    os.replace(earlier, summary)
                raise InputError(f"cannot write {outdir / name}: {exc.strerror or exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_outputs(dec, outdir: Path, *, preview: bool = True) -> list[Path]:
    """Write every output into `outdir`, atomically: all files go to a
    temporary folder first and are moved in at the end, summary.json last."""
    from .export import adjacent_parts, part_colors, write_labels, write_ply, write_seg, write_summary
    from .export.seg import polygon_labels
    from .export.state import save_state
    from .render import preview as render_preview

    t = time.perf_counter()
    outdir.mkdir(parents=True, exist_ok=True)
    with staged(outdir) as (tmp, names):
        rig = None  # the rig's files are written beside the others and the preview (a cloud's rig.txt: seconds)
        if dec.skeleton is not None:
            rig = Beside(lambda: write_rig_files(tmp, dec.shape.points, dec.shape.faces, dec.skeleton,
                                                 dec.skin_weights))
        write_labels(tmp / "labels.txt", dec.labels)
        names.append("labels.txt")
        if dec.face_labels is not None:  # one label per face of the file, a quad's two triangles one
            write_seg(tmp / "faces.seg", polygon_labels(dec.face_labels, dec.shape.polygon_of))
            names.append("faces.seg")
        colors = part_colors(dec.n_parts, adjacent_parts(dec.point_labels, dec.weights))  # as the preview's
        write_ply(tmp / "parts.ply", dec.shape.points, dec.shape.faces, colors[dec.labels])
        names.append("parts.ply")
        save_state(tmp / "modes.npz", dec)
        names.append("modes.npz")
        if preview:
            log.info("writing preview.png ...")
            render_preview(dec, tmp / "preview.png")
            names.append("preview.png")
        if rig is not None:
            names += rig.result()
        # the wall-clock accounted for: loading and writing (the summary itself aside) beside the stages
        dec.timings["write"] = time.perf_counter() - t
        dec.timings["io"] = dec.timings.get("load", 0.0) + dec.timings["write"]
        names.append("summary.json")
        write_summary(tmp / "summary.json", dec, files=names)
    return [outdir / n for n in names]


def write_rig_files(folder: Path, points, faces, skeleton, weights) -> list[str]:
    """weights.npy, skeleton.json, rig.glb, skeleton.bvh and rig.txt (RigNet) into `folder`."""
    import json

    import numpy as np

    from .export.bvh import write_bvh
    from .export.gltf import write_rig_glb
    from .export.rignet import write_rignet

    skel = skeleton.as_dict()
    np.save(folder / "weights.npy", np.asarray(weights, np.float32))
    (folder / "skeleton.json").write_text(json.dumps(skel, indent=1) + "\n")
    write_rig_glb(folder / "rig.glb", points, faces, skel, weights)
    write_bvh(folder / "skeleton.bvh", skel)
    write_rignet(folder / "rig.txt", skel, weights)
    return ["weights.npy", "skeleton.json", "rig.glb", "skeleton.bvh", "rig.txt"]
