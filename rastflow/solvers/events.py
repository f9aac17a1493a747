"""Event location on dense output: the first zero crossing of ``g(t, x)`` inside a step.

The engine evaluates its event functions after each accepted step; :func:`find_event`
samples ``g`` along the step's dense output (so a crossing and re-crossing inside one step
is not missed when the samples resolve it), takes the first bracketing subinterval with the
requested direction and narrows it with the Illinois variant of regula falsi (superlinear,
never leaves the bracket) to ``xtol``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

_EPS = float(np.finfo(float).eps)


class Crossing(NamedTuple):
    """A located event: time [s], state there, and +1 (rising) or -1 (falling)."""

    t: float
    x: np.ndarray
    direction: int


def _crosses(ga: float, gb: float, direction: int) -> bool:
    if direction > 0:
        return ga < 0.0 <= gb
    if direction < 0:
        return ga > 0.0 >= gb
    return (ga < 0.0 <= gb) or (ga > 0.0 >= gb)


def find_event(g: Callable[[float, np.ndarray], float],
               interpolate: Callable[[float], np.ndarray], t0: float, t1: float, *,
               direction: int = 0, samples: int = 4, xtol: float | None = None,
               max_iter: int = 100) -> Crossing | None:
    """First crossing of ``g(t, x(t)) = 0`` in ``(t0, t1]``, or None.

    Parameters
    ----------
    g : scalar event function of ``(t, x)``.
    interpolate : the step's dense output, ``x(t)`` for ``t`` in ``[t0, t1]``
        (``AdaptiveIntegrator.interpolate``).
    t0, t1 : the step ``[t_prev, t]``.
    direction : +1 only rising crossings (``g`` from < 0 to >= 0), -1 only falling, 0 both.
        A ``g`` exactly 0 at ``t0`` (an event handled there) does not start a crossing.
    samples : subintervals checked for a sign change, in time order.
    xtol : width [s] of the final bracket; default ``max(1e-12, 4 eps |t1|)``.

    Returns
    -------
    Crossing with ``t`` the right end of the final bracket, where ``g`` already has its
    post-crossing sign (or is 0), and ``x = interpolate(t)``.
    """
    if xtol is None:
        xtol = max(1e-12, 4.0 * _EPS * max(abs(t0), abs(t1)))

    def g_at(tq: float) -> float:
        return float(g(tq, interpolate(tq)))

    grid = np.linspace(t0, t1, samples + 1)
    grid[-1] = t1
    ta, ga = t0, g_at(t0)
    if ga == 0.0:
        # Starting on the surface (right after this event fired): take the sign g has just
        # inside the step, found by halving towards t0, so a crossing back within the first
        # sample interval (a bounce inside one long step) is bracketed, not skipped.
        tn, near = float(grid[1]), None
        for _ in range(40):
            gn = g_at(tn)
            if gn != 0.0:
                near = (tn, gn)
            tn = t0 + 0.5 * (tn - t0)
            if tn - t0 <= xtol:
                break
        if near is not None:
            ta, ga = near
            grid = np.concatenate(([ta], grid[grid > ta]))
    for tb in grid[1:]:
        tb = float(tb)
        gb = g_at(tb)
        if _crosses(ga, gb, direction):
            t_hit = _illinois(g_at, ta, tb, ga, gb, xtol, max_iter)
            return Crossing(t=t_hit, x=np.array(interpolate(t_hit)),
                            direction=1 if ga < 0.0 else -1)
        ta, ga = tb, gb
    return None


def _illinois(g_at, ta: float, tb: float, ga: float, gb: float, xtol: float,
              max_iter: int) -> float:
    """Narrow ``[ta, tb]`` (``ga`` nonzero, ``gb`` of the other sign or 0) to ``xtol``."""
    side = 0
    if gb == 0.0:
        return tb
    for _ in range(max_iter):
        width = tb - ta
        if width <= xtol:
            break
        denom = gb - ga
        tm = tb - gb * width / denom if denom != 0.0 else 0.5 * (ta + tb)
        if not (ta < tm < tb):
            tm = 0.5 * (ta + tb)
        # Keep every probe at least xtol/2 inside the bracket so it shrinks to xtol.
        tm = min(max(tm, ta + 0.5 * xtol), tb - 0.5 * xtol)
        gm = g_at(tm)
        if gm == 0.0:
            return tm
        if gm * ga > 0.0:
            ta, ga = tm, gm
            if side == -1:
                gb *= 0.5
            side = -1
        else:
            tb, gb = tm, gm
            if side == 1:
                ga *= 0.5
            side = 1
    return tb
