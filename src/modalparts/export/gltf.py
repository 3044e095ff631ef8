"""rig.glb: the mesh, its skeleton and skin weights as one binary glTF 2.0 file.

What the file holds (glTF 2.0 specification, "Skins" and "Skinned Mesh
Attributes"):

- node 0: the mesh, at the scene root without a transform (a skinned mesh's
  own transform is ignored by viewers, and the validator warns about one);
- nodes 1..J: joint ``j`` as node ``j + 1``, in the skeleton's hierarchy, each
  with its translation relative to its parent (no rotation or scale), so the
  bind pose is the rest pose;
- with several roots (a shape of several pieces), node J + 1: ``armature``, a
  plain node at the origin (not a joint, no weights) whose children are the
  roots, each with its own position: the joints of a skin must have a common
  root node, and this one is it without a bone across the empty space
  between pieces;
- one skin: ``joints`` in the skeleton's joint order (so JOINTS_0 values are
  joint indices), ``skeleton`` the root joint (the armature node with several
  roots), ``inverseBindMatrices`` the inverse of each joint's world bind
  matrix, ``T(-head_j)``, column-major;
- one primitive: POSITION (with min/max), NORMAL (area-weighted vertex
  normals), JOINTS_0 (UNSIGNED_BYTE, UNSIGNED_SHORT past 256 joints) and
  WEIGHTS_0 (FLOAT): each vertex's four largest weights, renormalized so
  their float32 values add up to 1 (the validator checks the sum), with
  joint index 0 in unused slots (it warns about a non-zero index of weight 0);
- with a `pose` (per-joint rigid rest-to-pose transforms): one animation,
  ``pose``, of one keyframe at time 0 that sets every joint node's
  translation and rotation to the pose; the nodes themselves stay at rest.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..rigging.skinning import check_weights, joint_tree
from ..shape import vertex_normals

__all__ = ["skin_attributes", "vertex_normals", "write_rig_glb"]


def skin_attributes(weights: np.ndarray, root: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """JOINTS_0 and WEIGHTS_0: each row's four largest weights, renormalized.

    Parameters
    ----------
    weights : (N, J) float
        Rows >= 0 (entries above -1e-6 are clipped to 0).
    root : int, default=0
        The joint that takes a row without any positive weight.

    Returns
    -------
    joints : (N, 4) int64
        Joint indices, largest weight first; 0 where the weight is 0.
    weights4 : (N, 4) float32
        Rows >= 0 whose float32 values add up to 1 within 2**-24 (the largest
        entry absorbs the rounding).

    Examples
    --------
    >>> j, w = skin_attributes(np.array([[0.1, 0.2, 0.3, 0.15, 0.25]]))
    >>> j.tolist(), float(w.astype(np.float64).sum())
    ([[2, 4, 1, 3]], 1.0)
    """
    w = check_weights(weights)
    n, J = w.shape
    if J < 4:
        w = np.hstack([w, np.zeros((n, 4 - J))])
    top = np.argpartition(-w, 3, axis=1)[:, :4]
    tw = np.take_along_axis(w, top, axis=1)
    srt = np.argsort(-tw, axis=1, kind="stable")
    top, tw = np.take_along_axis(top, srt, axis=1), np.take_along_axis(tw, srt, axis=1)
    s = tw.sum(axis=1)
    empty = ~(s > 0)
    tw[empty] = (1.0, 0.0, 0.0, 0.0)
    top[empty] = (root, 0, 0, 0)
    s[empty] = 1.0
    w32 = (tw / s[:, None]).astype(np.float32)
    # the largest weight takes 1 - (sum of the others), so the float32 sum is 1 up to one rounding
    rest = w32[:, 1:].astype(np.float64).sum(axis=1)
    w32[:, 0] = (1.0 - rest).astype(np.float32)
    top[w32 == 0] = 0
    return top.astype(np.int64), w32


def _pad4(b: bytes) -> bytes:
    return b + b"\0" * (-len(b) % 4)


def _pose_trs(tree, pose) -> tuple[np.ndarray, np.ndarray]:
    """Each joint node's local translation and rotation (``x, y, z, w``) that plays `pose`.

    A skinning matrix is ``A_j = N_j T(-h_j)`` (``N_j`` the node's world matrix, ``T(-h_j)`` its inverse
    bind matrix), so ``N_j = A_j T(h_j)`` and the local matrix is ``N_parent^-1 N_j`` (a root's parent, the
    armature node when there is one, is the identity).
    """
    from scipy.spatial.transform import Rotation

    J = len(tree.parents)
    A = np.asarray(pose, dtype=np.float64)
    if A.shape != (J, 4, 4) or not np.isfinite(A).all():
        raise InputError(f"`pose` should be finite with shape ({J}, 4, 4), shape is {A.shape}")
    R = A[:, :3, :3]
    off = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
    if (off > 1e-6).any() or (np.linalg.det(R) <= 0).any() or np.abs(A[:, 3] - (0, 0, 0, 1)).max() > 1e-9:
        bad = int(np.argmax(off))
        raise InputError(f"glTF joints play rotations and translations only: `pose` of joint {bad} is not rigid "
                         f"(|R^T R - I| = {off[bad]:.3g}); fit with rigid=True")
    world = A.copy()
    world[:, :3, 3] += np.einsum("jab,jb->ja", R, tree.heads)  # A_j T(h_j)
    local = world.copy()
    has_parent = tree.parents >= 0
    inv = np.linalg.inv(world[tree.parents[has_parent]])
    local[has_parent] = inv @ world[has_parent]
    q = Rotation.from_matrix(local[:, :3, :3]).as_quat()  # x, y, z, w: glTF's order
    q *= np.where(q[:, 3:] < 0, -1.0, 1.0)
    return local[:, :3, 3], q / np.linalg.norm(q, axis=1, keepdims=True)


def write_rig_glb(path, vertices, faces, skeleton, weights, pose=None) -> None:
    """Write a skinned mesh (or point cloud) with its skeleton as binary glTF 2.0.

    Parameters
    ----------
    path : str or path-like
        The ``.glb`` file.
    vertices : (N, 3) float
        Rest-pose positions (written as float32).
    faces : (F, 3) int or None
        Triangles. None writes a point cloud: a POINTS primitive (without
        normals) with the same skin. The glTF 2.0 specification does not
        restrict skins to triangles and the Khronos validator reports such a
        file without issues; three.js loads it as unskinned ``Points``.
    skeleton : dict
        ``{"joints": [{"name", "position", "parent", "part", "tail"}, ...], "root"}``,
        see :mod:`modalparts.rigging.skinning`.
    weights : (N, J) float
        Column ``j`` for joint ``j``; each row's four largest are kept.
    pose : (J, 4, 4) float, default=None
        Rigid rest-to-pose transforms of the joints (as
        :func:`~modalparts.rigging.skinning.fit_skinned_transforms` returns them),
        written as an animation of one keyframe; None writes no animation.

    Raises
    ------
    InputError
        On shapes that do not fit together, face indices out of range, a
        skeleton that :func:`~modalparts.rigging.skinning.joint_tree` rejects, or a
        `pose` that is not rigid.
    """
    import pygltflib as g

    v, f, tree, w = _checked(vertices, faces, skeleton, weights)
    J = len(tree.parents)
    jidx, w4 = skin_attributes(w, tree.root)
    buf = _Buffers()
    prim = _primitive(buf, v, f, jidx, w4, J)
    ibm_acc = _inverse_bind_matrices(buf, tree)
    nodes, top = _nodes(tree)
    animations = [] if pose is None else [_pose_animation(buf, tree, pose)]
    gltf = g.GLTF2(
        asset=g.Asset(version="2.0", generator="modalparts"),
        scene=0,
        scenes=[g.Scene(nodes=[0, top])],
        nodes=nodes,
        meshes=[g.Mesh(name="shape", primitives=[prim])],
        skins=[g.Skin(name="parts", joints=list(range(1, J + 1)), skeleton=top, inverseBindMatrices=ibm_acc)],
        accessors=buf.accessors,
        bufferViews=buf.views,
        buffers=[g.Buffer(byteLength=len(buf.blob))],
        animations=animations,
    )
    gltf.set_binary_blob(bytes(buf.blob))
    data = gltf.save_to_bytes()
    with open(path, "wb") as fh:
        for chunk in data:
            fh.write(chunk)


def _checked(vertices, faces, skeleton, weights):
    """:func:`write_rig_glb`'s inputs checked: ``(vertices (N, 3) float64, faces (F, 3) int or None,
    JointTree, weights (N, J) float64)``."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 or not np.isfinite(v).all():
        raise InputError(f"`vertices` should be finite with shape (N, 3), N >= 1, shape is {v.shape}")
    tree = joint_tree(skeleton)
    J = len(tree.parents)
    w = check_weights(weights, len(v), J)
    if J > 65536:
        raise InputError(f"glTF JOINTS_0 holds at most 65536 joints, the skeleton has {J}")
    f = None
    if faces is not None:
        f = np.asarray(faces)
        if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
            raise InputError(f"`faces` should be integers with shape (F, 3), got {f.dtype} {f.shape}")
        if f.size and (f.min() < 0 or f.max() >= len(v)):
            raise InputError(f"`faces` index vertices in [{f.min()}, {f.max()}] but there are {len(v)}")
    return v, f, tree, w


