"""rig.txt: the skeleton and skin weights in RigNet's text format.

One record per line, fields separated by single spaces (the format that
RigNet, Xu et al. 2020, reads and writes for its ModelsResource rigs):

- ``joints NAME X Y Z``: every joint and its position;
- ``root NAME``: the root joint;
- ``skin V NAME W [NAME W ...]``: for vertex ``V`` (0-based, in input order),
  the joints that weight it and their weights;
- ``hier PARENT CHILD``: the tree, breadth first from the root.

Names are sanitized to letters, digits and underscores (RigNet splits on
white space).

A skeleton of several roots (one per piece of a shape) gets a virtual root,
``joints origin 0 0 0`` without weights, whose children are the pieces'
roots: RigNet's reader builds its tree from the one ``root`` by the ``hier``
lines and drops every joint it does not reach.
"""

from __future__ import annotations

import numpy as np

from ..rigging.skinning import check_weights, joint_tree

__all__ = ["rignet_text", "write_rignet"]


def rignet_text(skeleton, weights, *, min_weight: float = 1e-4, max_influences: int | None = None) -> str:
    """The rig.txt of `skeleton` and `weights` as a string.

    Parameters
    ----------
    skeleton : dict
        ``{"joints": [{"name", "position", "parent", "part", "tail"}, ...], "root"}``
        (see :mod:`modalparts.rigging.skinning`).
    weights : (N, J) float
        Column ``j`` for joint ``j``, rows >= 0.
    min_weight : float, default=1e-4
        Weights below this are left out (the largest weight of a vertex is
        always kept); the kept ones are renormalized to sum to 1.
    max_influences : int, default=None
        Keep at most this many weights per vertex (the largest); all when None.

    Returns
    -------
    str
        ``skin`` lines list a vertex's joints by decreasing weight, with six decimals.
    """
    tree = joint_tree(skeleton)
    J = len(tree.parents)
    w = check_weights(weights, None, J)
    order = np.argsort(-w, axis=1, kind="stable")
    ws = np.take_along_axis(w, order, axis=1)
    keep = ws >= min_weight
    keep[:, 0] = True
    if max_influences is not None:
        keep[:, int(max_influences):] = False
    ws = np.where(keep, ws, 0.0)
    s = ws.sum(axis=1, keepdims=True)
    ws = np.divide(ws, s, out=np.zeros_like(ws), where=s > 0)
    ws[(s[:, 0] <= 0), 0] = 1.0
    names = tree.names
    heads = np.round(tree.heads, 8) + 0.0  # + 0.0: no "-0.00000000"
    lines = [f"joints {names[j]} {heads[j, 0]:.8f} {heads[j, 1]:.8f} {heads[j, 2]:.8f}" for j in range(J)]
    hier = [f"hier {names[tree.parents[j]]} {names[j]}" for j in tree.order[len(tree.roots):]]
    if len(tree.roots) > 1:  # one root per piece: a virtual root carries them (see the module docstring)
        top = "origin" if "origin" not in names else "origin_"
        lines.append(f"joints {top} 0.00000000 0.00000000 0.00000000")
        hier = [f"hier {top} {names[r]}" for r in tree.roots] + hier
    else:
        top = names[tree.root]
    lines.append(f"root {top}")
    lines += _skin_lines(np.asarray(names, dtype=object), order, ws, keep.sum(axis=1))
    lines += hier
    return "\n".join(lines) + "\n"


def _skin_lines(names: np.ndarray, order: np.ndarray, ws: np.ndarray, counts: np.ndarray) -> list[str]:
    """The ``skin`` lines, vertex by vertex: the rows of each influence count are
    formatted with one format string (a million-vertex cloud's rig in 2 s, not 5)."""
    lines = np.empty(len(counts), dtype=object)
    for c in np.unique(counts):
        rows = np.flatnonzero(counts == c)
        cols = [rows.tolist()]
        for k in range(int(c)):
            cols += [names[order[rows, k]].tolist(), ws[rows, k].tolist()]
        fmt = "skin %d" + " %s %.6f" * int(c)
        lines[rows] = [fmt % r for r in zip(*cols, strict=True)]
    return lines.tolist()


def write_rignet(path, skeleton, weights, *, min_weight: float = 1e-4, max_influences: int | None = None) -> None:
    """Write RigNet's rig.txt (see :func:`rignet_text`)."""
    text = rignet_text(skeleton, weights, min_weight=min_weight, max_influences=max_influences)
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write(text)
