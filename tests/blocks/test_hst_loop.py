"""HSTLoop (physics.md §7): line balances, charge check valves, cross-port reliefs, and the
closed hydrostatic loop with a fixed motor holding a speed against a constant torque.

Steady states are solved here from the equations written out independently of the block
(numpy linear solves with the valve regions stated), and compared with simulations.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.fixed_motor  # noqa: F401 - registers the block types
import rastflow.blocks.hst_loop  # noqa: F401
from rastflow.blocks.hst_loop import HSTLoop
from rastflow.errors import CompileError, UnitError

P = HSTLoop.Params()
GAIN = 1.4e9 / 4e-3                      # E / V_l, 3.5e11 Pa/m^3
Q_FULL = 280e-6 * 1780.0 / 60.0          # D_p omega_p: 280 cc/rev at 1780 rpm, 8.307e-3 m^3/s
ROUNDOFF = 1e-12


def _run(files, text):
    doc = files.write("d.yaml", text)
    return rastflow.simulate(rastflow.load(doc.path))


def _events(result, name=None):
    """(t in s, name) of the engine's event records."""
    out = []
    for t_ns, rec in result.events:
        words = rec["message"].split()
        if words[0] == "event" and (name is None or words[1] == name):
            out.append((t_ns / 1e9, words[1]))
    return out


def _kernel_args(**kw):
    names = ("D_p", "omega_p", "V_l", "E", "k_lp", "k_ext", "p0", "p_ch", "K_ck", "p_rel",
             "K_rel")
    args = {n: getattr(P, n) for n in names}
    args["relief_code"] = 0.0
    args.update(kw)
    return args


def test_defaults_are_physics_md():
    assert P.D_p * P.omega_p == pytest.approx(Q_FULL, rel=ROUNDOFF)
    assert Q_FULL * 60e3 == pytest.approx(498.4, abs=0.05)      # L/min at full stroke
    assert P.E / P.V_l == pytest.approx(GAIN, rel=ROUNDOFF)


def test_line_balances_hand_computed():
    # eps 0.5, motor drawing 3e-3 m^3/s (180 L/min), p_A 200 bar, p_B at the charge pressure:
    # Q_p = 0.5 * 8.3067e-3 - 1e-11 * 180e5 = 3.97333e-3, external leak 2e-12 * 200e5 = 4e-5
    # dp_A/dt = 3.5e11 (3.97333e-3 - 3e-3 - 4e-5) = 3.2667e8 Pa/s
    # dp_B/dt = 3.5e11 (3e-3 - 3.97333e-3 - 4e-6) = -3.4207e8 Pa/s (check valve just shut)
    q_p = 0.5 * Q_FULL - 1e-11 * 180e5
    assert q_p == pytest.approx(3.97333e-3, rel=1e-5)
    dp_a, dp_b = HSTLoop.derivative(200e5, 20e5, 0.5, 3e-3, **_kernel_args())
    assert dp_a == pytest.approx(GAIN * (q_p - 3e-3 - 4e-5), rel=ROUNDOFF)
    assert dp_a == pytest.approx(3.2667e8, rel=1e-4)
    assert dp_b == pytest.approx(GAIN * (3e-3 - q_p - 4e-6), rel=ROUNDOFF)
    out = HSTLoop.output(200e5, 20e5, 0.5, P.D_p, P.omega_p, P.k_lp, P.p0, P.p_ch, P.K_ck,
                         P.p_rel, P.K_rel, 0.0)
    p_a, p_b, dp, q_pump, q_relief, q_charge, power = out
    assert (p_a, p_b, dp) == (200e5, 20e5, 180e5)
    assert q_pump == pytest.approx(q_p, rel=ROUNDOFF)
    assert q_relief == 0.0 and q_charge == 0.0
    assert power == pytest.approx(180e5 * q_p, rel=ROUNDOFF)     # 71.5 kW


