"""Loop 5 of the secondary unit: the motor swash-plate position loop (paper §2.2,
physics.md §4), which turns the total torque request into a servo-valve command."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, param
from rastflow.numerics import saturate
from rastflow.registry import register

from .sampling import offset_param, period_param, sample_time_of


@register
class SwashPositionLoop(Block):
    """Torque request -> swash-angle reference -> servo-valve command::

        alpha_ref = sat[T_req / (V_phi (p_s - p0)), -1, 1]
        u         = sat[K_x (alpha_ref - x2 / x2max), -1, 1]       (u = u_v / u_n)

    The motor gives ``V_phi (x2 / x2max) (p_s - p0)`` (eq 13), so ``alpha_ref`` is the
    relative stroke that yields ``T_req`` at the *measured* supply pressure. ``V_phi`` is the
    displacement per radian (``"250 cc/rev"`` is converted). The pressure difference is
    floored at ``dp_min`` so an unpressurised supply (start-up) asks for full stroke instead
    of dividing by zero. ``saturated`` reports the torque clip (+1 when the request exceeds
    the motor's torque, -1 below its negative, else 0) for the PI's anti-windup.

    Discrete (``period > 0``): inputs sampled at the hits, the command held between.

    ==============  ======  ===============================================
    port            unit    meaning
    ==============  ======  ===============================================
    ``T_req``       N*m     total motor torque request (in)
    ``p_s``         Pa      measured supply pressure (in)
    ``x2``          m       measured swash-cylinder position (in)
    ``u``           1       servo-valve command u_v/u_n in [-1, 1] (out)
    ``alpha_ref``   1       relative swash reference in [-1, 1] (out)
    ``saturated``   1       +1/-1 when alpha_ref is clipped high/low, else 0 (out)
    ==============  ======  ===============================================
    """

    type_name = "swash_position_loop"
    inputs = (Port("T_req", "N*m", doc="total motor torque request, reel-in positive"),
              Port("p_s", "Pa", doc="measured supply pressure"),
              Port("x2", "m", doc="measured swash-cylinder position"))
    outputs = (Port("u", "1", doc="servo-valve command u_v/u_n, clipped to [-1, 1]"),
               Port("alpha_ref", "1", doc="relative swash-plate reference x2/x2max, clipped "
                                          "to [-1, 1]"),
               Port("saturated", "1", doc="torque clip: +1 request above the motor's "
                                          "torque, -1 below its negative, 0 inside"))
    feedthrough = ("T_req", "p_s", "x2")

    @dataclass(frozen=True)
    class Params(Params):
        V_phi: float = param("m^3/rad", "motor displacement per radian", 250e-6 / (2 * math.pi),
                             positive=True)
        p0: float = param("Pa", "tank / case pressure", 2e5)
        dp_min: float = param("Pa", "floor of p_s - p0 in the torque-to-stroke division",
                              1e5, positive=True)
        x2max: float = param("m", "swash-cylinder travel at full stroke", 0.025,
                             positive=True)
        K_x: float = param("1", "swash position loop gain (command per relative stroke error)",
                           10.0)
        period: float = period_param()
        offset: float = offset_param()

    def sample_time(self):
        return sample_time_of(self.params)

    @staticmethod
    def output(T_req, p_s, x2, V_phi, p0, dp_min, x2max, K_x):
        alpha = T_req / (V_phi * max(p_s - p0, dp_min))
        clipped = saturate(alpha, -1.0, 1.0)
        flag = 1.0 if alpha > 1.0 else (-1.0 if alpha < -1.0 else 0.0)
        return saturate(K_x * (clipped - x2 / x2max), -1.0, 1.0), clipped, flag
