"""A fixed sharp-edged orifice (paper eq 7: the pump regulator's bleed to the case)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, param
from rastflow.numerics import regularized_sqrt
from rastflow.registry import register


@register
class Orifice(Block):
    r"""Turbulent orifice between two pressures, flow positive from ``a`` to ``b``.

    Eq 7, with the root regularized by a laminar zone ``|dp| < dp_tr``
    (:func:`rastflow.numerics.regularized_sqrt`, finite slope at zero drop):

    .. math:: Q = c_d A_0 \sqrt{2/\rho}\;\sqrt{p_a - p_b}\quad (p_a \ge p_b),
              \qquad Q = 0 \quad (p_a < p_b)

    With ``reverse_flow: true`` the orifice passes flow both ways
    (``Q = c_d A_0 sqrt(2/rho) sign(dp) sqrt(|dp|)``); the default keeps eq 7 as printed
    (no flow back from the case into the control chamber).

    ==========  ======  ==========================================
    port        unit    meaning
    ==========  ======  ==========================================
    ``p_a``     Pa      upstream pressure (in; the control chamber)
    ``p_b``     Pa      downstream pressure (in; the case, p0)
    ``q``       m^3/s   flow from a to b (out)
    ==========  ======  ==========================================
    """

    type_name = "orifice"
    inputs = (Port("p_a", "Pa", doc="upstream pressure (the control chamber in eq 7)"),
              Port("p_b", "Pa", doc="downstream pressure (the case pressure p0 in eq 7)"))
    outputs = (Port("q", "m^3/s", doc="flow from a to b"),)
    feedthrough = ("p_a", "p_b")

    @dataclass(frozen=True)
    class Params(Params):
        A0: float = param("m^2", "orifice area (physics.md: 0.3 mm^2, 0.6 mm bore)", 0.3e-6,
                          nonnegative=True)
        c_d: float = param("1", "discharge coefficient (paper: 0.7)", 0.7, positive=True,
                           max=1.0)
        rho: float = param("kg/m^3", "oil density (physics.md: mineral oil)", 870.0,
                           positive=True)
        dp_tr: float = param("Pa", "laminar transition pressure of the regularized root "
                             "(physics.md section 6: about 1 bar)", 1e5, positive=True)
        reverse_flow: bool = param("1", "pass flow from b to a too (eq 7 as printed: no)",
                                   False, kind="bool")

    def derived(self):
        return {"two_way": 1.0 if self.params.reverse_flow else 0.0}

    @staticmethod
    def output(p_a, p_b, A0, c_d, rho, dp_tr, two_way):
        dp = p_a - p_b
        if dp < 0.0 and two_way == 0.0:
            return 0.0
        return c_d * A0 * math.sqrt(2.0 / rho) * regularized_sqrt(dp, dp_tr)
