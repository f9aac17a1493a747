"""The landing study's controllers: the attitude SCAS and the hover pilot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rastflow.controllers.pilot import HoverPilot, PilotRemnant
from rastflow.controllers.scas import AttitudeSCAS


def _scas(**kw):
    p = AttitudeSCAS.Params()
    s = dict(i_phi=0.0, i_theta=0.0, phi=0.0, theta=0.0, p=0.0, q=0.0, phi_c=0.0,
             theta_c=0.0)
    s.update(kw)
    args = (*s.values(), p.K_theta, p.K_q, p.K_itheta, p.K_phi, p.K_p, p.K_iphi,
            p.e_max_lon, p.e_max_lat)
    return AttitudeSCAS.output(*args), AttitudeSCAS.derivative(*args), p


def test_scas_law_and_saturation():
    (lat, lon), _, p = _scas(theta_c=0.01, q=0.02)
    assert lon == pytest.approx(p.K_theta * 0.01 - p.K_q * 0.02)
    assert lat == 0.0
    (lat, lon), (d_phi, d_theta), p = _scas(theta_c=1.0, phi_c=-1.0)
    assert (lon, lat) == (p.e_max_lon, -p.e_max_lat)
    # saturated and the error pushing further: the integrators hold (no wind-up)
    assert (d_phi, d_theta) == (0.0, 0.0)
    _, (d_phi, d_theta), _ = _scas(theta_c=0.01)
    assert d_theta == pytest.approx(0.01)


def _pilot_out(**kw):
    p = HoverPilot.Params()
    d = HoverPilot(p).derived()
    s = dict(dx2=0.0, dy2=0.0, du2=0.0, dv2=0.0, i_x=0.0, i_y=0.0, i_z=0.0, latched=0.0,
             T_hold=0.0, x=0.0, y=0.0, z=p.z_ref, u=0.0, v=0.0, w=0.0, r_theta=0.0,
             r_phi=0.0)
    s.update(kw)
    return HoverPilot.output(*s.values(), p.omega, p.zeta, p.K_i, p.x_ref, p.y_ref,
                             p.z_ref, p.K_z, p.K_w, p.K_iz, p.m, p.g, d["a1"],
                             d["step_frac"]), p, d


def test_pilot_position_hold_closes_a_second_order_loop():
    (theta_c, phi_c, T, _), p, _ = _pilot_out(x=1.0, u=0.5)
    assert theta_c == pytest.approx((p.omega**2 + 2 * p.zeta * p.omega * 0.5) / p.g)
    (theta_c, phi_c, T, _), p, _ = _pilot_out(y=1.0)
    assert phi_c == pytest.approx(-p.omega**2 / p.g)
    assert T == pytest.approx(p.m * p.g)
    (_, _, T, _), p, _ = _pilot_out(z=p.z_ref + 0.1, w=0.2)    # too low and sinking
    assert T == pytest.approx(p.m * (p.g + p.K_z * 0.1 + p.K_w * 0.2))
    # latched: the held collective minus the step
    (_, _, T, f), p, _ = _pilot_out(latched=1.0, T_hold=90000.0)
    assert T == pytest.approx(90000.0 - f * p.m * p.g)


def test_pade_delay_matches_a_pure_delay_at_low_frequency():
    # the second-order Pade form of e^(-tau s): unit gain, phase -omega tau to O(w^5)
    p = HoverPilot.Params()
    d = HoverPilot(p).derived()
    a0, a1 = d["a0"], d["a1"]
    for w in (0.3, 1.0, 3.0):
        s = 1j * w
        h = (s * s - a1 * s + a0) / (s * s + a1 * s + a0)
        assert abs(h) == pytest.approx(1.0)
        assert np.angle(h) == pytest.approx(-w * p.tau_p, abs=0.1 * (w * p.tau_p) ** 5 + 1e-9)
    # its state form: at rest the delayed signal equals the input
    (theta_c, *_), _, _ = _pilot_out(x=1.0, dx2=0.0)
    assert theta_c == pytest.approx(p.omega**2 / p.g)


def test_pilot_step_draw_and_event():
    pilot = HoverPilot()
    draws = [pilot.draw(np.random.default_rng(s))["step_frac"] for s in range(200)]
    assert 0.03 <= min(draws) and max(draws) <= 0.05
    p = pilot.params
    out = HoverPilot.reset(0.0, *(0.0,) * 11, 0.0, 0.0, p.z_ref + 0.2, 0.0, p.z_ref, p.K_z,
                           p.K_w, p.K_iz, p.m, p.g)
    assert out[-2:] == pytest.approx((1.0, p.m * (p.g + p.K_z * 0.2)))


def test_remnant_is_a_unit_first_order_process():
    r = PilotRemnant()
    d = r.derived()
    p = r.params
    a, b = d["a_r"], d["b_r"]
    assert a == pytest.approx(math.exp(-p.period / p.tau))
    assert b**2 / (1 - a * a) == pytest.approx(p.sigma**2)
