"""Batch decomposition on Dask: ``modalparts batch INPUT... -o OUTROOT`` and :func:`batch`.

Every input is one task, decomposed and written by a worker exactly as ``modalparts decompose``
writes one result (:func:`modalparts.outputs.write_outputs`: a folder is complete, with its
summary.json, or has none), so workers share nothing but the file system. By default the tasks
run on a local cluster of worker processes (one thread each, the cores shared out as BLAS threads); with
``scheduler=`` on an existing Dask scheduler, whose workers must see the inputs and OUTROOT at the
same paths and run the same modalparts version (checked per task).

OUTROOT holds one folder per input (its stem; ``-2``, ``-3`` ... for later inputs of the same stem,
in input order), ``index.jsonl`` (one line per input as it finishes) and ``batch.json`` (the
inputs' folders and the options, so that ``resume`` never takes a folder of another input or of
other options for done). Faults: a bad input is an ``error`` line; a task whose worker dies
(killed, over its memory limit) is run again on another worker once (the local cluster's
``allowed-failures`` is 1; an existing scheduler uses its own), then is an ``error`` line; a task
over its time limit is stopped and is an ``error`` line.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import json
import logging
import os
import shutil
import socket
import sys
import threading
import time
import uuid
from contextlib import contextmanager
from pathlib import Path

from .errors import InputError, ModalPartsError

__all__ = ["batch", "local_client", "expand_inputs", "folder_names", "is_complete", "add_parser", "run", "main"]

log = logging.getLogger("modalparts.batch")

INDEX, MANIFEST = "index.jsonl", "batch.json"
# decompose's command-line names that differ from its keywords
_RENAMED = {"modes": "n_modes", "parts": "n_parts", "neighborhood": "neighborhood_kind", "seed": "rng"}


# ------------------------------------------------------------------ inputs and folders

def _formats() -> tuple[str, ...]:
    from .shape import MESH_FORMATS, POINT_FORMATS

    return tuple(sorted(set(MESH_FORMATS) | set(POINT_FORMATS)))


def _is_result(path: Path) -> bool:
    """Whether `path` is a file of a modalparts result folder: one of its files' names beside the
    summary.json that lists it (a pattern such as ``'scans/**/*.ply'`` also meets the parts.ply of
    the results written beside the scans)."""
    from .outputs import RESULT_FILES

    summary = path.parent / "summary.json"
    if path.name not in RESULT_FILES or not summary.is_file():
        return False
    try:
        return path.name in json.loads(summary.read_text()).get("files", ())
    except (OSError, ValueError, AttributeError):
        return False


def expand_inputs(items, exclude=None) -> list[Path]:
    """The input files named by `items` (files, folders, glob patterns, ``@list.txt`` files of
    such entries, one a line, relative to the list's folder), absolute, in the order given (a
    folder's or pattern's files sorted), each once. A folder gives its files of a known format; a
    named file that does not exist is kept (its task reports it); files that a folder or a pattern
    finds under `exclude` (OUTROOT) are left out, named ones are not."""
    formats = _formats()
    exclude = Path(exclude).resolve() if exclude is not None else None
    found: list[Path] = []
    named: set[Path] = set()  # given by name, not found in a folder or by a pattern: never left out

    def add(entry: str, base: Path) -> None:
        path = base / os.path.expanduser(entry)
        if any(c in entry for c in "*?["):
            matches = sorted(glob.glob(str(path), recursive=True))
            if not matches:  # said once more at the end if no input is left
                log.info("no file matches %s", entry)
            for m in matches:
                add_path(Path(m), pattern=True)
        else:
            add_path(path, pattern=False)

    def add_path(path: Path, pattern: bool) -> None:
        if path.is_dir():
            if _is_result(path / "summary.json"):
                raise InputError(f"{path} is a modalparts result folder (its summary.json), not inputs: give the "
                                 "file it was made from")
            found.extend(sorted(p for p in path.iterdir()
                                if p.is_file() and not p.name.startswith(".") and p.suffix.lower() in formats))
        elif pattern and _is_result(path):
            log.info("skipped %s: an output of an earlier result", path)
        elif path.is_file() or not pattern:
            found.append(path)
            if not pattern:
                named.add(path.resolve())

    for item in items:
        item = str(item)
        if item.startswith("@"):
            listing = Path(item[1:]).expanduser()
            try:
                lines = listing.read_text().splitlines()
            except OSError as exc:
                raise InputError(f"cannot read the list {listing}: {exc.strerror or exc}") from None
            for line in lines:
                if line.strip() and not line.lstrip().startswith("#"):
                    add(line.strip(), listing.resolve().parent)
        else:
            add(item, Path.cwd())
    seen, out = set(), []
    for p in found:
        p = p.resolve()
        if p in seen or (exclude is not None and p.is_relative_to(exclude) and p not in named):
            continue
        seen.add(p)
        out.append(p)
    return out


def folder_names(paths) -> list[str]:
    """One result folder name per input: its stem, and for a stem seen before (case aside, for
    case-insensitive file systems) the first free of ``stem-2``, ``stem-3`` ...; deterministic in
    the order of `paths`. Hidden names and OUTROOT's own files are avoided."""
    taken = {INDEX, MANIFEST}
    names = []
    for p in paths:
        stem = Path(p).stem or "input"
        stem = "_" + stem if stem.startswith(".") else stem
        name, n = stem, 1
        while name.lower() in taken:
            n += 1
            name = f"{stem}-{n}"
        taken.add(name.lower())
        names.append(name)
    return names


