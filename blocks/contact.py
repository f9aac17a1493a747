"""Blocks with event-located discontinuities: end stops, saturation, Coulomb friction.

Each shows the zero-crossing protocol: the ``crossings`` kernel returns event functions, the
solver locates their sign changes, and the ``reset`` kernel sets new states and modes there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, SameUnit, State, ZeroCrossing, param
from rastflow.numerics import friction_crossings, friction_event, friction_new_mode, saturate
from rastflow.registry import register


@register
class StopMass(Block):
    """A point mass between two hard end stops with a coefficient of restitution.

    ``m dv/dt = force``, ``dx/dt = v``; when ``x`` reaches ``x_max`` moving up (or ``x_min``
    moving down) the velocity reverses to ``-e * v`` at the located instant (a bouncing ball
    is ``x_min = 0`` with a weight as ``force``). Impacts slower than ``v_rest`` end at rest
    on the stop instead of bouncing forever (a guard against Zeno chatter).

    ==========  ======  =============================
    port        unit    meaning
    ==========  ======  =============================
    ``force``   N       net force on the mass (in)
    ``x``       m       position (out)
    ``v``       m/s     velocity (out)
    ==========  ======  =============================
    """

    type_name = "stop_mass"
    inputs = (Port("force", "N", doc="net force on the mass"),)
    outputs = (Port("x", "m", doc="position"), Port("v", "m/s", doc="velocity"))
    states = (State("x", "m", atol=1e-9, doc="position"),
              State("v", "m/s", atol=1e-9, doc="velocity"))
    modes = (State("resting", "1", doc="1 while resting on a stop, else 0"),)
    zero_crossings = (ZeroCrossing("upper_stop", +1, "x reaches x_max"),
                      ZeroCrossing("lower_stop", -1, "x reaches x_min"),
                      ZeroCrossing("lift_off", +1, "a resting mass is pulled off its stop"))

    @dataclass(frozen=True)
    class Params(Params):
        m: float = param("kg", "mass", 1.0, positive=True)
        x_min: float = param("m", "lower stop", 0.0)
        x_max: float = param("m", "upper stop", 1e9)
        e: float = param("1", "coefficient of restitution", 0.8, min=0.0, max=1.0)
        v_rest: float = param("m/s", "impact speed below which the mass comes to rest", 1e-6,
                              nonnegative=True)

        def validate(self):
            if not self.x_max > self.x_min:
                raise ValueError("`x_max` must be above `x_min`")

    @staticmethod
    def output(x, v):
        return x, v

    @staticmethod
    def derivative(x, v, resting, force, m):
        if resting > 0.5:
            return 0.0, 0.0
        return v, force / m

    @staticmethod
    def crossings(x, resting, force, x_min, x_max):
        if resting > 0.5:
            # while resting: leave when the force pulls away from the stop
            away = force if x <= x_min else -force
            return -1.0, 1.0, away
        return x - x_max, x - x_min, -1.0

    @staticmethod
    def reset(event, x, v, force, m, e, v_rest, x_min, x_max):
        if event == 2.0:
            return x, 0.0, 0.0
        x_hit = x_max if event == 0.0 else x_min
        # the speed at the stop itself: a fixed-step run detects the impact past the stop,
        # where the mass has already gained (force/m)(x - x_hit) of kinetic energy
        v_hit = math.copysign(math.sqrt(max(v * v - 2.0 * (force / m) * (x - x_hit), 0.0)), v)
        v_new = -e * v_hit
        if abs(v_new) <= v_rest:
            return x_hit, 0.0, 1.0
        return x_hit, v_new, 0.0


@register
class Saturation(Block):
    """Clamp ``y = min(max(u, lo), hi)``, with the corners located as events.

    The output is always the exact clamp; the zero crossings ``u - hi`` and ``u - lo``
    only make a variable-step solver stop where the slope changes, so it never integrates
    across the kink with a polynomial (each corner is logged as an event).

    Ports: input ``u``; output ``y``.
    """

    type_name = "saturation"
    zero_crossings = (ZeroCrossing("upper", 0, "u crosses hi"),
                      ZeroCrossing("lower", 0, "u crosses lo"))

    @dataclass(frozen=True)
    class Params(Params):
        lo: float = param("@unit", "lower limit", -1.0)
        hi: float = param("@unit", "upper limit", 1.0)
        unit: str = param("1", "SI unit of input and output", "?", kind="str")

        def validate(self):
            if not self.hi > self.lo:
                raise ValueError("`hi` must be above `lo`")

    def __init__(self, params=None):
        super().__init__(params)
        self.inputs = (Port("u", self.params.unit, doc="input"),)
        self.outputs = (Port("y", self.params.unit, doc="clamped input"),)
        self.feedthrough = ("u",)

    def unit_rules(self):
        return [SameUnit(("u", "y"))]

    @staticmethod
    def output(u, lo, hi):
        return saturate(u, lo, hi)

    @staticmethod
    def crossings(u, lo, hi):
        return u - hi, u - lo

    @staticmethod
    def reset(event):
        return ()


@register
class FrictionMass(Block):
    """A mass with viscous and Coulomb friction, stick and slip as modes (Karnopp-style).

    Slipping (mode = +1 or -1, the direction of motion):
    ``m dv/dt = force - c v - F_c * mode``. When ``v`` crosses zero the mass sticks if the
    applied force is within the breakaway force (``|force| <= F_s``), else it reverses.
    Sticking (mode 0): ``v = 0`` is held exactly until ``|force|`` exceeds ``F_s``, then it
    slips in the direction of the force. The switching instants are located as events, so
    there is no chatter and no smoothing band.

    The friction force ``friction = c v + F_c * mode`` slipping, ``= force`` stuck (it
    balances the applied force) reads ``force`` in the same instant; ``x``, ``v`` and
    ``slip`` are state read-outs. Feedthrough is declared per output, so a spring that
    feeds ``x`` back into ``force`` closes no algebraic loop.

    ============  ======  =============================
    port          unit    meaning
    ============  ======  =============================
    ``force``     N       applied force, friction excluded (in)
    ``x``         m       position (out)
    ``v``         m/s     velocity (out)
    ``slip``      1       +1/-1 slipping, 0 sticking (out)
    ``friction``  N       friction force on the mass, against ``force`` (out)
    ============  ======  =============================
    """

    type_name = "friction_mass"
    inputs = (Port("force", "N", doc="applied force, friction excluded"),)
    outputs = (Port("x", "m", doc="position"), Port("v", "m/s", doc="velocity"),
               Port("slip", "1", doc="+1/-1 slipping in that direction, 0 sticking"),
               Port("friction", "N", doc="friction force (c v + F_c mode slipping; "
                                          "the applied force, stuck)"))
    feedthrough = {"friction": ("force",)}
    states = (State("x", "m", atol=1e-9, doc="position"),
              State("v", "m/s", atol=1e-9, doc="velocity"))
    modes = (State("mode", "1", doc="+1/-1 slipping in that direction, 0 sticking"),)
    zero_crossings = (ZeroCrossing("stop", 0, "a slipping mass reaches v = 0"),
                      ZeroCrossing("breakaway", +1, "the force on a stuck mass exceeds F_s",
                 fire_at_start=True))

    @dataclass(frozen=True)
    class Params(Params):
        m: float = param("kg", "mass", 1.0, positive=True)
        c: float = param("N*s/m", "viscous friction coefficient", 0.0, nonnegative=True)
        F_c: float = param("N", "Coulomb (sliding) friction force", 1.0, nonnegative=True)
        F_s: float = param("N", "breakaway (static) friction force", 1.0, nonnegative=True)

        def validate(self):
            if self.F_s < self.F_c:
                raise ValueError("`F_s` (breakaway) must not be below `F_c` (sliding)")

    def initial(self):
        return {"mode": 0.0}

    @staticmethod
    def output(x, v, mode):
        return x, v, mode

    @staticmethod
    def output_friction(v, mode, force, c, F_c, F_s):
        return c * v + friction_event(mode, force - c * v, F_c, F_s)

    @staticmethod
    def derivative(v, mode, force, m, c, F_c, F_s):
        if mode == 0.0:
            return 0.0, 0.0
        drive = force - c * v
        return v, (drive - friction_event(mode, drive, F_c, F_s)) / m

    @staticmethod
    def crossings(v, mode, force, c, F_s):
        return friction_crossings(v, mode, force - c * v, F_s)

    @staticmethod
    def reset(event, x, v, mode, force, c, F_s):
        return x, 0.0, friction_new_mode(force - c * v, F_s)
