"""The package's layers (ARCHITECTURE.md): every import of highway_lc/ points down the stated order, and
no modules import each other in a cycle.

The imports are read from the source (an ast walk), so every one counts: module level, deferred inside a
function, under ``if TYPE_CHECKING:``, and ``importlib.import_module("highway_lc...")`` with a literal name.
Today's known violations are listed in :data:`ALLOWED` (upward imports) and :data:`ALLOWED_CYCLES` (the
edge closing a cycle within a layer) with their reason and the step that removes them; the lists must
shrink to empty, and an entry that no longer occurs fails the test (so they cannot go stale).
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "highway_lc"

#: The layers, lowest first: a module may import its own layer and the layers below it, never one above.
#: A module belongs to the layer of its longest listed prefix (``highway_lc.backends.fast_road`` is below
#: ``highway_lc.backends``). See ARCHITECTURE.md for why this order.
LAYERS: list[tuple[str, ...]] = [
    # the config schema and its reading; user errors; writing output files and their locks; what every command
    # shares (the version, quick mode, interrupts, the names of optional extras): none imports anything above it
    (
        "highway_lc.config",
        "highway_lc.errors",
        "highway_lc.outputs",
        "highway_lc.output_lock",
        "highway_lc.version",
        "highway_lc.quick",
        "highway_lc.interrupts",
        "highway_lc.extras",
    ),
    ("highway_lc.backends.fast_road",),  # highway-env's Road and vehicles, faster; needs nothing of ours
    ("highway_lc.road",),  # the exit-ramp geometry and the IDM / MOBIL traffic model
    ("highway_lc.vehicle",),  # the lane-changing ego vehicle
    ("highway_lc.envs",),  # the gymnasium env: action, observation, reward, registration
    ("highway_lc.policies",),  # rule baselines, the safety shield, model loading
    ("highway_lc.backends",),  # the batched and SUMO simulators of the same env (they reuse the shield)
    ("highway_lc.experiments",),  # evaluation, training, analysis, comparisons, campaigns, rendering (by job)
    ("highway_lc.integrations",),  # Ray, rl-zoo3: experiments on other runners
    ("highway_lc.cli", "highway_lc"),  # the command line; the package's own facade (its __init__)
]

#: Known violations, (importer, imported) -> why it is there and the step that removes it.
ALLOWED: dict[tuple[str, str], str] = {}

#: Known cycles inside a layer, by the edge that closes each: (importer, imported) -> why and the step.
ALLOWED_CYCLES: dict[tuple[str, str], str] = {}


def module_name(path: Path) -> str:
    """The dotted name of a file of the package (a package by its ``__init__``)."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache  # parsed once for all the tests (none mutates it)
def package_modules() -> dict[str, ast.Module]:
    """Every module of highway_lc/, parsed, by dotted name."""
    return {module_name(path): ast.parse(path.read_text(), str(path)) for path in sorted(PACKAGE.rglob("*.py"))}


def _resolve(name: str, modules: dict[str, ast.Module]) -> str | None:
    """The module an imported name lives in: itself if it is a module, else its nearest parent module."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(name: str, tree: ast.Module, modules: dict[str, ast.Module]) -> set[tuple[str, int]]:
    """(imported module, line) of every import of highway_lc in a module, wherever it is written."""
    is_package = any(name + "." in other for other in modules if other.startswith(name + "."))
    found: set[tuple[str, int]] = set()
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the importing module's package
                package = name.split(".") if is_package else name.split(".")[:-1]
                base = ".".join(package[: len(package) - node.level + 1] + ([base] if base else []))
            # ``from a import b``: the module a.b if there is one, else a (b is a name in it)
            targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            targets = [node.args[0].value]
        for target in targets:
            if target == "highway_lc" or target.startswith("highway_lc."):
                resolved = _resolve(target, modules)
                if resolved is not None and resolved != name:
                    found.add((resolved, node.lineno))
    return found


def layer_of(name: str) -> int:
    """The index in :data:`LAYERS` of a module's longest matching prefix."""
    best, best_length = None, -1
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > best_length:
                best, best_length = index, len(prefix)
    if best is None:
        raise AssertionError(f"{name} is in no layer of LAYERS: add its package there (and to ARCHITECTURE.md)")
    return best


