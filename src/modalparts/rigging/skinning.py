"""Linear blend skinning with our skeleton and weights: the proof that the rig works.

A skeleton is the plain dict written to ``skeleton.json``::

    {"joints": [{"name": str, "position": [x, y, z], "parent": int | None,
                 "part": int, "tail": [x, y, z]}, ...],
     "root": int, "roots": [int, ...]}

Joint ``j`` is the head of the bone of part ``joints[j]["part"]`` (where that
part meets its parent part; for a root, the part's centre) and ``tail`` is
the other end of that bone. A shape of several pieces has one root per piece
(a forest): every joint without a parent is a root, ``root`` is the main one
(the largest piece's) and ``roots`` lists them all, ``root`` first. Column ``j`` of a weight matrix belongs to joint
``j``. Joints may be listed in any order: parents need not come first.

Every transform here is a ``(4, 4)`` matrix that maps rest-pose coordinates
to posed coordinates (the "skinning matrix" of LBS, the product of a joint's
world transform and its inverse bind matrix), so the rest pose is the
identity for every joint.
"""

from __future__ import annotations

import re
from typing import NamedTuple

import numpy as np

from ..errors import InputError

__all__ = [
    "JointTree",
    "joint_tree",
    "check_weights",
    "parse_rotation",
    "rotation_matrix",
    "bone_transforms",
    "pose_vertices",
    "fit_bone_transforms",
    "fit_skinned_transforms",
]

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


class JointTree(NamedTuple):
    """A skeleton dict as arrays, checked (see :func:`joint_tree`)."""

    heads: np.ndarray  # (J, 3) float64, joint positions
    tails: np.ndarray  # (J, 3) float64, the far end of each joint's bone
    parents: np.ndarray  # (J,) int64, -1 for a root
    parts: np.ndarray  # (J,) int64, the part whose bone starts at the joint
    order: np.ndarray  # (J,) int64, the roots, then breadth first: every joint after its parent
    names: list  # J unique names of letters, digits and underscores
    root: int  # the main root
    roots: tuple  # every joint without a parent, `root` first


def _sanitize(name, j: int) -> str:
    s = re.sub(r"[^0-9A-Za-z_]", "_", str(name)).strip("_") if name is not None else ""
    return s or f"joint{j}"


def joint_tree(skeleton) -> JointTree:
    """Check a skeleton dict and return it as arrays.

    Parameters
    ----------
    skeleton : dict
        ``{"joints": [...], "root": int}`` as described in the module docstring;
        without ``root``, the first joint without a parent is the main root.
        A missing ``tail`` is put halfway along the direction from the parent
        (at the mean of the children for an inner joint).

    Returns
    -------
    JointTree
        ``heads``, ``tails``, ``parents`` (-1 for a root), ``parts``,
        ``order`` (parents before children), ``names`` (sanitized to
        ``[0-9A-Za-z_]``, made unique by appending the joint index), ``root``
        and ``roots``.

    Raises
    ------
    InputError
        If a joint lacks a position, a parent index is out of range, no joint
        is a root, ``root`` is not one, or the parents form a cycle.

    Examples
    --------
    >>> t = joint_tree({"joints": [{"name": "a b", "position": [0, 0, 0], "parent": None, "part": 0},
    ...                            {"name": "c", "position": [1, 0, 0], "parent": 0, "part": 1}], "root": 0})
    >>> t.names, t.parents.tolist(), t.tails[1].tolist()
    (['a_b', 'c'], [-1, 0], [1.5, 0.0, 0.0])
    >>> joint_tree({"joints": [{"position": [0, 0, 0], "parent": None}, {"position": [5, 0, 0], "parent": None}],
    ...             "root": 1}).roots
    (1, 0)
    """
    if not isinstance(skeleton, dict) or not isinstance(skeleton.get("joints"), (list, tuple)):
        raise InputError(f"a skeleton must be a dict with a list under 'joints', got {type(skeleton).__name__}")
    joints = skeleton["joints"]
    J = len(joints)
    if J == 0:
        raise InputError("the skeleton has no joints")
    try:
        heads = np.array([j["position"] for j in joints], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"every joint needs a 'position' [x, y, z]: {exc}") from None
    if heads.shape != (J, 3) or not np.isfinite(heads).all():
        raise InputError(f"joint positions must be J finite [x, y, z], got an array of shape {heads.shape}")
    parents = _parents(joints)
    root, roots = _roots(skeleton, parents)
    children = [[] for _ in range(J)]
    for k in np.flatnonzero(parents >= 0):
        children[parents[k]].append(int(k))
    order = _breadth_first(roots, children)
    try:
        parts = np.array([int(j.get("part", k)) for k, j in enumerate(joints)], np.int64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"every joint's 'part' must be an integer: {exc}") from None
    tails = _tails(joints, heads, parents, children)
    names = [_sanitize(j.get("name"), k) for k, j in enumerate(joints)]
    if len(set(names)) < J:
        names = [n if names.count(n) == 1 else f"{n}_{k}" for k, n in enumerate(names)]
    return JointTree(heads, tails, parents, parts, order, names, root, roots)


