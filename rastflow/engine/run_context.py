"""What both drivers share during a run: the sample schedule, logging, events and progress.

A :class:`RunContext` holds the integer-nanosecond schedule of sample hits and log ticks and
does the work of a *major time* (outputs, log, discrete updates), the event bookkeeping
(which functions fired, resets applied, jumps at major times) and progress reports.
:func:`python_stretch` is the variable-step inner loop over accepted steps with located
events; the compiled loops hand a stretch to it when an event function changes sign.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from rastflow.engine.evaluator import Evaluator, resolve_backend
from rastflow.errors import SolverError
from rastflow.model.compiled import CompiledModel
from rastflow.solvers import SolverStats, Status
from rastflow.solvers.settings import DEFAULT_LOG_PERIOD_NS

#: events at one instant beyond this many mean the model chatters (a Zeno behaviour).
MAX_EVENTS_AT_ONE_TIME = 100


class RunContext:
    """State shared by both drivers: schedule, logging, events, progress."""

    def __init__(self, model: CompiledModel, options, stats: SolverStats, log, state,
                 progress: Callable[[float], None] | None, note):
        self.model = model
        self.options = options
        self.stats = stats
        self.log = log
        self.state = state
        self.progress = progress
        self.note = note
        self.ev = Evaluator(model, options.seed, resolve_backend(model, options.backend))
        self.schedule = [[r.period_ns, r.offset_ns, frozenset(r.blocks)] for r in model.rates]
        self.t_end_ns = round(options.t_end * 1e9)
        self.next_log = 0
        self.log_period_ns = DEFAULT_LOG_PERIOD_NS
        self._progress_step = max(1, self.t_end_ns // 200)
        self._next_progress = self._progress_step
        #: (t, event name) once a ``terminal`` event has fired: the drivers stop there
        self.stopped: tuple[float, str] | None = None

    def hits_at(self, t_ns: int) -> frozenset[int]:
        hits: set[int] = set()
        for entry in self.schedule:
            if entry[1] == t_ns:
                hits |= entry[2]
                entry[1] += entry[0]
        return frozenset(hits)

    def next_hit_ns(self) -> int:
        return min((entry[1] for entry in self.schedule), default=self.t_end_ns)

    def major(self, t_ns: int, x: np.ndarray, env: list | None = None) -> bool:
        """Outputs, log and discrete updates at a major time; True if held values changed.

        ``env``: the continuous outputs at (t, x) if the caller has them already (used
        unless a discrete block has a hit here)."""
        hits = self.hits_at(t_ns) if self.schedule else frozenset()
        logging = t_ns == self.next_log
        if hits or logging:
            env = self.ev.major_outputs(t_ns / 1e9, x, hits) if hits or env is None else env
            if logging:
                self.log(t_ns, env)
                self.next_log += self.log_period_ns
            if hits:
                self.ev.update(env, hits)
        return bool(hits)

    def log_between(self, t0_ns: int, t1: float, interpolate) -> None:
        """Log ticks in (t0_ns, t1] (t1 in s, exclusive of later major times) from dense
        output."""
        empty: frozenset[int] = frozenset()
        while self.next_log >= t0_ns and self.next_log / 1e9 <= t1 and \
                self.next_log <= self.t_end_ns:
            tq = self.next_log / 1e9
            env = self.ev.major_outputs(tq, interpolate(tq), empty)
            self.log(self.next_log, env)
            self.next_log += self.log_period_ns

    def fired(self, g_old: np.ndarray, g_new: np.ndarray, located: bool) -> np.ndarray:
        """Event functions that may have crossed in the last step.

        With ``located`` (variable-step, the crossing is then searched on dense output) a
        function that starts the step at exactly 0, as one does right after its own event,
        and ends on the far side is a candidate too: it may have gone out and come back
        within the step (a ball bouncing in one long step). The search decides.
        """
        d = self.ev.directions
        if located:
            rising = (g_old <= 0.0) & (g_new >= 0.0) & ((g_old < 0.0) | (g_new > 0.0))
            falling = (g_old >= 0.0) & (g_new <= 0.0) & ((g_old > 0.0) | (g_new < 0.0))
        else:
            # the step's end is where the event is applied; one starting on the surface
            # (after its own event) and ending beyond it crossed back during the step
            rising = (g_old <= 0.0) & (g_new > 0.0)
            falling = (g_old >= 0.0) & (g_new < 0.0)
        return np.flatnonzero((rising & (d >= 0)) | (falling & (d <= 0)))

    def initial_side(self, g0: np.ndarray) -> np.ndarray:
        """The values event functions 'had' before t = 0: for those declared
        ``fire_at_start``, the side they cross *from*, so one whose condition already holds
        at the start fires there (a stuck body under a drive beyond breakaway); the others
        keep their value and fire only on a real crossing."""
        d = self.ev.directions
        pre = np.where(d > 0, -1.0, np.where(d < 0, 1.0, g0))
        return np.where(self.ev.fire_at_start, pre, g0)

    def jump_events(self, t: float, x: np.ndarray, g_before: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """Events fired by a jump at a major time (a discrete update, a source step): compare
        the functions just before and just after it; apply those that crossed."""
        g_after = self.ev.crossings(t, x)
        if np.array_equal(g_after, g_before):
            return x, g_after, False  # nothing moved (the usual sample hit)
        ks = self.fired(g_before, g_after, located=False)
        if not ks.size:
            return x, g_after, False
        x = self.apply_events(ks, t, x)
        return x, self.ev.crossings(t, x), True

    def apply_events(self, ks, t: float, x: np.ndarray) -> np.ndarray:
        for k in ks:
            before = (x, self._modes(int(k)))
            x = self.ev.apply_event(int(k), t, x)
            self.event_noted(int(k), t, change=self._change(int(k), before[0], before[1], x,
                                                             self._modes(int(k))))
        return x

    def _modes(self, k: int) -> list[np.ndarray]:
        """The event modes of event ``k``'s block, as held now (copies; a mode may be an
        array)."""
        bi, _j, _d = self.ev.event_index[k]
        return [np.array(self.ev.held[slot], dtype=float)
                for slot in self.model.blocks[bi].mode_slots]

    def _change(self, k: int, x0, m0, x1, m1) -> str:
        """``block.state a -> b`` for each state and mode of event ``k``'s block that the
        reset changed ("" when none did)."""
        bi, _j, _d = self.ev.event_index[k]
        blk = self.model.blocks[bi]
        lo, hi = blk.x_slice
        parts = []
        for info in self.model.states:
            n = int(np.prod(info.shape)) if info.shape else 1
            if lo <= info.start < hi:
                for i in range(n):
                    a, b = float(x0[info.start + i]), float(x1[info.start + i])
                    if a != b or (a != a) != (b != b):
                        label = info.name if n == 1 else f"{info.name}[{i}]"
                        parts.append(f"{label} {a:.9g} -> {b:.9g}")
        for mode, a, b in zip(blk.block.modes, m0, m1, strict=False):
            a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
            if not np.array_equal(a, b, equal_nan=True):
                parts.append(f"{blk.path}.{mode.name} {_value(a)} -> {_value(b)}")
        return "; ".join(parts)

    def compiled_change(self, k: int, xb, db, xa, da) -> str:
        """:meth:`_change` from a compiled loop's event row (x and the held vector d)."""
        bi, _j, _d = self.ev.event_index[k]
        slots = self.model.blocks[bi].mode_slots
        index = ({s: i for i, s in enumerate(self.ev.jit.layout.d_slots)}
                 if self.ev.jit is not None else {})
        m0 = [float(db[index[s]]) for s in slots if s in index]
        m1 = [float(da[index[s]]) for s in slots if s in index]
        return self._change(k, xb, m0, xa, m1)

    def event_noted(self, k: int, t: float, change: str = "") -> None:
        """Count and note an applied event (with the state change of its reset, if any); a
        ``terminal`` one stops the run there."""
        self.stats.events += 1
        name = self.ev.event_name(k)
        self.note(round(t * 1e9), f"event {name} at t = {t:.9g} s"
                                  + (f": {change}" if change else ""))
        if self.ev.terminal[k] and self.stopped is None:
            self.stopped = (t, name)
            self.note(round(t * 1e9), f"run stopped by the terminal event {name} at "
                                      f"t = {t:.9g} s")

    def finish_stopped(self, x: np.ndarray) -> None:
        """The run ends at a terminal event: log every signal there (after the reset) as
        the last row, unless a tick already fell on it."""
        t, _name = self.stopped
        t_ns = round(t * 1e9)
        self.state["t"] = t
        self.state["stopped"] = self.stopped
        last = self.next_log - self.log_period_ns
        if last == t_ns and self.next_log > 0:
            # a tick at the event itself was logged before the reset (at a major time, or
            # from the dense output up to the event): the row after the reset replaces it
            # while it is still buffered, so every driver ends on the same row
            drop = getattr(self.log, "drop_last", None)
            if drop is not None and drop(t_ns):
                self.log(t_ns, self.ev.major_outputs(t, x, frozenset()))
        elif last < t_ns or self.next_log == 0:
            self.log(t_ns, self.ev.major_outputs(t, x, frozenset()))

    def next_progress_ns(self) -> int:
        """The time at which :meth:`tick_progress` next reports (past ``t_end``: never)."""
        return self._next_progress if self.progress is not None else self.t_end_ns + 1

    def tick_progress(self, t_ns: int) -> None:
        if self.progress is not None and t_ns >= self._next_progress:
            self._next_progress = t_ns + self._progress_step
            self.progress(t_ns / max(self.t_end_ns, 1))

    def nonfinite(self, x: np.ndarray, t: float) -> SolverError:
        bad = [s.name for s in self.model.states if not np.all(np.isfinite(
            x[s.start:s.start + max(1, math.prod(s.shape))]))]
        names = ", ".join(f"`{b}`" for b in bad[:5]) or "the state"
        return SolverError(f"state {names} became non-finite at t = {t:.9g} s (step "
                           f"{self.stats.steps}); try a smaller step or a stiff solver",
                           t=t, step=self.stats.steps, status=Status.NONFINITE)


