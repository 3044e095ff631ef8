"""The commands that read an earlier result (refine, pose, batch --resume) and the other commands'
odd arguments: a damaged or foreign file is one line and exit 2, never a traceback or a wrong result."""

import json
import os
import shutil
import zipfile

import numpy as np
import pytest
import trimesh

from modalparts.cli import main

from shapes import capsule_chain

FAST = ["--modes", "20", "--max-points", "400"]


@pytest.fixture(scope="module")
def result(tube_file, tmp_path_factory):
    """A complete result of the tube, rig included, and one without the rig and the preview."""
    root = tmp_path_factory.mktemp("results")
    assert main(["-q", "decompose", str(tube_file), "-o", str(root / "full"), *FAST]) == 0
    assert main(["-q", "decompose", str(tube_file), "-o", str(root / "bare"), *FAST, "--no-rig",
                 "--no-preview"]) == 0
    return root


def _copy(result, tmp_path, which="full"):
    out = tmp_path / which
    shutil.copytree(result / which, out)
    return out


def _one_line(argv, capfd, code=2):
    try:
        got = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        got = exc.code
    assert got == code
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == (1 if code == 2 else 0) and all(e.startswith("modalparts") and "error: " in e for e in err), err
    return err


def _npz(path, **change):
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in change.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    np.savez(path, **arrays)


@pytest.mark.parametrize("damage", ["truncated", "random", "no labels", "short modes", "map outside",
                                    "labels huge", "summary", "summary list", "other result"])
def test_refine_of_a_damaged_state_is_one_line(result, tmp_path, capfd, damage):
    """A truncated or foreign modes.npz, arrays that do not fit together, a summary that is not one:
    tracebacks (BadZipFile, KeyError, IndexError, JSONDecodeError) or, with vertex_map out of range,
    a rig whose weights summed to 0. Each is refused before any work, the folder as it was."""
    out = _copy(result, tmp_path)
    state = out / "modes.npz"
    n = len(np.load(state)["points"])
    if damage == "truncated":
        state.write_bytes(state.read_bytes()[:200])
    elif damage == "random":
        state.write_bytes(np.random.default_rng(0).bytes(3000))
    elif damage == "no labels":
        _npz(state, point_labels=None)
    elif damage == "short modes":
        _npz(state, vectors=np.load(state)["vectors"][:-3])
    elif damage == "map outside":
        m = np.load(state)["vertex_map"].copy()
        m[0] = -3
        _npz(state, vertex_map=m)
    elif damage == "labels huge":
        lab = np.load(state)["point_labels"].copy()
        lab[0] = 10**6
        _npz(state, point_labels=lab)
    elif damage == "summary":
        (out / "summary.json").write_text("{not json")
    elif damage == "summary list":
        (out / "summary.json").write_text("[1, 2]")
    else:  # the state of another shape beside this summary
        p, f, _ = capsule_chain(2)
        other = tmp_path / "other.obj"
        trimesh.Trimesh(p, f, process=False).export(other)
        assert main(["-q", "decompose", str(other), "-o", str(tmp_path / "o2"), *FAST, "--no-preview"]) == 0
        shutil.copy(tmp_path / "o2" / "modes.npz", state)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert n > 0
    _one_line(["-q", "refine", str(out), "--part", "0"], capfd)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_refine_keeps_the_users_files_and_a_failed_move_keeps_the_result(result, tmp_path, capfd, monkeypatch):
    """A user's skeleton.json in a result made without the rig was overwritten, and a whole rig written
    beside it; a file that could not be replaced left the folder without its summary.json."""
    out = _copy(result, tmp_path, "bare")
    (out / "skeleton.json").write_text("mine")
    _one_line(["-q", "refine", str(out), "--part", "0"], capfd)
    assert (out / "skeleton.json").read_text() == "mine"
    (out / "skeleton.json").unlink()
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real = os.replace

    def refuse(src, dst):
        if str(dst).endswith("labels.txt"):
            raise PermissionError(1, "Operation not permitted", str(dst))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", refuse)
    err = _one_line(["-q", "refine", str(out), "--part", "0"], capfd)
    assert "labels.txt" in err[0] and ".modalparts-" not in err[0], err
    monkeypatch.setattr(os, "replace", real)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("damage", ["skeleton", "skeleton empty", "weights", "weights text", "labels empty"])
def test_pose_of_a_damaged_rig_is_one_line(result, tmp_path, capfd, damage):
    out = _copy(result, tmp_path)
    if damage == "skeleton":
        (out / "skeleton.json").write_text("{")
    elif damage == "skeleton empty":
        (out / "skeleton.json").write_text("{}")
    elif damage == "weights":
        (out / "weights.npy").write_bytes((out / "weights.npy").read_bytes()[:100])
    elif damage == "weights text":
        (out / "weights.npy").write_text("0.5 0.5")
    else:
        (out / "labels.txt").write_text("")
    _one_line(["-q", "pose", str(out), "--rotate", "0:z:30"], capfd)


def test_pose_about_a_huge_axis(result, tmp_path, capfd):
    """An axis 1e200,0,0 overflowed its norm: NaN limits and a traceback. It is the x axis."""
    out = _copy(result, tmp_path)
    _one_line(["-q", "pose", str(out), "--rotate", "0:1e200,0,0:30"], capfd, code=0)
    assert (out / "posed.png").stat().st_size > 0


