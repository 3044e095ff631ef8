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


#: what a state holds, each array's number of dimensions
_FIELDS = {"input_points": 2, "input_faces": 2, "points": 2, "vertex_map": 1, "w_data": 1, "w_indices": 1,
           "w_indptr": 1, "vectors": 2, "point_labels": 1}


def load_state(path) -> dict:
    """The state :func:`write_state` wrote, checked: an InputError for a file that is damaged, not
    a state, or whose arrays do not fit together (sizes, indices, labels)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            s = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - a truncated zip, random bytes, a pickle: all one message
        raise InputError(f"cannot read {path}: not a result's state ({type(exc).__name__}); decompose again") \
            from None
    try:
        _check_state(s)
        n = len(s["points"])
        s["W"] = sp.csr_matrix((s.pop("w_data"), s.pop("w_indices"), s.pop("w_indptr")), shape=(n, n))
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"cannot read {path}: a damaged state ({exc}); decompose again") from None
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


def _check_state(s: dict) -> None:
    """A ValueError naming the first array of a state that is missing or does not fit the others."""
    for key, ndim in _FIELDS.items():
        if key not in s:
            raise ValueError(f"no {key}")
        if s[key].ndim != ndim or s[key].dtype.kind not in "iuf" or not np.isfinite(s[key]).all():
            raise ValueError(f"{key} is not a finite {ndim}-D array of numbers")
    n, m = len(s["points"]), len(s["input_points"])
    ints = ("vertex_map", "point_labels", "input_faces", "w_indices", "w_indptr")
    if any(s[k].dtype.kind not in "iu" for k in ints):
        raise ValueError("an index array holds non-integers")
    if s["vertex_map"].shape != (m,) or (len(s["vertex_map"]) and not 0 <= s["vertex_map"].min() <= s[
            "vertex_map"].max() < n):
        raise ValueError("vertex_map does not map the input vertices to the analysis points")
    if s["point_labels"].shape != (n,) or (n and not 0 <= s["point_labels"].min() <= s["point_labels"].max() < n):
        raise ValueError("point_labels is not one part per analysis point")
    f = s["input_faces"]
    if f.size and (f.shape[1] != 3 or not 0 <= f.min() <= f.max() < m):
        raise ValueError("input_faces holds indices outside the input vertices")
    if s["vectors"].shape[0] != 3 * n or s["points"].shape[1:] != (3,):
        raise ValueError("the modes do not fit the analysis points")
