"""skeleton.bvh: the rest-pose skeleton as a Biovision hierarchy.

``HIERARCHY`` with the root joint as ``ROOT`` (its ``OFFSET`` is its position,
6 channels), every other joint as ``JOINT`` (``OFFSET`` from its parent's head,
3 rotation channels) and an ``End Site`` at the tail of each leaf's bone;
``MOTION`` holds one frame, the rest pose. Joint names are sanitized to
letters, digits and underscores.

The frame is all zeros. Readers disagree on the root's position channels:
three.js's BVHLoader adds them to the root's ``OFFSET`` (the rest pose comes
out right), Blender's importer takes them as the absolute position (its frame
would move the skeleton to the origin; its rest armature is right). With
``root="origin"`` an extra ``ROOT origin`` at (0, 0, 0) carries the 6 channels
and our root becomes its ``JOINT`` with ``OFFSET`` = its position, which every
reader places the same way, at the price of a joint that has no weights.

A skeleton of several roots (one per piece of a shape) is always written
with that ``ROOT origin``, each piece's root a ``JOINT`` under it: a
``HIERARCHY`` may hold several ``ROOT`` blocks, but many readers take only
the first and would drop the other pieces.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..rigging.skinning import joint_tree

__all__ = ["bvh_text", "write_bvh"]

ROT_CHANNELS = "Zrotation Xrotation Yrotation"


def _fmt(v) -> str:
    return " ".join(f"{float(x):.8g}" for x in v)


def bvh_text(skeleton, *, frame_time: float = 1.0 / 30.0, root: str = "joint") -> str:
    """The BVH file of `skeleton` (see :mod:`modalparts.rigging.skinning`) as a string.

    Parameters
    ----------
    skeleton : dict
        ``{"joints": [{"name", "position", "parent", "part", "tail"}, ...], "root"}``.
    frame_time : float, default=1/30
        The ``Frame Time`` of the single frame.
    root : {"joint", "origin"}, default="joint"
        ``"joint"``: the skeleton's root joint is the BVH ``ROOT``;
        ``"origin"``: an extra ``ROOT origin`` at (0, 0, 0) above it (see the module docstring),
        which a skeleton of several roots always gets.

    Returns
    -------
    str
        Joints are listed depth first from the root (then from each other
        root), children in the order of their indices; the frame's channels
        follow that order.
    """
    if root not in ("joint", "origin"):
        raise InputError(f"`root` must be 'joint' or 'origin', got {root!r}")
    tree = joint_tree(skeleton)
    J = len(tree.parents)
    children = [[] for _ in range(J)]
    for j in range(J):
        if tree.parents[j] >= 0:
            children[tree.parents[j]].append(j)
    if len(tree.roots) > 1:
        root = "origin"  # one ROOT holds every piece (see the module docstring)
    lines = ["HIERARCHY"]
    n_joints = 0
    base = 0
    if root == "origin":
        name = "origin" if "origin" not in tree.names else "origin_"
        lines += [f"ROOT {name}", "{", "\tOFFSET 0 0 0", f"\tCHANNELS 6 Xposition Yposition Zposition {ROT_CHANNELS}"]
        n_joints, base = 1, 1
    # an explicit stack instead of recursion: a long chain must not hit the recursion limit
    stack = [("open", r, base) for r in reversed(tree.roots)]
    while stack:
        op, j, depth = stack.pop()
        pad = "\t" * depth
        if op == "close":
            lines.append(f"{pad}}}")
            continue
        n_joints += 1
        p = tree.parents[j]
        if p < 0 and root == "joint":
            lines += [f"ROOT {tree.names[j]}", "{", f"\tOFFSET {_fmt(tree.heads[j])}",
                      f"\tCHANNELS 6 Xposition Yposition Zposition {ROT_CHANNELS}"]
        else:
            offset = tree.heads[j] - (tree.heads[p] if p >= 0 else 0.0)
            lines += [f"{pad}JOINT {tree.names[j]}", f"{pad}{{", f"{pad}\tOFFSET {_fmt(offset)}",
                      f"{pad}\tCHANNELS 3 {ROT_CHANNELS}"]
        if not children[j]:
            lines += [f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET {_fmt(tree.tails[j] - tree.heads[j])}",
                      f"{pad}\t}}"]
        stack.append(("close", j, depth))
        stack.extend(("open", c, depth + 1) for c in reversed(children[j]))
    if root == "origin":
        lines.append("}")
    frame = np.zeros(6 + 3 * (n_joints - 1))
    lines += ["MOTION", "Frames: 1", f"Frame Time: {frame_time:.8g}", _fmt(frame)]
    return "\n".join(lines) + "\n"


def write_bvh(path, skeleton, *, frame_time: float = 1.0 / 30.0, root: str = "joint") -> None:
    """Write the rest-pose BVH of `skeleton` (see :func:`bvh_text`)."""
    text = bvh_text(skeleton, frame_time=frame_time, root=root)
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write(text)