def _is_batch(manifest: Path) -> bool:
    """Whether `manifest` is a batch.json that :func:`batch` wrote."""
    try:
        value = json.loads(manifest.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(value, dict) and {"version", "options", "inputs"} <= value.keys()


def is_complete(folder) -> bool:
    """A result folder as ``decompose`` leaves it: summary.json (moved in last) present and
    readable, with every file it lists."""
    try:
        summary = json.loads((Path(folder) / "summary.json").read_text())
    except (OSError, ValueError):
        return False
    files = summary.get("files") if isinstance(summary, dict) else None
    if not files or not all(isinstance(f, str) and (Path(folder) / f).is_file() for f in files):
        return False
    try:  # a labels.txt cut short since: not complete
        return (Path(folder) / "labels.txt").read_bytes().count(b"\n") == summary.get("n_points")
    except OSError:
        return False


# ------------------------------------------------------------------ the task (runs on a worker)

class TaskTimeout(BaseException):
    """Raised into a task's thread at its time limit (a BaseException: no ``except Exception``
    of the pipeline swallows it)."""


@contextmanager
def _time_limit(seconds):
    """Raise :class:`TaskTimeout` in this thread after `seconds`: at its next Python step, so a long
    call into compiled code ends first. An exception not yet delivered when the block ends is
    withdrawn."""
    if not seconds:
        yield
        return
    tid, lock, state = threading.get_ident(), threading.Lock(), {"done": False, "fired": False}
    set_exc = ctypes.pythonapi.PyThreadState_SetAsyncExc

    def fire():
        with lock:
            if not state["done"]:
                state["fired"] = True
                set_exc(ctypes.c_ulong(tid), ctypes.py_object(TaskTimeout))

    timer = threading.Timer(seconds, fire)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        with lock:
            state["done"] = True
            if state["fired"]:
                set_exc(ctypes.c_ulong(tid), None)


def _reset_peak() -> None:
    """Reset the process's peak resident memory (Linux), so that the peak read after a task is its own."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def _peak_mb() -> float | None:
    """The process's peak resident memory in MB (since :func:`_reset_peak` on Linux, else since its start)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return round(int(line.split()[1]) / 1024, 1)
    except OSError:
        pass
    try:
        import resource

        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return round(peak / (2**20 if sys.platform == "darwin" else 1024), 1)
    except (ImportError, OSError):
        return None


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    if isinstance(exc, ModalPartsError):
        return text or type(exc).__name__
    if isinstance(exc, MemoryError):
        return "out of memory; try a smaller --max-points"
    if isinstance(exc, OSError) and exc.strerror:
        return f"{exc.strerror}: {exc.filename or ''}".rstrip(": ")
    return f"internal error: {type(exc).__name__}" + (f": {text}" if text else "")


def _row(input_path, name, *, status="ok", error=None, parts=None, seconds=None, peak=None, worker=None,
         resumed=False) -> dict:
    return {"input": str(input_path), "output": name, "status": status, "error": error, "parts": parts,
            "seconds": None if seconds is None else round(seconds, 3), "peak_memory_mb": peak, "worker": worker,
            "resumed": resumed}


def run_one(input_path: str, outroot: str, name: str, options: dict, *, preview: bool = True,
            timeout: float | None = None, version: str | None = None) -> dict:
    """Decompose one input into ``outroot/name`` as ``modalparts decompose`` does; its index row.
    Never raises for a bad input: the error is the row's."""
    from threadpoolctl import threadpool_limits

    from . import __version__
    from .outputs import RESULT_FILES, check_result_folder, earlier_result, write_outputs
    from .pipeline import decompose
    from .shape import load

    try:
        from distributed import get_worker

        worker = get_worker().address
    except (ImportError, ValueError):
        worker = None
    t = time.perf_counter()
    _reset_peak()
    row = {"parts": None}
    try:
        with _time_limit(timeout), threadpool_limits(limits=_blas_threads()):
            if version is not None and version != __version__:
                raise InputError(f"this worker runs modalparts {__version__}, the batch {version}")
            path, outdir = Path(input_path), Path(outroot) / name
            if not path.is_file():
                raise InputError(f"no such file: {path}")
            check_result_folder(outdir, [path])
            shape = load(path)
            loaded = time.perf_counter() - t
            dec = decompose(shape, **options)
            dec.timings["load"] = loaded
            outdir.mkdir(parents=True, exist_ok=True)
            cut = list(outdir.glob(".modalparts-*"))  # a write cut short by a worker's death: all ours
            for stale in cut:
                shutil.rmtree(stale, ignore_errors=True)
            for file in RESULT_FILES if cut and earlier_result(outdir) is None else ():
                (outdir / file).unlink(missing_ok=True)
            write_outputs(dec, outdir, preview=preview)
            row = {"parts": int(dec.n_parts)}
    except TaskTimeout:
        row = {"status": "error", "error": f"timed out after {timeout:g} s"}
    except Exception as exc:  # noqa: BLE001 - every failure is the input's row, in one line
        row = {"status": "error", "error": _one_line(exc)}
    return _row(input_path, name, seconds=time.perf_counter() - t, peak=_peak_mb(), worker=worker, **row)


# ------------------------------------------------------------------ the engine

def _probe(address: str) -> None:
    """Fail fast, in one line, when no scheduler listens at a tcp `address`."""
    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port

    try:
        scheme, loc = parse_address(address)
        if scheme not in ("tcp", "tls"):
            return
        host, port = parse_host_port(loc)
    except (ValueError, TypeError):
        raise InputError(f"not a scheduler address: {address!r} (e.g. tcp://host:8786, or a scheduler file)") from None
    try:
        socket.create_connection((host, port), timeout=5).close()
    except OSError as exc:
        raise InputError(f"no Dask scheduler reachable at {address}: {exc.strerror or exc}") from None


def _scheduler(scheduler: str) -> tuple[str, dict]:
    """The address and the ``Client`` keywords of `scheduler` (an address or a scheduler file),
    checked to be reachable."""
    file, kw = Path(scheduler), {}
    if file.is_file():
        try:
            address = json.loads(file.read_text())["address"]
        except (OSError, ValueError, KeyError, TypeError):
            raise InputError(f"{file} is not a Dask scheduler file") from None
        kw["scheduler_file"] = str(file)
    elif scheduler.endswith(".json"):
        raise InputError(f"no such scheduler file: {file}")
    else:
        address = kw["address"] = scheduler
    _probe(address)
    return address, kw


@contextmanager
def _engine(client, scheduler, jobs, memory_limit):
    """A Dask client: `client` as given, one of the scheduler at `scheduler` (an address or a
    scheduler file), or of a new local cluster of `jobs` single-threaded worker processes."""
    if client is not None:
        yield client
        return
    import warnings

    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        address, kw = _scheduler(scheduler)
        try:
            c = Client(timeout=15, **kw)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot connect to a Dask scheduler at {address}: {_one_line(exc)}") from None
        try:
            yield c
        finally:
            c.close()
        return
    # the cores a worker's own: two workers of one BLAS thread on two cores, one worker of two (a
    # decompose itself keeps one BLAS thread and forks stages onto its other core: docs/DESIGN.md)
    blas = max(1, _cores() // max(int(jobs), 1))
    environ = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}),
               "OMP_NUM_THREADS": blas, "OPENBLAS_NUM_THREADS": blas, "MKL_NUM_THREADS": blas}
    # Dask's 64 kB trim threshold hands every freed numpy temporary back to the system: a model
    # 6.5-7.5 s in a worker against 4.7-6.3 s with glibc's own (4.2-5.1 s in-process)
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    # the engine's own wake-ups kept off the cores the tasks need: no sampling profiler in the workers (every
    # 10 ms), the event loops' tick every second (was 20 ms), the system monitor every 5 s (docs/DESIGN.md,
    # "Many inputs on Dask")
    quiet = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
             "distributed.admin.system-monitor.interval": "5s"}
    with dask.config.set({"distributed.scheduler.allowed-failures": 1, "distributed.nanny.pre-spawn-environ": environ,
                          **quiet}), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. the dashboard's port taken: another is used
        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, memory_limit=memory_limit,
                               silence_logs=logging.CRITICAL)  # a worker's death is its input's index line
    try:
        c = Client(cluster)
        try:
            yield c
        finally:
            c.close()
    finally:
        cluster.close()


