"""Time stepping of a run: fixed-step and variable-step drivers over one :class:`Evaluator`.

Timing is integer nanoseconds. *Major times* are sample hits (``offset + k*period``, exact
integers), source discontinuities (breakpoints) and ``t_end``. At a major time the engine
computes outputs (discrete blocks with a hit recompute theirs), logs if a log tick falls
there, and updates discrete states; then the solver continues. A variable-step solver never
steps across a major time: the driver asks it to land exactly on the next one, and after a
discrete update calls ``reset`` (which keeps the step size and any Jacobian), not a cold
restart. Log ticks between major times come from the solver's dense output.

Zero-crossing events: after each accepted step the driver evaluates every block's event
functions; a sign change in the declared direction is located on the dense output
(variable-step) and the step is cut back to it, or taken at the step's end (fixed-step, so
located to within ``dt``). The block's ``reset`` kernel then sets new states and modes.
"""

from __future__ import annotations

import math
import time

import numpy as np

from rastflow.engine.compiled_variable import compiled_events_ok, run_compiled_variable
from rastflow.engine.interrupts import SHIELD
from rastflow.engine.run_context import RunContext, compiled_log_columns, python_stretch
from rastflow.errors import SolverError, reraise_interrupt
from rastflow.model.checks import check_fixed_step, state_sparsity
from rastflow.solvers import Status
from rastflow.solvers.settings import log_period_ns

# fixed steps per call of a compiled loop, so that Python (a Ctrl-C, the progress bar) runs
# every few ms to 0.2 s even when the next major time is far (a low log rate)
_SLICE_STEPS = 200_000


