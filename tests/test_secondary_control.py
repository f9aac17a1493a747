"""System tests of the RA cable system under secondary control (diagrams/secondary_control.yaml).

Two cases of the paper run at reduced length and are checked against MIL-R-85111A and the
paper: Table 1's 850 lbf / 18 ft/s row (one settled heave cycle instead of three) and the
landing bounce (stop after 1 s at 12 ft/s instead of 3 s), each with the supply pressure
within +-5 % of the 3000 psi set pressure. Then meta-tests of the diagram's files (every value
has its note, one top-level ``--set`` reaches every block that uses the name, the scenarios
set only the parameters every RA diagram declares), and a smoke test that loads and briefly
runs every diagram under ``diagrams/`` and every scenario on every RA diagram.

Runtime: about 15 s on a cold numba cache. The tests pin ``backend: python``: the RA model
has zero-crossing events (end stops, cable slack, accumulator precharge), so every solver is
driven step by step from Python whatever the backend, and the numba backend would only add
a compile of the model (tens of seconds when the cache is cold) for no gain here.
"""

from __future__ import annotations

import glob
import math
import os

import numpy as np
import pytest

import rastflow
from rastflow.diagram import load_diagram

HERE = os.path.dirname(os.path.abspath(__file__))
DIAGRAMS = os.path.join(os.path.dirname(HERE), "diagrams")
RA = os.path.join(DIAGRAMS, "secondary_control.yaml")
SCENARIOS = os.path.join(DIAGRAMS, "scenarios")

LBF = 4.4482216152605        # N, exact
P_SET = 3000 * 6894.757293168  # Pa, 3000 psi
HEAVE_PERIOD = 60.0 / 9.5      # s, MIL-R-85111A: 9.5 cycles per minute

#: the diagram parameters every RA diagram declares, so one scenario file runs on any of them
RA_PARAMETERS = ("tension_set", "v_peak", "heave_rate", "profile", "stop_time")
#: the signal aliases every RA diagram exports
RA_ALIASES = ("tension", "cable_speed", "supply_pressure", "q_pump", "q_motor")


def _scenario(name: str) -> str:
    return os.path.join(SCENARIOS, f"{name}.yaml")


def _pressure_band(result) -> tuple[float, float]:
    p_s = result["supply_pressure"]
    return float(p_s.min() / P_SET - 1.0), float(p_s.max() / P_SET - 1.0)


def test_table1_850_lbf_reduced_run_meets_the_limit_and_the_paper():
    # One settled cycle instead of three: the heave ramps in over 3 s, the cycle [T, 2T] is
    # measured (T = 6.32 s). The full run's figure is 107.9 lbf; the reduced one agrees to
    # 0.01 lbf because the loop settles within a second after the ramp.
    model = rastflow.load(RA, scenario=_scenario("table1_850"))
    result = rastflow.simulate(model, t_end=2 * HEAVE_PERIOD + 0.01, backend="python")
    t, tension = result.t, result["tension"]
    assert result.status.state == "completed"
    window = (t >= HEAVE_PERIOD) & (t <= 2 * HEAVE_PERIOD)
    assert np.max(np.diff(t[window])) <= 0.5e-3 + 1e-9  # logged at 2 kHz: the spikes last ms
    deviation = np.max(np.abs(tension[window] - 850 * LBF)) / LBF
    assert deviation < 225  # MIL-R-85111A limit for 850 lbf at 18 ft/s
    # the calibration case (M_w0 is fitted to it): 108 lbf in the paper; 25 % is the
    # acceptance band of every Table 1 row, here it guards against a drift of the model
    assert abs(deviation - 108) < 0.25 * 108
    low, high = _pressure_band(result)
    assert -0.05 < low and high < 0.05  # supply pressure within +-5 % of 3000 psi
    # the winch follows the heave: reel-in speed = -(cable-end speed) within 10 % of 18 ft/s
    speed_error = result["reel_speed"][window] + result["cable_speed"][window]
    assert np.max(np.abs(speed_error)) < 0.1 * 18 * 0.3048


def test_landing_bounce_reduced_run_meets_the_limit_and_the_paper():
    # The stop starts after 1 s at a steady 12 ft/s (the scenario holds it 3 s); the peak
    # comes from the stop itself, so it is the full run's (4420 lbf) to a fraction of a lbf.
    model = rastflow.load(RA, scenario=_scenario("bounce"), overrides=["stop_time=4 s"])
    result = rastflow.simulate(model, t_end=4.6, backend="python")
    t, tension = result.t, result["tension"]
    assert result.status.state == "completed"
    before = tension[(t > 3.5) & (t < 4.0)] / LBF
    assert np.all(np.abs(before - 4000) < 20)  # reeling in at 12 ft/s, settled on 4000 lbf
    peak = np.max(tension[t >= 4.0]) / LBF
    assert peak < 5500  # MIL-R-85111A: the 6000 lbf weak link must survive
    assert abs(peak - 4460) < 0.10 * 4460  # the paper's 4460 lbf (a prediction, not a fit)
    low, high = _pressure_band(result)
    assert -0.05 < low and high < 0.05