def local_client(jobs=None, memory_limit="auto"):
    """A context manager giving a ``distributed.Client`` of a local cluster set up as :func:`batch`'s
    own (`jobs` single-threaded worker processes, the cores shared out as their BLAS threads, a
    dying worker's task run once more), for several batches on one cluster."""
    return _engine(None, None, jobs or _cores(), memory_limit)


def _dashboard(client, local: bool) -> str | None:
    """The dashboard's address, if the scheduler serves one (a local one needs bokeh)."""
    import importlib.util

    if local and importlib.util.find_spec("bokeh") is None:
        return None
    try:
        if "dashboard" in client.scheduler_info().get("services", {}):
            return client.dashboard_link
    except Exception:  # noqa: BLE001 - the link is a courtesy
        pass
    return None


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    return f"{s // 60} min {s % 60:02d} s" if s < 3600 else f"{s // 3600} h {s % 3600 // 60:02d} min"


def _blas_threads() -> int:
    """The BLAS threads of a task: what the local cluster gave its worker (``OMP_NUM_THREADS``),
    else one (a worker of someone else's cluster shares its machine with its other threads)."""
    try:
        return max(1, int(os.environ.get("OMP_NUM_THREADS", "1")))
    except ValueError:
        return 1


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _check_options(options: dict) -> dict:
    """`options` checked as keywords of :func:`modalparts.decompose`, completed with its defaults."""
    import inspect

    from .pipeline import decompose

    defaults = {k: v.default for k, v in inspect.signature(decompose).parameters.items() if k != "shape"}
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise InputError(f"unknown decompose option(s): {', '.join(unknown)}; known: {', '.join(sorted(defaults))}")
    if options.get("stiffness") is not None:
        raise InputError("stiffness is per vertex of one shape: not for a batch")
    rng = options.get("rng", 0)
    if not isinstance(rng, int) or isinstance(rng, bool):
        raise InputError(f"rng (--seed) must be an integer in a batch, got {rng!r}")
    return {**defaults, **options}  # every keyword, so that equal runs compare equal however they were given


