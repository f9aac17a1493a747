"""The legacy drive's fixed-displacement motor in a closed hydrostatic loop (physics.md §7).

Sign convention (physics.md §3): ``phi`` positive reels in; line A is the side whose
pressure drives the motor in the reel-in sense, so ``p_A > p_B`` gives a reel-in torque and
``phi_dot > 0`` carries oil from A to B.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.numerics import (
    FRICTION_CODES,
    FRICTION_TANH,
    friction_crossings,
    friction_derived,
    friction_force,
    friction_initial,
    friction_new_mode,
    friction_tanh,
    sign,
)
from rastflow.registry import register


def _torque_terms(p_A, p_B, D_m, eta_hm):
    """(mean hydraulic torque, its load-dependent Coulomb part) of the eta_hm law.

    ``D_m dp eta`` motoring and ``D_m dp / eta`` driven is exactly
    ``D_m dp (eta + 1/eta)/2 - D_m |dp| (1/eta - eta)/2 sgn(phi_dot)``: a mean torque plus
    a Coulomb torque proportional to the load, which the friction forms then evaluate.
    """
    dp = p_A - p_B
    mean = D_m * dp * 0.5 * (eta_hm + 1.0 / eta_hm)
    coulomb = D_m * abs(dp) * 0.5 * (1.0 / eta_hm - eta_hm)
    return mean, coulomb


def _loads(omega, p_A, p_B, M_g, D_m, eta_hm, c_m, M_m):
    """(drive torque without Coulomb friction, total Coulomb torque)."""
    mean, coulomb = _torque_terms(p_A, p_B, D_m, eta_hm)
    return mean - M_g - c_m * omega, M_m + coulomb


@register
class FixedMotor(Block):
    r"""Fixed-displacement motor between the two lines of a closed loop, with inertia.

    Shaft and flow (physics.md §7; ``D_m`` per radian)::

        I_m phi'' + c_m phi' + M_m sgn(phi') = M_hyd - M_g
        M_hyd = D_m (p_A - p_B) eta_hm        motoring  ((p_A - p_B) phi' > 0)
              = D_m (p_A - p_B) / eta_hm      driven    ((p_A - p_B) phi' < 0, paying out)
        q_m   = D_m phi' + k_lm (p_A - p_B)   (from line A through the motor to line B)

    The two-branch ``M_hyd`` is written exactly as a mean torque plus a load-dependent
    Coulomb torque, ``D_m dp (eta + 1/eta)/2 - D_m |dp| (1/eta - eta)/2 sgn(phi')``, so its
    switch at zero speed is handled by the same ``friction`` forms as ``M_m`` (the total
    Coulomb torque is ``M_m + D_m |dp| (1/eta - eta)/2``). With ``tanh`` the sign is
    smoothed over ``v_eps``; at rest the motor then holds ``D_m dp (eta + 1/eta)/2``
    (0.13 % above ``D_m dp`` at eta 0.95).

    ``q_m`` enters the ``hst_loop`` block (drawn from A, returned to B); the cross-port
    leakage ``k_lm dp`` is the motor's, the loop holds the pump's. The hydraulic power
    taken from the loop is ``dp q_m``; the shaft power is ``torque * omega``; their
    difference is the mechanical (eta_hm) and leakage loss.

    ==============  ======  ================================================
    port            unit    meaning
    ==============  ======  ================================================
    ``p_A``         Pa      pressure of line A, the reel-in drive side (in)
    ``p_B``         Pa      pressure of line B (in)
    ``M_g``         N*m     gearbox reaction torque on the motor shaft (in)
    ``phi``         rad     shaft angle, > 0 reels in (out)
    ``omega``       rad/s   shaft speed (out)
    ``q_m``         m^3/s   flow from line A through the motor to B (out)
    ``torque``      N*m     hydraulic torque on the shaft with eta_hm (out)
    ``power``       W       hydraulic power taken from the loop (out)
    ==============  ======  ================================================

    Coulomb friction (``M_m`` and the eta_hm part): ``friction: tanh`` (default,
    ``v_eps`` = 0.5 rad/s, physics.md §3), ``karnopp`` or ``sign`` (exact, with the
    stick/slip mode ``slip`` and events ``halt``/``breakaway``), as ``variable_motor``.
    The ``torque`` output uses ``tanh(omega / v_eps)`` for ``tanh`` and ``sign(omega)``
    for the other forms.
    """

    type_name = "fixed_motor"
    inputs = (Port("p_A", "Pa", doc="pressure of line A (the reel-in drive side)"),
              Port("p_B", "Pa", doc="pressure of line B"),
              Port("M_g", "N*m", doc="gearbox reaction torque on the motor shaft"))
    outputs = (Port("phi", "rad", doc="shaft angle (> 0 reels in)"),
               Port("omega", "rad/s", doc="shaft speed"),
               Port("q_m", "m^3/s", doc="flow from line A through the motor to line B, "
                                        "D_m omega + k_lm (p_A - p_B)"),
               Port("torque", "N*m", doc="hydraulic torque on the shaft, D_m (p_A - p_B) "
                                         "times eta_hm motoring or 1/eta_hm driven"),
               Port("power", "W", doc="hydraulic power taken from the loop, "
                                      "(p_A - p_B) q_m"))
    states = (State("phi", "rad", atol=1e-6, doc="shaft angle"),
              State("omega", "rad/s", atol=1e-6, doc="shaft speed"))
    feedthrough = ("p_A", "p_B")

    @dataclass(frozen=True)
    class Params(Params):
        D_m: float = param("m^3/rad", "displacement (physics.md §7: 250 cc/rev, the "
                           "secondary drive's unit fixed at full stroke)",
                           250e-6 / (2.0 * math.pi), positive=True)
        eta_hm: float = param("1", "hydromechanical efficiency; the torque is multiplied by "
                              "it motoring and divided by it driven (physics.md §7: 0.95)",
                              0.95, positive=True, max=1.0)
        k_lm: float = param("m^3/(s*Pa)", "cross-port leakage A -> B of the motor "
                            "(physics.md §7: 1e-11)", 1e-11, nonnegative=True)
        I_m: float = param("kg*m^2", "rotor inertia (physics.md §2)", 0.06, positive=True)
        c_m: float = param("N*m*s/rad", "viscous friction coefficient (physics.md §2)", 0.10,
                           nonnegative=True)
        M_m: float = param("N*m", "Coulomb friction torque at zero load (physics.md §2)",
                           2.5, nonnegative=True)
        friction: str = param("1", "Coulomb friction form: tanh (smooth), sign (exact, "
                              "stick/slip events) or karnopp (stick band)", "tanh",
                              kind="choice", choices=tuple(FRICTION_CODES))
        v_eps: float = param("rad/s", "speed scale of tanh friction and stick band of "
                             "karnopp friction (physics.md §3: 0.5 rad/s)", 0.5, positive=True)
        breakaway_ratio: float = param("1", "breakaway (static) over Coulomb friction, for "
                                       "sign and karnopp friction", 1.0, min=1.0)

    def __init__(self, params=None):
        super().__init__(params)
        if self.params.friction == "sign":
            self.modes = (State("slip", "1", doc="+1/-1 slipping, 0 stuck"),)
            self.zero_crossings = (
                ZeroCrossing("halt", 0, "a slipping shaft reaches zero speed"),
                ZeroCrossing("breakaway", +1, "the torque on a stuck shaft exceeds "
                                              "breakaway", fire_at_start=True))

    def derived(self):
        return friction_derived(self.params.friction)

    def initial(self):
        return friction_initial(self.params.friction)

    @staticmethod
    def output(phi, omega, p_A, p_B, D_m, eta_hm, k_lm, v_eps, friction_code):
        dp = p_A - p_B
        q_m = D_m * omega + k_lm * dp
        mean, coulomb = _torque_terms(p_A, p_B, D_m, eta_hm)
        if friction_code == FRICTION_TANH:
            torque = mean - friction_tanh(omega, coulomb, v_eps)
        else:
            torque = mean - coulomb * sign(omega)
        return phi, omega, q_m, torque, dp * q_m

    @staticmethod
    def derivative(omega, slip, p_A, p_B, M_g, D_m, eta_hm, I_m, c_m, M_m, friction_code,
                   v_eps, breakaway_ratio):
        if slip == 0.0:
            return 0.0, 0.0  # stuck (sign friction): the shaft holds still
        drive, m_c = _loads(omega, p_A, p_B, M_g, D_m, eta_hm, c_m, M_m)
        fric = friction_force(friction_code, omega, slip, drive, m_c,
                              breakaway_ratio * m_c, v_eps)
        return omega, (drive - fric) / I_m

    @staticmethod
    def crossings(omega, slip, p_A, p_B, M_g, D_m, eta_hm, c_m, M_m, breakaway_ratio):
        drive, m_c = _loads(omega, p_A, p_B, M_g, D_m, eta_hm, c_m, M_m)
        return friction_crossings(omega, slip, drive, breakaway_ratio * m_c)

    @staticmethod
    def reset(event, phi, p_A, p_B, M_g, D_m, eta_hm, c_m, M_m, breakaway_ratio):
        drive, m_c = _loads(0.0, p_A, p_B, M_g, D_m, eta_hm, c_m, M_m)
        if event == 1.0:  # breakaway: slip in the direction of the drive
            return phi, 0.0, sign(drive)
        return phi, 0.0, friction_new_mode(drive, breakaway_ratio * m_c)
