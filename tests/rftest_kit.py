"""Helpers for the unit tests (not a test module).

* :class:`Files` / :class:`Doc`: write small YAML (or CSV) files into a temporary folder and
  compute the ``path:line:col:`` prefix an error about some piece of their text must start
  with, so tests state *what* is blamed instead of hard-coding line numbers.
* :data:`OSC`: a spring-mass subsystem file (input port ``force``, output ``x``), the part
  the replay and fuzz tests build their diagrams from.
* Test-only blocks, used from diagrams as ``type: "rftest_kit:<Class>"``: a vector source, a
  vector sink, a block whose output kernel raises and a ball whose event function numba
  cannot compile.
"""

from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass

import numpy as np
import pytest

import rastflow
from rastflow.block import ZeroCrossing

#: a subsystem: a mass on a spring, driven through its ``force`` input; ``k`` a parameter
OSC = """
    version: 1
    parameters:
      k: 100 N/m
    blocks:
      - {id: mass, type: mass, params: {m: 1 kg}}
      - {id: spring, type: spring, params: {k: $k}}
      - {id: net, type: sum, params: {signs: "+-", unit: N}}
    connections:
      - {from: mass.x, to: spring.x}
      - {from: spring.force, to: net.in2}
      - {from: net.y, to: mass.force}
    ports:
      inputs: {force: net.in1}
      outputs: {x: mass.x}
"""

@dataclass(frozen=True)
class Doc:
    """A file written by :class:`Files`: its path and the exact text written."""

    path: str
    text: str

    def pos(self, needle: str, nth: int = 1) -> tuple[int, int]:
        """1-based (line, column) of the ``nth`` occurrence of ``needle`` in the text."""
        start = -1
        for _ in range(nth):
            start = self.text.index(needle, start + 1)
        line = self.text.count("\n", 0, start) + 1
        col = start - (self.text.rfind("\n", 0, start) + 1) + 1
        return line, col

    def at(self, needle: str, nth: int = 1) -> str:
        """``"path:line:col: "``: the prefix of an error blaming ``needle``."""
        line, col = self.pos(needle, nth)
        return f"{self.path}:{line}:{col}: "

    def line_of(self, needle: str, nth: int = 1) -> int:
        return self.pos(needle, nth)[0]


class Files:
    """Writes dedented files into one folder."""

    def __init__(self, root):
        self.root = os.fspath(root)

    def write(self, name: str, text: str) -> Doc:
        text = textwrap.dedent(text).lstrip("\n")
        path = os.path.join(self.root, name)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
        return Doc(path, text)


def raises_at(exc_type, prefix: str, *names: str):
    """Context manager: expect ``exc_type`` whose ``str()`` starts with ``prefix`` and
    mentions every one of ``names``; yields pytest's ExceptionInfo."""
    return _RaisesAt(exc_type, prefix, names)


class _RaisesAt:
    def __init__(self, exc_type, prefix, names):
        self.ctx = pytest.raises(exc_type)
        self.prefix = prefix
        self.names = names

    def __enter__(self):
        self.info = self.ctx.__enter__()
        return self.info

    def __exit__(self, *exc):
        suppressed = self.ctx.__exit__(*exc)
        text = str(self.info.value)
        assert text.startswith(self.prefix), f"{text!r} does not start with {self.prefix!r}"
        for name in self.names:
            assert name in text, f"{name!r} not in {text!r}"
        assert "\n" not in text, f"error is not one line: {text!r}"
        return suppressed


# -- test-only blocks -------------------------------------------------------------------


class AbsDamper(rastflow.Block):
    """Quadratic damping ``force = c v |v|`` (c = 0.4 N s^2/m^2): ``abs`` drops a complex
    step's imaginary part, so linearization must notice and use central differences."""

    type_name = "rftest_abs_damper"
    inputs = (rastflow.Port("v", "m/s", doc="velocity"),)
    outputs = (rastflow.Port("force", "N", doc="c v |v|"),)
    feedthrough = ("v",)

    @staticmethod
    def output(v):
        return 0.4 * v * abs(v)


class AbsValue(rastflow.Block):
    """``y = |u|`` (in N, from m/s times 1 N s/m): a kink at ``u = 0``."""

    type_name = "rftest_abs_value"
    inputs = (rastflow.Port("u", "m/s", doc="input"),)
    outputs = (rastflow.Port("y", "N", doc="|u| x 1 N s/m"),)
    feedthrough = ("u",)

    @staticmethod
    def output(u):
        return abs(u)