def test_valve_laws_at_their_corners():
    # 1 bar below the charge pressure the check valve gives 3.3e-9 * 1e5 = 3.3e-4 m^3/s
    # (20 L/min); 10 bar over the relief setting the relief passes 8.3e-3 (500 L/min)
    out = HSTLoop.output(360e5, 19e5, 0.0, P.D_p, P.omega_p, 0.0, P.p0, P.p_ch, P.K_ck,
                         P.p_rel, P.K_rel, 0.0)
    assert out[5] * 60e3 == pytest.approx(19.8, rel=ROUNDOFF)
    assert out[4] * 60e3 == pytest.approx(498.0, rel=ROUNDOFF)
    # exactly at the settings both are closed; the event functions are zero there
    at = HSTLoop.output(350e5, 20e5, 0.0, P.D_p, P.omega_p, 0.0, P.p0, P.p_ch, P.K_ck,
                        P.p_rel, P.K_rel, 0.0)
    assert at[4] == 0.0 and at[5] == 0.0
    assert HSTLoop.crossings(350e5, 20e5, P.p0, P.p_ch, P.p_rel, 0.0) == (-330e5, 0.0,
                                                                          0.0, -330e5)
    # a differential relief opens 350 bar above the other line, not above the case
    assert HSTLoop.crossings(365e5, 20e5, P.p0, P.p_ch, P.p_rel, 1.0)[2] == -5e5


def test_charge_valve_refills_a_low_line(files):
    # Pump at zero stroke, motor blocked, no pump cross leak (k_lp 0): the lines decouple.
    # B starts at 10 bar with its check valve open: dp/dt = G (K_ck (p_ch - p) - k_ext p),
    # an exponential to p_inf = K_ck p_ch / (K_ck + k_ext) = 19.988 bar at the rate
    # lambda = G (K_ck + k_ext) = 1155.7 1/s. A starts at 50 bar and leaks down through k_ext
    # alone (time constant V_l / (E k_ext) = 1.4286 s) until it crosses p_ch at
    # t = 1.4286 ln(50/20) = 1.309 s, where its check valve opens (event) and holds it there.
    result = _run(files, """
        version: 1
        blocks:
          - {id: loop, type: hst_loop, params: {k_lp: 0}, initial: {p_A: 50 bar, p_B: 10 bar}}
          - {id: eps, type: constant, params: {value: 0}}
          - {id: q_m, type: constant, params: {value: 0, unit: m^3/s}}
        connections:
          - {from: eps.y, to: loop.eps}
          - {from: q_m.y, to: loop.q_m}
        simulation: {t_end: 2 s, solver: lsoda, rtol: 1e-10, log: {rate: 1 kHz}}
    """)
    t, p_a, p_b = result.t, result["loop.p_A"], result["loop.p_B"]
    k_ck, k_ext, p_ch = 3.3e-9, 2e-12, 20e5
    p_inf = k_ck * p_ch / (k_ck + k_ext)
    lam = GAIN * (k_ck + k_ext)
    assert p_inf == pytest.approx(19.988e5, rel=1e-5) and lam == pytest.approx(1155.7, rel=1e-4)
    # the block's pressure atol (100 Pa) bounds the local error, not rtol 1e-10: allow 100 Pa
    # on the 10 bar transient (1e-4 of it) and 1 Pa once settled
    np.testing.assert_allclose(p_b, p_inf + (10e5 - p_inf) * np.exp(-lam * t), rtol=0,
                               atol=100.0)
    t_cross = 4e-3 / (1.4e9 * k_ext) * math.log(50.0 / 20.0)
    assert t_cross == pytest.approx(1.309, abs=1e-3)
    before = t < t_cross
    # over ~1.3 s the local errors (each within the 100 Pa atol) add up: allow 1e-4 relative
    np.testing.assert_allclose(p_a[before], 50e5 * np.exp(-t[before] * 1.4e9 * k_ext / 4e-3),
                               rtol=1e-4)
    hits = _events(result)
    assert [name for _, name in hits] == ["loop.charge_a"]   # B's valve never closes
    # located on the integrated p_A, whose global error (~1e-4 relative, above) is ~200 Pa
    # there; the pressure falls at 14 bar/s, so that is ~1e-4 s
    assert hits[0][0] == pytest.approx(t_cross, abs=1e-4)
    assert p_a[-1] == pytest.approx(p_inf, abs=1.0)
    # the charge flow replaces exactly what the two lines leak to the case
    assert result["loop.q_charge"][-1] == pytest.approx(2 * k_ext * p_inf, rel=1e-5)


