"""Orifice (paper eq 7): hand-computed flow, one-way default, regularized root."""

from __future__ import annotations

import math

import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.orifice  # noqa: F401 - registers the block type
from rastflow.blocks.orifice import Orifice
from rastflow.errors import CompileError

P = Orifice.Params()
ROUNDOFF = 1e-12


def _q(p_a, p_b, two_way=0.0, dp_tr=1e5):
    return Orifice.output(p_a, p_b, P.A0, P.c_d, P.rho, dp_tr, two_way)


def test_bleed_flow_hand_computed(files):
    # 0.7 * 0.3 mm^2 * sqrt(2/870 * 38 bar) = 1.962e-5 m^3/s (1.18 L/min)
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: bleed, type: orifice, params: {A0: 0.3 mm^2}}
          - {id: p_v, type: constant, params: {value: 40 bar, unit: Pa}}
          - {id: tank, type: constant, params: {value: 2 bar, unit: Pa}}
        connections:
          - {from: p_v.y, to: bleed.p_a}
          - {from: tank.y, to: bleed.p_b}
        simulation: {t_end: 1 ms, dt: 1 ms}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    expected = 0.7 * 0.3e-6 * math.sqrt(2.0 / 870.0 * 38e5)
    assert expected == pytest.approx(1.962e-5, rel=1e-3)
    assert result["bleed.q"][0] == pytest.approx(expected, rel=ROUNDOFF)


def test_no_flow_at_zero_drop_and_none_back_by_default():
    assert _q(40e5, 40e5) == 0.0
    assert _q(1e5, 40e5) == 0.0                      # eq 7: p_v < p0 gives 0
    assert _q(1e5, 40e5, two_way=1.0) == pytest.approx(-_q(40e5, 1e5), rel=ROUNDOFF)


def test_laminar_zone_is_continuous_and_has_finite_slope():
    dp_tr = 1e5
    k = 0.7 * P.A0 * math.sqrt(2.0 / P.rho)
    for edge in (dp_tr, -dp_tr):
        below = _q(edge * (1 - 1e-9), 0.0, two_way=1.0)
        above = _q(edge * (1 + 1e-9), 0.0, two_way=1.0)
        assert below == pytest.approx(above, rel=1e-8)
        assert abs(above) == pytest.approx(k * math.sqrt(dp_tr), rel=1e-8)
    # slope at zero drop: 1.25 k / sqrt(dp_tr) (regularized_sqrt's cubic), not infinite
    slope = (_q(1.0, 0.0) - _q(0.0, 0.0)) / 1.0
    assert slope == pytest.approx(1.25 * k / math.sqrt(dp_tr), rel=1e-6)


def test_bad_parameter_is_one_located_line(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n"
                                "  - {id: b, type: orifice, params: {A0: -1 mm^2}}\n")
    with raises_at(CompileError, doc.at("-1 mm^2"), "`b`", "`A0`", "negative"):
        rastflow.load(doc.path)
