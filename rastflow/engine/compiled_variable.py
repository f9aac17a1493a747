"""The compiled variable-step driver: Dormand-Prince or Rosenbrock-W in numba segment loops.

The compiled loops (:mod:`rastflow.codegen.segments`) step between major times (sample hits,
breakpoints, t_end): they land exactly on each and keep their step size (and the Jacobian)
across them; only a changed right-hand side (a discrete update) drops the FSAL derivative.

Log ticks between major times are computed inside the loop from the method's continuous
extension, outputs included, into a buffer flushed here; so the step sequence does not
depend on the log rate. Event functions are evaluated after every accepted step; when one
crossed, the loop locates the crossing on the step's continuous extension, ends the step
there and applies the resets (the generated ``reset_event``), as the Python driver does;
the events it applied come back in a buffer and are noted here. Where a reset does not
compile, a step in which a function crossed is handed back and redone by the Python driver
(:func:`rastflow.engine.run_context.python_stretch`). Where every discrete block compiles,
sample hits run inside the loop too, a noisy block's draws read from its stream's buffer.

:class:`_Segments` holds the arrays a loop works in and what it keeps between calls;
:func:`run_compiled_variable` is the walk over major times.
"""

from __future__ import annotations

import math

import numpy as np

from rastflow.engine.evaluator import NOISE_AHEAD
from rastflow.engine.interrupts import SHIELD
from rastflow.engine.run_context import (
    MAX_EVENTS_AT_ONE_TIME,
    RunContext,
    compiled_log_columns,
    python_stretch,
)
from rastflow.errors import SolverError, reraise_interrupt
from rastflow.model.checks import state_sparsity
from rastflow.model.compiled import CompiledModel
from rastflow.solvers.base import Status

#: rows of the compiled loops' log buffer (grown when one step covers more ticks, up to
#: _LOG_ROWS_MAX: steps are capped to that many log periods, so memory stays bounded)
_LOG_ROWS = 1024
_LOG_ROWS_MAX = 65536
#: rows of the compiled loops' event buffer (flushed at every return, and when full)
_EVENT_ROWS = 1024
#: the compiled loops' cap on steps in one segment
_MAX_STEPS = 10_000_000
# steps per call of a compiled loop: with the log written inside the loop, one stretch may be
# the whole run, and Python (a Ctrl-C, the progress bar) gets control back only between
# calls; 20,000 steps are a few ms to 0.2 s, and the return costs about 0.1 ms
_SLICE_STEPS = 20_000


def _compiled_hits_ok(ev, x0: np.ndarray) -> bool:
    """Whether sample hits can run inside the compiled loop: the generated ``hit`` compiles
    (a block wrapping filterpy, say, does not). A noisy block's draws come from its
    stream's buffer (:class:`~rastflow.engine.evaluator.NoiseStreams`)."""
    try:
        ev.jit.hit(0.0, x0, ev.p, ev.d.copy(), np.zeros(len(ev.model.blocks), dtype=np.bool_),
                   np.empty(len(ev.jit.layout.signal_slots)))
    except Exception as exc:  # noqa: BLE001 - numba typing errors have no common public base
        reraise_interrupt(exc)
        return False
    return True


def compiled_events_ok(ev, x0: np.ndarray) -> bool:
    """Whether the generated ``crossings`` compiles (a block's event kernel may use what
    numba cannot); the compiled loops call it after every step."""
    if not ev.has_events:
        return True
    try:
        ev.jit.crossings(0.0, x0, ev.p, ev.d, np.zeros(len(ev.directions)))
    except Exception as exc:  # noqa: BLE001 - numba typing errors have no common public base
        reraise_interrupt(exc)
        return False
    return True


def _compiled_resets_ok(ev, x0: np.ndarray) -> bool:
    """Whether the generated ``reset_event`` compiles, so the loops apply the events they
    locate; tried on copies (a reset writes the held modes)."""
    try:
        for k in range(len(ev.directions)):
            ev.jit.reset_event(k, 0.0, x0.copy(), ev.p, ev.d.copy())
    except Exception as exc:  # noqa: BLE001 - numba typing errors have no common public base
        reraise_interrupt(exc)
        return False
    return True


