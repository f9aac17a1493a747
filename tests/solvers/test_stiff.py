"""Stiff problems against scipy Radau at tight tolerance, fixed-step implicit methods on a
stiff linear system against ``expm``, and the grouped finite-difference Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from rastflow.solvers import (
    AdaptiveIntegrator,
    ConstantStep,
    PIController,
    SolverStats,
    get_solver,
)
from rastflow.solvers.jacobian import JacobianSetup, color_columns, fd_jacobian

# -- Robertson kinetics (Hairer & Wanner II, Sec. IV.1) ----------------------------------------


def robertson(t, y):
    return np.array([-0.04 * y[0] + 1e4 * y[1] * y[2],
                     0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,
                     3e7 * y[1] ** 2])


def robertson_jac(t, y):
    return np.array([[-0.04, 1e4 * y[2], 1e4 * y[1]],
                     [0.04, -1e4 * y[2] - 6e7 * y[1], -1e4 * y[1]],
                     [0.0, 6e7 * y[1], 0.0]])


ROB_T = [0.4, 40.0, 4e3, 4e5]
ROB_Y0 = np.array([1.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def robertson_reference():
    # Radau at rtol 1e-10 (atol scaled to each species): 4 orders tighter than the run
    # under test, so its own error does not enter the comparison.
    sol = solve_ivp(robertson, (0, ROB_T[-1]), ROB_Y0, method="Radau", rtol=1e-10,
                    atol=np.array([1e-16, 1e-22, 1e-16]), t_eval=ROB_T, jac=robertson_jac)
    assert sol.success
    return sol.y.T


@pytest.mark.parametrize("name", ["rosenbrock", "stiff"])
def test_robertson_matches_radau(robertson_reference, name):
    stats = SolverStats()
    ctrl = PIController(rtol=1e-6, atol=np.array([1e-10, 1e-16, 1e-10]))
    integ = AdaptiveIntegrator(get_solver(name), ctrl, robertson, 0.0, ROB_Y0, stats=stats)
    got = []
    for t in ROB_T:
        integ.advance(t)
        got.append(np.array(integ.x))
    rel = np.abs(np.array(got) - robertson_reference) / np.abs(robertson_reference)
    # Global relative error within 30 rtol for every species over 6 decades of time
    # (observed 2e-6: the slow manifold is attracting, errors do not accumulate).
    assert rel.max() < 3e-5, rel
    # Mass conservation y1 + y2 + y3 = 1: the method is linear-invariant-preserving.
    assert abs(sum(got[-1]) - 1.0) < 1e-12
    # Jacobian reuse works: far fewer Jacobians than steps (observed ~18%).
    assert stats.jac_evals < 0.3 * stats.steps
    assert stats.steps < 2000  # observed ~1100; a stale-Jacobian stall would take 10^5


# -- Van der Pol, mu = 1000 ----------------------------------------------------------------

MU = 1000.0
VDP_T = [100.0, 500.0, 700.0, 1000.0, 1500.0, 2000.0]  # includes the jumps at ~807, ~1614


def vdp(t, y):
    return np.array([y[1], MU * (1.0 - y[0] ** 2) * y[1] - y[0]])


def vdp_jac(t, y):
    return np.array([[0.0, 1.0], [-2.0 * MU * y[0] * y[1] - 1.0, MU * (1.0 - y[0] ** 2)]])


@pytest.fixture(scope="module")
def vdp_reference():
    sol = solve_ivp(vdp, (0, VDP_T[-1]), [2.0, 0.0], method="Radau", rtol=1e-10, atol=1e-10,
                    t_eval=VDP_T, jac=vdp_jac)
    assert sol.success
    return sol.y.T


def test_van_der_pol_matches_radau(vdp_reference):
    stats = SolverStats()
    integ = AdaptiveIntegrator(get_solver("stiff"), PIController(rtol=1e-6, atol=1e-6), vdp,
                               0.0, np.array([2.0, 0.0]), stats=stats)
    got = []
    for t in VDP_T:
        integ.advance(t)
        got.append(integ.x[0])
    # |y1| ~ 2; global error after two relaxation jumps within 5e-4 (observed 5e-5): a
    # timing error dt of a jump shows as |y1'| dt, so errors grow past each jump.
    np.testing.assert_allclose(got, vdp_reference[:, 0], rtol=0, atol=5e-4)
    assert stats.jac_evals < 0.3 * stats.steps


def test_van_der_pol_tighter_tolerance_is_more_accurate(vdp_reference):
    integ = AdaptiveIntegrator(get_solver("stiff"), PIController(rtol=1e-8, atol=1e-8), vdp,
                               0.0, np.array([2.0, 0.0]))
    integ.advance(VDP_T[2])
    # Tolerance proportionality through the slow phase: 100x tighter, error < 1e-6.
    assert abs(integ.x[0] - vdp_reference[2, 0]) < 1e-6


# -- fixed-step implicit methods on a stiff linear system ----------------------------------

A_STIFF = np.array([[-1e6, 0.0, 1e3], [0.0, -1.0, 0.2], [0.0, -0.2, -1.0]])
X0_STIFF = np.array([1.0, 1.0, 0.0])


@pytest.mark.parametrize("name,dt,tol", [("backward_euler", 1e-3, 2e-3), ("trbdf2", 1e-2, 5e-5),
                                         ("ros34pw2", 2e-2, 2e-5)])
def test_fixed_step_implicit_is_stable_and_accurate_on_stiff_linear(name, dt, tol):
    """h * lambda_max = 1e3 .. 2e4: explicit methods explode, these stay accurate on the
    slow modes (errors ~ C dt^p, the tolerances are 3-5x the observed errors)."""
    stats = SolverStats()
    integ = AdaptiveIntegrator(get_solver(name), ConstantStep(dt), lambda t, x: A_STIFF @ x,
                               0.0, X0_STIFF, stats=stats)
    integ.advance(1.0)
    exact = expm(A_STIFF * 1.0) @ X0_STIFF
    assert np.max(np.abs(integ.x - exact)) < tol
    if name != "ros34pw2":
        # Linear problem, constant step: one Jacobian and one LU for the whole run, and
        # simplified Newton converging in one or two iterations per stage.
        assert stats.jac_evals == 1 and stats.lu_decomps == 1
        stages = 1 if name == "backward_euler" else 2
        assert stats.rhs_evals <= 3 + 2 * stages * stats.steps + 2


@pytest.mark.parametrize("name,tol", [("backward_euler", 2e-3), ("trbdf2", 1e-4)])
def test_a_step_whose_newton_iteration_fails_is_recovered_on_the_grid(name, tol,
                                                                       robertson_reference):
    """Robertson at dt = 1 s from [1, 0, 0]: the simplified Newton iteration of the first
    step diverges (the Jacobian at the start has no 3e7 B**2 curvature, B being 0), which
    ended the run at t = 0. Now the step is retried with full Newton, then as sub-steps, and
    counted; the run stays on its 1 s grid and ends near Radau (first- and second-order
    errors at this step)."""
    stats = SolverStats()
    integ = AdaptiveIntegrator(get_solver(name), ConstantStep(1.0), robertson, 0.0, ROB_Y0,
                               stats=stats)
    integ.advance(ROB_T[2])
    assert stats.newton_substeps > 0
    assert stats.steps == int(ROB_T[2])
    ref = robertson_reference[2]
    assert np.all(np.abs(integ.x - ref) / ref <= tol), (integ.x, ref)


def test_a_newton_failure_that_sub_steps_cannot_cure_still_fails_plainly():
    """No sub-step helps a right-hand side with no solution (x' = 1 + x**2 past its pole):
    the step fails with the Newton status after the halvings, not a hang."""
    from rastflow.solvers.base import Status

    solver = get_solver("backward_euler")
    stats = SolverStats()
    x = np.array([0.0])
    res = solver.step(lambda t, y: np.array([1e6 + y[0] ** 2]), 0.0, x, 1.0, None, stats)
    assert res.status in (Status.NEWTON_FAILED, Status.NONFINITE)
    assert np.array_equal(res.x, x)


def test_explicit_method_is_unstable_on_the_same_problem():
    integ = AdaptiveIntegrator(get_solver("rk4"), ConstantStep(1e-3), lambda t, x: A_STIFF @ x,
                               0.0, X0_STIFF)
    status = None
    with np.errstate(over="ignore", invalid="ignore"):
        while integ.t < 1.0:
            status = integ.step(1.0)
            if status.name != "SUCCESS":
                break
    assert status.name == "NONFINITE"
    assert integ.t < 0.1 and np.all(np.isfinite(integ.x))  # stopped at the last good state


# -- grouped finite-difference Jacobian ----------------------------------------------------

N_DIFF = 20


def reaction_diffusion(t, x):
    """1-D diffusion with a quadratic reaction: a tridiagonal Jacobian."""
    lap = np.empty_like(x)
    lap[1:-1] = x[:-2] - 2 * x[1:-1] + x[2:]
    lap[0] = -2 * x[0] + x[1]
    lap[-1] = x[-2] - 2 * x[-1]
    return 400.0 * lap - x ** 2 + np.sin(t)


def reaction_diffusion_jac(x):
    n = x.shape[0]
    jac = 400.0 * (np.diag(-2.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1)
                   + np.diag(np.ones(n - 1), -1))
    return jac - np.diag(2.0 * x)


def tridiagonal_pattern(n):
    return np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= 1


def test_column_groups_of_common_patterns():
    assert len(color_columns(tridiagonal_pattern(N_DIFF))) == 3
    assert len(color_columns(np.eye(7, dtype=bool))) == 1
    assert len(color_columns(np.ones((5, 5), dtype=bool))) == 5


def test_column_groups_are_valid_on_a_random_pattern():
    rng = np.random.default_rng(3)
    pattern = rng.random((40, 40)) < 0.08
    np.fill_diagonal(pattern, True)
    groups = color_columns(pattern)
    cols = np.sort(np.concatenate(groups))
    np.testing.assert_array_equal(cols, np.arange(40))  # every column exactly once
    for g in groups:
        # no two columns of a group share a nonzero row
        assert pattern[:, g].sum(axis=1).max() <= 1
    assert len(groups) < 40


def test_grouped_fd_jacobian_matches_analytic():
    rng = np.random.default_rng(5)
    x = rng.random(N_DIFF)
    setup = JacobianSetup.build(N_DIFF, sparsity=tridiagonal_pattern(N_DIFF))
    stats = SolverStats()
    f0 = reaction_diffusion(0.2, x)
    jac = fd_jacobian(reaction_diffusion, 0.2, x, f0, setup, stats)
    assert stats.rhs_evals == 3  # one call per colour, not N_DIFF
    exact = reaction_diffusion_jac(x)
    # Forward differences: truncation |f''| delta ~ 2 * 1.5e-8 and round-off
    # eps |f| / delta ~ 1e-5 on entries of size 800: relative 1e-7 of max |J|.
    assert np.max(np.abs(jac - exact)) < 1e-7 * np.max(np.abs(exact))
    assert np.all(jac[~tridiagonal_pattern(N_DIFF)] == 0.0)


def test_sparse_jacobian_run_matches_dense_and_costs_less():
    x0 = np.linspace(0.0, 1.0, N_DIFF)
    results, evals = [], []
    for pattern in (None, tridiagonal_pattern(N_DIFF)):
        stats = SolverStats()
        integ = AdaptiveIntegrator(get_solver("stiff"), PIController(rtol=1e-6, atol=1e-9),
                                   reaction_diffusion, 0.0, x0, stats=stats, sparsity=pattern)
        integ.advance(0.5)
        results.append(np.array(integ.x))
        evals.append((stats.rhs_evals, stats.jac_evals))
    # Both Jacobians are equally good, so the runs agree to well within the tolerance.
    np.testing.assert_allclose(results[1], results[0], rtol=1e-7, atol=1e-9)
    (dense_evals, dense_jacs), (sparse_evals, sparse_jacs) = evals
    # Each dense Jacobian costs N_DIFF + 1 calls (+1: df/dt), each grouped one 3 + 1.
    assert sparse_evals < dense_evals
    assert dense_evals - sparse_evals >= min(dense_jacs, sparse_jacs) * (N_DIFF - 3) - 20


def test_analytic_jacobian_is_used():
    stats = SolverStats()
    integ = AdaptiveIntegrator(get_solver("stiff"), PIController(rtol=1e-6, atol=1e-10),
                               robertson, 0.0, ROB_Y0, stats=stats, jac=robertson_jac)
    integ.advance(40.0)
    fd_stats = SolverStats()
    fd = AdaptiveIntegrator(get_solver("stiff"), PIController(rtol=1e-6, atol=1e-10),
                            robertson, 0.0, ROB_Y0, stats=fd_stats)
    fd.advance(40.0)
    np.testing.assert_allclose(integ.x, fd.x, rtol=1e-5)
    # Per Jacobian the analytic one costs only the df/dt call, the FD one 3 + 1.
    assert (stats.rhs_evals - 4 * stats.steps) < (fd_stats.rhs_evals - 4 * fd_stats.steps)