def _read_rows(path: Path) -> list[dict]:
    rows = []
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return rows
    for line in lines:
        try:
            rows.append(json.loads(line))
        except ValueError:  # a line cut short by a stop
            pass
    return rows


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def batch(inputs, out, *, client=None, scheduler=None, jobs=None, memory_limit="auto", resume=False,
          timeout=None, preview=True, **decompose_options) -> list[dict]:
    """Decompose every input (see :func:`expand_inputs`) into its folder under `out` on Dask.

    `client`: a ``distributed.Client`` to use (left open); else `scheduler` (an address or a
    scheduler file) or a local cluster of `jobs` worker processes (default: the cores) with
    `memory_limit` each (bytes or a string such as ``"4GB"``; ``"auto"`` shares the memory).
    `resume`: keep the complete folders that an earlier batch with the same options wrote for the
    same inputs. `timeout`: seconds per task. `preview`: write preview.png. The other keywords
    go to :func:`modalparts.decompose`. Returns the index rows in input order (also written, in
    the order they finish, to ``out/index.jsonl``); a row's status is ``"ok"`` or ``"error"``.
    """
    from . import __version__

    t0 = time.perf_counter()
    options = _check_options(decompose_options)
    if timeout is not None and not timeout > 0:
        raise InputError(f"timeout must be a positive number of seconds, got {timeout!r}")
    out = Path(out).resolve()
    paths = expand_inputs([inputs] if isinstance(inputs, (str, os.PathLike)) else inputs, exclude=out)
    if not paths:
        raise InputError("no inputs found")
    names = folder_names(paths)
    if scheduler and client is None:
        _scheduler(scheduler)  # before anything is written
    if out.exists() and not out.is_dir():
        raise InputError(f"{out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    config = json.loads(json.dumps({"version": __version__, "options": options, "preview": bool(preview)},
                                   sort_keys=True, default=str))
    manifest, index = out / MANIFEST, out / INDEX
    if (manifest.exists() or index.exists()) and not _is_batch(manifest):
        raise InputError(f"{out} holds {', '.join(p.name for p in (manifest, index) if p.exists())} that no batch "
                         "of modalparts wrote; choose another output folder")
    before = {}
    if resume and manifest.exists():
        try:
            earlier = json.loads(manifest.read_text())
            before = {name: inp for inp, name in earlier["inputs"]}
        except (OSError, ValueError, KeyError, TypeError):
            earlier = {}
        if {k: earlier.get(k) for k in config} != config:
            raise InputError(f"{out} holds a batch of other options or another modalparts version "
                             f"({manifest}): resume with its options, or write to another folder")
    _write_atomic(manifest, json.dumps({**config, "inputs": [[str(p), n] for p, n in zip(paths, names,
                                                                                        strict=True)]}, indent=1))
    rows: dict[str, dict] = {}
    if resume:
        old = {(r.get("input"), r.get("output")): r for r in _read_rows(index) if r.get("status") == "ok"}
        for p, name in zip(paths, names, strict=True):
            if before.get(name, str(p)) == str(p) and is_complete(out / name):
                r = old.get((str(p), name))
                if r is None:  # complete, but its line was lost with the stop
                    summary = json.loads((out / name / "summary.json").read_text())
                    r = _row(p, name, parts=summary.get("n_parts"), seconds=summary.get("timings", {}).get("total"))
                rows[name] = {**r, "resumed": True}
    _write_atomic(index, "".join(json.dumps(rows[n]) + "\n" for n in names if n in rows))
    todo = [(p, n) for p, n in zip(paths, names, strict=True) if n not in rows]
    log.info("batch: %d input(s)%s, %d to decompose", len(paths),
             f", {len(rows)} complete from before" if rows else "", len(todo))
    if todo:
        _run_tasks(todo, out, options, preview, timeout, __version__, rows, index,
                   client=client, scheduler=scheduler, jobs=jobs or _cores(), memory_limit=memory_limit)
    result = [rows[n] for n in names]
    done = sum(r["status"] == "ok" for r in result)
    log.info("batch: %d done, %d failed in %s; index %s", done, len(result) - done, _clock(time.perf_counter() - t0),
             index)
    return result


