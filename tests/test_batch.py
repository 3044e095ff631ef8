"""modalparts batch on Dask: a local cluster, an external scheduler with a worker killed, resume, timeouts."""

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

pytest.importorskip("distributed")

from distributed.diagnostics.plugin import WorkerPlugin  # noqa: E402

from modalparts.batch import batch, expand_inputs, folder_names, is_complete, local_client, main  # noqa: E402

from shapes import capsule_chain  # noqa: E402

FAST = ["--modes", "20", "--max-points", "400", "--no-preview"]
OPTS = {"n_modes": 20, "max_points": 400, "preview": False}
PY = [sys.executable, "-c"]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """7 small tubes (470-806 vertices) and a file of random bytes named .obj, in one folder."""
    folder = tmp_path_factory.mktemp("inputs")
    for i in range(7):
        p, f, _ = capsule_chain(2 + i % 3, per_length=14, n_around=12, bend=20.0 + 5 * i)
        trimesh.Trimesh(p, f, process=False).export(folder / f"tube{i}.obj")
    (folder / "bad.obj").write_bytes(np.random.default_rng(0).bytes(3000))
    return folder


@pytest.fixture(scope="module")
def good(inputs):
    return sorted(p for p in inputs.glob("tube*.obj"))


@pytest.fixture(scope="module")
def client():
    """A local cluster of 2 single-threaded worker processes, shared by the API tests."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, silence_logs=logging.ERROR,
                      dashboard_address=None) as cluster, Client(cluster) as c:
        yield c


@pytest.fixture(scope="module")
def reference(good, client, tmp_path_factory):
    """An uninterrupted batch of the 7 good inputs through the Python API: (folder, rows)."""
    out = tmp_path_factory.mktemp("reference")
    return out, batch([str(p) for p in good], out, client=client, **OPTS)


def read_index(out):
    return [json.loads(line) for line in (Path(out) / "index.jsonl").read_text().splitlines()]


def test_names_and_inputs(tmp_path):
    assert folder_names(["a/x.obj", "b/x.off", "c/X.ply", "x-2.obj", "d/x.obj"]) == ["x", "x-2", "X-3", "x-2-2", "x-4"]
    assert folder_names(["index.jsonl.obj", ".obj"]) == ["index.jsonl-2", "_.obj"]
    for name in ("a.obj", "b.off", "c.xyz", "notes.md"):
        (tmp_path / name).write_text("")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "d.obj").write_text("")
    (tmp_path / "list.txt").write_text("# a list\nsub/d.obj\n\nmissing.obj\n")
    got = expand_inputs([str(tmp_path / "b.off"), str(tmp_path), str(tmp_path / "**" / "*.obj"),
                         "@" + str(tmp_path / "list.txt")], exclude=tmp_path / "sub")
    # the folder's files of known formats (list.txt is one: a text point cloud), each once; under exclude only
    # what is named (sub/d.obj by the list), not what a folder or a pattern finds there
    assert [p.name for p in got] == ["b.off", "a.obj", "c.xyz", "list.txt", "d.obj", "missing.obj"]
    got = expand_inputs([str(tmp_path / "**" / "*.obj")], exclude=tmp_path / "sub")
    assert [p.name for p in got] == ["a.obj"]


def test_local_cluster_bad_input_in_index(inputs, tmp_path, capsys):
    """The CLI on a local cluster of 2 workers: 8 inputs, the bad one an error line, the other 7 complete."""
    out = tmp_path / "out"
    assert main(["batch", str(inputs), "-o", str(out), "--jobs", "2", *FAST]) == 2  # 2: some input failed
    rows = read_index(out)
    assert len(rows) == 8 and len({r["output"] for r in rows}) == 8
    bad = [r for r in rows if r["status"] == "error"]
    assert [r["output"] for r in bad] == ["bad"] and "bad.obj" in bad[0]["error"] and "\n" not in bad[0]["error"]
    for r in rows:
        assert set(r) >= {"input", "output", "status", "error", "parts", "seconds", "peak_memory_mb"}
        assert r["seconds"] >= 0 and r["peak_memory_mb"] > 10
        folder = out / r["output"]
        if r["status"] == "ok":
            assert is_complete(folder) and r["parts"] >= 1 and r["error"] is None
            n = len(trimesh.load(r["input"], process=False).vertices)
            assert len((folder / "labels.txt").read_text().split()) == n
            assert not [p for p in folder.iterdir() if p.name.startswith(".")]
        else:
            assert not folder.exists() or not (folder / "summary.json").exists()
    err = capsys.readouterr().err
    assert "[8/8]" in err and "7 done, 1 failed" in err and "remaining" in err and "Traceback" not in err
    assert "left" in err  # the estimate of the time left (each task takes over a second)


def test_api_returns_rows(reference, good):
    out, rows = reference
    assert [r["input"] for r in rows] == [str(p.resolve()) for p in good]  # input order
    assert [r["output"] for r in rows] == [p.stem for p in good]
    assert all(r["status"] == "ok" and not r["resumed"] and is_complete(out / r["output"]) for r in rows)
    assert sorted(r["output"] for r in read_index(out)) == sorted(r["output"] for r in rows)


def test_interrupted_and_resumed_equals_uninterrupted(reference, good, client, tmp_path):
    """A batch stopped (Ctrl-C) after some results and resumed ends with the same files as the uninterrupted one."""
    ref, _ = reference
    out = tmp_path / "out"
    # Ctrl-C as in a terminal, even where the tests run with SIGINT ignored (a background job of a
    # non-interactive shell passes SIG_IGN on, and Python then installs no KeyboardInterrupt)
    cmd = PY + ["import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                "from modalparts.batch import main; sys.exit(main(sys.argv[1:]))",
                "batch", *map(str, good), "-o", str(out), "--jobs", "2", *FAST]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "index.jsonl").exists() and len(read_index(out)) >= 2:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    # the complete folders: those in the index, and one whose line the stop may have cut off
    done = [p.stem for p in good if is_complete(out / p.stem)]
    assert set(r["output"] for r in read_index(out)) <= set(done)
    assert 2 <= len(done) < len(good) and "--resume" in err
    # a write cut short by a killed worker: files without summary.json, and the staging folder
    todo = sorted(set(p.stem for p in good) - set(done))[0]
    (out / todo).mkdir(exist_ok=True)
    (out / todo / "labels.txt").write_text("0\n")
    (out / todo / ".modalparts-cut").mkdir(exist_ok=True)
    stamps = {n: (out / n / "summary.json").stat().st_mtime_ns for n in done}

    rows = batch([str(p) for p in good], out, client=client, resume=True, **OPTS)
    assert all(r["status"] == "ok" for r in rows)
    assert sorted(r["output"] for r in rows if r["resumed"]) == sorted(done)
    assert {n: (out / n / "summary.json").stat().st_mtime_ns for n in done} == stamps  # not decomposed again
    assert sorted(r["output"] for r in read_index(out)) == sorted(p.stem for p in good)
    for p in good:
        a, b = out / p.stem, ref / p.stem
        assert sorted(f.name for f in a.iterdir()) == sorted(f.name for f in b.iterdir())
        for name in ("labels.txt", "faces.seg", "skeleton.json"):
            assert (a / name).read_bytes() == (b / name).read_bytes(), (p.stem, name)


def test_resume_with_other_options_is_refused(reference, good, capsys):
    out, _ = reference
    assert main(["-q", "batch", *map(str, good), "-o", str(out), "--resume", "--modes", "21", "--max-points", "400",
                 "--no-preview"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "other options" in err


def test_timeout_is_an_error_line(good, client, tmp_path):
    rows = batch([str(good[0])], tmp_path, client=client, timeout=0.05, **OPTS)
    assert rows[0]["status"] == "error" and "timed out after 0.05 s" in rows[0]["error"]
    assert not (tmp_path / good[0].stem / "summary.json").exists()
    # the worker goes on: the next task is its own
    assert batch([str(good[1])], tmp_path, client=client, timeout=60, **OPTS)[0]["status"] == "ok"


@pytest.mark.parametrize("args, message", [
    (["{tmp}/nothing/*.obj"], "no inputs found"),
    (["{good}", "--scheduler", "tcp://127.0.0.1:9"], "no Dask scheduler reachable"),
    (["{good}", "--scheduler", "{tmp}/missing.json"], "no such scheduler file"),
    (["{good}", "--memory-limit", "lots"], "expected a size"),
    (["{good}", "--jobs", "0"], "positive integer"),
])
def test_bad_command_one_line_exit_2(good, tmp_path, capsys, args, message):
    argv = ["batch", *[a.format(tmp=tmp_path, good=good[0]) for a in args], "-o", str(tmp_path / "o")]
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in lines if "error" in line]
    assert len(errors) == 1 and message in errors[0] and errors[0] == lines[-1], lines
    assert not (tmp_path / "o").exists()


def _wait_for(predicate, seconds, what):
    deadline = time.monotonic() + seconds
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def test_external_scheduler_worker_killed(good, tmp_path):
    """A real scheduler and two workers on 127.0.0.1; one worker is killed (SIGKILL) while it runs a task,
    which is then run on the other: every input completes."""
    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)], **quiet)]
    try:
        _wait_for(sched_file.exists, 60, "the scheduler file")
        workers = {}
        for name in ("w0", "w1"):
            workers[name] = subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file", str(sched_file),
                 "--nthreads", "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--name", name], **quiet)
            procs.append(workers[name])
        killed = {}
        with Client(scheduler_file=str(sched_file), timeout=30) as watch:
            watch.wait_for_workers(2, timeout=60)
            names = {a: w["name"] for a, w in watch.scheduler_info()["workers"].items()}

            def kill_first_busy():  # SIGKILL the first worker seen running one of the batch's tasks
                deadline = time.monotonic() + 60
                while time.monotonic() < deadline and not killed:
                    busy = [a for a, keys in watch.processing().items()
                            if any(str(k).startswith("modalparts-") for k in keys)]
                    if busy:
                        time.sleep(0.2)  # well inside the task (each takes over a second)
                        keys = watch.processing().get(busy[0], ())
                        running = [str(k)[len("modalparts-"):].rsplit("-", 1)[0] for k in keys]
                        workers[names[busy[0]]].send_signal(signal.SIGKILL)
                        killed[busy[0]] = running
                    time.sleep(0.02)

            killer = threading.Thread(target=kill_first_busy, daemon=True)
            killer.start()
            out = tmp_path / "out"
            assert main(["-q", "batch", *map(str, good), "-o", str(out), "--scheduler", str(sched_file), *FAST]) == 0
            killer.join(5)
        assert killed, "no worker was killed"
        (addr, running), = killed.items()
        assert [n for n, p in workers.items() if p.poll() is not None] == [names[addr]]
        rows = read_index(out)
        assert len(rows) == len(good) and all(r["status"] == "ok" for r in rows)
        assert all(is_complete(out / p.stem) for p in good)
        # the tasks the killed worker was running were run again by the other one
        assert running and all(r["worker"] != addr for r in rows if r["output"] in running)
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                p.kill()
            p.wait(10)


class DieOn(WorkerPlugin):
    """When its worker starts a task of the input named `stem`: writes the worker's address to a file in
    `log`, then ends the process at once (``how="exit"``: os._exit, as the kernel's OOM killer would) or
    takes memory until its nanny ends it (``how="memory"``; after 4 GB the task goes on, and fails on its input)."""

    def __init__(self, stem, log, how="exit"):
        self.prefix, self.log, self.how = f"modalparts-{stem}-", str(log), how

    def setup(self, worker):
        self.worker = worker

    def transition(self, key, start, finish, **kwargs):
        if finish != "executing" or not str(key).startswith(self.prefix):
            return
        Path(self.log, f"died-{os.getpid()}").write_text(self.worker.address)
        if self.how == "exit":
            os._exit(1)
        hog = []
        for _ in range(200):
            hog.append(np.ones(2**21))  # 16 MB, touched
            time.sleep(0.01)


def test_worker_dying_twice_is_an_error_line(good, tmp_path, caplog):
    """batch's own local cluster (local_client): a task whose worker dies is run once more on another worker;
    when that one dies too, the input is an error line of one line and the other inputs complete."""
    doomed = tmp_path / "in" / "doomed.obj"
    doomed.parent.mkdir()
    doomed.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")  # the smallest input: its task runs last
    deaths = tmp_path / "deaths"
    deaths.mkdir()
    out = tmp_path / "out"
    with local_client(jobs=2) as client:
        client.register_plugin(DieOn("doomed", deaths), name="die-on-doomed")
        with caplog.at_level(logging.INFO, logger="modalparts.batch"):
            rows = batch([*map(str, good[:3]), str(doomed)], out, client=client, **OPTS)
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "error"]
    assert rows[3]["output"] == "doomed" and rows[3]["error"].startswith("its worker died 2 times")
    assert "\n" not in rows[3]["error"]
    # two deaths, on two different workers (a restarted worker has a new address)
    died = [p.read_text() for p in deaths.iterdir()]
    assert len(died) == 2 and len(set(died)) == 2
    assert {r["output"]: r["status"] for r in read_index(out)} == {**{p.stem: "ok" for p in good[:3]},
                                                                   "doomed": "error"}
    assert all(is_complete(out / p.stem) for p in good[:3]) and not (out / "doomed" / "summary.json").exists()
    assert "doomed: error: its worker died 2 times" in caplog.text and "3 done, 1 failed" in caplog.text


def test_cli_local_cluster_memory_limit(good, tmp_path, monkeypatch, capsys):
    """--jobs and --memory-limit make the local cluster (single-threaded workers, the cores' BLAS threads, a dying
    worker's task run once more); a worker over its memory limit is ended by its nanny, twice for the
    same input, which is then an error line; the other input completes."""
    import dask
    import distributed

    made = {}

    class Recording(distributed.LocalCluster):
        def __init__(self, **kw):
            made.update(kw, config={k: dask.config.get(k) for k in ("distributed.scheduler.allowed-failures",
                                                                   "distributed.nanny.pre-spawn-environ",
                                                                   "distributed.worker.profile.enabled")})
            super().__init__(**kw)

    class RecordingClient(distributed.Client):
        # the batch's own client records and plugs in: a second client on the cluster, closed before the
        # batch's opens, once left the cluster's events on a stopped loop ("bound to a different event loop")
        def __init__(self, cluster, **kw):
            super().__init__(cluster, **kw)
            made["limits"] = [w["memory_limit"] for w in self.scheduler_info()["workers"].values()]
            self.register_plugin(DieOn("hog", tmp_path, how="memory"), name="hog")

    monkeypatch.setattr(distributed, "LocalCluster", Recording)
    monkeypatch.setattr(distributed, "Client", RecordingClient)
    hog = tmp_path / "hog.obj"
    hog.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    out = tmp_path / "out"
    assert main(["batch", str(good[0]), str(hog), "-o", str(out), "--jobs", "2", "--memory-limit", "800MB",
                 "--timeout", "300", *FAST]) == 2
    assert made["n_workers"] == 2 and made["threads_per_worker"] == 1 and made["processes"]
    assert made["memory_limit"] == 800e6 and made["limits"] == [800e6, 800e6]
    assert made["config"]["distributed.scheduler.allowed-failures"] == 1
    assert made["config"]["distributed.worker.profile.enabled"] is False  # no sampling of the tasks' stacks
    from modalparts.batch import _cores

    # the cores shared out: two workers of one BLAS thread on two cores
    assert made["config"]["distributed.nanny.pre-spawn-environ"]["OPENBLAS_NUM_THREADS"] == max(1, _cores() // 2)
    rows = {r["output"]: r for r in read_index(out)}
    assert rows[good[0].stem]["status"] == "ok" and is_complete(out / good[0].stem)
    assert rows["hog"]["status"] == "error" and rows["hog"]["error"].startswith("its worker died 2 times")
    assert len(list(tmp_path.glob("died-*"))) == 2
    err = capsys.readouterr().err
    assert "1 done, 1 failed" in err and "Traceback" not in err


def test_dashboard_address_is_printed(good, client, tmp_path, monkeypatch, caplog):
    """The dashboard's address is logged when the scheduler serves one (this machine may lack bokeh:
    the scheduler's answer is stubbed)."""
    info = client.scheduler_info()
    monkeypatch.setattr(type(client), "scheduler_info",
                        lambda self, **kw: {**info, "services": {**info.get("services", {}), "dashboard": 8787}})
    monkeypatch.setattr(type(client), "dashboard_link", property(lambda self: "http://127.0.0.1:8787/status"))
    with caplog.at_level(logging.INFO, logger="modalparts.batch"):
        assert batch([str(good[0])], tmp_path, client=client, **OPTS)[0]["status"] == "ok"
    assert "Dask dashboard at http://127.0.0.1:8787/status" in caplog.text


def test_progress_bar_redraws_one_line_and_prints_errors_above():
    """On a terminal the per-input lines become one bar redrawn in place; an error and other lines
    are printed above it, and the bar ends with its own line when the last input finishes."""
    import io

    from modalparts.cli import ProgressBar

    stream = io.StringIO()
    logger = logging.getLogger("modalparts.test-progress")
    handler = ProgressBar(stream)
    handler.setFormatter(logging.Formatter("modalparts: %(message)s"))
    logger.handlers[:], logger.propagate = [handler], False
    logger.setLevel(logging.INFO)

    def step(k, failed, ok, eta=""):
        logger.info("[%d/3] row", k, extra={"progress": {"finished": k, "total": 3, "failed": failed, "ok": ok,
                                                         "eta": eta}})

    step(1, 0, True, "about 8 s left")
    assert "modalparts: [1/3]" not in stream.getvalue()  # an ok input: only the bar
    assert stream.getvalue().endswith("] 1/3 | done 1, failed 0, remaining 2, about 8 s left")
    step(2, 1, False)
    lines = stream.getvalue().split("\r\x1b[K")
    assert lines[-1].startswith("modalparts: [2/3] row\n[") and "done 1, failed 1, remaining 1" in lines[-1]
    logger.warning("a warning")
    assert stream.getvalue().split("\r\x1b[K")[-1].startswith("modalparts: a warning\n[")  # above, bar redrawn
    step(3, 1, True)
    assert stream.getvalue().endswith("[" + "#" * ProgressBar.WIDTH + "] 3/3 | done 2, failed 1, remaining 0\n")
    logger.info("batch: 2 done")
    assert stream.getvalue().endswith("\r\x1b[Kmodalparts: batch: 2 done\n")  # no bar left behind
