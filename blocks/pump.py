"""The primary unit's pressure-compensated pump: swash stroke, adjust cylinder, control chamber.

Paper eqs 1-4 with the resolutions of physics.md section 3. The pilot valve
(:mod:`rastflow.blocks.pressure_valve`), the bleed orifice (:mod:`rastflow.blocks.orifice`)
and the supply node (:mod:`rastflow.blocks.supply`) are separate blocks: this block owns the
stroke piston's position and speed and the control-chamber pressure, and takes the flows
of the valve and the orifice as inputs.
"""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Params, Port, State, param
from rastflow.blocks.piston_stops import (
    PistonWithStops,
    landing_mode,
    slip_stop_events,
    slip_stop_reset,
    stop_crossings,
    stop_events,
    stop_side,
)
from rastflow.numerics import FRICTION_TANH, friction_force
from rastflow.registry import register

#: the end-stop events, always declared; the stick/slip events follow them for `sign`.
STOP_CROSSINGS = stop_crossings("the stroke piston", "x1max")


@register
class PressureCompensatedPump(PistonWithStops):
    r"""Over-centre variable pump whose stroke a bias piston and a control piston set.

    Pump flow (eq 1), with the stroke ``x1`` in ``[-x1max, x1max]`` so the pump can motor
    (negative flow) when the secondary unit pumps back:

    .. math:: Q_p = \eta_v\, n\, (x_1 / x_{1max})\, V_p

    Adjust cylinder (eq 2, complete as printed: the "=" fell onto the next line):

    .. math:: m_{c1}\ddot x_1 + c_{c1}\dot x_1 + \mu_1\,\mathrm{sgn}\,\dot x_1 + k_{c1} x_1
              = A_s p_s - A_v p_v - d_s p_s + f_{c0}

    Regulator draw from the supply (eq 3), with the bias chamber on ``p_s`` and its leak to
    the case (the paper's ``p_a`` is the case pressure ``p0``, not chamber A of eq 12):

    .. math:: Q_{c2} = A_s \dot x_1 + k_l (p_s - p_0) + \zeta_1 (p_s - p_v)

    Control chamber (eq 4; its volume shrinks as the pump strokes up):

    .. math:: \dot p_v = \frac{E}{V_2 - A_v x_1}
              \left[Q_v - Q_0 + A_v \dot x_1 - \zeta_1 (p_v - p_s)\right]

    ==========  ======  ==========================================================
    port        unit    meaning
    ==========  ======  ==========================================================
    ``p_s``     Pa      supply pressure (in; from the supply node)
    ``q_v``     m^3/s   net pilot-valve flow into the control chamber (in)
    ``q_0``     m^3/s   bleed-orifice flow out of the control chamber (in)
    ``q_p``     m^3/s   pump delivery into the supply node, < 0 motoring (out)
    ``q_c2``    m^3/s   flow the regulator draws from the supply (out)
    ``x1``      m       stroke-piston position, > 0 strokes up (out)
    ``v1``      m/s     stroke-piston speed (out)
    ``p_v``     Pa      control-chamber pressure (out)
    ``stroke``  1       normalized stroke ``x1 / x1max`` (out)
    ==========  ======  ==========================================================

    Resolutions applied (physics.md section 3):

    * eq 1's "V0" is the pump displacement ``V_p`` (per radian; ``n`` in rad/s, so 125
      cc/rev at 1780 rpm gives 3.71e-3 m^3/s before ``eta_v``); eq 3's "V0" is the bias
      chamber volume, whose compressibility term ``(dp_s/dt / E)(V0 + A_s x1)`` is lumped into
      the supply node: add the bias-chamber volume to the supply node's ``V1``. ``A_b`` of eq
      3 is ``A_s``.
    * ``q_c2`` also carries the control-chamber leak ``zeta1 (p_s - p_v)``, which eq 4 feeds
      from the supply side, so the supply node's flow balance closes. The flow the pilot
      valve's supply edge draws is the valve's own ``q_c1`` output; wire both into the
      supply node (together they are eq 8's ``Q_c``).
    * End stops at ``+-x1max`` are inelastic clamps located as events: the piston stops
      dead (``x1 = +-x1max``, ``v1 = 0``, mode ``stop = +-1``) and rests until the net force
      pulls it off (beyond the breakaway force for ``sign``/``karnopp`` friction, at zero
      for ``tanh``). The stroke therefore never leaves ``[-x1max, x1max]``, with no penalty
      stiffness. A run that starts on a stop must set the mode too:
      ``initial: {x1: 0.02, stop: 1}``.
    * Coulomb friction ``mu1``: ``friction: tanh`` (default, ``mu1 tanh(v1/v_eps)``),
      ``karnopp`` (stick band ``|v1| < v_eps``) or ``sign`` (exact, with stick/slip mode
      ``slip`` and events), from :mod:`rastflow.numerics`.
    """

    stop_events_declared = STOP_CROSSINGS
    type_name = "pressure_compensated_pump"
    inputs = (Port("p_s", "Pa", doc="supply pressure"),
              Port("q_v", "m^3/s", doc="net pilot-valve flow into the control chamber"),
              Port("q_0", "m^3/s", doc="bleed-orifice flow out of the control chamber"))
    outputs = (Port("q_p", "m^3/s", doc="pump delivery into the supply node (< 0 motoring)"),
               Port("q_c2", "m^3/s", doc="flow the regulator draws from the supply: bias "
                                         "piston, bias-chamber leak and control-chamber leak"),
               Port("x1", "m", doc="stroke-piston position (> 0 strokes the pump up)"),
               Port("v1", "m/s", doc="stroke-piston speed"),
               Port("p_v", "Pa", doc="control-chamber pressure"),
               Port("stroke", "1", doc="normalized stroke x1 / x1max"))
    states = (State("x1", "m", atol=1e-7, doc="stroke-piston position"),
              State("v1", "m/s", atol=1e-6, doc="stroke-piston speed"),
              State("p_v", "Pa", atol=1e2, doc="control-chamber pressure"))
    feedthrough = ("p_s",)

    @dataclass(frozen=True)
    class Params(Params):
        n: float = param("rad/s", "pump shaft speed (physics.md: 1780 rpm, 4-pole 60 Hz "
                         "motor)", 1780.0 * 3.141592653589793 / 30.0, positive=True)
        V_p: float = param("m^3/rad", "pump displacement at full stroke, eq 1's V0 "
                           "(physics.md: 125 cc/rev)", 125e-6 / (2.0 * 3.141592653589793),
                           positive=True)
        eta_v: float = param("1", "volumetric efficiency (physics.md: 0.97)", 0.97,
                             positive=True, max=1.0)
        x1max: float = param("m", "stroke-piston travel to full stroke, either side of "
                             "centre (physics.md: 20 mm)", 0.020, positive=True)
        m_c1: float = param("kg", "moving mass of the adjust cylinder (physics.md)", 2.0,
                            positive=True)
        c_c1: float = param("N*s/m", "viscous damping of the adjust cylinder (physics.md)",
                            1500.0, nonnegative=True)
        mu1: float = param("N", "Coulomb friction force of the adjust cylinder (physics.md)",
                           100.0, nonnegative=True)
        friction: str = param("1", "Coulomb friction form: tanh (smooth), sign (exact, "
                              "stick/slip events) or karnopp (stick band)", "tanh",
                              kind="choice", choices=("tanh", "sign", "karnopp"))
        v_eps: float = param("m/s", "speed scale of tanh friction and stick band of "
                             "karnopp friction (physics.md: 1 mm/s)", 1e-3, positive=True)
        breakaway_ratio: float = param("1", "breakaway (static) over Coulomb friction, for "
                                       "sign and karnopp friction", 1.0, min=1.0)
        k_c1: float = param("N/m", "bias spring rate (physics.md)", 5000.0, nonnegative=True)
        f_c0: float = param("N", "bias spring preload, stroking the pump up (physics.md)",
                            200.0)
        A_s: float = param("m^2", "bias piston area on p_s, eq 3's A_b (physics.md: 16 mm "
                           "bore)", 2.0e-4, positive=True)
        A_v: float = param("m^2", "control piston area on p_v (physics.md: 32 mm bore)",
                           8.0e-4, positive=True)
        d_s: float = param("m^2", "swash reaction coefficient; -d_s p_s de-strokes "
                           "(physics.md)", 5.0e-5, nonnegative=True)
        V2: float = param("m^3", "control-chamber volume at x1 = 0 (physics.md)", 5e-5,
                          positive=True)
        zeta1: float = param("m^3/(s*Pa)", "leak coefficient supply -> control chamber "
                             "(physics.md)", 1e-12, nonnegative=True)
        k_l: float = param("m^3/(s*Pa)", "leak coefficient bias chamber -> case "
                           "(physics.md)", 1e-12, nonnegative=True)
        E: float = param("Pa", "effective bulk modulus of the oil (physics.md)", 1.4e9,
                         positive=True)
        p0: float = param("Pa", "case / tank pressure (physics.md)", 2e5, nonnegative=True)

        def validate(self):
            if not self.V2 > self.A_v * self.x1max:
                raise ValueError(f"`V2` must exceed A_v * x1max = {self.A_v * self.x1max:g} "
                                 f"m^3, or the control chamber empties at full stroke")

    def initial_states(self):
        return {"p_v": self.params.p0}

    @staticmethod
    def output(x1, v1, p_v, p_s, n, V_p, eta_v, x1max, A_s, zeta1, k_l, p0):
        q_p = eta_v * n * (x1 / x1max) * V_p
        q_c2 = A_s * v1 + k_l * (p_s - p0) + zeta1 * (p_s - p_v)
        return q_p, q_c2, x1, v1, p_v, x1 / x1max

    @staticmethod
    def derivative(x1, v1, p_v, stop, slip, p_s, q_v, q_0, x1max, m_c1, c_c1, mu1,
                   friction_code, v_eps, breakaway_ratio, k_c1, f_c0, A_s, A_v, d_s, V2,
                   zeta1, E):
        dp_v = E / (V2 - A_v * x1) * (q_v - q_0 + A_v * v1 - zeta1 * (p_v - p_s))
        if stop != 0.0 or slip == 0.0:
            return 0.0, 0.0, dp_v  # resting on a stop, or stuck (sign friction)
        drive = A_s * p_s - A_v * p_v - d_s * p_s + f_c0 - k_c1 * x1 - c_c1 * v1
        fric = friction_force(friction_code, v1, slip, drive, mu1,
                              breakaway_ratio * mu1, v_eps)
        return v1, (drive - fric) / m_c1, dp_v

    @staticmethod
    def crossings(x1, p_v, stop, p_s, x1max, mu1, friction_code, breakaway_ratio, k_c1,
                  f_c0, A_s, A_v, d_s):
        drive = A_s * p_s - A_v * p_v - d_s * p_s + f_c0 - k_c1 * x1  # at rest
        lift = 0.0 if friction_code == FRICTION_TANH else breakaway_ratio * mu1
        return stop_events(x1, x1max, stop, drive, lift)

    @staticmethod
    def reset(event, x1, v1, p_v, p_s, x1max, mu1, friction_code, breakaway_ratio, k_c1,
              f_c0, A_s, A_v, d_s):
        if event == 2.0:  # lift-off: free, from rest on the stop
            return x1, 0.0, p_v, 0.0
        side = stop_side(event)
        drive = A_s * p_s - A_v * p_v - d_s * p_s + f_c0 - k_c1 * side * x1max
        lift = 0.0 if friction_code == FRICTION_TANH else breakaway_ratio * mu1
        return side * x1max, 0.0, p_v, landing_mode(side, drive, lift)

    @staticmethod
    def crossings_sign(x1, v1, p_v, stop, slip, p_s, x1max, mu1, breakaway_ratio, k_c1,
                       f_c0, A_s, A_v, d_s, c_c1):
        drive = A_s * p_s - A_v * p_v - d_s * p_s + f_c0 - k_c1 * x1 - c_c1 * v1
        return slip_stop_events(x1, v1, x1max, stop, slip, drive, breakaway_ratio * mu1)

    @staticmethod
    def reset_sign(event, x1, v1, p_v, stop, slip, p_s, x1max, mu1, breakaway_ratio, k_c1,
                   f_c0, A_s, A_v, d_s):
        base = A_s * p_s - A_v * p_v - d_s * p_s + f_c0
        x_new, stop_new, slip_new = slip_stop_reset(
            event, x1, x1max, stop, base - k_c1 * x1,
            base - k_c1 * stop_side(event) * x1max, breakaway_ratio * mu1)
        return x_new, 0.0, p_v, stop_new, slip_new
