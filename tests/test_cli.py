import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from modalparts.cli import main

from shapes import capsule_chain


def test_decompose_writes_every_output(tube_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["decompose", str(tube_file), "-o", str(out), "--modes", "30", "--parts", "3"]) == 0
    n_v, n_f = 0, 0
    s = trimesh.load(tube_file, process=False)
    n_v, n_f = len(s.vertices), len(s.faces)
    labels = np.loadtxt(out / "labels.txt", dtype=int)
    seg = np.loadtxt(out / "faces.seg", dtype=int)
    assert labels.shape == (n_v,) and seg.shape == (n_f,)
    assert set(np.unique(labels)) == {0, 1, 2}
    summary = json.loads((out / "summary.json").read_text())
    keys = ["n_points", "n_parts", "eigenvalues", "articulation", "error_curve", "parameters", "version", "timings"]
    for key in keys:
        assert key in summary
    assert set(summary["timings"]) >= {"modes", "clustering", "total"}
    assert summary["n_parts"] == 3 and len(summary["eigenvalues"]) == 30
    ply = trimesh.load(out / "parts.ply", process=False)
    assert len(ply.vertices) == n_v and len(ply.faces) == n_f
    assert (out / "preview.png").stat().st_size > 10000
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    err = capsys.readouterr().err
    assert "modes" in err and "Traceback" not in err


def test_stiffness_file(tube_file, tmp_path):
    n = len(trimesh.load(tube_file, process=False).vertices)
    np.save(tmp_path / "s.npy", np.full(n, 2.0))
    out = tmp_path / "o"
    assert main(["-q", "decompose", str(tube_file), "-o", str(out), "--modes", "20", "--parts", "2",
                 "--stiffness", str(tmp_path / "s.npy"), "--no-preview"]) == 0
    assert json.loads((out / "summary.json").read_text())["parameters"]["stiffness"] is True


@pytest.mark.parametrize("values, said", [("1 1e20", "ratio"), ("1e300", "between"), ("", "holds no values")])
def test_stiffness_beyond_what_double_precision_resolves_is_said(tube_file, tmp_path, capfd, values, said):
    """A stiffness span of 1e20 gave negative eigenvalues and exit 0; values of 1e300 leaked numpy's
    overflow warnings; an empty file numpy's warning before the error. Each is one line now."""
    n = len(trimesh.load(tube_file, process=False).vertices)
    v = values.split()
    (tmp_path / "s.txt").write_text("\n".join((v * n)[:n] if v else []))
    assert main(["-q", "decompose", str(tube_file), "-o", str(tmp_path / "o"), "--modes", "20",
                 "--stiffness", str(tmp_path / "s.txt"), "--no-preview"]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0], err


