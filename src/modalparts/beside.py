"""Work beside the main process: one function run in a forked child on another core.

The merges of the automatic count's three starts are independent and hold the GIL, so
threads do not overlap them; a forked child shares every array without copying or pickling
them and sends back only its (small) result. Used only where it is safe and pays: Linux's
fork, at least two usable cores, and no other thread in the process (a fork beside threads
can copy a lock some thread holds; batch and Dask workers run threads, so they run the
function in-process). The child's log records are sent back and handled in the parent
when the result is taken, so the log reads as a sequential run's.
"""

from __future__ import annotations

import logging
import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable

__all__ = ["Beside", "ENABLED"]

#: switch forking off (tests compare both ways; the results are the same)
ENABLED = True


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def can_fork() -> bool:
    """Whether :class:`Beside` forks here: Linux (macOS's system libraries are not safe to use in a
    forked child), two cores or more, no other thread."""
    return (ENABLED and sys.platform.startswith("linux") and hasattr(os, "fork") and _cores() >= 2
            and threading.active_count() == 1)


class _Capture(logging.Handler):
    """Keeps the records of the child's package loggers, formatted, to send to the parent."""

    def __init__(self):
        super().__init__()
        self.records = []

    def emit(self, record):
        record.msg, record.args, record.exc_info, record.exc_text = record.getMessage(), None, None, None
        self.records.append(record)


class Beside:
    """``fn()`` started in a forked child now, its value taken by :meth:`result`; where
    :func:`can_fork` says no, :meth:`result` calls ``fn()`` itself. An exception raised by
    ``fn`` is raised by :meth:`result`; a child that dies without answering (killed) is
    replaced by calling ``fn()`` in-process."""

    def __init__(self, fn: Callable[[], object]):
        self._fn, self._pid, self._fd = fn, None, None
        if not can_fork():
            return
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never return into the parent's code
            try:
                os.close(r)
                _run_child(fn, w)
            finally:
                os._exit(0)
        os.close(w)
        self._pid, self._fd = pid, r

    @property
    def forked(self) -> bool:
        return self._pid is not None

    def result(self):
        if self._pid is None:
            return self._fn()
        data = None
        try:
            fd, self._fd = self._fd, None
            with os.fdopen(fd, "rb") as fh:
                data = fh.read()
        finally:
            self._reap(stop=data is None)
        if not data:
            return self._fn()
        ok, value, records = pickle.loads(data)
        for record in records:
            logging.getLogger(record.name).handle(record)
        if not ok:
            raise value
        return value

    def _reap(self, *, stop: bool):
        """Wait for the child; with `stop`, kill it first (its answer will not be read)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if stop:
            os.kill(self._pid, signal.SIGKILL)
        os.waitpid(self._pid, 0)
        self._pid = None

    def __del__(self):  # a result never taken: do not leave the child behind
        if getattr(self, "_pid", None) is not None:
            try:
                self._reap(stop=True)
            except OSError:
                pass


def _run_child(fn, w: int) -> None:
    """In the child: run `fn` with the package's log records captured, and write
    ``(ok, value or exception, records)`` to the pipe `w`."""
    logger = logging.getLogger(__name__.split(".")[0])
    capture = _Capture()
    logger.handlers, logger.propagate = [capture], False
    try:
        out = (True, fn(), capture.records)
    except BaseException as exc:  # noqa: BLE001 - every outcome goes back to the parent
        out = (False, exc, capture.records)
    try:
        data = pickle.dumps(out)
    except Exception as exc:  # noqa: BLE001
        data = pickle.dumps((False, RuntimeError(f"the forked work's result could not be sent: {exc!r}"), []))
    with os.fdopen(w, "wb") as fh:
        fh.write(data)