def _finished_row(future, path, name) -> dict:
    """The index row of a finished task: its own, or an error row when its worker died, the scheduler
    cancelled it or it could not run."""
    from concurrent.futures import CancelledError

    from distributed import KilledWorker

    try:
        return future.result()
    except KilledWorker as exc:
        return _row(path, name, status="error",
                    error=f"its worker died {exc.allowed_failures + 1} times (killed, or over its memory limit)")
    except CancelledError:
        return _row(path, name, status="error", error="cancelled on the scheduler")
    except Exception as exc:  # noqa: BLE001 - e.g. a worker without modalparts
        return _row(path, name, status="error", error=_one_line(exc))


def _log_progress(row: dict, finished: int, failed: int, total: int, elapsed: float) -> None:
    """The line of a finished input, with done / failed / remaining and the time left (the mean task so
    far times the inputs left); its ``progress`` is what :class:`modalparts.cli.ProgressBar` draws."""
    left = total - finished
    ahead = f"about {_clock(elapsed / finished * left)} left" if left and elapsed > 1 else ""
    what = f"ok, {row['parts']} parts" if row["status"] == "ok" else f"error: {row['error']}"
    log.info("[%d/%d] %s: %s, %.1f s | done %d, failed %d, remaining %d%s", finished, total, row["output"], what,
             row["seconds"] or 0.0, finished - failed, failed, left, ahead and f", {ahead}",
             extra={"progress": {"finished": finished, "total": total, "failed": failed, "ok": row["status"] == "ok",
                                 "eta": ahead}})


