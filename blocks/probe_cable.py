"""The recovery probe under the helicopter and the cable from it to the deck trap:
geometry (length and rate), and the load the cable puts on the helicopter."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, param
from rastflow.blocks.helicopter import body_to_deck, deck_to_body
from rastflow.registry import register


@register
class ProbeKinematics(Block):
    """The probe's position and velocity in D and the cable from it to the trap::

        P = CG + R(phi, theta) r_p,   V = CG' + R (omega x r_p),   omega = (p, q, 0)
        d = trap - P,   L = |d|,   e = d / L,   dL/dt = e . (V_trap - V)

    with the probe at ``r_p = (x_p, 0, h_p)`` in body axes (``h_p`` below the CG). ``L``
    and ``dL/dt`` are the cable's length and its pay-out rate (positive: the helicopter
    moving away from the trap, the winch paying out). ``h`` is the probe's height above
    the mean deck (``-P_z``).

    ==================  =====  ===========================================
    port                unit   meaning
    ==================  =====  ===========================================
    helicopter states   SI     ``x y z u v w phi theta p q`` (in)
    ``trap_x..trap_w``  SI     trap displacement and velocity in D (in)
    ``px, py, pz``      m      probe position in D (out)
    ``pu, pv, pw``      m/s    probe velocity in D (out)
    ``L``, ``L_dot``    m, m/s cable length and pay-out rate (out)
    ``ex, ey, ez``      1      unit vector from the probe to the trap (out)
    ``h``               m      probe height above the mean deck (out)
    ==================  =====  ===========================================
    """

    type_name = "probe_kinematics"
    inputs = tuple(Port(n, u, doc=d) for n, u, d in (
        ("x", "m", "CG x in D"), ("y", "m", "CG y"), ("z", "m", "CG z (down)"),
        ("u", "m/s", "CG velocity x"), ("v", "m/s", "CG velocity y"),
        ("w", "m/s", "CG velocity z"), ("phi", "rad", "roll"), ("theta", "rad", "pitch"),
        ("p", "rad/s", "roll rate"), ("q", "rad/s", "pitch rate"),
        ("trap_x", "m", "trap displacement x"), ("trap_y", "m", "trap displacement y"),
        ("trap_z", "m", "trap displacement z"), ("trap_u", "m/s", "trap velocity x"),
        ("trap_v", "m/s", "trap velocity y"), ("trap_w", "m/s", "trap velocity z")))
    outputs = tuple(Port(n, u, doc=d) for n, u, d in (
        ("px", "m", "probe x in D"), ("py", "m", "probe y in D"), ("pz", "m", "probe z"),
        ("pu", "m/s", "probe velocity x"), ("pv", "m/s", "probe velocity y"),
        ("pw", "m/s", "probe velocity z"), ("L", "m", "cable length"),
        ("L_dot", "m/s", "cable pay-out rate"), ("ex", "1", "unit vector to the trap, x"),
        ("ey", "1", "unit vector to the trap, y"), ("ez", "1", "unit vector to the trap, z"),
        ("h", "m", "probe height above the mean deck")))
    feedthrough = tuple(p.name for p in inputs)

    @dataclass(frozen=True)
    class Params(Params):
        x_p: float = param("m", "probe forward of the CG (body x)", -0.3)
        h_p: float = param("m", "probe below the CG (body z)", 1.5)

    @staticmethod
    def output(x, y, z, u, v, w, phi, theta, p, q, trap_x, trap_y, trap_z, trap_u, trap_v,
               trap_w, x_p, h_p):
        ox, oy, oz = body_to_deck(phi, theta, x_p, 0.0, h_p)
        vx, vy, vz = body_to_deck(phi, theta, q * h_p, -p * h_p, -q * x_p)
        px, py, pz = x + ox, y + oy, z + oz
        pu, pv, pw = u + vx, v + vy, w + vz
        dx, dy, dz = trap_x - px, trap_y - py, trap_z - pz
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        inv = 1.0 / max(L, 1e-9)
        ex, ey, ez = dx * inv, dy * inv, dz * inv
        L_dot = ex * (trap_u - pu) + ey * (trap_v - pv) + ez * (trap_w - pw)
        return px, py, pz, pu, pv, pw, L, L_dot, ex, ey, ez, -pz


@register
class CableLoad(Block):
    """The cable's force and moment on the helicopter::

        F_c = F e                     (in D, along the cable towards the trap)
        F_b = R^T F_c,   M_c = r_p x F_b:   M_cx = -h_p F_by,   M_cy = h_p F_bx - x_p F_bz

    A pull aft on the probe, below the CG, pitches the nose down (the paper's "upsetting
    cue"); the SCAS's reaction tilts the disc aft, which adds a centring force.

    ==================  =====  ===========================================
    port                unit   meaning
    ==================  =====  ===========================================
    ``F``               N      cable tension (in; negative values are clipped: a
                               cable only pulls)
    ``ex, ey, ez``      1      unit vector from the probe to the trap (in)
    ``phi, theta``      1      helicopter attitude (in)
    ``F_cx/F_cy/F_cz``  N      force on the helicopter in D (out)
    ``M_cx, M_cy``      N*m    roll and pitch moment about the CG, body axes (out)
    ==================  =====  ===========================================
    """

    type_name = "cable_load"
    inputs = (Port("F", "N", doc="cable tension"), Port("ex", "1", doc="unit vector x"),
              Port("ey", "1", doc="unit vector y"), Port("ez", "1", doc="unit vector z"),
              Port("phi", "rad", doc="roll"), Port("theta", "rad", doc="pitch"))
    outputs = (Port("F_cx", "N", doc="cable force on the helicopter in D, x"),
               Port("F_cy", "N", doc="cable force in D, y"),
               Port("F_cz", "N", doc="cable force in D, z"),
               Port("M_cx", "N*m", doc="cable roll moment about the CG"),
               Port("M_cy", "N*m", doc="cable pitch moment about the CG"))
    feedthrough = ("F", "ex", "ey", "ez", "phi", "theta")

    @dataclass(frozen=True)
    class Params(Params):
        x_p: float = param("m", "probe forward of the CG (body x)", -0.3)
        h_p: float = param("m", "probe below the CG (body z)", 1.5)

    @staticmethod
    def output(F, ex, ey, ez, phi, theta, x_p, h_p):
        f = max(F, 0.0)
        fx, fy, fz = f * ex, f * ey, f * ez
        bx, by, bz = deck_to_body(phi, theta, fx, fy, fz)
        return fx, fy, fz, -h_p * by, h_p * bx - x_p * bz


@register
class ConstantTensionCable(Block):
    """An ideal constant-tension winch with its specified fluctuation (the paper's
    condition 6)::

        F = max(F_set + c_fl dL/dt, 0)

    ``c_fl`` is the tension change per unit pay-out rate a real winch lets through: the
    RA winch holds its set tension within a band at a given cable speed (MIL-R-85111A's
    heave test), which ``c_fl = band / speed`` turns into a damper in series with the set
    tension. ``F_set = 0`` (and ``c_fl = 0``) is no cable.

    Ports: ``L_dot`` (m/s, in: the cable's pay-out rate), ``F`` (N, out: the tension).
    """

    type_name = "constant_tension_cable"
    inputs = (Port("L_dot", "m/s", doc="cable pay-out rate"),)
    outputs = (Port("F", "N", doc="cable tension"),)
    feedthrough = ("L_dot",)

    @dataclass(frozen=True)
    class Params(Params):
        F_set: float = param("N", "set tension (0: no cable)", 0.0, nonnegative=True)
        c_fl: float = param("N*s/m", "tension fluctuation per unit pay-out rate", 0.0,
                            nonnegative=True)

    @staticmethod
    def output(L_dot, F_set, c_fl):
        return max(F_set + c_fl * L_dot, 0.0)
