"""Expressions a diagram may write (the ``expr`` block): parsed, never evaluated as Python.

An expression is read with :mod:`ast` and accepted only if every node is on a short list:
numbers, names, ``+ - * / **``, comparisons, ``and``/``or``/``not``, ``a if c else b`` and
calls of the functions in :data:`FUNCTIONS` (``where(c, a, b)``, ``min``, ``max``, ``abs``,
``sqrt``, ``exp``, ``log``, trigonometric and hyperbolic functions). No attribute, subscript,
string, lambda or call of anything else passes, and no ``eval`` ever runs on the text: the
source that runs is written here, from the checked tree (numpy's functions for the calls, so
the generated Python and numba code and the interpreted kernel compute the same thing).

Bounds (the reliability issue's rule for input that costs): at most
:data:`MAX_EXPR_CHARS` characters and :data:`MAX_EXPR_NODES` tree nodes; a power of a
quantity with a dimension needs a plain-number exponent.

:func:`dimension_of` checks the dimensions with pint, symbolically (no value is computed,
so ``1/(x - 1)`` is checked at x = 1 as anywhere): sums, comparisons, ``min``/``max`` and
the branches of a choice agree; ``exp``, ``log`` and the trigonometric functions take
dimensionless arguments (``sin``, ``cos``, ``tan`` an angle too: rastflow's radian has a
dimension of its own); ``sqrt`` halves the exponents. A name of unknown unit (``?``)
makes the whole result unknown: nothing is checked then.
"""

from __future__ import annotations

import ast
import difflib
import keyword
import math
import warnings
from dataclasses import dataclass
from typing import Any

MAX_EXPR_CHARS = 4000
MAX_EXPR_NODES = 1000
#: nesting of operations (the written source parenthesizes each: Python reads 200 levels)
MAX_EXPR_DEPTH = 100

#: callable name -> (source it becomes, number of arguments; None: two or more)
FUNCTIONS: dict[str, tuple[str, int | None]] = {
    "sqrt": ("np.sqrt", 1), "exp": ("np.exp", 1), "log": ("np.log", 1),
    "log10": ("np.log10", 1), "sin": ("np.sin", 1), "cos": ("np.cos", 1),
    "tan": ("np.tan", 1), "asin": ("np.arcsin", 1), "acos": ("np.arccos", 1),
    "atan": ("np.arctan", 1), "atan2": ("np.arctan2", 2), "sinh": ("np.sinh", 1),
    "cosh": ("np.cosh", 1), "tanh": ("np.tanh", 1), "hypot": ("np.hypot", 2),
    "abs": ("abs", 1), "sign": ("np.sign", 1), "min": ("min", None), "max": ("max", None),
    "where": ("", 3),
}
#: names an expression may use without declaring them
CONSTANTS = {"pi": "3.141592653589793"}

_DIMENSIONLESS_IN = {"exp", "log", "log10", "sin", "cos", "tan", "asin", "acos", "atan",
                     "sinh", "cosh", "tanh"}
_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_CMPOPS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==",
           ast.NotEq: "!="}


class ExprError(ValueError):
    """An expression that is not accepted; ``col`` is 1-based in the expression (0: none)."""

    def __init__(self, message: str, col: int = 0):
        super().__init__(message)
        self.message = message
        self.col = col


@dataclass(frozen=True)
class Expression:
    """A checked expression: its text, the names it reads (in first-use order) and the
    Python source it runs as (names as written)."""

    text: str
    names: tuple[str, ...]
    source: str
    tree: Any          # the checked ast.Expression

    def substitute(self, refs: dict[str, str]) -> str:
        """The source with each name replaced by the source text ``refs[name]``."""
        return _emit(self.tree.body, refs)


def _col(node: ast.AST) -> int:
    return getattr(node, "col_offset", -1) + 1