class _Segments:
    """One compiled loop's working arrays and the solver memory kept between segments."""

    def __init__(self, run: RunContext, x: np.ndarray, controller, options, solver):
        self.run, self.controller, self.options, self.solver = run, controller, options, solver
        self.method = solver.name
        ev, model = run.ev, run.model
        jit = ev.jit
        n = x.shape[0]
        self.atol = np.broadcast_to(np.asarray(controller.atol, dtype=float), (n,)).copy()
        self.h_max = controller.h_max if math.isfinite(controller.h_max) else 1e300
        self.h = 0.0
        self.f0 = np.zeros(n)
        self.have_f0 = False
        self.stretch_steps = 0     # steps over consecutive slices, at most _MAX_STEPS
        self.err_prev = 1.0  # the PI memory starts neutral, as ControllerState's
        if self.method == "ros34pw2":
            self.ros = _rosenbrock_setup(model, self.atol, controller.typical_scale(n))
            self.J = np.zeros((n, n))
            self.ft = np.zeros(n)
            self.W = np.zeros((n, n))      # the LU factors of I/(h gamma) - J, and ...
            self.piv = np.zeros(n, dtype=np.int64)     # ... their row swaps
            # [err_prev, rejected, jac_fresh, refresh, jac_age, checks, have_J, w_key,
            #  f0_valid]
            self.cs = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, np.nan, 0.0])
        self._log_buffers(run, jit)
        self._rates(run, model, x)
        self.dirs = ev.directions.astype(np.int64)
        self.terms = ev.terminal.astype(np.bool_)
        self.sparsity = state_sparsity(model) if solver.implicit and ev.has_events else None
        # events located and applied inside the loop where the resets compile; else each
        # step in which one crossed is handed to the Python driver (the loop then gets the
        # stub reset, which it never calls)
        self.ev_inside = ev.has_events and _compiled_resets_ok(ev, x)
        from rastflow.codegen.aside import loop

        self.segment = loop(self.method)
        # the initial step's derivative in the form this loop calls, so a run compiles one
        # of rhs / rhs_into (JitModel.addresses gives the loop a stub for the other)
        self.start_rhs = _rhs_through_into(ev) if self.method == "dopri5" else ev.rhs
        # the model's functions the loop calls, stubs for what it must not call
        try:
            self.fa = jit.addresses(ev.has_events, self.ev_inside, self.hits_inside,
                                    self.method)
        except Exception as exc:
            reraise_interrupt(exc)
            from rastflow.codegen.jit import compile_failure

            why = compile_failure(exc)
            if why is not None:       # a block's kernel numba cannot type: say which, briefly
                raise SolverError(why, t=0.0, step=0) from None
            raise SolverError(f"the compiled {self.method} loop cannot call the model's "
                              f"functions ({type(exc).__name__}: {exc}); run with backend: "
                              f"python to see which block", t=0.0, step=0) from exc
        # room for every function firing at once, so a flushed buffer always takes a step
        self.ebuf_k = np.zeros(max(_EVENT_ROWS, len(ev.directions)) if self.ev_inside else 1,
                               dtype=np.int64)
        # a row: the time, then x and d before the reset and after it (the event's state
        # change, noted on /_log)
        n_d = 0 if ev.d is None else int(np.asarray(ev.d).shape[0])
        self.ebuf_t = np.zeros((self.ebuf_k.shape[0], 1 + 2 * (x.shape[0] + n_d)))
        self.evs = np.zeros(3, dtype=np.int64)   # [recorded, at one instant, chattering k]
        # the model's functions are compiled by now; a loop compiling in a second process
        # (rastflow.codegen.aside) is waited for, then loaded from numba's cache
        aside = run.state.pop("loops_aside", None)
        if aside is not None:
            from rastflow.codegen.jit import note_compiled_aside, notify_compiling

            if aside.running():                    # still compiling: this run waits
                notify_compiling("loops")
            note_compiled_aside(aside.wait())

    def _log_buffers(self, run: RunContext, jit) -> None:
        """Compiled logging: the logged slots as columns of the generated outputs' y."""
        cols = compiled_log_columns(run, jit.layout)
        self.inline_log = cols is not None
        self.cols = cols if cols is not None else np.array([], dtype=np.int64)
        self.y = np.empty(len(jit.layout.signal_slots))
        self.ybuf = np.empty((_LOG_ROWS, self.cols.shape[0]))
        self.tbuf = np.empty(_LOG_ROWS, dtype=np.int64)
        self.period = run.log_period_ns if self.inline_log else 0
        if self.period:
            # a step covers at most _LOG_ROWS_MAX ticks (only ever binding for steps of
            # thousands of log periods)
            self.h_max = min(self.h_max, _LOG_ROWS_MAX * self.period / 1e9)

    def _rates(self, run: RunContext, model: CompiledModel, x: np.ndarray) -> None:
        """Sample hits inside the compiled loops, where the discrete blocks compile."""
        n_blocks = len(model.blocks)
        self.hits_inside = bool(run.schedule) and _compiled_hits_ok(run.ev, x)
        self.n_rates = len(run.schedule) if self.hits_inside else 0
        self.rperiod = np.array([e[0] for e in run.schedule[:self.n_rates]], dtype=np.int64)
        self.rnext = np.zeros(self.n_rates, dtype=np.int64)
        self.rate_blocks = np.zeros((self.n_rates, n_blocks), dtype=np.bool_)
        for r in range(self.n_rates):
            self.rate_blocks[r, sorted(run.schedule[r][2])] = True
        self.mask = np.zeros(n_blocks, dtype=np.bool_)
        nz = run.ev.noise
        d_index = {slot: i for i, slot in enumerate(run.ev.jit.layout.d_slots)}
        didx = np.array([d_index[s] for s in nz.slots] or [0], dtype=np.int64)
        self.noise = (nz.first, nz.count, didx, nz.buf, nz.cursor, NOISE_AHEAD)

    def rhs_changed(self) -> None:
        """What held at (t, x) no longer does (a discrete update, a reset, a breakpoint)."""
        self.have_f0 = False
        if self.method == "ros34pw2":
            self.cs[2] = self.cs[8] = 0.0

    def step_until(self, x: np.ndarray, t: float, t_stop: float, stop: int, g: np.ndarray):
        """One call of the compiled loop from ``t`` towards ``t_stop``; the statistics,
        the sample schedule, the log and the run's time are brought up to date (a signal
        held during the call is raised only then, so the slice's work is kept). Returns
        ``(x, t, status, need, t_event)``."""
        with SHIELD:
            return self._step_until(x, t, t_stop, stop, g)

    def _step_until(self, x: np.ndarray, t: float, t_stop: float, stop: int, g: np.ndarray):
        run, ev, stats, opt = self.run, self.run.ev, self.run.stats, self.options
        try:
            for r in range(self.n_rates):
                self.rnext[r] = run.schedule[r][1]
            # floats, as every other call passes them: an int would compile the loop again
            common = (float(self.controller.h_min), float(self.h_max), ev.p, ev.d)
            budget = min(_SLICE_STEPS, _MAX_STEPS - self.stretch_steps)
            tail = (budget, run.next_log, self.period, stop, self.cols, self.y,
                    self.ybuf, self.tbuf, g, self.dirs, self.terms, self.rnext, self.rperiod,
                    self.rate_blocks, self.mask, self.ev_inside, self.ebuf_k, self.ebuf_t,
                    self.evs, MAX_EVENTS_AT_ONE_TIME, *self.noise)
            if self.method == "dopri5":
                (x, t, self.h, self.f0, self.err_prev, steps, rejected, nfev, status, n_log,
                 next_log, need, t_event) = self.segment(
                    self.fa, x, float(t), float(t_stop), float(self.h), float(opt.rtol),
                    self.atol, *common, self.f0, self.have_f0, self.err_prev, *tail)
                self.have_f0 = True
            else:
                (x, t, self.h, steps, rejected, nfev, njev, nlu, status, n_log, next_log,
                 need, t_event) = self.segment(
                    self.fa, x, float(t), float(t_stop), float(self.h), float(opt.rtol),
                    self.atol, *common, self.J, self.ft, self.W, self.piv, self.f0, self.cs,
                    *self.ros, *tail)
                stats.jac_evals += njev
                stats.lu_decomps += nlu
            if self.n_rates:
                for r in range(self.n_rates):
                    run.schedule[r][1] = int(self.rnext[r])
            if self.n_rates or self.evs[0]:
                ev.pull_held()
        except Exception as exc:
            reraise_interrupt(exc)
            from rastflow.codegen.jit import compile_failure

            why = compile_failure(exc)
            if why is not None:
                raise SolverError(why, t=t, step=stats.steps) from None
            raise SolverError(f"the compiled {self.method} loop failed between t = "
                              f"{t:.9g} s and {t_stop:.9g} s ({type(exc).__name__}: "
                              f"{exc}); run with backend: python to see which block",
                              t=t, step=stats.steps) from exc
        stats.steps += steps
        # steps without another reason to return than the slice: at most _MAX_STEPS
        self.stretch_steps = self.stretch_steps + steps if status == 3 else 0
        stats.rejected += rejected
        stats.rhs_evals += nfev
        if n_log:
            run.log.rows(self.tbuf[:n_log].copy(), self.ybuf[:n_log].copy())
        run.next_log = next_log
        run.state["t"] = t
        self._flush_events()
        return x, t, status, need, t_event

    def _flush_events(self) -> None:
        """The events the loop applied, counted and noted as the Python driver notes them."""
        count = int(self.evs[0])
        if not count:
            return
        run = self.run
        nd = 0 if run.ev.d is None else int(np.asarray(run.ev.d).shape[0])
        nx = (self.ebuf_t.shape[1] - 1) // 2 - nd
        for k, row in zip(self.ebuf_k[:count].tolist(), self.ebuf_t[:count], strict=True):
            xb, db = row[1:1 + nx], row[1 + nx:1 + nx + nd]
            xa, da = row[1 + nx + nd:1 + 2 * nx + nd], row[1 + 2 * nx + nd:]
            run.event_noted(k, float(row[0]), change=run.compiled_change(k, xb, db, xa, da))
        self.evs[0] = 0

    def chatter(self, t: float) -> SolverError:
        name = self.run.ev.event_name(int(self.evs[2]))
        return SolverError(f"event {name} fired more than {MAX_EVENTS_AT_ONE_TIME} times at "
                           f"t = {t:.9g} s (the model chatters)", t=t, step=self.run.stats.steps)

    def grow_log_buffer(self, need: int) -> None:
        if need > self.ybuf.shape[0]:
            self.ybuf = np.empty((need, self.cols.shape[0]))
            self.tbuf = np.empty(need, dtype=np.int64)

    def redo_in_python(self, x: np.ndarray, t: float, t_until: float, g_old,
                       events_here: int):
        """An event function crossed in the step ``t -> t_until``: the Python driver redoes
        that step, locates the event on dense output and applies it."""
        from rastflow.solvers import make_integrator

        run = self.run
        integ = make_integrator(self.solver, self.controller, run.ev.rhs, t, x,
                                stats=run.stats, sparsity=self.sparsity)
        integ.h = self.h
        g_old, events_here = python_stretch(run, integ, t_until, g_old, events_here)
        self.h = float(integ.h)
        self.have_f0 = False
        if self.method == "ros34pw2":
            # a reset changed the dynamics: a new Jacobian at the new point
            self.cs[3] = 1.0
            self.cs[2] = self.cs[8] = 0.0
        return np.array(integ.x, dtype=float), float(integ.t), g_old, events_here