def test_evaluate_reads_labels_exactly_and_a_polygon_meshs_faces_seg(tmp_path, capfd):
    """Labels beyond 2^53 were parsed as floats, so two parts became one (0.127 for a segmentation
    against itself); a quad mesh's faces.seg (one label per quad) was refused for counting triangles."""
    p = np.array([[x, y, 0.0] for y in range(4) for x in range(5)])
    q = np.array([[y * 5 + x, y * 5 + x + 1, (y + 1) * 5 + x + 1, (y + 1) * 5 + x] for y in range(3) for x in range(4)])
    (tmp_path / "q.obj").write_text("".join(f"v {a} {b} {c}\n" for a, b, c in p)
                                    + "".join("f " + " ".join(str(v + 1) for v in r) + "\n" for r in q))
    labels = (np.arange(len(q)) >= 6).astype(np.int64)
    (tmp_path / "a.seg").write_text("".join(f"{v}\n" for v in labels))
    (tmp_path / "big.seg").write_text("".join(f"{v + 2**53}\n" for v in labels))
    assert main(["evaluate", str(tmp_path / "big.seg"), str(tmp_path / "q.obj"), str(tmp_path / "a.seg"),
                 "--json"]) == 0
    scores = json.loads(capfd.readouterr().out)
    assert scores["rand_distance"] == 0.0


def test_batch_keeps_the_users_files_and_redoes_a_result_cut_short(tube_file, tmp_path, capfd):
    """A user's index.jsonl and batch.json in OUTROOT were overwritten; a result whose labels.txt was cut
    short since was kept by --resume as complete; --memory-limit -1 ended in a Dask traceback."""
    root = tmp_path / "out"
    root.mkdir()
    (root / "index.jsonl").write_text("mine\n")
    _one_line(["-q", "batch", str(tube_file), "-o", str(root), *FAST, "--no-preview", "--jobs", "1"], capfd)
    assert (root / "index.jsonl").read_text() == "mine\n"
    _one_line(["-q", "batch", str(tube_file), "-o", str(tmp_path / "o"), "--memory-limit", "-1"], capfd)
    from modalparts.batch import is_complete

    assert main(["-q", "decompose", str(tube_file), "-o", str(tmp_path / "r"), *FAST, "--no-preview"]) == 0
    assert is_complete(tmp_path / "r")
    labels = tmp_path / "r" / "labels.txt"
    labels.write_text("".join(labels.read_text().splitlines(keepends=True)[:50]))
    assert not is_complete(tmp_path / "r")


def test_odd_arguments_and_names(tube_file, tmp_path, capfd):
    """--seed -5 was a traceback; a file name that is not UTF-8 broke the preview's title (a traceback
    and an empty folder); inputs named inside the output folder were all left out ('no mesh or point
    cloud files in ...')."""
    _one_line(["-q", "decompose", str(tube_file), "-o", str(tmp_path / "s"), "--seed", "-5"], capfd)
    folder = tmp_path / "in"
    folder.mkdir()
    odd = os.fsdecode(b"caf\xe9.obj")
    try:
        shutil.copy(tube_file, folder / odd)
    except (UnicodeEncodeError, OSError):
        pytest.skip("the file system takes UTF-8 names only")
    shutil.copy(tube_file, folder / "b.obj")
    _one_line(["-q", "decompose", str(folder / odd), "-o", str(tmp_path / "u"), *FAST], capfd, code=0)
    assert (tmp_path / "u" / "preview.png").stat().st_size > 0
    _one_line(["-q", "decompose", str(folder / "b.obj"), str(folder / odd), "-o", str(folder), *FAST,
               "--no-preview", "--no-rig"], capfd, code=0)
    assert (folder / "b" / "summary.json").exists()


def test_a_zip_of_a_state_is_not_unpickled(result, tmp_path, capfd):
    """A modes.npz holding a pickled array said 'load it unsafely using allow_pickle=': advice to run
    a file's code. It is a damaged state."""
    out = _copy(result, tmp_path)
    with zipfile.ZipFile(out / "modes.npz", "w") as z:
        with z.open("points.npy", "w") as fh:
            np.lib.format.write_array(fh, np.array([object()], dtype=object), allow_pickle=True)
    err = _one_line(["-q", "refine", str(out), "--part", "0"], capfd)
    assert "allow_pickle" not in err[0], err


def test_a_count_that_cannot_be_kept_is_said_and_a_picture_not_written_over_a_folder(result, tmp_path, capfd):
    """--parts 40 on a small tube gave fewer parts without a word; pose -o onto a folder said
    'Is a directory: .x.123.tmp.png'."""
    p, f, _ = capsule_chain(2)
    path = tmp_path / "small.obj"
    trimesh.Trimesh(p, f, process=False).export(path)
    assert main(["-q", "decompose", str(path), "-o", str(tmp_path / "o"), *FAST, "--parts", "40", "--no-preview",
                 "--no-rig"]) == 0
    err = capfd.readouterr().err
    got = json.loads((tmp_path / "o" / "summary.json").read_text())["n_parts"]
    assert got < 40 and f"{got} parts where 40 were asked" in err, err
    out = _copy(result, tmp_path)
    (tmp_path / "x.png").mkdir()
    err = _one_line(["-q", "pose", str(out), "--rotate", "0:z:30", "-o", str(tmp_path / "x.png")], capfd)
    assert "it is a folder" in err[0], err
