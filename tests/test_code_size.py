"""Size limits of README's layout: modules of one concept, functions that fit on a screen.

A numba kernel of the hot path may be longer than a function, kept whole so that it compiles
(and inlines) as one unit; it must then say so in a comment right above its decorator.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(
    path for folder in ("maup_mj", "controllers", "train") for path in (ROOT / folder).rglob("*.py")
)
MODULE_LINES = 610
"""Most lines in one module (README: "none over ~600 lines")."""
FUNCTION_LINES = 80
"""Most lines in one function, its docstring included."""


def _is_compiled(node: ast.FunctionDef) -> bool:
    return any("jit" in ast.unparse(decorator) for decorator in node.decorator_list)


def _comment_above(lines: list[str], node: ast.FunctionDef) -> bool:
    first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
    return first >= 2 and lines[first - 2].lstrip().startswith("#")


def test_the_limits_see_the_whole_package() -> None:
    names = {path.relative_to(ROOT).as_posix() for path in SOURCES}
    assert {"maup_mj/compiled.py", "controllers/cascade.py", "train/trainer.py"} <= names


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_module_and_function_sizes(path: Path) -> None:
    text = path.read_text()
    lines = text.splitlines()
    assert len(lines) <= MODULE_LINES, f"{len(lines)} lines"
    for node in ast.walk(ast.parse(text)):
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        length = node.end_lineno - node.lineno + 1
        if length <= FUNCTION_LINES:
            continue
        assert _is_compiled(node), f"{node.name} has {length} lines"
        assert _comment_above(lines, node), f"kernel {node.name} ({length} lines) says not why"
