"""Result types of the pipeline (frozen dataclasses)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .analysis.modes import Modes
from .segmentation.clustering import Clustering
from .shape import Prepared, Shape

__all__ = ["Decomposition"]


@dataclass(frozen=True, eq=False)
class Decomposition:
    """A decomposition of a shape into near-rigid parts.

    Attributes
    ----------
    shape : Shape
        The input, as given.
    labels : (N,) int64
        Part of every input vertex, ``0..n_parts-1``.
    face_labels : (F,) int64 or None
        Part of every input face (the majority of its vertices' parts).
    n_parts : int
    prepared : Prepared
        The analysis domain (cleaned, possibly subsampled points).
    point_labels : (n,) int64
        Part of every analysis point.
    modes : Modes
    articulation : (K,) float64
        Eq. 10 weights of the modes, normalized over the ``parameters["cluster_modes"]`` that
        drive the parts: the least articulated of those weighs 1.
    rigidity : (n,) float64
        Weighted local rigidity error ``E_i(U)`` of every analysis point (Fig. 3).
    clustering : Clustering
        The initial decomposition (Sec. 5): its labels, seeds, the error
        curve and its knee score (Fig. 4, `Clustering.curvature`).
    weights : (n, n) scipy.sparse.csr_matrix
        The neighbourhood weights ``w_ij`` of the analysis points (Eq. 1).
    boundary : dict or None
        ``{"supports": Supports, "groups": [...]}`` of the boundary
        optimization (Sec. 6.2), None when it did not run.
    hierarchy : list of dict or None
        The refinement tree (Sec. 6.3): ``id, parent, depth, kappa1, size,
        part`` per node; None when it did not run.
    skin_weights : (N, J) float32 or None
        Association weights per input vertex (Sec. 7.1), rows summing to 1;
        column j is joint j, which lies in part ``skeleton.part_of[j]`` (a part's
        own joint, or the root of a limb it holds: docs/DESIGN.md, "Joints at limb roots").
    skeleton : Skeleton or None
        The joint hierarchy (Sec. 7.2).
    parameters : dict
    timings : dict
        Seconds per stage: ``modes``, ``clustering``, ``total`` and more.
    pieces : tuple of Decomposition
        For a mesh of several separate pieces, each piece's own decomposition
        (the largest in area first; parts, joints and analysis points are numbered piece
        after piece, and `modes`, `articulation` and the error curve are the
        first piece's); empty for one piece.
    """

    shape: Shape
    labels: np.ndarray
    face_labels: np.ndarray | None
    n_parts: int
    prepared: Prepared
    point_labels: np.ndarray
    modes: Modes
    articulation: np.ndarray
    rigidity: np.ndarray
    clustering: Clustering
    weights: object = None
    boundary: dict | None = None
    hierarchy: list | None = None
    skin_weights: np.ndarray | None = None
    skeleton: object = None
    parameters: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    pieces: tuple = ()

    @property
    def error_curve(self) -> dict:
        """The Fig. 4 curve: part counts, ``max_i l_i(U)`` and the knee score of its log
        (key ``curvature``; :func:`modalparts.segmentation.clustering.choose_count`)."""
        c = self.clustering
        return {
            "counts": c.counts.tolist(),
            "peak_error": c.peak_error.tolist(),
            "curvature": [None if np.isnan(v) else float(v) for v in c.curvature],
        }
