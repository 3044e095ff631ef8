"""The command line's option types and the options that `modalparts decompose` and `modalparts batch`
share (one place, so the two commands parse them alike and :mod:`modalparts.batch` needs no
import of :mod:`modalparts.cli`)."""

from __future__ import annotations

import argparse

from .analysis.neighborhood import KINDS

__all__ = ["Parser", "add_decompose_options", "axis", "positive_float", "positive_int"]


class Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _int_at_least(text, low: int, what: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = low - 1
    if v < low:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return v


def positive_int(text):
    return _int_at_least(text, 1, "a positive integer")


def nonnegative_int(text):
    return _int_at_least(text, 0, "an integer >= 0")


def positive_float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def axis(text):
    """A coordinate axis ``x``, ``+y``, ``-z``... as a unit ``(3,)`` tuple."""
    t = text.strip().lower()
    sign = -1.0 if t.startswith("-") else 1.0
    name = t.lstrip("+-")
    if name not in ("x", "y", "z") or len(t) - len(name) > 1:
        raise argparse.ArgumentTypeError(f"expected an axis x, y, z, -x, -y or -z, got {text!r}")
    return tuple(sign if name == c else 0.0 for c in "xyz")


def add_decompose_options(p):
    p.add_argument("-o", "--output", metavar="OUTDIR",
                   help="output folder (default: <stem>_parts/ beside the input); with several inputs or a folder, "
                        "the folder that receives one result folder per input, named by its stem (default: each "
                        "beside its input)")
    p.add_argument("--parts", type=positive_int, metavar="K", help="number of parts (default: automatic, see --count)")
    p.add_argument("--initial-parts", type=positive_int, metavar="K",
                   help="Sec. 5's count: the over-segmentation the merge starts from (default: each of 14, 16 "
                        "and 18, the medoid of their merges kept; with --parts, 14 or --parts if more). Given K: "
                        "K, K+2 and K+4, or under 14 its parts split by Sec. 6.3 up to 14, 16 and 18. With "
                        "--count knee: where the hierarchy starts")
    p.add_argument("--count", choices=("support", "knee"), default="support",
                   help="automatic count: 'support' over-segments and merges where no part boundary is likely "
                        "(the default), 'knee' is the paper's (Fig. 4, Sec. 6.3)")
    p.add_argument("--max-parts", type=positive_int, default=20, metavar="K",
                   help="largest count of the knee (default 20)")
    p.add_argument("--modes", type=positive_int, default=70, metavar="N", help="eigenmodes used (default 70)")
    p.add_argument("--seed", type=nonnegative_int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument("--neighborhood", choices=KINDS, default="auto", help="neighbourhood kind (default auto)")
    p.add_argument("--radius", type=positive_float, help="ball radius for --neighborhood radius")
    p.add_argument("--k", type=positive_int, default=10, help="neighbour count for --neighborhood knn")
    p.add_argument("--max-points", type=positive_int, default=5000, metavar="N",
                   help="analysis cap: larger inputs are subsampled to about N points (default 5000)")
    p.add_argument("--backend", choices=("auto", "cholmod", "splu"), default="auto", help="sparse factorization")
    p.add_argument("--cluster-modes", type=positive_int, default=20, metavar="N",
                   help="lowest modes that drive the initial clustering (default 20)")
    p.add_argument("--stiffness", metavar="FILE",
                   help="per-vertex stiffness (text or .npy, one positive value per input vertex)")
    p.add_argument("--no-refine", dest="refine", action="store_false",
                   help="skip Sec. 6, the boundary optimization and the hierarchy (give the initial "
                        "decomposition of Sec. 5)")
    p.add_argument("--hierarchy", action="store_true", default=True,
                   help="hierarchical refinement, Sec. 6.3 (the default)")
    p.add_argument("--no-hierarchy", dest="hierarchy", action="store_false", help="without it")
    p.add_argument("--creases", action="store_true", default=True,
                   help="move every part boundary onto the cheapest cut across concave creases nearby (not in the "
                        "paper; the default)")
    p.add_argument("--no-creases", dest="creases", action="store_false", help="without it")
    p.add_argument("--no-rig", dest="rigging", action="store_false",
                   help="skip the weights and skeleton (weights.npy, skeleton.json, rig.glb, skeleton.bvh, rig.txt)")
    p.add_argument("--no-preview", action="store_true", help="skip preview.png")
    p.add_argument("--up", type=axis, metavar="AXIS",
                   help="the axis the pictures draw upwards: x, y, z, or --up=-x, -y, -z (default: the file's, "
                        "glTF's +y; the other formats define none: the shape's principal axes)")
