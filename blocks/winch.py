"""The winch drum: a rotating inertia with viscous and load-dependent Coulomb friction
(paper eq 16), driven by the gear torque and loaded by the cable tension.

Sign convention (physics.md §3): ``theta`` positive reels in; a positive drive torque reels
in; the cable tension ``F`` acts at radius ``R_w`` against reeling in.
"""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.numerics import (
    FRICTION_CODES,
    FRICTION_KARNOPP,
    FRICTION_SIGN,
    friction_crossings,
    friction_event,
    friction_karnopp,
    friction_new_mode,
    friction_tanh,
    sign,
)
from rastflow.registry import register


def _loads(theta_dot, M_drum, tension, c_w, R_w, M_w0, mu_F, breakaway_ratio):
    """(drive torque without Coulomb friction, Coulomb torque M_w, breakaway torque)."""
    m_coulomb = M_w0 + mu_F * abs(tension) * R_w
    drive = M_drum - tension * R_w - c_w * theta_dot
    return drive, m_coulomb, breakaway_ratio * m_coulomb


@register
class WinchDrum(Block):
    """The winch drum (paper eq 16) with a selectable Coulomb friction form::

        I_w theta'' + c_w theta' + M_w sgn(theta') = M_drum - F R_w
        M_w = M_w0 + mu_F |F| R_w                    (load-dependent bearing/mesh friction)

    ``friction`` picks how ``sgn`` is evaluated (rastflow.numerics):

    * ``tanh`` (default): ``M_w tanh(theta' / v_eps)``, smooth, ODE-solver friendly; a
      drive below ``M_w`` makes the drum creep at ``v_eps atanh(drive / M_w)``.
    * ``sign``: exact Coulomb friction with stick and slip as the mode ``slip`` (+1/-1
      slipping that way, 0 stuck), switched by zero-crossing events as in
      ``friction_mass``: ``stop`` (a slipping drum reaches zero speed: it sticks, or
      reverses if the net torque exceeds breakaway ``breakaway_ratio * M_w``) and
      ``breakaway`` (the net torque on a stuck drum reaches breakaway). Stuck, the drum
      holds ``theta' = 0`` exactly. The right-hand side is smooth between events, so the
      switching instants are located to the solver tolerance.
      A drum that starts *moving* needs ``initial: {slip: 1}`` (or -1) for an exact first
      stop; without it, it slips in the direction of its speed and the event ``resync``
      sets the mode at the first zero crossing (located on a step in which friction has
      already flipped, so to about the absolute tolerance of ``theta_dot``). A drum that
      starts at rest under a net torque already *beyond* breakaway stays stuck: no
      crossing reports a condition already true at t = 0 (the same holds for
      ``friction_mass``, and after a step input under variable-step solvers).
    * ``karnopp``: inside the stick band ``|theta'| < v_eps`` friction balances the net
      torque up to breakaway (the drum's acceleration is zero there), outside it is
      ``M_w sgn(theta')``. A drum that enters the band still moving keeps that small speed.

    ==============  ======  ==================================================
    port            unit    meaning
    ==============  ======  ==================================================
    ``M_drum``      N*m     drive torque from the gear, reel-in positive (in)
    ``tension``     N       cable tension (in)
    ``theta``       rad     drum angle, positive reeling in (out)
    ``theta_dot``   rad/s   drum speed (out)
    ``v_reel``      m/s     cable speed at the drum ``R_w theta'``, reel-in positive (out)
    ``slip``        1       +1/-1 sliding that way, 0 at rest (sign form: stuck) (out)
    ==============  ======  ==================================================
    """

    type_name = "winch_drum"
    inputs = (Port("M_drum", "N*m", doc="drive torque on the drum (i * M_g), reel-in positive"),
              Port("tension", "N", doc="cable tension, acting at R_w against reeling in"))
    outputs = (Port("theta", "rad", doc="drum angle, positive reeling in"),
               Port("theta_dot", "rad/s", doc="drum speed, positive reeling in"),
               Port("v_reel", "m/s", doc="cable speed at the drum, R_w * theta_dot, reel-in "
                                         "positive"),
               Port("slip", "1", doc="+1/-1 sliding in that direction, 0 at rest (sign "
                                     "friction: stuck)"))
    states = (State("theta", "rad", atol=1e-6, doc="drum angle, positive reeling in"),
              State("theta_dot", "rad/s", atol=1e-6, doc="drum speed, positive reeling in"))
    modes = (State("slip", "1", doc="sign friction: +1/-1 slipping in that direction, 0 "
                                    "stuck (unused by the other forms)"),)

    @dataclass(frozen=True)
    class Params(Params):
        I_w: float = param("kg*m^2", "drum inertia", 1.5, positive=True)
        c_w: float = param("N*m*s/rad", "viscous friction coefficient", 5.0, nonnegative=True)
        R_w: float = param("m", "drum radius (cable speed = R_w * theta_dot)", 0.15,
                           positive=True)
        M_w0: float = param("N*m", "Coulomb friction torque at zero load", 15.0,
                            nonnegative=True)
        mu_F: float = param("1", "load-dependent friction: Coulomb torque per unit tension "
                            "moment F * R_w", 0.004, nonnegative=True)
        friction: str = param("1", "Coulomb friction form: `tanh`, `sign` (events) or "
                              "`karnopp`", "tanh", kind="choice", choices=tuple(FRICTION_CODES))
        v_eps: float = param("rad/s", "tanh: smoothing speed; karnopp: stick band half-width",
                             0.1, positive=True)
        breakaway_ratio: float = param("1", "breakaway (static) torque as a multiple of the "
                                       "Coulomb torque M_w (sign and karnopp)", 1.0, min=1.0)

    def __init__(self, params=None):
        super().__init__(params)
        if self.params.friction == "sign":
            self.zero_crossings = (
                ZeroCrossing("stop", -1, "a slipping drum reaches zero speed"),
                ZeroCrossing("breakaway", +1, "the net torque on a stuck drum reaches "
                                              "breakaway",
                 fire_at_start=True),
                ZeroCrossing("resync", 0, "a drum started moving without a slip mode "
                                          "reaches zero speed"))

    def initial(self):
        return {"slip": 0.0}

    def derived(self):
        return {"friction_code": FRICTION_CODES[self.params.friction]}

    @staticmethod
    def output(theta, theta_dot, slip, R_w):
        return theta, theta_dot, R_w * theta_dot, slip if slip != 0.0 else sign(theta_dot)

    @staticmethod
    def derivative(theta_dot, slip, M_drum, tension, I_w, c_w, R_w, M_w0, mu_F, v_eps,
                   breakaway_ratio, friction_code):
        drive, m_c, m_s = _loads(theta_dot, M_drum, tension, c_w, R_w, M_w0, mu_F,
                                 breakaway_ratio)
        if friction_code == FRICTION_SIGN:
            # stuck is mode 0 at rest; mode 0 while moving only comes from the initial state
            mode = slip if slip != 0.0 else sign(theta_dot)
            if mode == 0.0:
                return 0.0, 0.0
            friction = friction_event(mode, drive, m_c, m_s)
        elif friction_code == FRICTION_KARNOPP:
            friction = friction_karnopp(theta_dot, drive, m_c, m_s, v_eps)
        else:
            friction = friction_tanh(theta_dot, m_c, v_eps)
        return theta_dot, (drive - friction) / I_w

    @staticmethod
    def crossings(theta_dot, slip, M_drum, tension, c_w, R_w, M_w0, mu_F, breakaway_ratio):
        if slip == 0.0 and theta_dot != 0.0:
            return 1.0, -1.0, theta_dot     # moving without a mode: wait for zero speed
        drive, _, m_s = _loads(theta_dot, M_drum, tension, c_w, R_w, M_w0, mu_F,
                               breakaway_ratio)
        stop, breakaway = friction_crossings(theta_dot, slip, drive, m_s)
        return stop, breakaway, 1.0 if slip != 0.0 else 0.0

    @staticmethod
    def reset(event, theta, M_drum, tension, c_w, R_w, M_w0, mu_F, breakaway_ratio):
        drive, _, m_s = _loads(0.0, M_drum, tension, c_w, R_w, M_w0, mu_F, breakaway_ratio)
        if event == 1.0:
            # located breakaway: |drive| has just reached m_s (often equal to it, to the
            # last bit), so slip the drive's way rather than re-test |drive| <= m_s
            return theta, 0.0, sign(drive)
        return theta, 0.0, friction_new_mode(drive, m_s)
