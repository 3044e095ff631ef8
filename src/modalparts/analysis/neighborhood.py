"""Point neighbourhoods N_i and the weights w_ij of the energy (Eq. 1).

``W[i, j] = w_ij = 1 / (|N_i| + |N_j|)`` for ``j in N_i`` (the paper's
symmetric choice), on a symmetric graph: the mesh 1-ring, or for point
clouds a radius ball or the k nearest neighbours, symmetrized.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..errors import InputError, check_int
from ..shape import BALL, mesh_edges

__all__ = ["neighborhood", "graph_weights", "default_radius", "KINDS"]

KINDS = ("auto", "ring", "radius", "knn")


def default_radius(points: np.ndarray) -> float:
    """The default ball radius: 1.25 x the median distance to the 8th nearest
    point, about a dozen neighbours on an evenly sampled surface."""
    d, _ = cKDTree(points).query(points, k=min(9, len(points)))
    return BALL * float(np.median(d[:, -1]))


def neighborhood(
    points: np.ndarray,
    faces: np.ndarray | None = None,
    *,
    kind: str = "auto",
    radius: float | None = None,
    k: int = 10,
    stiffness: np.ndarray | None = None,
) -> sp.csr_matrix:
    """The weighted neighbourhood graph of Eq. 1.

    Parameters
    ----------
    points : (N, 3) float64
    faces : (F, 3) int64 or None
    kind : {"auto", "ring", "radius", "knn"}, default="auto"
        ``"ring"``: mesh 1-ring (needs faces); ``"radius"``: all points within
        `radius`; ``"knn"``: the `k` nearest points. ``"auto"`` is ``"ring"``
        for meshes and ``"radius"`` for point clouds. Point graphs are
        symmetrized and joined with the 4 nearest points, so that no point is
        left without neighbours.
    radius : float or None, default=None
        Ball radius; ``None`` takes :func:`default_radius`.
    k : int, default=10
        Neighbour count of ``"knn"``.
    stiffness : (N,) float or None, default=None
        Optional per-point factors; the weight of edge ij is multiplied by
        the mean of the two points' factors.

    Returns
    -------
    W : (N, N) scipy.sparse.csr_matrix
        Symmetric, zero diagonal, ``W[i, j] = 1 / (|N_i| + |N_j|)``.
    """
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    if kind not in KINDS:
        raise InputError(f"unknown neighborhood kind {kind!r}; choose one of {', '.join(KINDS)}")
    if kind == "auto":
        kind = "ring" if faces is not None else "radius"
    if kind == "ring":
        if faces is None:
            raise InputError("neighborhood kind 'ring' needs a mesh; this input has no faces")
        edges = mesh_edges(np.asarray(faces, dtype=np.int64))
    else:
        tree = cKDTree(points)
        if kind == "radius":
            r = default_radius(points) if radius is None else float(radius)
            if not np.isfinite(r) or r <= 0:
                raise InputError(f"`radius` must be a positive number, got {radius!r}")
            pairs = tree.query_pairs(r, output_type="ndarray")
            kk = 4
        else:
            k = check_int(k, "k", 3)
            pairs = np.empty((0, 2), np.int64)
            kk = int(k)
        _, nn = tree.query(points, k=min(kk + 1, n))
        knn = np.column_stack([np.repeat(np.arange(n), nn.shape[1] - 1), nn[:, 1:].ravel()])
        edges = np.sort(np.concatenate([pairs.reshape(-1, 2), knn]), axis=1)
        edges = np.unique(edges[edges[:, 0] != edges[:, 1]], axis=0)
    return graph_weights(n, edges, stiffness)


def graph_weights(n: int, edges: np.ndarray, stiffness: np.ndarray | None = None) -> sp.csr_matrix:
    """Weights ``w_ij = 1/(|N_i|+|N_j|)`` on the undirected `edges` ``(E, 2)``."""
    edges = np.asarray(edges, dtype=np.int64)
    deg = np.bincount(edges.ravel(), minlength=n).astype(np.float64)
    w = 1.0 / (deg[edges[:, 0]] + deg[edges[:, 1]])
    if stiffness is not None:
        s = np.asarray(stiffness, dtype=np.float64).ravel()
        if s.shape != (n,) or not np.isfinite(s).all() or (s <= 0).any():
            raise InputError(f"`stiffness` must hold {n} positive finite values, got shape {s.shape}")
        w = w * 0.5 * (s[edges[:, 0]] + s[edges[:, 1]])
    i = np.concatenate([edges[:, 0], edges[:, 1]])
    j = np.concatenate([edges[:, 1], edges[:, 0]])
    return sp.csr_matrix((np.concatenate([w, w]), (i, j)), shape=(n, n))