class VectorSource(rastflow.Block):
    """Outputs ``y = [t, 2 t]`` (m), a 2-vector."""

    type_name = "rftest_vector_source"
    outputs = (rastflow.Port("y", "m", shape=(2,), doc="[t, 2t]"),)

    @staticmethod
    def output(t):
        return np.array([t, 2.0 * t])


class VectorSink(rastflow.Block):
    """Takes a 3-vector ``u`` (m) and outputs its sum."""

    type_name = "rftest_vector_sink"
    inputs = (rastflow.Port("u", "m", shape=(3,), doc="a 3-vector"),)
    outputs = (rastflow.Port("y", "m", doc="sum of u"),)
    feedthrough = ("u",)

    @staticmethod
    def output(u):
        return float(np.sum(u))


class Exploding(rastflow.Block):
    """Outputs ``1 / (t_zero - t)``; raises ZeroDivisionError at ``t = t_zero``."""

    type_name = "rftest_exploding"
    outputs = (rastflow.Port("y", "1", doc="1 / (t_zero - t)"),)

    @dataclass(frozen=True)
    class Params(rastflow.Params):
        t_zero: float = rastflow.param("s", "time of the pole", 0.005)

    @staticmethod
    def output(t, t_zero):
        return 1.0 / (t_zero - t)


from rastflow.blocks.contact import StopMass  # noqa: E402 - after the helpers above


class PyOnlyEventsBall(StopMass):
    """StopMass whose event function numba cannot compile (it looks a function up with
    ``getattr``): the compiled variable-step loops must fall back to Python events."""

    type_name = "rftest_pyonly_events_ball"

    @staticmethod
    def crossings(x, resting, force, x_min, x_max):
        import math

        if resting > 0.5:
            away = force if x <= x_min else -force
            return -1.0, 1.0, away
        fabs = getattr(math, "fabs")  # noqa: B009 - the point: numba cannot type this
        return x - x_max, (x - x_min) * fabs(1.0), -1.0


class PyOnlyResetBall(StopMass):
    """StopMass whose reset numba cannot compile (``getattr`` on a module): the compiled
    loops must still run, handing each event step to the Python driver."""

    type_name = "rftest_pyonly_reset_ball"

    @staticmethod
    def reset(event, x, v, force, m, e, v_rest, x_min, x_max):
        import math

        fabs = getattr(math, "fabs")  # noqa: B009 - the point: numba cannot type this
        return StopMass.reset(event, x, v * fabs(1.0), force, m, e, v_rest, x_min, x_max)


class NotABlock:
    """Named by a diagram to check that ``module:Class`` refuses non-blocks."""


class TerminalFall(rastflow.Block):
    """A body falling from ``h0`` under gravity; its ``floor`` event (x reaches 0) is
    terminal: the reset records the impact time and speed in modes, and the run ends
    there. Closed form: ``t_hit = sqrt(2 h0 / g)``, ``v_hit = -g t_hit``."""

    type_name = "rftest_terminal_fall"
    outputs = (rastflow.Port("x", "m", doc="height"), rastflow.Port("v", "m/s", doc="velocity"),
               rastflow.Port("t_hit", "s", doc="impact time (0 before)"),
               rastflow.Port("v_hit", "m/s", doc="impact velocity (0 before)"))
    states = (rastflow.State("x", "m", doc="height"), rastflow.State("v", "m/s", doc="velocity"))
    modes = (rastflow.State("t_hit", "s", doc="impact time"),
             rastflow.State("v_hit", "m/s", doc="impact velocity"))
    zero_crossings = (ZeroCrossing("floor", -1, "x reaches 0", terminal=True),)

    @dataclass(frozen=True)
    class Params(rastflow.Params):
        g: float = rastflow.param("m/s^2", "gravity", 9.81)

    def initial(self):
        return {"x": 10.0}

    @staticmethod
    def output(x, v, t_hit, v_hit):
        return x, v, t_hit, v_hit

    @staticmethod
    def derivative(v, g):
        return v, -g

    @staticmethod
    def crossings(x):
        return x

    @staticmethod
    def reset(event, t, x, v):
        return x, v, t, v


