"""Loop 5: torque request -> swash reference -> servo command, with both clips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.controllers.swash  # noqa: F401 - registers the block
from rastflow.controllers.swash import SwashPositionLoop
from rastflow.errors import CompileError

# physics.md: V_phi = 250 cc/rev, p0 = 2 bar, x2max = 25 mm, K_x = 10
V_PHI = 250e-6 / (2 * math.pi)
P = SwashPositionLoop.Params()


def _loop(t_req, p_s, x2):
    return SwashPositionLoop.output(t_req, p_s, x2, P.V_phi, P.p0, P.dp_min, P.x2max, P.K_x)


def test_hand_computed_in_literature_units(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: torque, type: constant, params: {value: 400, unit: "N*m"}}
          - {id: supply, type: constant, params: {value: 3000 psi, unit: Pa}}
          - {id: stroke, type: constant, params: {value: 10 mm, unit: m}}
          - {id: loop, type: swash_position_loop, params: {V_phi: 250 cc/rev, p0: 2 bar}}
        connections:
          - {from: torque.y, to: loop.T_req}
          - {from: supply.y, to: loop.p_s}
          - {from: stroke.y, to: loop.x2}
        simulation: {t_end: 1 ms, dt: 1 ms}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    alpha = 400 / (V_PHI * (3000 * 6894.757293168 - 2e5))      # 0.4947
    assert result["loop.alpha_ref"][0] == pytest.approx(alpha, rel=1e-9)
    assert result["loop.u"][0] == pytest.approx(10 * (alpha - 0.4), rel=1e-9)   # 0.947
    assert result["loop.saturated"][0] == 0.0


def test_torque_beyond_the_motor_saturates_the_reference():
    # 1000 N m at 205 bar asks for alpha = 1.23: clipped to 1 and flagged for anti-windup;
    # with the swash at 0 the position command 10 * 1 is clipped to 1 too
    assert _loop(1000.0, 207e5, 0.0) == (1.0, 1.0, 1.0)
    assert _loop(-1000.0, 207e5, 0.0) == (-1.0, -1.0, -1.0)
    # the servo command clips on its own when the reference does not: alpha 0.49, x2 = -x2max
    u, alpha, flag = _loop(400.0, 207e5, -0.025)
    assert (u, flag) == (1.0, 0.0) and 0.0 < alpha < 1.0


def test_unpressurised_supply_asks_for_full_stroke_without_dividing_by_zero():
    for p_s in (2e5, 0.0, -1e5):   # at, below and far below tank pressure
        assert _loop(10.0, p_s, 0.0)[1] == 1.0      # 10 / (V_phi * 1 bar) = 2.5 -> 1
        assert _loop(0.0, p_s, 0.0) == (0.0, 0.0, 0.0)


def test_discrete_loop_holds_its_command(files):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: torque, type: ramp, params: {slope: 1000, unit: "N*m"}}
          - {id: supply, type: constant, params: {value: 207 bar, unit: Pa}}
          - {id: stroke, type: constant, params: {value: 0, unit: m}}
          - {id: loop, type: swash_position_loop, params: {period: 2 ms, K_x: 1}}
        connections:
          - {from: torque.y, to: loop.T_req}
          - {from: supply.y, to: loop.p_s}
          - {from: stroke.y, to: loop.x2}
        simulation: {t_end: 10 ms, dt: 1 ms}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    held_t = 2e-3 * np.floor(result.t / 2e-3 + 1e-9)       # the last sample hit
    expected = 1000 * held_t / (V_PHI * 205e5)
    np.testing.assert_allclose(result["loop.alpha_ref"], expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(("param", "value", "word"), [
    ("V_phi", "250 cc", "dimension"),
    ("x2max", "0 m", "positive"),
    ("dp_min", "0 Pa", "positive"),
])
def test_bad_parameter_is_one_located_line(files, param, value, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n  - {{id: b, type: swash_position_loop, "
                                f"params: {{{param}: {value}}}}}\n")
    with raises_at(CompileError, doc.at(value), "`b`", f"`{param}`", word):
        rastflow.load(doc.path)
