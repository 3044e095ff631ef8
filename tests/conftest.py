import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))  # the tests' own shape builders

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def data_dir():
    if not DATA.exists():
        pytest.skip(f"shared data not found at {DATA}")
    return DATA


@pytest.fixture(scope="session")
def chain4():
    """A 4-segment capsule chain, its true segments and its decomposition with the rig (shared by the
    weights and skeleton tests)."""
    from modalparts import Shape, decompose

    from shapes import capsule_chain

    p, f, lab = capsule_chain(4)
    return p, f, lab, decompose(Shape(p, f), n_parts=4, n_modes=60)


@pytest.fixture(scope="session")
def tube_file(tmp_path_factory):
    """A 3-segment capsule chain as an OBJ file (read only: a test that changes it copies it)."""
    import trimesh

    from shapes import capsule_chain

    p, f, _ = capsule_chain(3)
    path = tmp_path_factory.mktemp("in") / "tube.obj"
    trimesh.Trimesh(p, f, process=False).export(path)
    return path


def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", default=False,
                     help="run ten times as many random cases of the fuzzed corpus (tests/test_fuzz.py)")
