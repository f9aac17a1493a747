"""Implicit methods for stiff plants.

* :class:`BackwardEuler` ("backward_euler", order 1) and :class:`TRBDF2` ("trbdf2",
  order 2): fixed-step singly diagonally implicit Runge-Kutta methods, one simplified-Newton
  iteration per implicit stage on one LU of ``I - h*gamma*J``.
* :class:`Ros34PW2` ("ros34pw2", aliases "rosenbrock" and "stiff"): the native
  variable-step stiff method, a Rosenbrock-W method of order 3(2) with dense output.

Jacobians come from a supplied ``jac(t, x)`` or from finite differences grouped by a
sparsity pattern (:mod:`rastflow.solvers.jacobian`); they are reused while they work and
counted in ``SolverStats.jac_evals``, LU factorisations in ``SolverStats.lu_decomps``.

Caches are immutable :class:`ImplicitCache` objects: a step returns a new one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rastflow.solvers.base import Solver, SolverStats, Status, StepResult
from rastflow.solvers.control import rms_norm
from rastflow.solvers.dense import DenseOutput, hermite_dense, polynomial_dense
from rastflow.solvers.jacobian import JacobianSetup, evaluate_jacobian, fd_time_derivative

_EPS = float(np.finfo(float).eps)


def lu_factor(a, check_finite=False):
    """scipy.linalg's LU factorization, imported on first use: a model that never steps an
    implicit method (the compiled Rosenbrock loop only borrows the tableau) needs no
    scipy.linalg (0.2-0.5 s of imports)."""
    from scipy.linalg import lu_factor as factor

    return factor(a, check_finite=check_finite)


def lu_solve(lu, b, check_finite=False):
    """scipy.linalg's LU solve, imported on first use (see :func:`lu_factor`)."""
    from scipy.linalg import lu_solve as solve

    return solve(lu, b, check_finite=check_finite)


@dataclass(frozen=True)
class ImplicitCache:
    """What an implicit method carries from step to step.

    ``f0`` is the exact ``f(t, x)`` at the current point if known; ``f_start`` the stage
    derivative a stiffly accurate DIRK leaves at its end (its FSAL value); ``jac`` the
    Jacobian in use, ``jac_fresh`` whether it was computed at the current point, ``refresh``
    a request to recompute it before the next step, ``jac_age`` accepted steps since it was
    computed; ``lu`` the factors of the iteration matrix and ``lu_key`` the ``h * gamma``
    they belong to; ``faccon`` the Newton contraction estimate ``rate / (1 - rate)``;
    ``rate`` the Rosenbrock Jacobian-quality measure of the last step, ``checks`` a counter
    of its probes; ``retry`` the cache to retry the same step from after a rejection.
    """

    setup: JacobianSetup
    adaptive: bool = False
    f0: np.ndarray | None = None
    f_start: np.ndarray | None = None
    jac: np.ndarray | None = None
    ft: np.ndarray | None = None
    jac_fresh: bool = False
    refresh: bool = False
    jac_age: int = 0
    lu: Any = None
    lu_key: float = math.nan
    faccon: float = 1.0
    rate: float = 0.0
    checks: int = 0
    retry: ImplicitCache | None = None


