"""Shared numerics for block kernels: smoothed sign, regularized square root, saturation.

Every block uses these instead of rolling its own, so a user can compare the smooth forms
with the exact, event-driven ones. All functions take and return floats, hold no state and
use only ``math``, so generated code and numba call them unchanged.
"""

from __future__ import annotations

import math


def sign(v: float) -> float:
    """Exact signum: -1, 0 or +1 (discontinuous; pair it with zero-crossing events)."""
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


def smooth_sign(v: float, v_eps: float) -> float:
    """``tanh(v / v_eps)``: a sign() that is smooth over a band of width ~ ``v_eps``."""
    return math.tanh(v / v_eps)


def regularized_sqrt(dp: float, dp_tr: float) -> float:
    """Signed square root ``sign(dp) * sqrt(|dp|)`` with a laminar zone ``|dp| < dp_tr``.

    Inside the zone a cubic ``sqrt(dp_tr) * r * (5/4 - r^2/4)`` with ``r = dp / dp_tr``
    matches the root's value and slope at ``|dp| = dp_tr``, so the flow law has a finite slope
    ``1.25 / sqrt(dp_tr)`` at zero drop (an orifice's infinite gain there makes explicit
    solvers chatter near valve null).
    """
    if dp >= dp_tr:
        return math.sqrt(dp)
    if dp <= -dp_tr:
        return -math.sqrt(-dp)
    r = dp / dp_tr
    return math.sqrt(dp_tr) * r * (1.25 - 0.25 * r * r)


def saturate(x: float, lo: float, hi: float) -> float:
    """Clamp ``x`` to ``[lo, hi]``."""
    if x > hi:
        return hi
    if x < lo:
        return lo
    return x


# -- Coulomb friction in three forms -------------------------------------------------------
# Each returns the friction force (or torque) that OPPOSES the motion, so a block writes
#     m dv/dt = f_drive - friction
# where f_drive is every other force on the body (including viscous terms). Blocks pick the
# form with a structural parameter `friction: tanh | sign | karnopp` and pass the numeric
# code FRICTION_TANH / FRICTION_SIGN / FRICTION_KARNOPP to their kernels.

FRICTION_TANH = 0.0
FRICTION_SIGN = 1.0
FRICTION_KARNOPP = 2.0
FRICTION_CODES = {"tanh": FRICTION_TANH, "sign": FRICTION_SIGN, "karnopp": FRICTION_KARNOPP}


def friction_tanh(v: float, f_c: float, v_eps: float) -> float:
    """Smoothed Coulomb friction ``f_c * tanh(v / v_eps)`` (ODE-solver friendly)."""
    return f_c * math.tanh(v / v_eps)


def friction_karnopp(v: float, f_drive: float, f_c: float, f_s: float, v_eps: float) -> float:
    """Karnopp stick-slip: inside the stick band ``|v| < v_eps`` friction balances the drive
    up to the breakaway force ``f_s``; outside it is ``f_c * sign(v)``."""
    if abs(v) < v_eps:
        return saturate(f_drive, -f_s, f_s)
    return f_c * sign(v)


def friction_event(mode: float, f_drive: float, f_c: float, f_s: float) -> float:
    """Exact Coulomb friction driven by a stick/slip *mode* that zero-crossing events switch:
    slipping (mode = +1/-1, the direction of motion) gives ``f_c * mode``; stuck (mode 0)
    friction balances the drive (the block holds v = 0 exactly)."""
    if mode == 0.0:
        return saturate(f_drive, -f_s, f_s)
    return f_c * mode


def friction_crossings(v: float, mode: float, f_drive: float, f_s: float):
    """Event functions of :func:`friction_event`: (v reaches 0 while slipping, the drive
    exceeds breakaway while stuck). Declare them as ZeroCrossing("stop", 0) and
    ZeroCrossing("breakaway", +1)."""
    if mode == 0.0:
        return 1.0, abs(f_drive) - f_s
    return v * mode, -1.0


def friction_new_mode(f_drive: float, f_s: float) -> float:
    """The mode after a friction event at v = 0: stick if the drive is below breakaway,
    else slip in the drive's direction. The block sets v = 0 with it.

    The comparison is strict: a located breakaway event stops where ``|f_drive| - f_s`` has
    just reached zero (or passed it), and must then slip, not stick again forever.
    """
    if abs(f_drive) < f_s:
        return 0.0
    return sign(f_drive)


def friction_derived(kind: str) -> dict[str, float]:
    """The numeric kernel arguments of a block's friction choice: ``friction_code``, and a
    constant ``slip = 1`` for the forms without a stick/slip mode (only ``sign`` has one,
    switched by events)."""
    values = {"friction_code": FRICTION_CODES[kind]}
    if kind != "sign":
        values["slip"] = 1.0  # no stick/slip mode without events: always "slipping"
    return values


def friction_initial(kind: str) -> dict[str, float]:
    """Initial values of the friction mode: stuck (0) for ``sign``, nothing otherwise."""
    return {"slip": 0.0} if kind == "sign" else {}


def friction_force(code: float, v: float, slip: float, f_drive: float, f_c: float,
                   f_s: float, v_eps: float) -> float:
    """The friction opposing motion in the form a block's ``friction_code`` selects:
    event-driven sign (with its ``slip`` mode), Karnopp band, or tanh."""
    if code == FRICTION_SIGN:
        return friction_event(slip, f_drive, f_c, f_s)
    if code == FRICTION_KARNOPP:
        return friction_karnopp(v, f_drive, f_c, f_s, v_eps)
    return friction_tanh(v, f_c, v_eps)
