"""Separate pieces have separate roots (issue 20, item 4): a skeleton per piece, its bones pointing from
where a part meets its parent out to its tip, and rig files that hold the forest without a bone across
the empty space between pieces."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from test_rig import CI, _parse_bvh, _parse_rignet

from modalparts import decompose
from modalparts.export.bvh import bvh_text
from modalparts.export.json import summary
from modalparts.outputs import write_rig_files
from modalparts.render import draw_bones
from modalparts.rigging.skinning import bone_transforms, joint_tree, pose_vertices
from modalparts.shape import Shape

from shapes import capsule_chain

GAP = 6.0  # the second piece is this far along y: far from the first (which spans y in [-0.3, 0.9])


@pytest.fixture(scope="module")
def two_pieces():
    """Two bent 3-segment tubes apart in one shape, decomposed per piece with the automatic count and with
    `n_parts` given (shared by area; it was one analysis of two graph components); the piece of every vertex."""
    p1, f1, _ = capsule_chain(3, per_length=16, n_around=12)
    p2, f2, _ = capsule_chain(3, length=0.8, per_length=12, n_around=12)  # fewer points: the smaller piece
    shape = Shape(np.vstack([p1, p2 + [0.0, GAP, 0.0]]), np.vstack([f1, f2 + len(p1)]))
    piece = np.repeat([0, 1], [len(p1), len(p2)])
    decs = {"automatic": decompose(shape, n_modes=30), "6 parts": decompose(shape, n_parts=6, n_modes=30)}
    assert len(decs["automatic"].pieces) == len(decs["6 parts"].pieces) == 2 and decs["6 parts"].n_parts == 6
    return shape, piece, decs


@pytest.fixture(params=["automatic", "6 parts"])
def rigged(request, two_pieces):
    shape, piece, decs = two_pieces
    dec = decs[request.param]
    part_piece = np.array([np.bincount(piece[dec.labels == j], minlength=2).argmax() for j in range(dec.n_parts)])
    assert all((piece[dec.labels == j] == part_piece[j]).all() for j in range(dec.n_parts))
    return shape, dec, part_piece


def test_one_root_per_piece_and_no_bone_between(rigged):
    _, dec, part_piece = rigged
    sk = dec.skeleton
    roots = np.flatnonzero(sk.parents < 0)
    assert sorted(part_piece[sk.part_of[roots]]) == [0, 1] and sk.root == sk.roots[0] and set(sk.roots) == set(roots)
    assert part_piece[sk.part_of[sk.root]] == 0  # the main root: the larger piece's
    kids = np.flatnonzero(sk.parents >= 0)
    assert (part_piece[sk.part_of[kids]] == part_piece[sk.part_of[sk.parents[kids]]]).all()
    ends = part_piece[sk.part_of[sk.edges]]
    assert (ends[:, 0] == ends[:, 1]).all() and np.isfinite(sk.edge_weights).all()
    assert len(sk.edges) == len(sk.parents) - 2  # a spanning tree per piece
    tree = joint_tree(sk.as_dict())
    assert tree.roots == sk.roots and tree.root == sk.root
    pos = {int(j): k for k, j in enumerate(tree.order)}
    assert sorted(pos) == list(range(len(sk.parents))) and all(pos[int(sk.parents[j])] < pos[int(j)] for j in kids)
    js = json.loads(json.dumps(sk.as_dict()))
    assert js["roots"] == list(sk.roots) and [j["parent"] for j in js["joints"]].count(None) == 2
    assert summary(dec)["skeleton"]["roots"] == list(sk.roots)


def test_bones_run_from_the_joint_out_to_the_tip(rigged):
    shape, dec, _ = rigged
    sk, x, lab = dec.skeleton, shape.points, dec.labels
    for j in np.flatnonzero(sk.parents >= 0):
        p = sk.parents[j]
        # the head is where part j meets its parent: close to both (inside the tube of radius 0.25)
        for part in (sk.part_of[j], sk.part_of[p]):
            assert np.linalg.norm(x[lab == part] - sk.heads[j], axis=1).min() < 0.3, (j, part)
        bone = sk.tails[j] - sk.heads[j]
        assert bone @ (sk.heads[j] - sk.nodes[p]) > 0, j  # away from the parent
        if not (sk.parents == j).any():  # a leaf: towards its tip, the far end of its part
            mine = x[lab == sk.part_of[j]]
            far = mine[np.argmax(np.linalg.norm(mine - sk.heads[j], axis=1))]
            reach = np.linalg.norm(far - sk.heads[j])
            length = np.linalg.norm(bone)
            assert length > 0.6 * reach and bone @ (far - sk.heads[j]) > 0.9 * length * reach


def test_posing_one_piece_leaves_the_other(rigged):
    shape, dec, part_piece = rigged
    sk = dec.skeleton
    j = int(sk.roots[1])
    w = dec.skin_weights.astype(np.float64)
    posed = pose_vertices(shape.points, w, bone_transforms(sk.as_dict(), [(j, np.array([0.0, 0.0, 1.0]), 40.0)]))
    moved = np.linalg.norm(posed - shape.points, axis=1)
    mine = part_piece[dec.labels] == part_piece[sk.part_of[j]]
    assert moved[~mine].max() < 1e-9 and moved[mine].max() > 0.1


def test_draw_bones_draws_no_line_between_pieces(rigged):
    _, dec, _ = rigged

    class Axes:
        def __init__(self):
            self.lines = []

        def plot(self, u, v, style, **kw):
            if style == "-":
                self.lines.append(np.asarray(v))

    ax = Axes()
    draw_bones(ax, joint_tree(dec.skeleton.as_dict()), None, np.eye(3))
    assert len(ax.lines) >= len(dec.skeleton.parents) - 2
    assert all(((v < GAP / 2) == (v[0] < GAP / 2)).all() for v in ax.lines)  # y of both ends on one side


def _node_tool(package):
    node = shutil.which("node")
    mods = Path(os.environ.get("MODALPARTS_NODE_DIR", CI / "node")) / "node_modules"
    if node is None or not (mods / package / "package.json").exists():
        pytest.skip(f"node or the npm package {package} is not installed (.ci/run installs it)")
    return node


@pytest.fixture
def files(rigged, tmp_path):
    shape, dec, part_piece = rigged
    write_rig_files(tmp_path, shape.points, shape.faces, dec.skeleton, dec.skin_weights)
    return tmp_path, dec, part_piece


def test_glb_hangs_the_pieces_from_an_armature_node(files):
    import pygltflib

    out, dec, _ = files
    sk = dec.skeleton
    J = len(sk.parents)  # a joint per part, and one per limb root a part holds
    g = pygltflib.GLTF2().load(str(out / "rig.glb"))
    skin = g.skins[0]
    arm = skin.skeleton
    assert skin.joints == list(range(1, J + 1)) and arm == J + 1 and arm not in skin.joints
    assert g.nodes[arm].name == "armature" and g.nodes[arm].mesh is None
    assert g.nodes[arm].translation is None and g.nodes[arm].rotation is None and g.nodes[arm].scale is None
    assert sorted(g.nodes[arm].children) == sorted(r + 1 for r in sk.roots)
    assert g.scenes[g.scene].nodes == [0, arm]
    parent = {c: k for k, n in enumerate(g.nodes) for c in n.children}
    world = np.zeros((len(g.nodes), 3))
    for node in skin.joints:  # every joint's ancestors reach the armature; positions add up to the heads
        k, path = node, []
        while k != arm:
            path.append(k)
            assert k in skin.joints and k in parent, node
            k = parent[k]
        world[node] = sum(np.asarray(g.nodes[k].translation) for k in path)
        assert sk.parents[path[-1] - 1] < 0  # the armature's child is a piece's root
    np.testing.assert_allclose(world[1 : J + 1], sk.heads, atol=1e-9)
    acc = g.accessors[skin.inverseBindMatrices]
    view = g.bufferViews[acc.bufferView]
    blob = g.binary_blob()
    raw = blob[view.byteOffset + (acc.byteOffset or 0) : view.byteOffset + view.byteLength]
    ibm = np.frombuffer(raw, np.float32).reshape(J, 4, 4).transpose(0, 2, 1)
    T = np.broadcast_to(np.eye(4), (J, 4, 4)).copy()
    T[:, :3, 3] = world[1 : J + 1]
    np.testing.assert_allclose(ibm @ T, np.broadcast_to(np.eye(4), (J, 4, 4)), atol=1e-5)


def test_glb_passes_khronos_validator_and_three_js(files):
    out, dec, _ = files
    node = _node_tool("gltf-validator")
    r = subprocess.run([node, str(CI / "validate_gltf.mjs"), str(out / "rig.glb")], capture_output=True, text=True,
                       timeout=120)
    report = json.loads(r.stdout)
    assert (report["errors"], report["warnings"]) == (0, 0), report["messages"][:5]
    node = _node_tool("three")
    r = subprocess.run([node, str(CI / "three_load.mjs"), str(out / "rig.glb")], capture_output=True, text=True,
                       timeout=120)
    info = json.loads(r.stdout)
    J = len(dec.skeleton.parents)
    assert (info["skinnedMeshes"], info["bones"], info["skinBones"]) == (1, J, J)
    r = subprocess.run([node, str(CI / "three_load.mjs"), str(out / "skeleton.bvh")], capture_output=True,
                       text=True, timeout=120)
    info = json.loads(r.stdout)
    tree = joint_tree(dec.skeleton.as_dict())
    assert info["names"][0] == "origin" and set(tree.names) <= set(info["names"])
    rest = dict(zip(info["names"], info["rest"], strict=True))
    np.testing.assert_allclose([rest[n] for n in tree.names], tree.heads, atol=1e-6)


def test_bvh_carries_every_piece_under_one_origin_root(files):
    out, dec, _ = files
    sk = dec.skeleton
    J = len(sk.parents)
    tree = joint_tree(sk.as_dict())
    for text in ((out / "skeleton.bvh").read_text(), bvh_text(sk.as_dict(), root="origin")):
        assert text.count("ROOT") == 1
        names, parents, world, ends, channels, frame = _parse_bvh(text)
        assert names[0] == "origin" and parents[0] is None and len(names) == J + 1
        np.testing.assert_array_equal(world[0], 0)
        assert len(frame) == sum(len(c) for c in channels) == 6 + 3 * J  # MOTION matches the channels
        idx = [tree.names.index(n) for n in names[1:]]
        np.testing.assert_allclose(world[1:], tree.heads[idx], atol=1e-6)
        for k, j in enumerate(idx, start=1):
            want = 0 if sk.parents[j] < 0 else 1 + idx.index(sk.parents[j])
            assert parents[k] == want
        leaves = [j for j in range(J) if not (sk.parents == j).any()]
        assert set(ends) == {tree.names[j] for j in leaves}


def test_rignet_reaches_every_joint_from_its_root(files):
    out, dec, _ = files
    sk = dec.skeleton
    J = len(sk.parents)
    tree = joint_tree(sk.as_dict())
    pos, root, hier, skin = _parse_rignet(out / "rig.txt")
    assert root == "origin" and list(pos)[:J] == tree.names and len(pos) == J + 1
    np.testing.assert_array_equal(pos["origin"], 0)
    parent_of = {c: p for p, c in hier}
    assert len(parent_of) == len(hier) == J and root not in parent_of
    assert {c for p, c in hier if p == root} == {tree.names[r] for r in sk.roots}
    for j in np.flatnonzero(sk.parents >= 0):
        assert parent_of[tree.names[j]] == tree.names[sk.parents[j]]
    seen = {root}  # breadth first: every joint reached from the root, a parent before its children
    for p, c in hier:
        assert p in seen
        seen.add(c)
    assert seen == set(pos)
    assert all("origin" not in w for w in skin.values()) and len(skin) == len(dec.shape.points)
