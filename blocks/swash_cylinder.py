"""The secondary unit's swash-plate adjust cylinder (paper eqs 9 and 12)."""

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
STOP_CROSSINGS = stop_crossings("the piston", "x2max")


@register
class SwashCylinder(PistonWithStops):
    r"""Double-acting cylinder that sets the motor displacement ``alpha = x2 / x2max``.

    Piston (eq 9), with the restoring force ``f_g`` physics.md provides for the undefined
    term of the paper:

    .. math:: m_{c2}\ddot x_2 + c_{c2}\dot x_2 + \mu_2\,\mathrm{sgn}\,\dot x_2
              = A (p_a - p_b) - f_g,\qquad f_g = c_{fg} (p_s - p_0) A x_2 / x_{2max}

    Chambers (eq 12), A growing and B shrinking with ``x2``, cross leak ``zeta2``:

    .. math:: \dot p_a = \frac{E}{V_a + A x_2}\left[Q_a - A\dot x_2 - \zeta_2 (p_a - p_b)\right]
              ,\qquad
              \dot p_b = \frac{E}{V_b - A x_2}\left[A\dot x_2 + \zeta_2 (p_a - p_b) - Q_b\right]

    ==========  ======  ==============================================
    port        unit    meaning
    ==========  ======  ==============================================
    ``q_a``     m^3/s   flow into chamber A (in; servo valve q_a)
    ``q_b``     m^3/s   flow out of chamber B (in; servo valve q_b)
    ``p_s``     Pa      supply pressure, for the restoring force (in)
    ``x2``      m       piston position (out)
    ``v2``      m/s     piston speed (out)
    ``p_a``     Pa      chamber A pressure (out)
    ``p_b``     Pa      chamber B pressure (out)
    ``alpha``   1       normalized stroke x2 / x2max, the motor displacement (out)
    ==========  ======  ==============================================

    Resolutions applied (physics.md section 3):

    * eq 9's ``f_g`` is undefined in the paper; ``c_fg`` scales the swash restoring force
      (0 by default, as in physics.md's final set).
    * eq 12's signs are consistent with the volumes ``V_a + A x2`` and ``V_b - A x2``.
    * End stops at ``+-x2max`` are inelastic clamps located as events (mode ``stop``), so
      ``alpha`` never leaves ``[-1, 1]``: the piston stops dead and rests until the net force
      pulls it off (beyond breakaway for ``sign``/``karnopp`` friction, at zero for
      ``tanh``). A run that starts on a stop must set the mode: ``initial: {x2: 0.025,
      stop: 1}``.
    * Coulomb friction ``mu2``: ``friction: tanh`` (default), ``karnopp`` or ``sign``
      (exact, stick/slip mode ``slip`` with events), from :mod:`rastflow.numerics`.
    """

    stop_events_declared = STOP_CROSSINGS
    type_name = "swash_cylinder"
    inputs = (Port("q_a", "m^3/s", doc="flow into chamber A"),
              Port("q_b", "m^3/s", doc="flow out of chamber B"),
              Port("p_s", "Pa", doc="supply pressure, for the swash restoring force"))
    outputs = (Port("x2", "m", doc="piston position"),
               Port("v2", "m/s", doc="piston speed"),
               Port("p_a", "Pa", doc="chamber A pressure"),
               Port("p_b", "Pa", doc="chamber B pressure"),
               Port("alpha", "1", doc="normalized stroke x2 / x2max (motor displacement)"))
    # atol of v2 (chosen): the speed error that moves a chamber pressure by its own atol
    # (100 Pa) within the cylinder's hydraulic period, E A dv / (V w_n) with
    # w_n = sqrt(2 E A^2 / (V m_c2)) = 5400 rad/s at the defaults: dv = 1.5e-5 m/s. The
    # 1e-6 it had was fifteen times tighter than the pressures it drives and limited most
    # steps of a noisy run (secondary_load_cell.yaml: 303k steps, 219k now)
    states = (State("x2", "m", atol=1e-7, doc="piston position"),
              State("v2", "m/s", atol=1e-5, doc="piston speed"),
              State("p_a", "Pa", atol=1e2, doc="chamber A pressure"),
              State("p_b", "Pa", atol=1e2, doc="chamber B pressure"))

    @dataclass(frozen=True)
    class Params(Params):
        x2max: float = param("m", "piston travel to full displacement, either side of "
                             "centre (physics.md: 25 mm)", 0.025, positive=True)
        A: float = param("m^2", "piston area, both sides (physics.md: 40 mm bore)", 1.26e-3,
                         positive=True)
        m_c2: float = param("kg", "moving mass of piston and swash plate (physics.md)", 3.0,
                            positive=True)
        c_c2: float = param("N*s/m", "viscous damping (physics.md)", 2000.0,
                            nonnegative=True)
        mu2: float = param("N", "Coulomb friction force (physics.md)", 200.0,
                           nonnegative=True)
        friction: str = param("1", "Coulomb friction form: tanh (smooth), sign (exact, "
                              "stick/slip events) or karnopp (stick band)", "tanh",
                              kind="choice", choices=("tanh", "sign", "karnopp"))
        v_eps: float = param("m/s", "speed scale of tanh friction and stick band of "
                             "karnopp friction (physics.md: 1 mm/s)", 1e-3, positive=True)
        breakaway_ratio: float = param("1", "breakaway (static) over Coulomb friction, for "
                                       "sign and karnopp friction", 1.0, min=1.0)
        V_a: float = param("m^3", "chamber A volume at x2 = 0, with its line (physics.md)",
                           5e-5, positive=True)
        V_b: float = param("m^3", "chamber B volume at x2 = 0, with its line (physics.md)",
                           5e-5, positive=True)
        zeta2: float = param("m^3/(s*Pa)", "cross-leak coefficient A -> B (chosen like "
                             "physics.md's zeta1)", 1e-12, nonnegative=True)
        c_fg: float = param("1", "restoring-force coefficient of f_g (physics.md: 0)", 0.0)
        E: float = param("Pa", "effective bulk modulus of the oil (physics.md)", 1.4e9,
                         positive=True)
        p0: float = param("Pa", "case / tank pressure (physics.md)", 2e5, nonnegative=True)

        def validate(self):
            for name in ("V_a", "V_b"):
                if not getattr(self, name) > self.A * self.x2max:
                    raise ValueError(f"`{name}` must exceed A * x2max = "
                                     f"{self.A * self.x2max:g} m^3, or the chamber empties "
                                     f"at full stroke")

    def initial_states(self):
        return {"p_a": self.params.p0, "p_b": self.params.p0}

    @staticmethod
    def output(x2, v2, p_a, p_b, x2max):
        return x2, v2, p_a, p_b, x2 / x2max

    @staticmethod
    def derivative(x2, v2, p_a, p_b, stop, slip, q_a, q_b, p_s, x2max, A, m_c2, c_c2, mu2,
                   friction_code, v_eps, breakaway_ratio, V_a, V_b, zeta2, c_fg, E, p0):
        leak = zeta2 * (p_a - p_b)
        dp_a = E / (V_a + A * x2) * (q_a - A * v2 - leak)
        dp_b = E / (V_b - A * x2) * (A * v2 + leak - q_b)
        if stop != 0.0 or slip == 0.0:
            return 0.0, 0.0, dp_a, dp_b  # resting on a stop, or stuck (sign friction)
        drive = A * (p_a - p_b) - c_fg * (p_s - p0) * A * x2 / x2max - c_c2 * v2
        fric = friction_force(friction_code, v2, slip, drive, mu2,
                              breakaway_ratio * mu2, v_eps)
        return v2, (drive - fric) / m_c2, dp_a, dp_b

    @staticmethod
    def crossings(x2, p_a, p_b, stop, p_s, x2max, A, mu2, friction_code, breakaway_ratio,
                  c_fg, p0):
        drive = A * (p_a - p_b) - c_fg * (p_s - p0) * A * x2 / x2max  # at rest
        lift = 0.0 if friction_code == FRICTION_TANH else breakaway_ratio * mu2
        return stop_events(x2, x2max, stop, drive, lift)

    @staticmethod
    def reset(event, x2, v2, p_a, p_b, p_s, x2max, A, mu2, friction_code, breakaway_ratio,
              c_fg, p0):
        if event == 2.0:  # lift-off: free, from rest on the stop
            return x2, 0.0, p_a, p_b, 0.0
        side = stop_side(event)
        drive = A * (p_a - p_b) - c_fg * (p_s - p0) * A * side
        lift = 0.0 if friction_code == FRICTION_TANH else breakaway_ratio * mu2
        return side * x2max, 0.0, p_a, p_b, landing_mode(side, drive, lift)

    @staticmethod
    def crossings_sign(x2, v2, p_a, p_b, stop, slip, p_s, x2max, A, c_c2, mu2,
                       breakaway_ratio, c_fg, p0):
        drive = A * (p_a - p_b) - c_fg * (p_s - p0) * A * x2 / x2max - c_c2 * v2
        return slip_stop_events(x2, v2, x2max, stop, slip, drive, breakaway_ratio * mu2)

    @staticmethod
    def reset_sign(event, x2, v2, p_a, p_b, stop, slip, p_s, x2max, A, mu2,
                   breakaway_ratio, c_fg, p0):
        x_new, stop_new, slip_new = slip_stop_reset(
            event, x2, x2max, stop, A * (p_a - p_b) - c_fg * (p_s - p0) * A * x2 / x2max,
            A * (p_a - p_b) - c_fg * (p_s - p0) * A * stop_side(event), breakaway_ratio * mu2)
        return x_new, 0.0, p_a, p_b, stop_new, slip_new
