"""LegacyRegulator (physics.md §7): the command law (fixed and scheduled gain), the
2nd-order Pade delay against its analytic step response, the stroke servo and its rate
limit, and the whole legacy drive holding a tension at rest (its static error in closed
form)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.fixed_motor  # noqa: F401 - registers the block types
import rastflow.blocks.hst_loop  # noqa: F401
import rastflow.blocks.rope_accumulator  # noqa: F401
import rastflow.controllers.legacy_regulator  # noqa: F401
from rastflow.controllers.legacy_regulator import LegacyRegulator as Reg
from rastflow.errors import CompileError

P = Reg.Params()
LBF = 4.44822
ROUNDOFF = 1e-12
D_M = 250e-6 / (2 * math.pi)
Q_FULL = 280e-6 * 1780.0 / 60.0     # D_p omega_p, 8.3067e-3 m^3/s


def _out(F_m, F_set, theta_dot, q2=0.0, eps=0.0, code=0.0, **kw):
    args = dict(K_Fr=P.K_Fr, K_v=P.K_v, F_ref=P.F_ref, F_floor=P.F_floor, D_m=P.D_m,
                D_p=P.D_p, omega_p=P.omega_p, i=P.i, schedule_code=code)
    args.update(kw)
    return Reg.output(F_m, q2, eps, F_set, theta_dot, *args.values())


def _run(files, params, f_set, tension, theta_dot, initial, t_end, solver="lsoda"):
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: reg, type: legacy_regulator, params: {params}, initial: {initial}}}
          - {{id: f_set, type: constant, params: {{value: {f_set}, unit: N}}}}
          - {{id: f, type: constant, params: {{value: {tension}, unit: N}}}}
          - {{id: speed, type: constant, params: {{value: {theta_dot}, unit: rad/s}}}}
        connections:
          - {{from: f_set.y, to: reg.F_set}}
          - {{from: f.y, to: reg.tension}}
          - {{from: speed.y, to: reg.theta_dot}}
        simulation: {{t_end: {t_end}, solver: {solver}, rtol: 1e-10, log: {{rate: 2 kHz}}}}
    """)
    return rastflow.simulate(rastflow.load(doc.path))


def _events(result):
    return [(t_ns / 1e9, rec["message"].split()[1])
            for t_ns, rec in result.events
            if rec["message"].startswith("event ")]


def test_command_hand_computed_fixed_and_scheduled():
    # drum at 10 rad/s: eps_v = 3.979e-5 * 5 * 10 / 8.3067e-3 = 0.23950; tension 3600 N
    # against 850 lbf (3781.0 N): error 180.99 N.
    #   fixed gain (F_ref 1844 lbf = 8202.5 N):  u = 0.9 * 0.23950 + 2 * 180.99 / 8202.5
    #                                              = 0.21555 + 0.04413 = 0.25968
    #   scheduled (F_set):                        u = 0.21555 + 2 * 180.99 / 3781.0 = 0.31128
    f_set = 850 * LBF
    eps_v = D_M * 5 * 10 / Q_FULL
    assert eps_v == pytest.approx(0.23950, abs=1e-5)
    eps, u, u_d, eps_v_out, f_m = _out(3600.0, f_set, 10.0, eps=0.3)
    assert (eps, f_m) == (0.3, 3600.0)
    assert eps_v_out == pytest.approx(eps_v, rel=ROUNDOFF)
    assert u == pytest.approx(0.9 * eps_v + 2 * (f_set - 3600.0) / (1844 * LBF), rel=ROUNDOFF)
    assert u == pytest.approx(0.25968, abs=1e-5)
    assert u_d == u                           # at rest the Pade state q2 is 0
    u_sched = _out(3600.0, f_set, 10.0, code=1.0)[1]
    assert u_sched == pytest.approx(0.9 * eps_v + 2 * (f_set - 3600.0) / f_set, rel=ROUNDOFF)
    assert u_sched == pytest.approx(0.31128, abs=1e-5)
    # clipped to a full stroke; a zero set point is floored at 100 lbf when scheduled
    assert _out(0.0, f_set, 40.0)[1] == 1.0 and _out(9e4, f_set, -40.0)[1] == -1.0
    assert _out(-100.0, 0.0, 0.0, code=1.0)[1] == pytest.approx(2 * 100 / (100 * LBF))


