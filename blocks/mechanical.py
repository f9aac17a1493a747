"""Translational mechanics: a point mass, a linear spring and a linear damper.

Sign convention: ``Spring`` and ``Damper`` output the force they *carry* (positive in
tension, ``k * x`` and ``c * v``); the force on a mass follows from a signed ``sum``.
"""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, param
from rastflow.registry import register


@register
class Mass(Block):
    """A point mass, Newton's law ``m * dv/dt = force``, ``dx/dt = v``.

    ==========  ======  ==========================
    port        unit    meaning
    ==========  ======  ==========================
    ``force``   N       net force on the mass (in)
    ``x``       m       position (out)
    ``v``       m/s     velocity (out)
    ==========  ======  ==========================
    """

    type_name = "mass"
    inputs = (Port("force", "N", doc="net force on the mass"),)
    outputs = (Port("x", "m", doc="position"), Port("v", "m/s", doc="velocity"))
    states = (State("x", "m", atol=1e-9, doc="position"),
              State("v", "m/s", atol=1e-9, doc="velocity"))

    @dataclass(frozen=True)
    class Params(Params):
        m: float = param("kg", "mass", 1.0, positive=True)

    @staticmethod
    def output(x, v):
        return x, v

    @staticmethod
    def derivative(v, force, m):
        return v, force / m


@register
class Spring(Block):
    """A linear spring: ``force = k * (x - x_rest)``.

    Ports: input ``x`` (m, extension coordinate); output ``force`` (N).
    """

    type_name = "spring"
    inputs = (Port("x", "m", doc="position of the moving end"),)
    outputs = (Port("force", "N", doc="spring force, positive in tension"),)
    feedthrough = ("x",)

    @dataclass(frozen=True)
    class Params(Params):
        k: float = param("N/m", "spring rate", 1.0, nonnegative=True)
        x_rest: float = param("m", "position at which the spring is relaxed", 0.0)

    @staticmethod
    def output(x, k, x_rest):
        return k * (x - x_rest)


@register
class Damper(Block):
    """A linear viscous damper: ``force = c * v``.

    Ports: input ``v`` (m/s); output ``force`` (N).
    """

    type_name = "damper"
    inputs = (Port("v", "m/s", doc="velocity of the moving end"),)
    outputs = (Port("force", "N", doc="damping force, positive in tension"),)
    feedthrough = ("v",)

    @dataclass(frozen=True)
    class Params(Params):
        c: float = param("N*s/m", "damping coefficient", 1.0, nonnegative=True)

    @staticmethod
    def output(v, c):
        return c * v
