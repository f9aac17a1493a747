"""The legacy drive diagram (diagrams/legacy_pump_control.yaml, physics.md section 7): it
loads and runs with the accumulator in and out, its signals stay finite, it exports the
aliases every RA diagram exports, and the shared scenario files apply to it.

Short runs on the python backend (as tests/test_secondary_control.py: the zero-crossing
events keep every solver stepping from Python, so numba would only add a compile)."""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest

import rastflow
from rastflow.diagram import load_diagram

HERE = os.path.dirname(os.path.abspath(__file__))
DIAGRAMS = os.path.join(os.path.dirname(HERE), "diagrams")
LEGACY = os.path.join(DIAGRAMS, "legacy_pump_control.yaml")
SCENARIOS = sorted(glob.glob(os.path.join(DIAGRAMS, "scenarios", "*.yaml")))

LBF = 4.4482216152605
RA_PARAMETERS = ("tension_set", "v_peak", "heave_rate", "profile", "stop_time",
                 "ramp_time", "stop_duration")
RA_ALIASES = ("tension", "cable_speed", "supply_pressure", "q_pump", "q_motor",
              "motor_power")


def test_declares_the_ra_parameters_and_aliases():
    declared = {p.name for p in load_diagram(LEGACY).parameters}
    assert set(RA_PARAMETERS) <= declared
    assert {"rope_accumulator", "gain_schedule", "accumulator_precharge"} <= declared
    model = rastflow.load(LEGACY)
    assert set(RA_ALIASES) <= set(model.aliases)


@pytest.mark.parametrize("switch", ["1", "0"], ids=["accumulator", "no_accumulator"])
def test_runs_two_seconds_settled_at_the_start(switch):
    # the default case (850 lbf) starts settled at rest. With the accumulator the tension
    # stays near the set point over the first 2 s (the heave still ramping in, below
    # 2.5 ft/s); without it K_Fr = 2 is unstable on the bare cable (physics.md section 7,
    # pitfalls) and the cable goes slack within 2 s: only finite and never negative there
    model = rastflow.load(LEGACY, overrides=[f"rope_accumulator={switch}"])
    result = rastflow.simulate(model, t_end=2.0, backend="python")
    assert result.status.state == "completed"
    for name in result.names:
        assert np.all(np.isfinite(result[name])), name
    for alias in RA_ALIASES:
        assert np.all(np.isfinite(result[alias])), alias
    tension = result["tension"]
    assert tension[0] == pytest.approx(850 * LBF, rel=1e-3)
    assert np.all(tension >= 0)
    if switch == "1":
        assert np.all(np.abs(tension - 850 * LBF) < 150 * LBF)
    # the high loop pressure carries the drum torque: about 48 bar at the start
    assert result["supply_pressure"][0] == pytest.approx(48.43e5, rel=1e-3)
    if switch == "0":
        np.testing.assert_array_equal(result["acc_switch.y"], 0.0)


@pytest.mark.parametrize("scenario", SCENARIOS, ids=os.path.basename)
def test_every_scenario_applies(scenario):
    model = rastflow.load(LEGACY, scenario=scenario)
    result = rastflow.simulate(model, t_end=2e-3, backend="python")
    assert result.status.state == "completed"
    assert np.all(np.isfinite(result["tension"]))
    name = os.path.basename(scenario)
    expected = 4000.0 if name == "bounce.yaml" else float(name.split("_")[1].split(".")[0])
    assert result["tension_setpoint.y"][-1] == pytest.approx(expected * LBF, rel=1e-12)
