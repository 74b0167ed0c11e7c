"""Safe evaluation of the small arithmetic expressions used in rover descriptions.

Offsets such as ``[-l1, -l15]`` or ``0.5*l3`` are written with parameter names. They are
parsed once with :mod:`ast` (no ``eval``), checked to use only numbers, names, ``pi``,
``+ - * / **`` and unary ``±``, and evaluated on CasADi symbols or floats.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

# Longer expressions are refused before parsing (CPython's parser recurses on nesting).
MAX_EXPR_CHARS = 200
#: What evaluation parses: the longer expressions a structure generates from checked pieces
#: (a member's inertia with tube sizes as parameters); user input keeps MAX_EXPR_CHARS.
MAX_PARSED_CHARS = 4000

_BINOPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_UNOPS = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_ALLOWED = "numbers, parameter names, pi, + - * / ** and unary + -"
_WHAT = {ast.Mod: "'%'", ast.FloorDiv: "'//'", ast.MatMult: "'@'",
         ast.BitXor: "'^' (write powers as **)", ast.BitAnd: "'&'", ast.BitOr: "'|'",
         ast.LShift: "'<<'", ast.RShift: "'>>'", ast.Invert: "'~'", ast.Not: "'not'",
         ast.Compare: "a comparison", ast.IfExp: "if/else", ast.BoolOp: "and/or",
         ast.Call: "a function call", ast.Attribute: "an attribute", ast.Subscript: "indexing",
         ast.Lambda: "a lambda", ast.NamedExpr: "':='"}


def _q(text: str) -> str:
    """``text`` in quotes that it does not contain itself."""
    return f"'{text}'" if "'" not in text else f'"{text}"'


class ExprError(ValueError):
    """An expression that is not allowed, or has no finite real value (message for users)."""


def _refuse(text: str, node: ast.AST) -> ExprError:
    if isinstance(node, ast.Constant):
        v = node.value
        what = ("a quoted string (write the name without quotes)" if isinstance(v, str)
                else "a boolean" if isinstance(v, bool) else f"the constant {v!r}")
    elif isinstance(node, (ast.BinOp, ast.UnaryOp)):
        what = _WHAT.get(type(node.op), type(node.op).__name__)
    else:
        what = _WHAT.get(type(node), f"a {type(node).__name__.lower()}")
    return ExprError(f"{_q(text)} uses {what}; allowed: {_ALLOWED}")


@lru_cache(maxsize=4096)
def parse(text: str) -> ast.Expression:
    """Parse and check an expression.

    Raises
    ------
    ExprError
        If it is not valid syntax, is longer than ``MAX_PARSED_CHARS`` or uses anything but
        numbers, names, ``pi``, ``+ - * / **`` and unary ``±``.
    """
    if len(text) > MAX_PARSED_CHARS:
        raise ExprError(f"expression of {len(text)} characters; at most {MAX_PARSED_CHARS}")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError):
        raise ExprError(f"{_q(text)} is not a valid expression ({_ALLOWED})") from None
    for node in ast.walk(tree.body):
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise _refuse(text, node)
        elif isinstance(node, ast.BinOp):
            if type(node.op) not in _BINOPS:
                raise _refuse(text, node)
        elif isinstance(node, ast.UnaryOp):
            if type(node.op) not in _UNOPS:
                raise _refuse(text, node)
        elif not isinstance(node, (ast.Name, ast.Load, ast.operator, ast.unaryop)):
            raise _refuse(text, node)
    return tree


def names_in(text: str | float | int) -> set[str]:
    """Return the parameter names an expression refers to (``pi`` included when used).

    Raises
    ------
    ExprError
        As :func:`parse`, and for more than ``MAX_EXPR_CHARS`` characters (this is the check of
        what a user writes).
    """
    if isinstance(text, (int, float)):
        return set()
    text = str(text)
    if len(text) > MAX_EXPR_CHARS:  # what a user writes
        raise ExprError(f"expression of {len(text)} characters; at most {MAX_EXPR_CHARS}")
    return {n.id for n in ast.walk(parse(text)) if isinstance(n, ast.Name)}


def evaluate(text: str | float | int, env: Mapping[str, Any]) -> Any:
    """Evaluate ``text`` with names taken from ``env`` (CasADi symbols or floats).

    Raises
    ------
    KeyError
        If a name is not in ``env``.
    ExprError (a ValueError)
        If the expression uses anything but numbers, names and + - * / **.
    """
    if isinstance(text, bool):
        raise ExprError("a boolean is not a number")
    if isinstance(text, (int, float)):
        return float(text)
    tree = parse(str(text))

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id == "pi":
                return math.pi
            return env[node.id]
        if isinstance(node, ast.BinOp):
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        return _UNOPS[type(node.op)](ev(node.operand))  # UnaryOp: parse() allowed nothing else

    return ev(tree.body)


def value(text: str | float | int, env: Mapping[str, float]) -> float:
    """The finite real value of ``text`` with the numbers in ``env``.

    Every intermediate result must be a finite real number, so ``1/0``, ``10**10**10``,
    ``(-1)**0.5`` and ``1e308*10`` are refused rather than becoming inf, nan or complex.

    Raises
    ------
    ExprError
        If the expression is not allowed, names something not in ``env``, divides by zero,
        overflows or has no finite real value.
    """
    if isinstance(text, bool):
        raise ExprError("a boolean is not a number")
    if isinstance(text, (int, float)):
        try:
            x = float(text)
        except OverflowError:
            x = math.inf
        if not math.isfinite(x):
            raise ExprError(f"{text!r} is not a finite number")
        return x
    tree = parse(str(text))

    def check(x: Any) -> float:
        if isinstance(x, complex):
            raise ExprError(f"{_q(text)} has no real value at the parameter values")
        if not math.isfinite(x):
            raise ExprError(f"{_q(text)} is not finite at the parameter values")
        return float(x)

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Constant):
            try:
                return check(float(node.value))
            except OverflowError:  # an integer literal beyond the float range
                raise ExprError(f"{_q(text)} overflows (a number beyond 1e308)") from None
        if isinstance(node, ast.Name):
            if node.id == "pi":
                return math.pi
            if node.id not in env:
                raise ExprError(f"unknown parameter {node.id!r} in {_q(text)}")
            return check(float(env[node.id]))
        if isinstance(node, ast.BinOp):
            a, b = ev(node.left), ev(node.right)
            try:
                return check(_BINOPS[type(node.op)](a, b))
            except ZeroDivisionError:
                raise ExprError(f"{_q(text)} divides by zero at the parameter values") from None
            except OverflowError:
                raise ExprError(f"{_q(text)} overflows at the parameter values") from None
        return check(_UNOPS[type(node.op)](ev(node.operand)))

    return ev(tree.body)
