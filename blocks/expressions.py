"""Products, quotients and expressions of signals: ``product``, ``divide`` and ``expr``.

The textbook systems that are not linear (Van der Pol's ``mu*(1 - x**2)*v``, a reaction
rate ``k*a*b``, a valve's ``Cd*A*sqrt(dp)``) are written with these instead of Python.
Each compiles into the generated model code like any kernel, for the numba backend too:
the generated code holds the arithmetic itself (the blocks' ``inline_source``), and the
interpreted kernels compute the same source.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from rastflow.block import Block, Params, Port, UnitFunction, UnitProduct, param
from rastflow.registry import register

_ITEM = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[\s*([^\]]*?)\s*\])?\s*$")


def _factors(ops: str) -> str:
    if not ops or set(ops) - {"*", "/"}:
        raise ValueError(f"`ops` must be a string of * and /, one per input, not {ops!r}")
    return ops


@register
class Product(Block):
    """Product and quotient of N inputs: ``ops: "**/"`` gives ``y = in1 * in2 / in3``.

    Ports: inputs ``in1`` .. ``inN`` (``ops`` has one ``*`` or ``/`` per input; the first
    input's ``/`` means ``1 / in1``) and output ``y`` in ``unit`` (by default the product
    of the inputs' units, as unit inference finds them from what they are wired to).
    """

    type_name = "product"

    @dataclass(frozen=True)
    class Params(Params):
        ops: str = param("1", "one `*` or `/` per input, e.g. `**/`", "**", kind="str")
        unit: str = param("1", "SI unit of the output", "?", kind="str")

        def validate(self):
            _factors(self.ops)

    def __init__(self, params=None):
        super().__init__(params)
        n = len(self.params.ops)
        self.inputs = tuple(Port(f"in{i + 1}", "?", doc=f"factor {i + 1}") for i in range(n))
        self.outputs = (Port("y", self.params.unit, doc="product"),)
        self.feedthrough = tuple(p.name for p in self.inputs)

    def derived(self):
        return {"powers": np.array([1.0 if op == "*" else -1.0 for op in self.params.ops])}

    def unit_rules(self):
        return [UnitProduct("y", tuple((p.name, 1.0 if op == "*" else -1.0)
                                       for p, op in zip(self.inputs, self.params.ops,
                                                        strict=True)))]

    #: the inlined source is valid numba code too
    inline_numba: ClassVar[bool] = True

    def inline_source(self, kernel: str, refs: list[str]) -> str | None:
        """``(1.0 * a * b / c)``: left to right, as the kernel computes it."""
        if kernel != "output":
            return None
        terms = "".join(f" {op} {r}" for op, r in zip(self.params.ops, refs[1:], strict=True))
        return f"(1.0{terms})"

    @staticmethod
    def output(powers, *u):
        total = 1.0
        for i in range(len(u)):
            total = total * u[i] if powers[i] > 0.0 else total / u[i]
        return float(total)


@register
class Divide(Block):
    """Quotient of two signals: ``y = num / den``.

    Ports: inputs ``num`` and ``den``; output ``y`` in ``unit`` (by default the quotient
    of the inputs' units, as unit inference finds them). A zero ``den`` stops the run with
    a division error (the python backend) or a non-finite value (numba).
    """

    type_name = "divide"
    inputs = (Port("num", "?", doc="numerator"), Port("den", "?", doc="denominator"))
    feedthrough = ("num", "den")
    inline_numba: ClassVar[bool] = True

    @dataclass(frozen=True)
    class Params(Params):
        unit: str = param("1", "SI unit of the output", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        self.outputs = (Port("y", self.params.unit, doc="num / den"),)

    def unit_rules(self):
        return [UnitProduct("y", (("num", 1.0), ("den", -1.0)))]

    @staticmethod
    def output(num, den):
        return num / den


def _inputs(text: str) -> tuple[tuple[str, str], ...]:
    """``"x [m], v [m/s]"`` -> ((x, m), (v, m/s)); an input without ``[unit]`` takes the
    unit of what it is wired to (``?``)."""
    out: list[tuple[str, str]] = []
    for item in text.split(","):
        if not item.strip():
            continue
        match = _ITEM.match(item)
        if match is None:
            raise ValueError(f"`inputs`: {item.strip()!r} is not `name` or `name [unit]` "
                             f"(e.g. \"x [m], v [m/s]\")")
        name, unit = match.group(1), (match.group(2) or "?")
        if name in [n for n, _ in out]:
            raise ValueError(f"`inputs`: `{name}` is named twice")
        _check_unit(unit or "1", f"`inputs`: `{name}`")
        out.append((name, unit or "1"))
    return tuple(out)


def _check_unit(unit: str, what: str) -> None:
    """A unit string within the bounds of a quantity and known to pint, or ValueError."""
    from rastflow.errors import RastflowError
    from rastflow.units import check_unit

    try:
        check_unit(unit)
    except RastflowError as exc:
        raise ValueError(f"{what}: {exc.message}") from None


@register
class Expr(Block):
    """An expression of inputs and parameters: ``expr: "mu*(1 - x**2)*v - x"``.

    ``inputs: "x [1], v [1/s]"`` names the input ports in order, each with its unit in
    brackets (without one it takes the unit of what it is wired to, and the expression's
    dimensions are then not checked). Every other parameter of the block is a named
    constant of the expression, a number or a quantity (``mu: 1000 1/s``, ``mu: $mu``), in
    SI inside the run and settable like any parameter (``--set vdp.mu=...``).

    The expression takes numbers, names, ``+ - * / **``, comparisons, ``and``/``or``/
    ``not``, ``a if c else b``, ``where(c, a, b)``, ``min``, ``max``, ``abs``, ``sign``,
    ``sqrt``, ``exp``, ``log``, ``log10``, ``sin`` ... ``tanh``, ``atan2``, ``hypot`` and
    the constant ``pi``; see :mod:`rastflow.expr` (no ``eval``; bounded in size). Its
    dimensions are checked at load from the inputs' and constants' units; output ``y`` is
    in ``unit``, which the expression must match (by default the unit it computes).

    Values are SI on every wire, so the expression is written for SI values.
    """

    type_name = "expr"
    #: parameters not declared below are the expression's constants (see compile)
    extra_params: ClassVar[str] = "constants"
    inline_numba: ClassVar[bool] = True

    @dataclass(frozen=True)
    class Params(Params):
        expr: str = param("1", "the expression, e.g. `mu*(1 - x**2)*v - x`", "u", kind="str")
        inputs: str = param("1", "input ports in order, each `name [unit]`, e.g. "
                                 "`x [m], v [m/s]`", "u", kind="str")
        unit: str = param("1", "SI unit of the output (default: what the expression "
                               "computes)", "?", kind="str")
        constants: tuple = param("1", "not written by this name: every other parameter "
                                      "of the block (`mu: 1000 1/s`) is a constant of "
                                      "the expression", (), kind="extra")

        def validate(self):
            from rastflow.expr import ExprError, check_name, dimension_of, parse_expression

            ports = _inputs(self.inputs)
            _check_unit(self.unit, "`unit`")
            names = [n for n, _ in ports]
            for name, _value, _unit in self.constants:
                if name in names:
                    raise ValueError(f"`{name}` is both an input and a parameter")
            try:
                for name in names + [n for n, _v, _u in self.constants]:
                    check_name(name)
            except ExprError as exc:
                raise ValueError(f"`expr`: {exc.message}") from None
            names += [n for n, _v, _u in self.constants]
            try:
                expr = parse_expression(self.expr, names)
                units = dict(ports) | {n: u for n, _v, u in self.constants}
                result = dimension_of(expr, units)
            except ExprError as exc:
                at = f" (at column {exc.col})" if exc.col else ""
                raise ValueError(f"`expr`: {exc.message}{at}") from None
            if result is not None and self.unit not in ("?",):
                from rastflow.units import registry

                ureg = registry()
                want = ureg.dimensionless if self.unit in ("", "1") else ureg.Unit(self.unit)
                if want.dimensionality != result.dimensionality:
                    from rastflow.expr import _text

                    raise ValueError(f"`expr` computes {_text(result)}, but `unit` is "
                                     f"{self.unit}: the dimensions differ")

    def __init__(self, params=None):
        from rastflow.expr import dimension_of, parse_expression, si_unit_text

        super().__init__(params)
        ports = _inputs(self.params.inputs)
        self._args = tuple(n for n, _ in ports) + tuple(n for n, _v, _u in self.params.constants)
        self._expr = parse_expression(self.params.expr, self._args)
        unit = self.params.unit
        if unit == "?":
            result = dimension_of(self._expr, dict(ports) | {n: u for n, _v, u
                                                            in self.params.constants})
            unit = si_unit_text(result) if result is not None else "?"
        self.inputs = tuple(Port(n, u, doc=f"input `{n}`") for n, u in ports)
        self.outputs = (Port("y", unit, doc=self.params.expr),)
        self.feedthrough = tuple(n for n, _ in ports)
        self._kernel = _ExprKernel(self.params.expr, self._args)

    def derived(self):
        return {name: float(value) for name, value, _unit in self.params.constants}

    def param_units(self) -> dict[str, str]:
        """The SI unit of each constant (what ``with_params`` converts a new value to)."""
        return {name: unit for name, _value, unit in self.params.constants}

    def unit_rules(self):
        """Inputs left without a unit: the expression's dimensions are checked, and its
        output's unit found, once unit inference knows what they are wired to."""
        open_inputs = [p.name for p in self.inputs if p.unit == "?"]
        if not open_inputs:
            return []
        expr, constants = self._expr, self.params.constants
        declared = {p.name: p.unit for p in self.inputs}
        want = self.params.unit

        def result(units: dict[str, str]) -> str:
            from rastflow.expr import ExprError, _text, dimension_of, si_unit_text
            from rastflow.units import registry

            try:
                dim = dimension_of(expr, declared | units | {n: u for n, _v, u in constants})
            except ExprError as exc:
                at = f" (at column {exc.col})" if exc.col else ""
                raise ValueError(f"`expr`: {exc.message}{at}") from None
            if want != "?":
                ureg = registry()
                unit = ureg.dimensionless if want in ("", "1") else ureg.Unit(want)
                if unit.dimensionality != dim.dimensionality:
                    raise ValueError(f"`expr` computes {_text(dim)}, but `unit` is {want}: "
                                     f"the dimensions differ")
                return want
            return si_unit_text(dim)

        return [UnitFunction("y", tuple(p.name for p in self.inputs), result)]

    def kernel(self, name: str):
        return self._kernel if name == "output" else None

    def inline_source(self, kernel: str, refs: list[str]) -> str | None:
        if kernel != "output":
            return None
        return self._expr.substitute(dict(zip(self._args, refs, strict=True)))


class _ExprKernel:
    """The interpreted output kernel of one expression: a function of the inputs and the
    constants, built from the checked source; pickles as its text (a worker rebuilds it)."""

    def __init__(self, text: str, args: tuple[str, ...]):
        import hashlib
        import inspect

        from rastflow.expr import kernel_function, parse_expression

        self.text, self.args = text, args
        self._fn = kernel_function(parse_expression(text, args), args)
        self.__signature__ = inspect.Signature(
            [inspect.Parameter(a, inspect.Parameter.POSITIONAL_OR_KEYWORD) for a in args])
        digest = hashlib.sha256(repr((text, args)).encode()).hexdigest()[:16]
        self.__qualname__ = self.__name__ = f"expr_{digest}"
        self.__module__ = "rastflow.expr"

    def __call__(self, *values):
        return self._fn(*values)

    def __reduce__(self):
        return (_ExprKernel, (self.text, self.args))

    def __eq__(self, other) -> bool:
        return isinstance(other, _ExprKernel) and (self.text, self.args) == (other.text,
                                                                              other.args)

    def __hash__(self) -> int:
        return hash((self.text, self.args))
