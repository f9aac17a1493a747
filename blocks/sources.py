"""Signal sources: constant, step, ramp, sine, table (from CSV) and seeded white noise.

Sources have no inputs; their outputs are functions of time only. Step and table sources
declare their discontinuities (:meth:`breakpoints`) so variable-step solvers stop on them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rastflow.block import Block, Params, Port, param
from rastflow.registry import register
from rastflow.tables import read_csv_column


def _out(unit: str) -> tuple[Port, ...]:
    return (Port("y", unit, doc="source value"),)


@register
class Constant(Block):
    """A constant value.

    ========  ======  =====================
    port      unit    meaning
    ========  ======  =====================
    ``y``     unit    ``value``
    ========  ======  =====================
    """

    type_name = "constant"

    @dataclass(frozen=True)
    class Params(Params):
        value: float = param("@unit", "the constant value", 0.0)
        unit: str = param("1", "SI unit of the output (`?` leaves it open)", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        self.outputs = _out(self.params.unit)

    @staticmethod
    def output(value):
        return value


@register
class Step(Block):
    """A step from ``before`` to ``after`` at ``time``: ``y = before if t < time else after``.

    Ports: ``y`` (unit).
    """

    type_name = "step"

    @dataclass(frozen=True)
    class Params(Params):
        time: float = param("s", "time of the step", 1.0, nonnegative=True)
        before: float = param("@unit", "value before the step", 0.0)
        after: float = param("@unit", "value from the step on", 1.0)
        unit: str = param("1", "SI unit of the output", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        self.outputs = _out(self.params.unit)

    def breakpoints(self, t_end):
        return [self.params.time]

    @staticmethod
    def output(t, time, before, after):
        return before if t < time else after


@register
class Ramp(Block):
    """A ramp starting at ``start``: ``y = initial + slope * max(0, t - start)``.

    Ports: ``y`` (unit).
    """

    type_name = "ramp"

    @dataclass(frozen=True)
    class Params(Params):
        start: float = param("s", "time the ramp starts", 0.0, nonnegative=True)
        slope: float = param("@unit/s", "rate of change (output unit per second)", 1.0)
        initial: float = param("@unit", "value before the ramp starts", 0.0)
        unit: str = param("1", "SI unit of the output", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        self.outputs = _out(self.params.unit)

    def breakpoints(self, t_end):
        return [self.params.start]

    @staticmethod
    def output(t, start, slope, initial):
        return initial + slope * max(0.0, t - start)


@register
class Sine(Block):
    """A sine wave: ``y = bias + amplitude * sin(2*pi*frequency*t + phase)``.

    ``frequency`` is in Hz (``"9.5 1/min"`` works; ``rad/s`` is refused on purpose, as an
    angular frequency is not a frequency).

    Ports: ``y`` (unit).
    """

    type_name = "sine"

    @dataclass(frozen=True)
    class Params(Params):
        amplitude: float = param("@unit", "peak amplitude", 1.0)
        frequency: float = param("Hz", "frequency", 1.0, nonnegative=True)
        phase: float = param("rad", "phase at t = 0", 0.0)
        bias: float = param("@unit", "offset added to the wave", 0.0)
        unit: str = param("1", "SI unit of the output", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        self.outputs = _out(self.params.unit)

    @staticmethod
    def output(t, amplitude, frequency, phase, bias):
        return bias + amplitude * math.sin(2.0 * math.pi * frequency * t + phase)


@register
class Table(Block):
    """A time table read from a CSV file, interpolated linearly or held (zero-order).

    The CSV has a header row; the time column is ``t`` (or ``time``) and values in
    ``column``. A header may carry a unit in brackets, ``v [ft/s]``, converted once to the
    block's ``unit``; without one, values are taken as SI. Outside the table the end values
    hold. Variable-step solvers stop on every breakpoint (a jump of a ``hold`` table, a kink
    of a ``linear`` one).

    Ports: ``y`` (unit).
    """

    type_name = "table"
    outputs = (Port("y", "?", doc="table value at t"),)

    @dataclass(frozen=True)
    class Params(Params):
        file: str = param("1", "CSV file, relative to the diagram that names it", kind="path")
        column: str = param("1", "header of the value column", "y", kind="str")
        unit: str = param("1", "SI unit of the output", "?", kind="str")
        interpolation: str = param("1", "`linear` or `hold`", "linear", kind="choice",
                                   choices=("linear", "hold"))

    def __init__(self, params=None):
        super().__init__(params)
        self.outputs = _out(self.params.unit)
        self._times, self._values = read_csv_column(self.params.file, self.params.column,
                                                    self.params.unit)

    def derived(self):
        return {"times": self._times, "values": self._values,
                "hold": 1.0 if self.params.interpolation == "hold" else 0.0}

    def breakpoints(self, t_end):
        return [float(t) for t in self._times if t <= t_end]

    @staticmethod
    def output(t, times, values, hold):
        n = times.shape[0]
        if t <= times[0]:
            return float(values[0])
        if t >= times[n - 1]:
            return float(values[n - 1])
        i = int(np.searchsorted(times, t, side="right")) - 1
        if hold > 0.5:
            return float(values[i])
        w = (t - times[i]) / (times[i + 1] - times[i])
        return float(values[i] + w * (values[i + 1] - values[i]))


@register
class WhiteNoise(Block):
    """Discrete Gaussian white noise: a new sample ``mean + std * w`` every ``period``.

    ``w`` is drawn from the block's own random stream, derived from the run seed and the
    block's path, so runs are reproducible and blocks independent.

    Ports: ``y`` (unit); the sample is drawn at each hit and held until the next.
    """

    type_name = "white_noise"
    noise = ("w",)

    @dataclass(frozen=True)
    class Params(Params):
        mean: float = param("@unit", "mean", 0.0)
        std: float = param("@unit", "standard deviation", 1.0, nonnegative=True)
        period: float = param("s", "sample period", 1e-3, positive=True)
        offset: float = param("s", "sample offset", 0.0, nonnegative=True)
        unit: str = param("1", "SI unit of the output", "?", kind="str")

    def __init__(self, params=None):
        super().__init__(params)
        self.outputs = _out(self.params.unit)

    @staticmethod
    def output(mean, std, w):
        return mean + std * w
