"""SwashCylinder (paper eqs 9, 12): hand-computed rates, end stops, chamber volume balance.

Kernel values are compared at round-off level (rel 1e-12: a few float operations). Runs use
LSODA (the chamber modes sit near 1e3 1/s, physics.md section 6).
"""

from __future__ import annotations

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.servo_valve  # noqa: F401 - registers the block types used below
import rastflow.blocks.swash_cylinder  # noqa: F401
from rastflow.blocks.swash_cylinder import SwashCylinder as Cylinder
from rastflow.errors import CompileError
from rastflow.numerics import FRICTION_TANH

P = Cylinder.Params()
ROUNDOFF = 1e-12


def _deriv(x2, v2, p_a, p_b, q_a, q_b, p_s=207e5, stop=0.0, c_fg=0.0):
    return Cylinder.derivative(x2, v2, p_a, p_b, stop, 1.0, q_a, q_b, p_s, P.x2max, P.A,
                               P.m_c2, P.c_c2, P.mu2, FRICTION_TANH, P.v_eps,
                               P.breakaway_ratio, P.V_a, P.V_b, P.zeta2, c_fg, P.E, P.p0)


def test_rates_hand_computed():
    x2, v2, p_a, p_b, q_a, q_b = 0.01, 0.05, 60e5, 20e5, 2e-4, 1.5e-4
    dx, dv, dp_a, dp_b = _deriv(x2, v2, p_a, p_b, q_a, q_b)
    A = 1.26e-3
    leak = 1e-12 * 40e5
    assert dx == v2
    force = A * 40e5 - 2000.0 * v2 - 200.0 * np.tanh(v2 / 1e-3)
    assert dv == pytest.approx(force / 3.0, rel=ROUNDOFF)
    assert dp_a == pytest.approx(1.4e9 / (5e-5 + A * x2) * (q_a - A * v2 - leak), rel=ROUNDOFF)
    assert dp_b == pytest.approx(1.4e9 / (5e-5 - A * x2) * (A * v2 + leak - q_b), rel=ROUNDOFF)
    # the restoring-force hook: f_g = c_fg (p_s - p0) A x2 / x2max
    with_fg = _deriv(x2, v2, p_a, p_b, q_a, q_b, c_fg=0.5)[1]
    f_g = 0.5 * 205e5 * A * x2 / 0.025
    assert with_fg == pytest.approx((force - f_g) / 3.0, rel=ROUNDOFF)


def test_normalized_stroke_output():
    assert Cylinder.output(-0.0125, 0.0, 1e5, 1e5, 0.025)[4] == -0.5


_SWASH = """
    version: 1
    blocks:
      - {{id: cyl, type: swash_cylinder, params: {{friction: {friction}}}}}
      - {{id: sv, type: servo_valve}}
      - {{id: u, type: step, params: {{time: 0.3, before: 0.3, after: -0.3}}}}
      - {{id: p_s, type: constant, params: {{value: 207 bar, unit: Pa}}}}
    connections:
      - {{from: u.y, to: sv.u}}
      - {{from: p_s.y, to: [sv.p_s, cyl.p_s]}}
      - {{from: cyl.p_a, to: sv.p_a}}
      - {{from: cyl.p_b, to: sv.p_b}}
      - {{from: sv.q_a, to: cyl.q_a}}
      - {{from: sv.q_b, to: cyl.q_b}}
    simulation: {{t_end: 0.7 s, solver: lsoda, rtol: 1e-8, log: {{rate: 10 kHz}}}}
"""


@pytest.mark.parametrize("friction", ["tanh", "sign", "karnopp"])
def test_servo_drives_the_piston_onto_both_stops(files, friction):
    # +0.3 command: the piston runs onto +x2max (about 0.1 s) and rests with p_a at supply
    # and p_b at tank; -0.3 from 0.3 s: it lifts off and rests on -x2max by about 0.55 s.
    doc = files.write("d.yaml", _SWASH.format(friction=friction))
    result = rastflow.simulate(rastflow.load(doc.path))
    t, alpha, v2 = result.t, result["cyl.alpha"], result["cyl.v2"]
    interp = 1e-13  # dense-output round-off on a held constant state (seen: 1e-16)
    assert np.all(np.abs(alpha) <= 1.0 + 2e-12)  # the stop events fire 1e-12 beyond
    up = (t > 0.25) & (t < 0.3)
    assert np.all(np.abs(alpha[up] - 1.0) <= interp) and np.all(np.abs(v2[up]) <= interp)
    down = t > 0.6
    assert np.all(np.abs(alpha[down] + 1.0) <= interp) and np.all(np.abs(v2[down]) <= interp)
    # resting on +x2max the valve has pressurized A to supply and vented B to tank, less
    # the drop that passes the cross leak (2e-5 m^3/s: about 0.5 bar per land at y2 = 0.3)
    i = np.searchsorted(t, 0.29)
    assert 206e5 < result["cyl.p_a"][i] < 207e5
    assert 2e5 < result["cyl.p_b"][i] < 3e5


def test_chamber_volume_balance(files):
    # Oil into chamber A = growth of its volume + compression + cross leak:
    #   int q_a dt = [V_a + A x2] + int (V_a + A x2)/E dp_a + int zeta2 (p_a - p_b) dt
    # over the whole run, stops and reversal included (trapezoids on 10 kHz logs).
    doc = files.write("d.yaml", _SWASH.format(friction="tanh"))
    r = rastflow.simulate(rastflow.load(doc.path))
    t, x2, p_a, p_b = r.t, r["cyl.x2"], r["cyl.p_a"], r["cyl.p_b"]
    volume = P.V_a + P.A * x2
    inflow = np.trapezoid(r["sv.q_a"], t)
    growth = volume[-1] - volume[0]
    compression = np.sum(0.5 * (volume[1:] + volume[:-1]) / P.E * np.diff(p_a))
    leak = np.trapezoid(P.zeta2 * (p_a - p_b), t)
    # the balance terms are ~6e-5 m^3; trapezoids at 0.1 ms across the stop impacts leave
    # ~1e-4 of that (seen: 2e-6 relative)
    assert growth + compression + leak == pytest.approx(inflow, rel=1e-4, abs=1e-10)


@pytest.mark.parametrize(("value", "word", "field"), [
    ("{V_a: 3e-5}", "exceed", "V_a"),        # A * x2max = 3.15e-5 m^3
    ("{x2max: 0 mm}", "positive", "x2max"),
    ("{friction: viscous}", "tanh, sign, karnopp", "friction"),
])
def test_bad_parameter_is_one_located_line(files, value, word, field):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: b, type: swash_cylinder, params: {value}}}\n")
    needle = value.strip("{}").split(":")[1].strip()
    with raises_at(CompileError, doc.at(needle), "`b`", f"`{field}`", word):
        rastflow.load(doc.path)
