"""FixedMotor (physics.md §7): torque with eta_hm motoring and 1/eta_hm driven, flow with
leakage, losses never negative, stick/slip with the load-dependent Coulomb part.

Kernel values are compared at round-off level (rel 1e-12: a few float operations).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.fixed_motor  # noqa: F401 - registers the block type
from rastflow.blocks.fixed_motor import FixedMotor
from rastflow.errors import CompileError, UnitError
from rastflow.numerics import FRICTION_SIGN, FRICTION_TANH

P = FixedMotor.Params()
D_M = 250e-6 / (2.0 * math.pi)   # 3.979e-5 m^3/rad
ROUNDOFF = 1e-12


def _out(omega, p_a, p_b, code=FRICTION_TANH):
    return FixedMotor.output(0.0, omega, p_a, p_b, P.D_m, P.eta_hm, P.k_lm, P.v_eps, code)


def test_torque_motoring_and_driven_hand_computed():
    # 200 bar across 250 cc/rev: ideal 795.77 N m; motoring x 0.95 = 755.98 N m, driven
    # (paying out, the load turns the motor against the pressure) / 0.95 = 837.66 N m.
    # At 100 rad/s tanh(100 / 0.5) is 1 to double precision.
    ideal = D_M * 200e5
    assert ideal == pytest.approx(795.775, abs=1e-3)
    assert _out(100.0, 220e5, 20e5)[3] == pytest.approx(ideal * 0.95, rel=ROUNDOFF)
    assert _out(-100.0, 220e5, 20e5)[3] == pytest.approx(ideal / 0.95, rel=ROUNDOFF)
    # line B high: the torque pays out; motoring when turning that way, driven otherwise
    assert _out(-100.0, 20e5, 220e5)[3] == pytest.approx(-ideal * 0.95, rel=ROUNDOFF)
    assert _out(100.0, 20e5, 220e5)[3] == pytest.approx(-ideal / 0.95, rel=ROUNDOFF)
    # exact-sign form at rest: the mean of the two, (eta + 1/eta)/2 = 1.00132
    assert _out(0.0, 220e5, 20e5, FRICTION_SIGN)[3] == pytest.approx(
        ideal * 0.5 * (0.95 + 1 / 0.95), rel=ROUNDOFF)


def test_flow_with_leakage_and_power():
    # 100 rad/s at 200 bar: D_m omega = 3.979e-3 m^3/s plus the leak 1e-11 * 200e5 = 2e-4
    phi, omega, q_m, _, power = _out(100.0, 220e5, 20e5)
    assert (phi, omega) == (0.0, 100.0)
    assert q_m == pytest.approx(D_M * 100.0 + 2e-4, rel=ROUNDOFF)
    assert power == pytest.approx(200e5 * q_m, rel=ROUNDOFF)


@pytest.mark.parametrize("omega", [-300.0, -5.0, -0.2, 0.0, 0.2, 5.0, 300.0])
@pytest.mark.parametrize("dp", [-300e5, -10e5, 0.0, 10e5, 300e5])
def test_losses_are_never_negative(omega, dp):
    # hydraulic power taken from the loop minus the shaft power given is the leakage plus
    # the eta_hm loss: >= 0 in all four quadrants and across the tanh band
    _, _, _, torque, power = _out(omega, 20e5 + dp, 20e5)
    assert power - torque * omega >= -1e-9 * (abs(power) + 1.0)


def test_stuck_shaft_breaks_away_beyond_the_load_dependent_friction():
    # stuck (sign friction, slip 0) at 100 bar: the Coulomb torque is
    # M_m + D_m |dp| (1/eta - eta)/2 = 2.5 + 397.9 * 0.05132 = 22.92 N m; the drive is the
    # mean torque minus the load
    coulomb = 2.5 + D_M * 100e5 * 0.5 * (1 / 0.95 - 0.95)
    assert coulomb == pytest.approx(22.92, abs=0.01)
    mean = D_M * 100e5 * 0.5 * (0.95 + 1 / 0.95)
    args = (P.D_m, P.eta_hm, P.c_m, P.M_m, 1.0)
    below = FixedMotor.crossings(0.0, 0.0, 120e5, 20e5, mean - coulomb + 0.01, *args)
    above = FixedMotor.crossings(0.0, 0.0, 120e5, 20e5, mean - coulomb - 0.01, *args)
    assert below[1] == pytest.approx(-0.01, rel=1e-6) and above[1] == pytest.approx(0.01,
                                                                                    rel=1e-6)
    assert FixedMotor.derivative(0.0, 0.0, 120e5, 20e5, 0.0, P.D_m, P.eta_hm, P.I_m, P.c_m,
                                 P.M_m, FRICTION_SIGN, P.v_eps, 1.0) == (0.0, 0.0)


def test_spin_up_energy_balance(files):
    # 100 bar held across the motor against a 200 N m load, from rest: the hydraulic energy
    # taken equals the kinetic energy plus the load work plus every loss (viscous, Coulomb,
    # eta_hm, leakage), on 10 kHz trapezoids (error ~1e-7 relative on this smooth run)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: motor, type: fixed_motor}
          - {id: p_a, type: constant, params: {value: 120 bar, unit: Pa}}
          - {id: p_b, type: constant, params: {value: 20 bar, unit: Pa}}
          - {id: load, type: constant, params: {value: 200, unit: N*m}}
        connections:
          - {from: p_a.y, to: motor.p_A}
          - {from: p_b.y, to: motor.p_B}
          - {from: load.y, to: motor.M_g}
        simulation: {t_end: 0.3 s, solver: lsoda, rtol: 1e-9, log: {rate: 10 kHz}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    t, omega, phi = result.t, result["motor.omega"], result["motor.phi"]
    hydraulic = np.trapezoid(result["motor.power"], t)
    kinetic = 0.5 * P.I_m * omega[-1] ** 2
    work = 200.0 * phi[-1]
    m_c = P.M_m + D_M * 100e5 * 0.5 * (1 / 0.95 - 0.95)
    mean = D_M * 100e5 * 0.5 * (0.95 + 1 / 0.95)
    friction = np.trapezoid(P.c_m * omega**2 + m_c * np.tanh(omega / P.v_eps) * omega, t)
    mean_loss = np.trapezoid((D_M * 100e5 - mean) * omega, t)   # the (eta+1/eta)/2 part
    leak = 1e-11 * (100e5) ** 2 * t[-1]
    assert omega[-1] > 300.0   # well spun up: D_m dp eta - load = 178 N m on 0.06 kg m^2
    assert kinetic + work + friction + mean_loss + leak == pytest.approx(hydraulic, rel=1e-6)


@pytest.mark.parametrize(("param", "value", "error", "word"), [
    ("eta_hm", "1.2", CompileError, "at most"),
    ("I_m", "0 kg*m^2", CompileError, "positive"),
    ("D_m", "250 cc", UnitError, "[angle]"),
    ("friction", "stiction", CompileError, "tanh, sign, karnopp"),
])
def test_bad_parameter_is_one_located_line(files, param, value, error, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: m, type: fixed_motor, params: {{{param}: "
                                f"{value}}}}}\n")
    with raises_at(error, doc.at(value), "`m`", f"`{param}`", word):
        rastflow.load(doc.path)