class _Buffers:
    """The binary chunk, its buffer views and their accessors, filled one array at a time."""

    def __init__(self):
        self.blob, self.views, self.accessors = bytearray(), [], []

    def add(self, data: np.ndarray, component: int, kind: str, target: int | None, minmax: bool = False) -> int:
        """Append `data` as a buffer view with one accessor; returns the accessor's index."""
        import pygltflib as g

        raw = np.ascontiguousarray(data).tobytes()
        self.views.append(g.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=len(raw), target=target))
        self.blob.extend(_pad4(raw))
        acc = g.Accessor(bufferView=len(self.views) - 1, componentType=component, count=len(data), type=kind)
        if minmax:  # exact: float32 values are doubles too, integers stay integers
            cast = int if np.issubdtype(data.dtype, np.integer) else float
            acc.min = [cast(x) for x in np.atleast_1d(data.min(axis=0))]
            acc.max = [cast(x) for x in np.atleast_1d(data.max(axis=0))]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def _primitive(buf: _Buffers, v: np.ndarray, f, jidx: np.ndarray, w4: np.ndarray, J: int):
    """The mesh's one primitive: POSITION, NORMAL (with faces), JOINTS_0, WEIGHTS_0 and the
    triangles' indices, or POINTS without faces."""
    import pygltflib as g

    attrs = g.Attributes(POSITION=buf.add(v.astype(np.float32), g.FLOAT, g.VEC3, g.ARRAY_BUFFER, minmax=True))
    if f is not None:
        attrs.NORMAL = buf.add(vertex_normals(v, f).astype(np.float32), g.FLOAT, g.VEC3, g.ARRAY_BUFFER)
    jtype = (np.uint8, g.UNSIGNED_BYTE) if J <= 256 else (np.uint16, g.UNSIGNED_SHORT)
    attrs.JOINTS_0 = buf.add(jidx.astype(jtype[0]), jtype[1], g.VEC4, g.ARRAY_BUFFER)
    attrs.WEIGHTS_0 = buf.add(w4, g.FLOAT, g.VEC4, g.ARRAY_BUFFER)
    if f is None:
        return g.Primitive(attributes=attrs, mode=g.POINTS)
    indices = buf.add(f.reshape(-1).astype(np.uint32), g.UNSIGNED_INT, g.SCALAR, g.ELEMENT_ARRAY_BUFFER, minmax=True)
    return g.Primitive(attributes=attrs, mode=g.TRIANGLES, indices=indices)


