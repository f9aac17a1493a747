"""PressureControlValve (paper eqs 5-6): round-port area, flows, jet force, spool balance.

Kernel values are compared at round-off level (rel 1e-12: a few float operations).
"""

from __future__ import annotations

import math

import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.pressure_valve  # noqa: F401 - registers the block type
from rastflow.blocks.pressure_valve import PressureControlValve as Valve
from rastflow.errors import CompileError

P = Valve.Params()
ROUNDOFF = 1e-12
K = 0.7 * math.sqrt(2.0 / 870.0)  # c_d sqrt(2/rho)


def _out(y1, p_s=208e5, p_v=40e5, y0=0.0, dp_tr=1e5):
    return Valve.output(y1, p_s, p_v, P.R, y0, P.c_d, P.rho, P.p0, dp_tr)


def _deriv(y1, w1=0.0, p_s=208e5, p_v=40e5, theta_jet=P.theta_jet, y0=0.0):
    return Valve.derivative(y1, w1, p_s, p_v, P.m_v1, P.c_v1, P.k_v1, P.A_pv, P.f_v0, P.R,
                            y0, P.c_d, theta_jet, P.rho, P.p0, P.dp_tr)


def test_half_and_full_port_areas():
    # y1 = R opens half the round port (pi R^2 / 2); y1 >= 2R opens all of it (pi R^2)
    R = P.R
    q_v, q_c1, q_i, _ = _out(R)
    assert q_c1 == pytest.approx(K * 0.5 * math.pi * R * R * math.sqrt(168e5), rel=ROUNDOFF)
    assert q_i == 0.0 and q_v == q_c1
    full = K * math.pi * R * R * math.sqrt(168e5)
    assert _out(2.0 * R)[1] == pytest.approx(full, rel=ROUNDOFF)
    assert _out(5.0 * R)[1] == pytest.approx(full, rel=ROUNDOFF)  # clipped to [0, 2R]


def test_small_opening_follows_the_segment_law():
    # circular segment of height h << R: A = (4/3) sqrt(2R) h^1.5 (1 - 3h/(20R) + O(h^2))
    h = 1e-5
    area = 4.0 / 3.0 * math.sqrt(2.0 * P.R) * h ** 1.5 * (1.0 - 0.15 * h / P.R)
    assert _out(h)[1] == pytest.approx(K * area * math.sqrt(168e5), rel=1e-5)  # O((h/R)^2)


def test_drain_branch_enters_with_a_minus_sign():
    q_v, q_c1, q_i, _ = _out(-P.R, p_v=40e5)
    assert q_c1 == 0.0
    assert q_i == pytest.approx(K * 0.5 * math.pi * P.R ** 2 * math.sqrt(38e5), rel=ROUNDOFF)
    assert q_v == -q_i


def test_both_edges_shut_at_the_null_y0():
    # zero lap: both edges shut at y1 = y0; the supply edge opens above it, the drain below
    assert _out(0.0)[:3] == (0.0, 0.0, 0.0)
    y0 = 1e-4
    assert _out(y0, y0=y0)[:3] == (0.0, 0.0, 0.0)
    above, below = _out(y0 + 1e-5, y0=y0), _out(y0 - 1e-5, y0=y0)
    assert above[1] > 0.0 and above[2] == 0.0
    assert below[1] == 0.0 and below[2] > 0.0
    assert above[1] == pytest.approx(_out(1e-5)[1], rel=ROUNDOFF)  # openings from y0


def test_zero_flow_at_zero_drop_and_continuity_at_the_laminar_edge():
    assert _out(P.R, p_s=40e5, p_v=40e5)[1] == 0.0
    dp_tr = 1e5
    for side in (1.0, -1.0):
        inside = _out(P.R, p_s=40e5 + side * dp_tr * (1 - 1e-9), p_v=40e5)[1]
        outside = _out(P.R, p_s=40e5 + side * dp_tr * (1 + 1e-9), p_v=40e5)[1]
        assert inside == pytest.approx(outside, rel=1e-8)  # continuous at +-dp_tr
        assert math.copysign(1.0, inside) == side


def test_spool_force_balance_and_jet_force_closes_the_open_edge():
    # at rest on the lap only pilot pressure and preload act
    w, acc = _deriv(0.0, p_s=207e5)
    assert w == 0.0
    assert acc == pytest.approx((P.A_pv * 207e5 - P.f_v0) / P.m_v1, abs=1e-6)
    # supply edge open: the jet force rho Q^2 cos(69 deg) / A pushes the spool back
    y1 = P.R
    q_c1 = _out(y1)[1]
    jet = 870.0 * math.cos(math.radians(69.0)) * q_c1 ** 2 / (0.5 * math.pi * P.R ** 2)
    no_jet = _deriv(y1, theta_jet=0.5 * math.pi)[1]
    assert _deriv(y1)[1] == pytest.approx(no_jet - jet / P.m_v1, rel=1e-9)
    # drain edge open: it pushes the spool forward, again towards closing
    assert _deriv(-y1)[1] > _deriv(-y1, theta_jet=0.5 * math.pi)[1]


def test_spool_settles_where_pilot_force_balances_spring_and_jet(files):
    # p_s 1 bar above f_v0 / A_pv with the jet force off: y1 = A_pv * 1 bar / k_v1 = 98 um.
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: valve, type: pressure_control_valve, params: {theta_jet: 90 deg}}
          - {id: p_s, type: constant, params: {value: 208 bar, unit: Pa}}
          - {id: p_v, type: constant, params: {value: 40 bar, unit: Pa}}
        connections:
          - {from: p_s.y, to: valve.p_s}
          - {from: p_v.y, to: valve.p_v}
        simulation: {t_end: 30 ms, solver: lsoda, rtol: 1e-8, log: {rate: 1 kHz}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    # spool poles: zeta = 0.375 at 1000 rad/s, decayed to e^-11 of the step by 30 ms
    assert result["valve.y1"][-1] == pytest.approx(1.96e-5 * 1e5 / 2e4, rel=1e-6)


@pytest.mark.parametrize(("value", "word", "field"), [
    ("{c_d: 1.5}", "at most", "c_d"),
    ("{R: 0 mm}", "positive", "R"),
    ("{theta_jet: 100 deg}", "at most", "theta_jet"),
])
def test_bad_parameter_is_one_located_line(files, value, word, field):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: b, type: pressure_control_valve, "
                                f"params: {value}}}\n")
    needle = value.strip("{}").split(":")[1].strip()
    with raises_at(CompileError, doc.at(needle), "`b`", f"`{field}`", word):
        rastflow.load(doc.path)
