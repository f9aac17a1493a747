"""The one check of a run's settings, shared by the diagram loader (``simulation:`` and
``--set simulation.*``: exit 3 at the value's location), the command line (``--t-end``,
``--dt``, ``--seed``, ``--solver``: exit 2) and replay (the settings a file carries).

The limits, stated once (README "Exit codes"):

=============  =====================================================================
setting        allowed
=============  =====================================================================
``t_end``      finite, above 0, at most :data:`MAX_T_END` (1e9 s: integer-nanosecond time)
``dt``         finite, at least 1 ns, at most :data:`MAX_T_END`
``log_rate``   from 1e-9 Hz to 1 GHz (a 1 ns period); at most
               :data:`MAX_LOG_TICKS` ticks over the run (also at the default rate);
               fixed-step: at most one tick per step, the log period a whole number of
               steps
``rtol``       finite, above 0, below 1; ``atol`` finite, above 0; both at least the
               smallest normal float (2.2e-308)
``seed``       an integer in [0, 2^63)
``solver``     a registered solver (:data:`rastflow.solvers.SOLVERS`)
``backend``    auto, python, numba or interpreted
=============  =====================================================================
"""

from __future__ import annotations

import difflib
import math
import numbers
import sys
from collections.abc import Mapping
from typing import Any

#: solvers that always run fixed-step (no error estimate; or implicit fixed-step methods)
FIXED_STEP = ("euler", "rk4", "heun", "backward_euler", "trbdf2")
#: the longest run: times are integer nanoseconds in int64 (9.2e9 s), kept well inside
MAX_T_END = 1e9
#: the most log ticks one run may write (10^8 ticks of a few signals is gigabytes already)
MAX_LOG_TICKS = 1e8
#: the SI units of the simulation settings that have one (the rest are names, counts or
#: lists), for the commands that show them (``check``, ``params``)
SETTING_UNITS = {"t_end": "s", "dt": "s", "max_step": "s", "min_step": "s",
                 "log_rate": "Hz", "log_slow_rate": "Hz"}
#: without ``log.rate``, runs log every fixed step up to this rate (1 kHz); variable-step
#: runs log at 1 kHz.
DEFAULT_LOG_PERIOD_NS = 1_000_000


