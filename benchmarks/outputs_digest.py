"""Are the outputs unchanged? A digest of what ``decompose`` gives, to compare before and after a change.

    python benchmarks/outputs_digest.py [--data ../shared/data] --save before.json
    ... change the code ...
    python benchmarks/outputs_digest.py [--data ../shared/data] --compare before.json

The inputs: the 9 models of ``DATA/psb-dev``, the first pose of the horse, the cat and the lion, and the
artists' cow and cheburashka, each with the defaults (the rig included). Per input and output, a SHA-256
of the array's bytes: the labels, the face labels, the skin weights rounded to 1e-9 (the last bits of a
least-squares solve may differ between BLAS builds) and the skeleton (joints' heads and tails rounded
likewise, parents, parts, root). ``--compare`` prints every output that differs and exits 1 if any does.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def inputs(data: Path) -> dict[str, Path]:
    """The inputs, by name."""
    found = {f"psb-{p.stem}": p for p in sorted((data / "psb-dev" / "off").glob("*.off"), key=lambda p: int(p.stem))}
    for animal in ("horse", "cat", "lion"):
        poses = sorted(p for p in (data / "poses" / animal).iterdir() if p.suffix in (".off", ".obj", ".ply"))
        if poses:
            found[f"{animal}-{poses[0].stem}"] = poses[0]
    for rig in ("cow", "cheburashka"):
        meshes = sorted((data / "rigs" / rig).glob("*.obj"))
        if meshes:
            found[rig] = meshes[0]
    return found


def _sha(a) -> str:
    a = np.ascontiguousarray(a)
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()[:16]


def digest(path: Path) -> dict[str, str]:
    """The digest of one input's outputs."""
    import modalparts as mp

    dec = mp.decompose(mp.load(path))
    out = {"labels": _sha(dec.labels), "n_parts": str(dec.n_parts)}
    if dec.face_labels is not None:
        out["face_labels"] = _sha(dec.face_labels)
    if dec.skin_weights is not None:
        out["skin_weights"] = _sha(np.round(np.asarray(dec.skin_weights, np.float64), 9))
    if dec.skeleton is not None:
        s = dec.skeleton
        ends = np.round(np.concatenate([np.asarray(s.heads, np.float64), np.asarray(s.tails, np.float64)]), 9)
        out["skeleton"] = _sha(np.concatenate([ends.ravel(), np.asarray(s.parents, np.float64),
                                               np.asarray(s.part_of, np.float64), [float(s.root)]]))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=Path)
    group.add_argument("--compare", type=Path)
    args = ap.parse_args(argv)
    now = {}
    for name, path in inputs(args.data).items():
        now[name] = digest(path)
        sys.stderr.write(f"{name}: {now[name]['n_parts']} parts\n")
    if args.save is not None:
        args.save.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        return 0
    before = json.loads(args.compare.read_text())
    changed = [f"{name}: {key}" for name in sorted(set(before) | set(now))
               for key in sorted(set(before.get(name, {})) | set(now.get(name, {})))
               if before.get(name, {}).get(key) != now.get(name, {}).get(key)]
    sys.stdout.write("\n".join(changed) + "\n" if changed else f"the same: {len(now)} inputs, every output\n")
    return 1 if changed else 0


if __name__ == "__main__":
    raise SystemExit(main())