def _parents(joints: list) -> np.ndarray:
    """Each joint's parent index ``(J,) int64``, -1 for a root, checked."""
    J = len(joints)
    parents = np.empty(J, np.int64)
    for k, jt in enumerate(joints):
        p = jt.get("parent")
        if p is None:
            parents[k] = -1
        elif isinstance(p, (bool, float)) or not isinstance(p, (int, np.integer)) or not 0 <= p < J or p == k:
            raise InputError(f"joint {k}: parent must be null or another joint's index in [0, {J}), got {p!r}")
        else:
            parents[k] = p
    return parents


def _roots(skeleton: dict, parents: np.ndarray) -> tuple[int, tuple]:
    """The main root (the skeleton's ``root``, else the first joint without a parent) and every
    root, the main one first."""
    roots = np.flatnonzero(parents < 0).tolist()
    if not roots:
        raise InputError(f"a skeleton needs at least one joint with parent null, got none among {len(parents)}")
    root = skeleton.get("root", roots[0])
    if root not in roots or isinstance(root, bool):
        raise InputError(f"skeleton 'root' is {root!r} but the joints without a parent are {roots}")
    root = int(root)
    return root, (root, *(r for r in roots if r != root))


def _breadth_first(roots: tuple, children: list) -> np.ndarray:
    """The joints ``(J,) int64``: the `roots`, then breadth first (every joint after its parent);
    an :class:`InputError` when the parents form a cycle."""
    J = len(children)
    order, seen = list(roots), np.zeros(J, bool)
    seen[list(roots)] = True
    for k in order:  # breadth first from every root; grows while iterating
        for c in children[k]:
            if not seen[c]:
                seen[c] = True
                order.append(c)
    if len(order) != J:
        lost = np.flatnonzero(~seen).tolist()
        raise InputError(f"the joints' parents form a cycle: joints {lost} never reach a root")
    return np.array(order, np.int64)


def _tails(joints: list, heads: np.ndarray, parents: np.ndarray, children: list) -> np.ndarray:
    """Each bone's far end ``(J, 3)``: the joint's ``tail``, else the mean of its children's
    heads, else half the parent's bone on."""
    tails = heads.copy()
    for k, jt in enumerate(joints):
        if jt.get("tail") is not None:
            tails[k] = np.asarray(jt["tail"], dtype=np.float64).reshape(3)
        elif children[k]:
            tails[k] = heads[children[k]].mean(axis=0)
        elif parents[k] >= 0:
            tails[k] = heads[k] + 0.5 * (heads[k] - heads[parents[k]])
    if not np.isfinite(tails).all():
        raise InputError("joint tails must be finite [x, y, z]")
    return tails