def test_pade_delay_step_response_is_the_analytic_one(files):
    # A constant command u = 0.5 from t = 0 (speed term only, no tension error):
    # P_2(s) = (1 - sT/2 + (sT)^2/12)/(1 + sT/2 + (sT)^2/12) has the step response
    # 1 - 4 sqrt(3) exp(-3t/T) sin(sqrt(3) t/T): from 1 down to -0.40 at 0.30 T and back.
    theta_dot = 0.5 / 0.9 * Q_FULL / (D_M * 5)        # K_v eps_v = 0.5
    f = 850 * LBF
    result = _run(files, "{}", f, f, theta_dot, f"{{F_m: {f}}}", "0.2 s")
    t, u_d = result.t, result["reg.u_d"]
    T = 0.03
    exact = 0.5 * (1 - 4 * math.sqrt(3) * np.exp(-3 * t / T) * np.sin(math.sqrt(3) * t / T))
    np.testing.assert_allclose(result["reg.u"], 0.5, rtol=1e-12)
    # LSODA at rtol 1e-10 with the 1e-8 atol of the (dimensionless) Pade states
    np.testing.assert_allclose(u_d, exact, rtol=0, atol=1e-7)
    assert u_d.min() == pytest.approx(0.5 * (1 - 2 * math.sqrt(3) * math.exp(-math.pi /
                                                                              (2 * math.sqrt(3)))),
                                      abs=1e-4)       # -0.1995 at t = 0.30 T
    assert not _events(result)


def test_stroke_servo_is_a_first_order_lag_below_the_rate_limit(files):
    # no delay, u = 0.05: tau eps' = u - eps, eps = 0.05 (1 - exp(-t / 0.15)); its fastest
    # rate 0.33 1/s is far below the 8.33 1/s limit
    theta_dot = 0.05 / 0.9 * Q_FULL / (D_M * 5)
    f = 850 * LBF
    result = _run(files, "{T_d: 0 s}", f, f, theta_dot, f"{{F_m: {f}}}", "0.5 s")
    t = result.t
    # LSODA at rtol 1e-10, bounded by the 1e-8 atol of the stroke state: allow 1e-7
    np.testing.assert_allclose(result["reg.eps"], 0.05 * (1 - np.exp(-t / 0.15)), rtol=0,
                               atol=1e-7)
    assert not _events(result)


def test_rate_limit_then_lag(files):
    # A fast servo (tau 10 ms) commanded to full stroke (no tension against a 4000 lbf set
    # point: u = 2 * 17793 / 8202.5 = 4.3, clipped to 1):
    # rate-limited at 1/0.12 s until (1 - eps)/tau falls to the limit, at eps = 1 - 0.0833
    # = 0.9167 and t = 0.11 s (logged as the event `rate_high`), then the lag:
    # eps = 1 - 0.0833 exp(-(t - 0.11)/0.01)
    result = _run(files, "{T_d: 0 s, tau: 10 ms}", 4000 * LBF, 0.0, 0.0, "{F_m: 0}", "0.3 s")
    t, eps = result.t, result["reg.eps"]
    rate, tau = 1 / 0.12, 0.01
    t1 = (1 - rate * tau) / rate
    assert t1 == pytest.approx(0.11, rel=1e-12)
    exact = np.where(t < t1, rate * t, 1 - rate * tau * np.exp(-(t - t1) / tau))
    np.testing.assert_allclose(result["reg.u"], 1.0, rtol=0, atol=0)
    # LSODA at rtol 1e-10, bounded by the 1e-8 atol of the stroke state: allow 1e-7
    np.testing.assert_allclose(eps, exact, rtol=0, atol=1e-7)
    hits = _events(result)
    assert [name for _, name in hits] == ["reg.rate_high"]
    assert hits[0][0] == pytest.approx(t1, abs=1e-8)
    assert eps.max() <= 1.0


def test_load_cell_lag(files):
    # F_m starts at 0 under a constant 1000 N: 1000 (1 - exp(-t / 20 ms))
    result = _run(files, "{}", 850 * LBF, 1000.0, 0.0, "{F_m: 0}", "0.1 s")
    np.testing.assert_allclose(result["reg.F_m"], 1000 * (1 - np.exp(-result.t / 0.02)),
                               rtol=0, atol=1e-5)


