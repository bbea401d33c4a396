"""The package's data flows one way: a package imports only packages of its own or an earlier layer, so a
back-edge (the world calling the simulator, the solver reading the selector, the store using the run
tracker) fails here; and nothing under src/ imports one of the repository's scripts."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "flowr2a"
# Earlier first. Plain helpers and the planner registry (plain data) sit below everything.
LAYERS = (
    ("config_utils", "config_renames", "fingerprint", "file_io", "portable_paths", "planners"),
    ("world",),
    ("sim",),
    ("data",),
    ("flow",),
    ("models",),
    ("viz",),
    ("evaluation",),
    ("training",),
    ("tracking",),
    ("app",),
    ("search",),
    ("reports",),
    ("study",),
)
LAYER = {name: rank for rank, names in enumerate(LAYERS) for name in names}
SCRIPTS = {path.stem for path in ROOT.glob("*.py")}


def unit_of(path: Path, package: Path = PACKAGE) -> str:
    """The package (`world`) or top-level module (`planners`) a file of src/flowr2a belongs to."""
    return path.relative_to(package).with_suffix("").parts[0]


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in the file, at module level or inside a function."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
    return out


def package_imports(package: Path = PACKAGE) -> list[tuple[str, int, str, str]]:
    """(file, line, importing unit, imported unit) of every import of flowr2a.<unit> between units."""
    edges = []
    for path in sorted(package.rglob("*.py")):
        if path == package / "__init__.py":
            continue
        here = unit_of(path, package)
        for line, module in imported_modules(path):
            parts = module.split(".")
            if parts[0] == "flowr2a" and len(parts) > 1 and parts[1] != here:
                edges.append((str(path.relative_to(package.parents[1])), line, here, parts[1]))
    return edges


def test_every_unit_of_the_package_has_a_layer():
    units = {unit_of(path) for path in PACKAGE.rglob("*.py") if path != PACKAGE / "__init__.py"}
    assert units - set(LAYER) == set(), "add the new package or module to LAYERS"


def test_imports_go_from_later_layers_to_earlier_ones():
    back_edges = [
        f"{file}:{line}: {here} imports {there}"
        for file, line, here, there in package_imports()
        if LAYER[there] > LAYER[here]
    ]
    assert back_edges == []


def test_the_check_finds_a_lazy_back_edge(tmp_path):
    """A world module importing the simulator inside a function is reported (the check is not vacuous)."""
    fake = tmp_path / "src" / "flowr2a"
    (fake / "world").mkdir(parents=True)
    (fake / "world" / "generator.py").write_text("def f():\n    from flowr2a.sim.scorer import score\n")
    assert package_imports(fake) == [("src/flowr2a/world/generator.py", 2, "world", "sim")]


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_the_package_imports_no_script(path):
    scripts = [module for _, module in imported_modules(path) if module.split(".")[0] in SCRIPTS]
    assert scripts == []
