"""Solvers inside the engine: cross-checks, every registered name against an analytic
solution, solver statistics (in the result and in the MCAP file), solver selection from
YAML and the CLI, and seeded determinism.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from click.testing import CliRunner

import rastflow
from rastflow.cli import main
from rastflow.solvers import SOLVERS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")
WINCH = os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml")


def msd_analytic(t, m=1.0, k=100.0, c=2.0, x0=0.1):
    """mass_spring_damper.yaml: underdamped free response from rest at x0."""
    wn = np.sqrt(k / m)
    zeta = c / (2.0 * np.sqrt(k * m))
    wd = wn * np.sqrt(1.0 - zeta**2)
    return x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


class Product(rastflow.Block):
    """Test-only multiplier ``y = in1 * in2`` (a user's block beside the library's
    ``product``), used as ``type: "test_solver_integration:Product"``."""

    type_name = "rftest_product"
    inputs = (rastflow.Port("in1", "?", doc="first factor"),
              rastflow.Port("in2", "?", doc="second factor"))
    outputs = (rastflow.Port("y", "?", doc="in1 * in2"),)
    feedthrough = ("in1", "in2")

    def unit_rules(self):
        return [rastflow.UnitProduct("y", (("in1", 1.0), ("in2", 1.0)))]

    @staticmethod
    def output(in1, in2):
        return in1 * in2


VAN_DER_POL = """\
    # x'' = mu (1 - x^2) x' - w^2 x with mu = 1 1/s, w = 1 1/s (1 rad/s), from x = 2 at rest: a
    # limit cycle (x dimensionless, v = x' in 1/s, so the units check along the wires)
    version: 1
    name: van_der_pol
    blocks:
      - {id: x, type: integrator, params: {unit: "1", atol: 1e-12}, initial: {x: 2.0}}
      - {id: v, type: integrator, params: {unit: "1/s", atol: 1e-12}}
      - {id: w2, type: gain, params: {k: 1 1/s^2}}
      - {id: x2, type: "test_solver_integration:Product"}
      - {id: one, type: constant, params: {value: 1.0, unit: "1"}}
      - {id: soft, type: sum, params: {signs: "+-"}}
      - {id: pump, type: "test_solver_integration:Product"}
      - {id: mu, type: gain, params: {k: 1.0 1/s}}
      - {id: accel, type: sum, params: {signs: "+-"}}
    connections:
      - {from: v.y, to: [x.u, pump.in2]}
      - {from: x.y, to: [x2.in1, x2.in2, w2.u]}
      - {from: w2.y, to: accel.in2}
      - {from: one.y, to: soft.in1}
      - {from: x2.y, to: soft.in2}
      - {from: soft.y, to: pump.in1}
      - {from: pump.y, to: mu.u}
      - {from: mu.y, to: accel.in1}
      - {from: accel.y, to: v.u}
    simulation: {t_end: 10, solver: rk4, dt: 2e-3, log: {rate: 100 Hz}}
    """


# -- cross-checks -------------------------------------------------------------------------


def test_rk4_small_step_and_tight_dopri5_agree_on_the_winch_servo():
    model = rastflow.load(WINCH)
    fixed = rastflow.simulate(model, t_end=2.0, solver="rk4", dt=2e-4)
    variable = rastflow.simulate(model, t_end=2.0, solver="dopri5", rtol=1e-9, atol=1e-9)
    assert np.array_equal(fixed.t_ns, variable.t_ns) and len(fixed.t) == 201
    assert fixed.names == variable.names
    # The fastest mode is the valve (2 pi 80 rad/s): RK4 at omega dt = 0.1 has a relative
    # local error ~ (omega dt)^5 / 120 ~ 1e-7 on that lightly excited mode, dopri5 is held
    # to rtol 1e-9; the signals agree to 1e-13 relative in practice. 1e-8 relative to each
    # signal's range.
    for name in fixed.names:
        a, b = fixed[name], variable[name]
        scale = max(np.max(np.abs(b)), 1e-12)
        assert np.max(np.abs(a - b)) <= 1e-8 * scale, name
    assert fixed["cable.y"][-1] == pytest.approx(2904.8066, abs=1e-3)  # not a trivial run


def test_rk4_dopri5_and_scipy_agree_on_a_van_der_pol_oscillator(files):
    from scipy.integrate import solve_ivp

    model = rastflow.load(files.write("vdp.yaml", VAN_DER_POL).path)
    fixed = rastflow.simulate(model)
    variable = rastflow.simulate(model, solver="dopri5", rtol=1e-10, atol=1e-12)
    ref = solve_ivp(lambda t, y: [y[1], (1.0 - y[0] ** 2) * y[1] - y[0]], (0.0, 10.0),
                    [2.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-13, t_eval=fixed.t)
    assert ref.success and np.array_equal(fixed.t_ns, variable.t_ns)
    # RK4 at dt = 2 ms over 10 s (about 1.5 cycles): observed 8e-11; dopri5 at rtol 1e-10:
    # observed 1e-11 (compiled) to 6e-9 (interpreted, which keeps larger steps between
    # the 100 Hz log ticks); DOP853 at 1e-13 is the reference. 1e-7 bounds both.
    for r in (fixed, variable):
        assert np.max(np.abs(r["x.y"] - ref.y[0])) < 1e-7
        assert np.max(np.abs(r["v.y"] - ref.y[1])) < 1e-7
    assert np.max(np.abs(fixed["x.y"])) > 2.0  # on the limit cycle (amplitude ~2.01)


# -- every registered solver name -------------------------------------------------------

#: name -> (fixed step?, error bound on x over 0.5 s). x0 = 0.1 m, omega = 10 rad/s.
EXPECTED = {
    # first order: global error ~ x0 * omega^2 * dt * t / 2 ~ 2.5e-3 (observed 1e-3)
    "euler": (True, 5e-3),
    "backward_euler": (True, 5e-3),
    # second order: ~ x0 * (omega dt)^2 * omega t / 12 ~ 4e-7 (observed 1e-6 at 1 s)
    "trbdf2": (True, 1e-5),
    # fourth order: ~ x0 * (omega dt)^4 * omega t / 120 ~ 4e-12 (observed 3e-11 at 1 s)
    "rk4": (True, 1e-9),
    # Heun at dt = 1 ms, second order: ~ x0 * (omega dt)^2 * omega t / 6 ~ 8e-6 at 0.5 s
    # (observed 4.9e-6)
    "heun": (True, 2e-5),
    # adaptive at rtol 1e-8 (heun_euler 1e-7, see RTOL; the mass states declare atol 1e-9):
    # the local errors of 100-16000 steps add up to 1e-9 .. 3e-8 observed; 1e-7 bounds
    # ~100 local errors of rtol * x0 * 100 (the error is measured against |x| << x0 too).
    "heun_euler": (False, 1e-7),
    "dopri5": (False, 1e-7),
    "ros34pw2": (False, 1e-7),
    "rosenbrock": (False, 1e-7),
    "stiff": (False, 1e-7),
    "lsoda": (False, 1e-7),
    "bdf": (False, 1e-7),
    "radau": (False, 1e-7),
    "rk45": (False, 1e-7),
}
#: rtol of the adaptive runs: 1e-8, but Heun-Euler (order 2) needs (1/rtol)^(1/2) steps,
#: 80000 per simulated second at 1e-8; at 1e-7 it takes 16000 steps for 0.5 s (error 5e-9).
RTOL = {"heun_euler": 1e-7}
#: a lower bound on the error of the low-order fixed-step methods: they must really be
#: the method the name says (RK4 at the same dt is 1e-11).
AT_LEAST = {"euler": 1e-4, "backward_euler": 1e-4, "trbdf2": 1e-8, "heun": 1e-7}


def test_every_registered_solver_has_an_expected_accuracy():
    assert set(EXPECTED) == set(SOLVERS)


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_every_solver_runs_the_mass_spring_damper_to_its_accuracy(name):
    fixed, bound = EXPECTED[name]
    model = rastflow.load(MSD)
    kw = {"dt": 1e-3} if fixed else {"rtol": RTOL.get(name, 1e-8), "atol": 1e-10}
    r = rastflow.simulate(model, solver=name, t_end=0.5, log_rate=100.0, **kw)
    assert len(r.t) == 51 and r.t[-1] == 0.5
    err = np.max(np.abs(r["mass.x"] - msd_analytic(r.t)))
    assert err < bound
    assert err > AT_LEAST.get(name, 0.0)
    stats = r.stats
    assert stats["steps"] > 0 and stats["rhs_evals"] >= stats["steps"]
    assert stats["rejected"] >= 0 and stats["events"] == 0
    if fixed:
        assert stats["steps"] == 500 and stats["rejected"] == 0
    if name == "rk4":
        assert stats["rhs_evals"] == 4 * stats["steps"]
    if name == "euler":
        assert stats["rhs_evals"] == stats["steps"]
    if name == "heun":          # fixed-step Heun: two evaluations a step, dt honoured
        assert stats["rhs_evals"] == 2 * stats["steps"]
    if name in ("backward_euler", "trbdf2", "ros34pw2", "rosenbrock", "stiff"):
        assert stats["jac_evals"] >= 1 and stats["lu_decomps"] >= 1


# -- solver statistics ----------------------------------------------------------------------

KICKED_LAG = """\
    # A fast lag kicked by a step: the step size grown over the quiet first half is far
    # too large after the kick, so the controller must reject steps.
    version: 1
    name: kicked_lag
    blocks:
      - {id: kick, type: step, params: {time: 25 ms, before: 0, after: 1}}
      - {id: lag, type: first_order_lag, params: {tau: 1 ms}}
    connections:
      - {from: kick.y, to: lag.u}
    simulation: {t_end: 0.05, solver: dopri5, rtol: 1e-8, atol: 1e-10, log: {rate: 1 kHz}}
    """


def test_rejected_steps_are_counted_with_their_evaluations(files, tmp_path):
    out = str(tmp_path / "kick.mcap")
    r = rastflow.simulate(rastflow.load(files.write("k.yaml", KICKED_LAG).path), out=out)
    t = r.t
    exact = np.where(t >= 0.025, 1.0 - np.exp(-(t - 0.025) / 1e-3), 0.0)
    assert np.max(np.abs(r["lag.y"] - exact)) < 1e-8  # rtol 1e-8 on a unit step response
    stats = r.stats
    assert stats["rejected"] > 0 and stats["steps"] > 0
    # Dormand-Prince is FSAL: every attempt, accepted or rejected, costs 6 new right-hand
    # side evaluations, plus the first one and restarts after the breakpoint.
    assert stats["rhs_evals"] >= 6 * (stats["steps"] + stats["rejected"]) + 1
    assert stats["jac_evals"] == stats["lu_decomps"] == stats["events"] == 0
    # The same counters land in the MCAP file on /_solver: through the run, growing, and
    # last at t_end.
    back = rastflow.read_mcap(out)
    records = back.aux["/_solver"]
    assert records[-1] == (50_000_000, stats) and len(records) > 1
    assert [t for t, _ in records] == sorted(t for t, _ in records)
    steps = [rec["steps"] for _, rec in records]
    assert steps == sorted(steps)
    assert back.status.stats == stats and back.status.state == "completed"


def test_solver_statistics_in_the_mcap_match_the_run(tmp_path):
    out = str(tmp_path / "msd.mcap")
    r = rastflow.simulate(rastflow.load(MSD), solver="rosenbrock", rtol=1e-6, t_end=1.0,
                          out=out)
    back = rastflow.read_mcap(out)
    t_ns, record = back.aux["/_solver"][-1]
    assert t_ns == 1_000_000_000 and record == r.stats
    assert all(isinstance(v, int) for v in record.values())
    assert record["steps"] > 0 and record["jac_evals"] >= 1 and record["lu_decomps"] >= 1
    assert record["rhs_evals"] >= record["steps"]


# -- solver selection ---------------------------------------------------------------------


def test_yaml_simulation_section_selects_the_solver_and_its_tolerance(files):
    with open(MSD, encoding="utf-8") as fh:
        blocks, _, simulation = fh.read().partition("\nsimulation:")
    assert "solver: rk4" in simulation  # the example's own choice, replaced below
    doc = files.write("msd_dopri5.yaml",
                      blocks + "\nsimulation: {solver: dopri5, rtol: 1e-6, t_end: 1 s}\n")
    from_yaml = rastflow.simulate(rastflow.load(doc.path))
    explicit = rastflow.simulate(rastflow.load(MSD), solver="dopri5", rtol=1e-6, t_end=1.0)
    tighter = rastflow.simulate(rastflow.load(MSD), solver="dopri5", rtol=1e-9, t_end=1.0)
    default = rastflow.simulate(rastflow.load(MSD), t_end=1.0)
    assert from_yaml.metadata["sim.solver"] == "dopri5"
    assert from_yaml.stats == explicit.stats
    assert np.array_equal(from_yaml.values, explicit.values)  # the same computation
    assert from_yaml.stats["steps"] < tighter.stats["steps"]  # rtol 1e-6 was applied
    assert default.stats["steps"] == 1000  # rk4 at dt = 1 ms otherwise
    # dopri5 at rtol 1e-6 on x0 = 0.1 m (the mass states declare atol 1e-9): ~1e-6 m.
    assert np.max(np.abs(from_yaml["mass.x"] - msd_analytic(from_yaml.t))) < 1e-5


def test_cli_solver_option_selects_the_solver(tmp_path):
    out = tmp_path / "msd.mcap"
    res = CliRunner().invoke(main, ["run", MSD, "-o", str(out), "--t-end", "1 s",
                                    "--solver", "dopri5", "--json"], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert summary["solver"] == "dopri5" and summary["status"] == "completed"
    back = rastflow.read_mcap(str(out))
    same = rastflow.simulate(rastflow.load(MSD), solver="dopri5", t_end=1.0)
    assert summary["stats"] == same.stats == back.aux["/_solver"][-1][1]
    assert np.array_equal(back.t_ns, same.t_ns) and np.array_equal(back.values, same.values)
    assert back.metadata["sim.solver"] == "dopri5"
    # Without --solver the diagram's rk4 at 1 ms runs.
    res = CliRunner().invoke(main, ["run", MSD, "-o", str(tmp_path / "rk4.mcap"), "--t-end",
                                    "1 s", "--json"], catch_exceptions=False)
    summary = json.loads(res.output)
    assert summary["solver"] == "rk4" and summary["stats"]["steps"] == 1000


# -- determinism ----------------------------------------------------------------------------

NOISY = """\
    version: 1
    name: noisy_lag
    blocks:
      - {id: noise, type: white_noise, params: {std: 0.5, period: 1 ms}}
      - {id: noise2, type: white_noise, params: {mean: 1, std: 0.1, period: 4 ms}}
      - {id: total, type: sum, params: {signs: "++"}}
      - {id: filt, type: first_order_lag, params: {tau: 5 ms}}
    connections:
      - {from: noise.y, to: total.in1}
      - {from: noise2.y, to: total.in2}
      - {from: total.y, to: filt.u}
    simulation: {t_end: 0.2, solver: rk4, dt: 1e-4, seed: 7, log: {rate: 1 kHz}}
    """


@pytest.mark.parametrize("solver", ["rk4", "dopri5"])
def test_same_seed_gives_bit_identical_mcap_signals(files, tmp_path, solver):
    model = rastflow.load(files.write("noisy.yaml", NOISY).path)
    paths = {name: str(tmp_path / f"{name}.mcap") for name in ("a", "b", "c")}
    rastflow.simulate(model, solver=solver, out=paths["a"])
    rastflow.simulate(model, solver=solver, out=paths["b"])
    rastflow.simulate(model, solver=solver, seed=8, out=paths["c"])
    a, b, c = (rastflow.read_mcap(p) for p in paths.values())
    assert a.names == b.names == c.names and len(a.t) == 201
    assert np.array_equal(a.t_ns, b.t_ns) and np.array_equal(a.values, b.values)
    for name in ("noise.y", "noise2.y", "filt.y"):
        assert not np.array_equal(a[name], c[name]), name
    # The two sources draw from independent streams, not one shared sequence.
    assert not np.array_equal(a["noise.y"][::4], (a["noise2.y"][::4] - 1.0) * 5.0)
    # Plausible draws: 200 samples of N(0, 0.5^2) have a sample std within 15 % of 0.5.
    assert np.std(a["noise.y"]) == pytest.approx(0.5, rel=0.15)
    assert a.metadata["sim.seed"] == "7" and c.metadata["sim.seed"] == "8"