class _ImplicitBase(Solver):
    """Shared Jacobian/LU bookkeeping."""

    implicit = True

    def init(self, f, t, x, stats, *, f0=None, jac=None, sparsity=None, x_typ=None,
             adaptive=False):
        setup = JacobianSetup.build(x.shape[0], sparsity=sparsity, jac=jac, x_typ=x_typ)
        return ImplicitCache(setup=setup, adaptive=adaptive,
                             f0=None if f0 is None else np.array(f0, dtype=float))

    def invalidate(self, cache, *, rhs_changed):
        """Keep Jacobian, LU and step size; drop derivatives at the current point."""
        if cache is None or not rhs_changed:
            return cache
        return replace(cache, f0=None, f_start=None, jac_fresh=False, retry=None)

    def rejected(self, cache, result):
        """Retry with the Jacobian and LU of the attempt; refresh a Jacobian that was stale."""
        retry = result.cache.retry if result.cache is not None else None
        if retry is None:
            return cache
        return replace(retry, refresh=not retry.jac_fresh)

    @staticmethod
    def _current_f0(f, t, x, cache, stats) -> np.ndarray:
        if cache.f0 is not None:
            return cache.f0
        stats.rhs_evals += 1
        return np.array(f(t, x), dtype=float)

    def _jacobian(self, f, t, x, f0, h, cache, stats, max_age) -> ImplicitCache:
        """Return ``cache`` with a Jacobian valid for this step (recomputed if needed)."""
        stale = cache.jac is None or cache.refresh or cache.jac_age >= max_age
        if stale and not cache.jac_fresh or cache.jac is None:
            jac = evaluate_jacobian(f, t, x, f0, cache.setup, stats)
            ft = (fd_time_derivative(f, t, x, f0, h, stats) if self._wants_ft()
                  else np.zeros(x.shape[0]))
            return replace(cache, jac=jac, ft=ft, jac_fresh=True, refresh=False, jac_age=0,
                           lu=None, lu_key=math.nan)
        return replace(cache, refresh=False)

    def _wants_ft(self) -> bool:
        return False

    @staticmethod
    def _factor(cache: ImplicitCache, key: float, scaled: bool, stats) -> ImplicitCache:
        """LU of ``I - key*J`` (``scaled`` False) or ``I/key - J`` (True), reused if same key."""
        # Keys that differ by rounding only (step sizes computed from integer ticks) share
        # one factorisation: a W-method is exact for any W, Newton only converges slower.
        if cache.lu is not None and abs(cache.lu_key - key) <= 1e-10 * abs(key):
            return cache
        n = cache.jac.shape[0]
        mat = (np.eye(n) / key - cache.jac) if scaled else (np.eye(n) - key * cache.jac)
        stats.lu_decomps += 1
        return replace(cache, lu=lu_factor(mat, check_finite=False), lu_key=key)


