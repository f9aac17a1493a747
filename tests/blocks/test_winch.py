"""The winch drum (eq 16) with each Coulomb friction form: slip, standstill, stopping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.winch  # noqa: F401 - registers the block
from rastflow.errors import CompileError

# paper set (physics.md §2): I_w = 1.5 kg m^2, R_w = 0.15 m, M_w = 15 + 0.004 F R_w N m
I_W, R_W = 1.5, 0.15


def _drum(files, torque, tension, params, initial="{}", t_end="0.5 s", solver="dopri5"):
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: m, type: constant, params: {{value: {torque}, unit: "N*m"}}}}
          - {{id: f, type: constant, params: {{value: {tension}, unit: N}}}}
          - {{id: drum, type: winch_drum, params: {{{params}}}, initial: {initial}}}
        connections:
          - {{from: m.y, to: drum.M_drum}}
          - {{from: f.y, to: drum.tension}}
        simulation: {{t_end: {t_end}, solver: {solver}, dt: 1 ms, rtol: 1e-10,
                      max_step: 5 ms, log: {{rate: 100 Hz}}}}
    """)
    return rastflow.simulate(rastflow.load(doc.path))


def _events(result):
    return [m["message"].split()[1] for _, m in result.events
            if m["message"].startswith("event")]


@pytest.mark.parametrize("solver", ["dopri5", "rk4"])
def test_slipping_drum_hand_computed(files, solver):
    # exact sign friction: M_w = 15 + 0.004 * 500 * 0.15 = 15.3 N m, net torque
    # 100 - 500 * 0.15 - 15.3 = 9.7 N m, so theta'' = 9.7 / 1.5 exactly (constant:
    # both solvers integrate it to round-off)
    result = _drum(files, 100, 500, "friction: sign, c_w: 0", initial="{slip: 1}",
                   solver=solver)
    accel = (100 - 500 * R_W - (15 + 0.004 * 500 * R_W)) / I_W
    t = result.t
    np.testing.assert_allclose(result["drum.theta_dot"], accel * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["drum.theta"], 0.5 * accel * t**2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result["drum.v_reel"], R_W * accel * t, rtol=0, atol=1e-12)
    assert np.all(result["drum.slip"] == 1.0)


def test_stuck_drum_under_a_drive_beyond_breakaway_at_t0(files):
    result = _drum(files, 100, 500, "friction: sign, c_w: 0")
    assert result["drum.theta_dot"][-1] > 0.0


def test_viscous_terminal_speed(files):
    # tanh friction far from zero speed (tanh = 1 to 1e-30): c_w theta' + M_w = M - F R_w
    # -> theta' = (100 - 30 - 15.12) / 5 = 10.976 rad/s; the time constant I_w/c_w is
    # 0.3 s, so after 6 s the transient is e^-20 = 2e-9 of 11 rad/s
    result = _drum(files, 100, 200, "", t_end="6 s")
    expected = (100 - 200 * R_W - (15 + 0.004 * 200 * R_W)) / 5.0
    assert result["drum.theta_dot"][-1] == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("friction", ["sign", "karnopp"])
def test_drum_below_breakaway_stays_at_rest(files, friction):
    # 10 N m against 15 N m of Coulomb friction: stick forms hold the drum exactly still
    result = _drum(files, 10, 0, f"friction: {friction}, c_w: 0")
    assert np.all(result["drum.theta_dot"] == 0.0)
    assert np.all(result["drum.theta"] == 0.0)
    assert np.all(result["drum.slip"] == 0.0)


