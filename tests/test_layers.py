"""Layering: the frontend library imports nothing above it, not even inside functions."""

import ast
from pathlib import Path

import linegraph

PACKAGE = Path(linegraph.__file__).parent
#: layers above the frontend (simulation, benchmarks, figures, estimation, applications)
ABOVE_FRONTEND = ("sim", "bench", "studies", "backends", "marina", "experiments", "attention", "mapping",
                  "runner", "pipeline", "cli", "commands", "plotting")


def imported_modules(path: Path, package: str) -> set[str]:
    """Absolute names of every module an import statement anywhere in ``path`` names."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            names.add(mod)
            names.update(f"{mod}.{a.name}" for a in node.names)
    return names


def test_imported_modules_sees_imports_inside_functions(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def g():\n    from linegraph.sim.world import load_map\n    from ..bench import x\n")
    assert {"linegraph.sim.world", "linegraph.bench.x"} <= imported_modules(f, "linegraph.frontend")


def test_frontend_imports_no_higher_layer():
    bad = []
    for path in sorted((PACKAGE / "frontend").glob("*.py")):
        for mod in imported_modules(path, "linegraph.frontend"):
            if any(mod == f"linegraph.{up}" or mod.startswith(f"linegraph.{up}.") for up in ABOVE_FRONTEND):
                bad.append(f"{path.name}: {mod}")
    assert not bad, bad
