"""Discrete-time blocks: unit delay and zero-order hold (sampled at ``period``/``offset``)."""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, SameUnit, State, param
from rastflow.registry import register


@register
class UnitDelay(Block):
    """One-sample delay: ``y[k] = x[k]``, ``x[k+1] = u[k]``. No feedthrough.

    Ports: input ``u``; output ``y``. Discrete state ``x``.
    """

    type_name = "unit_delay"

    @dataclass(frozen=True)
    class Params(Params):
        period: float = param("s", "sample period", 1e-3, positive=True)
        offset: float = param("s", "sample offset", 0.0, nonnegative=True)
        unit: str = param("1", "SI unit of input and output", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        self.inputs = (Port("u", self.params.unit, doc="input"),)
        self.outputs = (Port("y", self.params.unit, doc="input one sample ago"),)
        self.discrete_states = (State("x", self.params.unit, doc="stored sample"),)

    def unit_rules(self):
        return [SameUnit(("u", "y"))]

    @staticmethod
    def output(x):
        return x

    @staticmethod
    def update(u):
        return u


@register
class ZeroOrderHold(Block):
    """Sample the input at each hit and hold it: ``y = u(t_k)`` for ``t_k <= t < t_k+1``.

    Ports: input ``u``; output ``y``.
    """

    type_name = "zero_order_hold"

    @dataclass(frozen=True)
    class Params(Params):
        period: float = param("s", "sample period", 1e-3, positive=True)
        offset: float = param("s", "sample offset", 0.0, nonnegative=True)
        unit: str = param("1", "SI unit of input and output", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        self.inputs = (Port("u", self.params.unit, doc="input"),)
        self.outputs = (Port("y", self.params.unit, doc="held sample"),)
        self.feedthrough = ("u",)

    def unit_rules(self):
        return [SameUnit(("u", "y"))]

    @staticmethod
    def output(u):
        return u
