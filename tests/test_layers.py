"""The package's import graph runs in layers, with no cycle (docs/DESIGN.md, "Architecture"), no
function is longer than 80 lines, the README stays short and no file holds a machine's own path.

Every relative import of every module (those inside functions too) must point to a room of a
lower layer or to the module's own room; a room is a subpackage (``analysis``, ``segmentation``,
``rigging``, ``evaluation``, ``export``) or a top-level module.
"""

import ast
import re
from pathlib import Path

import modalparts

PACKAGE = Path(modalparts.__file__).parent

#: lowest first; rooms of one layer do not import each other
LAYERS = (
    ("errors", "beside"),
    ("readers",),
    ("shape",),
    ("analysis", "evaluation"),
    ("segmentation", "arguments"),
    ("rigging",),
    ("result",),
    ("pipeline",),
    ("export",),
    ("render",),
    ("outputs",),
    ("batch",),
    ("cli",),
    ("__main__",),
)
LEVEL = {room: k for k, rooms in enumerate(LAYERS) for room in rooms}


def _room(parts: list[str]) -> str:
    return parts[1] if len(parts) > 1 else "modalparts"


def import_arrows() -> set[tuple[str, str]]:
    """``(from room, to room)`` of every relative import between two rooms of the package."""
    arrows = set()
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        package = parts[:-1]  # an __init__'s package is its folder, as a module's is
        here = _room(parts[:-1] if parts[-1] == "__init__" else parts)
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom) or not node.level:
                continue
            target = package[:len(package) - node.level + 1] + (node.module.split(".") if node.module else [])
            if node.module is None and len(target) == 1:  # `from . import __version__`
                continue
            there = _room(target)
            if there != here:
                arrows.add((here, there))
    return arrows


def test_every_room_has_a_layer():
    rooms = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.suffix == ".py" and p.stem != "__init__") or (p.is_dir() and (p / "__init__.py").exists())}
    assert rooms == set(LEVEL)


def test_imports_point_down():
    upward = sorted((a, b) for a, b in import_arrows() if a != "modalparts" and LEVEL[a] <= LEVEL[b])
    assert upward == []


def test_the_check_sees_an_upward_import(tmp_path, monkeypatch):
    # the test above can fail: a stage module importing the pipeline is caught
    fake = tmp_path / "modalparts"
    (fake / "analysis").mkdir(parents=True)
    (fake / "__init__.py").write_text("")
    (fake / "analysis" / "__init__.py").write_text("")
    (fake / "analysis" / "modes.py").write_text("def f():\n    from ..pipeline import decompose\n")
    (fake / "pipeline.py").write_text("from .analysis.modes import f\n")
    monkeypatch.setitem(globals(), "PACKAGE", fake)
    assert import_arrows() == {("analysis", "pipeline"), ("pipeline", "analysis")}


def test_no_function_longer_than_80_lines():
    long = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 80:
                long.append(f"{path.relative_to(PACKAGE)}:{node.name}")
    assert long == []


REPO = Path(__file__).resolve().parents[1]


def test_readme_is_short():
    assert (REPO / "README.md").stat().st_size < 8000


def test_no_machine_paths_in_the_repository():
    """Paths under a machine's own folders (a home, /work, /tmp ...) hold on that machine only; the
    docs and benchmarks speak of paths relative to the repository."""
    pattern = re.compile(r"(?<![\w.])/(?:work|home|root|tmp|mnt|Users)/")
    found = []
    for folder in ("src", "tests", "benchmarks", "docs", ".ci"):
        for path in (REPO / folder).rglob("*"):
            if path.is_file() and path.suffix in {".py", ".md", ".txt", ".json", ".toml", ""}:
                text = path.read_text(errors="replace")
                found += [f"{path.relative_to(REPO)}: {m.group(0)}" for m in pattern.finditer(text)]
    text = (REPO / "README.md").read_text()
    found += [f"README.md: {m.group(0)}" for m in pattern.finditer(text)]
    assert found == []