def log_period_ns(log_rate: float | None, dt_ns: int | None = None) -> int:
    """A run's log period [ns]: ``1 / log_rate``, else the default, every fixed step of
    ``dt_ns`` up to 1 kHz (a fixed-step run) or 1 ms (a variable-step one)."""
    if log_rate is not None:
        return round(1e9 / log_rate)
    if dt_ns is None:
        return DEFAULT_LOG_PERIOD_NS
    return -(-DEFAULT_LOG_PERIOD_NS // dt_ns) * dt_ns
BACKENDS = ("auto", "python", "numba", "interpreted")


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    return float(value)


def check_settings(values: Mapping[str, Any], grid: bool = True) -> list[tuple[str, str]]:
    """``(key, what is wrong)`` for every setting of ``values`` (SI numbers: ``t_end``,
    ``dt``, ``log_rate``, ``rtol``, ``atol``, ``seed``, ``solver``, ``backend``) outside
    the limits above; keys that are absent or ``None`` are not checked. ``grid=False``
    leaves the fixed-step log grid to :func:`rastflow.model.checks.check_fixed_step`,
    which names a block off the grid before the log period."""
    from rastflow.solvers import SOLVERS

    out: list[tuple[str, str]] = []

    def bad(key, message):
        out.append((key, message))

    t_end = _number(values.get("t_end"))
    if values.get("t_end") is not None:
        if t_end is None or not math.isfinite(t_end) or not t_end > 0:
            bad("t_end", f"t_end must be a finite time above 0 s, not {values['t_end']!r}")
            t_end = None
        elif t_end > MAX_T_END:
            bad("t_end", f"t_end {t_end:g} s is beyond the longest run, {MAX_T_END:g} s")
            t_end = None
    dt = _number(values.get("dt"))
    if values.get("dt") is not None:
        if dt is None or not math.isfinite(dt) or not dt >= 1e-9:
            bad("dt", f"dt must be a finite step of at least 1 ns, not {values['dt']!r}")
            dt = None
        elif dt > MAX_T_END:
            bad("dt", f"dt {dt:g} s is beyond the longest run, {MAX_T_END:g} s")
            dt = None
    solver = values.get("solver")
    if solver is not None and solver not in SOLVERS:
        near = difflib.get_close_matches(str(solver), list(SOLVERS), n=1)
        hint = f"; did you mean `{near[0]}`?" if near else \
            f"; known: {', '.join(sorted(SOLVERS))}"
        bad("solver", f"unknown solver `{solver}`{hint}")
    rate = _number(values.get("log_rate"))
    if values.get("log_rate") is None and t_end is not None:
        # the default rate counts too: `--set simulation.t_end=1e9` would log 1e12 ticks
        period_ns = log_period_ns(None, max(1, round(dt * 1e9))
                                  if solver in FIXED_STEP and dt is not None else None)
        ticks = t_end * 1e9 / period_ns
        if ticks > MAX_LOG_TICKS:
            bad("t_end", f"t_end {t_end:g} s at the default log rate ({1e9 / period_ns:g} Hz) "
                         f"is {ticks:.3g} ticks, beyond {MAX_LOG_TICKS:.0e}; set a lower "
                         f"simulation.log.rate or a shorter t_end")
    if values.get("log_rate") is not None:
        if rate is None or not math.isfinite(rate) or not rate >= 1.0 / MAX_T_END \
                or rate > 1e9:
            bad("log_rate", f"log rate must be from {1.0 / MAX_T_END:g} Hz (one tick in the "
                            f"longest run) to 1 GHz, not {values['log_rate']!r}")
        elif t_end is not None and t_end * rate > MAX_LOG_TICKS:
            bad("log_rate", f"log rate {rate:g} Hz over {t_end:g} s is {t_end * rate:.3g} "
                            f"ticks, beyond {MAX_LOG_TICKS:.0e}; log less often or less long")
        elif grid and dt is not None and solver in FIXED_STEP:
            dt_ns, period_ns = round(dt * 1e9), round(1e9 / rate)
            if period_ns < dt_ns:
                bad("log_rate", f"log rate {rate:g} Hz is above one tick per fixed step "
                                f"(dt {dt:g} s: at most {1 / dt:g} Hz)")
            elif period_ns % dt_ns:
                bad("log_rate", f"the log period {period_ns / 1e6:g} ms is not a whole "
                                f"number of fixed steps dt = {dt_ns / 1e6:g} ms; choose "
                                f"a log rate whose period is a multiple of dt")
    for key in ("rtol", "atol"):
        raw = values.get(key)
        if raw is None:
            continue
        v = _number(raw)
        if v is None or not math.isfinite(v) or not v > 0 or (key == "rtol" and v >= 1):
            below = " and below 1" if key == "rtol" else ""
            bad(key, f"{key} must be a finite number above 0{below}, not {raw!r}")
        elif v < sys.float_info.min:
            why = ("the error scale atol + rtol |x| of a state at 0 would be subnormal"
                   if key == "atol" else "far below the float precision (2.2e-16), no "
                   "step can meet it")
            bad(key, f"{key} = {raw!r} is below the smallest normal float "
                     f"({sys.float_info.min:.3g}): {why}")
    seed = values.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, numbers.Integral)
                             or not 0 <= int(seed) < 2**63):
        bad("seed", f"seed must be an integer from 0 to 2^63 - 1, not {seed!r}")
    backend = values.get("backend")
    if backend is not None and backend not in BACKENDS:
        bad("backend", f"unknown backend `{backend}`; use {', '.join(BACKENDS)}")
    return out