def compiled_log_columns(run: RunContext, layout) -> np.ndarray | None:
    """Where a compiled loop finds the run's logged signals: their columns in the generated
    ``outputs``' y (``layout``: the model's :class:`rastflow.codegen.generate.Layout`), in
    the log's order; None where one is not among them (the log is then Python's)."""
    slots = getattr(run.log, "slots", None)
    y_index = {slot: i for i, slot in enumerate(layout.signal_slots)}
    if slots is None or not all(s in y_index for s in slots):
        return None
    return np.array([y_index[s] for s in slots], dtype=np.int64)


def python_stretch(run: RunContext, integ, t_stop: float, g_old, events_here: int):
    """Accepted steps of ``integ`` up to ``t_stop`` with located events and dense-output
    logging (the variable-step driver's inner loop; also the compiled loops' fallback for a
    stretch in which an event function changed sign)."""
    from rastflow.solvers import find_event

    ev, stats, state = run.ev, run.stats, run.state
    while integ.t < t_stop:
        t_prev_ns = round(integ.t * 1e9)
        status = integ.step(t_stop)
        if status is not Status.SUCCESS:
            state["t"] = integ.t
            if status is Status.NONFINITE:
                raise run.nonfinite(np.asarray(integ.x) * np.nan, integ.t)
            raise integ.error(status)
        state["t"] = integ.t
        if g_old is not None:
            g_new = ev.crossings(integ.t, np.asarray(integ.x))
            ks = run.fired(g_old, g_new, located=True)
            if ks.size:
                first = None
                for k in ks:
                    hit = find_event(lambda t, x, k=k: ev.crossings(t, x)[k],
                                     integ.interpolate, integ.t_prev, integ.t,
                                     direction=int(ev.directions[k]))
                    if hit is not None and (first is None or hit.t < first[0].t):
                        first = (hit, [k])
                    elif hit is not None and hit.t == first[0].t:
                        first[1].append(k)
                if first is not None:
                    hit, which = first
                    events_here = events_here + 1 if hit.t == integ.t_prev else 1
                    if events_here > MAX_EVENTS_AT_ONE_TIME:
                        raise SolverError(
                            f"event {ev.event_name(which[0])} fired more than "
                            f"{MAX_EVENTS_AT_ONE_TIME} times at t = {hit.t:.9g} s "
                            f"(the model chatters)", t=hit.t, step=stats.steps)
                    run.log_between(t_prev_ns, hit.t, integ.interpolate)
                    x_new = run.apply_events(which, hit.t, np.asarray(hit.x))
                    integ.reset(hit.t, x_new, rhs_changed=True)
                    if run.stopped is not None:
                        return g_old, events_here
                    g_old = ev.crossings(hit.t, x_new)
                    continue
            g_old = g_new
        log_until = integ.t if integ.t < t_stop else np.nextafter(t_stop, -math.inf)
        run.log_between(t_prev_ns, log_until, integ.interpolate)
        run.tick_progress(round(integ.t * 1e9))
    return g_old, events_here


def _value(a: np.ndarray) -> str:
    """A state or mode value in an event's change: 9 significant digits, arrays as lists."""
    if a.ndim == 0:
        return f"{float(a):.9g}"
    return "[" + ", ".join(f"{v:.9g}" for v in a.reshape(-1)) + "]"
