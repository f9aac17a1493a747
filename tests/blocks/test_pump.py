"""PressureCompensatedPump (paper eqs 1-4): hand-computed kernels, end stops, bad parameters.

Kernel values are compared at round-off level (rel 1e-12: a few float operations). Runs use
LSODA (the regulator's pilot spool and chamber modes reach 1e4-1e5 1/s, physics.md section 6).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.orifice  # noqa: F401 - registers the block types used below
import rastflow.blocks.pressure_valve  # noqa: F401
import rastflow.blocks.pump  # noqa: F401
from rastflow.blocks.pump import PressureCompensatedPump as Pump
from rastflow.errors import CompileError
from rastflow.numerics import FRICTION_TANH

P = Pump.Params()
ROUNDOFF = 1e-12  # relative: a few float operations


def _out(x1=0.01, v1=0.0, p_v=40e5, p_s=207e5, **kw):
    args = dict(n=P.n, V_p=P.V_p, eta_v=P.eta_v, x1max=P.x1max, A_s=P.A_s, zeta1=P.zeta1,
                k_l=P.k_l, p0=P.p0)
    args.update(kw)
    return Pump.output(x1, v1, p_v, p_s, **args)


def _deriv(x1=0.01, v1=0.0, p_v=40e5, stop=0.0, slip=1.0, p_s=207e5, q_v=0.0, q_0=0.0,
           friction_code=FRICTION_TANH, **kw):
    args = dict(x1max=P.x1max, m_c1=P.m_c1, c_c1=P.c_c1, mu1=P.mu1, v_eps=P.v_eps,
                breakaway_ratio=P.breakaway_ratio, k_c1=P.k_c1, f_c0=P.f_c0, A_s=P.A_s,
                A_v=P.A_v, d_s=P.d_s, V2=P.V2, zeta1=P.zeta1, E=P.E)
    args.update(kw)
    return Pump.derivative(x1, v1, p_v, stop, slip, p_s, q_v, q_0,
                           friction_code=friction_code, **args)


def test_full_stroke_flow_is_125_cc_per_rev_at_1780_rpm(files):
    # 125e-6 m^3/rev * 1780/60 rev/s = 3.7083e-3 m^3/s, times eta_v = 0.97. The diagram gives
    # the data-sheet units; the pump starts resting on its upper stop.
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - id: pump
            type: pressure_compensated_pump
            params: {n: 1780 rpm, V_p: 125 cc/rev, eta_v: 0.97}
            initial: {x1: 20 mm, stop: 1, p_v: 2 bar}
          - {id: p_s, type: constant, params: {value: 207 bar, unit: Pa}}
          - {id: zero, type: constant, params: {value: 0, unit: "m^3/s"}}
        connections:
          - {from: p_s.y, to: pump.p_s}
          - {from: zero.y, to: [pump.q_v, pump.q_0]}
        simulation: {t_end: 1 ms, solver: lsoda, log: {rate: 10 kHz}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    expected = 0.97 * 125e-6 * 1780.0 / 60.0
    assert expected == pytest.approx(0.97 * 3.7083e-3, rel=1e-4)
    assert result["pump.q_p"][0] == pytest.approx(expected, rel=ROUNDOFF)
    assert result["pump.stroke"][0] == 1.0


def test_over_centre_stroke_motors():
    q_p = _out(x1=-0.5 * P.x1max)[0]
    assert q_p == pytest.approx(-0.5 * P.eta_v * P.n * P.V_p, rel=ROUNDOFF)


def test_regulator_draw_and_control_chamber_hand_computed():
    v1, p_v, p_s, x1 = 0.01, 40e5, 207e5, 0.005
    q_c2 = _out(x1=x1, v1=v1, p_v=p_v, p_s=p_s)[1]
    # eq 3 with the control-chamber leak fed from the supply: A_s v1 + k_l dp0 + zeta1 dpv
    assert q_c2 == pytest.approx(2e-4 * 0.01 + 1e-12 * 205e5 + 1e-12 * 167e5, rel=ROUNDOFF)
    q_v, q_0 = 3e-5, 2e-5
    dx, dv, dp_v = _deriv(x1=x1, v1=v1, p_v=p_v, p_s=p_s, q_v=q_v, q_0=q_0)
    drive = 2e-4 * p_s - 8e-4 * p_v - 5e-5 * p_s + 200.0 - 5000.0 * x1 - 1500.0 * v1
    assert dx == v1
    assert dv == pytest.approx((drive - 100.0 * math.tanh(v1 / 1e-3)) / 2.0, rel=ROUNDOFF)
    volume = 5e-5 - 8e-4 * x1
    assert dp_v == pytest.approx(1.4e9 / volume * (q_v - q_0 + 8e-4 * v1 + 1e-12 * 167e5),
                                 rel=ROUNDOFF)


def test_a_piston_released_on_its_stop_still_sees_it():
    # after lift-off the piston sits exactly on the stop; the stop's event function must be
    # strictly negative there, or a piston pushed straight back would pass through unseen
    args = dict(x1max=P.x1max, mu1=P.mu1, friction_code=FRICTION_TANH, breakaway_ratio=1.0,
                k_c1=P.k_c1, f_c0=P.f_c0, A_s=P.A_s, A_v=P.A_v, d_s=P.d_s)
    up, low, _ = Pump.crossings(P.x1max, 40e5, 0.0, 207e5, **args)
    assert up < 0.0
    up, low, _ = Pump.crossings(-P.x1max, 40e5, 0.0, 207e5, **args)
    assert low > 0.0


def test_resting_on_a_stop_holds_the_piston():
    dx, dv, _ = _deriv(x1=P.x1max, v1=0.0, stop=1.0)
    assert (dx, dv) == (0.0, 0.0)
    # lift-off event function: the net force pulling away from the upper stop (tanh: no
    # breakaway threshold) and the inert stop functions while resting
    args = dict(x1max=P.x1max, mu1=P.mu1, friction_code=FRICTION_TANH, breakaway_ratio=1.0,
                k_c1=P.k_c1, f_c0=P.f_c0, A_s=P.A_s, A_v=P.A_v, d_s=P.d_s)
    up, low, lift = Pump.crossings(P.x1max, 50e5, 1.0, 207e5, **args)
    drive = 2e-4 * 207e5 - 8e-4 * 50e5 - 5e-5 * 207e5 + 200.0 - 5000.0 * P.x1max
    assert (up, low) == (-1.0, 1.0) and lift == pytest.approx(-drive, rel=ROUNDOFF)


_REGULATOR = """
    version: 1
    blocks:
      - id: pump
        type: pressure_compensated_pump
        params: {{friction: {friction}, breakaway_ratio: 1.2}}
        initial: {{p_v: 40 bar}}
      - {{id: valve, type: pressure_control_valve}}
      - {{id: bleed, type: orifice}}
      - {{id: tank, type: constant, params: {{value: 2 bar, unit: Pa}}}}
      - {{id: p_s, type: step, params: {{time: 0.3, before: 200 bar, after: 215 bar,
                                          unit: Pa}}}}
    connections:
      - {{from: p_s.y, to: [pump.p_s, valve.p_s]}}
      - {{from: pump.p_v, to: [valve.p_v, bleed.p_a]}}
      - {{from: tank.y, to: bleed.p_b}}
      - {{from: valve.q_v, to: pump.q_v}}
      - {{from: bleed.q, to: pump.q_0}}
    simulation: {{t_end: 0.8 s, solver: lsoda, rtol: 1e-6, log: {{rate: 1 kHz}}}}
