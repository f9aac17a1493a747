"""The driver the engine uses: accepted steps up to a stop time, dense output, resets.

:class:`AdaptiveIntegrator` owns the current ``(t, x)``, the solver cache, the step size
and the controller memory. The engine calls :meth:`~AdaptiveIntegrator.step` (or
:meth:`~AdaptiveIntegrator.advance`) with the next sample hit as ``t_stop``; the driver
never steps beyond it and lands on it exactly (``integ.t == t_stop`` bit for bit). After
each accepted step ``t_prev``, ``t``, ``x`` and :meth:`~AdaptiveIntegrator.interpolate`
describe it (log ticks, event location). After a discrete update or an event the engine
calls :meth:`~AdaptiveIntegrator.reset`, which keeps the step size and the Jacobian/LU of
implicit methods: no cold restart at every hit.

With :class:`ConstantStep` the step times are ``t_anchor + k*dt`` (``t_anchor`` the last
reset or the start), never accumulated; a step that would pass ``t_stop`` is shortened to
land on it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from rastflow.errors import RastflowError, SolverError
from rastflow.solvers.base import RHS, Solver, SolverStats, Status
from rastflow.solvers.control import ConstantStep, PIController

_EPS = float(np.finfo(float).eps)
#: An adaptive step that would end within 1% of ``t_stop`` is stretched to land on it, so no
#: sliver step follows (Hairer's codes do the same).
_STRETCH = 0.01
#: Fixed-step: a tick within this fraction of ``dt`` of ``t_stop`` is taken as ``t_stop``.
_TICK_SNAP = 1e-9


def _frozen(x) -> np.ndarray:
    arr = np.array(x, dtype=float)
    if arr.ndim != 1:
        raise RastflowError(f"the state vector must be 1-D, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


class AdaptiveIntegrator:
    """Advance ``x' = f(t, x)`` with one solver and one step-size controller.

    Parameters
    ----------
    solver : Solver
        Any rastflow solver. An adaptive controller needs ``solver.adaptive``.
    controller : ConstantStep or PIController
    f : callable ``f(t, x) -> dx/dt``
        Called with read-only or fresh arrays; its result is copied where kept.
    t0 : float
    x0 : array (n,)
    stats : SolverStats, optional
        Counters to add to (a new one if omitted); also ``integ.stats``.
    sparsity : bool array (n, n), optional
        Jacobian pattern for implicit methods (column-grouped finite differences).
    jac : callable ``jac(t, x) -> (n, n)``, optional
        Analytic Jacobian for implicit methods.
    max_steps : int, optional
        Accepted steps after which :meth:`step` returns ``Status.MAX_STEPS``.

    Attributes
    ----------
    t, x : the current time and state (``x`` read-only).
    t_prev, x_prev : start of the last accepted step (equal to ``t``, ``x`` after a reset).
    h : the step size the next step will try (kept across resets; may be set).
    status : Status of the last call.
    """

    def __init__(self, solver: Solver, controller: ConstantStep | PIController, f: RHS,
                 t0: float, x0, *, stats: SolverStats | None = None, sparsity=None, jac=None,
                 max_steps: int | None = None):
        if controller.adaptive and not solver.adaptive:
            raise RastflowError(
                f"solver `{solver.name}` has no error estimate; use ConstantStep(dt) with it "
                "or pick an adaptive solver (dopri5, heun, rosenbrock)")
        self.solver = solver
        self.controller = controller
        self.f = f
        self.stats = stats if stats is not None else SolverStats()
        self.max_steps = max_steps
        self.t = self.t_prev = float(t0)
        self.x = self.x_prev = _frozen(x0)
        self.n = self.x.shape[0]
        self.status = Status.SUCCESS
        self._error_order = solver.error_order if solver.error_order is not None else solver.order
        self._cstate = controller.init_state()
        self._anchor_t, self._anchor_k = self.t, 0
        self._last = None
        self._dense = None
        self._accepted = 0
        f0 = None
        if controller.adaptive and self.n > 0:
            f0 = np.array(f(self.t, self.x), dtype=float)
            self.stats.rhs_evals += 1
            if not np.all(np.isfinite(f0)):
                raise SolverError(f"f({self.t:.9g}, x0) is not finite; check the initial "
                                  "state and the parameters", t=self.t, step=0,
                                  status=Status.NONFINITE)
            self.h = controller.initial_step(f, self.t, self.x, f0, self._error_order,
                                             self.stats)
        else:
            self.h = controller.dt if not controller.adaptive else math.inf
        self._cache = solver.init(f, self.t, self.x, self.stats, f0=f0, jac=jac,
                                  sparsity=sparsity, x_typ=controller.typical_scale(self.n),
                                  adaptive=controller.adaptive)

    def __repr__(self):
        return (f"AdaptiveIntegrator({self.solver!r}, {self.controller!r}, t={self.t}, "
                f"h={self.h})")

    # -- stepping ---------------------------------------------------------------------------
    def step(self, t_stop: float) -> Status:
        """Take one accepted step towards ``t_stop``, never beyond it.

        Rejected attempts are retried internally with a smaller step. Returns
        ``Status.SUCCESS`` (``t_prev``, ``t``, ``x`` now describe the step; ``t == t_stop``
        exactly if it landed) or the failure (``STEP_TOO_SMALL``, ``NONFINITE``,
        ``NEWTON_FAILED``, ``MAX_STEPS``), leaving ``t`` and ``x`` at the last good point.
        Does nothing if ``t >= t_stop``.
        """
        t_stop = float(t_stop)
        t = self.t
        if t >= t_stop:
            self.status = Status.SUCCESS
            return self.status
        if self.max_steps is not None and self._accepted >= self.max_steps:
            return self._fail(Status.MAX_STEPS)
        if self.n == 0 or t_stop - t <= 4.0 * _EPS * max(abs(t), abs(t_stop)):
            # Nothing to integrate, or a rounding-sized remainder: move the clock only.
            self._accept(t_stop, t_stop - t, self.x, None, self._cache)
            return self.status
        if self.controller.adaptive:
            return self._step_adaptive(t_stop)
        return self._step_fixed(t_stop)

    def _step_fixed(self, t_stop: float) -> Status:
        dt = self.controller.dt
        t_tick = self._anchor_t + (self._anchor_k + 1) * dt
        landing = t_tick >= t_stop - _TICK_SNAP * dt
        t_new = t_stop if landing else t_tick
        # A full tick passes dt itself, not a difference of rounded times.
        h = t_stop - self.t if landing else dt
        res = self.solver.step(self.f, self.t, self.x, h, self._cache, self.stats)
        status = self._check(res)
        if status is not Status.SUCCESS:
            return self._fail(status)
        if landing:
            self._anchor_t, self._anchor_k = t_stop, 0
        else:
            self._anchor_k += 1
        cache = self.solver.accepted(self.f, self.t, self.x, h, res, None, self.stats)
        self._accept(t_new, h, res.x, res, cache)
        return self.status

    def _step_adaptive(self, t_stop: float) -> Status:
        ctrl, solver = self.controller, self.solver
        t, x = self.t, self.x
        cache = self._cache
        h_floor = max(ctrl.h_min, 16.0 * _EPS * max(abs(t), abs(t_stop)))
        while True:
            h_plan = min(self.h, ctrl.h_max)
            landing = t + h_plan * (1.0 + _STRETCH) >= t_stop
            if not landing and not ctrl.h_max >= h_floor:
                # a max_step under the floor: steps that t + h cannot resolve (past the
                # spacing of floats at t they do not move t at all) would be accepted for ever
                self.h = h_plan
                return self._fail(Status.STEP_TOO_SMALL)
            h = t_stop - t if landing else h_plan
            res = solver.step(self.f, t, x, h, cache, self.stats)
            status = self._check(res)
            if status is Status.SUCCESS:
                err = ctrl.error_norm(res.error, x, res.x)
                if not math.isfinite(err):
                    status = Status.NONFINITE
            if status is not Status.SUCCESS:
                # Non-finite values or a failed Newton solve: retry from the same point
                # with a quarter of the step, as after a rejection.
                accepted, h_next = False, h * 0.25
            else:
                accepted, h_next, cstate = ctrl.adapt(h, err, self._cstate, self._error_order)
            if accepted:
                if landing and h < 0.5 * h_plan:
                    # A step shortened to land on t_stop says nothing against the planned
                    # size, and its small error must not enter the PI memory (it would
                    # halve the next step after every sample hit).
                    self.h = max(h_next, h_plan)
                    self._cstate = replace(cstate, err_prev=self._cstate.err_prev)
                else:
                    self.h = max(h_next, h_plan) if landing else h_next
                    self._cstate = cstate
                cache = solver.accepted(self.f, t, x, h, res, err, self.stats)
                self._accept(t_stop if landing else t + h, h, res.x, res, cache)
                return self.status
            self.stats.rejected += 1
            if status is Status.SUCCESS:
                self._cstate = cstate
            cache = solver.rejected(cache, res)
            self._cache = cache
            self.h = h_next
            if not h_next >= h_floor:   # NaN included
                return self._fail(status if status is not Status.SUCCESS
                                  else Status.STEP_TOO_SMALL)

    def _check(self, res) -> Status:
        if res.status is not Status.SUCCESS:
            return res.status
        if not np.all(np.isfinite(res.x)):
            return Status.NONFINITE
        return Status.SUCCESS

    def _accept(self, t_new, h, x_new, res, cache) -> None:
        self.t_prev, self.x_prev = self.t, self.x
        self.t = t_new
        if x_new is not self.x:
            x_new = _frozen(x_new)
        self.x = x_new
        self._cache = cache
        self._last = None if res is None else (h, res)
        self._dense = None
        if res is not None:
            self.stats.steps += 1
            self._accepted += 1
        self.status = Status.SUCCESS

    def _fail(self, status: Status) -> Status:
        self.status = status
        return status

    def error(self, status: Status | None = None) -> SolverError:
        """A :class:`SolverError` describing ``status`` (default: the last one) at ``t``."""
        status = status or self.status
        return SolverError(
            f"solver `{self.solver.name}` stopped at t = {self.t:.9g} s: {status.message} "
            f"(next step {self.h:.3g} s)", t=self.t, step=self.stats.steps, status=status)

    def advance(self, t_stop: float) -> int:
        """Step until ``t == t_stop``; returns the number of accepted steps taken.

        Raises :class:`SolverError` on failure (``t``, ``x`` stay at the last good point).
        """
        count = 0
        while self.t < t_stop:
            if self.step(t_stop) is not Status.SUCCESS:
                raise self.error()
            count += 1
        return count

    # -- dense output -----------------------------------------------------------------------
    def interpolate(self, tq):
        """State at ``tq`` inside the last accepted step ``[t_prev, t]``.

        Scalar ``tq`` gives (n,), a 1-D array (m, n). The ends return ``x_prev`` and ``x``
        exactly. Use it before the engine changes held inputs: solvers without their own
        continuous extension evaluate ``f`` once on first use.
        """
        tq_arr = np.asarray(tq, dtype=float)
        if tq_arr.ndim == 0:
            return self._interp_scalar(float(tq_arr))
        return np.array([self._interp_scalar(float(v)) for v in tq_arr]).reshape(
            tq_arr.shape[0], self.n)

    def _interp_scalar(self, tq: float) -> np.ndarray:
        if tq == self.t:
            return self.x
        if tq == self.t_prev:
            return self.x_prev
        slack = 1e-12 * max(abs(self.t), abs(self.t - self.t_prev))
        if self._last is None or not (self.t_prev - slack <= tq <= self.t + slack):
            raise RastflowError(
                f"interpolate({tq!r}) is outside the last step [{self.t_prev!r}, {self.t!r}]")
        if self._dense is None:
            h, res = self._last
            self._dense = self.solver.dense_output(self.f, self.t_prev, self.x_prev, h, res,
                                                   self.stats)
        return self._dense(tq)

    # -- resets -----------------------------------------------------------------------------
    def reset(self, t: float, x=None, *, rhs_changed: bool = True) -> None:
        """Continue from ``(t, x)`` after a discrete update or an event.

        ``x`` None keeps the current state. ``rhs_changed``: ``f`` changed at ``t`` (held
        inputs), so derivatives cached there (FSAL) are recomputed. The step size, the
        controller memory and an implicit method's Jacobian and LU are kept. ``t`` may lie
        before the current time (roll back to a located event).
        """
        t = float(t)
        x_new = self.x if x is None else _frozen(x)
        if x_new.shape != (self.n,):
            raise RastflowError(
                f"reset state has shape {x_new.shape}; the system has {self.n} states")
        moved = t != self.t or (x is not None and not np.array_equal(x_new, self.x))
        self._cache = self.solver.invalidate(self._cache, rhs_changed=rhs_changed or moved)
        self.t = self.t_prev = t
        self.x = self.x_prev = x_new
        self._anchor_t, self._anchor_k = t, 0
        self._last = None
        self._dense = None
        self.status = Status.SUCCESS


def make_integrator(solver: Solver, controller, f: RHS, t0: float, x0, *,
                    stats: SolverStats | None = None, sparsity=None, jac=None,
                    max_steps: int | None = None):
    """The driver for ``solver``: :class:`AdaptiveIntegrator`, or the scipy reference driver
    (:class:`~rastflow.solvers.scipy_ivp.ScipyIntegrator`) for the scipy solvers."""
    from rastflow.solvers.scipy_ivp import ScipyIntegrator, ScipySolver

    if isinstance(solver, ScipySolver):
        return ScipyIntegrator(solver, controller, f, t0, x0, stats=stats, sparsity=sparsity,
                               jac=jac, max_steps=max_steps)
    return AdaptiveIntegrator(solver, controller, f, t0, x0, stats=stats, sparsity=sparsity,
                              jac=jac, max_steps=max_steps)
