"""The solver core keeps named parts: no function in hmenv/physics/ is over 80 lines.

(Its cyclomatic complexity, at most 20, is ruff's C901 rule: ``[tool.ruff.lint]`` in
pyproject.toml.)
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PHYSICS = Path(__file__).resolve().parents[1] / "hmenv" / "physics"
#: The most lines a function of hmenv/physics/ may span, decorators left out, docstring in.
MAX_LINES = 80


def long_functions(source: str, limit: int) -> list[tuple[str, int]]:
    """(name, lines) of every function (nested ones too) in ``source`` over ``limit`` lines."""
    return [
        (node.name, node.end_lineno - node.lineno + 1)
        for node in ast.walk(ast.parse(source))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno - node.lineno + 1 > limit
    ]


@pytest.mark.parametrize("path", sorted(PHYSICS.glob("*.py")), ids=lambda p: p.name)
def test_no_physics_function_is_over_80_lines(path):
    assert long_functions(path.read_text(), MAX_LINES) == []


def test_the_count_sees_a_long_function_and_passes_a_short_one():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    source = f"def short():\n    pass\n\n\ndef long():\n{body}\n"
    assert long_functions(source, MAX_LINES) == [("long", MAX_LINES + 1)]