def parse_rotation(text: str) -> tuple[int, np.ndarray, float]:
    """Parse ``PART:AXIS:DEGREES``, the command line's ``--rotate`` value.

    Parameters
    ----------
    text : str
        A part id (integer >= 0), an axis (``x``, ``y``, ``z`` or three
        comma-separated numbers ``a,b,c``, not all zero) and an angle in degrees
        (right hand about the axis), separated by colons.

    Returns
    -------
    part : int
    axis : (3,) float
        Unit vector.
    degrees : float

    Raises
    ------
    InputError
        If `text` does not have that form.

    Examples
    --------
    >>> parse_rotation("2:z:45")
    (2, array([0., 0., 1.]), 45.0)
    >>> parse_rotation("1:0,3,4:-30")[1]
    array([0. , 0.6, 0.8])
    """
    fields = str(text).strip().split(":")
    form = "expected PART:AXIS:DEGREES with AXIS x, y, z or a,b,c (e.g. 2:z:45 or 1:0,1,1:-30)"
    if len(fields) != 3:
        raise InputError(f"bad rotation {text!r}: {form}")
    p, a, d = (f.strip() for f in fields)
    if not re.fullmatch(r"\+?\d+", p):
        raise InputError(f"bad rotation {text!r}: the part must be an integer >= 0, got {p!r}")
    if a.lower() in _AXES:
        axis = np.array(_AXES[a.lower()])
    else:
        try:
            axis = np.array([float(v) for v in a.split(",")])
        except ValueError:
            axis = np.zeros(0)
        if axis.shape == (3,) and np.isfinite(axis).all():
            axis = axis / max(np.abs(axis).max(), 1e-300)  # 1e200,0,0: its norm would overflow
        if axis.shape != (3,) or not np.isfinite(axis).all() or not np.linalg.norm(axis) > 0:
            raise InputError(f"bad rotation {text!r}: the axis must be x, y, z or three numbers a,b,c not all 0, "
                             f"got {a!r}")
        axis = axis / np.linalg.norm(axis)
    try:
        degrees = float(d)
    except ValueError:
        degrees = float("nan")
    if not np.isfinite(degrees):
        raise InputError(f"bad rotation {text!r}: the angle must be a finite number of degrees, got {d!r}")
    return int(p), axis, degrees


def rotation_matrix(axis, degrees: float) -> np.ndarray:
    """``(3, 3)`` right-handed rotation by `degrees` about `axis` (Rodrigues' formula)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    t = np.deg2rad(degrees)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(t) * K + (1.0 - np.cos(t)) * (K @ K)


def bone_transforms(skeleton, rotations=()) -> np.ndarray:
    """Forward kinematics: each joint's transform from rest to pose.

    Each rotation turns the bone of a part about its joint's head ``h_j``;
    every joint inherits the transform of its parent, so rotating a part moves
    the parts below it in the tree with it:
    ``A_j = A_parent(j) T(h_j) R_j T(-h_j)``. The axis is given in rest-pose
    coordinates and turns with the parent bones (a bone's local axis, as in
    glTF, since our joints have no rest rotation).

    Parameters
    ----------
    skeleton : dict
        See the module docstring.
    rotations : sequence of (part, axis, degrees) or str, default=()
        As :func:`parse_rotation` returns them (strings are parsed with it).
        Several rotations of one part are applied in the order given.

    Returns
    -------
    (J, 4, 4) float
        One transform per joint, in the skeleton's joint order; the identity
        for every joint when `rotations` is empty.

    Raises
    ------
    InputError
        If a rotation names a part that has no joint.

    Examples
    --------
    >>> sk = {"joints": [{"position": [0, 0, 0], "parent": None, "part": 0},
    ...                  {"position": [1, 0, 0], "parent": 0, "part": 1}], "root": 0}
    >>> A = bone_transforms(sk, ["1:z:90"])
    >>> (A[1] @ [2.0, 0, 0, 1]).round(12).tolist()
    [1.0, 1.0, 0.0, 1.0]
    """
    tree = joint_tree(skeleton)
    J = len(tree.parents)
    local = np.broadcast_to(np.eye(4), (J, 4, 4)).copy()
    for rot in rotations:
        part, axis, degrees = parse_rotation(rot) if isinstance(rot, str) else rot
        hit = np.flatnonzero(tree.parts == int(part))
        if len(hit) == 0:
            raise InputError(f"cannot rotate part {part}: no joint belongs to it (parts with joints: "
                             f"{sorted(set(tree.parts.tolist()))})")
        R = rotation_matrix(axis, float(degrees))
        for j in hit:
            h = tree.heads[j]
            M = np.eye(4)
            M[:3, :3] = R
            M[:3, 3] = h - R @ h  # T(h) R T(-h)
            local[j] = M @ local[j]
    world = local.copy()
    for j in tree.order[len(tree.roots):]:  # the roots come first
        world[j] = world[tree.parents[j]] @ local[j]
    return world


def check_weights(weights, n: int | None = None, J: int | None = None) -> np.ndarray:
    """Skin weights as float64 ``(n, J)``: finite, >= 0 (entries above -1e-6 clipped to 0).

    `n` (vertices) and `J` (joints) are checked when given; rows are not renormalized.
    The one check of the posing code and the rig writers.
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 2 or w.shape[1] < 1 or (n is not None and len(w) != n) or (J is not None and w.shape[1] != J):
        want = f"({'N' if n is None else n}, {'J' if J is None else J})"
        raise InputError(f"`weights` should have shape {want} (one row per vertex, one column per joint), "
                         f"shape is {w.shape}")
    if not np.isfinite(w).all():
        raise InputError("`weights` has non-finite entries")
    if w.size and w.min() < -1e-6:
        raise InputError(f"`weights` must be >= 0, min is {w.min():.3g}")
    return np.maximum(w, 0.0)


