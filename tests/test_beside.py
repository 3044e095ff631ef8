"""Work in a forked child (modalparts.beside): the same value, exceptions and log as in-process.

The forking cases run in a fresh interpreter: an earlier test's threads (Dask's) stay alive in
this one, and beside a thread :class:`~modalparts.beside.Beside` rightly does not fork.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from modalparts import beside
from modalparts.beside import Beside

ROOT = Path(__file__).resolve().parents[1]
needs_fork = pytest.mark.skipif(not sys.platform.startswith("linux") or (os.cpu_count() or 1) < 2,
                                reason="forks on Linux with two cores or more")


def _fresh(code: str) -> tuple[str, str]:
    """Run `code` in a new interpreter (the repository on its path): its ``(stdout, stderr)``."""
    path = os.pathsep.join([str(ROOT), str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": path}, timeout=300)
    assert out.returncode == 0, out.stderr
    return out.stdout, out.stderr


@needs_fork
def test_the_child_returns_its_value_its_log_and_its_exception():
    out, _ = _fresh("""
        import logging, os
        from modalparts.beside import Beside, can_fork
        assert can_fork()
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
        def work():
            logging.getLogger("modalparts.test").info("child %s", "working")
            return os.getpid()
        job = Beside(work)
        logging.getLogger("modalparts.test").info("parent goes on")
        print(job.forked, job.result() != os.getpid())
        def fails():
            raise ValueError("bad part")
        try:
            Beside(fails).result()
        except ValueError as exc:
            print("raised", exc)
    """)
    assert out.splitlines() == ["True True", "raised bad part"]


@needs_fork
def test_the_child_s_log_is_handled_after_the_parent_s():
    _, err = _fresh("""
        import logging
        from modalparts.beside import Beside
        logging.basicConfig(level=logging.INFO, format="%(message)s")
        job = Beside(lambda: logging.getLogger("modalparts.test").info("from the child"))
        logging.getLogger("modalparts.test").info("from the parent")
        job.result()
    """)
    assert err.splitlines() == ["from the parent", "from the child"]


def test_switched_off_it_runs_in_process(monkeypatch):
    monkeypatch.setattr(beside, "ENABLED", False)
    job = Beside(os.getpid)
    assert not job.forked and job.result() == os.getpid()


@needs_fork
def test_a_decomposition_is_the_same_forked_or_not():
    """The modes above the clustering's are solved, and the automatic count's second and third
    starts merged, in children: the same modes, parts and tree as all in-process; P to rounding
    (BLAS kernels round by the alignment of their arrays, which differs between any two runs in
    one process, forked or not)."""
    out, _ = _fresh("""
        import numpy as np
        from modalparts import Shape, beside, decompose
        from modalparts.beside import can_fork
        from tests.shapes import capsule_chain
        assert can_fork()
        p, f, _ = capsule_chain(3)
        forked = decompose(Shape(p, f), n_modes=30, rigging=False)
        beside.ENABLED = False
        alone = decompose(Shape(p, f), n_modes=30, rigging=False)
        same = np.array_equal(forked.labels, alone.labels)
        # the modes beyond the clustering's are solved in a child while it clusters
        same &= np.allclose(forked.modes.vectors, alone.modes.vectors, atol=1e-10)
        strip = lambda tree: [{k: v for k, v in node.items() if k != "p"} for node in tree]
        same &= strip(forked.hierarchy) == strip(alone.hierarchy)
        for x, y in zip(forked.hierarchy, alone.hierarchy):
            same &= (x["p"] is None) == (y["p"] is None) and (x["p"] is None or np.isclose(x["p"], y["p"], rtol=1e-6))
        print(bool(same), forked.n_parts)
    """)
    assert out.split()[0] == "True"


@needs_fork
def test_the_rig_files_written_beside_the_others_are_those_written_in_process(tmp_path):
    """The rig's files are written in a child while the parent writes the others and the
    preview: the same folder, byte for byte, as all written in-process."""
    out, _ = _fresh(f"""
        from pathlib import Path
        from modalparts import Shape, beside, decompose, outputs
        from tests.shapes import capsule_chain
        forked = []
        class Spy(beside.Beside):
            def __init__(self, fn):
                super().__init__(fn)
                forked.append(self.forked)
        outputs.Beside = Spy
        p, f, _ = capsule_chain(2)
        dec = decompose(Shape(p, f), n_modes=20)
        outputs.write_outputs(dec, Path({str(tmp_path / "forked")!r}))
        beside.ENABLED = False
        outputs.write_outputs(dec, Path({str(tmp_path / "alone")!r}))
        print(forked)
    """)
    assert out.split() == ["[True,", "False]"]
    names = sorted(p.name for p in (tmp_path / "forked").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "alone").iterdir()) and "rig.txt" in names
    for name in ("weights.npy", "skeleton.json", "rig.glb", "skeleton.bvh", "rig.txt", "labels.txt"):
        assert (tmp_path / "forked" / name).read_bytes() == (tmp_path / "alone" / name).read_bytes(), name
