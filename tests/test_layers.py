"""The import contract of README's layout: a core that imports no application module, a
training layer that imports no command-line code at module level, and no import cycle
between modules at import time."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = {"maup_mj": ROOT / "maup_mj", "maup_mj.controllers": ROOT / "controllers",
                "maup_mj.train": ROOT / "train"}  # fmt: skip
"""Import name -> folder (the installed package maps controllers/ and train/ into maup_mj)."""

APPLICATIONS = frozenset({
    "cli", "cli_common", "registry", "evaluation", "baselines", "demo", "reproduce",
    "validation", "video", "bench", "distributed", "train",
    "physics_report", "physics_bound", "soak",
})  # fmt: skip
"""Second component of the application modules; every other module is core."""

CLI_MODULES = frozenset({"maup_mj.cli", "maup_mj.cli_common"})


def _modules() -> dict[str, Path]:
    modules = {}
    for package, folder in PACKAGE_DIRS.items():
        for path in folder.rglob("*.py"):
            parts = path.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            name = ".".join((package, *parts))
            if package == "maup_mj" and parts and parts[0] in ("controllers", "train"):
                continue  # not packages of their own here
            modules[name] = path
    return modules


MODULES = _modules()


def _imports(path: Path, *, module_level_only: bool) -> set[str]:
    """maup_mj modules imported by the file (``from x import y`` counts x and x.y)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if module_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return {name for name in found if name in MODULES}


def _is_application(name: str) -> bool:
    parts = name.split(".")
    return len(parts) > 1 and parts[1] in APPLICATIONS


def test_the_contract_sees_the_whole_package() -> None:
    assert {"maup_mj.task", "maup_mj.compiled", "maup_mj.controllers.cascade"} <= set(MODULES)
    assert {"maup_mj.train.trainer", "maup_mj.validation.ladder"} <= set(MODULES)


@pytest.mark.parametrize("name", sorted(n for n in MODULES if not _is_application(n)))
def test_core_imports_no_application_module(name: str) -> None:
    wrong = sorted(
        m for m in _imports(MODULES[name], module_level_only=False) if _is_application(m)
    )
    assert not wrong, f"core module {name} imports application modules {wrong}"


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n.startswith("maup_mj.train")))
def test_training_imports_no_command_line_code_at_import_time(name: str) -> None:
    wrong = sorted(_imports(MODULES[name], module_level_only=True) & CLI_MODULES)
    assert not wrong, f"{name} imports {wrong} at module level"


def test_no_import_cycle_at_import_time() -> None:
    graph = {name: _imports(path, module_level_only=True) for name, path in MODULES.items()}
    # A package's __init__ is imported with any of its modules: an edge to it is harmless
    # unless it is the importer's own package.
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for target in sorted(graph.get(node, ())):
            if node.startswith(target + "."):
                continue  # importing from one's own package
            if state.get(target) == 1:
                cycle = [*stack[stack.index(target) :], target]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if target not in state:
                visit(target)
        stack.pop()
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)