class DrawnSine(rastflow.Block):
    """``y = sin(t + phase)`` with ``phase`` drawn per run (uniform in [0, 2 pi)) and
    ``phases``, three more, as an array: a block using :meth:`Block.draw`."""

    type_name = "rftest_drawn_sine"
    outputs = (rastflow.Port("y", "1", doc="sin(t + phase) + sum of sin(phases)"),)
    drawn = ("phase", "phases")

    def derived(self):
        return {"phase": 0.0, "phases": np.zeros(3)}

    def draw(self, rng):
        return {"phase": rng.uniform(0.0, 2.0 * np.pi), "phases": rng.uniform(0.0, 1.0, 3)}

    @staticmethod
    def output(t, phase, phases):
        s = 0.0
        for i in range(phases.shape[0]):
            s += np.sin(phases[i])
        return np.sin(t + phase) + s


class StepStop(rastflow.Block):
    """A terminal event when the input ``u`` rises through 0.5 (set off by a jump of a
    step source at a major time); the reset records ``hit = 1``."""

    type_name = "rftest_step_stop"
    inputs = (rastflow.Port("u", "1", doc="input"),)
    outputs = (rastflow.Port("hit", "1", doc="1 after the event"),)
    states = (rastflow.State("x", "1", doc="time since the start (a state to step)"),)
    modes = (rastflow.State("hit", "1", doc="1 after the event"),)
    zero_crossings = (ZeroCrossing("rise", +1, "u passes 0.5", terminal=True),)

    @staticmethod
    def output(hit):
        return hit

    @staticmethod
    def derivative():
        return 1.0

    @staticmethod
    def crossings(u):
        return u - 0.5

    @staticmethod
    def reset(event, x):
        return x, 1.0


class DrawnVector(rastflow.Block):
    """A vector state ``q`` (3) with a drawn offset (1, 2, 3) on its zero start; ``y`` is
    its sum."""

    type_name = "rftest_drawn_vector"
    outputs = (rastflow.Port("y", "1", doc="sum of q"),)
    states = (rastflow.State("q", "1", shape=(3,), doc="a vector at rest"),)
    drawn = ("q",)

    def draw(self, rng):
        return {"q": np.array([1.0, 2.0, 3.0])}

    @staticmethod
    def output(q):
        return q[0] + q[1] + q[2]

    @staticmethod
    def derivative(q):
        return np.zeros(3)


class SplitLag(rastflow.Block):
    """``tau x' = u - x`` with feedthrough declared per output: ``y = x`` and ``w = 2 x``
    are state read-outs (the ``output`` kernel), ``z = x + d u`` reads ``u`` in the same
    instant (its own kernel ``output_z``). ``y``/``w`` are not adjacent slots."""

    type_name = "rftest_split_lag"
    inputs = (rastflow.Port("u", "1", doc="input"),)
    outputs = (rastflow.Port("y", "1", doc="x"), rastflow.Port("z", "1", doc="x + d u"),
               rastflow.Port("w", "1", doc="2 x"))
    states = (rastflow.State("x", "1", doc="lag state"),)
    feedthrough = {"z": ("u",)}

    @dataclass(frozen=True)
    class Params(rastflow.Params):
        tau: float = rastflow.param("s", "time constant", 0.5, positive=True)
        d: float = rastflow.param("1", "feedthrough gain of z", 0.25)

    @staticmethod
    def output(x):
        return x, 2.0 * x

    @staticmethod
    def output_z(x, u, d):
        return x + d * u

    @staticmethod
    def derivative(x, u, tau):
        return (u - x) / tau


class WholeLag(SplitLag):
    """:class:`SplitLag` declared the old way: one output kernel, ``u`` feeding every
    output, so feeding ``y`` back into ``u`` is a (false) algebraic loop."""

    type_name = "rftest_whole_lag"
    feedthrough = ("u",)
    output_z = None

    @staticmethod
    def output(x, u, d):
        return x, x + d * u, 2.0 * x


class LyingLag(SplitLag):
    """Declares ``z`` free of ``u`` but its kernel reads it: refused at compile time."""

    type_name = "rftest_lying_lag"
    feedthrough = {}


class GreedyGroupLag(SplitLag):
    """The ``output`` kernel (y and w) reads ``u``, which only ``y`` declares."""

    type_name = "rftest_greedy_lag"
    feedthrough = {"y": ("u",), "z": ("u",)}

    @staticmethod
    def output(x, u):
        return x + 0.0 * u, 2.0 * x


def loaded_modules(names, progress=None):
    """Which of ``names`` a (pool worker) process has imported: for the preload tests."""
    import sys

    return [n for n in names if n in sys.modules]
