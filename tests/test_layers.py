"""Layering: every module imports only modules of its own or a lower layer, not even inside
functions, and no two modules import each other (directly or round a cycle)."""

import ast
from collections import defaultdict
from pathlib import Path

import linegraph

PACKAGE = Path(linegraph.__file__).parent

#: the folders that carry the data flow, in import order: sources run the frontend and the
#: marina source carries its backend preset, so they sit above frontend and estimation.
GROUPS = ("factors", "frontend", "estimation", "sources", "evaluation", "attention", "apps")

#: linegraph's layers, lowest first: its own root modules, then each folder of GROUPS; a folder
#: that holds several packages or modules lists them ("group.member") in their own order after
#: the folder's __init__. A module may import its own entry and the ones before it: the frontend,
#: for one, knows nothing of sources, estimation or applications.
LAYERS = ("<root>", "errors", "limits", "outdir", "jsonio", "geometry", "config", "plotting", "line_model",
          "robust", "stream", "recording",
          "factors",
          "frontend",
          "estimation", "estimation.backends", "estimation.mapping", "estimation.loop",
          "sources", "sources.data", "sources.datasets", "sources.bags", "sources.vehicle", "sources.sim",
          "sources.marina",
          "evaluation", "evaluation.evaluate", "evaluation.gis", "evaluation.outputs",
          "attention",
          "apps", "apps.commandline", "apps.pipeline", "apps.online", "apps.jobs", "apps.ros", "apps.experiments",
          "apps.bench", "apps.studies", "apps.cli",
          "__main__")

#: the folders whose members each have an entry of their own in LAYERS
SPLIT = {k.split(".")[0] for k in LAYERS if "." in k}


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


def layer_key(module: str) -> str:
    """The LAYERS entry of ``module``: its member of a SPLIT folder, else its top-level name."""
    parts = module.split(".")[1:]
    if not parts:
        return "<root>"
    if parts[0] in SPLIT and len(parts) > 1:
        return ".".join(parts[:2])
    return parts[0]


def layer(module: str) -> int:
    return LAYERS.index(layer_key(module))


def test_imported_modules_sees_imports_inside_functions(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def g():\n    from linegraph.sources.sim.world import load_map\n    from ..apps.bench import x\n")
    assert {"linegraph.sources.sim.world", "linegraph.apps.bench.x"} <= imported_modules(f, "linegraph.frontend")


def test_layer_knows_groups_and_their_members():
    assert layer_key("linegraph.estimation.backends.graph") == "estimation.backends"
    assert layer_key("linegraph.frontend.scan") == "frontend"
    assert layer("linegraph.sources") < layer("linegraph.sources.bags.reader") < layer("linegraph.sources.sim.world")
    assert layer("linegraph.frontend.scan") < layer("linegraph.estimation") < layer("linegraph.sources.marina.source")


def test_groups_are_contiguous_in_flow_order():
    tops = [k.split(".")[0] for k in LAYERS]
    groups = [t for i, t in enumerate(tops) if t in GROUPS and (i == 0 or tops[i - 1] != t)]
    assert groups == list(GROUPS), groups
    for g in SPLIT:  # the folder's __init__ first, then its members
        assert tops.index(g) == LAYERS.index(g), g
    for g in GROUPS:
        assert (PACKAGE / g / "__init__.py").is_file(), g


def test_every_module_is_in_a_layer():
    keys = {layer_key(m) for m in map(module_name, PACKAGE.rglob("*.py"))}
    assert keys <= set(LAYERS), keys - set(LAYERS)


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
