"""A PI controller that runs continuous (analog) or discrete (digital, at ``period``)."""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, SameUnit, SampleTime, State, param
from rastflow.numerics import saturate
from rastflow.registry import register


def _windup_rate(e, u_raw, u_min, u_max):
    """Conditional integration: stop integrating while saturated and the error pushes
    further into the saturation (anti-windup)."""
    if (u_raw > u_max and e > 0.0) or (u_raw < u_min and e < 0.0):
        return 0.0
    return e


@register
class PI(Block):
    """PI control ``u = sat(Kp*e + Ki*I)`` with ``e = ref - meas`` and anti-windup.

    Continuous (``period: 0``): ``dI/dt = e`` (held at 0 while saturated further).
    Discrete (``period > 0``): sampled at ``offset + k*period``, ``I[k+1] = I[k] + T*e[k]``
    (forward Euler), output held between samples.

    ==========  ======  ================================
    port        unit    meaning
    ==========  ======  ================================
    ``ref``     unit    set point (in)
    ``meas``    unit    measurement (in)
    ``u``       out     command, clamped to [u_min, u_max] (out)
    ``e``       unit    control error ref - meas (out)
    ==========  ======  ================================
    """

    type_name = "pi"

    @dataclass(frozen=True)
    class Params(Params):
        Kp: float = param("@out_unit/@unit", "proportional gain (output unit per error unit; "
                          "a bare number is SI)", 1.0)
        Ki: float = param("@out_unit/@unit/s", "integral gain (output unit per error unit "
                          "and second; a bare number is SI)", 0.0)
        u_min: float = param("@out_unit", "lower command limit", -1e300)
        u_max: float = param("@out_unit", "upper command limit", 1e300)
        period: float = param("s", "sample period; 0 runs the controller continuous", 0.0,
                              nonnegative=True)
        offset: float = param("s", "sample offset (discrete only)", 0.0, nonnegative=True)
        unit: str = param("1", "SI unit of set point and measurement", "?", kind="str")
        out_unit: str = param("1", "SI unit of the command", "?", kind="str")

        def validate(self):
            if not self.u_max > self.u_min:
                raise ValueError("`u_max` must be above `u_min`")

    def __init__(self, params=None):
        super().__init__(params)
        p = self.params
        self.inputs = (Port("ref", p.unit, doc="set point"),
                       Port("meas", p.unit, doc="measurement"))
        self.outputs = (Port("u", p.out_unit, doc="command"),
                        Port("e", p.unit, doc="control error"))
        self.feedthrough = ("ref", "meas")
        integral = State("I", "?", doc="integral of the error")
        if p.period > 0:
            self.discrete_states = (integral,)
        else:
            self.states = (integral,)

    def sample_time(self):
        if self.params.period > 0:
            return SampleTime(self.params.period, self.params.offset)
        return None

    def unit_rules(self):
        # the command's unit is Kp's times the error's: Kp is converted to
        # out_unit/unit, so with either left open it is not carried through
        return [SameUnit(("ref", "meas", "e"))]

    @staticmethod
    def output(I, ref, meas, Kp, Ki, u_min, u_max):
        e = ref - meas
        return saturate(Kp * e + Ki * I, u_min, u_max), e

    @staticmethod
    def derivative(I, ref, meas, Kp, Ki, u_min, u_max):
        e = ref - meas
        return _windup_rate(e, Kp * e + Ki * I, u_min, u_max)

    @staticmethod
    def update(I, ref, meas, Kp, Ki, u_min, u_max, period):
        e = ref - meas
        return I + period * _windup_rate(e, Kp * e + Ki * I, u_min, u_max)
