"""The primary unit's pilot pressure-control valve (paper eqs 5-6, physics.md section 3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, param
from rastflow.numerics import regularized_sqrt, saturate
from rastflow.registry import register


@register
class PressureControlValve(Block):
    r"""Pilot spool that meters supply oil into the pump's control chamber, or drains it.

    Spool (eq 5), driven by the supply pressure on the pilot area against the preload, with
    the steady jet force of the open edge closing it:

    .. math:: m_{v1}\ddot y_1 + c_{v1}\dot y_1 + k_{v1} y_1
              = A_{pv} p_s - f_{v0} - F_{jet},\qquad
              F_{jet} = \rho \cos\theta\,\left(\frac{Q_{c1}^2}{A(y_1 - y_0)}
                        - \frac{Q_i^2}{A(y_0 - y_1)}\right)

    (each term 0 while its edge is shut). Round-port opening, the circular segment of height
    ``h`` clipped to ``[0, 2R]``:

    .. math:: A(h) = R^2 \arccos(1 - h/R) - (R - h)\sqrt{2 R h - h^2}

    Flows (eq 6), the orifice roots regularized with a laminar zone ``|dp| < dp_tr``
    (:func:`rastflow.numerics.regularized_sqrt`):

    .. math:: Q_{c1} = c_d A(y_1 - y_0) \sqrt{2/\rho}\,\sqrt{p_s - p_v},\quad
              Q_i = c_d A(y_0 - y_1) \sqrt{2/\rho}\,\sqrt{p_v - p_0},\quad
              Q_v = Q_{c1} - Q_i

    ==========  ======  ===========================================================
    port        unit    meaning
    ==========  ======  ===========================================================
    ``p_s``     Pa      supply pressure, on the pilot area (in)
    ``p_v``     Pa      pump control-chamber pressure (in)
    ``q_v``     m^3/s   net flow into the control chamber, Q_c1 - Q_i (out)
    ``q_c1``    m^3/s   flow the supply edge draws from the supply (out)
    ``q_i``     m^3/s   flow the drain edge returns to tank (out)
    ``y1``      m       spool position, > 0 opens the supply edge (out)
    ==========  ======  ===========================================================

    Resolutions applied (physics.md section 3):

    * eq 5's "A_v" is the pilot spool area ``A_pv``, not the control-piston area of eqs 2/4;
      its bracket is the circular-segment area of a round port (correct as printed, the
      acos belongs outside the root); the jet force is evaluated as 0 on a shut edge.
    * eq 6: openings are measured from the spool null ``y0`` (supply edge ``y1 - y0``, drain
      edge ``y0 - y1``) and clipped to ``[0, 2R]``; the drain branch enters with a minus
      sign. Both edges are zero-lapped about ``y0``; the paper's ``y0`` shifts the null, it
      is not a dead band.
    * The jet force closes whichever edge is open (eq 5 prints only the supply-edge sign).
    * The regulated pressure is ``f_v0 / A_pv`` plus the spring and jet force of the
      opening that passes the bleed flow (about 1.6 bar with the defaults).
    """

    type_name = "pressure_control_valve"
    inputs = (Port("p_s", "Pa", doc="supply pressure, acting on the pilot area"),
              Port("p_v", "Pa", doc="pump control-chamber pressure"))
    outputs = (Port("q_v", "m^3/s", doc="net flow into the control chamber, q_c1 - q_i"),
               Port("q_c1", "m^3/s", doc="flow the supply edge draws from the supply"),
               Port("q_i", "m^3/s", doc="flow the drain edge returns to tank"),
               Port("y1", "m", doc="spool position (> 0 opens the supply edge)"))
    states = (State("y1", "m", atol=1e-8, doc="spool position"),
              State("w1", "m/s", atol=1e-6, doc="spool speed"))
    feedthrough = ("p_s", "p_v")

    @dataclass(frozen=True)
    class Params(Params):
        m_v1: float = param("kg", "spool mass (physics.md; about 160 Hz with k_v1)", 0.02,
                            positive=True)
        c_v1: float = param("N*s/m", "spool viscous damping (physics.md)", 15.0,
                            nonnegative=True)
        k_v1: float = param("N/m", "spool spring rate (physics.md)", 2e4, positive=True)
        A_pv: float = param("m^2", "pilot spool area on p_s, eq 5's A_v (physics.md: 5 mm "
                            "bore)", 1.96e-5, positive=True)
        f_v0: float = param("N", "spring preload; f_v0 / A_pv sets the regulated pressure "
                            "(physics.md: A_pv * 207 bar)", 1.96e-5 * 207e5, nonnegative=True)
        R: float = param("m", "radius of the round metering port (physics.md)", 1.5e-3,
                         positive=True)
        y0: float = param("m", "spool null: the supply edge opens above it, the drain edge "
                          "below it, zero lap (physics.md: 0)", 0.0)
        c_d: float = param("1", "discharge coefficient of the metering edges (paper: 0.7)",
                           0.7, positive=True, max=1.0)
        theta_jet: float = param("rad", "jet angle of the steady flow force (paper: 69 deg)",
                                 69.0 * math.pi / 180.0, min=0.0, max=math.pi / 2)
        rho: float = param("kg/m^3", "oil density (physics.md: mineral oil)", 870.0,
                           positive=True)
        p0: float = param("Pa", "tank pressure behind the drain edge (physics.md)", 2e5,
                          nonnegative=True)
        dp_tr: float = param("Pa", "laminar transition pressure of the regularized orifice "
                             "root (physics.md section 6: about 1 bar)", 1e5, positive=True)

    @staticmethod
    def output(y1, p_s, p_v, R, y0, c_d, rho, p0, dp_tr):
        h = saturate(y1 - y0, 0.0, 2.0 * R)
        a_in = R * R * math.acos(saturate(1.0 - h / R, -1.0, 1.0)) \
            - (R - h) * math.sqrt(max(2.0 * R * h - h * h, 0.0))
        h = saturate(y0 - y1, 0.0, 2.0 * R)
        a_out = R * R * math.acos(saturate(1.0 - h / R, -1.0, 1.0)) \
            - (R - h) * math.sqrt(max(2.0 * R * h - h * h, 0.0))
        k = c_d * math.sqrt(2.0 / rho)
        q_c1 = k * a_in * regularized_sqrt(p_s - p_v, dp_tr)
        q_i = k * a_out * regularized_sqrt(p_v - p0, dp_tr)
        return q_c1 - q_i, q_c1, q_i, y1

    @staticmethod
    def derivative(y1, w1, p_s, p_v, m_v1, c_v1, k_v1, A_pv, f_v0, R, y0, c_d, theta_jet,
                   rho, p0, dp_tr):
        h = saturate(y1 - y0, 0.0, 2.0 * R)
        a_in = R * R * math.acos(saturate(1.0 - h / R, -1.0, 1.0)) \
            - (R - h) * math.sqrt(max(2.0 * R * h - h * h, 0.0))
        h = saturate(y0 - y1, 0.0, 2.0 * R)
        a_out = R * R * math.acos(saturate(1.0 - h / R, -1.0, 1.0)) \
            - (R - h) * math.sqrt(max(2.0 * R * h - h * h, 0.0))
        k = c_d * math.sqrt(2.0 / rho)
        f_jet = 0.0
        if a_in > 0.0:
            q_c1 = k * a_in * regularized_sqrt(p_s - p_v, dp_tr)
            f_jet += rho * math.cos(theta_jet) * q_c1 * q_c1 / a_in
        if a_out > 0.0:
            q_i = k * a_out * regularized_sqrt(p_v - p0, dp_tr)
            f_jet -= rho * math.cos(theta_jet) * q_i * q_i / a_out
        force = A_pv * p_s - f_v0 - k_v1 * y1 - c_v1 * w1 - f_jet
        return w1, force / m_v1
