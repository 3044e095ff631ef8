"""fit_skinned_transforms, rig.glb's optional pose, and ``modalparts pose OUTDIR --from POSED_MESH`` (issue 20)."""

import json
import subprocess

import numpy as np
import pytest
import trimesh

from modalparts.cli import main
from modalparts.errors import InputError
from modalparts.export.gltf import write_rig_glb
from modalparts.rigging.skinning import (
    bone_transforms,
    fit_bone_transforms,
    fit_skinned_transforms,
    pose_vertices,
    rotation_matrix,
)

from shapes import capsule_chain

ROTATIONS = ["1:0,0,1:35", "2:1,0.5,0:-50", "0:0,1,0:20"]


def _err(rest, w, T, target):
    diag = np.linalg.norm(np.ptp(rest, axis=0))
    return np.linalg.norm(pose_vertices(rest, w, T) - target, axis=1).max() / diag


@pytest.fixture(scope="module")
def chain():
    """A 3-segment tube, a skeleton along it and smooth weights blending 5 rings either side of each joint."""
    n_around = 16
    p, f, lab = capsule_chain(3, n_around=n_around)
    nr = (len(p) - 2) // n_around
    ring_c = p[: nr * n_around].reshape(nr, n_around, 3).mean(axis=1)
    ring_lab = lab[: nr * n_around : n_around]
    first = np.array([np.flatnonzero(ring_lab == k)[0] for k in (1, 2)])
    heads = [p[lab == 0].mean(axis=0), ring_c[first[0]], ring_c[first[1]]]
    joints = [{"name": f"j{k}", "position": heads[k].tolist(), "parent": None if k == 0 else k - 1, "part": k}
              for k in range(3)]
    ring = np.concatenate([np.repeat(np.arange(nr), n_around), [0, nr - 1]])
    t = np.clip((ring[:, None] - first[None, :] + 5) / 10.0, 0.0, 1.0)
    W = np.stack([1 - t[:, 0], t[:, 0] - t[:, 1], t[:, 1]], axis=1)
    return p, f, {"joints": joints, "root": 0}, W


def test_fit_recovers_a_rigid_lbs_pose_that_kabsch_misses(chain):
    p, _, sk, W = chain
    A = bone_transforms(sk, ROTATIONS)
    A[:, :3, 3] += [0.3, -0.2, 0.1]  # and a move of the whole
    q = pose_vertices(p, W, A)
    kabsch = fit_bone_transforms(p, q, W.argmax(axis=1), n_parts=3)
    T = fit_skinned_transforms(p, q, W)
    assert _err(p, W, kabsch, q) > 1e-3  # the blend zones: each part's own fit is not LBS's
    assert _err(p, W, T, q) < 1e-9
    np.testing.assert_allclose(T, A, atol=1e-8)
    R = T[:, :3, :3]
    np.testing.assert_allclose(np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0, 0, 0, 1], (3, 4)))


def test_rigid_fit_beats_kabsch_on_a_noisy_pose_and_never_loses_to_its_start(chain):
    p, _, sk, W = chain
    rng = np.random.default_rng(1)
    q = pose_vertices(p, W, bone_transforms(sk, ROTATIONS)) + rng.normal(scale=0.01, size=p.shape)
    start = fit_bone_transforms(p, q, W.argmax(axis=1), n_parts=3)

    def sq(T):
        return float(np.square(pose_vertices(p, W, T) - q).sum())

    T = fit_skinned_transforms(p, q, W, start)
    floor = sq(bone_transforms(sk, ROTATIONS))  # the noise alone
    assert sq(T) <= floor < sq(start) - 0.005
    # more sweeps never raise the error; zero sweeps is the affine fit projected to rotations
    errs = [sq(fit_skinned_transforms(p, q, W, start, iterations=k)) for k in (0, 2, 10, 30)]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(errs, errs[1:], strict=False))
    # started at the answer, it stays there
    A = bone_transforms(sk, ROTATIONS)
    exact = pose_vertices(p, W, A)
    np.testing.assert_allclose(fit_skinned_transforms(p, exact, W, A), A, atol=1e-9)


def test_affine_fit(chain):
    p, _, sk, W = chain
    A = bone_transforms(sk, ROTATIONS)
    A[2, :3, :3] = A[2, :3, :3] @ np.diag([1.3, 0.8, 1.0])  # a stretched bone: not rigid
    q = pose_vertices(p, W, A)
    assert _err(p, W, fit_skinned_transforms(p, q, W, rigid=False), q) < 1e-9
    rigid = fit_skinned_transforms(p, q, W)
    assert _err(p, W, rigid, q) > 1e-3
    np.testing.assert_allclose(np.linalg.det(rigid[:, :3, :3]), 1.0)


