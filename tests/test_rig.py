import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from modalparts.errors import InputError
from modalparts.export.bvh import bvh_text, write_bvh
from modalparts.export.gltf import skin_attributes, vertex_normals, write_rig_glb
from modalparts.export.rignet import write_rignet
from modalparts.render import render_pose
from modalparts.rigging.skinning import (
    bone_transforms,
    fit_bone_transforms,
    joint_tree,
    parse_rotation,
    pose_vertices,
    rotation_matrix,
)

from shapes import capsule_chain, rigid_motion

CI = Path(__file__).resolve().parents[1] / ".ci"
NODE_MODULES = CI / "node" / "node_modules"


@pytest.fixture(scope="module")
def chain():
    """A 3-segment capsule chain with its skeleton: the root at part 0's centre,
    joints 1 and 2 on the centreline where parts 1 and 2 begin, tails at the far ends."""
    n_around = 16
    p, f, lab = capsule_chain(3, n_around=n_around)
    nr = (len(p) - 2) // n_around
    ring_c = p[: nr * n_around].reshape(nr, n_around, 3).mean(axis=1)
    ring_lab = lab[: nr * n_around : n_around]
    heads = [p[lab == 0].mean(axis=0)] + [ring_c[np.flatnonzero(ring_lab == k)[0]] for k in (1, 2)]
    tails = [heads[1], heads[2], p[-1]]
    joints = [{"name": f"part {k}", "position": heads[k].tolist(), "parent": None if k == 0 else k - 1, "part": k,
               "tail": tails[k].tolist()} for k in range(3)]
    # smooth weights: a linear blend over 4 rings either side of each boundary
    ring = np.concatenate([np.repeat(np.arange(nr), n_around), [0, nr - 1]])
    first = np.array([np.flatnonzero(ring_lab == k)[0] for k in (1, 2)])
    W = np.zeros((len(p), 3))
    t = np.clip((ring[:, None] - first[None, :] + 4) / 8.0, 0.0, 1.0)  # 0 before a boundary, 1 after
    W[:, 0] = 1 - t[:, 0]
    W[:, 1] = t[:, 0] - t[:, 1]
    W[:, 2] = t[:, 1]
    return {"points": p, "faces": f, "labels": lab, "skeleton": {"joints": joints, "root": 0},
            "hard": np.eye(3)[lab], "smooth": W}


def _permuted(skeleton, perm):
    """The same skeleton with joint k moved to index perm[k]."""
    new = [None] * len(perm)
    for old, nw in enumerate(perm):
        jt = dict(skeleton["joints"][old])
        jt["parent"] = None if jt["parent"] is None else int(perm[jt["parent"]])
        new[nw] = jt
    return {"joints": new, "root": int(perm[skeleton["root"]])}


def _star(rng, J=7):
    """A random tree of J joints listed children first (the root last)."""
    parents = [None] + [int(rng.integers(0, k)) for k in range(1, J)]
    joints = [{"name": f"j {k}", "position": rng.normal(size=3).tolist(), "parent": parents[k], "part": k,
               "tail": rng.normal(size=3).tolist()} for k in range(J)]
    return _permuted({"joints": joints, "root": 0}, np.arange(J)[::-1])


# ---------------------------------------------------------------- skinning


def test_rest_pose_reproduces_input_exactly(chain):
    A = bone_transforms(chain["skeleton"])
    assert A.shape == (3, 4, 4) and np.array_equal(A, np.broadcast_to(np.eye(4), A.shape))
    for w in (chain["hard"], chain["smooth"], chain["smooth"].astype(np.float32)):
        assert np.array_equal(pose_vertices(chain["points"], w, A), chain["points"])


