"""ServoValve (paper eqs 10-11): rated-flow law with eq 11a fixed, clipping, spool response.

Kernel values are compared at round-off level (rel 1e-12: a few float operations).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.servo_valve  # noqa: F401 - registers the block type
from rastflow.blocks.servo_valve import ServoValve
from rastflow.errors import CompileError

P = ServoValve.Params()
ROUNDOFF = 1e-12


def _out(y2, p_s=207e5, p_a=100e5, p_b=50e5, dp_tr=1e5):
    return ServoValve.output(y2, p_s, p_a, p_b, P.Q_n, P.p_n, P.p0, dp_tr)


def test_rated_flow_at_half_the_rated_drop_per_land():
    # full opening, 35 bar across each land: exactly Q_n = 40 L/min in and out
    q_a, q_b, q_p, q_t, y = _out(1.0, p_s=207e5, p_a=172e5, p_b=37e5)
    assert q_a == pytest.approx(40e-3 / 60.0, rel=ROUNDOFF)
    assert q_b == pytest.approx(40e-3 / 60.0, rel=ROUNDOFF)
    assert (q_p, q_t, y) == (q_a, q_b, 1.0)


def test_flows_hand_computed_both_spool_directions():
    qn = 40e-3 / 60.0
    q_a, q_b, q_p, q_t, _ = _out(0.5)
    assert q_a == pytest.approx(0.5 * qn * math.sqrt(107e5 / 35e5), rel=ROUNDOFF)
    assert q_b == pytest.approx(0.5 * qn * math.sqrt(48e5 / 35e5), rel=ROUNDOFF)
    assert (q_p, q_t) == (q_a, q_b)
    # y < 0: A drains to tank, B fills from the supply; the supply draw stays positive
    q_a, q_b, q_p, q_t, _ = _out(-0.5)
    assert q_a == pytest.approx(-0.5 * qn * math.sqrt(98e5 / 35e5), rel=ROUNDOFF)
    assert q_b == pytest.approx(-0.5 * qn * math.sqrt(157e5 / 35e5), rel=ROUNDOFF)
    assert q_p == -q_b > 0.0 and q_t == -q_a > 0.0


def test_eq_11a_typo_fixed_q_b_follows_p_b():
    # as printed, eq 11a has Q_b depend on p_a; the fixed law uses p_b only
    assert _out(0.5, p_a=60e5)[1] == _out(0.5, p_a=150e5)[1]
    assert _out(0.5, p_b=60e5)[1] != _out(0.5, p_b=50e5)[1]


def test_zero_flow_at_null_and_at_zero_drop():
    assert _out(0.0)[:4] == (0.0, 0.0, 0.0, 0.0)
    q_a, q_b = _out(0.7, p_a=207e5, p_b=2e5)[:2]
    assert (q_a, q_b) == (0.0, 0.0)
    # continuous through the laminar edge +-dp_tr of the regularized root
    for dp in (1e5, -1e5):
        lo = _out(0.7, p_a=207e5 - dp * (1 - 1e-9))[0]
        hi = _out(0.7, p_a=207e5 - dp * (1 + 1e-9))[0]
        assert lo == pytest.approx(hi, rel=1e-8) and lo * dp > 0.0


def test_spool_is_clipped_where_it_meters():
    assert _out(1.2) == _out(1.0)
    assert _out(-3.0) == _out(-1.0)


def test_spool_step_response_is_the_second_order_closed_form(files):
    # u = 0.5: y = 0.5 [1 - e^(-xi w t) (cos wd t + xi/sqrt(1-xi^2) sin wd t)]; a command
    # of 3 is clipped to 1 before the spool.
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: sv, type: servo_valve}
          - {id: sv_big, type: servo_valve}
          - {id: u, type: constant, params: {value: 0.5}}
          - {id: u_big, type: constant, params: {value: 3.0}}
          - {id: p, type: constant, params: {value: 100 bar, unit: Pa}}
        connections:
          - {from: u.y, to: sv.u}
          - {from: u_big.y, to: sv_big.u}
          - {from: p.y, to: [sv.p_s, sv.p_a, sv.p_b, sv_big.p_s, sv_big.p_a, sv_big.p_b]}
        simulation: {t_end: 40 ms, solver: lsoda, rtol: 1e-9, log: {rate: 10 kHz}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    t, w, xi = result.t, 2.0 * math.pi * 60.0, 0.7
    wd = w * math.sqrt(1.0 - xi * xi)
    exact = 0.5 * (1.0 - np.exp(-xi * w * t) * (np.cos(wd * t)
                                                  + xi / math.sqrt(1 - xi * xi) * np.sin(wd * t)))
    # the spool's atol (1e-6, normalized) bounds the local error; rtol 1e-9 the rest
    np.testing.assert_allclose(result["sv.y2"], exact, rtol=0, atol=1e-5)
    np.testing.assert_allclose(result["sv_big.y2"], np.minimum(2 * exact, 1.0), atol=1e-5)
    assert result["sv_big.y2"].max() == 1.0  # overshoot (4.6 %) is clipped at the ports


@pytest.mark.parametrize(("value", "word", "field"), [
    ("{xi2: -0.1}", "negative", "xi2"),
    ("{Q_n: 0 L/min}", "positive", "Q_n"),
])
def test_bad_parameter_is_one_located_line(files, value, word, field):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: b, type: servo_valve, params: {value}}}\n")
    needle = value.strip("{}").split(":")[1].strip()
    with raises_at(CompileError, doc.at(needle), "`b`", f"`{field}`", word):
        rastflow.load(doc.path)