def parse_expression(text: str, names: tuple[str, ...] | list[str]) -> Expression:
    """Check ``text`` against the rules of the module docstring; ``names`` are those it may
    read (inputs and parameters). Raises :class:`ExprError`."""
    if not isinstance(text, str) or not text.strip():
        raise ExprError("the expression is empty")
    if len(text) > MAX_EXPR_CHARS:
        raise ExprError(f"the expression is {len(text)} characters long; at most "
                        f"{MAX_EXPR_CHARS} are read")
    flat = " ".join(text.splitlines())
    try:
        with warnings.catch_warnings():
            # Python's own warnings about the text ("invalid decimal literal") are not the
            # user's error message; a real mistake is the SyntaxError below
            warnings.simplefilter("ignore")
            tree = ast.parse(flat.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExprError(f"invalid expression: {exc.msg}", exc.offset or 0) from None
    except (RecursionError, MemoryError):
        raise ExprError("the expression is nested too deeply") from None
    count = sum(1 for _ in ast.walk(tree))
    if count > MAX_EXPR_NODES:
        raise ExprError(f"the expression has {count} parts; at most {MAX_EXPR_NODES} are read")
    if _depth(tree.body) > MAX_EXPR_DEPTH:
        raise ExprError(f"the expression nests more than {MAX_EXPR_DEPTH} operations deep")
    for name in names:
        check_name(name)
    allowed = set(names)
    used: list[str] = []
    called = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    for node in ast.walk(tree):
        if id(node) in called and isinstance(node, ast.Name):
            continue                     # a function's name, checked with its call
        _check_node(node, allowed, used)
    source = _emit(tree.body, {n: n for n in allowed})
    return Expression(text, tuple(used), source, tree)


#: names an input or a constant may not take: Python's words and what the source calls
RESERVED = frozenset(keyword.kwlist) | {"np", "abs", "min", "max", "True", "False",
                                        "None"} | set(FUNCTIONS) | set(CONSTANTS)


def check_name(name: str) -> None:
    """Refuse an input or constant name the expression's source could not carry."""
    if not name.isidentifier() or name in RESERVED or name.startswith("__"):
        raise ExprError(f"`{name}` cannot name an input or a parameter of an expression "
                        f"(a Python word or a name the expression's functions use)")


def _depth(node: ast.AST) -> int:
    """How deeply operations nest (iteratively: a deep tree is refused, not recursed)."""
    deepest, stack = 0, [(node, 1)]
    while stack:
        item, level = stack.pop()
        deepest = max(deepest, level)
        if level > MAX_EXPR_DEPTH:
            break
        stack.extend((child, level + 1) for child in ast.iter_child_nodes(item)
                     if not isinstance(child, (ast.expr_context, ast.operator, ast.unaryop,
                                               ast.cmpop, ast.boolop)))
    return deepest


def _check_node(node: ast.AST, allowed: set[str], used: list[str]) -> None:
    if isinstance(node, (ast.Expression, ast.Load, ast.And, ast.Or, ast.Not, ast.USub,
                         ast.UAdd, *_BINOPS, *_CMPOPS)):
        return
    if isinstance(node, ast.BinOp):
        if type(node.op) not in _BINOPS:
            hint = "; write powers as **" if isinstance(node.op, ast.BitXor) else ""
            raise ExprError(f"operator `{type(node.op).__name__}` is not allowed{hint}",
                            _col(node))
        return
    if isinstance(node, ast.UnaryOp):
        if not isinstance(node.op, (ast.USub, ast.UAdd, ast.Not)):
            raise ExprError(f"operator `{type(node.op).__name__}` is not allowed", _col(node))
        return
    if isinstance(node, (ast.Compare, ast.BoolOp, ast.IfExp)):
        if isinstance(node, ast.Compare) and any(type(op) not in _CMPOPS for op in node.ops):
            raise ExprError("only <, <=, >, >=, ==, != compare", _col(node))
        return
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            raise ExprError(f"{node.value!r}: only numbers are allowed as constants",
                            _col(node))
        try:
            finite = math.isfinite(float(node.value))
        except OverflowError:
            finite = False
        if not finite:
            raise ExprError("a number beyond the range of a float", _col(node))
        return
    if isinstance(node, ast.Name):
        if node.id in allowed or node.id in CONSTANTS:
            if node.id not in used:
                used.append(node.id)
            return
        if node.id in FUNCTIONS:
            raise ExprError(f"`{node.id}` is a function; call it as {node.id}(...)",
                            _col(node))
        near = difflib.get_close_matches(node.id, sorted(allowed), n=1)
        hint = (f"; did you mean `{near[0]}`?" if near else
                f"; the names are {', '.join(sorted(allowed)) or 'none'} (declare inputs "
                f"in `inputs`, parameters as block parameters)")
        raise ExprError(f"unknown name `{node.id}`{hint}", _col(node))
    if isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            what = node.func.id if isinstance(node.func, ast.Name) else "this"
            raise ExprError(f"`{what}` cannot be called; the functions are "
                            f"{', '.join(sorted(FUNCTIONS))}", _col(node))
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise ExprError(f"{node.func.id}() takes plain positional arguments", _col(node))
        _source, arity = FUNCTIONS[node.func.id]
        if arity is None and len(node.args) < 2:
            raise ExprError(f"{node.func.id}() takes two or more arguments", _col(node))
        if arity is not None and len(node.args) != arity:
            raise ExprError(f"{node.func.id}() takes {arity} argument"
                            f"{'s' if arity > 1 else ''}, not {len(node.args)}", _col(node))
        return
    what = {ast.Attribute: "attribute access", ast.Subscript: "indexing",
            ast.Lambda: "lambda", ast.Tuple: "a tuple", ast.List: "a list"}.get(
        type(node), type(node).__name__)
    raise ExprError(f"{what} is not allowed in an expression", _col(node))


def _emit(node: ast.AST, refs: dict[str, str]) -> str:
    """Python source of a checked node, fully parenthesized (the order of operations of
    the text, whatever the substituted references are)."""
    if isinstance(node, ast.Constant):
        return repr(float(node.value))
    if isinstance(node, ast.Name):
        return refs[node.id] if node.id in refs else CONSTANTS[node.id]
    if isinstance(node, ast.BinOp):
        if isinstance(node.op, ast.Pow):
            # numpy's power: a negative base to a fractional power is NaN (reported as a
            # non-finite run), as in the numba code, not Python's complex number
            return f"np.power({_emit(node.left, refs)}, {_emit(node.right, refs)})"
        return f"({_emit(node.left, refs)} {_BINOPS[type(node.op)]} {_emit(node.right, refs)})"
    if isinstance(node, ast.UnaryOp):
        op = {ast.USub: "-", ast.UAdd: "+", ast.Not: "not "}[type(node.op)]
        return f"({op}{_emit(node.operand, refs)})"
    if isinstance(node, ast.Compare):
        parts = [_emit(node.left, refs)]
        for op, right in zip(node.ops, node.comparators, strict=True):
            parts += [_CMPOPS[type(op)], _emit(right, refs)]
        return f"({' '.join(parts)})"
    if isinstance(node, ast.BoolOp):
        word = " and " if isinstance(node.op, ast.And) else " or "
        return f"({word.join(_emit(v, refs) for v in node.values)})"
    if isinstance(node, ast.IfExp):
        return (f"({_emit(node.body, refs)} if {_emit(node.test, refs)} else "
                f"{_emit(node.orelse, refs)})")
    if isinstance(node, ast.Call):
        name = node.func.id
        args = [_emit(a, refs) for a in node.args]
        if name == "where":
            return f"({args[1]} if {args[0]} else {args[2]})"
        return f"{FUNCTIONS[name][0]}({', '.join(args)})"
    raise AssertionError(f"unchecked node {type(node).__name__}")  # pragma: no cover


# -- dimensions ---------------------------------------------------------------------------

_UNKNOWN = object()


def dimension_of(expr: Expression, units: dict[str, str]):
    """The pint unit of ``expr`` given each name's unit string (``?``: unknown), or None
    when a name it reads has an unknown unit. Raises :class:`ExprError` on a mismatch."""
    from rastflow.units import WILDCARD, registry

    ureg = registry()
    known: dict[str, Any] = {}
    for name in expr.names:
        unit = units.get(name, "1") if name not in CONSTANTS else "1"
        if unit == WILDCARD:
            return None
        known[name] = ureg.dimensionless if unit in ("", "1") else ureg.Unit(unit)
    out = _dim(expr.tree.body, known, ureg)
    return None if out is _UNKNOWN else out


def _text(unit) -> str:
    text = f"{unit:~C}" if unit is not None else "?"
    return text if text and text != "dimensionless" else "1 (dimensionless)"


def _same(a, b, what: str, node: ast.AST):
    if a.dimensionality != b.dimensionality:
        raise ExprError(f"{what} of {_text(a)} and {_text(b)}: the dimensions differ",
                        _col(node))
    return a


def _dim(node: ast.AST, known: dict[str, Any], ureg):
    one = ureg.dimensionless
    if isinstance(node, ast.Constant):
        return one
    if isinstance(node, ast.Name):
        return known.get(node.id, one)
    if isinstance(node, ast.UnaryOp):
        inner = _dim(node.operand, known, ureg)
        return one if isinstance(node.op, ast.Not) else inner
    if isinstance(node, ast.BinOp):
        left = _dim(node.left, known, ureg)
        if isinstance(node.op, ast.Pow):
            right = _dim(node.right, known, ureg)
            if right.dimensionality:
                raise ExprError(f"a power's exponent must be dimensionless, not "
                                f"{_text(right)}", _col(node.right))
            if not left.dimensionality:
                return one
            exponent = _literal(node.right)
            if exponent is None:
                raise ExprError(f"a power of {_text(left)} needs a plain-number exponent "
                                f"(its unit would depend on the value)", _col(node.right))
            return left ** exponent
        right = _dim(node.right, known, ureg)
        if isinstance(node.op, (ast.Add, ast.Sub)):
            word = "a sum" if isinstance(node.op, ast.Add) else "a difference"
            return _same(left, right, word, node)
        return left * right if isinstance(node.op, ast.Mult) else left / right
    if isinstance(node, ast.Compare):
        first = _dim(node.left, known, ureg)
        for right in node.comparators:
            _same(first, _dim(right, known, ureg), "a comparison", node)
        return one
    if isinstance(node, ast.BoolOp):
        for value in node.values:
            _dim(value, known, ureg)
        return one
    if isinstance(node, ast.IfExp):
        _dim(node.test, known, ureg)
        return _same(_dim(node.body, known, ureg), _dim(node.orelse, known, ureg),
                     "the two branches", node)
    if isinstance(node, ast.Call):
        name = node.func.id
        args = [_dim(a, known, ureg) for a in node.args]
        if name == "where":
            return _same(args[1], args[2], "where()'s two values", node)
        if name in _DIMENSIONLESS_IN:
            angle = name in ("sin", "cos", "tan") and \
                args[0].dimensionality == ureg.radian.dimensionality
            if args[0].dimensionality and not angle:
                raise ExprError(f"{name}() takes a dimensionless argument"
                                f"{' or an angle' if name in ('sin', 'cos', 'tan') else ''}, "
                                f"not {_text(args[0])}", _col(node))
            return one
        if name == "sqrt":
            return args[0] ** 0.5
        if name in ("atan2",):
            _same(args[0], args[1], f"{name}()'s arguments", node)
            return one
        if name == "sign":
            return one
        first = args[0]
        for other in args[1:]:
            _same(first, other, f"{name}()'s arguments", node)
        return first
    raise AssertionError(f"unchecked node {type(node).__name__}")  # pragma: no cover


def _literal(node: ast.AST) -> float | None:
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        inner = _literal(node.operand)
        if inner is None:
            return None
        return -inner if isinstance(node.op, ast.USub) else inner
    return None


def si_unit_text(unit) -> str:
    """The SI base-unit text of a pint unit (``kg*m/s**2`` for N), ``1`` if dimensionless."""

    base = (1.0 * unit).to_base_units().units
    text = f"{base:~C}"
    return text if text and text != "dimensionless" else "1"


def kernel_function(expr: Expression, args: tuple[str, ...]):
    """A plain function ``f(*args) -> value`` computing ``expr`` (the interpreted kernel),
    from the checked source: no text of the user is executed as written."""
    import numpy as np

    params = ", ".join(args)
    code = compile(f"def expr_kernel({params}):\n    return {expr.source}\n",
                   "<rastflow expression>", "exec")
    namespace: dict[str, Any] = {"np": np}
    exec(code, namespace)  # noqa: S102 - source written by _emit from a checked tree
    return namespace["expr_kernel"]
