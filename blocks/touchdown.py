"""Touchdown of the probe on a moving, tilted deck: the event that ends a landing."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.blocks.helicopter import deck_to_body
from rastflow.registry import register


def deck_normal(roll, pitch):
    """The deck's downward normal in D (the ship's z axis, ship yaw 0)."""
    cf, sf, ct, st = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    return st * cf, -sf, ct * cf


def height_over_deck(px, py, pz, pu, pv, pw, tx, ty, tz, tu, tv, tw, roll, pitch,
                     roll_rate, pitch_rate):
    """(h, dh/dt): the probe's height above the deck plane through the trap, and its rate
    (the relative velocity along the normal plus the normal's own turning)."""
    cf, sf, ct, st = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    nx, ny, nz = deck_normal(roll, pitch)
    rx, ry, rz = px - tx, py - ty, pz - tz
    h = -(rx * nx + ry * ny + rz * nz)
    dnx = -st * sf * roll_rate + ct * cf * pitch_rate
    dny = -cf * roll_rate
    dnz = -ct * sf * roll_rate - st * cf * pitch_rate
    h_dot = -((pu - tu) * nx + (pv - tv) * ny + (pw - tw) * nz) \
        - (rx * dnx + ry * dny + rz * dnz)
    return h, h_dot


@register
class DeckTouchdown(Block):
    """The probe's height over the deck plane, and touchdown as a terminal event::

        h = -(P - P_trap) . n,   n = R_ship (0, 0, 1)    (the deck's downward normal)

    When ``h`` falls through 0 (after ``t_arm``, the collective step: a hover over a
    heaving deck is not a landing) the run stops; the reset records the instant, the
    touchdown point in deck coordinates ``R_ship^T (P - P_trap)`` (x forward, y to
    starboard of the trap) and the sink rate relative to the deck ``-dh/dt``. The event is
    located on the solver's continuous extension, so the point is the probe's at the
    crossing, not at a step's end.

    =====================  =====  =============================================
    port                   unit   meaning
    =====================  =====  =============================================
    ``px..pw``             SI     probe position and velocity in D (in)
    ``trap_x..trap_w``     SI     trap displacement and velocity in D (in)
    ``roll, pitch``        1      ship attitude (in), and their rates
    ``h``, ``h_dot``       SI     probe height over the deck and its rate (out)
    ``landed``             1      1 once touched down (out)
    ``t_td``               s      touchdown time (out, 0 before)
    ``x_td``, ``y_td``     m      touchdown point in deck axes from the trap (out)
    ``sink_td``            m/s    sink rate relative to the deck at touchdown (out)
    =====================  =====  =============================================
    """

    type_name = "deck_touchdown"
    inputs = tuple(Port(n, u, doc=d) for n, u, d in (
        ("px", "m", "probe x in D"), ("py", "m", "probe y"), ("pz", "m", "probe z"),
        ("pu", "m/s", "probe velocity x"), ("pv", "m/s", "probe velocity y"),
        ("pw", "m/s", "probe velocity z"), ("trap_x", "m", "trap x"),
        ("trap_y", "m", "trap y"), ("trap_z", "m", "trap z"), ("trap_u", "m/s", "trap u"),
        ("trap_v", "m/s", "trap v"), ("trap_w", "m/s", "trap w"),
        ("roll", "rad", "ship roll"), ("pitch", "rad", "ship pitch"),
        ("roll_rate", "rad/s", "ship roll rate"), ("pitch_rate", "rad/s", "ship pitch rate")))
    outputs = (Port("h", "m", doc="probe height over the deck plane"),
               Port("h_dot", "m/s", doc="rate of h"),
               Port("landed", "1", doc="1 once touched down"),
               Port("t_td", "s", doc="touchdown time"),
               Port("x_td", "m", doc="touchdown point, deck x from the trap"),
               Port("y_td", "m", doc="touchdown point, deck y from the trap"),
               Port("sink_td", "m/s", doc="sink rate relative to the deck at touchdown"))
    feedthrough = tuple(p.name for p in inputs)
    modes = (State("landed", "1", doc="1 once touched down"),
             State("t_td", "s", doc="touchdown time"),
             State("x_td", "m", doc="touchdown point, deck x"),
             State("y_td", "m", doc="touchdown point, deck y"),
             State("sink_td", "m/s", doc="sink rate at touchdown"))
    zero_crossings = (ZeroCrossing("touchdown", -1, "the probe reaches the deck",
                                   terminal=True),)

    @dataclass(frozen=True)
    class Params(Params):
        t_arm: float = param("s", "touchdown is watched from this time on", 0.0,
                             nonnegative=True)

    @staticmethod
    def output(landed, t_td, x_td, y_td, sink_td, px, py, pz, pu, pv, pw, trap_x, trap_y,
               trap_z, trap_u, trap_v, trap_w, roll, pitch, roll_rate, pitch_rate):
        h, h_dot = height_over_deck(px, py, pz, pu, pv, pw, trap_x, trap_y, trap_z, trap_u,
                                    trap_v, trap_w, roll, pitch, roll_rate, pitch_rate)
        return h, h_dot, landed, t_td, x_td, y_td, sink_td

    @staticmethod
    def crossings(t, landed, px, py, pz, trap_x, trap_y, trap_z, roll, pitch, t_arm):
        if t < t_arm or landed > 0.5:
            return 1.0
        n = deck_normal(roll, pitch)
        return -((px - trap_x) * n[0] + (py - trap_y) * n[1] + (pz - trap_z) * n[2])

    @staticmethod
    def reset(event, t, px, py, pz, pu, pv, pw, trap_x, trap_y, trap_z, trap_u, trap_v,
              trap_w, roll, pitch, roll_rate, pitch_rate):
        _h, h_dot = height_over_deck(px, py, pz, pu, pv, pw, trap_x, trap_y, trap_z, trap_u,
                                     trap_v, trap_w, roll, pitch, roll_rate, pitch_rate)
        dx, dy, _dz = deck_to_body(roll, pitch, px - trap_x, py - trap_y, pz - trap_z)
        return 1.0, t, dx, dy, -h_dot
