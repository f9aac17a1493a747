"""System test: the bundled mass-spring-damper against its closed-form solution."""

import os

import numpy as np
import pytest

import rastflow

HERE = os.path.dirname(__file__)
DIAGRAM = os.path.join(HERE, "..", "diagrams", "examples", "mass_spring_damper.yaml")


def analytic(t, m=1.0, k=100.0, c=2.0, x0=0.1):
    """Underdamped free response from rest: x(0) = x0, v(0) = 0."""
    wn = np.sqrt(k / m)
    zeta = c / (2.0 * np.sqrt(k * m))
    wd = wn * np.sqrt(1.0 - zeta**2)
    return x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


def test_rk4_matches_analytic_solution():
    result = rastflow.simulate(rastflow.load(DIAGRAM))
    assert result.t[-1] == pytest.approx(10.0)
    assert len(result.t) == 10001  # every 1 ms step logged (default: every step up to 1 kHz)
    # RK4's global error at dt = 1 ms on a 10 rad/s mode is ~ (w dt)^4 / 120 * x0 ~ 1e-11;
    # the bar is 1e-6.
    err = np.max(np.abs(result["mass.x"] - analytic(result.t)))
    assert err < 1e-6


def test_forward_euler_is_first_order():
    model = rastflow.load(DIAGRAM, overrides=["simulation.t_end=1"])
    errors = []
    for dt in (1e-3, 5e-4, 2.5e-4, 1.25e-4):
        r = rastflow.simulate(model, solver="euler", dt=dt, log_rate=1000.0)
        errors.append(np.max(np.abs(r["mass.x"] - analytic(r.t))))
    slope = np.polyfit(np.log([1e-3, 5e-4, 2.5e-4, 1.25e-4]), np.log(errors), 1)[0]
    # Euler is order 1; the fit over four halvings lands within 0.1 of it.
    assert slope == pytest.approx(1.0, abs=0.1)


def test_energy_decays_monotonically():
    r = rastflow.simulate(rastflow.load(DIAGRAM))
    energy = 0.5 * 100.0 * r["mass.x"] ** 2 + 0.5 * 1.0 * r["mass.v"] ** 2
    # Damping dissipates c v^2 >= 0: energy never rises (up to rounding, 1e-15 relative).
    assert np.all(np.diff(energy) <= 1e-15 * energy[0])


def test_parameter_override_reaches_every_use():
    model = rastflow.load(DIAGRAM, overrides=["k=400 N/m"])
    r = rastflow.simulate(model, t_end=1.0)
    assert np.max(np.abs(r["mass.x"] - analytic(r.t, k=400.0))) < 1e-6
    assert model.resolved_params["spring"]["k"] == 400.0