def _run_tasks(todo, out, options, preview, timeout, version, rows, index, *, client, scheduler, jobs,
               memory_limit) -> None:
    """Submit `todo`'s tasks; put each row in `rows` and append it to `index` as it finishes."""
    from distributed import as_completed

    # the largest inputs first, so that the last to finish are short
    sizes = [p.stat().st_size if p.is_file() else 0 for p, _ in todo]
    rank = {i: len(todo) - r for r, i in enumerate(sorted(range(len(todo)), key=lambda i: -sizes[i]))}
    token = uuid.uuid4().hex[:8]
    with _engine(client, scheduler, min(jobs, len(todo)), memory_limit) as c:
        link = _dashboard(c, local=client is None and not scheduler)
        if link:
            log.info("batch: Dask dashboard at %s", link)
        if not c.scheduler_info().get("workers"):
            log.warning("batch: the scheduler has no workers yet; the tasks wait for some")
        # no more tasks in flight than the workers have threads: a worker that dies takes only its own
        # running task with it (a task queued behind it would be counted as having killed it too)
        order = sorted(range(len(todo)), key=lambda i: -rank[i])
        futures, pending = {}, set()

        def submit_more(ac) -> None:
            room = max(sum(c.nthreads().values()), 1) - len(pending)
            while order and room > 0:
                i = order.pop(0)
                p, name = todo[i]
                f = c.submit(run_one, str(p), str(out), name, options, preview=preview, timeout=timeout,
                             version=version, key=f"modalparts-{name}-{token}", pure=False, priority=rank[i])
                futures[f] = (p, name)
                pending.add(f)
                ac.add(f)
                room -= 1

        ac = as_completed()
        submit_more(ac)
        failed, finished, t_start = 0, 0, time.perf_counter()
        try:
            with open(index, "a", encoding="utf-8") as fh:
                for f in ac:
                    pending.discard(f)
                    p, name = futures[f]
                    row = _finished_row(f, p, name)
                    f.release()
                    submit_more(ac)
                    rows[name] = row
                    fh.write(json.dumps(row) + "\n")
                    fh.flush()
                    finished += 1
                    failed += row["status"] != "ok"
                    _log_progress(row, finished, failed, len(todo), time.perf_counter() - t_start)
        except BaseException:
            c.cancel(list(futures))
            raise


# ------------------------------------------------------------------ command line

