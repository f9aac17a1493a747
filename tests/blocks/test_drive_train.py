"""System test: motor stand-in + gearbox + drum + cable conserve or dissipate energy.

The motor is a second ``winch_drum`` used as a bare inertia ``I_m`` (no tension, its own
friction set to the motor's) driven by a constant torque ``M0`` minus the gear torque: the
real VariableMotor is a hydraulic block of its own. The train starts in static equilibrium
under ``M0`` (twist ``M0 / k_g``, stretch ``i M0 / (R_w k_f)``) with the motor spun up to
10 rad/s, which excites the gear and cable-drum modes. The cable end is held (``v_e = 0``),
so the only work done on the train is the motor's, ``W = M0 (phi - phi(0))``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

import rastflow
import rastflow.blocks.cable  # noqa: F401 - registers the blocks
import rastflow.blocks.gearbox  # noqa: F401
import rastflow.blocks.heave  # noqa: F401
import rastflow.blocks.winch  # noqa: F401

M0, I_M, I_W, I_RATIO, R_W, K_G, K_F = 100.0, 0.06, 1.5, 5.0, 0.15, 1e5, 1.85e5

FRICTIONLESS = {"motor": "c_w: 0, M_w0: 0, mu_F: 0", "gear": "c_g: 0",
                "drum": "c_w: 0, M_w0: 0, mu_F: 0", "cable": "c_f: 0"}
# physics.md §2: motor c_m = 0.1, M_m = 2.5 (v_eps 0.5 rad/s); gear c_g = 50; drum c_w = 5,
# M_w = 15 + 0.004 F R_w; cable c_f = 4000
PAPER = {"motor": "c_w: 0.1, M_w0: 2.5, mu_F: 0, v_eps: 0.5", "gear": "c_g: 50",
         "drum": "", "cable": "c_f: 4000"}


def _train(files, params):
    twist0 = M0 / K_G
    stretch0 = I_RATIO * M0 / (R_W * K_F)
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: torque, type: constant, params: {{value: {M0}, unit: "N*m"}}}}
          - {{id: free, type: constant, params: {{value: 0, unit: N}}}}
          - {{id: net, type: sum, params: {{signs: "+-", unit: "N*m"}}}}
          - {{id: motor, type: winch_drum, params: {{I_w: {I_M}, {params['motor']}}},
             initial: {{theta_dot: 10}}}}
          - {{id: gear, type: gearbox, params: {{{params['gear']}}}, initial: {{twist: {twist0}}}}}
          - {{id: drum, type: winch_drum, params: {{{params['drum']}}}}}
          - {{id: cable, type: cable, params: {{{params['cable']}}},
             initial: {{stretch: {stretch0}}}}}
          - {{id: end, type: cable_end_velocity, params: {{V_pk: 0}}}}
        connections:
          - {{from: torque.y, to: net.in1}}
          - {{from: gear.M_g, to: net.in2}}
          - {{from: net.y, to: motor.M_drum}}
          - {{from: free.y, to: motor.tension}}
          - {{from: motor.theta_dot, to: gear.phi_dot}}
          - {{from: drum.theta_dot, to: gear.theta_dot}}
          - {{from: gear.M_drum, to: drum.M_drum}}
          - {{from: cable.tension, to: drum.tension}}
          - {{from: drum.v_reel, to: cable.v_reel}}
          - {{from: end.v_e, to: cable.v_e}}
        simulation: {{t_end: 0.3 s, solver: dopri5, rtol: 1e-10, atol: 1e-10,
                      log: {{rate: 10 kHz}}}}
    """)
    result = rastflow.simulate(rastflow.load(doc.path))
    energy = (0.5 * I_M * result["motor.theta_dot"]**2 + 0.5 * I_W * result["drum.theta_dot"]**2
              + result["gear.energy"] + result["cable.energy"])
    work = M0 * result["motor.theta"]
    return result, energy - work


def test_frictionless_train_conserves_energy(files):
    result, balance = _train(files, FRICTIONLESS)
    assert np.all(result["cable.tension"] > 0.0)       # stays taut: no clamp involved
    assert np.ptp(result["gear.M_g"]) > 50.0             # the gear mode is well excited
    # Kinetic + elastic - work holds to the integration error. Dopri5 at rtol 1e-10 is then
    # limited by the blocks' absolute tolerances, a tenth of their declared ones with atol
    # 1e-10 (1e-7 on speeds and angles, 1e-11 rad of twist, 1e-9 m of stretch): about 1e-6 J
    # per 0.1 s here, against 3 J of kinetic energy (3e-5 J in all at the declared ones,
    # since the step control holds the error at its tolerance, not at a sixth of it).
    assert np.max(np.abs(balance - balance[0])) < 1e-5


def test_friction_dissipates_what_the_losses_say(files):
    result, balance = _train(files, PAPER)
    # every dissipative term takes energy out: E - W never rises (beyond the 1e-6 J
    # integration noise of the frictionless case) and falls by a good part of the 3 J
    assert np.all(np.diff(balance) <= 1e-6)
    assert balance[0] - balance[-1] > 1.0
    # and the fall is the time integral of the loss powers computed from the outputs
    phi_dot, theta_dot = result["motor.theta_dot"], result["drum.theta_dot"]
    tension = result["cable.tension"]
    m_w = 15.0 + 0.004 * tension * R_W
    loss = (result["gear.power_loss"]
            + 0.1 * phi_dot**2 + 2.5 * np.tanh(phi_dot / 0.5) * phi_dot
            + 5.0 * theta_dot**2 + m_w * np.tanh(theta_dot / 0.1) * theta_dot
            + (tension - K_F * result["cable.stretch"]) * result["cable.stretch_rate"])
    assert np.all(loss >= -1e-9)
    dissipated = cumulative_simpson(loss, x=result.t, initial=0.0)
    # Simpson's rule on the 0.1 ms log grid: the fastest content is the gear mode (about
    # 580 rad/s on the motor side), relative error ~ (w h)^4 / 180 = 6e-8; the 1e-6 J
    # integration noise dominates
    assert balance[0] - balance == pytest.approx(dissipated, abs=1e-5)
