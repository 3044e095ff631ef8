"""Label files: one integer per line (``labels.txt``; Princeton ``.seg`` for faces)."""

from __future__ import annotations

import numpy as np

__all__ = ["write_labels", "write_seg", "read_seg", "polygon_labels"]


def write_labels(path, labels: np.ndarray) -> None:
    """One integer per line, in input order (as ``np.savetxt(fmt="%d")`` writes them, six times faster)."""
    values = np.asarray(labels, dtype=np.int64).ravel().tolist()
    with open(path, "w", encoding="ascii") as fh:
        fh.write("".join(f"{v}\n" for v in values))


write_seg = write_labels  # the Princeton .seg format is one face label per line


def polygon_labels(face_labels: np.ndarray, polygon_of: np.ndarray | None) -> np.ndarray:
    """One label per face of the input file from the labels of the triangles
    (`polygon_of`: each triangle's polygon, see :attr:`modalparts.Shape.polygon_of`):
    the label most of a polygon's triangles have, ties to its first triangle's.
    `face_labels` as they are when `polygon_of` is None (each triangle a face)."""
    labels = np.asarray(face_labels, dtype=np.int64)
    if polygon_of is None:
        return labels
    poly = np.asarray(polygon_of, dtype=np.int64)
    _, pair, votes = np.unique(poly * (int(labels.max()) + 1) + labels, return_inverse=True, return_counts=True)
    order = np.lexsort((np.arange(len(poly)), -votes[pair.ravel()], poly))  # per polygon: most votes, then first
    best = order[np.concatenate([[True], poly[order][1:] != poly[order][:-1]])]
    out = np.empty(int(poly.max()) + 1, np.int64)
    out[poly[best]] = labels[best]
    return out


def read_seg(path) -> np.ndarray:
    """Read a ``.seg`` / ``labels.txt`` file."""
    return np.loadtxt(path, dtype=np.int64, ndmin=1)