def _memory(text: str):
    if text.lower() in ("auto", "0", "none"):
        return "auto" if text.lower() == "auto" else 0
    from dask.utils import parse_bytes

    try:
        size = parse_bytes(text)
    except (ValueError, TypeError):
        size = -1
    if size < 0:
        raise argparse.ArgumentTypeError(f"expected a size such as 4GB, 'auto' or 0 (no limit), got {text!r}")
    return size


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``batch`` subcommand, with the options of ``decompose``, to `subparsers`."""
    from .arguments import add_decompose_options, positive_float, positive_int

    p = subparsers.add_parser(
        "batch", conflict_handler="resolve", help="decompose many inputs on Dask (local cores or a cluster)",
        description="Decompose every input into its own folder under OUTROOT, in parallel on Dask; "
                    "OUTROOT/index.jsonl gets one line per input as it finishes.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="mesh or point cloud files, folders (their files of a known format), glob patterns "
                        "(quoted; ** recurses), or @LIST.txt (one such entry a line)")
    add_decompose_options(p)
    p.add_argument("-o", "--output", metavar="OUTROOT", required=True,
                   help="folder of the results: one folder per input, index.jsonl, batch.json")
    p.add_argument("--jobs", type=positive_int, default=_cores(), metavar="N",
                   help="worker processes of the local cluster (default: the cores, %(default)s)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://host:port, or its scheduler file) instead of a local "
                        "cluster; its workers must see INPUT and OUTROOT at the same paths")
    p.add_argument("--resume", action="store_true",
                   help="keep the complete result folders of an earlier run of this batch, run the others")
    p.add_argument("--timeout", type=positive_float, metavar="SECONDS", help="time limit per input")
    p.add_argument("--memory-limit", type=_memory, default="auto", metavar="SIZE",
                   help="memory per local worker, e.g. 4GB (default auto: the memory shared by the cores; "
                        "0: none); a worker over it is restarted and its input tried once more")
    return p


def decompose_options(args) -> dict:
    """The keywords of :func:`modalparts.decompose` given by the parsed `args` of ``decompose``'s options."""
    import inspect

    from .pipeline import decompose

    known = set(inspect.signature(decompose).parameters) - {"shape"}
    opts = {}
    for dest, value in vars(args).items():
        key = _RENAMED.get(dest, dest)
        if key in known:
            opts[key] = value
    return opts


def run(args) -> int:
    """Run ``modalparts batch`` from the parsed `args`; 0 when every input succeeded, 2 when some
    failed (their lines in index.jsonl; as ``decompose`` of several inputs) or for a mistake of
    the command (one line on stderr)."""
    try:
        options = decompose_options(args)
        if options.pop("stiffness", None):
            raise InputError("--stiffness is per vertex of one input: not for a batch")
        if args.scheduler and (args.memory_limit != "auto"):
            log.warning("--memory-limit applies to the local cluster, not to --scheduler's workers")
        rows = batch(args.inputs, args.output, scheduler=args.scheduler, jobs=args.jobs,
                     memory_limit=args.memory_limit, resume=args.resume, timeout=args.timeout,
                     preview=not args.no_preview, **options)
    except ModalPartsError as exc:
        sys.stderr.write(f"modalparts: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("modalparts: interrupted; run again with --resume to go on\n")
        return 130
    except OSError as exc:
        sys.stderr.write(f"modalparts: error: {_one_line(exc)}\n")
        return 2
    failed = sum(r["status"] != "ok" for r in rows)
    if failed:
        log.warning("batch: %d of %d input(s) failed; their errors are in %s", failed, len(rows),
                    Path(args.output) / INDEX)
    return 2 if failed else 0


def main(argv=None) -> int:
    """``modalparts [-q|-v] batch ...`` on its own (until the main command line has it)."""
    from .arguments import Parser

    parser = Parser(prog="modalparts")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    parser.add_argument("-v", "--verbose", action="store_true", help="more detail on stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser, required=True)
    add_parser(sub)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, or a mistake already said in one line
        return exc.code if isinstance(exc.code, int) else 2
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("modalparts: %(message)s"))
    root = logging.getLogger("modalparts")
    saved = root.handlers[:], root.level, root.propagate
    root.handlers[:] = [handler]
    root.setLevel(logging.WARNING if args.quiet else logging.DEBUG if args.verbose else logging.INFO)
    root.propagate = False
    try:
        return run(args)
    finally:  # called in-process (tests, benchmarks): leave the logger as it was
        root.handlers[:], root.level, root.propagate = saved


# ``modalparts.batch`` is the function once the package is imported (it shadows this module's name):
# the command line's entry points ride along, so that ``modalparts.batch.main(argv)`` works either way
batch.add_parser, batch.run, batch.main = add_parser, run, main