def test_fit_is_unit_free(chain):
    p, _, sk, W = chain
    q = pose_vertices(p, W, bone_transforms(sk, ROTATIONS)) + np.random.default_rng(0).normal(scale=0.01,
                                                                                              size=p.shape)
    T = fit_skinned_transforms(p, q, W)
    T1000 = fit_skinned_transforms(1000 * p + 7, 1000 * q + 7, W)
    np.testing.assert_allclose(pose_vertices(1000 * p + 7, W, T1000), 1000 * pose_vertices(p, W, T) + 7, atol=1e-6)


def test_fit_errors(chain):
    p, _, _, W = chain
    with pytest.raises(InputError, match="should both have shape"):
        fit_skinned_transforms(p, p[:-1], W)
    with pytest.raises(InputError, match="weights"):
        fit_skinned_transforms(p, p, W[:-1])
    with pytest.raises(InputError, match="positive weight"):
        fit_skinned_transforms(p, p, np.zeros_like(W))
    with pytest.raises(InputError, match="start"):
        fit_skinned_transforms(p, p, W, np.eye(4)[None])
    with pytest.raises(InputError, match="iterations"):
        fit_skinned_transforms(p, p, W, iterations=-1)
    with pytest.raises(InputError, match="finite"):
        fit_skinned_transforms(p, np.full_like(p, np.nan), W)


# ---------------------------------------------------------------- rig.glb with a pose


def _node_world(g, J):
    """World matrices of the joint nodes 1..J after the 'pose' animation's one keyframe."""
    from scipy.spatial.transform import Rotation

    blob = g.binary_blob()

    def read(i, n):
        acc = g.accessors[i]
        view = g.bufferViews[acc.bufferView]
        return np.frombuffer(blob[view.byteOffset : view.byteOffset + view.byteLength], np.float32)[:n]

    anim = next(a for a in g.animations if a.name == "pose")
    local = {}
    for ch in anim.channels:
        n = ch.target.node
        T = local.setdefault(n, np.array(g.nodes[n].translation or [0, 0, 0], float))
        out = read(anim.samplers[ch.sampler].output, 3 if ch.target.path == "translation" else 4).astype(float)
        if ch.target.path == "translation":
            T[:] = out
        else:
            local[(n, "r")] = out
    parent = {c: i for i, nd in enumerate(g.nodes) for c in (nd.children or [])}
    world = {}

    def w(n):
        if n not in world:
            M = np.eye(4)
            if n in local:
                M[:3, 3] = local[n]
                M[:3, :3] = Rotation.from_quat(local[(n, "r")]).as_matrix()
            world[n] = (w(parent[n]) if n in parent else np.eye(4)) @ M
        return world[n]

    return np.stack([w(j + 1) for j in range(J)])


def test_glb_pose_plays_the_fitted_transforms(chain, tmp_path):
    import pygltflib

    p, f, sk, W = chain
    A = bone_transforms(sk, ROTATIONS)
    write_rig_glb(tmp_path / "rest.glb", p, f, sk, W)
    write_rig_glb(tmp_path / "posed.glb", p, f, sk, W, pose=A)
    assert pygltflib.GLTF2().load(str(tmp_path / "rest.glb")).animations == []
    g = pygltflib.GLTF2().load(str(tmp_path / "posed.glb"))
    assert len(g.animations) == 1 and len(g.animations[0].channels) == 2 * len(sk["joints"])
    world = _node_world(g, 3)
    heads = np.array([j["position"] for j in sk["joints"]])
    ibm = np.broadcast_to(np.eye(4), (3, 4, 4)).copy()
    ibm[:, :3, 3] = -heads
    np.testing.assert_allclose(world @ ibm, A, atol=1e-5)  # skinning matrix = node world x inverse bind
    # the nodes themselves stay at rest: the file's rest pose is unchanged
    assert all(n.rotation is None for n in g.nodes[1:])
    sheared = A.copy()
    sheared[1, 0, 1] += 0.2
    with pytest.raises(InputError, match="not rigid"):
        write_rig_glb(tmp_path / "bad.glb", p, f, sk, W, pose=sheared)
    with pytest.raises(InputError, match="pose"):
        write_rig_glb(tmp_path / "bad.glb", p, f, sk, W, pose=A[:2])


def test_glb_pose_passes_khronos_validator(chain, tmp_path):
    from test_rig import CI, _node_tool

    node = _node_tool("gltf-validator")
    p, f, sk, W = chain
    out = tmp_path / "posed.glb"
    write_rig_glb(out, p, f, sk, W, pose=bone_transforms(sk, ROTATIONS))
    r = subprocess.run([node, str(CI / "validate_gltf.mjs"), str(out)], capture_output=True, text=True, timeout=120)
    report = json.loads(r.stdout)
    assert (report["errors"], report["warnings"]) == (0, 0), report["messages"][:5]


