"""Binary PLY with per-vertex colours, in the input's vertex and face order."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from matplotlib import colormaps

__all__ = ["part_colors", "adjacent_parts", "write_ply"]


def part_colors(n: int, adjacent: np.ndarray | None = None) -> np.ndarray:
    """``(n, 3)`` uint8 colours: tab20's ten dark hues, then its ten light ones (so the
    first ten parts all differ in hue), then golden-ratio steps around hsv. With
    `adjacent` ``(P, 2)``, the pairs of parts that touch, the same colours are dealt
    so that touching parts differ most (:func:`_contrasting`)."""
    if n <= 20:
        order = np.r_[np.arange(0, 20, 2), np.arange(1, 20, 2)]
        c = colormaps["tab20"](order[np.arange(n)])[:, :3]
    else:
        c = colormaps["hsv"]((np.arange(n) * 0.618034) % 1.0)[:, :3]
    if adjacent is not None and len(adjacent) and n > 1:
        c = c[_contrasting(c, np.asarray(adjacent, np.int64).reshape(-1, 2), n)]
    return (c * 255).round().astype(np.uint8)


def adjacent_parts(labels: np.ndarray, graph) -> np.ndarray:
    """The pairs of parts ``(P, 2)`` that a neighbourhood graph's edges join."""
    g = sp.coo_matrix(graph)
    a, b = labels[g.row], labels[g.col]
    cross = (a != b) & (a >= 0) & (b >= 0)
    return np.unique(np.sort(np.column_stack([a[cross], b[cross]]), axis=1), axis=0)


def _contrasting(palette: np.ndarray, adjacent: np.ndarray, n: int) -> np.ndarray:
    """A palette index per part, each used once, that makes touching parts differ
    most: from the palette's order, swaps of two parts' colours are kept while
    they raise the sorted distances of the touching pairs (the smallest first;
    "redmean" distances of the RGB colours). Red beside brown and pink beside
    purple were the cases to avoid."""
    rgb = palette * 255.0
    rbar = 0.5 * (rgb[:, None, 0] + rgb[None, :, 0])
    d2 = (rgb[:, None] - rgb[None, :]) ** 2
    dist = np.sqrt((2 + rbar / 256) * d2[..., 0] + 4 * d2[..., 1] + (2 + (255 - rbar) / 256) * d2[..., 2])
    pairs = np.unique(np.sort(adjacent[adjacent[:, 0] != adjacent[:, 1]], axis=1), axis=0)
    pick = np.arange(n)

    def score(p):
        return np.sort(dist[p[pairs[:, 0]], p[pairs[:, 1]]])

    best = score(pick)
    for _ in range(4 * n):  # a few passes; each kept swap raises the score
        improved = False
        for i in range(n):
            for j in range(i + 1, n):
                trial = pick.copy()
                trial[[i, j]] = trial[[j, i]]
                s = score(trial)
                diff = np.flatnonzero(s != best)
                if len(diff) and s[diff[0]] > best[diff[0]]:
                    pick, best, improved = trial, s, True
        if not improved:
            break
    return pick


def write_ply(path, points: np.ndarray, faces: np.ndarray | None, colors: np.ndarray, *, double: bool = False) -> None:
    """Write `points` (N, 3) with uint8 `colors` (N, 3) and optional `faces` (F, 3);
    coordinates as float32, or float64 with `double` (exact copies of the input)."""
    n = len(points)
    ft, name = ("<f8", "double") if double else ("<f4", "float")
    vert = np.empty(n, dtype=[("x", ft), ("y", ft), ("z", ft), ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    vert["x"], vert["y"], vert["z"] = np.asarray(points, np.float64).T
    vert["red"], vert["green"], vert["blue"] = np.asarray(colors, np.uint8).T
    header = ["ply", "format binary_little_endian 1.0", "comment written by modalparts", f"element vertex {n}"]
    header += [f"property {name} {a}" for a in "xyz"] + [f"property uchar {a}" for a in ("red", "green", "blue")]
    if faces is not None:
        header += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    header.append("end_header")
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(vert.tobytes())
        if faces is not None:
            fa = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
            fa["n"] = 3
            fa["v"] = faces
            fh.write(fa.tobytes())
