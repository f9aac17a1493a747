"""Generic linear blocks: gain, sum, integrator, first-order lag.

Their ports take the unit of what they are wired to (``?``) unless a ``unit`` is given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rastflow.block import Block, Params, Port, SameUnit, State, UnitProduct, param
from rastflow.registry import register


@register
class Gain(Block):
    """Multiply by a constant: ``y = k * u``.

    Ports: input ``u``; output ``y`` (``unit`` if given). ``k`` is a plain number or a
    quantity (``k: 400 N/m``, in SI inside the run): with a unit, ``y`` is in that unit
    times the input's, which unit inference carries through (a plain-number gain is often
    a unit conversion, so its output's unit is ``unit`` or what it is wired to).
    """

    type_name = "gain"
    inputs = (Port("u", "?", doc="input"),)
    feedthrough = ("u",)

    @dataclass(frozen=True)
    class Params(Params):
        k: float = param("@k_unit", "gain: a plain number, or a quantity whose unit "
                                    "multiplies the input's (`400 N/m`)", 1.0)
        unit: str = param("1", "SI unit of the output", "?", kind="str")
        k_unit: str = param("1", "SI unit of `k` (default: the unit `k` is written in)",
                            "", kind="str")

        def validate(self):
            if self.k_unit not in ("", "1"):
                from rastflow.units import si_coherent

                if not si_coherent(self.k_unit):
                    raise ValueError(f"`k_unit` must be an SI unit (values are SI inside "
                                     f"the run), not {self.k_unit}; or write the unit with "
                                     f"`k` itself (`k: 0.4 kN/m`)")

    def __init__(self, params=None):
        super().__init__(params)
        self.outputs = (Port("y", self.params.unit, doc="k * u"),)

    def _k_unit(self) -> str:
        return self.params.k_unit or "1"

    def param_units(self) -> dict[str, str]:
        """``k``'s SI unit (what a new value set in place must be in)."""
        return {"k": self._k_unit()}

    def unit_rules(self):
        if self._k_unit() == "1":
            return []                   # a plain number: no unit carried through
        return [UnitProduct("y", (("u", 1.0),), self._k_unit())]

    @staticmethod
    def output(u, k):
        return k * u


@register
class Sum(Block):
    """Signed sum of N inputs: ``y = sum(sign_i * in_i)``; ``signs: "+-+"`` gives N = 3.

    Ports: inputs ``in1`` .. ``inN`` and output ``y``, all in ``unit``.
    """

    type_name = "sum"

    @dataclass(frozen=True)
    class Params(Params):
        signs: str = param("1", "one `+` or `-` per input, e.g. `+-`", "++", kind="str")
        unit: str = param("1", "SI unit of inputs and output", "?", kind="str")

        def validate(self):
            if not self.signs or set(self.signs) - {"+", "-"}:
                raise ValueError(f"`signs` must be a string of + and -, not {self.signs!r}")

    def __init__(self, params=None):
        super().__init__(params)
        n = len(self.params.signs)
        self.inputs = tuple(Port(f"in{i + 1}", self.params.unit, doc=f"input {i + 1}")
                            for i in range(n))
        self.outputs = (Port("y", self.params.unit, doc="signed sum"),)
        self.feedthrough = tuple(p.name for p in self.inputs)

    def unit_rules(self):
        return [SameUnit(tuple(p.name for p in self.inputs) + ("y",))]

    def derived(self):
        return {"gains": np.array([1.0 if s == "+" else -1.0 for s in self.params.signs])}

    def inline_source(self, kernel: str, refs: list[str]) -> str | None:
        """The output kernel unrolled for generated Python code: ``0.0 + a - b``, which is
        bit for bit ``output`` (adding ``-1.0 * u`` is subtracting ``u``; the leading
        ``0.0 +`` keeps the kernel's treatment of -0.0)."""
        if kernel != "output":
            return None
        terms = "".join(f" {'+' if s == '+' else '-'} {r}"
                        for s, r in zip(self.params.signs, refs[1:], strict=True))
        return f"(0.0{terms})"

    @staticmethod
    def output(gains, *u):
        total = 0.0
        for i in range(len(u)):
            total += gains[i] * u[i]
        return float(total)  # a Python float downstream, not a numpy scalar


@register
class Integrator(Block):
    """Continuous integrator: ``dx/dt = u``, ``y = x``.

    Ports: input ``u``; output ``y``. State ``x`` (``initial: {x: ...}``).
    """

    type_name = "integrator"
    inputs = (Port("u", "?", doc="rate"),)

    @dataclass(frozen=True)
    class Params(Params):
        unit: str = param("1", "SI unit of the output (and state)", "?", kind="str")
        atol: float = param("@unit", "absolute tolerance of the state in variable-step "
                            "runs (0: the diagram's simulation.atol)", 0.0, nonnegative=True)

    def __init__(self, params=None):
        super().__init__(params)
        self.outputs = (Port("y", self.params.unit, doc="the integral"),)
        written = self.params.atol > 0.0
        self.states = (State("x", self.params.unit, atol=self.params.atol if written else None,
                             atol_absolute=written, doc="integral"),)

    def unit_rules(self):
        return [UnitProduct("y", (("u", 1.0),), "s")]

    @staticmethod
    def output(x):
        return x

    @staticmethod
    def derivative(u):
        return u


@register
class FirstOrderLag(Block):
    """First-order lag ``tau * dy/dt = u - y``: a first-order low-pass filter (a
    measurement filter, an actuator lag).

    Ports: input ``u``; output ``y``. State ``y``.
    """

    type_name = "first_order_lag"
    inputs = (Port("u", "?", doc="input"),)

    @dataclass(frozen=True)
    class Params(Params):
        tau: float = param("s", "time constant", 1e-3, positive=True)
        unit: str = param("1", "SI unit of input and output", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        self.inputs = (Port("u", self.params.unit, doc="input"),)
        self.outputs = (Port("y", self.params.unit, doc="lagged input"),)
        self.states = (State("y", self.params.unit, doc="lagged input"),)

    def unit_rules(self):
        return [SameUnit(("u", "y"))]

    @staticmethod
    def output(y):
        return y

    @staticmethod
    def derivative(y, u, tau):
        return (u - y) / tau


@register
class SecondOrder(Block):
    """Second-order lag ``y'' + 2*zeta*omega*y' + omega^2*y = omega^2*u`` (servo-valve
    spool dynamics in the form Moog quotes).

    Ports: input ``u``; output ``y`` (same unit). States ``y``, ``y_dot``.
    """

    type_name = "second_order"

    @dataclass(frozen=True)
    class Params(Params):
        omega: float = param("rad/s", "natural angular frequency", 1.0, positive=True)
        zeta: float = param("1", "damping ratio", 0.7, nonnegative=True)
        unit: str = param("1", "SI unit of input and output", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        unit = self.params.unit
        rate = f"{unit}/s" if unit not in ("?", "1") else ("1/s" if unit == "1" else "?")
        self.inputs = (Port("u", unit, doc="command"),)
        self.outputs = (Port("y", unit, doc="response"),)
        self.states = (State("y", unit, doc="response"),
                       State("y_dot", rate, doc="rate of the response"))

    def unit_rules(self):
        return [SameUnit(("u", "y"))]

    @staticmethod
    def output(y):
        return y

    @staticmethod
    def derivative(y, y_dot, u, omega, zeta):
        return y_dot, omega * omega * (u - y) - 2.0 * zeta * omega * y_dot
