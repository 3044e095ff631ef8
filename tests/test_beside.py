"""Work in a forked child (modalparts.beside): the same value, exceptions and log as in-process."""

import logging
import os

import numpy as np
import pytest
from tests.shapes import capsule_chain

from modalparts import Shape, beside, decompose
from modalparts.beside import Beside, can_fork

needs_fork = pytest.mark.skipif(not can_fork(), reason="no fork here (one core, no os.fork or other threads)")


def _work(x):
    logging.getLogger("modalparts.test").info("working on %d", x)
    return {"pid": os.getpid(), "value": np.arange(x)}


@needs_fork
def test_the_child_returns_its_value_and_its_log(caplog):
    with caplog.at_level(logging.INFO, logger="modalparts"):
        job = Beside(lambda: _work(5))
        assert job.forked
        logging.getLogger("modalparts.test").info("the parent goes on")
        out = job.result()
    assert out["pid"] != os.getpid() and np.array_equal(out["value"], np.arange(5))
    # the child's record is handled when the result is taken, after the parent's own
    assert [r.getMessage() for r in caplog.records if r.name == "modalparts.test"] == ["the parent goes on",
                                                                                       "working on 5"]


@needs_fork
def test_the_child_s_exception_is_raised_by_result():
    def fails():
        raise ValueError("bad part")

    job = Beside(fails)
    with pytest.raises(ValueError, match="bad part"):
        job.result()


def test_switched_off_it_runs_in_process(monkeypatch):
    monkeypatch.setattr(beside, "ENABLED", False)
    job = Beside(lambda: _work(3))
    assert not job.forked and job.result()["pid"] == os.getpid()


@needs_fork
def test_a_decomposition_is_the_same_forked_or_not(monkeypatch):
    """The automatic count merges its second and third starts in a child: the same parts, tree and
    log as merging all three in-process."""
    p, f, _ = capsule_chain(3)
    forked = decompose(Shape(p, f), n_modes=30, rigging=False)
    monkeypatch.setattr(beside, "ENABLED", False)
    alone = decompose(Shape(p, f), n_modes=30, rigging=False)
    assert np.array_equal(forked.labels, alone.labels)
    # the same tree; P to rounding (BLAS kernels round by the alignment of their arrays, which
    # differs between any two runs in one process, forked or not)
    strip = [{k: v for k, v in node.items() if k != "p"} for node in forked.hierarchy]
    assert strip == [{k: v for k, v in node.items() if k != "p"} for node in alone.hierarchy]
    for x, y in zip(forked.hierarchy, alone.hierarchy, strict=True):
        assert (x["p"] is None) == (y["p"] is None) and (x["p"] is None or np.isclose(x["p"], y["p"], rtol=1e-6))
    assert np.array_equal(forked.clustering.labels, alone.clustering.labels)
