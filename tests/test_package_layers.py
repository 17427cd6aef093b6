"""The package's import graph has layers: a module imports its own layer or the ones below, never one above,
and no module imports itself back through others (no cycle). No module is over 400 lines."""
import ast
from pathlib import Path

from stage_imports import PACKAGE, _imports, _module_name

ROOT = Path(__file__).resolve().parents[1]

# Lowest first. A subpackage's params section (its config.py) sits with the schema, below all code: config.py
# assembles every section for every stage.
LAYERS = [
    ("foundation", ("section", "registry", "seeds", "metrics")),
    ("schema", ("*.config", "config", "cli_options")),
    ("data", ("assets", "data", "flows")),
    ("simulation and sensing", ("sim", "perception")),
    ("networks and baselines", ("models", "baselines")),
    ("model kinds", ("kinds",)),
    ("training and saved models", ("train",)),
    ("evaluation, planning and serving", ("evaluation", "planning", "serve")),
    ("report", ("report",)),
    ("command line", ("cli",)),
]


def layer(module: str) -> int:
    """The layer of a package module (uniclothdiff.x.y) by the first rule that names it."""
    rel = module.removeprefix(f"{PACKAGE}.")
    if rel == PACKAGE:
        return 0
    for k, (_, names) in enumerate(LAYERS):
        for name in names:
            if name.startswith("*.") and rel.endswith(name[1:]):
                return k
            if rel == name or rel.startswith(f"{name}."):
                return k
    raise AssertionError(f"{module}: in no layer of tests/test_package_layers.py")


def _graph() -> dict[str, set[str]]:
    out = {}
    for path in sorted((ROOT / PACKAGE).rglob("*.py")):
        name = _module_name(ROOT, path)
        out[name] = {m for m in _imports(ROOT, path, ast.walk(ast.parse(path.read_text()))) if m != name}
    return out


GRAPH = _graph()
PACKAGES = {_module_name(ROOT, p) for p in (ROOT / PACKAGE).rglob("__init__.py")}


def test_every_module_has_a_layer():
    assert all(layer(m) >= 0 for m in GRAPH)


def test_no_module_imports_from_a_higher_layer():
    # Importing a module passes through its package's __init__; those of the layered packages import nothing
    # of a higher layer themselves, which their own entry in GRAPH checks.
    up = {f"{m} ({LAYERS[layer(m)][0]}) -> {d} ({LAYERS[layer(d)][0]})" for m, deps in GRAPH.items() for d in deps
          if layer(d) > layer(m) and d not in PACKAGES}
    assert not sorted(up)


def test_the_import_graph_has_no_cycle():
    # A package's __init__ is on every import of its modules; it imports none of them back (light inits), so
    # only module-to-module arrows count.
    graph = {m: {d for d in deps if d in GRAPH and not (m.startswith(d + ".") or m == d)} for m, deps in GRAPH.items()}
    state, cycles = {}, []

    def visit(m, path):
        state[m] = "open"
        for d in sorted(graph.get(m, ())):
            if state.get(d) == "open":
                cycles.append(" -> ".join(path[path.index(d):] + [d]) if d in path else f"{m} -> {d}")
            elif d not in state:
                visit(d, path + [d])
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles


def test_no_module_is_over_400_lines():
    long = {str(p.relative_to(ROOT)): n for p in (ROOT / PACKAGE).rglob("*.py")
            if (n := len(p.read_text().splitlines())) > 400}
    assert not long