def run_compiled_variable(run: RunContext, x: np.ndarray, controller, options,
                          solver) -> None:
    """Dormand-Prince or Rosenbrock-W in compiled segments between major times (see the
    module docstring)."""
    seg = _Segments(run, x, controller, options, solver)
    ev, state, model = run.ev, run.state, run.model
    breaks = sorted({round(b * 1e9) for b in model.breakpoints if 0 < b * 1e9 < run.t_end_ns})
    bi = 0
    t_ns = 0
    g_old = run.initial_side(ev.crossings(0.0, x)) if ev.has_events else np.zeros(0)
    events_here = 0
    while True:
        state["t"] = t_ns / 1e9
        changed = run.major(t_ns, x)
        at_break = bi < len(breaks) and breaks[bi] == t_ns
        if at_break:
            bi += 1
        if changed or at_break:
            seg.rhs_changed()
        if ev.has_events:
            x, g_old, jumped = run.jump_events(t_ns / 1e9, x, g_old)
            if jumped:
                seg.rhs_changed()
        if run.stopped is not None:
            run.finish_stopped(x)
            return
        if t_ns >= run.t_end_ns:
            break
        stop = min(run.t_end_ns if seg.hits_inside else run.next_hit_ns(), run.t_end_ns,
                   breaks[bi] if bi < len(breaks) else run.t_end_ns)
        if not seg.inline_log:
            stop = min(stop, run.next_log)
        t = t_ns / 1e9
        t_stop = stop / 1e9
        if seg.h == 0.0:
            seg.h = initial_step(seg.start_rhs, t, x, options.rtol, seg.atol, run.stats,
                                 5 if seg.method == "dopri5" else 3)
        seg.stretch_steps = 0
        while t < t_stop:
            g = np.array(g_old, dtype=float)
            x, t, status, need, t_event = seg.step_until(x, t, t_stop, stop, g)  # sets t
            g_old = g
            if status == 4:  # the next step covers more ticks than the buffer holds
                seg.grow_log_buffer(need)
            elif status == 6:
                # a sample hit inside the loop moved an event function across zero
                x, g_old, moved = run.jump_events(t, x, g)
                if moved:  # as after events at a major time run from Python
                    seg.rhs_changed()
            elif status == 5:
                seg.evs[1] = 0
                x, t, g_old, events_here = seg.redo_in_python(x, t, min(t_event, t_stop),
                                                              g_old, events_here)
            elif status == 7:
                raise seg.chatter(t_event)
            elif status == 8:
                pass    # the event buffer was full: flushed, the step taken again
            elif status == 9:
                ev.noise.refill_used()    # a noisy block's draws used up: the next ones
            elif status == 3 and seg.stretch_steps < _MAX_STEPS:
                pass    # a slice of the stretch done: Python runs, then the loop goes on
            elif status and status != 10:
                _fail(run, seg.method, status, x, t)
            if run.stopped is not None:   # a terminal event (status 10, or in Python)
                run.finish_stopped(x)
                return
            run.tick_progress(round(t * 1e9))
        t_ns = stop