"""


@pytest.mark.parametrize("friction", ["tanh", "sign", "karnopp"])
def test_open_loop_regulator_drives_the_stroke_onto_its_stops(files, friction):
    # Below the set pressure (207 bar) the pilot valve drains the control chamber and the
    # pump strokes up onto +x1max; above it the valve fills the chamber and the pump
    # strokes over centre onto -x1max. The clamps are exact: the stroke never leaves
    # [-x1max, x1max] and rests there with zero speed.
    doc = files.write("d.yaml", _REGULATOR.format(friction=friction))
    result = rastflow.simulate(rastflow.load(doc.path))
    t, x1, v1 = result.t, result["pump.x1"], result["pump.v1"]
    x1max = P.x1max
    # The states are exact on a stop; logged values come from LSODA's dense output, whose
    # interpolation of a constant adds round-off (seen: 3e-16 m).
    interp = 1e-15
    # the stop events fire STOP_MARGIN (1e-12 of the travel) beyond the stop
    assert np.all(np.abs(x1) <= x1max * (1.0 + 2e-12))
    resting_up = (t > 0.25) & (t < 0.3)
    assert np.all(np.abs(x1[resting_up] - x1max) <= interp)
    assert np.all(np.abs(v1[resting_up]) <= interp)
    resting_down = t > 0.7
    assert np.all(np.abs(x1[resting_down] + x1max) <= interp)
    assert np.all(np.abs(v1[resting_down]) <= interp)
    assert result["pump.q_p"][-1] == pytest.approx(-P.eta_v * P.n * P.V_p, rel=ROUNDOFF)
    assert result.stats["events"] >= 3  # upper hit, lift-off, lower hit (and slip events)


@pytest.mark.parametrize(("value", "word", "field"), [
    ("{V2: 1e-5}", "exceed", "V2"),              # the chamber would empty at full stroke
    ("{eta_v: 1.2}", "at most", "eta_v"),
    ("{friction: coulomb}", "tanh, sign, karnopp", "friction"),
    ("{breakaway_ratio: 0.5}", "at least", "breakaway_ratio"),
])
def test_bad_parameter_is_one_located_line(files, value, word, field):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: b, type: pressure_compensated_pump, "
                                f"params: {value}}}\n")
    needle = value.strip("{}").split(":")[1].strip()
    with raises_at(CompileError, doc.at(needle), "`b`", f"`{field}`", word):
        rastflow.load(doc.path)
