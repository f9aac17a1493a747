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
