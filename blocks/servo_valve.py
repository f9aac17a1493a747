"""The secondary unit's 4/3 servo valve (paper eqs 10-11, physics.md section 3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, param
from rastflow.numerics import regularized_sqrt, saturate
from rastflow.registry import register


@register
class ServoValve(Block):
    r"""Critically centred servo valve in the rated-flow form of a data sheet.

    Spool (eq 10), normalized to ``[-1, 1]``, a second-order lag on the clipped command:

    .. math:: \ddot y_2 + 2\xi_2\omega\,\dot y_2 + \omega^2 y_2
              = \omega^2\,\mathrm{sat}(u_v/u_n, -1, 1)

    Flows (eq 11) with ``y = sat(y2, -1, 1)`` and ``f(dp) = sign(dp) sqrt(|dp| / (0.5 p_n))``
    (regularized, :func:`rastflow.numerics.regularized_sqrt`):

    .. math:: y > 0:\; Q_a = y Q_n f(p_s - p_a),\; Q_b = y Q_n f(p_b - p_0);\qquad
              y < 0:\; Q_a = y Q_n f(p_a - p_0),\; Q_b = y Q_n f(p_s - p_b)

    ``Q_a`` flows into chamber A and ``Q_b`` out of chamber B. The supply draw is the P-port
    flow, ``Q_P = Q_a`` for ``y > 0`` and ``-Q_b`` for ``y < 0``; the tank return is the
    other land's flow.

    ==========  ======  ====================================================
    port        unit    meaning
    ==========  ======  ====================================================
    ``u``       1       normalized command u_v / u_n, clipped to +-1 (in)
    ``p_s``     Pa      supply pressure at the P port (in)
    ``p_a``     Pa      chamber A pressure (in)
    ``p_b``     Pa      chamber B pressure (in)
    ``q_a``     m^3/s   flow into chamber A (out)
    ``q_b``     m^3/s   flow out of chamber B (out)
    ``q_p``     m^3/s   flow drawn from the supply at the P port (out)
    ``q_t``     m^3/s   flow returned to tank at the T port (out)
    ``y2``      1       normalized spool position, clipped to +-1 (out)
    ==========  ======  ====================================================

    Resolutions applied (physics.md section 3):

    * eq 11a's typo is fixed: ``Q_b`` uses ``p_b`` (the paper prints ``p_a``).
    * Command and spool are clipped to +-1: the command before the spool dynamics, the spool
      where it meters (its state is not clamped; with ``xi2 = 0.7`` a full-stroke step
      overshoots by under 5 %, and the metered opening stays at 1).
    * ``Q_n`` is rated at ``p_n`` total drop, 0.5 ``p_n`` per land (Moog's 70 bar form).
    """

    type_name = "servo_valve"
    inputs = (Port("u", "1", doc="normalized command u_v / u_n (clipped to +-1)"),
              Port("p_s", "Pa", doc="supply pressure at the P port"),
              Port("p_a", "Pa", doc="chamber A pressure"),
              Port("p_b", "Pa", doc="chamber B pressure"))
    outputs = (Port("q_a", "m^3/s", doc="flow into chamber A"),
               Port("q_b", "m^3/s", doc="flow out of chamber B"),
               Port("q_p", "m^3/s", doc="flow drawn from the supply at the P port"),
               Port("q_t", "m^3/s", doc="flow returned to tank at the T port"),
               Port("y2", "1", doc="normalized spool position, clipped to +-1"))
    states = (State("y2", "1", atol=1e-6, doc="normalized spool position"),
              State("y2_dot", "1/s", atol=1e-4, doc="normalized spool speed"))
    feedthrough = ("p_s", "p_a", "p_b")

    @dataclass(frozen=True)
    class Params(Params):
        omega: float = param("rad/s", "natural frequency of the spool (physics.md: 2 pi 60 "
                             "rad/s, Moog second-order fit)", 2.0 * math.pi * 60.0,
                             positive=True)
        xi2: float = param("1", "damping ratio of the spool (physics.md)", 0.7,
                           nonnegative=True)
        Q_n: float = param("m^3/s", "rated flow at full opening and p_n total drop "
                           "(physics.md: 40 L/min, D633/D634 class)", 40e-3 / 60.0,
                           positive=True)
        p_n: float = param("Pa", "rated total valve pressure drop (physics.md: 70 bar)",
                           70e5, positive=True)
        p0: float = param("Pa", "tank pressure at the T port (physics.md)", 2e5,
                          nonnegative=True)
        dp_tr: float = param("Pa", "laminar transition pressure of the regularized root "
                             "(physics.md section 6: about 1 bar)", 1e5, positive=True)

    @staticmethod
    def output(y2, p_s, p_a, p_b, Q_n, p_n, p0, dp_tr):
        y = saturate(y2, -1.0, 1.0)
        k = y * Q_n / math.sqrt(0.5 * p_n)
        if y >= 0.0:
            q_a = k * regularized_sqrt(p_s - p_a, dp_tr)
            q_b = k * regularized_sqrt(p_b - p0, dp_tr)
            return q_a, q_b, q_a, q_b, y
        q_a = k * regularized_sqrt(p_a - p0, dp_tr)
        q_b = k * regularized_sqrt(p_s - p_b, dp_tr)
        return q_a, q_b, -q_b, -q_a, y

    @staticmethod
    def derivative(y2, y2_dot, u, omega, xi2):
        command = saturate(u, -1.0, 1.0)
        return y2_dot, omega * omega * (command - y2) - 2.0 * xi2 * omega * y2_dot