def test_discrete_controller_runs_at_2_khz():
    # controller_period switches every controller block to one 2 kHz rate; a brief run
    # checks that it loads and steps (the full cases are in the report: both variants meet
    # the limits).
    model = rastflow.load(RA, overrides=["controller_period=0.5 ms"])
    periods = {r.period_ns for r in model.rates}
    assert periods == {500_000}
    controllers = {p for r in model.rates for p in (model.blocks[i].path for i in r.blocks)}
    assert {"secondary/tension_pi", "sensing/measurement_filter",
            "secondary/swash_position_loop"} <= controllers
    result = rastflow.simulate(model, t_end=0.02, backend="python")
    assert result.status.state == "completed"
    assert abs(result["tension"][-1] / LBF - 850) < 5  # a settled start stays settled


# -- the diagram's files ---------------------------------------------------------------------

def test_every_parameter_says_where_it_comes_from():
    spec = load_diagram(RA)
    bare = [p.name for p in spec.parameters
            if not p.value.note.startswith(("source:", "chosen:", "calibrated:"))]
    assert bare == []
    calibrated = sorted(p.name for p in spec.parameters if "calibrated:" in p.value.note)
    assert calibrated == ["M_w0"]  # one fitted value, against Table 1 row 1 only


def test_a_top_level_override_reaches_every_block_that_uses_the_name():
    # The params file is read by the diagram and by both subsystems; the diagram passes
    # every name down, so `--set NAME=...` may not silently miss a subsystem's copy. Each
    # params-file value is overridden by an equal expression with another spelling.
    spec = load_diagram(RA)
    names = {p.name: p.value.raw for p in spec.parameters
             if p.value.loc.file.endswith(os.path.join("params", "ra_cable.yaml"))}
    assert len(names) > 50
    overrides = tuple(f"{name}=({raw})*1" for name, raw in names.items())
    used: set[str] = set()
    # the tension sensing alternatives read the load-cell values; together they use all
    for sensing in ("sensing_filter", "sensing_load_cell", "sensing_kalman"):
        changed = load_diagram(RA, overrides + (f"tension_sensing=subsystems/{sensing}.yaml",))
        missed = [(b.path, pname, v.via) for b in changed.blocks
                  for pname, v in b.params.items()
                  if v.via[1:] in names and v.raw != f"({names[v.via[1:]]})*1"]
        assert missed == [], sensing
        used |= {v.via[1:] for b in changed.blocks for v in b.params.values()}
        used |= {v.via[1:] for b in changed.blocks for v in b.initial.values()}
    assert sorted(set(names) - used) == []  # no dead values in the params file


def test_scenarios_set_only_what_every_ra_diagram_declares():
    import yaml

    for path in sorted(glob.glob(os.path.join(SCENARIOS, "*.yaml"))):
        with open(path) as fh:
            doc = yaml.safe_load(fh)
        keys = set(doc.get("set", {}))
        assert keys <= set(RA_PARAMETERS), (path, keys - set(RA_PARAMETERS))
        assert doc["metric"]["kind"] in ("deviation", "bounce_peak")


# -- smoke: every diagram, every scenario ------------------------------------------------------

def _diagram_files() -> list[str]:
    # subsystems/, params/, scenarios/ and sweeps/ (at any depth: diagrams/landing/ has its
    # own) hold what a diagram reads; a sweep file (a top-level `diagram:` key, as
    # landing/study.yaml) names a diagram rather than being one
    import yaml

    parts = {"subsystems", "params", "scenarios", "sweeps"}
    files = []
    for path in sorted(glob.glob(os.path.join(DIAGRAMS, "**", "*.yaml"), recursive=True)):
        if parts & set(os.path.relpath(path, DIAGRAMS).split(os.sep)[:-1]):
            continue
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
        if isinstance(doc, dict) and "diagram" in doc:
            continue
        files.append(path)
    return files


LANDING_SCENARIOS = sorted(glob.glob(os.path.join(DIAGRAMS, "landing", "scenarios", "*.yaml")))


@pytest.mark.parametrize("scenario", LANDING_SCENARIOS, ids=os.path.basename)
def test_every_landing_condition_loads_trims_and_runs_briefly(scenario):
    model = rastflow.load(os.path.join(DIAGRAMS, "landing", "landing.yaml"), scenario=scenario)
    result = rastflow.simulate(model, t_end=2e-2, backend="python")
    assert result.status.state == "completed"
    assert all(np.all(np.isfinite(result[name])) for name in result.names)


def _is_ra_diagram(path: str) -> bool:
    declared = {p.name for p in load_diagram(path).parameters}
    return set(RA_PARAMETERS) <= declared


@pytest.mark.parametrize("path", _diagram_files(), ids=lambda p: os.path.relpath(p, DIAGRAMS))
def test_every_diagram_loads_and_runs_briefly(path):
    model = rastflow.load(path)
    result = rastflow.simulate(model, t_end=2e-3, backend="python")
    assert result.status.state == "completed"
    assert all(np.all(np.isfinite(result[name])) for name in result.names)
    if _is_ra_diagram(path):
        assert set(RA_ALIASES) <= set(model.aliases)


@pytest.mark.parametrize("scenario", sorted(glob.glob(os.path.join(SCENARIOS, "*.yaml"))),
                         ids=os.path.basename)
def test_every_scenario_runs_briefly_on_every_ra_diagram(scenario):
    ra = [p for p in _diagram_files() if _is_ra_diagram(p)]
    assert RA in ra
    for path in ra:
        model = rastflow.load(path, scenario=scenario)
        result = rastflow.simulate(model, t_end=2e-3, backend="python")
        assert result.status.state == "completed"
        assert math.isfinite(float(result["tension"][-1]))
