"""Safe arithmetic expressions for model parameters.

Model files let any number be written as an expression over the `[params]` table
(`stiffness = "m * (2 * pi * f)**2"`), so that one knob moves every value that depends on
it. The text comes from files people share, so it is parsed with :mod:`ast` and only a
small arithmetic grammar is evaluated: numbers, parameter names, ``+ - * / **``,
parentheses, ``pi``, ``sqrt``, ``sin``, ``cos``. Nothing is ever passed to ``eval()``.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable, Mapping

CONSTANTS: dict[str, float] = {"pi": math.pi}
FUNCTIONS: dict[str, Callable[[float], float]] = {
    "sqrt": math.sqrt,
    "sin": math.sin,
    "cos": math.cos,
}
_BINARY: dict[type[ast.operator], Callable[[float, float], float]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_UNARY: dict[type[ast.unaryop], Callable[[float], float]] = {
    ast.UAdd: operator.pos,
    ast.USub: operator.neg,
}
MAX_LENGTH = 400


class ExpressionError(ValueError):
    """An expression that cannot be evaluated; the message says why, without the location.

    The model loader adds the file, table and key before turning it into a ModelError.
    """


def evaluate(text: str, names: Mapping[str, float]) -> float:
    """Evaluate `text` with the parameter values in `names`; return a finite float."""
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"cannot parse expression {text!r}: {exc.msg}") from None
    try:
        value = _eval(tree.body, names)
    except ZeroDivisionError:
        raise ExpressionError(f"division by zero in {text!r}") from None
    except (OverflowError, ValueError) as exc:
        raise ExpressionError(f"{text!r}: {exc}") from None
    if isinstance(value, complex) or not math.isfinite(value):
        raise ExpressionError(f"{text!r} does not give a finite real number")
    return float(value)


def _eval(node: ast.AST, names: Mapping[str, float]) -> float:
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, int | float):
            raise ExpressionError(f"only numbers are allowed, not {node.value!r}")
        return float(node.value)
    if isinstance(node, ast.Name):
        if node.id in names:
            return float(names[node.id])
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        known = ", ".join(sorted(names)) or "none"
        raise ExpressionError(f"unknown name {node.id!r} (parameters: {known})")
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        left = _eval(node.left, names)
        right = _eval(node.right, names)
        if isinstance(node.op, ast.Pow) and abs(right) > 64:
            raise ExpressionError("exponent larger than 64")
        return _BINARY[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp) and type(node.op) in _UNARY:
        return _UNARY[type(node.op)](_eval(node.operand, names))
    if (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id in FUNCTIONS
        and len(node.args) == 1
        and not node.keywords
    ):
        return FUNCTIONS[node.func.id](_eval(node.args[0], names))
    raise ExpressionError(
        f"unsupported syntax {ast.unparse(node)!r} "
        "(allowed: numbers, parameter names, + - * / **, parentheses, pi, sqrt, sin, cos)"
    )