# ---------------------------------------------------------------- the command


def _write_off(path, points, faces):
    """OFF with 17 significant digits: read back as the same float64 values."""
    lines = ["OFF", f"{len(points)} {len(faces)} 0"]
    lines += [" ".join(repr(float(x)) for x in v) for v in points]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def rigged(tmp_path_factory):
    p, f, _ = capsule_chain(3)
    folder = tmp_path_factory.mktemp("from")
    _write_off(folder / "tube.off", p, f)
    out = folder / "out"
    assert main(["-q", "decompose", str(folder / "tube.off"), "-o", str(out), "--modes", "30", "--parts", "3",
                 "--no-preview"]) == 0
    return p, f, out


def test_pose_from_recovers_our_own_pose(rigged, tmp_path, capsys):
    p, f, out = rigged
    sk = json.loads((out / "skeleton.json").read_text())
    w = np.load(out / "weights.npy")
    J = len(sk["joints"])
    rotations = [(k, np.array([1.0, 0.3 * k, 0.5]), 25.0 + 10 * k) for k in range(J)]
    truth = pose_vertices(p, w, bone_transforms(sk, rotations))
    assert np.abs(truth - p).max() > 0.1
    _write_off(tmp_path / "posed.off", truth, f)
    capsys.readouterr()
    assert main(["-q", "pose", str(out), "--from", str(tmp_path / "posed.off"), "--mesh", str(tmp_path / "fit.ply"),
                 "-o", str(tmp_path / "err.png"), "--glb", str(tmp_path / "fit.glb")]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("error of the fitted rig: mean") and "max" in line and "\n" not in line
    fitted = trimesh.load(tmp_path / "fit.ply", process=False).vertices
    diag = np.linalg.norm(np.ptp(p, axis=0))
    assert np.linalg.norm(fitted - truth, axis=1).max() / diag < 1e-6
    assert (tmp_path / "err.png").stat().st_size > 5000
    import pygltflib

    g = pygltflib.GLTF2().load(str(tmp_path / "fit.glb"))
    assert len(g.animations) == 1 and len(g.skins[0].joints) == J
    # the defaults: OUTDIR/posed.glb and OUTDIR/posed.png
    assert main(["-q", "pose", str(out), "--from", str(tmp_path / "posed.off")]) == 0
    assert (out / "posed.glb").exists() and (out / "posed.png").exists()
    assert not any(x.name.startswith(".") for x in out.iterdir())  # no temporary left behind


def test_pose_from_errors(rigged, tmp_path, capsys):
    p, f, out = rigged
    keep = np.unique(f[: len(f) // 2])
    remap = np.full(len(p), -1)
    remap[keep] = np.arange(len(keep))
    _write_off(tmp_path / "fewer.off", p[keep], remap[f[: len(f) // 2]])
    capsys.readouterr()
    assert main(["-q", "pose", str(out), "--from", str(tmp_path / "fewer.off")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"has {len(keep)} vertices, the rig's rest shape {len(p)}" in err
    assert main(["-q", "pose", str(out), "--from", str(tmp_path / "missing.off")]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # --from and --rotate exclude each other
        main(["-q", "pose", str(out), "--from", str(tmp_path / "fewer.off"), "--rotate", "0:x:10"])
    assert exc.value.code == 2
    assert main(["-q", "pose", str(out), "--glb", str(tmp_path / "a.glb")]) == 2
    assert "--glb writes the rig fitted by --from" in capsys.readouterr().err
    # an output named without its format's suffix is one line and nothing written (it was a traceback)
    _write_off(tmp_path / "same.off", p, f)
    for option, name, want in (("-o", "picture", ".png"), ("--mesh", "posed.obj", ".ply"), ("--glb", "rig", ".glb")):
        assert main(["-q", "pose", str(out), "--from", str(tmp_path / "same.off"), option, str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{option} names a {want} file" in err
        assert not (tmp_path / name).exists()


def test_rotation_matrix_is_what_the_fit_returns(chain):
    """A single bone turned about its head: the fit returns that rotation about that point."""
    p, _, sk, W = chain
    R = rotation_matrix([0, 0, 1], 40)
    A = bone_transforms(sk, [(2, [0, 0, 1], 40)])
    T = fit_skinned_transforms(p, pose_vertices(p, W, A), W)
    np.testing.assert_allclose(T[2, :3, :3], R, atol=1e-9)
    h = np.array(sk["joints"][2]["position"])
    np.testing.assert_allclose(T[2, :3, :3] @ h + T[2, :3, 3], h, atol=1e-9)
