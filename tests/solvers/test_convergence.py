"""Convergence orders fitted against ``expm``; error-estimate and dense-output orders.

Problem: ``x' = A x + b sin(1.5 t)`` (conftest ``ForcedLinear``), non-normal and forced,
so every stage time ``t + c_i h`` and the Rosenbrock ``df/dt`` term matter. The global error
at ``T = 2`` is fitted as ``C h^p`` by least squares in log-log over 4 step sizes (a factor 8
in ``h``). Step ranges are chosen inside the asymptotic range and well above round-off.
Tolerance on the fitted slope: 0.15 - over a factor 8 the next term of the error expansion
(relative size O(h)) moves the fitted slope by a few hundredths; a wrong order moves it by 1.
"""

from __future__ import annotations

import numpy as np
import pytest

from rastflow.solvers import (
    AdaptiveIntegrator,
    ConstantStep,
    Dopri5,
    HeunEuler,
    Ros34PW2,
    SolverStats,
    get_solver,
)

T_END = 2.0
SLOPE_TOL = 0.15

CASES = {
    "euler": [100, 200, 400, 800],
    "heun": [50, 100, 200, 400],
    "rk4": [10, 20, 40, 80],
    "dopri5": [16, 32, 64, 128],
    "backward_euler": [100, 200, 400, 800],
    "trbdf2": [25, 50, 100, 200],
    "ros34pw2": [20, 40, 80, 160],
}


def fitted_slope(hs, errs) -> float:
    return float(np.polyfit(np.log(hs), np.log(errs), 1)[0])


def global_errors(problem, make_solver, steps, jac=None):
    ref = problem.exact(T_END)
    errs = []
    for n in steps:
        integ = AdaptiveIntegrator(make_solver(), ConstantStep(T_END / n), problem.f, 0.0,
                                   problem.x0, jac=jac)
        integ.advance(T_END)
        assert integ.t == T_END
        errs.append(np.linalg.norm(integ.x - ref))
    return [T_END / n for n in steps], errs


@pytest.mark.parametrize("name", list(CASES))
def test_global_order(forced_linear, name):
    solver_cls = type(get_solver(name))
    hs, errs = global_errors(forced_linear, solver_cls, CASES[name])
    slope = fitted_slope(hs, errs)
    assert abs(slope - solver_cls.order) < SLOPE_TOL, (name, slope, errs)


def test_rosenbrock_w_keeps_order_with_a_wrong_jacobian(forced_linear):
    """The W-property: order 3 for *any* matrix in place of df/dx (here A plus a random
    matrix of the same size as A), which is what lets the Jacobian be lagged across steps
    and sample hits. A classical Rosenbrock method would drop to order 1."""
    rng = np.random.default_rng(7)
    wrong = forced_linear.A + rng.normal(size=(3, 3))
    hs, errs = global_errors(forced_linear, Ros34PW2, CASES["ros34pw2"],
                             jac=lambda t, x: wrong)
    assert abs(fitted_slope(hs, errs) - 3.0) < SLOPE_TOL
    # Also without the df/dt term (another "wrong" Jacobian of the autonomous form).
    hs, errs = global_errors(forced_linear, lambda: Ros34PW2(time_derivative=False),
                             CASES["ros34pw2"])
    assert abs(fitted_slope(hs, errs) - 3.0) < SLOPE_TOL


def one_step(method, problem, t0, h):
    stats = SolverStats()
    x0 = problem.exact(t0)
    cache = method.init(problem.f, t0, x0, stats, adaptive=True)
    res = method.step(problem.f, t0, x0, h, cache, stats)
    return x0, res, stats


@pytest.mark.parametrize("method", [HeunEuler(), Dopri5(), Ros34PW2()], ids=lambda m: m.name)
def test_error_estimate_tracks_the_embedded_local_error(forced_linear, method):
    """``error`` estimates the local error of the embedded solution ``x - error``: its size
    falls like h^(error_order + 1), and it matches the true local error of the embedded
    solution, up to the propagated solution's own local error, one order smaller."""
    t0, hs = 0.3, [0.2, 0.1, 0.05, 0.025]
    est, true_emb, true_prop = [], [], []
    for h in hs:
        x0, res, _ = one_step(method, forced_linear, t0, h)
        exact = forced_linear.exact(t0 + h, t0, x0)
        est.append(np.linalg.norm(res.error))
        true_emb.append(np.linalg.norm(res.x - res.error - exact))
        true_prop.append(np.linalg.norm(res.x - exact))
    assert abs(fitted_slope(hs, est) - (method.error_order + 1)) < SLOPE_TOL
    ratio = est[-1] / true_emb[-1]
    # At the smallest step the propagated error is one power of h (about 10x) smaller, so
    # the estimate is within 15% of the embedded error, and it bounds the propagated error.
    assert 0.85 < ratio < 1.15, ratio
    assert all(p < e for p, e in zip(true_prop, est, strict=True))


