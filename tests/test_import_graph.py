"""The package imports in one direction: a walk of every import statement (function-level ones included)
finds no cycle, and the layers of docs/ARCHITECTURE.md hold."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("affordhub", "dataset_builders", "model_cards")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imported_names(tree: ast.Module, module: str, is_package: bool) -> set[str]:
    """Every module name an import statement of `tree` names (at any depth, TYPE_CHECKING blocks excluded)."""
    names: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[: len(module.split(".")) - node.level + (1 if is_package else 0)]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module
            names.add(target)
            names.update(f"{target}.{alias.name}" for alias in node.names)  # `from pkg import module`
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return names


def import_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports."""
    files = {_module_name(path): path for package in PACKAGES for path in (ROOT / package).rglob("*.py")}
    graph = {}
    for module, path in files.items():
        names = _imported_names(ast.parse(path.read_text(), str(path)), module, path.name == "__init__.py")
        graph[module] = {name for name in names if name in files and name != module}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as [a, b, ..., a], or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_package_has_no_import_cycle():
    graph = import_graph()
    assert "affordhub.evaluation.runner" in graph and "dataset_builders.writer" in graph  # the walk found the code
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_every_package_says_what_it_offers():
    folders = sorted({path.parent for package in PACKAGES for path in (ROOT / package).rglob("*.py")})
    assert ROOT / "affordhub" / "exploration" in folders
    silent = [
        str(folder.relative_to(ROOT))
        for folder in folders
        if not (folder / "__init__.py").exists()
        or not ast.get_docstring(ast.parse((folder / "__init__.py").read_text()))
    ]
    assert not silent, f"packages without an __init__.py docstring: {silent}"


def test_the_exploration_package_exports_load_on_first_use():
    code = (
        "import sys, affordhub.exploration as exploration, affordhub.exploration.evaluation\n"
        "assert 'torch' not in sys.modules and 'mujoco' not in sys.modules, 'a light import'\n"
        "assert all(getattr(exploration, name) for name in exploration.__all__)\n"
        "assert exploration.explore.__module__ == 'affordhub.exploration.loop'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_the_cycle_finder_finds_cycles():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_relative_and_function_level_imports_are_seen():
    source = "from .vqvae import VQVAE\ndef f():\n    from affordhub.sim import tasks\n"
    names = _imported_names(ast.parse(source), "affordhub.policies.affordance.prior", is_package=False)
    assert {"affordhub.policies.affordance.vqvae", "affordhub.sim.tasks"} <= names


# Layers, lowest first (docs/ARCHITECTURE.md): a module may import its own layer and the ones below it.
# A new package gets a row here and in docs/ARCHITECTURE.md.
LAYERS = [
    ("shared", ["affordhub.errors", "affordhub.keys", "affordhub.utils", "model_cards"]),
    ("core", ["affordhub.sim", "affordhub.policies", "affordhub.data"]),
    (
        "pipelines",
        [
            "affordhub.training",
            "affordhub.evaluation",
            "affordhub.goals",
            "affordhub.metrics",
            "affordhub.baselines",
            "dataset_builders",
        ],
    ),
    ("applications", ["affordhub.demo", "affordhub.exploration", "affordhub.study", "affordhub.experiments"]),
    ("commands", ["affordhub.cli", "affordhub.commands"]),
]


def _layer(module: str) -> int | None:
    for index, (_, prefixes) in enumerate(LAYERS):
        if any(module == prefix or module.startswith(prefix + ".") for prefix in prefixes):
            return index
    return None


def test_imports_point_down_the_layers():
    graph = import_graph()
    problems = []
    for module, imported in sorted(graph.items()):
        if module == "affordhub":
            continue  # the package root only registers the extensions and names the version
        own = _layer(module)
        if own is None:
            problems.append(f"{module} belongs to no layer: add its package to LAYERS here and to docs/ARCHITECTURE.md")
            continue
        upward = sorted(name for name in imported if name != "affordhub" and (_layer(name) or 0) > own)
        if upward:
            problems.append(f"{module} ({LAYERS[own][0]}) imports the higher layer(s) {upward}")
    assert not problems, "\n".join(problems)


# The writer's modules, lowest first (docs/ARCHITECTURE.md, "The dataset writer"): each imports only lower rows.
WRITER_MODULES = [
    ["dataset_builders.conversion"],
    ["dataset_builders.parts"],
    ["dataset_builders.planning", "dataset_builders.workers"],
    ["dataset_builders.assembly"],
    ["dataset_builders.writer", "dataset_builders.merge"],
]


def test_the_writer_modules_import_downwards():
    graph = import_graph()
    rank = {module: index for index, row in enumerate(WRITER_MODULES) for module in row}
    assert set(rank) <= set(graph)
    problems = [
        f"{module} imports {name}"
        for module in rank
        for name in sorted(graph[module])
        if name in rank and rank[name] >= rank[module]
    ]
    assert not problems, "\n".join(problems)
