"""Cable-end motion sources: the relative ship-helicopter motion seen at the probe.

The cable-end velocity ``v_e`` is positive away from the winch (physics.md §3), so a
positive ``v_e`` pays cable out and a negative one (the helicopter descending towards the
deck) makes the winch reel in. Both profiles are functions of time only, with the position
``x_e`` (``x_e(0) = 0``) in closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, param
from rastflow.registry import register

PROFILE_CODES = {"sine": 0.0, "bounce": 1.0}


def _ramp_weight(t: float, ramp_time: float) -> tuple[float, float]:
    """Raised-cosine ramp-in ``w = (1 - cos(pi t / T)) / 2`` on ``[0, T]``, 1 after, and its
    integral ``W = int_0^t w``. ``w`` and ``dw/dt`` are continuous at both ends."""
    if t >= ramp_time:
        return 1.0, t - 0.5 * ramp_time
    a = math.pi / ramp_time
    return 0.5 * (1.0 - math.cos(a * t)), 0.5 * t - 0.5 * math.sin(a * t) / a


def _one_minus_cos_over(c: float, t: float) -> float:
    """``int_0^t sin(c s) ds = (1 - cos(c t)) / c``, written ``2 sin^2(c t / 2) / c`` (no
    cancellation for small c; 0 at c = 0)."""
    if c == 0.0:
        return 0.0
    s = math.sin(0.5 * c * t)
    return 2.0 * s * s / c


def _ramped_sine_integral(t, omega, a):
    """``int_0^t sin(omega s) (1 - cos(a s)) / 2 ds``, using
    ``sin(w s) cos(a s) = (sin((w + a) s) + sin((w - a) s)) / 2``."""
    return 0.5 * (_one_minus_cos_over(omega, t)
                  - 0.5 * (_one_minus_cos_over(omega + a, t)
                           + _one_minus_cos_over(omega - a, t)))


def _sine(t, V_pk, frequency, ramp_time):
    """(v_e, x_e) of the ramped sine ``V_pk w(t) sin(omega t)``."""
    omega = 2.0 * math.pi * frequency
    if ramp_time <= 0.0:
        return V_pk * math.sin(omega * t), V_pk * _one_minus_cos_over(omega, t)
    a = math.pi / ramp_time
    if t < ramp_time:
        w, _ = _ramp_weight(t, ramp_time)
        return V_pk * w * math.sin(omega * t), V_pk * _ramped_sine_integral(t, omega, a)
    x = V_pk * (_ramped_sine_integral(ramp_time, omega, a) + _one_minus_cos_over(omega, t)
                - _one_minus_cos_over(omega, ramp_time))
    return V_pk * math.sin(omega * t), x


def _bounce(t, v_bounce, ramp_time, stop_time, stop_duration):
    """(v_e, x_e): ramp in to ``v_bounce``, hold, then a linear stop to 0 over
    ``stop_duration`` from ``stop_time``, then rest."""
    if t < stop_time:
        if ramp_time <= 0.0:
            return v_bounce, v_bounce * t
        w, big_w = _ramp_weight(t, ramp_time)
        return v_bounce * w, v_bounce * big_w
    x_stop = v_bounce * (stop_time - 0.5 * ramp_time)
    tau = min(t - stop_time, stop_duration)
    x = x_stop + v_bounce * (tau - 0.5 * tau * tau / stop_duration)
    if t >= stop_time + stop_duration:
        return 0.0, x
    return v_bounce * (1.0 - tau / stop_duration), x


@register
class CableEndVelocity(Block):
    """Cable-end velocity ``v_e(t)`` (positive away from the winch) and position ``x_e(t)``.

    ``profile: sine`` (paper §3.1, the MIL-R-85111A sinusoid)::

        v_e = V_pk w(t) sin(2 pi f t),   w = (1 - cos(pi t / ramp_time)) / 2 for t < ramp_time

    the raised-cosine ramp-in ``w`` (1 after ``ramp_time``) starts the run from rest without
    a jerk; ``frequency`` is in Hz (``"9.5 1/min"`` works).

    ``profile: bounce`` (paper §3.2, the landing bounce): ``v_e`` ramps in (raised cosine,
    ``ramp_time``) to ``v_bounce``, holds it, and at ``stop_time`` falls *linearly* (a
    constant deceleration ``|v_bounce| / stop_duration``) to 0 at ``stop_time +
    stop_duration``, then stays 0. The stop's start and end are declared breakpoints. The
    default ``v_bounce = -12 ft/s`` is the cable end approaching the winch (the winch reeling
    in), which the stop turns into a tension spike; a positive value would slacken the cable.

    ==========  ======  ==============================================
    port        unit    meaning
    ==========  ======  ==============================================
    ``v_e``     m/s     cable-end velocity, positive away from the winch
    ``x_e``     m       cable-end displacement from t = 0, same sign
    ==========  ======  ==============================================
    """

    type_name = "cable_end_velocity"
    outputs = (Port("v_e", "m/s", doc="cable-end velocity, positive away from the winch"),
               Port("x_e", "m", doc="cable-end displacement since t = 0, positive away from "
                                    "the winch"))

    @dataclass(frozen=True)
    class Params(Params):
        profile: str = param("1", "`sine` (heave sinusoid) or `bounce` (landing stop)", "sine",
                             kind="choice", choices=tuple(PROFILE_CODES))
        V_pk: float = param("m/s", "sine: peak cable-end speed", 5.4864)
        frequency: float = param("Hz", "sine: frequency of the heave cycle", 9.5 / 60.0,
                                 nonnegative=True)
        ramp_time: float = param("s", "duration of the raised-cosine ramp-in (0: none)", 3.0,
                                 nonnegative=True)
        v_bounce: float = param("m/s", "bounce: cable-end velocity before the stop (negative: "
                                "towards the winch)", -3.6576)
        stop_time: float = param("s", "bounce: time the stop begins", 6.0, nonnegative=True)
        stop_duration: float = param("s", "bounce: duration of the linear stop to rest", 0.2,
                                     positive=True)

        def validate(self):
            if self.profile == "bounce" and self.stop_time < self.ramp_time:
                raise ValueError(f"`stop_time` ({self.stop_time:g} s) must not come before "
                                 f"the ramp-in ends (`ramp_time` = {self.ramp_time:g} s)")

    def derived(self):
        return {"profile_code": PROFILE_CODES[self.params.profile]}

    def breakpoints(self, t_end):
        if self.params.profile != "bounce":
            return []
        start = self.params.stop_time
        return [b for b in (start, start + self.params.stop_duration) if b <= t_end]

    @staticmethod
    def output(t, profile_code, V_pk, frequency, ramp_time, v_bounce, stop_time,
               stop_duration):
        if profile_code == 1.0:
            return _bounce(t, v_bounce, ramp_time, stop_time, stop_duration)
        return _sine(t, V_pk, frequency, ramp_time)
