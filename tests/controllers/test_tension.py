"""Tension loops 1 and 2: forward torque, PI with anti-windup, continuous vs discrete."""

from __future__ import annotations

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.controllers.tension  # noqa: F401 - registers the blocks
from rastflow.errors import CompileError

LEVER = 0.15 / 5.0  # R_w / i of the paper set (physics.md §2)


def _run(files, blocks, connections, sim="{t_end: 0.2 s, dt: 1 ms}"):
    doc = files.write("d.yaml", "version: 1\nblocks:\n" + blocks + "connections:\n"
                      + connections + f"simulation: {sim}\n")
    return rastflow.simulate(rastflow.load(doc.path))


def test_tension_forward_hand_computed(files):
    result = _run(files, "  - {id: set, type: constant, params: {value: 850 lbf, unit: N}}\n"
                         "  - {id: ff, type: tension_forward}\n",
                  "  - {from: set.y, to: ff.F_set}\n", sim="{t_end: 2 ms, dt: 1 ms}")
    # 850 lbf = 3781.0 N, times 0.15 m / 5
    np.testing.assert_allclose(result["ff.T_ff"], 850 * 4.4482216152605 * LEVER, rtol=1e-12)


_PI = ("  - {id: set, type: constant, params: {value: 1000, unit: N}}\n"
       "  - {id: meas, type: step, params: {time: 0.5 s, before: 900, after: 1100, unit: N}}\n")
_PI_WIRES = "  - {from: set.y, to: pi.F_set}\n  - {from: meas.y, to: pi.F_m}\n"


def test_tension_pi_hand_computed(files):
    # e = 100 N: T = 0.03 (0.2 * 100 + 5 * 100 t) = 0.6 + 15 t (RK4 exact on a linear I)
    result = _run(files, _PI + "  - {id: pi, type: tension_pi}\n", _PI_WIRES,
                  sim="{t_end: 0.4 s, dt: 1 ms}")
    np.testing.assert_allclose(result["pi.T_pi"], 0.6 + 15.0 * result.t, rtol=0, atol=1e-12)
    assert np.all(result["pi.e"] == 100.0)


@pytest.mark.parametrize("period", ["0", "1 ms"])
def test_tension_pi_anti_windup(files, period):
    # T_max = 1 N m is reached when 0.03 (20 + 5 I) = 1, i.e. I = 8/3 N s at t = 2/75 s.
    # The integral then holds, so when the error flips to -100 N at 0.5 s the output leaves
    # the limit at once: T = 0.03 (-20 + 5 (8/3 - 100 (t - 0.5))). A wound-up integral
    # (I = 50 N s by then) would keep it pinned at 1 N m for another 0.47 s.
    result = _run(files, _PI + f"  - {{id: pi, type: tension_pi, params: {{T_max: 1, "
                               f"period: {period}}}}}\n", _PI_WIRES,
                  sim="{t_end: 0.6 s, dt: 1 ms}")
    t, torque = result.t, result["pi.T_pi"]
    assert np.all(torque[(t > 0.03) & (t < 0.5)] == 1.0)
    after = t >= 0.5
    expected = LEVER * (-20.0 + 5.0 * (8.0 / 3.0 - 100.0 * (t[after] - 0.5)))
    # continuous: RK4 integrates the switched rate exactly except on the step that reaches
    # the limit (a 1 ms step of the 100 N/s rate overshoots by at most 0.1 N s, and the held
    # rate stops it there): |dT| <= 0.03 * 5 * 0.1 = 0.015 N m; discrete: forward Euler on
    # the 1 ms grid overshoots by the same bound
    np.testing.assert_allclose(torque[after], expected, rtol=0, atol=0.016)
    assert torque[after][0] < 0.0


def test_tension_pi_external_saturation_holds_the_integral(files):
    # `saturated` = +1 with a positive error: only the proportional part remains,
    # T = 0.03 * 0.2 * 100 = 0.6 N m; -1 with the same error lets it integrate
    blocks = ("  - {id: set, type: constant, params: {value: 1000, unit: N}}\n"
              "  - {id: meas, type: constant, params: {value: 900, unit: N}}\n"
              "  - {id: high, type: constant, params: {value: 1}}\n"
              "  - {id: low, type: constant, params: {value: -1}}\n"
              "  - {id: held, type: tension_pi, params: {windup_input: true}}\n"
              "  - {id: free, type: tension_pi, params: {windup_input: true}}\n")
    wires = ("  - {from: set.y, to: [held.F_set, free.F_set]}\n"
             "  - {from: meas.y, to: [held.F_m, free.F_m]}\n"
             "  - {from: high.y, to: held.saturated}\n  - {from: low.y, to: free.saturated}\n")
    result = _run(files, blocks, wires)
    assert np.all(result["held.T_pi"] == pytest.approx(0.6, rel=1e-12))
    np.testing.assert_allclose(result["free.T_pi"], 0.6 + 15.0 * result.t, rtol=0, atol=1e-12)


def _closed_loop(files, period, dt="0.125 ms"):
    # TensionPI on a first-order plant: the torque acts through a 20 ms lag and the lever
    # i / R_w, F = (1 / 0.03) lag(T_pi); with K_p = 1, K_i = 50 the loop settles in ~0.1 s
    blocks = ("  - {id: set, type: step, params: {time: 0, before: 0, after: 1000, unit: N}}\n"
              f"  - {{id: pi, type: tension_pi, params: {{K_p: 1, K_i: 50, period: {period}}}}}\n"
              "  - {id: lag, type: first_order_lag, params: {tau: 20 ms}}\n"
              f"  - {{id: plant, type: gain, params: {{k: {1 / LEVER!r}, unit: N}}}}\n")
    wires = ("  - {from: set.y, to: pi.F_set}\n  - {from: plant.y, to: pi.F_m}\n"
             "  - {from: pi.T_pi, to: lag.u}\n  - {from: lag.y, to: plant.u}\n")
    return _run(files, blocks, wires, sim=f"{{t_end: 0.3 s, dt: {dt}, log: {{rate: 1 kHz}}}}")


def test_discrete_pi_converges_to_the_continuous_one_at_order_one(files):
    reference = _closed_loop(files, "0")["plant.y"]
    errors = [np.max(np.abs(_closed_loop(files, period)["plant.y"] - reference))
              for period in ("2 ms", "1 ms", "0.5 ms")]
    # sample-and-hold delays the command by T/2 on average: the error is O(T), so halving
    # T halves it (measured 14.3, 6.9, 3.4 N: ratios 2.05, 2.03; allowed 2 within 10 %)
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.1)
    assert errors[1] / errors[2] == pytest.approx(2.0, rel=0.1)
    # at 2 kHz the two agree to 0.34 % of the 1000 N step (bound 0.5 %)
    assert errors[2] < 5.0


@pytest.mark.parametrize(("block", "params", "needle", "word"), [
    ("tension_pi", "{T_min: 5, T_max: 1}", "1}", "`T_max`"),
    ("tension_pi", "{period: -1 ms}", "-1 ms", "negative"),
    ("tension_forward", "{R_w: 0 m}", "0 m", "positive"),
    ("tension_pi", "{windup_input: 1}", "1}", "true or false"),
])
def test_bad_parameter_is_one_located_line(files, block, params, needle, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: b, type: {block}, params: {params}}}\n")
    with raises_at(CompileError, doc.at(needle), "`b`", f"({block})", word):
        rastflow.load(doc.path)
