"""RopeAccumulator (physics.md §7): gas spring, linearised cable-side stiffness
k_c = chi F A_p / (n V_g), end stops as located events, scheduled precharge."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.rope_accumulator  # noqa: F401 - registers the block type
from rastflow.blocks.rope_accumulator import RopeAccumulator as Acc
from rastflow.errors import CompileError, UnitError

P = Acc.Params()
LBF = 4.44822
ROUNDOFF = 1e-12


def _out(x_p, v_p=0.0, F_set=0.0, code=0.0, p_pre=P.p_pre, V_g=P.V_g):
    return Acc.output(x_p, v_p, 0.0, F_set, P.n, P.A_p, V_g, p_pre, P.chi, code)


def _accel(x_p, v_p, tension, F_set=0.0, code=0.0, **kw):
    args = dict(n=P.n, A_p=P.A_p, V_g=P.V_g, p_pre=P.p_pre, chi=P.chi, m_p=P.m_p, c_p=P.c_p,
                F_cp=P.F_cp, v_eps=P.v_eps, precharge_code=code)
    args.update(kw)
    return Acc.derivative(x_p, v_p, 0.0, tension, F_set, *args.values())[1]


def _events(result):
    return [(t_ns / 1e9, rec["message"].split()[1]) for t_ns, rec in result.events
            if rec["message"].startswith("event ")]


def test_gas_state_hand_computed():
    # piston 0.3 m in: the gas shrinks by 7.854e-3 * 0.3 = 2.356 L to 17.644 L, and its
    # pressure rises adiabatically to 42 bar * (20 / 17.644)^1.4 = 50.06 bar
    x_p, x_s, v_s, p_gas, v_gas, stop = _out(0.3, v_p=0.25)
    assert v_gas == pytest.approx(0.02 - 7.853981633974483e-3 * 0.3, rel=ROUNDOFF)
    assert v_gas == pytest.approx(17.644e-3, rel=1e-4)
    assert p_gas == pytest.approx(42e5 * (0.02 / v_gas) ** 1.4, rel=ROUNDOFF)
    assert p_gas == pytest.approx(50.06e5, rel=1e-3)
    assert (x_p, x_s, v_s, stop) == (0.3, 1.2, 1.0, 0.0)   # reeving 4: 4x the cable


def test_piston_forces_hand_computed():
    # 2000 lbf on 4 parts against the 42 bar gas at x_p = 0, moving at 0.05 m/s:
    # (4 * 8896.4 - 42e5 * 7.854e-3 - 2000 * 0.05 - 800 tanh(5)) / 80 kg
    tension = 2000 * LBF
    expected = (4 * tension - 42e5 * P.A_p - 100.0 - 800.0 * math.tanh(5.0)) / 80.0
    assert expected == pytest.approx(21.24, abs=0.01)
    assert _accel(0.0, 0.05, tension) == pytest.approx(expected, rel=ROUNDOFF)


def test_static_equilibrium_closed_form():
    # at rest under F the piston sits where F_gas = n F:
    # x_p = (V_g / A_p) (1 - (p_pre A_p / (n F))^(1/chi)); at the default 42 bar that is
    # near the centre at 1844 lbf and far past the -0.6 m stop at 850 lbf (the fixed
    # precharge cannot serve the whole Table 1 range with 20 L and +-0.6 m)
    def x_eq(f):
        return P.V_g / P.A_p * (1 - (P.p_pre * P.A_p / (P.n * f)) ** (1 / P.chi))

    for f_lbf in (850, 1844, 4000):
        f = f_lbf * LBF
        assert _accel(x_eq(f), 0.0, f) == pytest.approx(0.0, abs=1e-9)
    assert abs(x_eq(1844 * LBF)) < 0.01
    assert x_eq(850 * LBF) < -1.8 and x_eq(4000 * LBF) > 0.8


@pytest.mark.parametrize("f_lbf", [850, 4000])
def test_linearised_cable_side_stiffness(f_lbf):
    # physics.md: k_c = chi F A_p / (n V_g) = 520 N/m at 850 lbf, 2445 N/m at 4000 lbf
    # (V_g 20 L). Cable side: dF/dx_s = (1/n^2) dF_gas/dx_p at the scheduled precharge
    # (x_p = 0). A central difference over +-0.1 mm of cable: error ~ (h/L)^2 ~ 1e-9.
    f = f_lbf * LBF
    k_c = P.chi * f * P.A_p / (P.n * P.V_g)
    assert k_c == pytest.approx({850: 520, 4000: 2445}[f_lbf], rel=2e-3)
    h = 1e-4 / P.n

    def cable_force(x_p):  # tension the gas balances at x_p, with the scheduled precharge
        p_gas = _out(x_p, F_set=f, code=1.0)[3]
        return p_gas * P.A_p / P.n

    assert cable_force(0.0) == pytest.approx(f, rel=ROUNDOFF)
    slope = (cable_force(h) - cable_force(-h)) / (2 * h * P.n)
    assert slope == pytest.approx(k_c, rel=1e-6)


def test_small_oscillation_at_the_linearised_rate(files):
    # No damping or seal friction, 1 mm off centre under a constant 850 lbf with the
    # precharge scheduled on it: the piston swings at omega = sqrt(n^2 k_c / m_p)
    # = 10.20 rad/s (0.616 s). The gas spring's quadratic term shifts the motion by
    # ~(chi + 1)/2 * A_p x0 / V_g = 5e-4 of the amplitude; allow 2e-3.
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - id: acc
            type: rope_accumulator
            params: {precharge: tension_set, c_p: 0, F_cp: 0}
            initial: {x_p: 1 mm}
          - {id: f, type: constant, params: {value: 850 lbf, unit: N}}
        connections:
          - {from: f.y, to: [acc.tension, acc.F_set]}
        simulation: {t_end: 2 s, solver: lsoda, rtol: 1e-10, log: {rate: 1 kHz}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    k_c = P.chi * 850 * LBF * P.A_p / (P.n * P.V_g)
    omega = math.sqrt(P.n**2 * k_c / P.m_p)
    assert omega == pytest.approx(10.20, abs=0.01)
    t = result.t
    np.testing.assert_allclose(result["acc.x_p"], 1e-3 * np.cos(omega * t), rtol=0,
                               atol=2e-6)
    np.testing.assert_allclose(result["acc.v_s"], -4e-3 * omega * np.sin(omega * t),
                               rtol=0, atol=8e-6 * omega)


def test_end_stops_are_logged_events_and_hold_the_piston(files):
    # A huge gas volume (1000 m^3) makes the gas force constant to ~1e-5 over the stroke:
    # under 5000 N (4 parts) against the 4 * 3000 N precharge force the piston accelerates
    # at (20000 - 12000) / 80 = 100 m/s^2 and hits +0.6 m at sqrt(1.2 / 100) = 0.1095 s,
    # where it rests (e = 0). The tension drops to 2000 N at 0.5 s: the gas pushes it off
    # at once (lift-off) and it runs back at -50 m/s^2, reaching -0.6 m after
    # sqrt(2.4 / 50) = 0.2191 s, at 0.7191 s.
    a_p = 7.853981633974483e-3
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - id: acc
            type: rope_accumulator
            params: {{V_g: 1000 m^3, p_pre: {12000 / a_p!r} Pa, c_p: 0, F_cp: 0}}
          - {{id: f, type: step, params: {{time: 0.5 s, before: 5000, after: 2000, unit: N}}}}
        connections:
          - {{from: f.y, to: [acc.tension, acc.F_set]}}
        simulation: {{t_end: 1 s, solver: dopri5, rtol: 1e-10, log: {{rate: 1 kHz}}}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    hits = _events(result)
    assert [name for _, name in hits] == ["acc.upper_stop", "acc.lift_off", "acc.lower_stop"]
    # the gas force varies by chi A_p x / V_g < 7e-6 over the stroke: timing to ~1e-5
    t_up, t_off, t_down = (t for t, _ in hits)
    assert t_up == pytest.approx(math.sqrt(1.2 / 100.0), rel=2e-5)
    assert t_off == pytest.approx(0.5, abs=1e-9)
    assert t_down == pytest.approx(0.5 + math.sqrt(2.4 / 50.0), rel=2e-5)
    t, x_p, stop, v_s = result.t, result["acc.x_p"], result["acc.stop"], result["acc.v_s"]
    resting_up = (t > t_up) & (t < t_off)
    assert np.all(x_p[resting_up] == 0.6) and np.all(v_s[resting_up] == 0.0)
    assert np.all(stop[resting_up] == 1.0)
    assert np.all(x_p[t > t_down] == -0.6) and np.all(stop[t > t_down] == -1.0)
    assert np.all(np.abs(x_p) <= 0.6)


def test_scheduled_precharge_centres_the_piston():
    # p_pre A_p = n F_set: the gas pressure at x_p = 0 is 4 * 3781 N / 7.854e-3 m^2 = 19.26
    # bar at 850 lbf (physics.md: 19 to 91 bar for 850 to 4000 lbf), and the piston is in
    # equilibrium there at any set point
    for f_lbf, bar in ((850, 19.26), (4000, 90.6)):
        f = f_lbf * LBF
        assert _out(0.0, F_set=f, code=1.0)[3] / 1e5 == pytest.approx(bar, abs=0.05)
        assert _accel(0.0, 0.0, f, F_set=f, code=1.0) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(("param", "value", "error", "word"), [
    ("V_g", "4 L", CompileError, "A_p * x_pmax"),
    ("n", "0.5", CompileError, "at least"),
    ("m_p", "0 kg", CompileError, "positive"),
    ("A_p", "100 mm", UnitError, "dimension"),
    ("precharge", "scheduled", CompileError, "fixed, tension_set"),
])
def test_bad_parameter_is_one_located_line(files, param, value, error, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: a, type: rope_accumulator, params: {{{param}: "
                                f"{value}}}}}\n")
    with raises_at(error, doc.at(value), "`a`", word):
        rastflow.load(doc.path)


@pytest.mark.parametrize("f_lbf", [850.0, 1844.0, 4000.0])
def test_F_rest_starts_the_piston_at_its_gas_spring_equilibrium(f_lbf):
    # fixed precharge 42 bar, V_g 20 L, x_pmax raised so every rest lies inside the stroke
    acc = Acc(Acc.Params(F_rest=f_lbf * LBF, x_pmax=2.5))
    start = acc.initial()
    assert start["stop"] == 0.0 and start["v_p"] == 0.0
    # the gas force balances n F_rest there: no acceleration at rest
    assert _accel(start["x_p"], 0.0, f_lbf * LBF) == pytest.approx(0.0, abs=1e-6)
    # 42 bar is about the pressure that balances 1844 lbf at x_p = 0 (rounded to a bar:
    # 1 % of the pressure is 0.7 % of the 20 L, 1 cm of stroke)
    if f_lbf == 1844.0:
        assert abs(start["x_p"]) < 0.02


def test_F_rest_beyond_a_stop_starts_on_that_stop():
    acc = Acc(Acc.Params(F_rest=850 * LBF))  # rest at -2.3 m, the stop at -0.6 m
    start = acc.initial()
    assert start["x_p"] == -P.x_pmax and start["stop"] == -1.0
    # the scheduled precharge always starts centred
    assert Acc(Acc.Params(F_rest=850 * LBF, precharge="tension_set")).initial()["x_p"] == 0.0
