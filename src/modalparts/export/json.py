"""summary.json: what was computed, with which parameters, how fast."""

from __future__ import annotations

import json

import numpy as np

__all__ = ["summary", "write_summary"]


def _clean(obj):
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if np.isfinite(v) else None
    return obj


def summary(dec, files=None) -> dict:
    """The summary of a :class:`~modalparts.Decomposition` as plain JSON types; `files`: the
    names of the result folder's files (this one's too), so that its completeness can be checked."""
    from .. import __version__

    m = dec.modes
    sizes = np.bincount(dec.labels, minlength=dec.n_parts)
    return _clean(
        {
            "version": __version__,
            "input": dec.shape.name,
            "n_points": len(dec.shape.points),
            "n_faces": None if dec.shape.faces is None else len(dec.shape.faces),
            "n_analysis_points": len(dec.prepared.points),
            "input_notes": dec.prepared.notes,
            "n_parts": dec.n_parts,
            "part_sizes": sizes,
            "eigenvalues": m.values,
            "eigen_residual_max": float(m.residuals.max() / m.norm),
            "hessian_norm": m.norm,
            "n_components": m.n_components,
            "rigid_nullity": m.nullity,
            "articulation": dec.articulation,
            "error_curve": dec.error_curve,
            "initial_n_parts": dec.clustering.n_parts,
            "hierarchy": dec.hierarchy,
            "patch_groups": None if dec.boundary is None else [list(g) for g in dec.boundary["groups"]],
            "skeleton": None if dec.skeleton is None else {
                "root": dec.skeleton.root,
                "roots": dec.skeleton.roots,
                "parents": dec.skeleton.parents,
                "mst": dec.skeleton.edges,
            },
            "parameters": dec.parameters,
            "timings": {k: round(v, 4) for k, v in dec.timings.items()},
            "files": files,
        }
    )


def write_summary(path, dec, files=None) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(summary(dec, files), fh, indent=1)
        fh.write("\n")