def _fail(run: RunContext, method: str, status: int, x: np.ndarray, t: float) -> None:
    if status == 2:
        raise run.nonfinite(x * np.nan, t)
    why = "step size fell below the minimum" if status == 1 else "too many steps"
    raise SolverError(f"solver `{method}` stopped at t = {t:.9g} s: {why}",
                      t=t, step=run.stats.steps)


def _rosenbrock_setup(model: CompiledModel, atol: np.ndarray, x_typ: np.ndarray) -> tuple:
    """Column colouring of the wiring's sparsity and the ROS34PW2 tableau (with its
    continuous extension), as arrays."""
    from rastflow.solvers.implicit import Ros34PW2
    from rastflow.solvers.jacobian import color_columns

    pattern = state_sparsity(model)
    n = pattern.shape[0]
    color = np.zeros(n, dtype=np.int64)
    groups = color_columns(pattern)
    for c, members in enumerate(groups):
        color[members] = c
    method = Ros34PW2()
    return (color, len(groups), pattern, x_typ, np.ascontiguousarray(method._a),
            np.ascontiguousarray(method._c), np.ascontiguousarray(method._m),
            np.ascontiguousarray(method._e), np.ascontiguousarray(method._alpha_sum),
            np.ascontiguousarray(method._gamma_sum), float(method._gamma),
            np.ascontiguousarray(method._dense))



