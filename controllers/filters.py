"""Measurement filters of the controller: continuous or discrete first-order lags."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, SameUnit, State, param
from rastflow.registry import register

from .sampling import offset_param, period_param, sample_time_of


@register
class MeasurementFilter(Block):
    """First-order measurement filter ``tau y' = u - y`` (physics.md §4: the tension
    through a 2 ms lag), continuous or discrete.

    Continuous (``period: 0``): exactly ``first_order_lag``. Discrete (``period = T > 0``):
    the zero-order-hold equivalent ``y[k+1] = a y[k] + (1 - a) u[k]``, ``a = exp(-T/tau)``,
    exact for an input held over each sample, stable for every T, output held between hits.
    Neither form has feedthrough (the discrete output at a hit is ``y[k]``, from inputs up
    to the previous hit).

    Start ``y`` at the expected measurement (``initial: {y: 850 lbf}``) to avoid a start-up
    transient.

    ==========  ======  ==================================
    port        unit    meaning
    ==========  ======  ==================================
    ``u``       unit    raw measurement (in)
    ``y``       unit    filtered measurement (out)
    ==========  ======  ==================================
    """

    type_name = "measurement_filter"

    @dataclass(frozen=True)
    class Params(Params):
        tau: float = param("s", "filter time constant", 2e-3, positive=True)
        unit: str = param("1", "SI unit of input and output", "?", kind="str")
        period: float = period_param()
        offset: float = offset_param()

    def __init__(self, params=None):
        super().__init__(params)
        unit = self.params.unit
        self.inputs = (Port("u", unit, doc="raw measurement"),)
        self.outputs = (Port("y", unit, doc="filtered measurement"),)
        lagged = State("y", unit, doc="filtered measurement")
        if self.params.period > 0:
            self.discrete_states = (lagged,)
        else:
            self.states = (lagged,)

    def sample_time(self):
        return sample_time_of(self.params)

    def unit_rules(self):
        return [SameUnit(("u", "y"))]

    def derived(self):
        return {"a_hold": math.exp(-self.params.period / self.params.tau)}

    @staticmethod
    def output(y):
        return y

    @staticmethod
    def derivative(y, u, tau):
        return (u - y) / tau

    @staticmethod
    def update(y, u, a_hold):
        return a_hold * y + (1.0 - a_hold) * u
