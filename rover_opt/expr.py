"""Safe evaluation of the small arithmetic expressions used in rover descriptions.

Offsets such as ``[-l1, -l15]`` or ``0.5*l3`` are written with parameter names. They are
parsed once with :mod:`ast` (no ``eval``) and evaluated on CasADi symbols or floats.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Mapping
from typing import Any

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_UNOPS = {ast.USub: operator.neg, ast.UAdd: operator.pos}


def names_in(text: str | float | int) -> set[str]:
    """Return the parameter names an expression refers to."""
    if isinstance(text, (int, float)):
        return set()
    return {n.id for n in ast.walk(ast.parse(str(text), mode="eval")) if isinstance(n, ast.Name)}


def evaluate(text: str | float | int, env: Mapping[str, Any]) -> Any:
    """Evaluate ``text`` with names taken from ``env``.

    Raises
    ------
    KeyError
        If a name is not in ``env``.
    ValueError
        If the expression uses anything but numbers, names and + - * / **.
    """
    if isinstance(text, bool):
        raise ValueError("a boolean is not a number")
    if isinstance(text, (int, float)):
        return float(text)
    tree = ast.parse(str(text), mode="eval")

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id == "pi":
                return math.pi
            return env[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _UNOPS:
            return _UNOPS[type(node.op)](ev(node.operand))
        raise ValueError(f"'{text}' uses something other than numbers, names and + - * / **")

    return ev(tree)
