"""Formulas from text, such as ``"0.03 * x**2"``, as vectorised functions, with no Python ``eval``.

Task files give target curves as formulas (``z(x)``, or ``x(t)`` and ``z(t)``). A formula is
parsed once by ``simpleeval`` and evaluated on numpy arrays with Python's own operators, so
``Formula("0.03 * x**2", "x")(x)`` equals ``0.03 * x**2`` computed in Python to the last bit.

Allowed: numbers, the variable, ``pi`` and ``e``, ``+ - * / **``, parentheses, and the
functions of :data:`FUNCTIONS`. Anything else (attributes, comparisons, other names) is
refused with a ValueError when the formula is made.
"""

from __future__ import annotations

import ast
import operator

import numpy as np
import simpleeval

#: The functions a formula may call (numpy's, elementwise).
FUNCTIONS = {
    name: getattr(np, name)
    for name in (
        "sin", "cos", "tan", "arcsin", "arccos", "arctan", "sinh", "cosh", "tanh",
        "exp", "log", "log10", "sqrt", "abs",
    )
}  # fmt: skip
#: The constants a formula may name besides its variable.
CONSTANTS = {"pi": np.pi, "e": np.e}
#: Longest formula text, characters.
MAX_LENGTH = 1000

_OPERATORS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
    ast.USub: operator.neg,
    ast.UAdd: operator.pos,
}


class Formula:
    """``text``, a formula in one variable ``variable``, callable on a float array.

    Raises ValueError naming ``name`` (the key it came from) if the text is not a formula of
    the allowed form, names anything but the variable and :data:`CONSTANTS`, or calls anything
    but :data:`FUNCTIONS`.
    """

    def __init__(self, text: str, variable: str, name: str = "formula"):
        if not isinstance(text, str) or not text.strip():
            raise ValueError(f"{name}: expected a formula in {variable}, got {text!r}")
        if len(text) > MAX_LENGTH:
            raise ValueError(f"{name}: the formula is over {MAX_LENGTH} characters")
        self.text, self.variable, self.name = text, variable, name
        try:
            tree = ast.parse(text.strip(), mode="eval")
        except SyntaxError as exc:
            raise ValueError(f"{name}: {text!r} is not a formula ({exc.msg})") from None
        _check_form(tree.body, text, name)
        for node in ast.walk(tree.body):  # floats throughout: 9**9**9 overflows, not hangs
            if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
                node.value = float(node.value)
        self._tree = tree.body
        self._evaluator = simpleeval.SimpleEval(
            operators=_OPERATORS, functions=FUNCTIONS, names=dict(CONSTANTS)
        )
        self(np.linspace(0.0, 1.0, 3))  # unknown names and forms are refused here

    def __call__(self, values: np.ndarray) -> np.ndarray:
        """The formula at ``values`` (any shape), as a float array of that shape."""
        self._evaluator.names = {**CONSTANTS, self.variable: np.asarray(values, dtype=float)}
        try:
            with np.errstate(all="ignore"):  # non-finite results are the caller's to refuse
                result = self._evaluator.eval(self.text, previously_parsed=self._tree)
        except simpleeval.InvalidExpression as exc:
            raise ValueError(f"{self.name}: {_reason(exc, self.variable)}") from None
        except (TypeError, ZeroDivisionError, OverflowError) as exc:
            raise ValueError(f"{self.name}: {self.text!r} cannot be evaluated ({exc})") from None
        return np.broadcast_to(np.asarray(result, dtype=float), np.shape(values))

    def __repr__(self) -> str:
        return f"Formula({self.text!r}, {self.variable!r})"


def _check_form(node: ast.AST, text: str, name: str) -> None:
    """ValueError naming ``name`` unless every node of the tree is of an allowed form."""
    for sub in ast.walk(node):
        if isinstance(sub, ast.BinOp | ast.UnaryOp):
            allowed = type(sub.op) in _OPERATORS
        elif isinstance(sub, ast.Call):
            allowed = isinstance(sub.func, ast.Name) and not sub.keywords
        elif isinstance(sub, ast.Constant):
            allowed = isinstance(sub.value, int | float) and not isinstance(sub.value, bool)
        else:
            allowed = isinstance(sub, ast.Name | ast.Load | ast.operator | ast.unaryop)
        if not allowed:
            what = ast.get_source_segment(text.strip(), sub) or type(sub).__name__
            raise ValueError(f"{name}: not allowed in a formula: {what!r} in {text!r}")


def _reason(exc: simpleeval.InvalidExpression, variable: str) -> str:
    """One line on why a formula was refused."""
    if isinstance(exc, simpleeval.NameNotDefined):
        known = ", ".join([variable, *CONSTANTS])
        return f"unknown name {exc.name!r} (a formula may name {known})"
    if isinstance(exc, simpleeval.FunctionNotDefined):
        return f"unknown function {exc.func_name!r} (known: {', '.join(FUNCTIONS)})"
    return f"not allowed in a formula: {exc}"
