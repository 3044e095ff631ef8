"""modes.npz: what a later `modalparts refine` needs, so the global modes are
never recomputed (the input geometry, the analysis points and their
neighbourhood weights, the modes and the current labels)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError

__all__ = ["save_state", "write_state", "load_state"]


def save_state(path, dec) -> None:
    """Write the state of a fresh :class:`~modalparts.Decomposition`."""
    write_state(
        path,
        {
            "input_points": dec.shape.points,
            "input_faces": dec.shape.faces,
            "points": dec.prepared.points,
            "vertex_map": dec.prepared.vertex_map,
            "W": dec.weights,
            "values": dec.modes.values,
            "vectors": dec.modes.vectors,
            "articulation": dec.articulation,
            "point_labels": dec.point_labels,
            "cluster_modes": dec.parameters.get("cluster_modes", 20),
            "subsampled": dec.prepared.subsampled,
            "faces": dec.prepared.faces,
            "creases": bool(dec.parameters.get("creases", False) and dec.parameters.get("refine", False)),
        },
    )


def write_state(path, state: dict) -> None:
    """Write a state dict as :func:`load_state` returns it (modes stored as float32)."""
    W = sp.csr_matrix(state["W"])
    f = state["input_faces"]
    np.savez(
        path,
        input_points=state["input_points"],
        input_faces=np.zeros((0, 3), np.int64) if f is None else f,
        points=state["points"],
        vertex_map=state["vertex_map"],
        w_data=W.data,
        w_indices=W.indices,
        w_indptr=W.indptr,
        values=state["values"],
        vectors=np.asarray(state["vectors"]).astype(np.float32),
        articulation=state["articulation"],
        point_labels=state["point_labels"],
        cluster_modes=np.int64(state["cluster_modes"]),
        subsampled=np.bool_(state.get("subsampled", False)),
        faces=np.zeros((0, 3), np.int64) if state.get("faces") is None else state["faces"],
        creases=np.bool_(state.get("creases", False)),
    )


def load_state(path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            s = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read {path}: {exc}") from None
    n = len(s["points"])
    s["W"] = sp.csr_matrix((s.pop("w_data"), s.pop("w_indices"), s.pop("w_indptr")), shape=(n, n))
    s["vectors"] = s["vectors"].astype(np.float64)
    s["subsampled"] = bool(s.get("subsampled", False))
    s["creases"] = bool(s.get("creases", False))  # older files: no crease snapping on refine
    for key in ("input_faces", "faces"):
        if key in s and len(s[key]) == 0:
            s[key] = None
    s.setdefault("faces", None)
    return s
