"""The legacy drive's closed hydrostatic loop: pump, the two loop lines, charge check valves
and cross-port reliefs (physics.md §7)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.numerics import saturate
from rastflow.registry import register

#: numeric codes of the ``relief_reference`` choice, passed to the kernels
RELIEF_REFERENCE_CODES = {"case": 0.0, "other_line": 1.0}


def _valve_flows(p_A, p_B, p0, p_ch, K_ck, p_rel, K_rel, relief_code):
    """(charge into A, charge into B, relief A -> B, relief B -> A), each >= 0."""
    ref_A = p_B if relief_code == 1.0 else p0
    ref_B = p_A if relief_code == 1.0 else p0
    q_ch_A = K_ck * max(p_ch - p_A, 0.0)
    q_ch_B = K_ck * max(p_ch - p_B, 0.0)
    q_r_AB = K_rel * max(p_A - ref_A - p_rel, 0.0)
    q_r_BA = K_rel * max(p_B - ref_B - p_rel, 0.0)
    return q_ch_A, q_ch_B, q_r_AB, q_r_BA


def _pump_flow(eps, p_A, p_B, D_p, omega_p, k_lp):
    """Pump delivery into line A (drawn from B): ``eps D_p omega_p - k_lp (p_A - p_B)``."""
    return saturate(eps, -1.0, 1.0) * D_p * omega_p - k_lp * (p_A - p_B)


@register
class HSTLoop(Block):
    r"""Closed-loop hydrostatic transmission lines: owns the loop pressures ``p_A``, ``p_B``.

    A variable pump at constant speed ``omega_p`` delivers into line A and draws from line
    B; the motor (``fixed_motor``'s ``q_m``) draws from A and returns to B. Per line of
    volume ``V_l`` (physics.md §7)::

        dp_A/dt = (E/V_l) (Q_p - q_m - k_ext (p_A - p0) + Q_chA - Q_rAB + Q_rBA)
        dp_B/dt = (E/V_l) (q_m - Q_p - k_ext (p_B - p0) + Q_chB + Q_rAB - Q_rBA)
        Q_p  = sat(eps, -1, 1) D_p omega_p - k_lp (p_A - p_B)     (pump, cross leak)
        Q_ch = K_ck max(p_ch - p, 0)                                 (charge check valves)
        Q_rAB = K_rel max(p_A - p_ref - p_rel, 0)                   (cross-port reliefs)

    ``p_ref`` is ``p0`` (``relief_reference: case``, physics.md's form) or the other line
    (``other_line``: a differential relief, set as Delta p above the low side as on
    commercial HST pumps). The charge supply is an ideal source at ``p_ch``: its pump,
    relief and flushing valve are not modelled; the charge flow is an output. Pressures
    may fall below ``p0`` if a charge valve cannot keep up (no cavitation model).

    The ``max(., 0)`` corners are kept exact and located as zero crossings (``charge_a``,
    ``charge_b``, ``relief_ab``, ``relief_ba``), whose reset changes nothing, as the
    ``cable`` and ``saturation`` blocks do: a variable-step solver stops on each valve
    opening and closing (each is logged) instead of integrating across the kink, with no
    smoothing band to choose and no leak through a closed valve. An open charge valve with
    physics.md's K_ck has a time constant ``V_l / (E K_ck)`` = 0.9 ms, an open relief
    0.34 ms, so the loop is stiff only while a valve is open; use a stiff solver.

    ==============  ======  ================================================
    port            unit    meaning
    ==============  ======  ================================================
    ``eps``         1       pump stroke in [-1, 1], > 0 delivers into A (in)
    ``q_m``         m^3/s   motor flow drawn from A and returned to B (in)
    ``p_A``         Pa      pressure of line A (out)
    ``p_B``         Pa      pressure of line B (out)
    ``dp``          Pa      ``p_A - p_B`` (out)
    ``q_p``         m^3/s   pump delivery into A (drawn from B), Q_p (out)
    ``q_relief``    m^3/s   net relief flow A -> B, Q_rAB - Q_rBA (out)
    ``q_charge``    m^3/s   charge flow into the loop, Q_chA + Q_chB (out)
    ``power``       W       pump hydraulic power ``(p_A - p_B) Q_p`` (out)
    ==============  ======  ================================================

    ``power`` is the hydraulic power the pump delivers (negative when the load drives it
    back, paying out); the ideal shaft power, without pump losses, is
    ``(p_A - p_B) eps D_p omega_p``.
    """

    type_name = "hst_loop"
    inputs = (Port("eps", "1", doc="pump stroke in [-1, 1] (clipped), > 0 delivers into "
                                   "line A"),
              Port("q_m", "m^3/s", doc="motor flow drawn from line A and returned to line B"))
    outputs = (Port("p_A", "Pa", doc="pressure of line A"),
               Port("p_B", "Pa", doc="pressure of line B"),
               Port("dp", "Pa", doc="pressure difference p_A - p_B"),
               Port("q_p", "m^3/s", doc="pump delivery into line A (drawn from B), with its "
                                        "cross leakage"),
               Port("q_relief", "m^3/s", doc="net cross-port relief flow A -> B"),
               Port("q_charge", "m^3/s", doc="charge flow into the loop (both check valves)"),
               Port("power", "W", doc="pump hydraulic power (p_A - p_B) q_p"))
    states = (State("p_A", "Pa", atol=1e2, doc="pressure of line A"),
              State("p_B", "Pa", atol=1e2, doc="pressure of line B"))
    feedthrough = ("eps",)
    zero_crossings = (
        ZeroCrossing("charge_a", 0, "the charge check valve of line A opens or closes"),
        ZeroCrossing("charge_b", 0, "the charge check valve of line B opens or closes"),
        ZeroCrossing("relief_ab", 0, "the relief A -> B cracks or reseats"),
        ZeroCrossing("relief_ba", 0, "the relief B -> A cracks or reseats"))

    @dataclass(frozen=True)
    class Params(Params):
        D_p: float = param("m^3/rad", "pump displacement at full stroke (physics.md §7: "
                           "280 cc/rev, a closed loop carries the full motor flow)",
                           280e-6 / (2.0 * math.pi), positive=True)
        omega_p: float = param("rad/s", "pump shaft speed (physics.md: 1780 rpm, 4-pole "
                               "60 Hz motor)", 1780.0 * 2.0 * math.pi / 60.0, positive=True)
        V_l: float = param("m^3", "oil volume of each line, hoses plus unit volumes "
                           "(physics.md §7: 4 L)", 4e-3, positive=True)
        E: float = param("Pa", "effective bulk modulus of the oil (physics.md §2)", 1.4e9,
                         positive=True)
        k_lp: float = param("m^3/(s*Pa)", "cross-port leakage A -> B of the pump "
                            "(physics.md §7: 1e-11)", 1e-11, nonnegative=True)
        k_ext: float = param("m^3/(s*Pa)", "external leakage of each line to the case "
                             "(physics.md §7: 2e-12)", 2e-12, nonnegative=True)
        p0: float = param("Pa", "case pressure, the sink of the external leakage and the "
                          "reference of `case` reliefs (physics.md §7 writes k_ext p: 0)",
                          0.0, nonnegative=True)
        p_ch: float = param("Pa", "charge pressure behind the check valves (physics.md §7: "
                            "20 bar)", 20e5, positive=True)
        K_ck: float = param("m^3/(s*Pa)", "charge check-valve flow per unit under-pressure "
                            "(physics.md §7: 20 L/min per bar)", 3.3e-9, positive=True)
        p_rel: float = param("Pa", "cross-port relief setting (physics.md §7: 350 bar, caps "
                             "the tension near 10 000 lbf)", 350e5, positive=True)
        K_rel: float = param("m^3/(s*Pa)", "relief flow per unit override (physics.md §7: "
                             "500 L/min at 10 bar)", 8.3e-9, positive=True)
        relief_reference: str = param("1", "what the relief setting is measured from: `case` "
                                      "(p0, physics.md) or `other_line` (differential)",
                                      "case", kind="choice",
                                      choices=tuple(RELIEF_REFERENCE_CODES))

        def validate(self):
            if not self.p_rel > self.p_ch:
                raise ValueError("`p_rel` must be above `p_ch`: the reliefs would open at "
                                 "the charge pressure")

    def derived(self):
        return {"relief_code": RELIEF_REFERENCE_CODES[self.params.relief_reference]}

    def initial(self):
        # the loop at rest sits at the charge pressure
        return {"p_A": self.params.p_ch, "p_B": self.params.p_ch}

    @staticmethod
    def output(p_A, p_B, eps, D_p, omega_p, k_lp, p0, p_ch, K_ck, p_rel, K_rel, relief_code):
        q_p = _pump_flow(eps, p_A, p_B, D_p, omega_p, k_lp)
        q_ch_A, q_ch_B, q_r_AB, q_r_BA = _valve_flows(p_A, p_B, p0, p_ch, K_ck, p_rel, K_rel,
                                                      relief_code)
        dp = p_A - p_B
        return p_A, p_B, dp, q_p, q_r_AB - q_r_BA, q_ch_A + q_ch_B, dp * q_p

    @staticmethod
    def derivative(p_A, p_B, eps, q_m, D_p, omega_p, V_l, E, k_lp, k_ext, p0, p_ch, K_ck,
                   p_rel, K_rel, relief_code):
        q_p = _pump_flow(eps, p_A, p_B, D_p, omega_p, k_lp)
        q_ch_A, q_ch_B, q_r_AB, q_r_BA = _valve_flows(p_A, p_B, p0, p_ch, K_ck, p_rel, K_rel,
                                                      relief_code)
        gain = E / V_l
        relief = q_r_AB - q_r_BA
        dp_A = gain * (q_p - q_m - k_ext * (p_A - p0) + q_ch_A - relief)
        dp_B = gain * (q_m - q_p - k_ext * (p_B - p0) + q_ch_B + relief)
        return dp_A, dp_B

    @staticmethod
    def crossings(p_A, p_B, p0, p_ch, p_rel, relief_code):
        ref_A = p_B if relief_code == 1.0 else p0
        ref_B = p_A if relief_code == 1.0 else p0
        return p_ch - p_A, p_ch - p_B, p_A - ref_A - p_rel, p_B - ref_B - p_rel

    @staticmethod
    def reset(p_A, p_B):
        return p_A, p_B