def _inverse_bind_matrices(buf: _Buffers, tree) -> int:
    """The skin's inverse bind matrices, ``T(-h_j)`` (the bind pose has no rotation), column-major;
    returns their accessor."""
    import pygltflib as g

    J = len(tree.parents)
    ibm = np.broadcast_to(np.eye(4), (J, 4, 4)).copy()
    ibm[:, :3, 3] = -tree.heads
    return buf.add(np.swapaxes(ibm, 1, 2).reshape(J, 16).astype(np.float32), g.FLOAT, g.MAT4, None)


def _nodes(tree) -> tuple[list, int]:
    """Node 0 the mesh, node ``j + 1`` joint ``j`` (translation from its parent), with several roots
    an ``armature`` node over them; returns ``(nodes, top)``, `top` the skin's common root."""
    import pygltflib as g

    J = len(tree.parents)
    children = [[] for _ in range(J)]
    for j in tree.order[len(tree.roots):]:  # the roots come first
        children[tree.parents[j]].append(int(j) + 1)
    nodes = [g.Node(name="mesh", mesh=0, skin=0)]
    for j in range(J):
        p = tree.parents[j]
        t = tree.heads[j] - (tree.heads[p] if p >= 0 else 0.0)
        nodes.append(g.Node(name=tree.names[j], translation=t.tolist(), children=children[j],
                            extras={"part": int(tree.parts[j])}))
    top = tree.root + 1
    if len(tree.roots) > 1:  # one root per piece: a plain node carries them all
        top = len(nodes)
        name = "armature" if "armature" not in tree.names else "armature_"
        nodes.append(g.Node(name=name, children=[int(r) + 1 for r in tree.roots]))
    return nodes, top


def _pose_animation(buf: _Buffers, tree, pose):
    """The animation ``pose``: one keyframe at time 0 setting every joint node's translation and
    rotation to play `pose` ``(J, 4, 4)``."""
    import pygltflib as g

    t, q = _pose_trs(tree, pose)
    time_acc = buf.add(np.zeros(1, np.float32), g.FLOAT, g.SCALAR, None, minmax=True)
    samplers, channels = [], []
    for j in range(len(tree.parents)):
        for value, kind, path_ in ((t[j], g.VEC3, "translation"), (q[j], g.VEC4, "rotation")):
            output = buf.add(value[None].astype(np.float32), g.FLOAT, kind, None)
            samplers.append(g.AnimationSampler(input=time_acc, output=output, interpolation="LINEAR"))
            channels.append(g.AnimationChannel(sampler=len(samplers) - 1,
                                               target=g.AnimationChannelTarget(node=j + 1, path=path_)))
    return g.Animation(name="pose", samplers=samplers, channels=channels)