def test_rotating_joint_1_moves_parts_below_it_rigidly(chain):
    p, lab, h1 = chain["points"], chain["labels"], np.array(chain["skeleton"]["joints"][1]["position"])
    axis = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    A = bone_transforms(chain["skeleton"], [(1, axis, 40.0)])
    R = rotation_matrix(axis, 40.0)
    expected = (p - h1) @ R.T + h1  # rotation about joint 1's head
    for w in (chain["hard"], chain["smooth"]):
        q = pose_vertices(p, w, A)
        below = w[:, 0] == 0  # weighted fully to parts 1 and 2
        still = w[:, 0] == 1
        assert below.sum() > 100 and still.sum() > 100
        assert np.array_equal(q[still], p[still])
        np.testing.assert_allclose(q[below], expected[below], atol=1e-12)
        idx = np.flatnonzero(below)[::7]
        d0 = np.linalg.norm(p[idx, None] - p[None, idx], axis=-1)
        d1 = np.linalg.norm(q[idx, None] - q[None, idx], axis=-1)
        np.testing.assert_allclose(d1, d0, atol=1e-12)
    assert np.abs(q[lab == 2] - p[lab == 2]).max() > 0.5  # it did move
    np.testing.assert_allclose(A[1] @ np.append(h1, 1.0), np.append(h1, 1.0), atol=1e-12)


def test_forward_kinematics_children_inherit(chain):
    sk = chain["skeleton"]
    h2 = np.append(sk["joints"][2]["position"], 1.0)
    A = bone_transforms(sk, ["1:z:30", "2:x:-50"])
    # joint 2's head follows part 1; part 2 turns about it on top of that
    np.testing.assert_allclose(A[2] @ h2, A[1] @ h2, atol=1e-12)
    L2 = bone_transforms(sk, ["2:x:-50"])[2]
    np.testing.assert_allclose(A[2], A[1] @ L2, atol=1e-12)
    np.testing.assert_array_equal(A[0], np.eye(4))
    # two rotations of one part compose in the order given
    B = bone_transforms(sk, ["1:z:30", "1:z:15"])
    np.testing.assert_allclose(B[1], bone_transforms(sk, ["1:z:45"])[1], atol=1e-12)


def test_any_joint_order():
    rng = np.random.default_rng(3)
    sk = _star(rng)
    assert sk["root"] == 6 and sk["joints"][0]["parent"] is not None
    perm = rng.permutation(7)
    sk2 = _permuted(sk, perm)
    rots = [(k, rng.normal(size=3), rng.uniform(-90, 90)) for k in range(7)]
    A, B = bone_transforms(sk, rots), bone_transforms(sk2, rots)  # parts move with their joints
    np.testing.assert_allclose(B[perm], A, atol=1e-12)
    tree = joint_tree(sk2)
    pos = {int(j): k for k, j in enumerate(tree.order)}
    assert all(pos[int(tree.parents[j])] < pos[j] for j in range(7) if tree.parents[j] >= 0)


def test_parse_rotation():
    part, axis, deg = parse_rotation(" 3:Y:-12.5 ")
    assert part == 3 and deg == -12.5 and np.array_equal(axis, [0, 1, 0])
    _, axis, _ = parse_rotation("0:1,1,0:90")
    np.testing.assert_allclose(axis, [2**-0.5, 2**-0.5, 0])
    for bad, msg in [("1:z", "PART:AXIS:DEGREES"), ("a:z:3", "part must be an integer"), ("-1:z:3", "part"),
                     ("1:w:3", "axis"), ("1:0,0,0:3", "axis"), ("1:1,2:3", "axis"), ("1:z:abc", "angle"),
                     ("1:z:inf", "angle"), ("1:x:2:3", "PART:AXIS:DEGREES")]:
        with pytest.raises(InputError, match=msg):
            parse_rotation(bad)