def test_tanh_drum_below_breakaway_creeps(files):
    # the smooth form cannot stick: M_w tanh(v / v_eps) = 10 gives the creep speed
    # v = 0.1 atanh(10/15) = 0.0805 rad/s. Linearised decay rate (M_w / v_eps)(1 - (2/3)^2)
    # / I_w = 55.6 1/s, so at 0.5 s the transient is e^-28 of the speed.
    result = _drum(files, 10, 0, "friction: tanh, c_w: 0")
    assert result["drum.theta_dot"][-1] == pytest.approx(0.1 * math.atanh(10 / 15), rel=1e-8)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_sign_friction_stops_and_sticks(files, direction):
    # coasting at 2 rad/s against 15 N m: |theta''| = 10 rad/s^2, stop at 0.2 s, then stuck
    # for good (no drive); the stop is located (rtol 1e-10, smooth between events) and
    # lands on exactly 0
    result = _drum(files, 0, 0, "friction: sign, c_w: 0",
                   initial=f"{{theta_dot: {2 * direction}, slip: {direction}}}")
    t, speed = result.t, result["drum.theta_dot"]
    moving = t < 0.2 - 1e-9
    stuck = t > 0.2 + 1e-9      # the log tick at 0.2 s itself may precede the located stop
    np.testing.assert_allclose(speed[moving], direction * (2.0 - 10.0 * t[moving]), rtol=0,
                               atol=1e-10)
    assert np.all(speed[stuck] == 0.0)
    np.testing.assert_allclose(result["drum.theta"][~moving], 0.2 * direction, rtol=0,
                               atol=1e-10)
    assert np.all(result["drum.slip"][stuck] == 0.0)
    assert _events(result) == ["drum.stop"]


def test_sign_friction_moving_start_without_a_mode(files):
    # the same coast without `slip`: the drum slips the way it moves and `resync` sets the
    # mode at the stop. That step has friction flipping inside it, so the stop is located
    # to about the theta_dot tolerance (1e-6 rad/s), i.e. ~1e-7 s at 10 rad/s^2.
    result = _drum(files, 0, 0, "friction: sign, c_w: 0", initial="{theta_dot: 2}")
    t, speed = result.t, result["drum.theta_dot"]
    moving = t < 0.2 - 1e-3
    np.testing.assert_allclose(speed[moving], 2.0 - 10.0 * t[moving], rtol=0, atol=1e-6)
    assert np.all(speed[t > 0.2 + 1e-3] == 0.0)
    assert _events(result) == ["drum.resync"]


def test_sign_friction_reverses_through_zero(files):
    # coasting in reverse at -1 rad/s under +30 N m (beyond breakaway): theta'' =
    # (30 + 15)/1.5 = 30 rad/s^2 until the stop at 1/30 s, then (30 - 15)/1.5 = 10 rad/s^2
    result = _drum(files, 30, 0, "friction: sign, c_w: 0",
                   initial="{theta_dot: -1, slip: -1}")
    t, speed = result.t, result["drum.theta_dot"]
    t_stop = 1.0 / 30.0
    expected = np.where(t < t_stop, -1.0 + 30.0 * t, 10.0 * (t - t_stop))
    np.testing.assert_allclose(speed, expected, rtol=0, atol=1e-9)
    assert _events(result) == ["drum.stop"]


def test_sign_friction_breaks_away_when_the_drive_grows(files):
    # a ramp of drive torque 100 N m/s from rest: breakaway at 15 N m (t = 0.15 s), then
    # theta'' = (100 t - 15) / 1.5, i.e. theta' = (50 t^2 - 15 t + 1.125) / 1.5 after it
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: m, type: ramp, params: {slope: 100, unit: "N*m"}}
          - {id: f, type: constant, params: {value: 0, unit: N}}
          - {id: drum, type: winch_drum, params: {friction: sign, c_w: 0}}
        connections:
          - {from: m.y, to: drum.M_drum}
          - {from: f.y, to: drum.tension}
        simulation: {t_end: 0.4 s, solver: dopri5, rtol: 1e-10, max_step: 5 ms,
                     log: {rate: 100 Hz}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    t, speed = result.t, result["drum.theta_dot"]
    assert np.all(speed[t <= 0.15] == 0.0)
    late = t > 0.15
    np.testing.assert_allclose(speed[late], (50 * t[late]**2 - 15 * t[late] + 1.125) / I_W,
                               rtol=0, atol=1e-9)
    assert _events(result) == ["drum.breakaway"]


@pytest.mark.parametrize(("param", "value", "word"), [
    ("I_w", "0 kg*m^2", "positive"),
    ("breakaway_ratio", "0.5", "at least 1"),
    ("friction", "stribeck", "one of"),
    ("v_eps", "-0.1 rad/s", "positive"),
])
def test_bad_parameter_is_one_located_line(files, param, value, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: w, type: winch_drum, params: {{{param}: {value}}}}}\n")
    with raises_at(CompileError, doc.at(value), "`w`", "(winch_drum)", f"`{param}`", word):
        rastflow.load(doc.path)