def _check_weights(weights, n: int, J: int) -> np.ndarray:
    """:func:`check_weights`, and every row with a positive sum, renormalized."""
    w = check_weights(weights, n, J)
    s = w.sum(axis=1)
    if n and s.min() <= 0:
        raise InputError(f"every vertex needs a positive weight; {int((s <= 0).sum())} rows sum to 0")
    return w / s[:, None]


def pose_vertices(vertices, weights, transforms) -> np.ndarray:
    """Linear blend skinning: ``v_i' = sum_j w_ij A_j v_i``.

    Parameters
    ----------
    vertices : (N, 3) float
        Rest-pose positions.
    weights : (N, J) float
        Rows >= 0; they are divided by their sums.
    transforms : (J, 4, 4) float
        Rest-to-pose transforms, as :func:`bone_transforms` returns them.

    Returns
    -------
    (N, 3) float64
        Posed positions; identical (bit for bit) to `vertices` when every
        transform is the identity.
    """
    x = np.asarray(vertices, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise InputError(f"`vertices` should have shape (N, 3), shape is {x.shape}")
    A = np.asarray(transforms, dtype=np.float64)
    if A.ndim != 3 or A.shape[1:] != (4, 4):
        raise InputError(f"`transforms` should have shape (J, 4, 4), shape is {A.shape}")
    w = _check_weights(weights, len(x), len(A))
    # blend (A_j - [I|0]) rather than A_j, so the rest pose adds exact zeros
    D = A[:, :3, :] - np.eye(3, 4)
    M = (w @ D.reshape(len(A), 12)).reshape(-1, 3, 4)
    return x + (np.einsum("nab,nb->na", M[:, :, :3], x) + M[:, :, 3])


def fit_bone_transforms(rest, posed, labels, *, n_parts: int | None = None) -> np.ndarray:
    """Least-squares rigid transform of each part from `rest` to `posed` (Kabsch).

    Parameters
    ----------
    rest, posed : (N, 3) float
        Corresponding positions.
    labels : (N,) int
        Part of each point, in ``[0, n_parts)``.
    n_parts : int, default=None
        Number of transforms; ``labels.max() + 1`` when None.

    Returns
    -------
    (n_parts, 4, 4) float
        Row ``k`` minimizes ``sum_{labels_i = k} |R p_i + t - q_i|^2`` over
        rotations ``R`` (no reflections) and translations ``t``; the identity
        for a part without points. Rows are per part: to pose with weights
        whose columns are joints, take row ``joints[j]["part"]`` for joint ``j``.
    """
    P = np.asarray(rest, dtype=np.float64)
    Q = np.asarray(posed, dtype=np.float64)
    lab = np.asarray(labels)
    if P.ndim != 2 or P.shape[1] != 3 or Q.shape != P.shape:
        raise InputError(f"`rest` and `posed` should both have shape (N, 3), shapes are {P.shape} and {Q.shape}")
    if lab.shape != (len(P),) or (lab.size and (not np.issubdtype(lab.dtype, np.integer) or lab.min() < 0)):
        raise InputError(f"`labels` should be {len(P)} integers >= 0, got shape {lab.shape} and dtype {lab.dtype}")
    K = int(lab.max()) + 1 if n_parts is None else int(n_parts)
    if lab.size and lab.max() >= K:
        raise InputError(f"`labels` go up to {int(lab.max())}, more than n_parts={K} allows")
    cnt = np.bincount(lab, minlength=K).astype(np.float64)
    safe = np.maximum(cnt, 1.0)[:, None]
    cp = np.stack([np.bincount(lab, P[:, a], K) for a in range(3)], 1) / safe
    cq = np.stack([np.bincount(lab, Q[:, a], K) for a in range(3)], 1) / safe
    p, q = P - cp[lab], Q - cq[lab]
    # H_k = sum_i p_i q_i^T over the part, one bincount per entry
    H = np.stack([np.bincount(lab, p[:, a] * q[:, b], K) for a in range(3) for b in range(3)], 1).reshape(K, 3, 3)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, 1, 2) @ np.swapaxes(U, 1, 2)))
    d[d == 0] = 1.0
    S = np.broadcast_to(np.eye(3), (K, 3, 3)).copy()
    S[:, 2, 2] = d
    R = np.swapaxes(Vt, 1, 2) @ S @ np.swapaxes(U, 1, 2)
    R[cnt == 0] = np.eye(3)
    out = np.broadcast_to(np.eye(4), (K, 4, 4)).copy()
    out[:, :3, :3] = R
    out[:, :3, 3] = cq - np.einsum("kab,kb->ka", R, cp)
    return out


