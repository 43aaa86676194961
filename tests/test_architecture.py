"""The shape of the code: imports point one way through the layers, and no module imports in a circle.

The layers, lowest first (a module may import its own layer and those below, never one above):

    io, validate, stats, registration,  small shared helpers; the Gymnasium ids; the JSON Schemas; the CPU a
    schemas, machine                    speed was measured on
    maps                                grids, files, generation, coastlines, geometry, geodesic, ray casting,
                                        procedural maps, missions
    sea, traffic                        the paper's kinematics, vessel models, current fields; other vessels,
                                        their closest approach and COLREG encounter, the Imazu situations
    envs                                rewards, the batched cores and their shields, Gymnasium/PettingZoo
    learners                            the Learner protocol; DQN and SAC; what they share (network, replay)
    training                            config schema, defaults, presets, migration; the loop, rollouts,
                                        populations, run directories, checkpoints
    evaluation, planners                what reads trained runs and maps: metrics, eval JSON, figures, export;
                                        the classical and time-optimal planners
    experiments                         the paper's scenarios, the report, benches, sweeps
    api                                 the public Python API (``usvnav.plan``, ``usvnav.train``, ...)
    cli                                 the command line, a thin layer over the API

Imports inside functions count as much as those at the top of a file.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "usvnav"

LAYERS: list[set[str]] = [
    {"io", "validate", "stats", "registration", "schemas", "machine"},
    {"maps"},
    {"sea", "traffic"},
    {"envs"},
    {"learners"},
    {"training"},
    {"evaluation", "planners"},
    {"experiments"},
    {"api"},
    {"cli", "__main__"},
]


def module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    """Every usvnav module a file imports, anywhere in it (``from usvnav.x import y`` counts ``usvnav.x.y`` when
    that is a module, else ``usvnav.x``)."""
    modules = {module_name(p) for p in SRC.rglob("*.py")}
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            if name.startswith("usvnav"):
                while name not in modules and "." in name:
                    name = name.rsplit(".", 1)[0]
                out.add(name)
    return out


def import_graph() -> dict[str, set[str]]:
    graph = {module_name(p): imports_of(p) for p in SRC.rglob("*.py")}
    for mod, deps in graph.items():
        deps.discard(mod)
    return graph


def layer_of(module: str) -> int | None:
    """The layer of ``usvnav.X...`` by its first component X (None: the package root)."""
    parts = module.split(".")
    if len(parts) == 1:
        return None
    for i, layer in enumerate(LAYERS):
        if parts[1] in layer:
            return i
    raise AssertionError(f"{module} belongs to no layer; add it to LAYERS in {Path(__file__).name}")


def test_every_module_has_a_layer():
    for mod in import_graph():
        layer_of(mod)


def test_imports_point_down_the_layers():
    wrong = []
    for mod, deps in import_graph().items():
        here = layer_of(mod)
        if here is None:
            continue
        for dep in deps:
            there = layer_of(dep)
            if there is not None and there > here:
                wrong.append(f"{mod} (layer {here}) imports {dep} (layer {there})")
    assert not wrong, "\n".join(sorted(wrong))


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the graph as a list of modules (first repeated at the end), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == 1:
                return stack[stack.index(dep) :] + [dep]
            if dep not in state and (found := visit(dep)) is not None:
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)) is not None:
            return found
    return None


def test_no_import_cycles():
    # The package root registers the Gymnasium ids by importing usvnav.envs; every ``import usvnav.x`` runs it
    # first, which is not an import of usvnav.x's, so the root is left out of the graph.
    graph = {m: {d for d in deps if d != "usvnav"} for m, deps in import_graph().items() if m != "usvnav"}
    cycle = find_cycle(graph)
    assert cycle is None, " -> ".join(cycle or [])


@pytest.mark.parametrize(
    "graph, has_cycle",
    [({"a": {"b"}, "b": {"c"}, "c": set()}, False), ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, True), ({"a": {"a"}}, True)],
)
def test_the_cycle_finder_finds_cycles(graph, has_cycle):
    assert (find_cycle(graph) is not None) == has_cycle


ROOT = SRC.parents[1]
PYTHON_FILES = sorted(
    [
        *SRC.rglob("*.py"),
        *(ROOT / "tests").rglob("*.py"),
        *(ROOT / "benchmarks").rglob("*.py"),
        *(ROOT / "docs").glob("*.py"),
    ]
)
LONG_FUNCTIONS = {
    ("maps/raycast.py", "_cast_group"): "a numba kernel: the ray march of one group of rays, one loop nest",
    ("maps/raycast.py", "sense_fans"): "a numba parallel kernel: prange over the vessels round _cast_group",
    ("planners/time_optimal.py", "_search_kernel"): "the numba time-dependent Dijkstra, compiled once as a closure",
    ("api.py", "plan"): "the public front door: 22 keyword options one per line and the docstring documenting them "
    "are 50 of its lines; the body is 20 lines of calls",
}
"""Functions over 60 lines, each with why it reads better whole (compiled kernels: a split costs a call per ray
or per heap pop inside the loop that dominates, and the loop nest is the algorithm)."""
PROBE_ALLOWED = {
    ("experiments/sweep.py", "dashboard_url"): "Ray's RayContext: has a dashboard only on some clusters",
}
"""``getattr(x, name, default)`` / ``hasattr`` on objects of other libraries whose attributes vary by version."""


def test_no_function_is_longer_than_60_lines():
    long = []
    for path in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                key = (path.relative_to(SRC).as_posix(), node.name)
                if n > 60 and key not in LONG_FUNCTIONS:
                    long.append(f"{key[0]}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "\n".join(long)


def test_the_long_function_exceptions_still_exist():
    found = set()
    for path in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                found.add((path.relative_to(SRC).as_posix(), node.name))
    assert set(LONG_FUNCTIONS) <= found, sorted(set(LONG_FUNCTIONS) - found)


def private_imports(source: str) -> list[str]:
    """``from X import _y`` (another module's private name) in ``source``, as ``X._y``."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            out += [f"{node.module}.{a.name}" for a in node.names if a.name.startswith("_") and a.name != "__version__"]
    return out


def test_the_private_import_finder_finds_them():
    assert private_imports("from usvnav.x import _y, z\nfrom a import b") == ["usvnav.x._y"]
    assert private_imports("from __future__ import annotations\nimport usvnav._x") == []


def test_no_module_imports_a_private_name_of_another():
    found = [f"{p.relative_to(ROOT)}: {name}" for p in PYTHON_FILES for name in private_imports(p.read_text())]
    assert not found, "\n".join(found)


def capability_probes(source: str) -> list[tuple[int, str]]:
    """``hasattr(x, "a")`` and ``getattr(x, "a", default)`` calls: (line, the attribute name)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            probe = node.func.id == "hasattr" or (node.func.id == "getattr" and len(node.args) == 3)
            if probe:
                name = node.args[1]
                out.append((node.lineno, name.value if isinstance(name, ast.Constant) else ast.unparse(name)))
    return out


def test_the_probe_finder_finds_them():
    src = "hasattr(a, 'x')\ngetattr(a, 'y', None)\ngetattr(a, 'z')\nvars(a).get('w')"
    assert capability_probes(src) == [(1, "x"), (2, "y")]


def test_no_capability_is_probed_with_getattr_or_hasattr():
    # Capabilities are declared on the type (BatchedCore.last_track, Learner.continuous, ClassVars of the
    # configs) and read directly; isinstance() picks a type's own fields.
    found = []
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).as_posix()
        for line, name in capability_probes(path.read_text()):
            if (rel, name) not in PROBE_ALLOWED:
                found.append(f"{rel}:{line} probes {name!r}")
    assert not found, "\n".join(found)
