"""Local thickness of a shape: the radius of the largest inner ball at each point.

A point's medial ball touches the surface at the point and at one other point
and holds no point inside. It is found by shrinking (Ma, Bae and Verbeek 2012,
"3D medial axis point approximation using nearest neighbors and the normal
field"): start with a huge ball tangent at the point, on the side opposite its
outward normal; move its far side to the sample nearest its centre, recompute
the radius of the ball through both, repeat until the nearest sample is on the
ball. Works on mesh vertices and point clouds alike (it needs outward normals
only). The radii are then smoothed in log space along the surface graph, so
that a sampling artefact does not read as a change of thickness.

Used by the crease cuts (:mod:`modalparts.segmentation.creases`): the cost of cutting across
an edge is divided by the thickness there, so that a cut is judged by its
shape and not by its length (docs/DESIGN.md, "Cuts judged by their shape").
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

__all__ = ["medial_radius", "local_thickness"]

_CANDIDATES = 8  # samples nearest a ball's centre searched for its far side


def medial_radius(points: np.ndarray, normals: np.ndarray, *, iterations: int = 30,
                  min_angle: float = 30.0) -> np.ndarray:
    """Radius ``(n,)`` of each point's inner medial ball (shrinking-ball algorithm).

    Parameters
    ----------
    points : (n, 3) float64
    normals : (n, 3) float64
        Outward unit normals.
    iterations : int, default=30
        Shrinking steps at most (a ball settles in 5-10).
    min_angle : float, default=30.0
        A sample seen from the ball's centre within this angle (degrees) of
        the point itself is a neighbour on the same side, not the far side:
        the ball stops there (Ma et al.'s denoising; without it a slightly
        tilted normal shrinks the ball onto the point's own neighbours).

    Radii are capped at the points' bounding-box diagonal (an open or flat
    shape has no inner ball on its convex side) and floored at 1e-6 of it.
    """
    P = np.asarray(points, np.float64)
    N = np.asarray(normals, np.float64)
    n = len(P)
    diag = float(np.linalg.norm(np.ptp(P, axis=0))) or 1.0
    tree = cKDTree(P)
    r = np.full(n, diag)
    partner = np.full(n, -1, np.int64)
    active = np.ones(n, bool)
    for _ in range(iterations):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        _, near = tree.query(P[idx] - r[idx, None] * N[idx], k=min(_CANDIDATES, n))
        near = near.reshape(len(idx), -1)
        # the far side faces the point's own side (within 60 degrees, either orientation);
        # a sample whose normal is across it (a neighbouring face of a box) is no far side
        facing = np.abs(np.einsum("ikj,ij->ik", N[near], N[idx])) > 0.5
        q = near[np.arange(len(idx)), np.argmax(facing, axis=1)]
        pq = P[idx] - P[q]
        den = 2.0 * np.einsum("ij,ij->i", pq, N[idx])
        r_new = np.einsum("ij,ij->i", pq, pq) / np.maximum(den, 1e-300)
        # the angle between the point and the new touching sample, seen from the new centre
        cos = 1.0 - 2.0 * np.einsum("ij,ij->i", pq, pq) / np.maximum(4.0 * r_new**2, 1e-300)
        # the sample nearest the centre is the point itself (the ball is empty), on
        # the point's outer side, or a neighbour on the same side: the ball stops
        settled = ~facing.any(axis=1) | (q == idx) | (den <= 1e-12 * diag) | (cos > np.cos(np.deg2rad(min_angle)))
        r_new = np.where(settled, r[idx], np.minimum(r_new, r[idx]))
        done = settled | (q == partner[idx]) | (r[idx] - r_new <= 1e-9 * diag)
        partner[idx] = np.where(settled, partner[idx], q)
        r[idx] = r_new
        active[idx[done]] = False
    return np.clip(r, 1e-6 * diag, diag)


def local_thickness(points: np.ndarray, normals: np.ndarray, edges: np.ndarray, *, rounds: int = 10,
                    oriented: bool = True) -> np.ndarray:
    """:func:`medial_radius` smoothed in log space by `rounds` of averaging with the
    neighbours along `edges` ``(E, 2)``: ``(n,)`` float64, positive.

    Without `oriented` (a point cloud's estimated normals, whose orientation
    can flip across a thin part), each point takes the smaller of its two
    tangent balls, on either side of its normal."""
    r = medial_radius(points, normals)
    if not oriented:
        r = np.minimum(r, medial_radius(points, -np.asarray(normals, np.float64)))
    n = len(r)
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    if not len(edges) or rounds <= 0:
        return r
    A = sp.coo_matrix((np.ones(2 * len(edges)), (np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]])),
                      shape=(n, n)).tocsr()
    A.data[:] = 1.0
    mean = sp.diags(1.0 / np.maximum(np.asarray(A.sum(axis=1)).ravel(), 1.0)) @ A
    x = np.log(r)
    for _ in range(rounds):
        x = 0.5 * x + 0.5 * (mean @ x)
    return np.exp(x)
