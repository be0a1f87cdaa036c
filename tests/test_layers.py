"""Layering: every module imports only modules of its own or a lower layer, not even inside
functions, and no two modules import each other (directly or round a cycle)."""

import ast
from collections import defaultdict
from pathlib import Path

import linegraph

PACKAGE = Path(linegraph.__file__).parent

#: top-level modules and packages of linegraph, lowest first; a module may import its own
#: entry and the ones before it. The frontend, for one, knows nothing of simulation,
#: estimation or applications.
LAYERS = ("<root>", "errors", "limits", "outdir", "jsonio", "geometry", "config", "commandline", "data", "plotting",
          "line_model", "robust", "stream", "recording", "factors", "frontend", "datasets", "bags", "vehicle", "sim", "backends",
          "mapping", "attention", "marina", "pipeline", "online", "jobs", "ros", "experiments", "bench", "studies", "cli")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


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
    return {n for n in names if n and n.split(".")[0] == "linegraph"}


def import_graph() -> dict[str, set[str]]:
    """Module -> the linegraph modules it imports (a name imported from a module counts as the module)."""
    paths = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = defaultdict(set)
    for name, path in paths.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for target in imported_modules(path, package):
            while target not in paths and "." in target:
                target = target.rsplit(".", 1)[0]
            if target != name:
                graph[name].add(target)
    return graph


def layer(module: str) -> int:
    parts = module.split(".")
    return LAYERS.index(parts[1] if len(parts) > 1 else "<root>")


def test_imported_modules_sees_imports_inside_functions(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def g():\n    from linegraph.sim.world import load_map\n    from ..bench import x\n")
    assert {"linegraph.sim.world", "linegraph.bench.x"} <= imported_modules(f, "linegraph.frontend")


def test_every_module_is_in_a_layer():
    tops = {m.split(".")[1] for m in map(module_name, PACKAGE.rglob("*.py")) if "." in m}
    assert tops <= set(LAYERS), tops - set(LAYERS)


def test_no_module_imports_a_higher_layer():
    bad = [f"{a} -> {b}" for a, targets in import_graph().items() for b in targets if layer(b) > layer(a)]
    assert not bad, bad


def test_no_import_cycles():
    graph, state, cycles = import_graph(), {}, []

    def visit(node, path):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                cycles.append(path[path.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, cycles
