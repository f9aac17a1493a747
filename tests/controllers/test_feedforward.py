"""Loops 3 and 4: speed feed-forward and the filtered-derivative acceleration feed-forward."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.controllers.feedforward  # noqa: F401 - registers the blocks
from rastflow.errors import CompileError

# physics.md §2 and §4: I_m = 0.06, I_w = 1.5, c_m = 0.1, c_w = 5, i = 5, k_v = 1, k_a = 0.3
INERTIA = 0.06 + 1.5 / 25.0     # 0.12 kg m^2 on the motor shaft
VISCOUS = 0.1 + 5.0 / 25.0      # 0.3 N m s/rad


def _run(files, source, block, sim):
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {source}
          - {block}
        connections:
          - {{from: speed.y, to: ff.phi_dot}}
        simulation: {sim}
    """)
    return rastflow.simulate(rastflow.load(doc.path))


def test_speed_feedforward_hand_computed(files):
    result = _run(files, "{id: speed, type: constant, params: {value: 1750 rpm, unit: rad/s}}",
                  "{id: ff, type: speed_feedforward}", "{t_end: 2 ms, dt: 1 ms}")
    omega = 1750 * 2 * math.pi / 60
    np.testing.assert_allclose(result["ff.T_v"], VISCOUS * omega, rtol=1e-12)  # 55.0 N m


_RAMP = "{id: speed, type: ramp, params: {slope: 50, unit: rad/s}}"  # 50 rad/s^2


def test_continuous_filtered_derivative_of_a_ramp(files):
    # s/(tau s + 1) of 50 t is 50 (1 - exp(-t/tau)); RK4 at dt = tau/20 carries ~1e-8
    result = _run(files, _RAMP, "{id: ff, type: acceleration_feedforward}",
                  "{t_end: 40 ms, dt: 0.1 ms}")
    t = result.t
    np.testing.assert_allclose(result["ff.phi_ddot"], 50 * (1 - np.exp(-t / 2e-3)), rtol=0,
                               atol=1e-6)
    # converged to the slope after 20 tau: T_a = 0.3 * 0.12 * 50 = 1.8 N m
    assert result["ff.phi_ddot"][-1] == pytest.approx(50.0, rel=1e-8)
    assert result["ff.T_a"][-1] == pytest.approx(0.3 * INERTIA * 50.0, rel=1e-8)


def test_discrete_filtered_derivative_of_a_ramp(files):
    # backward Euler at T = 0.5 ms: d[k] = (u[k] - z[k-1]) / (tau + T) with
    # z[k] = (tau z[k-1] + T u[k]) / (tau + T). By hand: u = 0, 0.025, 0.05 rad/s at k = 0..2
    # gives d = 0, 0.025/0.0025 = 10, (0.05 - 0.005)/0.0025 = 18; it converges to the slope
    # geometrically (ratio tau/(tau + T) = 0.8 per sample) and holds between samples
    result = _run(files, _RAMP, "{id: ff, type: acceleration_feedforward, params: "
                                "{period: 0.5 ms}}",
                  "{t_end: 40 ms, dt: 0.25 ms, log: {rate: 4 kHz}}")
    d = result["ff.phi_ddot"]
    np.testing.assert_allclose(d[:6], [0.0, 0.0, 10.0, 10.0, 18.0, 18.0], rtol=0, atol=1e-12)
    expected = 50.0 * (1 - 0.8 ** np.arange(0, 81))      # closed form of the recursion
    np.testing.assert_allclose(d[::2], expected, rtol=0, atol=1e-9)
    assert d[-1] == pytest.approx(50.0, rel=1e-6)         # 0.8^80 = 2e-8


def test_discrete_and_continuous_estimates_agree_to_order_t(files):
    # on a smooth speed, the backward-Euler estimate lags the continuous one by about T/2
    sine = "{id: speed, type: sine, params: {amplitude: 10, frequency: 5 Hz, unit: rad/s}}"
    runs = {}
    for period in ("0", "1 ms", "0.5 ms"):
        runs[period] = _run(files, sine, f"{{id: ff, type: acceleration_feedforward, params: "
                                         f"{{period: {period}}}}}",
                            "{t_end: 0.4 s, dt: 0.25 ms, log: {rate: 1 kHz}}")["ff.phi_ddot"]
    late = slice(100, None)    # past the start-up transient of the lag
    err_1 = np.max(np.abs(runs["1 ms"][late] - runs["0"][late]))
    err_05 = np.max(np.abs(runs["0.5 ms"][late] - runs["0"][late]))
    # amplitude of the acceleration 10 * 2 pi 5 = 314 rad/s^2; the error is O(T)
    assert err_1 / err_05 == pytest.approx(2.0, rel=0.15)
    assert err_05 < 0.05 * 314


@pytest.mark.parametrize(("block", "param", "value", "word"), [
    ("acceleration_feedforward", "tau_a", "0 s", "positive"),
    ("acceleration_feedforward", "I_m", "-0.06 kg*m^2", "negative"),
    ("speed_feedforward", "i", "0", "positive"),
])
def test_bad_parameter_is_one_located_line(files, block, param, value, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: b, type: {block}, params: {{{param}: {value}}}}}\n")
    with raises_at(CompileError, doc.at(value), "`b`", f"({block})", f"`{param}`", word):
        rastflow.load(doc.path)
