"""The landing study (the paper's Figure 4): the closed loop at the trimmed hover, one
deterministic landing against a hand-written reference, the step convergence, determinism,
the study through `rastflow report landing`, and the paper's ranking (short here, whole
behind RASTFLOW_LONG)."""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import rastflow
from rastflow.analysis.linear import modes

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(autouse=True)
def compiled_backend(monkeypatch):
    """The study's landings run compiled where numba is installed (the suite's default is
    the python backend: 8 s a landing there, 0.1 s compiled after one compile of the
    diagram's structure); sweep workers inherit the setting."""
    from rastflow.codegen.jit import numba_available

    if numba_available():
        monkeypatch.setenv("RASTFLOW_BACKEND", "numba")
LANDING = os.path.join(ROOT, "diagrams", "landing", "landing.yaml")
SCEN = os.path.join(ROOT, "diagrams", "landing", "scenarios")


def _model(condition: str, *overrides: str):
    return rastflow.load(LANDING, list(overrides),
                         scenario=os.path.join(SCEN, f"c{condition}.yaml"))


@pytest.mark.parametrize("condition", ["1", "6"])
def test_closed_loop_at_the_trimmed_hover_is_damped(condition):
    model = _model(condition)
    found = modes(rastflow.linearize(model))
    assert found and all(m["stable"] for m in found)
    oscillatory = [m for m in found if m["pole"][1] > 1e-6]
    least = min(oscillatory, key=lambda m: m["damping"])
    # the delayed longitudinal position hold (surge, pitch) is the least damped mode
    assert least["damping"] > 0.1
    assert {s["state"] for s in least["states"][:3]} & {"heli:u", "heli:x", "heli:theta"}
    # the trim: the 25 kn wind's drag tilts it by about X_u U / g = 1.3 deg (condition 6);
    # the thrust carries the weight and the cable's pull
    x0 = dict(zip([s.name for s in model.states], model.x0, strict=True))
    assert abs(x0["heli.theta"]) < 0.05 and abs(x0["heli.phi"]) < 0.05
    pull = 3000 * 4.4482216 if condition == "6" else 0.0
    assert x0["heli.T"] == pytest.approx(9000 * 9.80665 + pull, rel=0.02)


def test_deterministic_landing_sinks_as_the_heave_equation_says():
    """No remnant, no start offset, a 4 % step: a pure heave descent, m w' = -dT(t) + m Z_w w
    with the thrust lag tau_T dT' = dT_step - dT, from 3 m of probe height (scipy, by hand)."""
    model = _model("1", "remnant.sigma=0 rad", "heli.sigma_pos=0 m", "heli.sigma_vel=0 m/s",
                   "pilot.step_lo=0.04", "pilot.step_hi=0.04")
    res = rastflow.simulate(model, seed=7)
    assert res["deck.landed"][-1] == 1.0
    g, z_w, tau = 9.80665, -0.30, 0.15

    def heave(t, s):
        w, d_t, h = s
        return [d_t + z_w * w, (0.04 * g - d_t) / tau, -w]

    def down(t, s):
        return s[2]
    down.terminal, down.direction = True, -1
    # the step acts from the first instant after t_step (dT is thrust per unit mass here)
    ref = solve_ivp(heave, (0.0, 30.0), [0.0, 0.0, 3.0], events=down, rtol=1e-10,
                    atol=1e-12)
    t_fall = ref.t_events[0][0]
    sink = ref.y_events[0][0][0]
    assert res["deck.sink_td"][-1] == pytest.approx(sink, rel=2e-3)
    assert res["deck.t_td"][-1] - 20.0 == pytest.approx(t_fall, abs=0.01)
    assert abs(res["deck.x_td"][-1]) < 1e-3 and abs(res["deck.y_td"][-1]) < 1e-3


def test_touchdown_converged_in_the_step():
    fine = ["simulation.max_step=1 ms", "simulation.rtol=1e-9"]
    a = rastflow.simulate(_model("5"), seed=4)
    b = rastflow.simulate(_model("5", *fine), seed=4)
    for name in ("deck.x_td", "deck.y_td", "deck.sink_td", "deck.t_td"):
        assert a[name][-1] == pytest.approx(b[name][-1], abs=1e-6)
    assert b.status.stats["steps"] > 5 * a.status.stats["steps"]


def test_same_seed_same_landing_bit_for_bit_and_seeds_differ():
    model = _model("5", "t_step=3 s")
    a, b = rastflow.simulate(model, seed=11), rastflow.simulate(model, seed=11)
    assert np.array_equal(a.values, b.values)
    c = rastflow.simulate(model, seed=12)
    assert a["deck.x_td"][-1] != c["deck.x_td"][-1]


def test_python_backend_lands_at_the_same_point():
    model = _model("3", "t_step=3 s")     # a short hover: the python backend takes 0.3 s/s
    a = rastflow.simulate(model, seed=2)
    b = rastflow.simulate(model, seed=2, backend="python")
    for name in ("deck.x_td", "deck.y_td", "deck.sink_td", "deck.t_td"):
        assert a[name][-1] == pytest.approx(b[name][-1], abs=1e-9)


def _study_spec(condition: str, runs: int):
    from rastflow.runs.sweep_file import load_sweep

    base = load_sweep(os.path.join(ROOT, "diagrams", "landing", "study.yaml"))
    return dataclasses.replace(base, scenario=os.path.join(SCEN, f"c{condition}.yaml"),
                               samples=runs, seed=5000)


