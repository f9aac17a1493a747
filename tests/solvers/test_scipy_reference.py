"""scipy's LSODA/BDF/Radau/RK45 behind the driver interface, and the solver registry."""

from __future__ import annotations

import numpy as np
import pytest

from rastflow.errors import RastflowError
from rastflow.solvers import (
    SOLVERS,
    ConstantStep,
    PIController,
    ScipyIntegrator,
    Solver,
    SolverStats,
    Status,
    get_solver,
    make_integrator,
)

SCIPY = ["lsoda", "bdf", "radau", "rk45"]


@pytest.mark.parametrize("name", SCIPY)
def test_scipy_driver_lands_and_is_accurate(forced_linear, name):
    stats = SolverStats()
    integ = make_integrator(get_solver(name), PIController(rtol=1e-8, atol=1e-10),
                            forced_linear.f, 0.0, forced_linear.x0, stats=stats)
    assert isinstance(integ, ScipyIntegrator)
    for t_stop in [0.1, 0.1 * 3, 1.0 / 3.0, 1.0, 2.0]:
        while integ.t < t_stop:
            assert integ.step(t_stop) is Status.SUCCESS
            assert integ.t <= t_stop
            tq = 0.5 * (integ.t_prev + integ.t)
            # Dense output inside the step, to 1e-6 (the methods' own interpolants are of
            # lower order than their steps: BDF/LSODA interpolate with the Nordsieck array).
            np.testing.assert_allclose(integ.interpolate(tq), forced_linear.exact(tq),
                                       rtol=0, atol=1e-6)
        assert integ.t == t_stop
    # Global error ~ tolerance (100x rtol margin: these are references, not under test).
    np.testing.assert_allclose(integ.x, forced_linear.exact(2.0), rtol=0, atol=1e-6)
    assert stats.steps > 0 and stats.rhs_evals > stats.steps
    assert all(type(v) is int for v in stats.as_dict().values())
    if name in ("bdf", "radau"):  # (LSODA stays with Adams on this non-stiff problem)
        assert stats.jac_evals >= 1


@pytest.mark.parametrize("name", SCIPY)
def test_scipy_reset_restarts_from_scratch(forced_linear, name):
    integ = make_integrator(get_solver(name), PIController(rtol=1e-8, atol=1e-10),
                            forced_linear.f, 0.0, forced_linear.x0)
    integ.advance(0.5)
    restarts = integ.restarts
    integ.reset(0.5, rhs_changed=True)
    integ.advance(1.0)
    assert integ.restarts == restarts + 1
    np.testing.assert_allclose(integ.x, forced_linear.exact(1.0), rtol=0, atol=1e-6)


def test_scipy_solvers_need_the_driver_and_a_pi_controller(forced_linear):
    with pytest.raises(RastflowError, match="make_integrator"):
        get_solver("bdf").step(forced_linear.f, 0.0, forced_linear.x0, 0.1, None,
                               SolverStats())
    with pytest.raises(RastflowError, match="PIController"):
        make_integrator(get_solver("radau"), ConstantStep(0.1), forced_linear.f, 0.0,
                        forced_linear.x0)


def test_bdf_with_sparsity(forced_linear):
    pattern = forced_linear.A != 0.0
    integ = make_integrator(get_solver("bdf"), PIController(rtol=1e-8, atol=1e-10),
                            forced_linear.f, 0.0, forced_linear.x0, sparsity=pattern)
    integ.advance(1.0)
    np.testing.assert_allclose(integ.x, forced_linear.exact(1.0), rtol=0, atol=1e-6)


def test_registry():
    expected = {"euler", "rk4", "heun", "heun_euler", "dopri5", "backward_euler", "trbdf2",
                "ros34pw2", "rosenbrock", "stiff", "lsoda", "bdf", "radau", "rk45"}
    assert expected <= set(SOLVERS)
    for key, cls in SOLVERS.items():
        solver = get_solver(key)
        assert isinstance(solver, Solver)
        assert solver.order > 0
        if key not in ("rosenbrock", "stiff"):
            assert cls.name == key  # the YAML name is the solver's own name
    assert type(get_solver("stiff")) is type(get_solver("rosenbrock")) is SOLVERS["ros34pw2"]
    with pytest.raises(RastflowError, match="did you mean `dopri5`"):
        get_solver("dopri")