def test_quiet_after_the_command_too(tube_file, tmp_path, capsys):
    assert main(["decompose", str(tube_file), "-o", str(tmp_path / "o"), "--modes", "20", "--parts", "2",
                 "--no-preview", "--no-rig", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_default_output_folder_beside_input(tube_file, tmp_path):
    src = tmp_path / "x.obj"
    src.write_bytes(tube_file.read_bytes())
    assert main(["-q", "decompose", str(src), "--modes", "20", "--parts", "2", "--no-preview"]) == 0
    assert (tmp_path / "x_parts" / "summary.json").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["decompose", "{tmp}/missing.obj"], "no such file"),
        (["decompose", "{tmp}/a.xyz"], "NaN"),
        (["decompose", "{tmp}/a.foo"], "unknown format"),
        (["decompose", "{tmp}/few.xyz"], "too few points"),
        (["decompose", "{tube}", "--parts", "0"], "positive integer"),
        (["decompose", "{tube}", "--modes", "abc"], "positive integer"),
        (["decompose", "{tube}", "--neighborhood", "cube"], "invalid choice"),
        (["decompose", "{tube}", "--neighborhood", "ring", "--radius", "-1"], "positive number"),
        (["decompose", "{tmp}/flat.off"], "zero area"),
        (["decompose", "{tmp}/line.xyz"], "on a line"),
        (["decompose", "{tube}", "--stiffness", "{tmp}/missing.txt"], "no such stiffness file"),
        (["decompose", "{tube}", "--stiffness", "{tmp}/few.xyz"], "one value per input vertex"),
        (["decompose", "{tube}", "--initial-parts", "4", "--no-hierarchy"], "initial_parts"),
    ],
)
def test_bad_input_one_line_exit_2(tube_file, tmp_path, args, message):
    (tmp_path / "a.xyz").write_text("0 0 0\n" * 5 + "nan 1 2\n" + "1 2 3\n" * 10)
    (tmp_path / "a.foo").write_text("hello")
    (tmp_path / "few.xyz").write_text("0 0 0\n1 0 0\n0 1 0\n")
    pts = "\n".join(f"{i} {i % 3} {i % 2}" for i in range(12))
    (tmp_path / "flat.off").write_text(f"OFF\n12 2 0\n{pts}\n3 0 1 1\n3 3 4 4\n")  # faces of no area
    (tmp_path / "line.xyz").write_text("".join(f"{i} {2 * i} 0\n" for i in range(12)))
    argv = [a.format(tmp=tmp_path, tube=tube_file) for a in args] + ["-o", str(tmp_path / "out")]
    r = subprocess.run([sys.executable, "-m", "modalparts", *argv], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    errors = [line for line in lines if "error" in line]
    assert len(errors) == 1 and message in errors[0] and errors[0] == lines[-1], r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out" / "summary.json").exists()


def test_no_command_prints_help():
    r = subprocess.run([sys.executable, "-m", "modalparts"], capture_output=True, text=True)
    assert r.returncode == 2 and "decompose" in r.stderr


def test_refine_splits_one_part_without_recomputing_modes(tmp_path):
    from shapes import agreement

    p, f, lab = capsule_chain(4)
    src = tmp_path / "chain.obj"
    trimesh.Trimesh(p, f, process=False).export(src)
    out = tmp_path / "out"
    # without the hierarchy, which would split the two parts itself
    assert main(["-q", "decompose", str(src), "-o", str(out), "--parts", "2", "--no-hierarchy", "--no-preview"]) == 0
    before = np.loadtxt(out / "labels.txt", dtype=int)
    for part in (0, 1):
        assert main(["-q", "refine", str(out), "--part", str(part), "--parts", "2"]) == 0
    labels = np.loadtxt(out / "labels.txt", dtype=int)
    assert agreement(labels, lab) >= 0.95
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_parts"] == 4 and len(summary["refinements"]) == 2
    assert np.loadtxt(out / "faces.seg", dtype=int).shape == (len(f),)
    assert (out / "preview.png").exists()
    # a refined part only splits: points of different old parts never merge
    for new in np.unique(labels):
        assert len(np.unique(before[labels == new])) == 1


def test_refine_and_rig_in_a_file_of_two_pieces(tmp_path):
    p1, f1, _ = capsule_chain(2)
    p2, f2, _ = capsule_chain(3)
    src = tmp_path / "two.obj"
    trimesh.Trimesh(np.vstack([p1, p2 + [0.0, 6.0, 0.0]]), np.vstack([f1, f2 + len(p1)]), process=False).export(src)
    out = tmp_path / "out"
    assert main(["-q", "decompose", str(src), "-o", str(out), "--no-preview"]) == 0
    before = np.loadtxt(out / "labels.txt", dtype=int)
    n = int(before.max()) + 1
    part = int(np.bincount(before[len(p1):]).argmax())  # the second piece's largest part
    assert main(["-q", "refine", str(out), "--part", str(part), "--parts", "2"]) == 0
    labels = np.loadtxt(out / "labels.txt", dtype=int)
    assert labels.max() + 1 == n + 1
    assert np.array_equal(labels[: len(p1)], before[: len(p1)])  # the other piece is untouched
    assert set(np.unique(labels[before == part])) == {part, n}
    w = np.load(out / "weights.npy")
    sk = json.loads((out / "skeleton.json").read_text())
    part = np.array([j["part"] for j in sk["joints"]])  # a joint per part, more where a part holds a limb root
    assert w.shape == (len(labels), len(part)) and set(part.tolist()) == set(range(n + 1))
    assert np.allclose(w.sum(axis=1), 1.0, atol=1e-5)
    assert not w[: len(p1)][:, part == n].any()  # the new part's joints weigh only its own piece
    roots = [k for k, j in enumerate(sk["joints"]) if j["parent"] is None]
    assert sorted(sk["roots"]) == roots and sk["root"] == sk["roots"][0]
    assert sorted(part[r] in set(labels[: len(p1)]) for r in roots) == [False, True]  # a root per piece


def test_creases_on_decompose_and_on_refine(tmp_path):
    from shapes import agreement

    p, f, lab = capsule_chain(4)
    src = tmp_path / "chain.obj"
    trimesh.Trimesh(p, f, process=False).export(src)
    out = tmp_path / "out"
    assert main(["-q", "decompose", str(src), "-o", str(out), "--parts", "2", "--no-hierarchy", "--creases",
                 "--no-preview", "--no-rig"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["parameters"]["creases"] is True and "creases" in summary["timings"]
    # the refined part's new boundary moves onto its crease too
    assert main(["-q", "refine", str(out), "--part", "0", "--parts", "2", "--no-preview"]) == 0
    assert main(["-q", "refine", str(out), "--part", "1", "--parts", "2", "--no-preview"]) == 0
    assert agreement(np.loadtxt(out / "labels.txt", dtype=int), lab) >= 0.97


@pytest.mark.parametrize(
    "args, message",
    [(["refine", "{tmp}"], "holds no modes.npz"), (["refine", "{out}", "--part", "7"], "part id in 0..1")],
)
def test_refine_bad_input(tube_file, tmp_path, args, message):
    out = tmp_path / "done"
    assert main(["-q", "decompose", str(tube_file), "-o", str(out), "--parts", "2", "--modes", "20",
                 "--no-preview"]) == 0
    argv = [a.format(tmp=tmp_path, out=out) for a in args]
    if "--part" not in argv:
        argv += ["--part", "0"]
    r = subprocess.run([sys.executable, "-m", "modalparts", *argv], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and message in r.stderr.strip().splitlines()[-1], r.stderr
    assert "Traceback" not in r.stderr


def test_same_seed_writes_identical_files(tube_file, tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        assert main(["-q", "decompose", str(tube_file), "-o", str(out), "--modes", "30", "--seed", "5",
                     "--no-preview"]) == 0
        outs.append(out)
    for name in ["labels.txt", "faces.seg", "parts.ply", "modes.npz", "weights.npy", "skeleton.json", "rig.glb",
                 "skeleton.bvh", "rig.txt"]:
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    a, b = (json.loads((o / "summary.json").read_text()) for o in outs)
    for key in ["eigenvalues", "articulation", "error_curve", "part_sizes", "patch_groups"]:
        assert a[key] == b[key], key


RIG_FILES = ["weights.npy", "skeleton.json", "rig.glb", "skeleton.bvh", "rig.txt"]


@pytest.fixture(scope="module")
def rigged(tube_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("rig") / "out"
    assert main(["-q", "decompose", str(tube_file), "-o", str(out), "--modes", "30", "--parts", "3"]) == 0
    return out


def test_rig_files(rigged, tube_file):
    n_v = len(trimesh.load(tube_file, process=False).vertices)
    w = np.load(rigged / "weights.npy")
    assert w.shape == (n_v, 3) and w.dtype == np.float32
    assert (w >= 0).all() and np.allclose(w.sum(axis=1), 1, atol=1e-6)
    sk = json.loads((rigged / "skeleton.json").read_text())
    assert len(sk["joints"]) == 3 and sum(j["parent"] is None for j in sk["joints"]) == 1
    for j in sk["joints"]:
        assert set(j) >= {"name", "position", "parent", "part"} and len(j["position"]) == 3
    import pygltflib

    g = pygltflib.GLTF2().load(str(rigged / "rig.glb"))
    assert len(g.skins) == 1 and len(g.skins[0].joints) == 3
    assert (rigged / "skeleton.bvh").read_text().startswith("HIERARCHY")
    assert sum(line.startswith("skin ") for line in (rigged / "rig.txt").read_text().splitlines()) == n_v
    summary = json.loads((rigged / "summary.json").read_text())
    assert {"rig", "weights", "skeleton"} <= set(summary["timings"]) and summary["skeleton"]["root"] == sk["root"]


def test_decompose_glb_passes_validator(rigged):
    from test_rig import CI, _node_tool

    node = _node_tool("gltf-validator")
    r = subprocess.run([node, str(CI / "validate_gltf.mjs"), str(rigged / "rig.glb")], capture_output=True,
                       text=True, timeout=120)
    report = json.loads(r.stdout)
    assert (report["errors"], report["warnings"]) == (0, 0), report["messages"][:5]


def test_no_rig(tube_file, tmp_path):
    out = tmp_path / "out"
    assert main(["-q", "decompose", str(tube_file), "-o", str(out), "--modes", "30", "--parts", "3", "--no-rig",
                 "--no-preview"]) == 0
    assert not any((out / n).exists() for n in RIG_FILES)
    r = subprocess.run([sys.executable, "-m", "modalparts", "pose", str(out), "--rotate", "0:x:10"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "lacks skeleton.json" in r.stderr and "Traceback" not in r.stderr


def test_pose_rest_and_one_bone(rigged, tube_file, tmp_path):
    rest = trimesh.load(tube_file, process=False).vertices
    assert main(["-q", "pose", str(rigged), "--mesh", str(tmp_path / "rest.ply"), "-o", str(tmp_path / "r.png")]) == 0
    np.testing.assert_array_equal(trimesh.load(tmp_path / "rest.ply", process=False).vertices, rest)
    sk = json.loads((rigged / "skeleton.json").read_text())
    w = np.load(rigged / "weights.npy")
    parents = [j["parent"] for j in sk["joints"]]
    # a leaf part (a chain end): rotating it moves its own vertices rigidly about its joint, nothing else
    leaf = next(j for j in range(3) if j not in parents)
    assert main(["-q", "pose", str(rigged), "--rotate", f"{leaf}:z:40", "--mesh", str(tmp_path / "p.ply"),
                 "-o", str(tmp_path / "p.png")]) == 0
    posed = trimesh.load(tmp_path / "p.ply", process=False).vertices
    moved = np.linalg.norm(posed - rest, axis=1)
    mine, others = w[:, leaf] >= 1 - 1e-7, w[:, leaf] <= 1e-7  # weighted to the leaf alone, or not at all
    assert mine.sum() > 0.1 * len(w)
    assert moved[others].max() < 1e-9 and moved[mine].min() > 1e-3
    d0 = np.linalg.norm(rest[mine][:, None] - rest[mine][None], axis=2)
    d1 = np.linalg.norm(posed[mine][:, None] - posed[mine][None], axis=2)
    np.testing.assert_allclose(d1, d0, atol=1e-6)
    head = np.array(sk["joints"][leaf]["position"])
    np.testing.assert_allclose(np.linalg.norm(posed[mine] - head, axis=1), np.linalg.norm(rest[mine] - head, axis=1),
                               atol=1e-6)
    assert (tmp_path / "p.png").stat().st_size > 5000
    assert main(["-q", "pose", str(rigged), "-o", str(tmp_path / "no" / "p.png")]) == 2


def test_refine_rewrites_the_rig(tube_file, tmp_path):
    out = tmp_path / "out"
    assert main(["-q", "decompose", str(tube_file), "-o", str(out), "--modes", "30", "--parts", "2",
                 "--no-hierarchy", "--no-preview"]) == 0
    assert main(["-q", "refine", str(out), "--part", "0", "--parts", "2", "--no-preview"]) == 0
    w = np.load(out / "weights.npy")
    sk = json.loads((out / "skeleton.json").read_text())
    assert w.shape[1] == 3 and len(sk["joints"]) == 3


def test_demo_refines_the_cow(tmp_path):
    assert main(["-q", "demo", "-o", str(tmp_path / "demo"), "--no-preview"]) == 0
    summary = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert summary["hierarchy"] and 8 <= summary["n_parts"] <= 16
    assert main(["-q", "demo", "-o", str(tmp_path / "plain"), "--no-preview", "--no-hierarchy"]) == 0
    assert json.loads((tmp_path / "plain" / "summary.json").read_text())["hierarchy"] is None


# --- several inputs in one command (issue 19) -------------------------------------------------------------------

FAST = ["--modes", "20", "--max-points", "300", "--no-preview", "--no-rig"]


def _result(folder):
    summary = json.loads((folder / "summary.json").read_text())
    assert sorted(p.name for p in folder.iterdir()) == sorted(summary["files"])
    return summary


def test_three_inputs_one_bad(tube_file, tmp_path, capsys):
    ball = trimesh.creation.icosphere(subdivisions=2)
    ball.export(tmp_path / "ball.glb")
    (tmp_path / "bad.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 40\nend_header\n1 2\n")
    inputs = [str(tube_file), str(tmp_path / "bad.ply"), str(tmp_path / "ball.glb")]
    assert main(["-q", "decompose", *inputs, "-o", str(tmp_path / "out"), *FAST]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"modalparts: error: {tmp_path / 'bad.ply'}: "), err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["ball", "tube"]  # after the bad one too
    assert _result(tmp_path / "out" / "ball")["n_points"] == len(ball.vertices)
    assert _result(tmp_path / "out" / "tube")["input"] == "tube"


def test_a_folder_of_inputs(tube_file, tmp_path, capsys):
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "b.obj").write_bytes(tube_file.read_bytes())
    trimesh.creation.icosphere(subdivisions=2).export(folder / "a.ply")
    (folder / "readme.md").write_text("not an input")
    (folder / "sub").mkdir()
    assert main(["-q", "decompose", str(folder), "-o", str(tmp_path / "out"), *FAST]) == 0
    assert capsys.readouterr().err == ""
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a", "b"]
    for name in ("a", "b"):
        _result(tmp_path / "out" / name)
    # without -o, each result beside its input, as for one file
    assert main(["-q", "decompose", str(folder), *FAST]) == 0
    assert sorted(p.name for p in folder.iterdir()) == ["a.ply", "a_parts", "b.obj", "b_parts", "readme.md", "sub"]
    assert main(["-q", "decompose", str(tmp_path / "in" / "sub"), *FAST]) == 2  # a folder without inputs
    assert "no mesh or point cloud files in" in capsys.readouterr().err


def test_inputs_of_one_stem(tube_file, tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=2)
    for sub in ("x", "y"):
        (tmp_path / sub).mkdir()
    (tmp_path / "x" / "a.obj").write_bytes(tube_file.read_bytes())
    ball.export(tmp_path / "x" / "a.ply")
    ball.export(tmp_path / "y" / "a.ply")
    inputs = [str(tmp_path / p) for p in ("x/a.ply", "x/a.obj", "y/a.ply")]
    assert main(["-q", "decompose", *inputs, "-o", str(tmp_path / "out"), *FAST]) == 0
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == ["a", "a-2", "a-3"]  # in input order
    assert _result(out / "a")["n_points"] == len(ball.vertices)
    assert _result(out / "a-2")["n_points"] == len(np.loadtxt(out / "a-2" / "labels.txt"))
    assert _result(out / "a-2")["n_faces"] != _result(out / "a")["n_faces"]  # the tube
    # without -o: beside each input, apart in the one folder they share
    assert main(["-q", "decompose", *inputs, *FAST]) == 0
    assert sorted(p.name for p in (tmp_path / "x").iterdir()) == ["a-2_parts", "a.obj", "a.ply", "a_parts"]
    assert sorted(p.name for p in (tmp_path / "y").iterdir()) == ["a.ply", "a_parts"]


def test_one_input_writes_where_it_did(tube_file, tmp_path):
    out = tmp_path / "res"
    assert main(["-q", "decompose", str(tube_file), "-o", str(out), *FAST]) == 0
    assert (out / "summary.json").exists()  # -o OUT is the result folder itself


def test_result_folders_are_not_inputs(tmp_path):
    """A pattern that reaches a result written beside the scans skips its parts.ply; a result
    folder named as the input is one clear error (it gave parts.ply, labels.txt, weights.npy ...)."""
    from modalparts.batch import expand_inputs
    from modalparts.errors import InputError

    (tmp_path / "horse.ply").write_text("")
    result = tmp_path / "horse_parts"
    result.mkdir()
    for name in ("parts.ply", "labels.txt", "weights.npy"):
        (result / name).write_text("")
    (result / "summary.json").write_text(json.dumps({"files": ["parts.ply", "labels.txt", "weights.npy",
                                                               "summary.json"]}))
    (result / "extra.ply").write_text("")  # a file the result does not list is an input
    got = expand_inputs([str(tmp_path / "**" / "*.ply")])
    assert [p.name for p in got] == ["horse.ply", "extra.ply"]
    with pytest.raises(InputError, match="is a modalparts result folder"):
        expand_inputs([str(result)])


def test_no_command_is_one_line(capsys):
    assert main([]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no command given" in err and "decompose" in err