def test_study_table_same_in_process_pool_and_dask():
    pytest.importorskip("distributed")
    from rastflow.runs.executors import make_executor
    from rastflow.runs.sweep import run_sweep

    spec = _study_spec("5", 4)
    tables = []
    for kw in ({"jobs": 1}, {"jobs": 2}, {"dask": "local:2"}):
        ex = make_executor(**kw)
        try:
            tables.append(run_sweep(spec, executor=ex).table.drop(columns=["wall_s"]))
        finally:
            ex.close()
    for other in tables[1:]:
        assert tables[0].equals(other)


def test_report_landing_quick(tmp_path):
    from click.testing import CliRunner

    from rastflow.cli.main import main

    out = tmp_path / "landing"
    r = CliRunner().invoke(main, ["report", "landing", "-o", str(out), "--runs", "3",
                                  "--conditions", "1,6", "--jobs", "1",
                                  "--diagram", LANDING])
    assert r.exit_code == 0, r.output
    data = json.loads((out / "landing.json").read_text())
    rows = {str(row["condition"]): row for row in data["conditions"]}
    assert [row["condition"] for row in data["conditions"]] == [1, 6]
    for key in ("runs", "landed", "rms_radial_m", "max_radial_m", "sigma_x_m", "sigma_y_m",
                "mean_touchdown_s", "sink_rate_mean_mps", "sink_rate_max_mps",
                "cable_moment_pct_of_authority", "tension_deviation_lbf"):
        assert key in rows["1"]
    assert rows["1"]["runs"] == 3 and rows["1"]["cable_moment_pct_of_authority"] == 0.0
    assert rows["6"]["cable_moment_pct_of_authority"] > 0.0
    # the fluctuation's moment: none without a cable, a part of the whole with one
    assert rows["1"]["tension_moment_pct_of_authority"] == 0.0
    assert 0.0 < rows["6"]["tension_moment_pct_of_authority"] \
        < rows["6"]["cable_moment_pct_of_authority"]
    # the paper's 10 % on these landings too (100 landings: mean 1.1 %, worst 2.5 %)
    assert rows["6"]["tension_moment_pct_max"] <= 10.0
    assert (out / "figure4.png").stat().st_size > 0
    for key in ("1", "6"):
        assert data["closed_loop"][key]["all_damped"]
        assert data["closed_loop"][key]["least_damped"]["damping"] > 0.1
    import pandas as pd

    assert len(pd.read_parquet(out / "landings.parquet")) == 6
    assert "Landing study" in (out / "landing.md").read_text()


def _rms(condition: str, runs: int) -> float:
    from rastflow.runs.sweep import run_sweep

    table = run_sweep(_study_spec(condition, runs), jobs=2).table
    down = table[table["landed"] > 0.5]
    return float(np.sqrt(np.mean(down["x_td"] ** 2 + down["y_td"] ** 2)))


def test_ranking_short():
    """The ranking's strongest steps on 12 landings each: 5 above 1, 6 well below 5."""
    r1, r5, r6 = (_rms(c, 12) for c in ("1", "5", "6"))
    assert r5 > 1.5 * r1
    assert r6 < 0.6 * r5


@pytest.mark.long
def test_ranking_whole_study(tmp_path):
    from rastflow.ra.landing_study import run_landing_study

    result = run_landing_study(str(tmp_path / "study"), diagram_dir=os.path.dirname(LANDING))
    checks = {c["check"]: c["pass"] for c in result["ranking"]["checks"]}
    for name, ok in checks.items():
        if name.startswith(("condition 3", "condition 4", "condition 5", "condition 6")):
            assert ok, name


def test_the_tension_moment_is_the_fluctuations_share_of_the_cable_moment():
    """Closed form: a pull of fixed geometry (moment arms 0.1 m roll, 0.5 m pitch) whose
    tension swings F_set + A sin t; the metric is the peak of arm |A sin t| over the
    authority after the step, the total moment's peak arm (F_set + A)."""
    from types import SimpleNamespace

    import rastflow.ra.landing_metrics as lm

    f_set, amp, m_e = 13_000.0, 1_500.0, 2.0e5
    t = np.linspace(0.0, 4.0, 4001)
    force = f_set + amp * np.sin(t)

    class Result(dict):
        def t_ns_of(self, name):
            return np.round(t * 1e9).astype(np.int64)

    result = Result({"tension": force, "load.M_cx": 0.1 * force, "load.M_cy": -0.5 * force,
                     "heli.M_e": np.full_like(t, m_e), "deck.h": 3.0 - t})
    value = SimpleNamespace
    model = SimpleNamespace(
        name="fake", path="fake.yaml", aliases={},
        resolved_params={"scas": {"e_max_lat": 0.14, "e_max_lon": 0.17}},
        spec=SimpleNamespace(parameters=[
            SimpleNamespace(name="t_step", value=value(raw="1 s", loc=None)),
            SimpleNamespace(name="tension_set", value=value(raw=f"{f_set} N", loc=None))]))
    pitch_authority = m_e * 0.17
    assert lm.tension_moment_pct(result, model, {}) == pytest.approx(
        100 * 0.5 * amp / pitch_authority, rel=1e-6)
    assert lm.cable_moment_pct(result, model, {}) == pytest.approx(
        100 * 0.5 * (f_set + amp) / pitch_authority, rel=1e-6)
    # above 2 m (t <= 1 s): nothing after the step but t = 1 s itself
    assert lm.tension_moment_pct(result, model, {"above": "2 m"}) == pytest.approx(
        100 * 0.5 * amp * np.sin(1.0) / pitch_authority, rel=1e-6)
    # a slack cable is a row's metric error, not a number
    result["tension"] = force - 15_000.0
    with pytest.raises(lm.MetricError, match="slack"):
        lm.tension_moment_pct(result, model, {})