def test_skeleton_errors(chain):
    sk = chain["skeleton"]
    with pytest.raises(InputError, match="no joint belongs"):
        bone_transforms(sk, ["7:z:10"])
    j = [dict(x) for x in sk["joints"]]
    with pytest.raises(InputError, match="at least one joint with parent null"):
        joint_tree({"joints": [dict(j[0], parent=1), dict(j[1], parent=0)]})
    with pytest.raises(InputError, match="'root' is 1"):  # two roots (two pieces), but 1 is not one
        joint_tree({"joints": [dict(j[0]), dict(j[1], parent=2), dict(j[2], parent=None)], "root": 1})
    with pytest.raises(InputError, match="cycle"):
        joint_tree({"joints": [j[0], dict(j[1], parent=2), dict(j[2], parent=1)]})
    with pytest.raises(InputError, match="parent must be null"):
        joint_tree({"joints": [j[0], dict(j[1], parent=5)]})
    with pytest.raises(InputError, match="'root' is 1"):
        joint_tree({"joints": j, "root": 1})
    with pytest.raises(InputError, match="no joints"):
        joint_tree({"joints": []})
    with pytest.raises(InputError, match="'position'"):
        joint_tree({"joints": [{"parent": None}]})


def test_names_sanitized_and_unique():
    sk = {"joints": [{"name": "left arm", "position": [0, 0, 0], "parent": None, "part": 0},
                     {"name": "left-arm", "position": [1, 0, 0], "parent": 0, "part": 1},
                     {"name": "", "position": [2, 0, 0], "parent": 1, "part": 2}]}
    assert joint_tree(sk).names == ["left_arm_0", "left_arm_1", "joint2"]


def test_pose_vertices_errors(chain):
    p, A = chain["points"], bone_transforms(chain["skeleton"])
    with pytest.raises(InputError, match="should have shape"):
        pose_vertices(p, chain["hard"][:, :2], A)
    with pytest.raises(InputError, match=r"\(J, 4, 4\)"):
        pose_vertices(p, chain["hard"], A[:, :3])
    with pytest.raises(InputError, match=">= 0"):
        pose_vertices(p, chain["hard"] - 0.5, A)
    with pytest.raises(InputError, match="sum to 0"):
        pose_vertices(p, np.zeros_like(chain["hard"]), A)


def test_fit_bone_transforms_recovers_part_motions(chain):
    p, lab = chain["points"], chain["labels"]
    q = p.copy()
    truth = []
    for k in range(3):
        m = lab == k
        q[m] = rigid_motion(p[m], angle=0.3 * (k + 1), axis=(k, 1.0, 2.0 - k), shift=(k, -k, 0.5))
        truth.append(fit_bone_transforms(p[m], q[m], np.zeros(m.sum(), int))[0])
    F = fit_bone_transforms(p, q, lab, n_parts=4)
    assert F.shape == (4, 4, 4)
    np.testing.assert_array_equal(F[3], np.eye(4))  # no points
    for k in range(3):
        m = lab == k
        np.testing.assert_allclose(p[m] @ F[k, :3, :3].T + F[k, :3, 3], q[m], atol=1e-10)
        np.testing.assert_allclose(F[k], truth[k], atol=1e-10)
        assert np.linalg.det(F[k, :3, :3]) == pytest.approx(1.0)
    # a mirrored part still gets a rotation, not a reflection
    R = fit_bone_transforms(p, p * [1, 1, -1], lab)[:, :3, :3]
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    # posing with the fitted transforms (hard weights) reproduces the parts' motion
    np.testing.assert_allclose(pose_vertices(p, chain["hard"], F[:3]), q, atol=1e-10)
    with pytest.raises(InputError, match="labels"):
        fit_bone_transforms(p, q, lab[:-1])


def test_render_pose(chain, tmp_path):
    A = bone_transforms(chain["skeleton"], ["1:z:40", "2:z:-30"])
    q = pose_vertices(chain["points"], chain["smooth"], A)
    out = tmp_path / "pose.png"
    render_pose(out, q, chain["faces"], chain["labels"], chain["points"], skeleton=chain["skeleton"], transforms=A,
                title="chain")
    assert out.stat().st_size > 10000
    render_pose(tmp_path / "pts.png", q, None, chain["labels"])
    assert (tmp_path / "pts.png").stat().st_size > 5000
    with pytest.raises(InputError, match="labels"):
        render_pose(tmp_path / "x.png", q, None, chain["labels"][:-1])
    with pytest.raises(InputError, match="rest_vertices"):
        render_pose(tmp_path / "x.png", q, None, chain["labels"], q[:-1])


