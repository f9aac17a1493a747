"""A pilot model holding a hover over the deck's mean landing spot, then landing with a
step reduction in collective (the paper's Figure 4 landings), and the pilot's remnant."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.registry import register


@register
class HoverPilot(Block):
    """Delayed position and velocity feedback on the cyclic, a height hold on the collective
    until the landing step::

        theta_c = (omega^2 e_x + 2 zeta omega u_d + K_i i_x) / g + r_theta
        phi_c   = -(omega^2 e_y + 2 zeta omega v_d + K_i i_y) / g + r_phi
        di_x/dt = e_x,  di_y/dt = e_y,   e_x = x_d - x_ref,  e_y = y_d - y_ref
        (x_d, y_d, u_d, v_d) ~ (x, y, u, v)(t - tau_p)
        T_cmd   = m (g + K_z (z - z_ref) + K_w w + K_iz i_z)          before t_step
        T_cmd   = T_hold - f m g,   f ~ U(step_lo, step_hi)           from t_step on

    The target puts the probe over the mean trap position, the origin of D (the paper: the
    pilot "holds the helicopter over the mean position of the landing area"): the CG at
    ``(x_ref, y_ref)``, the probe's offset ahead of it. With an attitude that follows
    its command, ``du/dt ~ -g theta`` closes the cyclic loop into ``x'' + 2 zeta omega x' +
    omega^2 x = 0`` (plus the delay). The delay ``tau_p`` (McRuer's crossover model:
    0.2-0.4 s of perception and neuromuscular delay) is the second-order Pade form, per
    signal::

        e^(-tau s) ~ (s^2 - a1 s + a0) / (s^2 + a1 s + a0),   a1 = 6 / tau, a0 = 12 / tau^2
        xi1' = xi2,  xi2' = u - a0 xi1 - a1 xi2,   u_d = u - 2 a1 xi2

    (exact in gain, the phase of the true delay to within 5 degrees up to 3.6 rad/s at
    0.3 s; the position loop crosses over near 0.6 rad/s), so the closed loop has
    eigenvalues a linearization can name. ``T_hold`` is the height-hold command at
    ``t_step`` (an event there records it): the collective is frozen and reduced by the
    step, the paper's "step reduction in collective"; the cyclic hold goes on and the
    height integral stops. ``f`` is drawn per run from the run seed (Block.draw); the
    remnant ``r`` comes in from a :class:`PilotRemnant`.

    ================  =====  =================================================
    port              unit   meaning
    ================  =====  =================================================
    ``x, y, z``       m      helicopter CG in D (in)
    ``u, v, w``       m/s    velocity in D (in)
    ``r_theta/phi``   rad    remnant (in)
    ``theta_c``       rad    pitch command to the SCAS (out)
    ``phi_c``         rad    roll command (out)
    ``T_cmd``         N      collective (thrust) command (out)
    ``step_frac``     1      the drawn collective step, fraction of the weight (out)
    ================  =====  =================================================
    """

    type_name = "hover_pilot"
    inputs = (Port("x", "m", doc="CG x in D"), Port("y", "m", doc="CG y in D"),
              Port("z", "m", doc="CG z in D (down)"), Port("u", "m/s", doc="velocity x"),
              Port("v", "m/s", doc="velocity y"), Port("w", "m/s", doc="velocity z (down)"),
              Port("r_theta", "rad", doc="pitch remnant"),
              Port("r_phi", "rad", doc="roll remnant"))
    outputs = (Port("theta_c", "rad", doc="pitch command"),
               Port("phi_c", "rad", doc="roll command"),
               Port("T_cmd", "N", doc="collective (thrust) command"),
               Port("step_frac", "1", doc="collective step, fraction of the weight"))
    feedthrough = ("x", "y", "z", "u", "v", "w", "r_theta", "r_phi")
    states = tuple(State(n, u, atol=1e-6, doc=d) for n, u, d in (
        ("dx1", "m*s^2", "delay of x, first Pade state"), ("dx2", "m*s", "second"),
        ("dy1", "m*s^2", "delay of y, first Pade state"), ("dy2", "m*s", "second"),
        ("du1", "m*s", "delay of u, first Pade state"), ("du2", "m", "second"),
        ("dv1", "m*s", "delay of v, first Pade state"), ("dv2", "m", "second"),
        ("i_x", "m*s", "integral of the delayed x error"),
        ("i_y", "m*s", "integral of the delayed y error"),
        ("i_z", "m*s", "integral of the height error")))
    modes = (State("latched", "1", doc="1 from the collective step on"),
             State("T_hold", "N", doc="collective held from the step on"))
    zero_crossings = (ZeroCrossing("collective_step", +1, "t reaches t_step"),)
    drawn = ("step_frac",)

    @dataclass(frozen=True)
    class Params(Params):
        tau_p: float = param("s", "pilot delay on position and velocity", 0.3,
                             positive=True)
        omega: float = param("1/s", "position-hold loop natural frequency, rad/s", 0.6,
                             positive=True)
        zeta: float = param("1", "position-hold loop damping ratio", 0.7, nonnegative=True)
        K_i: float = param("1/s^3", "position-hold integral gain", 0.03, nonnegative=True)
        x_ref: float = param("m", "CG target forward of the mean trap (the probe over the "
                             "trap: minus the probe's x offset)", 0.0)
        y_ref: float = param("m", "CG target to starboard of the mean trap", 0.0)
        z_ref: float = param("m", "height-hold reference of the CG in D (negative: above the "
                             "deck)", -4.5)
        K_z: float = param("1/s^2", "height-hold position gain", 0.5, nonnegative=True)
        K_w: float = param("1/s", "height-hold velocity gain", 1.2, nonnegative=True)
        K_iz: float = param("1/s^3", "height-hold integral gain", 0.1, nonnegative=True)
        m: float = param("kg", "helicopter mass", 9000.0, positive=True)
        g: float = param("m/s^2", "gravity", 9.80665, positive=True)
        t_step: float = param("s", "time of the collective step (the landing starts)", 20.0,
                              nonnegative=True)
        step_lo: float = param("1", "collective step, lowest fraction of the weight", 0.03,
                               min=0.0, max=1.0)
        step_hi: float = param("1", "collective step, highest fraction of the weight", 0.05,
                               min=0.0, max=1.0)

        def validate(self):
            if self.step_hi < self.step_lo:
                raise ValueError("`step_hi` must not be below `step_lo`")

    def derived(self):
        p = self.params
        return {"a1": 6.0 / p.tau_p, "a0": 12.0 / p.tau_p**2,
                "step_frac": 0.5 * (p.step_lo + p.step_hi)}

    def draw(self, rng):
        return {"step_frac": rng.uniform(self.params.step_lo, self.params.step_hi)}

    @staticmethod
    def output(dx2, dy2, du2, dv2, i_x, i_y, i_z, latched, T_hold, x, y, z, u, v, w,
               r_theta, r_phi, omega, zeta, K_i, x_ref, y_ref, z_ref, K_z, K_w, K_iz, m, g,
               a1, step_frac):
        x_d, y_d = x - 2.0 * a1 * dx2 - x_ref, y - 2.0 * a1 * dy2 - y_ref
        u_d, v_d = u - 2.0 * a1 * du2, v - 2.0 * a1 * dv2
        w2, c = omega * omega, 2.0 * zeta * omega
        if latched > 0.5:
            T_cmd = T_hold - step_frac * m * g
        else:
            T_cmd = m * (g + K_z * (z - z_ref) + K_w * w + K_iz * i_z)
        return ((w2 * x_d + c * u_d + K_i * i_x) / g + r_theta,
                -(w2 * y_d + c * v_d + K_i * i_y) / g + r_phi, T_cmd, step_frac)

    @staticmethod
    def derivative(dx1, dx2, dy1, dy2, du1, du2, dv1, dv2, latched, x, y, z, u, v, x_ref,
                   y_ref, z_ref, a0, a1):
        return (dx2, x - a0 * dx1 - a1 * dx2, dy2, y - a0 * dy1 - a1 * dy2,
                du2, u - a0 * du1 - a1 * du2, dv2, v - a0 * dv1 - a1 * dv2,
                x - 2.0 * a1 * dx2 - x_ref, y - 2.0 * a1 * dy2 - y_ref,
                0.0 if latched > 0.5 else z - z_ref)

    @staticmethod
    def crossings(t, t_step):
        return t - t_step

    @staticmethod
    def reset(event, dx1, dx2, dy1, dy2, du1, du2, dv1, dv2, i_x, i_y, i_z, latched, T_hold,
              z, w, z_ref, K_z, K_w, K_iz, m, g):
        hold = m * (g + K_z * (z - z_ref) + K_w * w + K_iz * i_z)
        return dx1, dx2, dy1, dy2, du1, du2, dv1, dv2, i_x, i_y, i_z, 1.0, hold


@register
class PilotRemnant(Block):
    """The pilot's remnant: first-order coloured noise on pitch and roll, sampled::

        r[k+1] = a r[k] + sigma sqrt(1 - a^2) w[k],   a = exp(-period / tau)

    the exact sampled form of a first-order process of standard deviation ``sigma`` and
    correlation time ``tau`` (stationary from the first sample: it starts at a draw of
    the stationary law). ``w`` are the block's seeded noise.

    Ports: ``r_theta``, ``r_phi`` (rad, out).
    """

    type_name = "pilot_remnant"
    outputs = (Port("r_theta", "rad", doc="pitch remnant"),
               Port("r_phi", "rad", doc="roll remnant"))
    discrete_states = (State("s_theta", "rad", doc="pitch remnant"),
                       State("s_phi", "rad", doc="roll remnant"))
    noise = ("w_theta", "w_phi")

    @dataclass(frozen=True)
    class Params(Params):
        sigma: float = param("rad", "remnant standard deviation per axis",
                             0.3 * math.pi / 180.0, nonnegative=True)
        tau: float = param("s", "remnant correlation time", 1.0, positive=True)
        period: float = param("s", "sample period", 0.01, positive=True)
        offset: float = param("s", "sample offset", 0.0, nonnegative=True)

    def derived(self):
        a = math.exp(-self.params.period / self.params.tau)
        return {"a_r": a, "b_r": self.params.sigma * math.sqrt(1.0 - a * a)}

    @staticmethod
    def output(s_theta, s_phi):
        return s_theta, s_phi

    @staticmethod
    def update(s_theta, s_phi, a_r, b_r, w_theta, w_phi):
        return a_r * s_theta + b_r * w_theta, a_r * s_phi + b_r * w_phi
