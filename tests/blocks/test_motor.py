"""VariableMotor (paper eqs 13-14): torque, flow and power, energy balance, stick/slip.

Kernel values are compared at round-off level (rel 1e-12: a few float operations).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.motor  # noqa: F401 - registers the block type
from rastflow.blocks.motor import VariableMotor as Motor
from rastflow.errors import CompileError
from rastflow.numerics import FRICTION_KARNOPP

P = Motor.Params()
ROUNDOFF = 1e-12


def _run(files, text):
    doc = files.write("d.yaml", text)
    return rastflow.simulate(rastflow.load(doc.path))


def test_full_displacement_torque_is_820_Nm_at_206_bar(files):
    # 250 cc/rev = 3.979e-5 m^3/rad; times 206 bar = 819.7 N m (physics.md's A4VSO-250 row)
    result = _run(files, """
        version: 1
        blocks:
          - {id: motor, type: variable_motor, params: {V_phi: 250 cc/rev}}
          - {id: alpha, type: constant, params: {value: 1.0}}
          - {id: p_s, type: constant, params: {value: 208 bar, unit: Pa}}
          - {id: load, type: constant, params: {value: 0, unit: N*m}}
        connections:
          - {from: alpha.y, to: motor.alpha}
          - {from: p_s.y, to: motor.p_s}
          - {from: load.y, to: motor.M_g}
        simulation: {t_end: 1 ms, solver: lsoda, log: {rate: 1 kHz}}
    """)
    expected = 250e-6 / (2.0 * math.pi) * 206e5
    assert expected == pytest.approx(819.65, abs=0.005)
    assert result["motor.torque"][0] == pytest.approx(expected, rel=ROUNDOFF)


def test_flow_and_power_signs_and_ideal_power_balance():
    # motoring (alpha, omega > 0) draws flow; paying out against the torque pumps it back.
    # The hydraulic power (p_s - p0) q_m equals torque * speed: the motor is loss-free apart
    # from its friction.
    for alpha, omega in ((0.4, 150.0), (0.4, -150.0), (-0.7, -20.0), (0.0, 100.0)):
        _, _, q_m, torque, power = Motor.output(1.0, omega, alpha, 207e5, P.V_phi, P.p0)
        assert q_m == pytest.approx(P.V_phi * alpha * omega, rel=ROUNDOFF)
        assert math.copysign(1.0, q_m) == math.copysign(1.0, alpha * omega) or q_m == 0.0
        assert power == pytest.approx(torque * omega, rel=ROUNDOFF, abs=1e-12)


def test_energy_balance_of_a_spin_up(files):
    # alpha 0.3 at 207 bar against a constant 100 N m load, from rest: the hydraulic energy
    # taken equals the kinetic energy plus the work on the load plus viscous and Coulomb
    # losses (trapezoids on 10 kHz logs).
    result = _run(files, """
        version: 1
        blocks:
          - {id: motor, type: variable_motor}
          - {id: alpha, type: constant, params: {value: 0.3}}
          - {id: p_s, type: constant, params: {value: 207 bar, unit: Pa}}
          - {id: load, type: constant, params: {value: 100, unit: N*m}}
        connections:
          - {from: alpha.y, to: motor.alpha}
          - {from: p_s.y, to: motor.p_s}
          - {from: load.y, to: motor.M_g}
        simulation: {t_end: 0.3 s, solver: lsoda, rtol: 1e-9, log: {rate: 10 kHz}}
    """)
    t, omega, phi = result.t, result["motor.omega"], result["motor.phi"]
    hydraulic = np.trapezoid(result["motor.power"], t)
    kinetic = 0.5 * P.I_m * omega[-1] ** 2
    load = 100.0 * phi[-1]
    losses = np.trapezoid(P.c_m * omega ** 2 + P.M_m * np.tanh(omega / P.v_eps) * omega, t)
    assert omega[-1] > 300.0  # well spun up: every term matters
    # 10 kHz trapezoids on a smooth spin-up: error ~h^2/12 * curvature, ~1e-7 relative
    assert kinetic + load + losses == pytest.approx(hydraulic, rel=1e-6)


def test_sign_friction_holds_until_breakaway(files):
    # No hydraulic torque, a load torque ramping -10 N m/s: the drive 10 t exceeds the
    # breakaway torque 1.2 * 2.5 = 3 N m at t = 0.3 s exactly; until then the shaft holds.
    result = _run(files, """
        version: 1
        blocks:
          - {id: motor, type: variable_motor, params: {friction: sign, breakaway_ratio: 1.2}}
          - {id: alpha, type: constant, params: {value: 0.0}}
          - {id: p_s, type: constant, params: {value: 207 bar, unit: Pa}}
          - {id: load, type: ramp, params: {slope: -10, unit: N*m}}
        connections:
          - {from: alpha.y, to: motor.alpha}
          - {from: p_s.y, to: motor.p_s}
          - {from: load.y, to: motor.M_g}
        simulation: {t_end: 0.4 s, solver: lsoda, rtol: 1e-9, log: {rate: 1 kHz}}
    """)
    t, omega = result.t, result["motor.omega"]
    assert np.all(omega[t < 0.3 - 1e-9] == 0.0) and np.all(result["motor.phi"][t < 0.3] == 0.0)
    # slipping from 0.3 s: I w' + c w = 10 t - 2.5 (friction +M_m), w(0.3) = 0, whose
    # solution is the ramp response w_p(t) = (10 t - 2.5)/c - 10 I/c^2 minus its value at
    # 0.3 s decaying with tau = I/c
    c, tau = P.c_m, P.I_m / P.c_m
    w_p = (10.0 * t - P.M_m) / c - 10.0 * P.I_m / c ** 2
    w_p3 = (10.0 * 0.3 - P.M_m) / c - 10.0 * P.I_m / c ** 2
    exact = np.where(t >= 0.3, w_p - w_p3 * np.exp(-(t - 0.3) / tau), 0.0)
    # LSODA at rtol 1e-9, with the omega atol 1e-6 rad/s of the block
    np.testing.assert_allclose(omega, exact, rtol=1e-6, atol=1e-5)
    assert result.stats["events"] == 1


def test_karnopp_stick_band_balances_the_drive():
    # inside |omega| < v_eps and below breakaway the friction cancels the drive exactly
    _, accel = Motor.derivative(0.1, 1.0, 0.0, 207e5, -2.0, P.V_phi, P.I_m, P.c_m, P.M_m,
                                FRICTION_KARNOPP, P.v_eps, 1.0, P.p0)
    assert accel == 0.0
    _, accel = Motor.derivative(0.1, 1.0, 0.0, 207e5, -4.0, P.V_phi, P.I_m, P.c_m, P.M_m,
                                FRICTION_KARNOPP, P.v_eps, 1.0, P.p0)
    assert accel == pytest.approx((4.0 - 0.01 - 2.5) / P.I_m, rel=ROUNDOFF)


@pytest.mark.parametrize(("value", "word", "field"), [
    ("{I_m: 0 kg*m^2}", "positive", "I_m"),
    ("{V_phi: 250 cc}", "[angle]", "V_phi"),   # a displacement is per revolution
    ("{friction: stiction}", "tanh, sign, karnopp", "friction"),
])
def test_bad_parameter_is_one_located_line(files, value, word, field):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: b, type: variable_motor, params: {value}}}\n")
    needle = value.strip("{}").split(":")[1].strip()
    with raises_at(rastflow.RastflowError, doc.at(needle), "`b`", f"`{field}`", word):
        rastflow.load(doc.path)


def test_compile_error_type_for_a_bad_value(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n"
                                "  - {id: b, type: variable_motor, params: {M_m: -1}}\n")
    with raises_at(CompileError, doc.at("-1"), "`b`", "`M_m`", "negative"):
        rastflow.load(doc.path)