# ---------------------------------------------------------------- glb


def test_skin_attributes_top4_and_exact_sums():
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.full(9, 0.4), 5000)
    j, w4 = skin_attributes(w)
    assert j.shape == (5000, 4) and w4.dtype == np.float32
    assert np.abs(w4.astype(np.float64).sum(axis=1) - 1).max() <= 2.0**-24
    top = np.sort(w, axis=1)[:, ::-1][:, :4]
    np.testing.assert_allclose(w4, top / top.sum(axis=1, keepdims=True), atol=1e-7)
    np.testing.assert_array_equal(np.take_along_axis(w, j, axis=1)[w4 > 0], top[w4 > 0])
    # fewer than 4 joints, one-hot rows, a zero row (goes to the root)
    j, w4 = skin_attributes(np.array([[0.0, 1.0], [0.25, 0.75], [0.0, 0.0]]), root=1)
    assert j.tolist() == [[1, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0]]
    assert w4.tolist() == [[1, 0, 0, 0], [0.75, 0.25, 0, 0], [1, 0, 0, 0]]
    with pytest.raises(InputError, match=">= 0"):
        skin_attributes(-np.ones((2, 3)))


def _glb_json(path):
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    return g, g.binary_blob()


def _accessor(g, blob, k):
    a = g.accessors[k]
    v = g.bufferViews[a.bufferView]
    dt = {5121: np.uint8, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}[a.componentType]
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[a.type]
    start = v.byteOffset + (a.byteOffset or 0)
    return np.frombuffer(blob, dt, a.count * width, start).reshape(a.count, width)


def test_glb_round_trip(chain, tmp_path):
    rng = np.random.default_rng(1)
    sk = _star(rng)
    p, f = chain["points"], chain["faces"]
    W = rng.dirichlet(np.full(7, 0.5), len(p))
    out = tmp_path / "rig.glb"
    write_rig_glb(out, p, f, sk, W)
    g, blob = _glb_json(out)
    tree = joint_tree(sk)
    assert len(g.nodes) == 8 and g.nodes[0].mesh == 0 and g.nodes[0].skin == 0
    skin = g.skins[0]
    assert skin.joints == list(range(1, 8)) and skin.skeleton == tree.root + 1
    assert g.scenes[g.scene].nodes == [0, tree.root + 1]
    assert [g.nodes[k].name for k in skin.joints] == tree.names
    # translations relative to the parent add up to the joint positions
    world = np.zeros((7, 3))
    for j in tree.order:
        world[j] = np.asarray(g.nodes[j + 1].translation) + (world[tree.parents[j]] if tree.parents[j] >= 0 else 0)
        for c in g.nodes[j + 1].children:
            assert tree.parents[c - 1] == j
    np.testing.assert_allclose(world, tree.heads, atol=1e-12)
    ibm = _accessor(g, blob, skin.inverseBindMatrices).reshape(7, 4, 4).transpose(0, 2, 1)  # column-major
    for j in range(7):
        T = np.eye(4)
        T[:3, 3] = world[j]
        np.testing.assert_allclose(ibm[j] @ T, np.eye(4), atol=1e-6)
    prim = g.meshes[0].primitives[0]
    pos = _accessor(g, blob, prim.attributes.POSITION)
    np.testing.assert_array_equal(pos, p.astype(np.float32))
    assert g.accessors[prim.attributes.POSITION].min == pos.min(axis=0).tolist()
    assert g.accessors[prim.attributes.POSITION].max == pos.max(axis=0).tolist()
    nrm = _accessor(g, blob, prim.attributes.NORMAL)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1, atol=1e-6)
    fn = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    assert np.einsum("fa,fa->f", fn, p[f[:, 0]]).sum() > 0  # the faces wind outwards...
    assert (np.einsum("fka,fa->fk", nrm[f], fn) > 0).mean() > 0.99  # ...and so do the vertex normals
    np.testing.assert_array_equal(_accessor(g, blob, prim.indices).reshape(-1, 3), f)
    jj = _accessor(g, blob, prim.attributes.JOINTS_0)
    ww = _accessor(g, blob, prim.attributes.WEIGHTS_0)
    assert jj.shape == (len(p), 4) and jj.dtype == np.uint8
    assert np.abs(ww.astype(np.float64).sum(axis=1) - 1).max() <= 2.0**-24
    top4 = np.sort(W, axis=1)[:, -4:][:, ::-1]
    np.testing.assert_array_equal(np.take_along_axis(W, jj.astype(int), axis=1), top4)