@pytest.mark.parametrize("reference", ["case", "other_line"])
def test_relief_cracks_and_caps_a_blocked_motor(files, reference):
    # Half stroke into a blocked motor: line A rises at about G * 0.5 Q_full = 1.45e9 Pa/s,
    # the relief A -> B cracks after ~(350 - 20) bar / 1.45e9 = 23 ms and then passes the
    # whole pump flow; B stays fed through its check valve. The steady state is linear in
    # (p_A, p_B) once the valve regions are known (A: relief open, check shut; B: check
    # open, relief shut):
    #   A: q0 - k_lp (p_A - p_B) - k_ext p_A - K_rel (p_A - ref - p_rel) = 0
    #   B: -q0 + k_lp (p_A - p_B) - k_ext p_B + K_ck (p_ch - p_B) + K_rel (...) = 0
    # with ref = 0 (case) or p_B (other_line).
    result = _run(files, f"""
        version: 1
        blocks:
          - {{id: loop, type: hst_loop, params: {{relief_reference: {reference}}}}}
          - {{id: eps, type: constant, params: {{value: 0.5}}}}
          - {{id: q_m, type: constant, params: {{value: 0, unit: m^3/s}}}}
        connections:
          - {{from: eps.y, to: loop.eps}}
          - {{from: q_m.y, to: loop.q_m}}
        simulation: {{t_end: 0.25 s, solver: lsoda, rtol: 1e-9, log: {{rate: 1 kHz}}}}
    """)
    q0, k_lp, k_ext, k_ck, k_rel = 0.5 * Q_FULL, 1e-11, 2e-12, 3.3e-9, 8.3e-9
    p_ch, p_rel = 20e5, 350e5
    r = 1.0 if reference == "other_line" else 0.0          # K_rel coefficient of p_B
    a = np.array([[-k_lp - k_ext - k_rel, k_lp + r * k_rel],
                  [k_lp + k_rel, -k_lp - k_ext - k_ck - r * k_rel]])
    b = np.array([-q0 - k_rel * p_rel, q0 - k_ck * p_ch + k_rel * p_rel])
    p_a, p_b = np.linalg.solve(a, b)
    # the override is about q0 / K_rel = 5 bar, less the ~10 % the leaks take at 355 bar
    cracked = p_a - r * p_b - p_rel
    assert 0.85 * q0 / k_rel < cracked < q0 / k_rel
    # 0.25 s is > 200 time constants of the slowest (charge, 0.9 ms) open-valve mode
    assert result["loop.p_A"][-1] == pytest.approx(p_a, abs=1.0)
    assert result["loop.p_B"][-1] == pytest.approx(p_b, abs=1.0)
    assert result["loop.q_relief"][-1] == pytest.approx(k_rel * cracked, rel=1e-6)
    # flow continuity at steady state: what leaves the loop to the case is recharged
    assert result["loop.q_charge"][-1] == pytest.approx(k_ext * (p_a + p_b), rel=1e-6)
    cracks = [t for t, name in _events(result, "loop.relief_ab")]
    assert len(cracks) == 1
    # the line holds the pump flow less the leaks: between the bare 22.7 ms (or 24.1 ms
    # for the differential relief's higher setting) and a few per cent more
    t_bare = (p_rel + r * p_ch - p_ch) / (GAIN * q0)
    assert t_bare < cracks[0] < 1.08 * t_bare
    assert not _events(result, "loop.relief_ba")