@pytest.mark.parametrize("method,interp_order,h0", [(Dopri5(), 4, 0.1), (Ros34PW2(), 3, 0.04)],
                         ids=lambda m: getattr(m, "name", str(m)))
def test_dense_output_order(forced_linear, method, interp_order, h0):
    """Inside one step from the exact state, the continuous extension of order q has an
    error O(h^(q+1)) at interior points; at both ends it returns the step's end values.
    (The Rosenbrock extension reaches its asymptotic slope at smaller steps.)"""
    t0, hs = 0.3, [h0, h0 / 2, h0 / 4, h0 / 8]
    thetas = np.array([0.13, 0.37, 0.5, 0.71, 0.93])
    errs = []
    for h in hs:
        x0, res, stats = one_step(method, forced_linear, t0, h)
        evals = stats.rhs_evals
        dense = method.dense_output(forced_linear.f, t0, x0, h, res, stats)
        got = dense(t0 + thetas * h)
        assert stats.rhs_evals == evals, "the dense output needs no f calls"
        exact = np.array([forced_linear.exact(t0 + th * h, t0, x0) for th in thetas])
        errs.append(np.max(np.abs(got - exact)))
        np.testing.assert_allclose(dense(t0), x0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(dense(t0 + h), res.x, rtol=0, atol=1e-14)
    assert abs(fitted_slope(hs, errs) - (interp_order + 1)) < SLOPE_TOL, errs


def test_hermite_fallback_dense_output_order(forced_linear):
    """Methods without their own extension (RK4) use cubic Hermite through both ends: its
    interpolation error is O(h^4), RK4's end values carry O(h^5) local errors: slope 4."""
    method = get_solver("rk4")
    t0, hs = 0.3, [0.1, 0.05, 0.025, 0.0125]
    errs = []
    for h in hs:
        x0, res, stats = one_step(method, forced_linear, t0, h)
        dense = method.dense_output(forced_linear.f, t0, x0, h, res, stats)
        mid = dense(t0 + 0.5 * h)
        errs.append(np.max(np.abs(mid - forced_linear.exact(t0 + 0.5 * h, t0, x0))))
    assert abs(fitted_slope(hs, errs) - 4.0) < SLOPE_TOL


@pytest.mark.parametrize("name,rtol", [("dopri5", 1e-8), ("heun_euler", 1e-5),
                                       ("rosenbrock", 1e-7)])
def test_adaptive_global_error_follows_tolerance(forced_linear, name, rtol):
    """Adaptive runs: the global error at T stays within a small multiple of the tolerance
    and shrinks when the tolerance does (tolerance proportionality)."""
    errs = []
    for tol in (rtol, rtol / 100):
        integ = AdaptiveIntegrator(get_solver(name), PI(tol), forced_linear.f, 0.0,
                                   forced_linear.x0)
        integ.advance(T_END)
        errs.append(np.max(np.abs(integ.x - forced_linear.exact(T_END))))
    # Local-error control gives global errors of order tol (times the growth of errors
    # along the flow, here < 10); 100x tighter tolerance must buy at least 10x accuracy.
    assert errs[0] < 30 * rtol, errs
    assert errs[1] < errs[0] / 10, errs


def PI(tol):
    from rastflow.solvers import PIController

    return PIController(rtol=tol, atol=tol)


def test_rk4_fixed_step_agrees_with_tight_dopri5():
    """Cross-check on a nonlinear pendulum: RK4 at dt = 1e-3 (error ~ C dt^4 ~ 1e-12) and
    Dopri5 at rtol 1e-11 agree to 1e-9."""
    def pendulum(t, x):
        return np.array([x[1], -9.81 * np.sin(x[0]) - 0.1 * x[1]])

    x0 = np.array([2.5, 0.0])
    a = AdaptiveIntegrator(get_solver("rk4"), ConstantStep(1e-3), pendulum, 0.0, x0)
    a.advance(3.0)
    b = AdaptiveIntegrator(get_solver("dopri5"), PI(1e-11), pendulum, 0.0, x0)
    b.advance(3.0)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-9)
