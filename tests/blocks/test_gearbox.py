"""The compliant gearbox (eq 15): hand values, the power balance, the backlash dead band."""

from __future__ import annotations

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.gearbox  # noqa: F401 - registers the block
from rastflow.blocks.gearbox import BACKLASH_CODES, Gearbox
from rastflow.errors import CompileError

ROUNDOFF = 1e-12  # relative: a few float operations


def _speeds(files, phi_dot, theta_dot, params="", initial="{twist: 0.002}",
            sim="{t_end: 10 ms, dt: 1 ms}"):
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: motor, type: constant, params: {{value: {phi_dot}, unit: rad/s}}}}
          - {{id: drum, type: constant, params: {{value: {theta_dot}, unit: rad/s}}}}
          - {{id: gear, type: gearbox, params: {{{params}}}, initial: {initial}}}
        connections:
          - {{from: motor.y, to: gear.phi_dot}}
          - {{from: drum.y, to: gear.theta_dot}}
        simulation: {sim}
    """)
    return rastflow.simulate(rastflow.load(doc.path))


def test_hand_computed_torques_and_powers(files):
    # twist 2 mrad, twist rate 10/5 - 1.5 = 0.5 rad/s, paper's k_g = 1e5, c_g = 50
    result = _speeds(files, 10.0, 1.5)
    m_g = 1e5 * 0.002 + 50.0 * 0.5                      # 225 N*m on the motor
    assert result["gear.M_g"][0] == pytest.approx(m_g, rel=ROUNDOFF)
    assert result["gear.M_drum"][0] == pytest.approx(5 * m_g, rel=ROUNDOFF)
    assert result["gear.power_in"][0] == pytest.approx(m_g * 10.0, rel=ROUNDOFF)
    assert result["gear.power_out"][0] == pytest.approx(5 * m_g * 1.5, rel=ROUNDOFF)
    assert result["gear.power_loss"][0] == pytest.approx(5 * 50.0 * 0.5**2, rel=ROUNDOFF)
    assert result["gear.energy"][0] == pytest.approx(0.5 * 5 * 1e5 * 0.002**2, rel=ROUNDOFF)
    # the twist integrates phi_dot/i - theta_dot (RK4 is exact on a linear twist)
    np.testing.assert_allclose(result["gear.twist"], 0.002 + 0.5 * result.t, rtol=0,
                               atol=1e-15)
    np.testing.assert_allclose(result["gear.M_g"], 1e5 * result["gear.twist"] + 25.0,
                               rtol=ROUNDOFF)


@pytest.mark.parametrize("backlash", list(BACKLASH_CODES))
def test_power_balance(backlash):
    # M_g phi_dot = M_drum theta_dot + dE/dt + loss, with dE/dt = dE/dtwist * twist rate
    # taken by a central difference (h = 1e-8 rad: truncation ~ h^2 E''' is negligible,
    # round-off ~ 1e-16 E / h ~ 1e-9 relative); loss >= 0 everywhere
    i, k_g, c_g, half, eps = 5.0, 1e5, 50.0, 0.002, 2e-4
    code = BACKLASH_CODES[backlash]
    rng = np.random.default_rng(1)
    h = 1e-8
    for _ in range(200):
        twist = rng.uniform(-0.006, 0.006)
        phi_dot, theta_dot = rng.uniform(-40, 40), rng.uniform(-8, 8)
        rate = phi_dot / i - theta_dot
        m_g, m_drum, _, p_in, p_out, loss, _ = Gearbox.output(
            twist, phi_dot, theta_dot, i, k_g, c_g, code, half, eps)
        e_plus = Gearbox.output(twist + h, phi_dot, theta_dot, i, k_g, c_g, code, half, eps)[6]
        e_minus = Gearbox.output(twist - h, phi_dot, theta_dot, i, k_g, c_g, code, half,
                                 eps)[6]
        stored_rate = (e_plus - e_minus) / (2 * h) * rate
        assert m_drum == pytest.approx(i * m_g, rel=ROUNDOFF)
        assert loss >= 0.0
        scale = abs(p_in) + abs(p_out) + 1.0
        assert p_in - p_out == pytest.approx(stored_rate + loss, abs=1e-6 * scale)


def test_linear_backlash_dead_band(files):
    # motor at 0.05 rad/s, drum held: the twist sweeps -10 mrad -> +10 mrad at 10 mrad/s
    # through a 10 mrad band (half-width 5 mrad)
    result = _speeds(files, 0.05, 0.0, params="backlash: linear, b: 10 mrad, c_g: 0",
                     initial="{twist: -10 mrad}",
                     sim="{t_end: 2 s, solver: dopri5, rtol: 1e-9, max_step: 10 ms, "
                         "log: {rate: 100 Hz}}")
    twist, torque = result["gear.twist"], result["gear.M_g"]
    np.testing.assert_allclose(twist, -0.01 + 0.01 * result.t, rtol=0, atol=1e-12)
    gap = np.abs(twist) < 0.005 - 1e-9
    assert np.all(torque[gap] == 0.0)            # no torque anywhere in the gap, exactly
    expected = 1e5 * (twist - np.sign(twist) * 0.005)
    np.testing.assert_allclose(torque[~gap], expected[~gap], rtol=0, atol=1e-4)
    events = [m["message"] for _, m in result.events if "event" in m["message"]]
    assert [e.split()[1] for e in events] == ["gear.separation", "gear.contact"]
    assert events[0].endswith("t = 0.5 s") and events[1].endswith("t = 1.5 s")


def test_linear_backlash_flanks_push_but_never_pull():
    # in contact (z = +1 mrad) but separating fast: k z + c rate = 100 - 50 * 4 < 0 -> 0
    code = BACKLASH_CODES["linear"]
    out = Gearbox.output(0.006, 0.0, 4.0, 5.0, 1e5, 50.0, code, 0.005, 1e-4)
    assert out[0] == 0.0
    # the same contact closing gives the full spring-damper torque
    out = Gearbox.output(0.006, 0.0, -1.0, 5.0, 1e5, 50.0, code, 0.005, 1e-4)
    assert out[0] == pytest.approx(100.0 + 50.0, rel=ROUNDOFF)


def test_smooth_backlash_approaches_the_dead_zone():
    code = BACKLASH_CODES["smooth"]
    eps, half = 1e-5, 0.005

    def torque(twist):
        return Gearbox.output(twist, 0.0, 0.0, 5.0, 1e5, 0.0, code, half, eps)[0]

    # the ramp (x + sqrt(x^2 + eps^2))/2 differs from max(x, 0) by eps^2 / (4|x|) at most
    # eps/2 at the corner: 1e5 N*m/rad * 5e-6 rad = 0.5 N*m
    assert abs(torque(0.0)) < 1e-12
    assert torque(0.002) == pytest.approx(0.0, abs=1e5 * eps**2 / (4 * 0.003))
    assert torque(0.008) == pytest.approx(1e5 * 0.003, abs=1e5 * eps**2 / (4 * 0.003))
    assert torque(-0.008) == pytest.approx(-1e5 * 0.003, abs=1e5 * eps**2 / (4 * 0.003))
    assert 0.0 < torque(half) <= 1e5 * eps / 2


def test_no_backlash_is_eq_15_for_either_sign():
    # without backlash the gear transmits both ways (no clamp): negative and "pulling"
    out = Gearbox.output(-0.001, 0.0, 4.0, 5.0, 1e5, 50.0, BACKLASH_CODES["none"], 0.0, 1e-4)
    assert out[0] == pytest.approx(-100.0 - 200.0, rel=ROUNDOFF)


@pytest.mark.parametrize(("param", "value", "word"), [
    ("i", "-5", "positive"),
    ("k_g", "-1e5 N*m/rad", "negative"),
    ("backlash", "loose", "one of"),
])
def test_bad_parameter_is_one_located_line(files, param, value, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: g, type: gearbox, params: {{{param}: {value}}}}}\n")
    with raises_at(CompileError, doc.at(value), "`g`", "(gearbox)", f"`{param}`", word):
        rastflow.load(doc.path)


def test_backlash_without_a_width_is_refused(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n"
                                "  - {id: g, type: gearbox, params: {backlash: smooth}}\n")
    with raises_at(CompileError, doc.at("{id: g"), "`g`", "`b`", "positive"):
        rastflow.load(doc.path)
