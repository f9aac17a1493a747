"""SupplyNode (paper eq 8, corrected): capacitance below/above precharge, volume balance."""

from __future__ import annotations

import numpy as np
import pytest
from rftest_kit import raises_at
from scipy.integrate import quad

import rastflow
import rastflow.blocks.supply  # noqa: F401 - registers the block type
from rastflow.blocks.supply import SupplyNode
from rastflow.errors import CompileError

P = SupplyNode.Params()
ROUNDOFF = 1e-12


def _rate(p_s, net, **kw):
    args = dict(V1=P.V1, V_ao=P.V_ao, p_ao=P.p_ao, chi=P.chi, E=P.E, k_leak=0.0, p0=P.p0)
    args.update(kw)
    return SupplyNode.derivative(p_s, net, 0.0, 0.0, 0.0, 0.0, **args)


def _capacitance(p_s):
    """eq 8's C(p_s), written out independently of the block."""
    if p_s <= P.p_ao:
        return P.V1 / P.E
    r = (P.p_ao / p_s) ** (1.0 / P.chi)
    return (P.V1 + P.V_ao * (1.0 - r)) / P.E + P.V_ao * r / (p_s * P.chi)


def test_capacitance_hand_computed_at_207_bar():
    # gas volume 10 L * (140/207)^(1/1.4) = 7.556 L; C = 2.66e-10 m^3/Pa
    v_gas = 10e-3 * (140.0 / 207.0) ** (1.0 / 1.4)
    cap = (5e-3 + 10e-3 - v_gas) / 1.4e9 + v_gas / (1.4 * 207e5)
    assert cap == pytest.approx(2.66e-10, rel=2e-3)
    assert _rate(207e5, 1e-3) == pytest.approx(1e-3 / cap, rel=ROUNDOFF)
    assert SupplyNode.output(207e5, P.V_ao, P.p_ao, P.chi)[1] == pytest.approx(v_gas,
                                                                               rel=ROUNDOFF)


def test_precharge_switch():
    # below the precharge only the line oil is compliant; the gas joins above it, so C jumps
    # by V_ao / (chi p_ao) while the gas volume is continuous (V_ao at precharge)
    below = _rate(P.p_ao * (1 - 1e-12), 1e-3)
    above = _rate(P.p_ao * (1 + 1e-12), 1e-3)
    assert below == pytest.approx(1e-3 * P.E / P.V1, rel=ROUNDOFF)
    jump = P.V_ao / (P.chi * P.p_ao)
    assert 1e-3 / above == pytest.approx(P.V1 / P.E + jump, rel=1e-9)
    gas_below = SupplyNode.output(P.p_ao * (1 - 1e-12), P.V_ao, P.p_ao, P.chi)[1]
    gas_above = SupplyNode.output(P.p_ao * (1 + 1e-12), P.V_ao, P.p_ao, P.chi)[1]
    assert gas_below == P.V_ao and gas_above == pytest.approx(P.V_ao, rel=1e-9)


def test_leakage_and_signs_of_the_flows():
    kw = dict(V1=P.V1, V_ao=P.V_ao, p_ao=P.p_ao, chi=P.chi, E=P.E, k_leak=P.k_leak, p0=P.p0)
    assert SupplyNode.derivative(P.p0, 0.0, 0.0, 0.0, 0.0, 0.0, **kw) == 0.0
    cap = _capacitance(207e5)
    leak = 1.6e-12 * 205e5  # about 2 L/min
    got = SupplyNode.derivative(207e5, 3e-3, 1e-4, 2e-5, 3e-4, 1e-3, **kw)
    assert got == pytest.approx((3e-3 - 1e-4 - 2e-5 - 3e-4 - 1e-3 - leak) / cap, rel=1e-12)


def test_integrated_flow_equals_stored_volume_across_the_precharge(files):
    # A constant net inflow from 100 bar (gas out) to past 207 bar: the volume pumped in,
    # q * t, must equal the integral of C(p) dp between the end pressures (the oil stored in
    # the line, in the accumulator and as compression). Checked against scipy's quad. The
    # precharge is a located event, so the solver does not step across the jump of C.
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: node, type: supply_node, params: {k_leak: 0}, initial: {p_s: 100 bar}}
          - {id: q, type: constant, params: {value: 1 L/s, unit: "m^3/s"}}
          - {id: zero, type: constant, params: {value: 0, unit: "m^3/s"}}
        connections:
          - {from: q.y, to: node.q_pump}
          - {from: zero.y, to: [node.q_reg, node.q_pilot, node.q_servo, node.q_motor]}
        simulation: {t_end: 3 s, solver: lsoda, rtol: 1e-9, log: {rate: 100 Hz}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    p_end = result["node.p_s"][-1]
    assert p_end > 207e5
    stored, _ = quad(_capacitance, 100e5, p_end, points=[P.p_ao], epsabs=0, epsrel=1e-12)
    # p_s carries the block's atol of 100 Pa (2.7e-8 m^3 of stored oil per step at 207 bar),
    # which dominates rtol 1e-9: over LSODA's ~30 steps that bounds the balance at 3e-4 of
    # the 3 L pumped in; seen 4e-5 (4e-7 with dopri5)
    assert stored == pytest.approx(1e-3 * 3.0, rel=2e-4)
    assert result.stats["events"] == 1  # the precharge, crossed once
    # the gas obeys p V^chi = p_ao V_ao^chi above the precharge
    p, v = result["node.p_s"], result["node.v_gas"]
    gas = p > P.p_ao
    assert np.allclose(p[gas] * v[gas] ** P.chi, P.p_ao * P.V_ao ** P.chi, rtol=1e-12)
    assert np.all(v[~gas] == P.V_ao)


@pytest.mark.parametrize(("value", "word", "field"), [
    ("{chi: 0.5}", "at least", "chi"),
    ("{V1: 0 L}", "positive", "V1"),
    ("{p_ao: -1 bar}", "positive", "p_ao"),
])
def test_bad_parameter_is_one_located_line(files, value, word, field):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: b, type: supply_node, params: {value}}}\n")
    needle = value.strip("{}").split(":")[1].strip()
    with raises_at(CompileError, doc.at(needle), "`b`", f"`{field}`", word):
        rastflow.load(doc.path)
