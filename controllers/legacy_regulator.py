"""The legacy drive's hydromechanical pump regulator (physics.md §7): tension and speed
feedback on the stroke of the closed-loop pump, with its load-cell lag, transport delay and
slow stroke servo."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.numerics import saturate
from rastflow.registry import register

#: numeric codes of the ``schedule`` choice, passed to the kernels
SCHEDULE_CODES = {"none": 0.0, "tension_set": 1.0}


def _command(F_m, F_set, theta_dot, K_Fr, K_v, F_ref, F_floor, D_m, D_p, omega_p, i,
             schedule_code):
    """(unclipped command, speed-matching stroke eps_v)."""
    eps_v = D_m * i * theta_dot / (D_p * omega_p)
    norm = max(F_set, F_floor) if schedule_code == 1.0 else F_ref
    return K_v * eps_v + K_Fr * (F_set - F_m) / norm, eps_v


def _servo_rate(eps, q2, u, tau):
    """(unclipped servo rate, delayed command before its clip)."""
    u_delayed = u - q2
    return (saturate(u_delayed, -1.0, 1.0) - eps) / tau, u_delayed


@register
class LegacyRegulator(Block):
    r"""Hydromechanical stroke regulator of the legacy closed-loop pump (physics.md §7)::

        u    = sat[K_v eps_v + K_Fr (F_set - F_m) / F_n, -1, 1]
        eps_v = D_m i theta_dot / (D_p omega_p)          (stroke matching the drum speed)
        tau_F F_m' = F - F_m                              (hydraulic load cell, 20 ms)
        u_d  = sat[P_2(s) u, -1, 1]                        (transport delay T_d, Pade)
        eps' = sat[(u_d - eps) / tau, -1/t_stroke, 1/t_stroke]   (stroke servo)

    ``F_n`` is the tension the gain is normalised by: ``schedule: none`` (the baseline, a
    fielded regulator with one fixed gain) uses the constant ``F_ref``, so the tension gain
    is ``K_Fr / F_ref`` per newton at every set point; ``schedule: tension_set`` uses
    ``F_set`` (floored at ``F_floor``), physics.md's relative, scheduled gain.

    The delay is the 2nd-order Pade approximant
    ``P_2(s) = (1 - sT/2 + (sT)^2/12) / (1 + sT/2 + (sT)^2/12)``, ``T = T_d``, realised as
    ``u_d = u - q2`` with the dimensionless states (both 0 at rest, ``q1 -> u``)::

        q1' = q2 / T,        q2' = (12 / T) (u - q1 - q2 / 2)

    whose step response is ``1 - 4 sqrt(3) exp(-3t/T) sin(sqrt(3) t / T)``: it starts at
    1, undershoots to -0.40 at ``t = 0.30 T`` and settles (the all-pass artefact of any
    Pade delay). ``T_d: 0`` removes the delay (``u_d = u``). ``u_d`` is clipped to the
    servo's full stroke, so the Pade overshoot never commands beyond ``|eps| = 1``: ``eps``
    stays in [-1, 1]. The rate limit is a full stroke (0 to 1) in ``t_stroke``.

    The corners of the three clips (``u``, ``u_d``, the rate limit) are zero crossings with
    no reset, located and logged like the ``saturation`` block's.

    Set ``initial: {F_m: <tension at t = 0>}`` (and ``eps`` if the loop starts moving) to
    start without a transient.

    ==============  ======  ================================================
    port            unit    meaning
    ==============  ======  ================================================
    ``F_set``       N       tension set point (in)
    ``tension``     N       cable tension, raw (in)
    ``theta_dot``   rad/s   drum speed, > 0 reeling in (in)
    ``eps``         1       pump stroke in [-1, 1] (out)
    ``u``           1       regulator command before the delay, clipped (out)
    ``u_d``         1       delayed command, clipped (out)
    ``eps_v``       1       speed-matching stroke ``D_m i theta_dot / (D_p omega_p)`` (out)
    ``F_m``         N       lagged (load-cell) tension (out)
    ==============  ======  ================================================
    """

    type_name = "legacy_regulator"
    inputs = (Port("F_set", "N", doc="tension set point"),
              Port("tension", "N", doc="cable tension (raw; the block lags it by tau_F)"),
              Port("theta_dot", "rad/s", doc="drum speed, positive reeling in"))
    outputs = (Port("eps", "1", doc="pump stroke in [-1, 1], > 0 reels in"),
               Port("u", "1", doc="regulator command before the delay, clipped to [-1, 1]"),
               Port("u_d", "1", doc="delayed command (Pade), clipped to [-1, 1]"),
               Port("eps_v", "1", doc="stroke matching the drum speed, "
                                      "D_m i theta_dot / (D_p omega_p)"),
               Port("F_m", "N", doc="lagged (hydraulic load-cell) tension"))
    states = (State("F_m", "N", atol=1e-3, doc="lagged (load-cell) tension"),
              State("q1", "1", atol=1e-8, doc="Pade delay state (tends to u)"),
              State("q2", "1", atol=1e-8, doc="Pade delay state (u - u_d)"),
              State("eps", "1", atol=1e-8, doc="pump stroke"))
    feedthrough = ("F_set", "theta_dot")
    zero_crossings = (
        ZeroCrossing("command_high", 0, "the command reaches +1"),
        ZeroCrossing("command_low", 0, "the command reaches -1"),
        ZeroCrossing("delayed_high", 0, "the delayed command reaches +1"),
        ZeroCrossing("delayed_low", 0, "the delayed command reaches -1"),
        ZeroCrossing("rate_high", 0, "the stroke rate reaches +1/t_stroke"),
        ZeroCrossing("rate_low", 0, "the stroke rate reaches -1/t_stroke"))

    @dataclass(frozen=True)
    class Params(Params):
        K_Fr: float = param("1", "tension gain: stroke per relative tension error "
                            "(physics.md §7: 2.0 with the accumulator)", 2.0)
        K_v: float = param("1", "speed gain on the speed-matching stroke; < 1 keeps the loop "
                           "type-1 (physics.md §7: 0.9)", 0.9)
        schedule: str = param("1", "tension-gain normalisation: `none` (baseline, fixed "
                              "F_ref) or `tension_set` (F_set, physics.md's scheduled gain)",
                              "none", kind="choice", choices=tuple(SCHEDULE_CODES))
        F_ref: float = param("N", "tension the fixed gain is normalised by (chosen: 1844 lbf, "
                             "the geometric mean of 850-4000 lbf, so the fixed gain is within "
                             "2.2x of the scheduled one at every Table 1 set point)",
                             1844.0 * 4.44822, positive=True)
        F_floor: float = param("N", "floor of F_set in the scheduled normalisation (no "
                               "division by a zero set point)", 100.0 * 4.44822, positive=True)
        tau_F: float = param("s", "hydraulic load-cell lag (physics.md §7: 20 ms)", 0.02,
                             positive=True)
        T_d: float = param("s", "transport delay of the hydromechanical feedback, 2nd-order "
                           "Pade (physics.md §7: 30 ms; 0 removes it)", 0.03, nonnegative=True)
        tau: float = param("s", "stroke servo time constant (physics.md §7: 0.15 s, the "
                           "0.1-0.25 s class)", 0.15, positive=True)
        t_stroke: float = param("s", "fastest full stroke, 0 to 1 (physics.md §7: 0.12 s)",
                                0.12, positive=True)
        D_m: float = param("m^3/rad", "motor displacement, for eps_v (physics.md §7: "
                           "250 cc/rev)", 250e-6 / (2.0 * math.pi), positive=True)
        D_p: float = param("m^3/rad", "pump displacement at full stroke, for eps_v "
                           "(physics.md §7: 280 cc/rev)", 280e-6 / (2.0 * math.pi),
                           positive=True)
        omega_p: float = param("rad/s", "pump shaft speed, for eps_v (physics.md: 1780 rpm)",
                               1780.0 * 2.0 * math.pi / 60.0, positive=True)
        i: float = param("1", "gear ratio: motor turns per drum turn (physics.md §2: 5)", 5.0,
                         positive=True)

    def derived(self):
        T_d = self.params.T_d
        return {"schedule_code": SCHEDULE_CODES[self.params.schedule],
                "inv_T": 1.0 / T_d if T_d > 0.0 else 0.0,
                "stroke_rate": 1.0 / self.params.t_stroke}

    @staticmethod
    def output(F_m, q2, eps, F_set, theta_dot, K_Fr, K_v, F_ref, F_floor, D_m, D_p, omega_p,
               i, schedule_code):
        raw, eps_v = _command(F_m, F_set, theta_dot, K_Fr, K_v, F_ref, F_floor, D_m, D_p,
                              omega_p, i, schedule_code)
        u = saturate(raw, -1.0, 1.0)
        return eps, u, saturate(u - q2, -1.0, 1.0), eps_v, F_m

    @staticmethod
    def derivative(F_m, q1, q2, eps, F_set, tension, theta_dot, K_Fr, K_v, F_ref, F_floor,
                   tau_F, tau, D_m, D_p, omega_p, i, schedule_code, inv_T, stroke_rate):
        raw, _ = _command(F_m, F_set, theta_dot, K_Fr, K_v, F_ref, F_floor, D_m, D_p,
                          omega_p, i, schedule_code)
        u = saturate(raw, -1.0, 1.0)
        rate, _ = _servo_rate(eps, q2, u, tau)
        return ((tension - F_m) / tau_F,
                q2 * inv_T,
                12.0 * inv_T * (u - q1 - 0.5 * q2),
                saturate(rate, -stroke_rate, stroke_rate))

    @staticmethod
    def crossings(F_m, q2, eps, F_set, theta_dot, K_Fr, K_v, F_ref, F_floor, tau, D_m, D_p,
                  omega_p, i, schedule_code, stroke_rate):
        raw, _ = _command(F_m, F_set, theta_dot, K_Fr, K_v, F_ref, F_floor, D_m, D_p,
                          omega_p, i, schedule_code)
        rate, u_delayed = _servo_rate(eps, q2, saturate(raw, -1.0, 1.0), tau)
        return (raw - 1.0, raw + 1.0, u_delayed - 1.0, u_delayed + 1.0,
                rate - stroke_rate, rate + stroke_rate)

    @staticmethod
    def reset(F_m, q1, q2, eps):
        return F_m, q1, q2, eps