@cache
def import_graph() -> dict[str, dict[str, int]]:
    """``{importer: {imported: first line}}`` over the package."""
    modules = package_modules()
    graph: dict[str, dict[str, int]] = {}
    for name, tree in modules.items():
        edges: dict[str, int] = {}
        for target, line in sorted(imports_of(name, tree, modules)):
            edges.setdefault(target, line)
        graph[name] = edges
    return graph


def upward_imports(graph: dict[str, dict[str, int]]) -> dict[tuple[str, str], int]:
    """The imports from a lower layer to a higher one: (importer, imported) -> line."""
    return {(a, b): line for a, edges in graph.items() for b, line in edges.items() if layer_of(b) > layer_of(a)}


def cycles(graph: dict[str, dict[str, int]], ignored: set[tuple[str, str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), the ``ignored`` edges left out."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:  # the package's import depth is small: recursion is fine
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if (v, w) in ignored:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_every_module_is_in_a_layer():
    for name in package_modules():
        layer_of(name)  # raises naming the module


def test_no_import_points_up_the_layers():
    graph = import_graph()
    new = {
        f"{a} (layer {layer_of(a)}, line {line}) imports {b} (layer {layer_of(b)})"
        for (a, b), line in upward_imports(graph).items()
        if (a, b) not in ALLOWED
    }
    assert not new, "imports against the layer order of ARCHITECTURE.md:\n" + "\n".join(sorted(new))


def test_allowed_violations_still_exist():
    # A fixed violation must leave ALLOWED, so that the list only shrinks.
    upward = upward_imports(import_graph())
    stale = [f"{a} -> {b}" for a, b in ALLOWED if (a, b) not in upward]
    assert not stale, "ALLOWED lists imports that are no longer upward imports (delete them):\n" + "\n".join(stale)


def test_no_import_cycles():
    found = cycles(import_graph(), set(ALLOWED) | set(ALLOWED_CYCLES))
    assert not found, "modules importing each other in a cycle:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_allowed_cycles_still_exist():
    graph = import_graph()
    in_cycle = {name: component for component in cycles(graph, set(ALLOWED)) for name in component}
    stale = [f"{a} -> {b}" for a, b in ALLOWED_CYCLES if b not in graph[a] or b not in in_cycle.get(a, [])]
    assert not stale, "ALLOWED_CYCLES lists edges that close no cycle any more (delete them):\n" + "\n".join(stale)


#: The limit on a module's length in lines (ARCHITECTURE.md, "Module size"): beyond it, split where the concepts part.
MAX_MODULE_LINES = 450


def long_modules(limit: int = MAX_MODULE_LINES) -> dict[str, int]:
    """The modules of highway_lc/ longer than ``limit`` lines, by path relative to the package's parent."""
    lengths = {path: len(path.read_text().splitlines()) for path in sorted(PACKAGE.rglob("*.py"))}
    return {str(path.relative_to(PACKAGE.parent)): n for path, n in lengths.items() if n > limit}


def test_no_module_is_over_450_lines():
    found = long_modules()
    assert not found, f"modules over {MAX_MODULE_LINES} lines (split them where the concepts part): {found}"


def test_the_line_count_finds_a_long_module():
    # The check can fail: with a limit below the longest module's length it names that module.
    longest = max(len(path.read_text().splitlines()) for path in PACKAGE.rglob("*.py"))
    assert longest in long_modules(longest - 1).values()


@pytest.mark.parametrize("package", ["", ".evaluation", ".analysis", ".comparisons", ".rendering", ".campaigns"])
def test_experiments_packages_import_none_of_their_modules(package):
    # A package __init__ that re-exports its children is imported by each of them: the cycle it made.
    tree = package_modules()["highway_lc.experiments" + package]
    assert not [node for node in ast.walk(tree) if isinstance(node, (ast.Import, ast.ImportFrom))]


@pytest.mark.parametrize(
    "source, expected",
    [
        ("import highway_lc.experiments.seeds\n", {("highway_lc.experiments.seeds", 1)}),
        ("def f():\n    from highway_lc.experiments import seeds\n", {("highway_lc.experiments.seeds", 2)}),
        (
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from highway_lc.cli import CliError\n",
            {("highway_lc.cli", 3)},
        ),
        ("import importlib\nimportlib.import_module('highway_lc.envs.env')\n", {("highway_lc.envs.env", 2)}),
        ("from .traffic import MIN_SPACING\n", {("highway_lc.road.traffic", 1)}),
    ],
)
def test_the_walk_finds_every_kind_of_import(source, expected):
    modules = package_modules()
    assert imports_of("highway_lc.road.geometry", ast.parse(source), modules) == expected
