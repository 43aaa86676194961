"""The shape of the code: imports point one way through the layers, and no module imports in a circle.

The layers, lowest first (a module may import its own layer and those below, never one above):

    io, validate, stats                             small shared helpers
    maps                                            grids, files, generation, coastlines, geometry, geodesic,
                                                    ray casting, procedural maps, missions
    envs                                            kinematics, rewards, the batched cores, Gymnasium/PettingZoo
    dqn, sac                                        the learners: network, replay, agents
    presets, config, learners, rollout, metrics,    where the task and the learner meet
    runs, checkpoint, train, population
    evaluate, planners, plots, export               what reads trained runs and maps
    experiments                                     the paper's scenarios and the reproduction report
    flags, cli                                      the command line

Imports inside functions count as much as those at the top of a file.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "usvnav"

LAYERS: list[set[str]] = [
    {"io", "validate", "stats"},
    {"maps"},
    {"envs"},
    {"dqn", "sac"},
    {"presets", "config", "learners", "rollout", "metrics", "runs", "checkpoint", "train", "population"},
    {"evaluate", "planners", "plots", "export"},
    {"experiments"},
    {"flags", "cli"},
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


def test_no_function_is_longer_than_a_screen():
    # About 80 lines (the issue that set the shape of the code); an exception must be named here with its reason.
    allowed: set[tuple[str, str]] = set()  # (file, function) pairs that read better whole; none today
    long = []
    for path in SRC.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                key = (str(path.relative_to(SRC)), node.name)
                if n > 80 and key not in allowed:
                    long.append(f"{key[0]}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "\n".join(long)
