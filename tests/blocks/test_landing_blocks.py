"""The landing study's blocks against closed forms: helicopter, probe and cable, touchdown,
ship motion and the quiescent selector, the air wake's Dryden forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rastflow.blocks.airwake import AirWake, dryden_low_altitude, first_order, second_order_gain
from rastflow.blocks.helicopter import HelicopterHover, body_to_deck, deck_to_body
from rastflow.blocks.probe_cable import CableLoad, ConstantTensionCable, ProbeKinematics
from rastflow.blocks.ship_motion import (
    ShipMotion,
    bretschneider,
    quiescent_start,
    response_shape,
    wave_train,
)
from rastflow.blocks.touchdown import DeckTouchdown, height_over_deck

G = 9.80665


def _heli_rates(**kw):
    p = HelicopterHover.Params()
    state = dict(u=0.0, v=0.0, w=0.0, phi=0.0, theta=0.0, p=0.0, q=0.0, e_phi=0.0,
                 e_theta=0.0, T=p.m * p.g)
    inputs = dict(e_phi_cmd=0.0, e_theta_cmd=0.0, T_cmd=p.m * p.g, u_air=0.0, v_air=0.0,
                  w_air=0.0, F_cx=0.0, F_cy=0.0, F_cz=0.0, M_cx=0.0, M_cy=0.0)
    state.update({k: v for k, v in kw.items() if k in state})
    inputs.update({k: v for k, v in kw.items() if k in inputs})
    return np.array(HelicopterHover.derivative(
        *state.values(), *inputs.values(), p.m, p.I_xx, p.I_yy, p.h_R, p.k_hub, p.tau_f,
        p.tau_T, p.X_u, p.Y_v, p.Z_w, p.M_u, p.L_v, p.M_q, p.L_p, p.g)), p


def test_rotations_are_inverse_and_match_small_angles():
    v = np.array(body_to_deck(0.1, -0.2, 1.0, 2.0, 3.0))
    np.testing.assert_allclose(deck_to_body(0.1, -0.2, *v), [1.0, 2.0, 3.0], atol=1e-14)
    assert np.linalg.norm(v) == pytest.approx(math.sqrt(14.0))
    # a small pitch tips the thrust (0, 0, -T) forward by -T theta in x
    x, _, _ = body_to_deck(0.0, 1e-6, 0.0, 0.0, -1.0)
    assert x == pytest.approx(-1e-6, rel=1e-9)


def test_hover_trim_is_at_rest():
    rates, _ = _heli_rates()
    np.testing.assert_allclose(rates, 0.0, atol=1e-12)


def test_held_disc_tilt_accelerates_at_minus_g_tilt():
    e = 0.01
    rates, _ = _heli_rates(e_theta=e, e_theta_cmd=e)
    assert rates[3] == pytest.approx(-G * e, rel=1e-4)        # du/dt = -g e_theta
    _, p = _heli_rates()
    m_e = p.m * p.g * p.h_R * (1 + p.k_hub)
    assert rates[9] == pytest.approx(m_e * e / p.I_yy, rel=1e-12)   # dq/dt = M_e e / I_yy
    rates, _ = _heli_rates(e_phi=e, e_phi_cmd=e)
    assert rates[4] == pytest.approx(G * e, rel=1e-4)          # dv/dt = +g e_phi


def test_pitch_damping_and_flapping_lag_closed_form():
    rates, p = _heli_rates(q=0.1)
    assert rates[9] == pytest.approx(p.M_q * 0.1)               # q' = M_q q
    rates, p = _heli_rates(e_theta_cmd=0.02)
    assert rates[11] == pytest.approx(0.02 / p.tau_f)           # tau_f e' = e_cmd - e
    rates, p = _heli_rates(T_cmd=p.m * p.g + 1000.0)
    assert rates[12] == pytest.approx(1000.0 / p.tau_T)
    # the air-relative velocity: a head wind alone is a drag force m X_u (0 - u_air)
    rates, p = _heli_rates(u_air=-10.0)
    assert rates[3] == pytest.approx(p.X_u * 10.0)
    assert rates[9] == pytest.approx(p.M_u * 10.0)


def test_probe_kinematics_geometry_and_rate():
    # level, probe 1.5 m below the CG at (0.3, 0, -4.5): probe at (0, 0, -3), L = 3 m up
    out = ProbeKinematics.output(0.3, 0, -4.5, 0, 0, 0.5, 0, 0, 0, 0, *(0.0,) * 6, -0.3, 1.5)
    px, py, pz, pu, pv, pw, L, L_dot, ex, ey, ez, h = out
    assert (px, py, pz, L, h) == pytest.approx((0.0, 0.0, -3.0, 3.0, 3.0))
    assert (ex, ey, ez) == pytest.approx((0.0, 0.0, 1.0))
    assert L_dot == pytest.approx(-0.5)          # sinking at 0.5 m/s shortens the cable
    # a pitch rate moves the probe (below the CG) aft: v = q h_p forward? omega x r_p
    out = ProbeKinematics.output(0, 0, -4.5, 0, 0, 0, 0, 0, 0, 0.2, *(0.0,) * 6, 0.0, 1.5)
    assert out[3] == pytest.approx(0.2 * 1.5)     # nose-up rate swings the probe forward
    # the trap rising at 1 m/s shortens the cable at 1 m/s
    out = ProbeKinematics.output(0, 0, -4.5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -1.0,
                                 0.0, 1.5)
    assert out[7] == pytest.approx(-1.0)


def test_cable_load_pull_aft_below_cg_pitches_nose_down():
    # cable 45 deg aft-down from a probe 1.5 m below the CG: F_b = F (-0.707, 0, 0.707)
    s = math.sqrt(0.5)
    fx, fy, fz, mx, my = CableLoad.output(1000.0, -s, 0.0, s, 0.0, 0.0, 0.0, 1.5)
    assert (fx, fy, fz) == pytest.approx((-1000 * s, 0.0, 1000 * s))
    assert my == pytest.approx(1.5 * -1000 * s)   # nose down: the "upsetting cue"
    assert mx == pytest.approx(0.0)
    # a vertical pull at a probe aft of the CG pitches the nose up: -x_p F_z
    *_, my = CableLoad.output(1000.0, 0.0, 0.0, 1.0, 0.0, 0.0, -0.3, 1.5)
    assert my == pytest.approx(300.0)
    assert CableLoad.output(-5.0, 0, 0, 1, 0, 0, 0, 1)[2] == 0.0    # a cable only pulls
    assert ConstantTensionCable.output(2.0, 1000.0, 50.0) == pytest.approx(1100.0)


def test_height_over_a_tilted_deck():
    # deck pitched bow up by a: a point 1 m forward of the trap, level with it, is below
    # the deck by sin(a) (z down, deck normal tilted)
    a = 0.05
    h, _ = height_over_deck(1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0, a, 0.0, 0.0)
    assert h == pytest.approx(-math.sin(a))
    # straight above a level trap, sinking at 1 m/s onto a deck rising at 0.5 m/s
    h, h_dot = height_over_deck(0, 0, -2.0, 0, 0, 1.0, 0, 0, 0, 0, 0, -0.5, 0, 0, 0, 0)
    assert (h, h_dot) == pytest.approx((2.0, -1.5))
    # the touchdown point in deck axes and the sink rate, from the reset
    landed, t, x, y, sink = DeckTouchdown.reset(0.0, 3.0, 0.4, -0.2, 0.0, 0, 0, 1.0,
                                                0, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0)
    assert (landed, t, x, y, sink) == pytest.approx((1.0, 3.0, 0.4, -0.2, 1.0))
    # unarmed before t_arm
    assert DeckTouchdown.crossings(1.0, 0.0, 0, 0, 5.0, 0, 0, 0, 0, 0, 2.0) == 1.0


def test_bretschneider_integrates_to_hs_squared_over_16():
    w = np.linspace(0.05, 20.0, 400_000)
    m0 = np.trapezoid(bretschneider(w, 3.25, 9.7), w)
    assert m0 == pytest.approx(3.25**2 / 16.0, rel=2e-3)
    peak = w[np.argmax(bretschneider(w, 3.25, 9.7))]
    assert peak == pytest.approx(2 * math.pi / 9.7, rel=1e-3)
    assert abs(response_shape(np.array([0.0]), 10.0, 0.1)[0]) == pytest.approx(1.0)


def test_wave_train_levels_and_closed_form_rates():
    rng = np.random.default_rng(5)
    omega, psi, amps = wave_train(rng, 100, 0.3, 2.0, 3.25, 9.7,
                                  [(8.0, 0.3, 0.7), (10.0, 0.08, 0.07), (7.5, 0.3, 0.026)])
    for (a_s, a_c), sigma in zip(amps, (0.7, 0.07, 0.026), strict=True):
        assert math.sqrt(0.5 * np.sum(a_s**2 + a_c**2)) == pytest.approx(sigma)
    p = ShipMotion.Params()
    (hs, hc), (rs, rc), (ps, pc) = amps
    args = (omega, psi, hs, hc, rs, rc, ps, pc, 0.0, p.x_t, p.z_t)
    t, dt = 12.3, 1e-6
    now = np.array(ShipMotion.output(t, *args))
    rate = (np.array(ShipMotion.output(t + dt, *args)) -
            np.array(ShipMotion.output(t - dt, *args))) / (2 * dt)
    np.testing.assert_allclose(rate[:3], now[3:6], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(rate[6:9], now[9:12], rtol=1e-6, atol=1e-9)
    # the trap 45 m aft: bow-up pitch puts it down by 45 theta
    assert now[8] == pytest.approx(-now[2] * p.x_t - now[0])


def test_quiescent_start_lies_in_a_calm_window():
    t = np.arange(0.0, 200.0, 0.1)
    calm = (t > 100) & (t < 120)
    x = np.where(calm, 0.05, 1.0) * np.sin(2.0 * t)
    rng = np.random.default_rng(0)
    starts = [quiescent_start(t, x, x, x, 8.0, 5.0, rng) for _ in range(20)]
    assert all(100 <= s <= 112 for s in starts)


def test_ship_draw_is_seeded_and_puts_the_quiescent_start_at_t_land():
    block = ShipMotion()
    a = block.draw(np.random.default_rng(1))
    b = block.draw(np.random.default_rng(1))
    assert all(np.array_equal(a[k], b[k]) for k in a)
    start = a["t0"] + block.params.t_land
    assert block.params.search_from <= start <= block.params.search_to


def test_dryden_forms():
    su, sv, sw, L_uv, L_w = dryden_low_altitude(12.86, 36 * 0.3048)
    assert sw == pytest.approx(1.286)
    assert su / sw == pytest.approx(1 / (0.177 + 0.000823 * 36) ** 0.4)
    assert L_w == pytest.approx(36 * 0.3048)
    # exact AR(1): stationary variance 1, lag-1 correlation exp(-dt V / L)
    a, b = first_order(0.1)
    assert b * b / (1 - a * a) == pytest.approx(1.0)
    # the second-order form: a simulated long record has unit variance after the gain
    a = math.exp(-0.05)
    k = second_order_gain(a)
    rng = np.random.default_rng(3)
    w = rng.standard_normal(400_000)
    z = l = 0.0
    out = np.empty_like(w)
    for i, wi in enumerate(w):
        out[i] = k * (math.sqrt(3) * z + (1 - math.sqrt(3)) * l)
        z, l = a * z + (1 - a) * wi, a * l + (1 - a) * z
    assert np.std(out[2000:]) == pytest.approx(1.0, rel=0.03)


def test_air_wake_mean_wind_and_deficit():
    p = AirWake.Params(U=10.0, beta=0.0)
    d = AirWake(p).derived()
    u, v, w = AirWake.output(*(0.0,) * 10, 0.0, 10.0, 0.0, 0.3, 3.0, d["k_mv"], d["k_mw"],
                             d["k_hv"], d["k_hw"])
    assert (u, v, w) == pytest.approx((-7.0, 0.0, 0.0))       # 30 % deficit at the deck
    u, *_ = AirWake.output(*(0.0,) * 10, 30.0, 10.0, 0.0, 0.3, 3.0, 0, 0, 0, 0)
    assert u == pytest.approx(-10.0 * (1 - 0.3 * math.exp(-10)))