def initial_step(f, t, x, rtol, atol, stats, order: int = 5) -> float:
    """Hairer's initial step guess for a method of the given order.

    Raises :class:`SolverError` when the derivative at ``(t, x)`` is not finite or
    overflows the error scale: no step size follows from it (a NaN one made the compiled
    loops retry for ever)."""
    f0 = f(t, x)
    stats.rhs_evals += 2
    what = "x0) is not finite; check the initial state" if t == 0.0 else \
        "x) is not finite; check the state"
    if not np.all(np.isfinite(f0)):
        raise SolverError(f"f({t:.9g}, {what} and the parameters", t=t, step=stats.steps,
                          status=Status.NONFINITE)
    scale = atol + rtol * np.abs(x)
    d0 = float(np.sqrt(np.mean((x / scale) ** 2))) if x.size else 0.0
    d1 = float(np.sqrt(np.mean((f0 / scale) ** 2))) if x.size else 0.0
    if not math.isfinite(d0 + d1):
        raise SolverError(f"f({t:.9g}, x{'0' if t == 0.0 else ''}) overflows the error "
                          "scale (atol + rtol |x|); check the parameters and tolerances",
                          t=t, step=stats.steps,
                          status=Status.NONFINITE)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    f1 = f(t + h0, x + h0 * f0)
    d2 = float(np.sqrt(np.mean(((f1 - f0) / scale) ** 2))) / h0 if x.size else 0.0
    if not math.isfinite(max(d1, d2)):
        return h0 * 1e-3  # the probe overflowed: start small (as control.initial_step)
    h1 = max(1e-6, h0 * 1e-3) if max(d1, d2) <= 1e-15 else \
        (0.01 / max(d1, d2)) ** (1 / order)
    return min(100 * h0, h1)


def _rhs_through_into(ev):
    """``ev.rhs`` computed by the model's compiled ``rhs_into`` (the same values: both copy
    the generated ``rhs_s``), with the same fall-back to the interpreted model."""
    into, p, d, interpreted = ev.jit.rhs_into, ev.p, ev.d, ev._interpreted_rhs

    def rhs(t, x):
        out = np.empty(x.shape[0])
        try:
            into(t, x, p, d, out)
        except Exception as exc:
            reraise_interrupt(exc)
            return interpreted(t, x)
        return out
    return rhs
