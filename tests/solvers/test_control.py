"""Step-size controllers: the PI formula, rejection rules, the error norm with per-state
tolerances, and Hairer's initial step against its closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rastflow.errors import RastflowError
from rastflow.solvers import AdaptiveIntegrator, ConstantStep, PIController, SolverStats, get_solver
from rastflow.solvers.control import ControllerState, initial_step, rms_norm


def test_rms_norm():
    assert rms_norm(np.array([3.0, 4.0]), np.array([1.0, 2.0])) == pytest.approx(
        math.sqrt((9 + 4) / 2), rel=1e-15)
    assert rms_norm(np.zeros(0), np.zeros(0)) == 0.0


def test_error_norm_scale_uses_larger_of_old_and_new():
    ctrl = PIController(rtol=1e-3, atol=np.array([1e-6, 1.0]))
    scale = ctrl.scale(np.array([2.0, -5.0]), np.array([-4.0, 1.0]))
    np.testing.assert_allclose(scale, [1e-6 + 4e-3, 1.0 + 5e-3], rtol=1e-15)


@pytest.mark.parametrize("inside", [True, False])
def test_pi_step_formula(inside):
    ctrl = PIController(safety=0.9, alpha=0.7, beta=0.4, factor_min=0.2, factor_max=5.0,
                        safety_inside=inside)
    k = 5  # error_order 4 (Dopri5)
    ok, h_new, state = ctrl.adapt(1e-3, 0.5, ControllerState(err_prev=0.25), 4)
    assert ok
    expected = ((0.9 / 0.5) ** (0.7 / k) * (0.25 / 0.9) ** (0.4 / k) if inside
                else 0.9 * 0.5 ** (-0.7 / k) * 0.25 ** (0.4 / k))
    assert h_new == pytest.approx(1e-3 * expected, rel=1e-14)
    assert state.err_prev == 0.5 and not state.rejected


@pytest.mark.parametrize("inside", [True, False])
def test_pi_steady_error_is_where_the_step_holds(inside):
    # the error norm at which an accepted step keeps its size: the safety itself with the
    # safety inside the exponents, safety^(k / (alpha - beta)) outside (0.17 at k = 5)
    ctrl = PIController(safety=0.9, safety_inside=inside)
    k = 5
    steady = 0.9 if inside else 0.9 ** (k / (0.7 - 0.4))
    ok, h_new, _ = ctrl.adapt(1e-3, steady, ControllerState(err_prev=steady), k - 1)
    assert ok and h_new == pytest.approx(1e-3, rel=1e-12)


def test_rejection_shrinks_and_next_accept_does_not_grow():
    ctrl = PIController()
    ok, h_new, state = ctrl.adapt(1.0, 4.0, ControllerState(), 2)
    assert not ok and state.rejected
    assert h_new == pytest.approx(max(0.2, 0.9 * 4.0 ** (-1 / 3)), rel=1e-14)
    ok, h_next, state = ctrl.adapt(h_new, 1e-6, state, 2)
    assert ok and h_next == h_new  # would grow 5x, but right after a rejection: factor <= 1
    ok, h_grow, _ = ctrl.adapt(h_next, 1e-6, state, 2)
    assert h_grow == pytest.approx(5.0 * h_next)  # factor_max


def test_factor_bounds_h_max_and_hold_band():
    ctrl = PIController(h_max=0.5)
    _, h_new, _ = ctrl.adapt(0.3, 0.0, ControllerState(), 4)
    assert h_new == 0.5
    _, h_new, _ = PIController().adapt(1.0, 1e30, ControllerState(), 4)
    assert h_new == 0.2  # factor_min
    band = PIController(hold=(1.0, 1.2), safety_inside=False)
    err = (1.1 / 0.9) ** (-5 / 0.7)  # factor 1.1 with err_prev = 1, the safety outside
    _, h_new, _ = band.adapt(1.0, err, ControllerState(), 4)
    assert h_new == 1.0


@pytest.mark.parametrize("kwargs", [dict(rtol=-1.0), dict(rtol=0.0, atol=0.0),
                                    dict(h_min=1.0, h_max=0.5), dict(factor_max=0.9)])
def test_bad_controller_settings(kwargs):
    with pytest.raises(RastflowError):
        PIController(**kwargs)


def test_bad_constant_step():
    with pytest.raises(RastflowError):
        ConstantStep(0.0)


def test_initial_step_closed_form():
    """x' = lam x: d0 = |x0|/sc, d1 = |lam| d0, h0 = 0.01/|lam|, d2 = lam^2 d0 (exact: f is
    linear), h1 = (0.01/max(d1, d2))^(1/k); h = min(100 h0, h1)."""
    lam, x0, atol, rtol, k = -3.0, 2.0, 1e-8, 1e-6, 5
    stats = SolverStats()
    h = initial_step(lambda t, x: lam * x, 0.0, np.array([x0]), np.array([lam * x0]), k,
                     atol, rtol, stats)
    sc = atol + rtol * abs(x0)
    d0 = abs(x0) / sc
    d1, d2 = abs(lam) * d0, lam * lam * d0
    h0 = 0.01 * d0 / d1
    expected = min(100 * h0, (0.01 / max(d1, d2)) ** (1 / k))
    assert h == pytest.approx(expected, rel=1e-12)
    assert stats.rhs_evals == 1


def test_initial_step_used_by_the_driver_and_h0_override():
    stats = SolverStats()
    integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(), lambda t, x: -x, 0.0,
                               np.array([1.0]), stats=stats)
    assert stats.rhs_evals == 2  # f(t0, x0) (kept as the FSAL stage) + one Euler probe
    assert 1e-4 < integ.h < 1.0
    integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(h0=1e-3), lambda t, x: -x,
                               0.0, np.array([1.0]))
    assert integ.h == 1e-3


def test_per_state_atol_across_seven_decades():
    """A 'pressure' near 1e7 Pa and a fast-oscillating 'displacement' near 1e-3 m side by
    side. A scalar atol that suits the pressure (0.1 Pa) leaves the displacement
    uncontrolled; per-state atol gives both relative accuracy ~ rtol."""

    def f(t, x):
        return np.array([-5.0 * (x[0] - 1e7), -3.0 * x[1] + 0.2 * math.cos(200.0 * t)])

    x0 = np.array([2e7, 1e-3])

    def run(atol):
        integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(rtol=1e-6, atol=atol),
                                   f, 0.0, x0)
        integ.advance(1.0)
        return np.array(integ.x)

    ref = run(np.array([1e-4, 1e-16]))  # far tighter in both states
    x_vec = run(np.array([1e-1, 1e-12]))
    x_scalar = run(1e-1)
    # Relative error within 10 rtol in both states with per-state atol (observed 3e-7) ...
    np.testing.assert_allclose(x_vec, ref, rtol=1e-5, atol=0)
    # ... while the scalar atol gets the displacement wrong by more than 100 %.
    assert abs(x_scalar[1] - ref[1]) > abs(ref[1])
    assert abs(x_scalar[0] - ref[0]) < 1e-5 * ref[0]