def test_glb_point_cloud(chain, tmp_path):
    out = tmp_path / "pts.glb"
    write_rig_glb(out, chain["points"], None, chain["skeleton"], chain["smooth"])
    g, _ = _glb_json(out)
    prim = g.meshes[0].primitives[0]
    assert prim.mode == 0 and prim.indices is None and prim.attributes.NORMAL is None
    assert prim.attributes.JOINTS_0 is not None and g.nodes[0].skin == 0


def test_glb_errors(chain, tmp_path):
    p, f, sk = chain["points"], chain["faces"], chain["skeleton"]
    with pytest.raises(InputError, match="weights"):
        write_rig_glb(tmp_path / "x.glb", p, f, sk, chain["hard"][:, :2])
    with pytest.raises(InputError, match="faces"):
        write_rig_glb(tmp_path / "x.glb", p, f + len(p), sk, chain["hard"])
    with pytest.raises(InputError, match="vertices"):
        write_rig_glb(tmp_path / "x.glb", p[:, :2], f, sk, chain["hard"])
    assert not (tmp_path / "x.glb").exists()


def test_vertex_normals_of_a_tetrahedron():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [5, 5, 5]], float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    n = vertex_normals(v, f)
    np.testing.assert_allclose(n[0], -np.ones(3) / 3**0.5)
    np.testing.assert_array_equal(n[4], [0, 0, 1])  # used by no face


def _node_tool(package):
    if shutil.which("node") is None:
        pytest.skip("node is not installed")
    if not (NODE_MODULES / package / "package.json").exists():
        pytest.skip(f"npm package {package} is not installed in {NODE_MODULES} (.ci/run installs it)")
    return shutil.which("node")


def test_glb_passes_khronos_validator(chain, tmp_path):
    node = _node_tool("gltf-validator")
    rng = np.random.default_rng(2)
    files = {"mesh": (chain["faces"], chain["skeleton"], chain["smooth"]),
             "star": (chain["faces"], _star(rng), rng.dirichlet(np.full(7, 0.3), len(chain["points"]))),
             "points": (None, chain["skeleton"], chain["hard"]),
             "j300": (chain["faces"], _star(rng, 300), rng.dirichlet(np.full(300, 0.05), len(chain["points"])))}
    for name, (f, sk, w) in files.items():
        out = tmp_path / f"{name}.glb"
        write_rig_glb(out, chain["points"], f, sk, w)
        r = subprocess.run([node, str(CI / "validate_gltf.mjs"), str(out)], capture_output=True, text=True, timeout=120)
        report = json.loads(r.stdout)
        assert (report["errors"], report["warnings"]) == (0, 0), report["messages"][:5]
        assert r.returncode == 0 and report["stats"]["hasSkins"]
    import pygltflib

    g = pygltflib.GLTF2().load(str(tmp_path / "j300.glb"))  # past 256 joints: UNSIGNED_SHORT indices
    assert g.accessors[g.meshes[0].primitives[0].attributes.JOINTS_0].componentType == pygltflib.UNSIGNED_SHORT