def test_pump_and_motor_hold_a_speed_against_a_constant_torque(files):
    # Closed loop at half stroke driving the fixed motor against 400 N m. At the steady
    # state (tanh(omega / 0.5) = 1 to double precision at ~100 rad/s) the unknowns
    # (omega, p_A, p_B) solve the linear system
    #   shaft: D_m (p_A - p_B) eta - c_m omega - M_m = M_load
    #   A:     q0 - (k_lp + k_lm)(p_A - p_B) - D_m omega - k_ext p_A = 0
    #   B:     -q0 + (k_lp + k_lm)(p_A - p_B) + D_m omega - k_ext p_B + K_ck (p_ch - p_B) = 0
    result = _run(files, """
        version: 1
        blocks:
          - {id: loop, type: hst_loop}
          - {id: motor, type: fixed_motor}
          - {id: eps, type: constant, params: {value: 0.5}}
          - {id: load, type: constant, params: {value: 400, unit: N*m}}
        connections:
          - {from: eps.y, to: loop.eps}
          - {from: motor.q_m, to: loop.q_m}
          - {from: loop.p_A, to: motor.p_A}
          - {from: loop.p_B, to: motor.p_B}
          - {from: load.y, to: motor.M_g}
        simulation: {t_end: 3 s, solver: lsoda, rtol: 1e-9, log: {rate: 1 kHz}}
    """)
    d_m, eta, c_m, m_m, load = 250e-6 / (2 * math.pi), 0.95, 0.10, 2.5, 400.0
    q0, k_l, k_ext, k_ck, p_ch = 0.5 * Q_FULL, 2e-11, 2e-12, 3.3e-9, 20e5
    a = np.array([[-c_m, d_m * eta, -d_m * eta],
                  [-d_m, -k_l - k_ext, k_l],
                  [d_m, k_l, -k_l - k_ext - k_ck]])
    b = np.array([load + m_m, -q0, q0 - k_ck * p_ch])
    omega, p_a, p_b = np.linalg.solve(a, b)
    # ~98 rad/s: the ideal 104 rad/s (1000 rpm) less the 6 % the 106 bar cross leaks take
    assert 0.9 * q0 / d_m < omega < q0 / d_m
    # ~109 bar: the load plus the motor's own friction (c_m omega + M_m = 12 N m) over D_m eta
    assert p_a - p_b == pytest.approx((load + 12.3) / (d_m * eta), rel=1e-3)
    # the loop rings at ~136 rad/s with damping ratio ~0.05 (leakage): 3 s is 20 decay
    # times, so the residual transient is ~1e-9 of the 100 rad/s start-up step
    assert result["motor.omega"][-1] == pytest.approx(omega, rel=1e-7)
    assert result["loop.p_A"][-1] == pytest.approx(p_a, abs=1.0)
    assert result["loop.p_B"][-1] == pytest.approx(p_b, abs=1.0)
    # power at the steady state: the pump's hydraulic power dp q_p reaches the motor less
    # dp times the external leak of line A (line A's balance: q_p - q_m = k_ext p_A)
    dp = p_a - p_b
    assert result["motor.power"][-1] == pytest.approx(dp * (d_m * omega + 1e-11 * dp),
                                                      rel=1e-6)
    # (a 280 W difference of two 43 kW powers, each good to ~1e-7: 2e-5 of it; allow 1e-4)
    assert result["loop.power"][-1] - result["motor.power"][-1] == pytest.approx(
        dp * k_ext * p_a, rel=1e-4)
    # shaft power out is the hydraulic power in, less eta_hm and the leakage
    shaft = result["motor.torque"][-1] * result["motor.omega"][-1]
    assert shaft == pytest.approx(eta * dp * d_m * omega, rel=1e-6)
    assert not _events(result, "loop.relief_ab") and not _events(result, "loop.relief_ba")


@pytest.mark.parametrize(("param", "value", "error", "word"), [
    ("V_l", "0 L", CompileError, "positive"),
    ("K_ck", "-1e-9 m^3/(s*Pa)", CompileError, "positive"),
    ("D_p", "280 cc", UnitError, "dimension"),
    ("p_rel", "15 bar", CompileError, "p_ch"),
    ("relief_reference", "tank", CompileError, "case, other_line"),
])
def test_bad_parameter_is_one_located_line(files, param, value, error, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n"
                                f"  - {{id: h, type: hst_loop, params: {{{param}: {value}}}}}\n")
    with raises_at(error, doc.at(value), "`h`", word):
        rastflow.load(doc.path)