def run_fixed(model, solver, options, stats, log, state, progress, note) -> None:
    """Fixed step ``dt``: every step boundary is ``k*dt`` in integer nanoseconds."""
    run = RunContext(model, options, stats, log, state, progress, note)
    dt_ns = round(options.dt * 1e9)
    if dt_ns <= 0:
        raise SolverError(f"dt = {options.dt!r} s is below 1 ns")
    run.log_period_ns = log_period_ns(options.log_rate, dt_ns)
    check_fixed_step(model, dt_ns, run.log_period_ns)
    ev = run.ev
    rhs = ev.rhs
    x = ev.x0.copy()
    sparsity = state_sparsity(model) if solver.implicit else None
    cache = solver.init(rhs, 0.0, x, stats, sparsity=sparsity, adaptive=False)
    t_ns = 0
    g_old = run.initial_side(ev.crossings(0.0, x)) if ev.has_events else None
    jit_steps = None
    if g_old is None and solver.name in ev.steps:
        jit_steps = ev.steps[solver.name]
        evals = 4 if solver.name == "rk4" else 1
    if jit_steps is not None and g_old is None and not run.schedule:
        ticks = ev.ticks.get(solver.name)
        if ticks is None and ev.jit is None:
            ticks = python_ticks(jit_steps, ev.continuous_env)
        done = _compiled_ticks(run, ticks, x, dt_ns, evals) if ticks is not None else None
        x, t_ns, ok = done or _ticks_only(run, jit_steps, x, dt_ns, evals)
        if not ok:
            jit_steps = None      # the loop failed: Python steps from here, naming the block
    while True:
        state["t"] = t_ns / 1e9
        if run.major(t_ns, x):
            cache = solver.invalidate(cache, rhs_changed=True)
        if g_old is not None:
            x, g_old, jumped = run.jump_events(t_ns / 1e9, x, g_old)
            if jumped:
                cache = solver.invalidate(cache, rhs_changed=True)
        if run.stopped is not None:
            run.finish_stopped(x)
            return
        if t_ns >= run.t_end_ns:
            break
        if jit_steps is not None:
            # generated (or compiled) loop up to the next major time (hit, log tick, end)
            stop = min(run.next_hit_ns(), run.next_log, run.t_end_ns)
            n = min((stop - t_ns) // dt_ns, _SLICE_STEPS)
            if n > 0:
                try:
                    x, t_ns = _slice(run, jit_steps, x, t_ns, dt_ns, n, evals)
                except Exception as exc:
                    reraise_interrupt(exc)
                    # redo this stretch step by step in Python, which names the block
                    jit_steps = None
                    continue
                if not np.isfinite(x).all():
                    state["t"] = t_ns / 1e9
                    raise run.nonfinite(x, t_ns / 1e9)
                run.tick_progress(t_ns)
                continue
        h_ns = min(dt_ns, run.t_end_ns - t_ns)
        res = solver.step(rhs, t_ns / 1e9, x, h_ns / 1e9, cache, stats)
        if res.status is not Status.SUCCESS:
            raise SolverError(f"solver `{solver.name}` failed at t = {t_ns / 1e9:.9g} s: "
                              f"{res.status.message}", t=t_ns / 1e9, step=stats.steps,
                              status=res.status)
        x = res.x
        cache = res.cache
        stats.steps += 1
        t_ns += h_ns
        if not np.isfinite(x).all():
            state["t"] = t_ns / 1e9
            raise run.nonfinite(x, t_ns / 1e9)
        if g_old is not None:
            t = t_ns / 1e9
            g_new = ev.crossings(t, x)
            ks = run.fired(g_old, g_new, located=False)
            if ks.size:
                x = run.apply_events(ks, t, x)
                if run.stopped is not None:
                    run.finish_stopped(x)
                    return
                cache = solver.invalidate(cache, rhs_changed=True)
                g_new = ev.crossings(t, x)
            g_old = g_new
        run.tick_progress(t_ns)


def _slice(run, jit_steps, x, t_ns: int, dt_ns: int, n: int, evals: int):
    """``n`` steps of the compiled or generated fixed-step loop from ``t_ns``, counted:
    ``(x, t_ns)`` after them. A signal held during the call is raised after the
    bookkeeping, so the run stops where the slice got to."""
    stats = run.stats
    with SHIELD:
        x = jit_steps(x, t_ns, dt_ns, n, run.ev.p, run.ev.d)
        stats.steps += n
        stats.rhs_evals += evals * n
        t_ns += n * dt_ns
        run.state["t"] = t_ns / 1e9
    return x, t_ns


def _ticks_only(run, jit_steps, x, dt_ns: int, evals: int):
    """What the loop of :func:`run_fixed` does where only log ticks stop the stepping loop
    (no discrete block, no event function), from t = 0, where no ticks loop serves
    (:func:`_compiled_ticks` refuses a log that is not all among the generated outputs, a
    logged signal of array shape), without the per-tick bookkeeping: a
    tick's outputs logged, then the loop to the next tick, as far as ``t_end`` (the tick
    there is the caller's, at its major time). The same calls with the same step counts, so the same
    numbers. Returns ``(x, t_ns, ok)``; not ``ok`` where the loop raised (the caller steps
    on in Python from there)."""
    log, outputs = run.log, run.ev.continuous_env     # a tick without hits: major_outputs
    period, t_end = run.log_period_ns, run.t_end_ns
    t_ns = 0
    while t_ns < t_end:
        if t_ns == run.next_log:
            log(t_ns, outputs(t_ns / 1e9, x))
            run.next_log += period
        n = min((min(run.next_log, t_end) - t_ns) // dt_ns, _SLICE_STEPS)
        if n <= 0:
            break                 # a last step shorter than dt: the caller's
        try:
            x, t_ns = _slice(run, jit_steps, x, t_ns, dt_ns, n, evals)
        except Exception as exc:
            reraise_interrupt(exc)
            return x, t_ns, False
        if not np.isfinite(x).all():
            raise run.nonfinite(x, t_ns / 1e9)
        run.tick_progress(t_ns)
    return x, t_ns, True


#: log rows a call of a compiled ticks loop buffers before it returns to Python
_TICK_ROWS = 1024
#: and the wall time after which a call of :func:`python_ticks` returns at its next tick
_PY_TICKS_S = 0.05


def python_ticks(steps, env_at):
    """The loop of the numba dialect's ``{kind}_ticks`` (:mod:`rastflow.codegen.generate`:
    the same arguments, returns and slices) for the python backend: ``steps`` the generated
    ``{kind}_steps`` (``steps(x, t_ns, dt_ns, n, p, d)``), ``env_at(t, x)`` the env with the
    continuous outputs computed (:meth:`Evaluator.continuous_env`); ``cols`` are env slots.
    The same calls, with the same arguments, as :func:`_ticks_only` makes, so the same
    numbers; what it saves is the per-tick bookkeeping of that loop (the signal shield, the
    counts, the finite check in numpy, the log's one append per tick): about half of a
    mass-spring-damper run's simulation, logged at every step."""

    def ticks(x, t_ns, t_end_ns, dt_ns, next_log, period_ns, stop_ns, max_steps,
              p, d, y, cols, ybuf, tbuf):
        rows = 0
        steps_done = 0
        status = 0
        take = cols.tolist()
        room = tbuf.shape[0]
        deadline = time.perf_counter() + _PY_TICKS_S
        while t_ns < t_end_ns:
            if t_ns == next_log:
                # back to Python (a Ctrl-C, held during the call) at a tick, where the loop
                # of _ticks_only returns too, so the records do not move
                if rows == room or (rows and time.perf_counter() > deadline):
                    return x, t_ns, next_log, rows, steps_done, 1
                env = env_at(t_ns / 1e9, x)
                ybuf[rows] = [env[c] for c in take]
                tbuf[rows] = t_ns
                rows += 1
                next_log += period_ns
            n = (min(next_log, t_end_ns) - t_ns) // dt_ns
            if n <= 0:
                status = 3
                break
            n = min(n, max_steps)
            if steps_done > 0 and steps_done + n > max_steps:
                break
            x = steps(x, t_ns, dt_ns, n, p, d)
            t_ns += n * dt_ns
            steps_done += n
            total = sum(x.tolist())        # inf or nan where a state is (or on overflow)
            if total - total != 0.0 and not np.isfinite(x).all():
                return x, t_ns, next_log, rows, steps_done, 2
            if t_ns >= stop_ns or steps_done >= max_steps:
                break
        return x, t_ns, next_log, rows, steps_done, status

    return ticks


def _compiled_ticks(run, ticks, x, dt_ns: int, evals: int):
    """:func:`_ticks_only` with its loop compiled (``{kind}_ticks`` of the numba dialect,
    :mod:`rastflow.codegen.generate`), or on the python backend written once in Python
    (:func:`python_ticks`): the ticks' rows computed by the generated outputs and logged in
    blocks, the progress bar served at the same times. None where the logged signals are not
    all among the compiled outputs' (the Python loop's then); ``(x, t_ns, False)`` from where
    the loop raised (the caller steps on in Python)."""
    if run.ev.jit is None:
        # python_ticks: the columns are env slots, read from the env it computes
        slots = getattr(run.log, "slots", None)
        if slots is None:
            return None
        cols = np.array(slots, dtype=np.int64)
        y = None
    else:
        layout = run.ev.jit.layout
        cols = compiled_log_columns(run, layout)
        if cols is None:
            return None
        y = np.empty(len(layout.signal_slots))
    ybuf = np.empty((_TICK_ROWS, cols.shape[0]))
    tbuf = np.empty(_TICK_ROWS, dtype=np.int64)
    p, d, stats = run.ev.p, run.ev.d, run.stats
    period, t_end = run.log_period_ns, run.t_end_ns
    t_ns = 0
    while t_ns < t_end:
        with SHIELD:
            try:
                x_new, t_new, next_log, rows, steps, status = ticks(
                    x, t_ns, t_end, dt_ns, run.next_log, period, run.next_progress_ns(),
                    _SLICE_STEPS, p, d, y, cols, ybuf, tbuf)
            except Exception as exc:
                reraise_interrupt(exc)
                return x, t_ns, False
            # the rows, counts and time together, before a held signal is raised
            x, t_ns, run.next_log = x_new, t_new, next_log
            stats.steps += steps
            stats.rhs_evals += evals * steps
            run.state["t"] = t_ns / 1e9
            if rows:
                run.log.rows(tbuf[:rows].copy(), ybuf[:rows].copy())
        if status == 2:
            raise run.nonfinite(x, t_ns / 1e9)
        if status == 3:
            break
        run.tick_progress(t_ns)
    return x, t_ns, True


#: the ``simulation.atol`` a block's declared state tolerances are scales of
REFERENCE_ATOL = 1e-9


def state_tolerances(model, atol: float) -> np.ndarray:
    """The absolute tolerance of each continuous state in a variable-step run: a block's
    declared ``atol`` scaled by ``atol / REFERENCE_ATOL`` (the diagram's setting moves every
    state), one written by the user (``atol_absolute``) as it is, and ``atol`` itself for a
    state that declares none."""
    out = []
    for s in model.states:
        if s.atol is None:
            value = atol
        elif s.atol_absolute:
            value = s.atol
        else:
            value = s.atol * (atol / REFERENCE_ATOL)
        out.extend([value] * (int(np.prod(s.shape)) if s.shape else 1))
    return np.array(out, dtype=float)


def run_variable(model, solver, options, stats, log, state, progress, note) -> None:
    """Variable step: land on every major time, dense output for logs, located events."""
    from rastflow.solvers import PIController, make_integrator

    run = RunContext(model, options, stats, log, state, progress, note)
    if options.log_rate is not None:
        run.log_period_ns = round(1e9 / options.log_rate)
    ev = run.ev
    atol = state_tolerances(model, options.atol)
    # the safety outside the PI exponents for an implicit method (see PIController)
    controller = PIController(rtol=options.rtol, atol=atol if atol.size else options.atol,
                              h_min=options.min_step or 0.0,
                              h_max=options.max_step or math.inf,
                              safety_inside=not solver.implicit)
    x0 = ev.x0.copy()
    if ev.jit is not None and solver.name in ("dopri5", "ros34pw2"):
        # a loop not yet compiled compiles in a second process while this one compiles the
        # model (rastflow.codegen.aside); the loop waits for it, the runner ends it if the
        # run ends first
        from rastflow.codegen.aside import start as start_aside

        state["loops_aside"] = start_aside(solver.name)
        if compiled_events_ok(ev, x0):
            if ev.has_events:
                ev.use_compiled_crossings()
            return run_compiled_variable(run, x0, controller, options, solver)
        aside = state.pop("loops_aside", None)
        if aside is not None:                     # this run will not call the loop
            aside.stop()
        note(0, "the event functions do not compile with numba: the variable-step run is "
                "driven from Python (the model itself still runs compiled)")
    sparsity = state_sparsity(model) if solver.implicit else None
    # outputs, log and updates at t = 0 first, so the integrator's first derivative sees
    # the discrete outputs of the hits at 0
    run.major(0, x0)
    integ = make_integrator(solver, controller, ev.rhs, 0.0, x0, stats=stats,
                            sparsity=sparsity)
    breaks = [round(b * 1e9) for b in model.breakpoints if 0 < b * 1e9 < run.t_end_ns]
    breaks = sorted(set(breaks))
    bi = 0
    t_ns = 0
    g_old = run.initial_side(ev.crossings(0.0, x0)) if ev.has_events else None
    events_here = 0
    while True:
        state["t"] = t_ns / 1e9
        changed = run.major(t_ns, np.asarray(integ.x)) if t_ns > 0 else False
        at_break = bi < len(breaks) and breaks[bi] == t_ns
        if at_break:
            bi += 1
        if changed or (at_break and t_ns > 0):
            integ.reset(t_ns / 1e9, rhs_changed=True)
        if g_old is not None:
            x_now, g_old, jumped = run.jump_events(t_ns / 1e9, np.asarray(integ.x), g_old)
            if jumped:
                integ.reset(t_ns / 1e9, x_now, rhs_changed=True)
        if run.stopped is not None:
            run.finish_stopped(np.asarray(integ.x))
            return
        if t_ns >= run.t_end_ns:
            break
        next_ns = min(run.next_hit_ns(), run.t_end_ns,
                      breaks[bi] if bi < len(breaks) else run.t_end_ns)
        t_stop = next_ns / 1e9
        g_old, events_here = python_stretch(run, integ, t_stop, g_old, events_here)
        if run.stopped is not None:
            run.finish_stopped(np.asarray(integ.x))
            return
        t_ns = next_ns
