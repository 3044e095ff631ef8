"""modes.npz: what a later `modalparts refine` needs, so the global modes are
never recomputed (the input geometry, the analysis points and their
neighbourhood weights, the modes and the current labels).

A file of several pieces (``Decomposition.pieces``) keeps each piece's own
modes: ``piece_points`` are the offsets of the pieces' analysis points, the
rows of piece k in ``vectors`` hold its modes in the first columns (zeros
after them), and ``values``, ``articulation`` (row k, NaN-padded) and
``cluster_modes`` (entry k) are per piece."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError

__all__ = ["save_state", "write_state", "load_state"]


def save_state(path, dec) -> None:
    """Write the state of a fresh :class:`~modalparts.Decomposition`."""
    decs = dec.pieces or (dec,)
    K = max(d.modes.n_modes for d in decs)
    vectors = np.zeros((3 * len(dec.prepared.points), K), np.float32)
    values, articulation = np.full((len(decs), K), np.nan), np.full((len(decs), K), np.nan)
    row = 0
    for k, d in enumerate(decs):
        v = d.modes.vectors
        vectors[row:row + len(v), :v.shape[1]] = v
        values[k, :v.shape[1]], articulation[k, :v.shape[1]] = d.modes.values, d.articulation
        row += len(v)
    write_state(
        path,
        {
            "input_points": dec.shape.points,
            "input_faces": dec.shape.faces,
            "polygon_of": dec.shape.polygon_of,
            "up": dec.shape.up,
            "points": dec.prepared.points,
            "vertex_map": dec.prepared.vertex_map,
            "W": dec.weights,
            "values": values,
            "vectors": vectors,
            "articulation": articulation,
            "point_labels": dec.point_labels,
            "cluster_modes": [d.parameters.get("cluster_modes", 20) for d in decs],
            "piece_points": np.cumsum([0] + [len(d.prepared.points) for d in decs]),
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
        polygon_of=np.zeros(0, np.int64) if state.get("polygon_of") is None else state["polygon_of"],
        up=np.zeros(0) if state.get("up") is None else np.asarray(state["up"], np.float64),
        points=state["points"],
        vertex_map=state["vertex_map"],
        w_data=W.data,
        w_indices=W.indices,
        w_indptr=W.indptr,
        values=state["values"],
        vectors=np.asarray(state["vectors"]).astype(np.float32),
        articulation=state["articulation"],
        point_labels=state["point_labels"],
        cluster_modes=np.atleast_1d(np.asarray(state["cluster_modes"], np.int64)),
        piece_points=np.asarray(state.get("piece_points", [0, len(state["points"])]), np.int64),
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
    # files of one piece written before pieces were kept apart: 1-D values, one count
    s["values"], s["articulation"] = np.atleast_2d(s["values"]), np.atleast_2d(s["articulation"])
    s["cluster_modes"] = np.atleast_1d(s["cluster_modes"])
    s.setdefault("piece_points", np.array([0, n], np.int64))
    s["subsampled"] = bool(s.get("subsampled", False))
    s["creases"] = bool(s.get("creases", False))  # older files: no crease snapping on refine
    for key in ("input_faces", "faces", "polygon_of", "up"):
        if key in s and len(s[key]) == 0:
            s[key] = None
    s.setdefault("faces", None)
    s.setdefault("polygon_of", None)  # files written before polygons were kept
    s.setdefault("up", None)  # the file's up axis (glTF's +Y), None where the format has none
    return s
