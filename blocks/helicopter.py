"""A hovering helicopter near the deck: translation in three axes, roll and pitch with
rotor-disc tilt (flapping lag), thrust with its lag, stability derivatives on the
air-relative velocity.

Frames (../shared/reference/landing.md section 1): D is the ship-mean frame, x forward, y
starboard, z down, origin at the mean trap position on the deck; the body frame is FRD with
yaw held at 0 (perfect pedal control). A hover model in the Heffley/Padfield style: the
quasi-steady derivatives of a trimmed hover, the rotor reduced to a tilting thrust vector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, param
from rastflow.registry import register


def body_to_deck(phi, theta, bx, by, bz):
    """A body-axes vector in D (yaw 0, Euler roll ``phi`` then pitch ``theta``)."""
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    return (ct * bx + st * sf * by + st * cf * bz,
            cf * by - sf * bz,
            -st * bx + ct * sf * by + ct * cf * bz)


def deck_to_body(phi, theta, X, Y, Z):
    """The inverse of :func:`body_to_deck` (the transpose of its rotation)."""
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    return (ct * X - st * Z,
            st * sf * X + cf * Y + ct * sf * Z,
            st * cf * X - sf * Y + ct * cf * Z)


@register
class HelicopterHover(Block):
    """A helicopter in hover, 13 states: position ``x, y, z`` and velocity ``u, v, w`` in
    D; roll ``phi`` and pitch ``theta`` with rates ``p, q``; disc tilts ``e_phi, e_theta``
    relative to the body; thrust ``T``::

        tau_f de/dt  = e_cmd - e                     (flapping lag, each axis)
        tau_T dT/dt  = T_cmd - T                     (engine and inflow lag)
        F_T          = R(phi, theta) T (-e_theta, e_phi, -1)     (thrust, resolved in D)
        m du/dt      = F_Tx + m X_u u_r + F_cx
        m dv/dt      = F_Ty + m Y_v v_r + F_cy
        m dw/dt      = F_Tz + m g + m Z_w w_r + F_cz
        I_xx dp/dt   = M_e e_phi   + M_cx + I_xx (L_v v_r + L_p p)
        I_yy dq/dt   = M_e e_theta + M_cy + I_yy (M_u u_r + M_q q)
        dphi/dt = p,  dtheta/dt = q                  (small-angle kinematics)
        M_e          = T h_R (1 + k_hub)             (rotor moment per radian of tilt)

    with the air-relative velocity ``(u_r, v_r, w_r) = (u, v, w) - (u_air, v_air,
    w_air)``. A disc tilted by ``e_theta > 0`` pulls aft and pitches the nose up: the
    thrust acts at the hub, ``h_R`` above the centre of gravity, and the hub spring of an
    articulated rotor adds ``k_hub`` of that moment. ``F_c`` (in D) and ``M_c`` (body roll
    and pitch) are external loads: the recovery cable.

    Closed forms (tests/blocks/test_helicopter.py): hover trim ``T = m g``; a held tilt
    gives ``du/dt = -g e_theta``; the pitch short-period without tilt is ``q(t) = q0
    exp(M_q t)``.

    =============  =======  =====================================================
    port           unit     meaning
    =============  =======  =====================================================
    ``e_phi_cmd``  rad       commanded lateral disc tilt (rad, from the SCAS)
    ``e_theta_cmd`` rad      commanded longitudinal disc tilt (rad)
    ``T_cmd``      N        commanded thrust (collective)
    ``u_air`` ...  m/s      air velocity in D (wind plus gusts), three inputs
    ``F_cx`` ...   N        external force in D (the cable), three inputs
    ``M_cx/M_cy``  N*m      external roll and pitch moments in body axes
    outputs        SI       the 13 states, plus ``M_e`` (N*m per rad)
    =============  =======  =====================================================
    """

    type_name = "helicopter_hover"
    inputs = (Port("e_phi_cmd", "rad", doc="commanded lateral disc tilt, rad"),
              Port("e_theta_cmd", "rad", doc="commanded longitudinal disc tilt, rad"),
              Port("T_cmd", "N", doc="commanded rotor thrust (collective)"),
              Port("u_air", "m/s", doc="air velocity in D, x (forward)"),
              Port("v_air", "m/s", doc="air velocity in D, y (starboard)"),
              Port("w_air", "m/s", doc="air velocity in D, z (down)"),
              Port("F_cx", "N", doc="external force in D, x"),
              Port("F_cy", "N", doc="external force in D, y"),
              Port("F_cz", "N", doc="external force in D, z"),
              Port("M_cx", "N*m", doc="external roll moment, body axes"),
              Port("M_cy", "N*m", doc="external pitch moment, body axes"))
    outputs = (Port("x", "m", doc="CG position in D, forward of the mean trap"),
               Port("y", "m", doc="CG position in D, starboard"),
               Port("z", "m", doc="CG position in D, down (negative above the deck)"),
               Port("u", "m/s", doc="velocity in D, x"), Port("v", "m/s", doc="velocity, y"),
               Port("w", "m/s", doc="velocity in D, z (down)"),
               Port("phi", "rad", doc="roll angle, rad"), Port("theta", "rad", doc="pitch, rad"),
               Port("p", "rad/s", doc="roll rate, rad/s"), Port("q", "rad/s", doc="pitch rate"),
               Port("e_phi", "rad", doc="lateral disc tilt, rad"),
               Port("e_theta", "rad", doc="longitudinal disc tilt, rad"),
               Port("T", "N", doc="rotor thrust"),
               Port("M_e", "N*m/rad", doc="rotor moment per radian of disc tilt"))
    states = (State("x", "m", atol=1e-4, doc="CG x in D"),
              State("y", "m", atol=1e-4, doc="CG y in D"),
              State("z", "m", atol=1e-4, doc="CG z in D (down)"),
              State("u", "m/s", atol=1e-4, doc="velocity in D, x"),
              State("v", "m/s", atol=1e-4, doc="velocity in D, y"),
              State("w", "m/s", atol=1e-4, doc="velocity in D, z (down)"),
              State("phi", "rad", atol=1e-6, doc="roll angle"),
              State("theta", "rad", atol=1e-6, doc="pitch angle"),
              State("p", "rad/s", atol=1e-6, doc="roll rate"),
              State("q", "rad/s", atol=1e-6, doc="pitch rate"),
              State("e_phi", "rad", atol=1e-6, doc="lateral disc tilt"),
              State("e_theta", "rad", atol=1e-6, doc="longitudinal disc tilt"),
              State("T", "N", atol=1e-1, doc="rotor thrust"))
    drawn = ("x", "y", "z", "u", "v", "w")

    @dataclass(frozen=True)
    class Params(Params):
        sigma_pos: float = param("m", "standard deviation of the random start position "
                                 "about the initial state, per axis", 0.0, nonnegative=True)
        sigma_vel: float = param("m/s", "standard deviation of the random start velocity, "
                                 "per axis", 0.0, nonnegative=True)
        m: float = param("kg", "mass (SH-60B mission gross weight about 20 000 lb)", 9000.0,
                         positive=True)
        I_xx: float = param("kg*m^2", "roll inertia (UH-60A GenHel, 4659 slug ft^2)",
                            6317.0, positive=True)
        I_yy: float = param("kg*m^2", "pitch inertia (UH-60A GenHel, 38512 slug ft^2)",
                            52215.0, positive=True)
        h_R: float = param("m", "rotor hub above the CG", 1.72, positive=True)
        k_hub: float = param("1", "hub-spring moment as a fraction of the thrust-tilt "
                             "moment", 0.30, nonnegative=True)
        tau_f: float = param("s", "flapping lag of the disc tilt", 0.075, positive=True)
        tau_T: float = param("s", "thrust lag (engine and inflow)", 0.15, positive=True)
        X_u: float = param("1/s", "longitudinal drag derivative", -0.02)
        Y_v: float = param("1/s", "lateral drag derivative", -0.05)
        Z_w: float = param("1/s", "heave damping derivative", -0.30)
        M_u: float = param("rad/(m*s)", "pitch speed stability, rad/s^2 per m/s", 0.012)
        L_v: float = param("rad/(m*s)", "roll dihedral effect, rad/s^2 per m/s", -0.04)
        M_q: float = param("1/s", "pitch damping", -0.8)
        L_p: float = param("1/s", "roll damping", -3.0)
        g: float = param("m/s^2", "gravity", 9.80665, positive=True)

    def initial(self):
        return {"T": self.params.m * self.params.g}

    def draw(self, rng):
        """A random start about the initial (trimmed) state: ``N(0, sigma_pos)`` on each
        position, ``N(0, sigma_vel)`` on each velocity."""
        p = self.params
        pos = rng.normal(0.0, 1.0, 3) * p.sigma_pos
        vel = rng.normal(0.0, 1.0, 3) * p.sigma_vel
        return {"x": pos[0], "y": pos[1], "z": pos[2], "u": vel[0], "v": vel[1],
                "w": vel[2]}

    @staticmethod
    def output(x, y, z, u, v, w, phi, theta, p, q, e_phi, e_theta, T, h_R, k_hub):
        return (x, y, z, u, v, w, phi, theta, p, q, e_phi, e_theta, T,
                T * h_R * (1.0 + k_hub))

    @staticmethod
    def derivative(u, v, w, phi, theta, p, q, e_phi, e_theta, T, e_phi_cmd, e_theta_cmd,
                   T_cmd, u_air, v_air, w_air, F_cx, F_cy, F_cz, M_cx, M_cy, m, I_xx, I_yy,
                   h_R, k_hub, tau_f, tau_T, X_u, Y_v, Z_w, M_u, L_v, M_q, L_p, g):
        fx, fy, fz = body_to_deck(phi, theta, -T * e_theta, T * e_phi, -T)
        u_r, v_r, w_r = u - u_air, v - v_air, w - w_air
        m_e = T * h_R * (1.0 + k_hub)
        return (u, v, w,
                (fx + F_cx) / m + X_u * u_r,
                (fy + F_cy) / m + Y_v * v_r,
                (fz + F_cz) / m + g + Z_w * w_r,
                p, q,
                (m_e * e_phi + M_cx) / I_xx + L_v * v_r + L_p * p,
                (m_e * e_theta + M_cy) / I_yy + M_u * u_r + M_q * q,
                (e_phi_cmd - e_phi) / tau_f,
                (e_theta_cmd - e_theta) / tau_f,
                (T_cmd - T) / tau_T)