LEGACY = """
    version: 1
    parameters:
      F0: {value: "1844 lbf", chosen: "set point = F_ref: the regulator's design tension"}
    blocks:
      - {id: f_set, type: constant, params: {value: $F0, unit: N}}
      - {id: v_e, type: constant, params: {value: 0, unit: m/s}}
      - {id: reg, type: legacy_regulator, initial: {F_m: $F0}}
      - {id: loop, type: hst_loop}
      - {id: motor, type: fixed_motor, params: {M_m: 0}}
      - {id: gear, type: gearbox}
      - {id: drum, type: winch_drum, params: {M_w0: 0, mu_F: 0}}
      - {id: acc, type: rope_accumulator, params: {F_cp: 0}}
      - {id: reel_net, type: sum, params: {signs: "+-", unit: m/s}}
      - {id: cable, type: cable, initial: {stretch: 0.0443}}
    connections:
      - {from: f_set.y, to: reg.F_set}
      - {from: cable.tension, to: [reg.tension, drum.tension, acc.tension, acc.F_set]}
      - {from: drum.theta_dot, to: [reg.theta_dot, gear.theta_dot]}
      - {from: reg.eps, to: loop.eps}
      - {from: motor.q_m, to: loop.q_m}
      - {from: loop.p_A, to: motor.p_A}
      - {from: loop.p_B, to: motor.p_B}
      - {from: gear.M_g, to: motor.M_g}
      - {from: motor.omega, to: gear.phi_dot}
      - {from: gear.M_drum, to: drum.M_drum}
      - {from: drum.v_reel, to: reel_net.in1}
      - {from: acc.v_s, to: reel_net.in2}
      - {from: reel_net.y, to: cable.v_reel}
      - {from: v_e.y, to: cable.v_e}
    simulation: {t_end: 15 s, solver: rosenbrock, rtol: 1e-8, log: {rate: 100 Hz}}
"""


def test_legacy_drive_holds_a_tension_with_its_leakage_error(files):
    # The whole legacy drive (fixed gain, fixed precharge, defaults but no Coulomb friction)
    # started with the cable at 8195.5 N but the loop unpressurised (at the charge pressure),
    # cable end fixed, set point 1844 lbf. Coulomb friction is off because with it the drive
    # hunts at rest: the 800 N seal friction (tanh band 1 cm/s) locks the accumulator for
    # small motions, and K_Fr = 2 on the bare cable is unstable (physics.md §7, pitfalls), so
    # it settles on a limit cycle (about +-90 N, 11 s) instead of a steady state. At rest
    # the regulator is proportional in tension (theta_dot = 0), so the pump must keep a
    # stroke eps_ss that replaces the loop's leakage, and that needs a tension error:
    #   F = F_set - eps_ss F_ref / K_Fr
    #   eps_ss D_p omega_p = (k_lp + k_lm) dp + k_ext p_A           (line A)
    #   dp = F R_w / (i D_m (eta + 1/eta)/2)                        (drum, gear, motor)
    #   p_B = (K_ck p_ch - k_ext dp) / (K_ck + 2 k_ext)              (line B, check open)
    # a fixed point in F solved below; the accumulator sits where F_gas = n F.
    doc = files.write("legacy.yaml", LEGACY)
    result = rastflow.simulate(rastflow.load(doc.path))
    f_set = f = 1844 * LBF
    for _ in range(50):
        dp = f * 0.15 / (5 * D_M * 0.5 * (0.95 + 1 / 0.95))
        p_b = (3.3e-9 * 20e5 - 2e-12 * dp) / (3.3e-9 + 4e-12)
        eps_ss = (2e-11 * dp + 2e-12 * (p_b + dp)) / Q_FULL
        f = f_set - eps_ss * f_set / 2.0
    assert f_set - f == pytest.approx(68.5, abs=0.1)     # 15.4 lbf below the set point
    # the slowest closed-loop mode (a ~1.5 s decay) has died out by 15 s to well below
    # 1e-3 N (checked by the drift over the last second)
    tension = result["cable.tension"]
    assert abs(tension[-1] - tension[-101]) < 1e-3
    # the cable stretch's atol (1e-8 m, 2e-3 N through k_f) bounds the tension: allow 1e-2 N
    assert tension[-1] == pytest.approx(f, abs=1e-2)
    assert result["reg.eps"][-1] == pytest.approx(eps_ss, rel=1e-5)
    assert result["loop.p_B"][-1] == pytest.approx(p_b, abs=1.0)
    # the motor still creeps at ~5e-6 rad/s, which the eta_hm part of the tanh friction
    # (12.5 N m over 0.5 rad/s) turns into ~3 Pa, on top of the tension's ~3e-3 N (2 Pa)
    assert result["loop.dp"][-1] == pytest.approx(dp, abs=20.0)
    x_eq = 20e-3 / 7.853981633974483e-3 * (1 - (42e5 * 7.853981633974483e-3 / (4 * f))
                                            ** (1 / 1.4))
    assert result["acc.x_p"][-1] == pytest.approx(x_eq, abs=1e-6)
    assert result["drum.theta_dot"][-1] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize(("param", "value", "word"), [
    ("tau", "0 s", "positive"),
    ("T_d", "-30 ms", "negative"),
    ("t_stroke", "0 s", "positive"),
    ("schedule", "relative", "none, tension_set"),
])
def test_bad_parameter_is_one_located_line(files, param, value, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: r, type: legacy_regulator, params: {{{param}: "
                                f"{value}}}}}\n")
    with raises_at(CompileError, doc.at(value), "`r`", f"`{param}`", word):
        rastflow.load(doc.path)
