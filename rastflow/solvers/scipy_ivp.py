"""scipy's ``solve_ivp`` methods as reference solvers behind the driver interface.

Names "lsoda", "bdf", "radau", "rk45" wrap :class:`scipy.integrate.LSODA`, ``BDF``,
``Radau`` and ``RK45`` (``OdeSolver.step`` and ``OdeSolver.dense_output``) in
:class:`ScipyIntegrator`, which has the methods and attributes of
:class:`~rastflow.solvers.integrator.AdaptiveIntegrator` (``step``, ``advance``,
``interpolate``, ``reset``, ``t``, ``t_prev``, ``x``, ``x_prev``, ``h``, ``status``,
``stats``). Build it through :func:`rastflow.solvers.integrator.make_integrator`.

They are references, not production drivers:

* **A reset restarts them from scratch** (new ``OdeSolver``, new initial step, new Jacobian
  and, for the multistep methods, order 1): scipy's solvers cannot continue across a changed
  held input, so a 2 kHz controller makes them restart 2000 times per second.
* They need a :class:`PIController` (``rtol``, ``atol``, ``h_max`` -> ``max_step``, ``h0``
  -> ``first_step``, ``h_min`` -> LSODA's ``min_step``); the PI exponents, safety and hold
  band are not used (scipy has its own step control).
* A new ``t_stop`` moves ``OdeSolver.t_bound`` for RK45/BDF/Radau; LSODA keeps its stop
  time inside ODEPACK's work array, so it restarts at every new ``t_stop`` as well.
* ``sparsity`` goes to BDF/Radau as ``jac_sparsity``; ``jac`` to BDF, Radau and LSODA.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from scipy import integrate

from rastflow.errors import RastflowError, SolverError
from rastflow.solvers.base import Solver, SolverStats, Status
from rastflow.solvers.control import PIController


class ScipySolver(Solver):
    """A scipy ``OdeSolver`` class by name; usable only through :class:`ScipyIntegrator`.

    ``order``/``error_order`` are nominal (scipy's methods vary their order).
    """

    method: ClassVar[str] = ""
    uses_jacobian: ClassVar[bool] = False
    takes_sparsity: ClassVar[bool] = False
    retargetable: ClassVar[bool] = True

    def step(self, f, t, x, h, cache, stats):
        raise RastflowError(f"solver `{self.name}` wraps scipy and runs only through "
                            "make_integrator(...) / ScipyIntegrator, not step by step")


class ScipyRK45(ScipySolver):
    """scipy ``RK45`` (Dormand-Prince 5(4), Shampine's dense output)."""

    name = "rk45"
    method = "RK45"
    order = 5
    error_order = 4


class ScipyBDF(ScipySolver):
    """scipy ``BDF`` (variable order 1-5, NDF formulas)."""

    name = "bdf"
    method = "BDF"
    order = 5
    error_order = 5
    implicit = True
    uses_jacobian = True
    takes_sparsity = True


class ScipyRadau(ScipySolver):
    """scipy ``Radau`` (Radau IIA, order 5)."""

    name = "radau"
    method = "Radau"
    order = 5
    error_order = 3
    implicit = True
    uses_jacobian = True
    takes_sparsity = True


class ScipyLSODA(ScipySolver):
    """scipy ``LSODA`` (ODEPACK, Adams/BDF switching)."""

    name = "lsoda"
    method = "LSODA"
    order = 12
    error_order = 12
    implicit = True
    uses_jacobian = True
    retargetable = False


class ScipyIntegrator:
    """Reference driver with the interface of ``AdaptiveIntegrator`` (see module notes)."""

    def __init__(self, solver: ScipySolver, controller: PIController, f, t0: float, x0, *,
                 stats: SolverStats | None = None, sparsity=None, jac=None,
                 max_steps: int | None = None):
        if not isinstance(controller, PIController):
            raise RastflowError(f"solver `{solver.name}` (scipy) needs a PIController "
                                "(rtol, atol); it has no fixed-step mode")
        self.solver = solver
        self.controller = controller
        self.f = f
        self.stats = stats if stats is not None else SolverStats()
        self.max_steps = max_steps
        self.t = self.t_prev = float(t0)
        self.x = self.x_prev = self._frozen(x0)
        self.n = self.x.shape[0]
        self.status = Status.SUCCESS
        self.restarts = 0
        opts: dict = {"rtol": controller.rtol, "atol": controller.atol,
                      "max_step": controller.h_max}
        if controller.h0 is not None:
            opts["first_step"] = controller.h0
        if solver.uses_jacobian and jac is not None:
            opts["jac"] = jac
        if solver.takes_sparsity and sparsity is not None:
            opts["jac_sparsity"] = np.asarray(sparsity, dtype=bool)
        if solver.method == "LSODA" and controller.h_min > 0.0:
            opts["min_step"] = controller.h_min
        self._opts = opts
        self._ode = None
        self._seen = (0, 0, 0)
        self._dense = None
        self._has_step = False
        self._accepted = 0

    @staticmethod
    def _frozen(x) -> np.ndarray:
        arr = np.array(x, dtype=float)
        if arr.ndim != 1:
            raise RastflowError(f"the state vector must be 1-D, got shape {arr.shape}")
        arr.setflags(write=False)
        return arr

    @property
    def h(self) -> float:
        """Last step size scipy used (nan before the first step)."""
        if self._ode is None or self._ode.step_size is None:
            return float("nan")
        return float(self._ode.step_size)

    def _fun(self, t, y):
        # scipy keeps the arrays fun returns; the engine may reuse its buffers: copy.
        return np.array(self.f(t, y), dtype=float)

    def _start(self, t_stop: float) -> None:
        cls = getattr(integrate, self.solver.method)
        self._sync_stats()
        self._ode = cls(self._fun, self.t, np.array(self.x), t_stop, **self._opts)
        self._seen = (0, 0, 0)
        self.restarts += 1

    def _sync_stats(self) -> None:
        if self._ode is None:
            return
        # int(): LSODA reports numpy integers; the stats go to JSON logs.
        now = (int(self._ode.nfev), int(self._ode.njev), int(self._ode.nlu))
        self.stats.rhs_evals += now[0] - self._seen[0]
        self.stats.jac_evals += now[1] - self._seen[1]
        self.stats.lu_decomps += now[2] - self._seen[2]
        self._seen = now

    def step(self, t_stop: float) -> Status:
        """One scipy step towards ``t_stop``, landing on it exactly; returns a Status."""
        t_stop = float(t_stop)
        if self.t >= t_stop:
            self.status = Status.SUCCESS
            return self.status
        if self.max_steps is not None and self._accepted >= self.max_steps:
            self.status = Status.MAX_STEPS
            return self.status
        ode = self._ode
        if ode is None:
            self._start(t_stop)
        elif ode.t_bound != t_stop:
            if self.solver.retargetable:
                ode.t_bound = t_stop
                ode.status = "running"
            else:
                self._start(t_stop)
        ode = self._ode
        message = ode.step()
        self._sync_stats()
        if ode.status == "failed":
            text = (message or "").lower()
            self.status = (Status.STEP_TOO_SMALL if "step size" in text
                           else Status.NEWTON_FAILED if self.solver.implicit
                           else Status.NONFINITE)
            return self.status
        y = np.array(ode.y, dtype=float)
        if not np.all(np.isfinite(y)):
            self.status = Status.NONFINITE
            return self.status
        self.t_prev, self.x_prev = self.t, self.x
        self.t = t_stop if (ode.status == "finished" or ode.t >= t_stop) else float(ode.t)
        self.x = self._frozen(y)
        self._dense = None
        self._has_step = True
        self.stats.steps += 1
        self._accepted += 1
        self.status = Status.SUCCESS
        return self.status

    def advance(self, t_stop: float) -> int:
        """Step until ``t == t_stop``; raises :class:`SolverError` on failure."""
        count = 0
        while self.t < t_stop:
            if self.step(t_stop) is not Status.SUCCESS:
                raise self.error()
            count += 1
        return count

    def error(self, status: Status | None = None) -> SolverError:
        status = status or self.status
        return SolverError(f"solver `{self.solver.name}` stopped at t = {self.t:.9g} s: "
                           f"{status.message}", t=self.t, step=self.stats.steps, status=status)

    def interpolate(self, tq):
        """scipy's dense output of the last step; ends return ``x_prev``/``x`` exactly."""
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
        if not self._has_step or not (self.t_prev - slack <= tq <= self.t + slack):
            raise RastflowError(
                f"interpolate({tq!r}) is outside the last step [{self.t_prev!r}, {self.t!r}]")
        if self._dense is None:
            self._dense = self._ode.dense_output()
        return np.asarray(self._dense(tq), dtype=float)

    def reset(self, t: float, x=None, *, rhs_changed: bool = True) -> None:
        """Continue from ``(t, x)``; any change restarts scipy's solver from scratch."""
        t = float(t)
        x_new = self.x if x is None else self._frozen(x)
        moved = t != self.t or not np.array_equal(x_new, self.x)
        if rhs_changed or moved:
            self._sync_stats()
            self._ode = None
        self.t = self.t_prev = t
        self.x = self.x_prev = x_new
        self._dense = None
        self._has_step = False
        self.status = Status.SUCCESS
