"""Label files: one integer per line (``labels.txt``; Princeton ``.seg`` for faces)."""

from __future__ import annotations

import numpy as np

__all__ = ["write_labels", "write_seg", "read_seg"]


def write_labels(path, labels: np.ndarray) -> None:
    """One integer per line, in input order."""
    np.savetxt(path, np.asarray(labels, dtype=np.int64), fmt="%d")


write_seg = write_labels  # the Princeton .seg format is one face label per line


def read_seg(path) -> np.ndarray:
    """Read a ``.seg`` / ``labels.txt`` file."""
    return np.loadtxt(path, dtype=np.int64, ndmin=1)