def test_three_js_loads_and_skins_like_us(chain, tmp_path):
    node = _node_tool("three")
    p, sk = chain["points"], chain["skeleton"]
    out = tmp_path / "rig.glb"
    write_rig_glb(out, p, chain["faces"], sk, chain["smooth"])  # at most 2 influences: LBS is exact in the file
    posed = tmp_path / "posed.f32"
    r = subprocess.run([node, str(CI / "three_load.mjs"), str(out), "--pose", "1:0,0,1:40", "--pose", "2:1,0,0:-30",
                        "--out", str(posed)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert (info["skinnedMeshes"], info["bones"], info["skinBones"], info["vertices"]) == (1, 3, 3, len(p))
    theirs = np.fromfile(posed, np.float32).reshape(-1, 3)
    ours = pose_vertices(p, chain["smooth"], bone_transforms(sk, ["1:0,0,1:40", "2:1,0,0:-30"]))
    assert np.abs(ours - p).max() > 0.5
    np.testing.assert_allclose(theirs, ours, atol=1e-5)
    # the rest-pose BVH through three.js's BVHLoader: the joints where we put them
    bvh = tmp_path / "s.bvh"
    write_bvh(bvh, sk)
    r = subprocess.run([node, str(CI / "three_load.mjs"), str(bvh)], capture_output=True, text=True, timeout=120)
    info = json.loads(r.stdout)
    assert info["names"][:3] == joint_tree(sk).names and info["frames"] == 1
    np.testing.assert_allclose(np.array(info["rest"][:3]), joint_tree(sk).heads, atol=1e-6)
    np.testing.assert_allclose(info["rootTrack"], joint_tree(sk).heads[0], atol=1e-6)  # offset + 0


# ---------------------------------------------------------------- bvh, rig.txt


def _parse_bvh(text):
    """A small BVH reader: names, parents, world head positions, End Sites, channels, frame values."""
    tok = text.split()
    i, names, parents, world, ends, channels, stack = 0, [], [], [], {}, [], []
    assert tok[0] == "HIERARCHY"
    i = 1
    while tok[i] != "MOTION":
        t = tok[i]
        if t in ("ROOT", "JOINT"):
            names.append(tok[i + 1])
            parents.append(stack[-1] if stack else None)
            assert (t == "ROOT") == (not stack)
            i += 2
        elif t == "End":
            assert tok[i + 1 : i + 4] == ["Site", "{", "OFFSET"]
            off = np.array(tok[i + 4 : i + 7], float)
            ends[names[stack[-1]]] = world[stack[-1]] + off
            assert tok[i + 7] == "}"
            i += 8
        elif t == "{":
            stack.append(len(names) - 1)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            off = np.array(tok[i + 1 : i + 4], float)
            j = len(names) - 1
            world.append(off + (world[parents[j]] if parents[j] is not None else 0))
            i += 4
        elif t == "CHANNELS":
            n = int(tok[i + 1])
            channels.append(tok[i + 2 : i + 2 + n])
            i += 2 + n
        else:
            raise AssertionError(f"unexpected token {t!r}")
    assert not stack
    assert tok[i + 1 : i + 3] == ["Frames:", "1"] and tok[i + 3 : i + 5] == ["Frame", "Time:"]
    frame = np.array(tok[i + 6 :], float)
    return names, parents, np.array(world), ends, channels, frame


def test_bvh_parses_back():
    rng = np.random.default_rng(4)
    sk = _star(rng)
    tree = joint_tree(sk)
    names, parents, world, ends, channels, frame = _parse_bvh(bvh_text(sk))
    assert sorted(names) == sorted(tree.names) and names[0] == tree.names[tree.root]
    idx = [tree.names.index(n) for n in names]
    for k, j in enumerate(idx):
        assert (parents[k] is None) == (tree.parents[j] < 0)
        if parents[k] is not None:
            assert idx[parents[k]] == tree.parents[j]
    np.testing.assert_allclose(world, tree.heads[idx], rtol=1e-7, atol=1e-7)
    leaves = {tree.names[j] for j in range(7) if j not in tree.parents}
    assert set(ends) == leaves
    for n in leaves:
        np.testing.assert_allclose(ends[n], tree.tails[tree.names.index(n)], atol=1e-6)
    assert len(channels[0]) == 6 and all(len(c) == 3 for c in channels[1:])
    assert all("rotation" in c for c in channels[0][3:])
    assert frame.shape == (6 + 3 * 6,) and not frame.any()
    # with an origin ROOT above our root
    names, parents, world, _, channels, frame = _parse_bvh(bvh_text(sk, root="origin"))
    assert names[0] == "origin" and parents[1] == 0 and len(names) == 8
    np.testing.assert_array_equal(world[0], 0)
    np.testing.assert_allclose(world[1:], tree.heads[idx], rtol=1e-7, atol=1e-7)
    assert frame.shape == (6 + 3 * 7,) and not frame.any()
    with pytest.raises(InputError, match="root"):
        bvh_text(sk, root="hips")


def test_bvh_long_chain(tmp_path):
    J = 1500  # deeper than Python's recursion limit
    sk = {"joints": [{"position": [k, 0, 0], "parent": k - 1 if k else None, "part": k} for k in range(J)]}
    write_bvh(tmp_path / "c.bvh", sk)
    names, parents, world, *_ = _parse_bvh((tmp_path / "c.bvh").read_text())
    assert len(names) == J and parents[-1] == J - 2
    np.testing.assert_allclose(world[:, 0], np.arange(J))


def _parse_rignet(path):
    pos, root, hier, skin = {}, None, [], {}
    for line in Path(path).read_text().splitlines():
        w = line.split()
        if w[0] == "joints":
            assert len(w) == 5
            pos[w[1]] = np.array(w[2:], float)
        elif w[0] == "root":
            assert len(w) == 2 and root is None
            root = w[1]
        elif w[0] == "hier":
            assert len(w) == 3
            hier.append((w[1], w[2]))
        elif w[0] == "skin":
            assert len(w) % 2 == 0
            skin[int(w[1])] = {w[k]: float(w[k + 1]) for k in range(2, len(w), 2)}
        else:
            raise AssertionError(f"unexpected line {line!r}")
    return pos, root, hier, skin


def test_rignet_parses_back(chain, tmp_path):
    rng = np.random.default_rng(5)
    sk = _star(rng)
    tree = joint_tree(sk)
    W = rng.dirichlet(np.full(7, 0.3), 200)
    W[W < 0.05] = 0
    W /= W.sum(axis=1, keepdims=True)
    out = tmp_path / "rig.txt"
    write_rignet(out, sk, W)
    pos, root, hier, skin = _parse_rignet(out)
    assert list(pos) == tree.names and root == tree.names[tree.root]
    np.testing.assert_allclose(np.array(list(pos.values())), tree.heads, atol=1e-8)
    parent_of = {c: p for p, c in hier}
    assert len(parent_of) == 6 and root not in parent_of
    for j in range(7):
        if tree.parents[j] >= 0:
            assert parent_of[tree.names[j]] == tree.names[tree.parents[j]]
    # breadth first: a parent's line before its children's
    seen = {root}
    for p, c in hier:
        assert p in seen
        seen.add(c)
    assert sorted(skin) == list(range(200))
    R = np.zeros_like(W)
    for v, d in skin.items():
        for n, x in d.items():
            R[v, tree.names.index(n)] = x
    np.testing.assert_allclose(R, W, atol=1e-6)
    assert all(min(d.values()) > 0 for d in skin.values())
    with pytest.raises(InputError, match="weights"):
        write_rignet(out, sk, W[:, :3])