def _check_pair(rest, posed) -> tuple[np.ndarray, np.ndarray]:
    P = np.asarray(rest, dtype=np.float64)
    Q = np.asarray(posed, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or Q.shape != P.shape:
        raise InputError(f"`rest` and `posed` should both have shape (N, 3), shapes are {P.shape} and {Q.shape}")
    if not (np.isfinite(P).all() and np.isfinite(Q).all()):
        raise InputError("`rest` and `posed` must be finite")
    return P, Q


def _fit_affine(x, y, w, start, ridge: float) -> np.ndarray:
    """The affine transforms minimizing ``sum_v |sum_j w_vj M_j [x_v 1] - y_v|^2`` (normal equations;
    `x`, `y` already centred and scaled).

    LBS is linear in the 12 entries of every bone's ``3x4`` matrix ``M_j``, and the three output
    coordinates share one design matrix ``D[v, 4j + c] = w_vj xt_vc`` (``xt = [x 1]``), so one
    ``4J x 4J`` system with three right-hand sides. A few proximal steps
    ``M <- argmin |D M - y|^2 + lam |M - M_prev|^2`` from `start` (``lam = ridge * mean diagonal``):
    the directions the points determine converge to the least-squares fit (the ridge's bias shrinks
    by ``lam / (sigma + lam)`` a step), those they do not (weights on a plane, or on a few points)
    stay at `start`.
    """
    from scipy import sparse
    from scipy.linalg import cho_factor, cho_solve

    N, J = w.shape
    xt = np.hstack([x, np.ones((N, 1))])
    rows, cols = np.nonzero(w)
    vals = w[rows, cols][:, None] * xt[rows]  # (nnz, 4)
    D = sparse.csr_matrix((vals.ravel(), (np.repeat(rows, 4), (4 * cols[:, None] + np.arange(4)).ravel())),
                          shape=(N, 4 * J))
    G = (D.T @ D).toarray()
    lam = ridge * max(float(np.trace(G)) / (4 * J), 1e-300)
    S = start[:, :3, :].transpose(0, 2, 1).reshape(4 * J, 3)  # column a = output coordinate a
    factor = cho_factor(G + lam * np.eye(4 * J))
    rhs, M = D.T @ y, S
    for _ in range(4):
        M = cho_solve(factor, rhs + lam * M)
    out = np.broadcast_to(np.eye(4), (J, 4, 4)).copy()
    out[:, :3, :] = M.reshape(J, 4, 3).transpose(0, 2, 1)
    return out


def _nearest_rigid(A: np.ndarray) -> np.ndarray:
    """Each ``(4, 4)`` affine with its linear part replaced by the nearest rotation (polar decomposition)."""
    U, _, Vt = np.linalg.svd(A[:, :3, :3])
    d = np.sign(np.linalg.det(U @ Vt))
    d[d == 0] = 1.0
    U[:, :, 2] *= d[:, None]
    out = A.copy()
    out[:, :3, :3] = U @ Vt
    return out


def _fit_translations(x, y, w, A, ridge: float) -> np.ndarray:
    """`A` with the translations re-solved for its rotations fixed: ``min_t |W t - r|^2``, ``r = y - LBS(A, t=0)``
    (proximal steps from `A`'s translations, as in :func:`_fit_affine`)."""
    r = y - np.einsum("vj,vja->va", w, np.einsum("jab,vb->vja", A[:, :3, :3], x))
    G = w.T @ w
    lam = ridge * max(float(np.trace(G)) / len(G), 1e-300)
    t, rhs, M = A[:, :3, 3], w.T @ r, G + lam * np.eye(len(G))
    for _ in range(4):  # proximal steps, as in _fit_affine
        t = np.linalg.solve(M, rhs + lam * t)
    out = A.copy()
    out[:, :3, 3] = t
    return out


def _lbs(x, w, A) -> np.ndarray:
    M = (w @ A[:, :3, :].reshape(len(A), 12)).reshape(-1, 3, 4)
    return np.einsum("nab,nb->na", M[:, :, :3], x) + M[:, :, 3]


def _rigid_sweeps(x, y, w, A, sweeps: int) -> np.ndarray:
    """Block coordinate descent over the bones (the rigid-bone update of SSDR, Le & Deng 2012).

    With the other bones fixed, bone j's rotation and translation minimize
    ``sum_v w_vj^2 |R x_v + t - q_v / w_vj|^2``, ``q_v = y_v - sum_{k != j} w_vk T_k x_v``:
    a weighted Kabsch problem with a closed form, so every step lowers the LBS error.
    """
    A = A.copy()
    pred = _lbs(x, w, A)
    support = [np.flatnonzero(w[:, j] > 0) for j in range(w.shape[1])]
    for _ in range(sweeps):
        for j, s in enumerate(support):
            if len(s) < 3:
                continue
            wj, xs = w[s, j], x[s]
            own = wj[:, None] * (xs @ A[j, :3, :3].T + A[j, :3, 3])
            q = y[s] - pred[s] + own  # the part of the target bone j must explain, times w_vj
            a = wj @ wj
            cp = (wj**2) @ xs / a  # centroid of x under weights w^2
            cz = wj @ q / a  # centroid of q / w under weights w^2
            H = (wj[:, None] * xs).T @ q - a * np.outer(cp, cz)
            U, _, Vt = np.linalg.svd(H)
            S = np.eye(3)
            S[2, 2] = 1.0 if np.linalg.det(Vt.T @ U.T) >= 0 else -1.0
            R = Vt.T @ S @ U.T
            A[j, :3, :3], A[j, :3, 3] = R, cz - R @ cp
            pred[s] += wj[:, None] * (xs @ R.T + A[j, :3, 3]) - own
    return A


def fit_skinned_transforms(rest, posed, weights, start=None, *, rigid: bool = True, iterations: int = 30,
                           ridge: float = 1e-6) -> np.ndarray:
    """Bone transforms that make linear blend skinning of `rest` reproduce `posed`.

    Minimizes ``sum_v |sum_j w_vj T_j x_v - y_v|^2``, the error of the pose itself, rather than
    each part's own rigid fit (:func:`fit_bone_transforms`, the start): near a joint, where a
    vertex blends several bones, the two differ. Steps: the affine least-squares fit (linear in
    the 12 entries of every transform, with a small ridge towards `start` for the entries the points
    do not determine); for rigid bones, its
    linear parts projected to the nearest rotations (polar decomposition), the translations
    re-solved, and `iterations` sweeps of per-bone weighted Kabsch updates (SSDR's rigid-bone step),
    each of which lowers the error. The better of the start and the result is returned, so the
    error is never above the start's.

    Parameters
    ----------
    rest, posed : (N, 3) float
        Corresponding positions (the same connectivity).
    weights : (N, J) float
        Skin weights, column ``j`` for transform ``j``; rows are divided by their sums.
    start : (J, 4, 4) float, default=None
        Initial transforms; None: per-part Kabsch on the argmax of `weights`
        (``fit_bone_transforms(rest, posed, weights.argmax(1), n_parts=J)``).
    rigid : bool, default=True
        Rotations and translations only (what glTF node TRS and BVH can play); False returns the
        affine fit (shear and non-uniform scale allowed).
    iterations : int, default=30
        Sweeps of the per-bone updates of the rigid fit.
    ridge : float, default=1e-6
        Weight of the pull towards `start`, relative to the mean diagonal of the normal equations
        (> 0 keeps them solvable for a bone whose weighted points do not determine an affine map).

    Returns
    -------
    (J, 4, 4) float
        Rest-to-pose transforms, as :func:`pose_vertices` takes them.

    Raises
    ------
    InputError
        If the shapes do not fit together or a weight row has no positive entry.
    """
    P, Q = _check_pair(rest, posed)
    w = np.asarray(weights, dtype=np.float64)
    J = w.shape[1] if w.ndim == 2 else 0
    w = _check_weights(w, len(P), J)
    if not iterations >= 0 or not ridge > 0:
        raise InputError(f"`iterations` must be >= 0 and `ridge` > 0, got {iterations} and {ridge}")
    if start is None:
        start = fit_bone_transforms(P, Q, np.argmax(w, axis=1), n_parts=J)
    A0 = np.asarray(start, dtype=np.float64)
    if A0.shape != (J, 4, 4) or not np.isfinite(A0).all():
        raise InputError(f"`start` should be finite with shape ({J}, 4, 4), shape is {A0.shape}")
    x, y, to_n, from_n = _unit_frame(P, Q)
    B0 = to_n @ A0 @ from_n
    B = _fit_affine(x, y, w, B0, ridge)
    if rigid:
        B = _rigid_sweeps(x, y, w, _fit_translations(x, y, w, _nearest_rigid(B), ridge), iterations)
        B[:, 3] = (0.0, 0.0, 0.0, 1.0)
    err = [np.square(_lbs(x, w, T) - y).sum() for T in (B0, B)]
    best = B if err[1] <= err[0] else B0
    return from_n @ best @ to_n


def _unit_frame(P: np.ndarray, Q: np.ndarray):
    """`P` and `Q` ``(N, 3)`` centred on `P`'s centroid and divided by its bounding-box diagonal,
    so the ridge and the conditioning do not depend on units, and the ``(4, 4)`` maps to and
    from that frame: ``(x, y, to_n, from_n)``."""
    c = P.mean(axis=0)
    s = float(np.linalg.norm(np.ptp(P, axis=0))) or 1.0
    x, y = (P - c) / s, (Q - c) / s
    to_n = np.diag([1 / s, 1 / s, 1 / s, 1.0])
    to_n[:3, 3] = -c / s
    return x, y, to_n, np.linalg.inv(to_n)
