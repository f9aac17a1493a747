"""The AdaptiveIntegrator driver: exact landing, fixed-step ticks, resets that keep the step
size and the Jacobian, the cost of 2 kHz resets on a stiff plant, and failure statuses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rastflow.errors import RastflowError, SolverError
from rastflow.solvers import (
    AdaptiveIntegrator,
    ConstantStep,
    PIController,
    Ros34PW2,
    SolverStats,
    Status,
    get_solver,
    make_integrator,
)


def decay(t, x):
    return np.array([-x[0] + np.cos(t), -2.0 * x[1]])


X0 = np.array([1.0, 2.0])


@pytest.mark.parametrize("name,controller", [
    ("dopri5", PIController(rtol=1e-6, atol=1e-9)),
    ("rosenbrock", PIController(rtol=1e-6, atol=1e-9)),
    ("heun_euler", PIController(rtol=1e-4, atol=1e-7)),
    ("rk4", ConstantStep(0.03)),
    ("trbdf2", ConstantStep(0.03)),
])
def test_lands_exactly_on_every_stop(name, controller):
    integ = AdaptiveIntegrator(get_solver(name), controller, decay, 0.0, X0)
    # Stops that are not multiples of anything, and a sum of floats (0.1 * 3 != 0.3).
    for t_stop in [0.1, 0.1 * 3, 1.0 / 3.0, 0.7, 0.7000000000000001, 1.0, 2.0 ** 0.5]:
        while integ.t < t_stop:
            assert integ.step(t_stop) is Status.SUCCESS
            assert integ.t_prev < integ.t <= t_stop  # never beyond
        assert integ.t == t_stop  # bit for bit
    # Accuracy survives all the truncated steps (tolerance: 100x rtol of a 1.4 s run).
    exact1 = 2.0 * math.exp(-2.0 * integ.t)
    assert abs(integ.x[1] - exact1) < (1e-2 if name == "heun_euler" else 1e-4)


def test_fixed_step_times_come_from_ticks_not_sums():
    dt = 0.1
    integ = AdaptiveIntegrator(get_solver("rk4"), ConstantStep(dt), decay, 0.0, X0)
    times = []
    while integ.t < 1.0:
        integ.step(1.0)
        times.append(integ.t)
    assert len(times) == 10
    assert times == [k * dt for k in range(1, 10)] + [1.0]  # t_anchor + k*dt, not t += dt
    # A stop between ticks shortens one step; the ticks restart from the stop.
    integ.advance(1.25)
    assert integ.t == 1.25 and integ.stats.steps == 13
    integ.step(2.0)
    assert integ.t == 1.25 + dt


def test_reset_keeps_step_size_and_recomputes_only_fsal():
    stats = SolverStats()
    integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(rtol=1e-8, atol=1e-10),
                               decay, 0.0, X0, stats=stats)
    integ.advance(1.0)
    h = integ.h
    integ.reset(1.0, rhs_changed=True)
    assert integ.h == h
    before = stats.rhs_evals
    integ.step(5.0)
    # FSAL derivative dropped by the reset: 6 stage calls + 1 for f(t, x). No initial-step
    # selection (which would cost 2 calls and start from a tiny step).
    assert stats.rhs_evals - before == 7
    assert integ.t - integ.t_prev == pytest.approx(h, rel=1e-12)  # (t + h) - t rounds
    before = stats.rhs_evals
    integ.step(5.0)
    assert stats.rhs_evals - before == 6  # FSAL again
    # A reset that changes nothing keeps even the FSAL derivative.
    integ.reset(integ.t, rhs_changed=False)
    before = stats.rhs_evals
    integ.step(5.0)
    assert stats.rhs_evals - before == 6


def test_reset_to_a_new_state_and_an_earlier_time():
    integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(rtol=1e-9, atol=1e-12),
                               decay, 0.0, X0)
    integ.advance(1.0)
    integ.reset(0.5, np.array([0.0, 1.0]))  # roll back to an event time with a new state
    assert integ.t == integ.t_prev == 0.5
    np.testing.assert_array_equal(integ.interpolate(0.5), [0.0, 1.0])
    integ.advance(1.5)
    assert abs(integ.x[1] - math.exp(-2.0 * 1.0)) < 1e-8


def test_interpolate_inside_the_last_step_only():
    integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(rtol=1e-9, atol=1e-12),
                               decay, 0.0, X0)
    integ.step(10.0)
    integ.step(10.0)
    tq = 0.5 * (integ.t_prev + integ.t)
    assert abs(integ.interpolate(tq)[1] - 2.0 * math.exp(-2.0 * tq)) < 1e-9
    np.testing.assert_array_equal(integ.interpolate(integ.t), integ.x)
    np.testing.assert_array_equal(integ.interpolate(integ.t_prev), integ.x_prev)
    assert integ.interpolate(np.array([integ.t_prev, tq, integ.t])).shape == (3, 2)
    with pytest.raises(RastflowError):
        integ.interpolate(integ.t + 1.0)
    with pytest.raises(RastflowError):
        integ.interpolate(0.0)


def test_state_is_read_only():
    integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(), decay, 0.0, X0)
    integ.step(1.0)
    with pytest.raises(ValueError):
        integ.x[0] = 1.0


def test_no_states_moves_the_clock_only():
    calls = []
    integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(),
                               lambda t, x: calls.append(t) or x, 0.0, np.zeros(0))
    integ.advance(0.3)
    assert integ.t == 0.3 and not calls


def test_adaptive_controller_needs_an_error_estimate():
    with pytest.raises(RastflowError, match="ConstantStep"):
        AdaptiveIntegrator(get_solver("rk4"), PIController(), decay, 0.0, X0)


def test_make_integrator_picks_the_driver():
    assert isinstance(make_integrator(get_solver("dopri5"), PIController(), decay, 0.0, X0),
                      AdaptiveIntegrator)


# -- failures -------------------------------------------------------------------------------


def test_nonfinite_state():
    def f(t, x):
        return np.array([np.nan]) if t > 0.5 else -x

    integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(), f, 0.0, np.array([1.0]))
    status = Status.SUCCESS
    while status is Status.SUCCESS and integ.t < 1.0:
        status = integ.step(1.0)
    assert status is Status.NONFINITE
    assert integ.t <= 0.5 and np.isfinite(integ.x).all()  # last good point kept
    with pytest.raises(SolverError) as err:
        integ.advance(1.0)
    assert err.value.status is Status.NONFINITE and "dopri5" in str(err.value)


def test_step_too_small_at_a_blow_up():
    # x' = x^2, x(0) = 1 blows up at t = 1.
    integ = AdaptiveIntegrator(get_solver("dopri5"), PIController(rtol=1e-6, h_min=1e-9),
                               lambda t, x: x * x, 0.0, np.array([1.0]))
    with pytest.raises(SolverError) as err:
        integ.advance(2.0)
    assert err.value.status is Status.STEP_TOO_SMALL
    # Stuck at the singularity; the numerical blow-up time carries an error ~ rtol.
    assert abs(integ.t - 1.0) < 1e-3


def test_newton_failure_is_reported():
    # Backward Euler on x' = x^2 from x = 1 with h = 1: x1 = 1 + x1^2 has no real root.
    integ = AdaptiveIntegrator(get_solver("backward_euler"), ConstantStep(1.0),
                               lambda t, x: x * x, 0.0, np.array([1.0]))
    assert integ.step(1.0) is Status.NEWTON_FAILED
    assert integ.t == 0.0
    assert integ.stats.jac_evals >= 1


def test_max_steps():
    integ = AdaptiveIntegrator(get_solver("rk4"), ConstantStep(0.01), decay, 0.0, X0,
                               max_steps=5)
    statuses = [integ.step(1.0) for _ in range(6)]
    assert statuses[:5] == [Status.SUCCESS] * 5 and statuses[5] is Status.MAX_STEPS


# -- 2 kHz resets over a stiff plant ------------------------------------------------------------

# Stiff linear plant: a lightly damped 300 rad/s mode (x0 = position, x1 = velocity) and a
# fast lag state x2 (eigenvalue -1e5, "pressure") driven by the position; the controller
# force enters the velocity equation. h*lambda ~ 1e5 * 5e-5 = 5: stiff for explicit methods.
W, ZETA, LAM = 300.0, 0.05, 1e5
A_PLANT = np.array([[0.0, 1.0, 0.0], [-W * W, -2 * ZETA * W, 1e-3], [1e7, 0.0, -LAM]])
B_PLANT = np.array([0.0, 1.0, 0.0])
X0_PLANT = np.array([1e-3, 0.0, 0.0])
KP = 1e3
HIT = 5e-4  # 2 kHz
N_HITS = 200


def control_law(t, x):
    return KP * (0.01 * math.sin(2 * math.pi * 5 * t) - x[0])


def plant_controller():
    # Per-state atol: position 1e-11 m, velocity 1e-9 m/s, "pressure" 1e-6 (7 decades apart).
    return PIController(rtol=1e-5, atol=np.array([1e-11, 1e-9, 1e-6]))


def test_resets_at_2khz_cost_at_most_1p5x_a_continuous_controller():
    """The same plant with a continuous controller (u inside f, no stops) and with a 2 kHz
    sampled controller (u held; the engine stops at every hit, updates u, resets). The
    reset keeps h, the controller memory, the Jacobian and the LU, so the sampled run
    costs about the same (observed 1.1x) and computes one Jacobian in total for this
    linear plant. A cold restart at every hit (new integrator) recomputes the initial step
    and the Jacobian every time."""
    t_end = N_HITS * HIT
    cont = SolverStats()
    integ = AdaptiveIntegrator(get_solver("stiff"), plant_controller(),
                               lambda t, x: A_PLANT @ x + B_PLANT * control_law(t, x), 0.0,
                               X0_PLANT, stats=cont)
    integ.advance(t_end)

    sampled = SolverStats()
    held = [control_law(0.0, X0_PLANT)]
    integ = AdaptiveIntegrator(get_solver("stiff"), plant_controller(),
                               lambda t, x: A_PLANT @ x + B_PLANT * held[0], 0.0, X0_PLANT,
                               stats=sampled)
    for k in range(1, N_HITS + 1):
        integ.advance(k * HIT)
        h_before = integ.h
        held[0] = control_law(k * HIT, integ.x)
        integ.reset(k * HIT, rhs_changed=True)
        assert integ.h == h_before
    x_sampled = np.array(integ.x)

    cold = SolverStats()
    held = [control_law(0.0, X0_PLANT)]
    x = X0_PLANT
    for k in range(1, N_HITS + 1):
        integ = AdaptiveIntegrator(get_solver("stiff"), plant_controller(),
                                   lambda t, x: A_PLANT @ x + B_PLANT * held[0], (k - 1) * HIT,
                                   x, stats=cold)
        integ.advance(k * HIT)
        x = np.array(integ.x)
        held[0] = control_law(k * HIT, x)

    assert sampled.rhs_evals <= 1.5 * cont.rhs_evals, (sampled, cont)
    assert sampled.jac_evals == 1, sampled  # linear plant: the first Jacobian stays exact
    assert cold.jac_evals == N_HITS
    # With 3 states a Jacobian costs only 4 calls, so the cold restart is not much dearer
    # here (observed 1.15x); with a large sparse plant it is the Jacobians that dominate.
    assert cold.rhs_evals > sampled.rhs_evals, (cold, sampled)
    # Warm and cold runs solve the same sampled-data problem: they agree to tolerance.
    np.testing.assert_allclose(x, x_sampled, rtol=1e-3, atol=1e-8)


def test_stiff_reset_keeps_jacobian_and_lu():
    stats = SolverStats()
    integ = AdaptiveIntegrator(get_solver("stiff"), ConstantStep(HIT),
                               lambda t, x: A_PLANT @ x, 0.0, X0_PLANT, stats=stats)
    integ.advance(HIT)
    jac, lu = stats.jac_evals, stats.lu_decomps
    for k in range(2, 50):
        integ.reset((k - 1) * HIT, rhs_changed=True)
        integ.advance(k * HIT)
    # Fixed-step Rosenbrock refreshes its Jacobian once per step by default (no error
    # estimate watches it); the resets themselves add nothing beyond that.
    assert stats.jac_evals - jac == 48
    assert stats.lu_decomps - lu == 48
    fixed = Ros34PW2(max_jac_age=10**9)  # explicit opt-in: keep J in fixed-step use
    stats = SolverStats()
    integ = AdaptiveIntegrator(fixed, ConstantStep(HIT), lambda t, x: A_PLANT @ x, 0.0,
                               X0_PLANT, stats=stats)
    for k in range(1, 50):
        integ.advance(k * HIT)
        integ.reset(k * HIT, rhs_changed=True)
    assert stats.jac_evals == 1 and stats.lu_decomps == 1
