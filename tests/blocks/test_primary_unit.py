"""System check of the primary unit alone: pump + pilot valve + bleed orifice + supply node.

A constant consumer flow, stepped from 30 to 90 L/min, stands for the secondary unit. The
regulator must hold p_s near its 207 bar set point (physics.md section 5: 205-210 bar during
the sinusoids). Stiff: the pilot spool and control chamber modes reach 1e4-1e5 1/s
(physics.md section 6), so LSODA at rtol 1e-6.

What the model does (and physics.md section 6 calls "marginal"): the control chamber
integrates the pilot flow into stroke and the supply node integrates the stroke into
pressure, with almost no damping in between, so after a load step the pressure rings at
about 8.7 rad/s (period 0.72 s, amplitude +-4 bar here) and decays over tens of seconds.
The checks bound the band and the mean, not a settling time.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

import rastflow
import rastflow.blocks.orifice  # noqa: F401 - registers the block types used below
import rastflow.blocks.pressure_valve  # noqa: F401
import rastflow.blocks.pump  # noqa: F401
import rastflow.blocks.supply  # noqa: F401
from rastflow.blocks.supply import SupplyNode

P_SET = 207e5

# The pump starts where it delivers the 30 L/min plus the leaks (3.08 mm of 20 mm stroke),
# with the control pressure that balances the stroke piston there and p_s at the set point.
PRIMARY = """
    version: 1
    name: primary_unit
    blocks:
      - {id: pump, type: pressure_compensated_pump, initial: {x1: 3.08 mm, p_v: 41.1 bar}}
      - {id: valve, type: pressure_control_valve}
      - {id: bleed, type: orifice}
      - {id: supply, type: supply_node, initial: {p_s: 207 bar}}
      - {id: tank, type: constant, params: {value: 2 bar, unit: Pa}}
      - {id: no_servo, type: constant, params: {value: 0, unit: "m^3/s"}}
      - id: consumer
        type: step
        params: {time: 0.5 s, before: 30 L/min, after: 90 L/min, unit: "m^3/s"}
    connections:
      - {from: supply.p_s, to: [pump.p_s, valve.p_s]}
      - {from: pump.p_v, to: [valve.p_v, bleed.p_a]}
      - {from: tank.y, to: bleed.p_b}
      - {from: valve.q_v, to: pump.q_v}
      - {from: bleed.q, to: pump.q_0}
      - {from: pump.q_p, to: supply.q_pump}
      - {from: pump.q_c2, to: supply.q_reg}
      - {from: valve.q_c1, to: supply.q_pilot}
      - {from: no_servo.y, to: supply.q_servo}
      - {from: consumer.y, to: supply.q_motor}
    simulation: {t_end: 4 s, solver: lsoda, rtol: 1e-6, log: {rate: 1 kHz}}
"""


@pytest.fixture(scope="module")
def primary(tmp_path_factory):
    path = tmp_path_factory.mktemp("primary") / "primary.yaml"
    path.write_text(textwrap.dedent(PRIMARY), encoding="utf-8")
    return rastflow.load(str(path))


@pytest.fixture(scope="module")
def step_run(primary):
    return rastflow.simulate(primary)


def test_holds_the_set_pressure_through_a_load_step(step_run):
    result = step_run
    t, p_s = result.t, result["supply.p_s"]
    before = t < 0.5
    # at 30 L/min, from near equilibrium: within 1 % (seen 207.0-208.0 bar)
    assert np.all(np.abs(p_s[before] - P_SET) < 0.01 * P_SET)
    # through the 60 L/min step: within 3 % (seen 202.3-211.5 bar, -2.3 %/+2.2 %)
    assert np.all(np.abs(p_s - P_SET) < 0.03 * P_SET)
    # averaged over the last two periods of the ringing (1.44 s) the regulator sits on its
    # set point (seen 206.8 bar): the pilot spring and jet force offset it by under 1 %
    tail = t > t[-1] - 1.44
    assert p_s[tail].mean() == pytest.approx(P_SET, rel=0.01)
    assert np.all(np.abs(result["pump.x1"]) < 0.020)  # never saturated: the pump regulates


def test_pump_delivers_the_consumer_flow_on_average(step_run):
    # Over whole periods the stored volume returns (p_s comes back), so the pump's mean
    # delivery is the consumer's 1.5 L/s plus the node leakage and the regulator's draws.
    result = step_run
    t = result.t
    tail = t > t[-1] - 1.44
    leak = SupplyNode.Params().k_leak * (result["supply.p_s"][tail] - 2e5)
    draws = result["pump.q_c2"][tail] + result["valve.q_c1"][tail] + leak
    demand = 1.5e-3 + draws.mean()
    # the 1.44 s window is two periods only to +-2 %, leaving ~C dp / T of the balance
    # (seen 0.1 %)
    assert result["pump.q_p"][tail].mean() == pytest.approx(demand, rel=0.05)


def test_lsoda_and_rosenbrock_agree(primary):
    # two stiff methods of different families on the same 1.5 s: the pressure traces agree
    # to a small fraction of the ringing's 4 bar amplitude (seen 6e-4 bar)
    a = rastflow.simulate(primary, t_end=1.5, solver="lsoda", rtol=1e-6)
    b = rastflow.simulate(primary, t_end=1.5, solver="rosenbrock", rtol=1e-6)
    assert np.max(np.abs(a["supply.p_s"] - b["supply.p_s"])) < 0.1e5