class SingleDiagonallyImplicitRK(_ImplicitBase):
    """Fixed-step SDIRK/ESDIRK methods given by a tableau ``a`` (lower), ``b``, ``c``.

    All nonzero diagonal entries equal ``gamma``: every implicit stage solves
    ``X = base + h*gamma*f(t + c_i h, X)`` by simplified Newton on one LU of
    ``I - h*gamma*J``. An explicit first stage (``a[0, 0] == 0``) uses ``f(t, x)``. A stiffly
    accurate method (``b == a[-1]``) takes ``x_new = X_s``.

    Newton stops when ``faccon * ||dX|| <= 1`` in the norm scaled by
    ``newton_tol * max(|x|, x_typ)`` (Hairer & Wanner II, Sec. IV.8, with ``faccon`` carried
    over between stages and steps). A divergent or too slow iteration with a Jacobian from
    an earlier point recomputes the Jacobian and retries once. If that fails too, the step
    is taken as 2, 4, ... up to ``2**max_halvings`` equal sub-steps, each from a fresh
    Jacobian at its start (counted in ``SolverStats.newton_substeps``): the step still ends
    on the fixed grid, the method's order holds, and only where the whole step's Newton
    iteration cannot converge (a fast transient, a start far from rest) is it paid; then
    ``NEWTON_FAILED``. A contraction rate above ``jac_rate_limit`` refreshes the Jacobian
    for the next step.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    gamma: float

    def __init__(self, *, newton_tol: float = 1e-8, max_newton_iter: int = 10,
                 jac_rate_limit: float = 0.3, max_halvings: int = 10):
        self.newton_tol = float(newton_tol)
        self.max_newton_iter = int(max_newton_iter)
        self.jac_rate_limit = float(jac_rate_limit)
        self.max_halvings = int(max_halvings)

    def __repr__(self):
        return (f"{type(self).__name__}(newton_tol={self.newton_tol}, "
                f"max_newton_iter={self.max_newton_iter})")

    @property
    def stiffly_accurate(self) -> bool:
        return bool(np.array_equal(self.a[-1], self.b))

    def step(self, f, t, x, h, cache, stats: SolverStats) -> StepResult:
        """One step; shapes ``x`` (n,), stage derivatives ``F`` (s, n)."""
        if cache is None:
            cache = self.init(f, t, x, stats)
        res = self._attempt(f, t, x, h, cache, stats)
        if res.status is Status.NEWTON_FAILED and not res.cache.retry.jac_fresh:
            res = self._attempt(f, t, x, h, replace(res.cache.retry, refresh=True), stats)
        if res.status is Status.NEWTON_FAILED:
            # full Newton (a Jacobian at every iterate), then sub-steps of it
            res = self._attempt(f, t, x, h, replace(res.cache.retry, refresh=True), stats,
                                full=True)
            if res.status is Status.NEWTON_FAILED:
                res = self._substeps(f, t, x, h, res.cache.retry, stats)
        return res

    def _substeps(self, f, t, x, h, cache, stats) -> StepResult:
        """The step as 2**k equal sub-steps, k = 1 .. max_halvings, each with a fresh
        Jacobian; the first k whose sub-steps all converge gives the result (its stages those
        of the last sub-step, for the dense output over it)."""
        failed = None
        for k in range(1, self.max_halvings + 1):
            n = 2 ** k
            sub_h = h / n
            xs, sub, done = x, replace(cache, refresh=True, f0=None, f_start=None), 0
            res = None
            for j in range(n):
                res = self._attempt(f, t + j * sub_h, xs, sub_h,
                                    replace(sub, refresh=True), stats, full=True)
                if res.status is not Status.SUCCESS:
                    break
                done += 1
                xs, sub = res.x, res.cache
            stats.newton_substeps += done
            if done == n:
                # the whole step's stages are not those of one step of h: linear dense
                # output across it, exact at both ends
                x_end = res.x
                return StepResult(x=x_end, error=None, cache=replace(res.cache, f_start=None),
                                  stages=None)
            failed = res
            if res.status is Status.NONFINITE:
                break
        return StepResult(x=x, status=failed.status if failed is not None
                          else Status.NEWTON_FAILED, cache=replace(cache, retry=cache))

    def _attempt(self, f, t, x, h, cache, stats, full: bool = False) -> StepResult:
        """One step by simplified Newton on the cache's LU; ``full``: the Jacobian is
        evaluated again at every iterate after the first (Newton's own method, for the
        recovery of a step whose simplified iteration failed)."""
        a, c = self.a, self.c
        s, n = len(self.b), x.shape[0]
        key = h * self.gamma
        f0 = cache.f0
        if cache.jac is None or cache.refresh or a[0, 0] == 0.0 and cache.f_start is None:
            f0 = self._current_f0(f, t, x, cache, stats)
            cache = replace(cache, f0=f0)
        cache = self._jacobian(f, t, x, f0, h, cache, stats, max_age=math.inf)
        cache = self._factor(cache, key, False, stats)
        retry = replace(cache, retry=None)
        scale = self.newton_tol * np.maximum(np.abs(x), cache.setup.x_typ)
        big_f = np.empty((s, n))
        faccon = cache.faccon
        worst_rate = 0.0
        xs = x
        for i in range(s):
            if a[i, i] == 0.0:
                big_f[i] = cache.f_start if cache.f_start is not None else f0
                continue
            base = x + h * (a[i, :i] @ big_f[:i]) if i > 0 else x
            xs = base + key * big_f[i - 1] if i > 0 else x.copy()
            faccon = max(faccon, _EPS) ** 0.8
            nrm_old = -1.0
            converged = False
            lu = cache.lu
            for it in range(self.max_newton_iter):
                fx = f(t + c[i] * h, xs)
                stats.rhs_evals += 1
                if not np.all(np.isfinite(fx)):
                    return StepResult(x=x, status=Status.NONFINITE, cache=replace(cache,
                                      retry=retry))
                if full and (it > 0 or i > 0):
                    jac = evaluate_jacobian(f, t + c[i] * h, xs, fx, cache.setup, stats)
                    stats.lu_decomps += 1
                    lu = lu_factor(np.eye(n) - key * jac, check_finite=False)
                dx = lu_solve(lu, -(xs - base - key * fx), check_finite=False)
                xs = xs + dx
                # scaled by the larger of the step's start and the stage: a state that
                # starts at 0 (a species not yet formed) is measured by what it becomes,
                # not by x_typ alone, which can ask more than rounding gives
                nrm = rms_norm(dx, np.maximum(scale, self.newton_tol * np.abs(xs)))
                if nrm_old > 0.0:
                    rate = nrm / nrm_old
                    worst_rate = max(worst_rate, rate)
                    if rate >= 0.99:
                        break
                    faccon = rate / (1.0 - rate)
                if faccon * nrm <= 1.0 or nrm == 0.0:
                    converged = True
                    break
                nrm_old = nrm
            if not converged:
                return StepResult(x=x, status=Status.NEWTON_FAILED,
                                  cache=replace(cache, retry=retry))
            big_f[i] = (xs - base) / key
        x_new = xs if self.stiffly_accurate else x + h * (self.b @ big_f)
        nxt = replace(cache, f0=None, f_start=big_f[s - 1].copy() if self.stiffly_accurate
                      else None, jac_fresh=False, jac_age=cache.jac_age + 1,
                      refresh=worst_rate > self.jac_rate_limit, faccon=faccon, retry=retry)
        return StepResult(x=x_new, error=None, cache=nxt, stages=big_f)

    def dense_output(self, f, t, x, h, result, stats) -> DenseOutput:
        """Cubic Hermite with the stage derivatives at both ends (no ``f`` calls) when the
        method has an explicit first stage and is stiffly accurate; otherwise linear."""
        big_f = result.stages
        if big_f is not None and self.a[0, 0] == 0.0 and self.stiffly_accurate:
            return hermite_dense(f, t, h, x, result.x, big_f[0], big_f[-1], stats)
        x1 = result.x
        return DenseOutput(t, h, lambda th: x + th[:, None] * (x1 - x))


class BackwardEuler(SingleDiagonallyImplicitRK):
    """Backward (implicit) Euler, order 1, L-stable; linear dense output."""

    name = "backward_euler"
    order = 1
    a = np.array([[1.0]])
    b = np.array([1.0])
    c = np.array([1.0])
    gamma = 1.0


_SQ2 = math.sqrt(2.0)


class TRBDF2(SingleDiagonallyImplicitRK):
    """TR-BDF2 (Bank et al. 1985; Hosea & Shampine 1996), order 2, L-stable.

    A trapezoidal step to ``t + gamma_tr h`` (``gamma_tr = 2 - sqrt(2)``) then BDF2 to
    ``t + h``, written as the ESDIRK with ``d = gamma_tr / 2``, ``w = sqrt(2)/4``:
    ``c = (0, 2d, 1)``, ``a = [[0], [d, d], [w, w, d]]``, ``b = a[-1]`` (stiffly accurate,
    FSAL). Dense output: cubic Hermite on the end derivatives.
    """

    name = "trbdf2"
    order = 2
    a = np.array([[0.0, 0.0, 0.0],
                  [1.0 - _SQ2 / 2, 1.0 - _SQ2 / 2, 0.0],
                  [_SQ2 / 4, _SQ2 / 4, 1.0 - _SQ2 / 2]])
    b = np.array([_SQ2 / 4, _SQ2 / 4, 1.0 - _SQ2 / 2])
    c = np.array([0.0, 2.0 - _SQ2, 1.0])
    gamma = 1.0 - _SQ2 / 2


# ROS34PW2: Rang & Angermann, "New Rosenbrock W-methods of order 3 for partial
# differential algebraic equations of index 1", BIT 45 (2005) 761-787, Table 4.1 (alpha_ij,
# gamma_ij, b, b_hat); third-order dense-output weights as tabulated with the method in
# PETSc's TSROSWRA34PW2. Checked by tests/solvers/test_implicit.py (order conditions,
# convergence order with exact and with wrong Jacobians).
_ROS_GAMMA = 4.3586652150845900e-01
_ROS_ALPHA = np.array([
    [0.0, 0.0, 0.0, 0.0],
    [8.7173304301691801e-01, 0.0, 0.0, 0.0],
    [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
])
_ROS_GAMMA_MAT = np.array([
    [_ROS_GAMMA, 0.0, 0.0, 0.0],
    [-8.7173304301691801e-01, _ROS_GAMMA, 0.0, 0.0],
    [-9.0338057013044082e-01, 5.4180672388095326e-02, _ROS_GAMMA, 0.0],
    [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, _ROS_GAMMA],
])
_ROS_B = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00,
                   4.3586652150845900e-01])
_ROS_B_HAT = np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5,
                       2.1793326075422950e-01])
# _ROS_DENSE[i, p]: coefficient of theta^(p+1) in the weight of stage i.
_ROS_DENSE = np.array([
    [1.0564298455794094, -1.3864882699759573, 0.5721822314575016],
    [2.296429974281067, -8.262611700275677, 4.742931142090097],
    [-1.307599564525376, 7.250979895056055, -4.398120075195578],
    [-1.045260255335102, 2.398120075195581, -0.9169932983520199],
])


class Ros34PW2(_ImplicitBase):
    """Variable-step stiff solver: the Rosenbrock-W method ROS34PW2, order 3(2).

    Why this method. The engine stops the integrator at every sample hit and changes the
    held inputs there, so the stiff method must carry its Jacobian and step size across
    hits and live with a Jacobian that is no longer exact. A *W-method* keeps its order for
    any matrix in place of ``df/dx`` (Rang & Angermann 2005): a lagged, finite-difference
    or pre-hit Jacobian costs accuracy nothing, and the embedded estimate stays valid; only
    stability depends on the Jacobian's quality, so it is recomputed only when a step is
    rejected (and, in fixed-step use, once per step). Being linearly implicit there is no
    Newton iteration to diverge on a held-input jump: each step costs 4 ``f`` calls and one
    triangular solve per stage, plus one LU when ``h`` or the Jacobian changed. It is
    L-stable and stiffly accurate (``R(inf) = 0``; the embedded 2nd-order solution has
    ``R(inf) = 0.48``) and has a third-order dense output from the stages. Classical
    Rosenbrock methods of higher order (RODAS) need the exact Jacobian every step; an
    ESDIRK needs a Newton iteration per stage.

    Formulation (Hairer & Wanner II, Sec. IV.7, transformed variables ``u = Gamma k``):
    ``(I/(h gamma) - J) u_i = f(t + alpha_i h, x + sum_j a_ij u_j) + sum_j C_ij u_j / h
    + gamma_i h f_t`` with ``a = alpha Gamma^-1``, ``C = diag(1/gamma) - Gamma^-1``;
    ``x_new = x + m u`` with ``m = b Gamma^-1``. ``f_t`` is a forward difference taken with
    each Jacobian (``time_derivative=False`` drops it; a W-method keeps its order either
    way).

    Parameters
    ----------
    max_jac_age : int or None
        Recompute the Jacobian after this many accepted steps. None: never by age when an
        error controller drives the steps, every step in fixed-step use.
    time_derivative : bool
        Whether to estimate ``df/dt`` (one extra ``f`` call per Jacobian).
    jac_rate_limit, jac_rate_floor, jac_err_limit, jac_check_interval
        The Jacobian policy (:meth:`accepted`, :meth:`rejected`). Jacobian quality is
        measured as the contraction rate a simplified-Newton iteration with ``J`` would
        have (:meth:`_contraction`): along the last stage after every step (free), and
        along the error estimate by a probe (one ``f`` call) on every
        ``jac_check_interval``-th error-limited step (error norm above
        ``jac_err_limit``). The Jacobian is recomputed when the free rate exceeds
        ``jac_rate_limit``, when a probe exceeds ``jac_rate_floor``, or when a step with a
        stale Jacobian is rejected and the free rate exceeds ``jac_rate_floor``. In the stiff
        regime the W-method's error constants grow with ``h * (J_true - J)`` even though its
        order does not suffer, so a stale Jacobian shows as error-limited steps (often
        without rejections: the step settles at the explicit stability limit), which is
        what the probe looks for.
    """

    name = "ros34pw2"
    order = 3
    error_order = 2
    alpha = _ROS_ALPHA
    gamma_matrix = _ROS_GAMMA_MAT
    b = _ROS_B
    b_hat = _ROS_B_HAT
    dense_weights = _ROS_DENSE

    def __init__(self, *, max_jac_age: int | None = None, time_derivative: bool = True,
                 jac_rate_limit: float = 0.1, jac_rate_floor: float = 1e-3,
                 jac_err_limit: float = 0.2, jac_check_interval: int = 4):
        self.max_jac_age = max_jac_age
        self.jac_rate_limit = float(jac_rate_limit)
        self.jac_rate_floor = float(jac_rate_floor)
        self.jac_err_limit = float(jac_err_limit)
        self.jac_check_interval = int(jac_check_interval)
        self.time_derivative = bool(time_derivative)
        g_inv = np.linalg.inv(self.gamma_matrix)
        self._gamma = float(self.gamma_matrix[0, 0])
        self._a = self.alpha @ g_inv
        self._c = np.diag(1.0 / np.diag(self.gamma_matrix)) - g_inv
        self._m = self.b @ g_inv
        self._e = (self.b - self.b_hat) @ g_inv
        self._alpha_sum = self.alpha.sum(axis=1)
        self._gamma_sum = self.gamma_matrix.sum(axis=1)
        self._dense = self.dense_weights.T @ g_inv

    def __repr__(self):
        return (f"Ros34PW2(max_jac_age={self.max_jac_age}, "
                f"time_derivative={self.time_derivative})")

    def _wants_ft(self) -> bool:
        return self.time_derivative

    def step(self, f, t, x, h, cache, stats: SolverStats) -> StepResult:
        """One step; shapes ``x`` (n,), transformed stages ``u`` (4, n)."""
        if cache is None:
            cache = self.init(f, t, x, stats)
        f0 = self._current_f0(f, t, x, cache, stats)
        cache = replace(cache, f0=f0)
        if not np.all(np.isfinite(f0)):
            return StepResult(x=x, status=Status.NONFINITE,
                              cache=replace(cache, retry=replace(cache, retry=None)))
        max_age = self.max_jac_age
        if max_age is None:
            max_age = math.inf if cache.adaptive else 1
        cache = self._jacobian(f, t, x, f0, h, cache, stats, max_age=max_age)
        cache = self._factor(cache, h * self._gamma, True, stats)
        retry = replace(cache, retry=None)
        a, cm, lu, ft = self._a, self._c, cache.lu, cache.ft
        s, n = len(self.b), x.shape[0]
        u = np.empty((s, n))
        fi = f0
        for i in range(s):
            if i == 0:
                rhs = f0.copy()
            else:
                xi = x + a[i, :i] @ u[:i]
                fi = np.array(f(t + self._alpha_sum[i] * h, xi), dtype=float)
                stats.rhs_evals += 1
                if not np.all(np.isfinite(fi)):
                    return StepResult(x=x, status=Status.NONFINITE,
                                      cache=replace(cache, retry=retry))
                rhs = fi + (cm[i, :i] @ u[:i]) / h
            if self._gamma_sum[i] != 0.0:
                rhs = rhs + (self._gamma_sum[i] * h) * ft
            u[i] = lu_solve(lu, rhs, check_finite=False)
        x_new = x + self._m @ u
        # Embedded error, unfiltered. Filtering by (I - h gamma J)^-1 (as Radau5 does) was
        # tried: it under-reports errors along growing modes (Van der Pol's fast phase) and
        # cost tolerance proportionality there, for a small gain on Robertson.
        err = self._e @ u
        # How well J predicted the change of f along the last stage (free; see accepted()).
        rate = self._contraction(fi - f0 - self._alpha_sum[s - 1] * h * cache.ft,
                                 a[s - 1, :s - 1] @ u[:s - 1], self._weight(x, cache), cache)
        nxt = replace(cache, f0=None, jac_fresh=False, jac_age=cache.jac_age + 1,
                      refresh=False, rate=rate, retry=retry)
        return StepResult(x=x_new, error=err, cache=nxt, stages=u)

    def accepted(self, f, t, x, h, result, err_norm, stats):
        """Decide whether the Jacobian still works for the next step.

        Recompute it if it grossly missed the change of ``f`` along the step (rate above
        ``jac_rate_limit``). Otherwise a Jacobian is questioned only when the step's error
        limited it (``err_norm`` above ``jac_err_limit``): every ``jac_check_interval``-th
        such step probes it along the error estimate, where a stale Jacobian shows (one
        ``f`` call at the step's start, so a time-varying input does not count against
        it), and recomputes it if the rate exceeds ``jac_rate_floor``. Steps limited by a
        stop time or ``h_max`` keep the Jacobian: it survives the resets at sample hits.
        """
        cache = result.cache
        if cache.rate > self.jac_rate_limit:
            return replace(cache, refresh=True)
        if (err_norm is None or err_norm <= self.jac_err_limit or cache.jac_age <= 1
                or not self.jac_check_interval):
            return cache
        checks = cache.checks + 1
        cache = replace(cache, checks=checks)
        if checks % self.jac_check_interval:
            return cache
        rate = self._probe(f, t, x, cache.retry.f0, result.error, self._weight(x, cache),
                           cache, stats)
        return replace(cache, refresh=rate > self.jac_rate_floor)

    def rejected(self, cache, result):
        """Retry with the attempt's Jacobian and LU; a stale Jacobian is recomputed only if
        the attempt failed outright or the Jacobian measurably missed (a rejection after a
        held-input jump says nothing against an exact Jacobian)."""
        retry = result.cache.retry if result.cache is not None else None
        if retry is None:
            return cache
        missed = result.status is not Status.SUCCESS or result.cache.rate > self.jac_rate_floor
        return replace(retry, refresh=missed and not retry.jac_fresh)

    @staticmethod
    def _weight(x, cache) -> np.ndarray:
        return 1.0 / np.maximum(np.abs(x), cache.setup.x_typ)

    @staticmethod
    def _contraction(df, dx, weight, cache) -> float:
        """The rate ``||(I/(h gamma) - J)^-1 (df - J dx)|| / ||dx||`` (weighted max norms).

        ``df`` is the change of ``f`` met along ``dx``; ``df - J dx`` is what the Jacobian
        in use missed. The ratio is the contraction rate a simplified-Newton iteration with
        this ``J`` would have in that direction (Hairer & Wanner II, Sec. IV.8): small for a
        good (even stale) Jacobian, about 1 or more for a useless one.
        """
        denom = float(np.max(np.abs(dx) * weight)) if dx.shape[0] else 0.0
        if not denom > 0.0:
            return 0.0
        q = lu_solve(cache.lu, df - cache.jac @ dx, check_finite=False)
        return float(np.max(np.abs(q) * weight)) / denom

    def _probe(self, f, t, x, f0, direction, weight, cache, stats) -> float:
        """:meth:`_contraction` along ``direction`` by one forward difference at ``(t, x)``."""
        size = float(np.max(np.abs(direction) * weight)) if direction.shape[0] else 0.0
        if not (size > 0.0 and math.isfinite(size)):
            return 0.0
        dx = direction * (math.sqrt(_EPS) / size)
        stats.rhs_evals += 1
        df = np.asarray(f(t, x + dx), dtype=float) - f0
        return self._contraction(df, dx, weight, cache)

    def dense_output(self, f, t, x, h, result, stats) -> DenseOutput:
        """Third-order continuous extension from the stages; no ``f`` calls."""
        return polynomial_dense(t, h, x, self._dense @ result.stages)
