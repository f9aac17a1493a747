"""The legacy drive's rope accumulator: a moving sheave block on a gas-loaded piston between
the winch drum and the cable (physics.md §7, the paper's introduction).

Sign convention: ``x_p`` positive moves the piston so that it releases cable and compresses
the gas; the released cable ``x_s = n x_p`` lengthens the path drum-to-probe, so the cable's
stretch rate becomes ``v_e + v_reel - v_s`` with ``v_s = n x_p'``.
"""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.numerics import friction_tanh
from rastflow.registry import register

#: numeric codes of the ``precharge`` choice, passed to the kernels
PRECHARGE_CODES = {"fixed": 0.0, "tension_set": 1.0}


def _gas_force(x_p, F_set, n, A_p, V_g, p_pre, chi, precharge_code):
    """(gas force on the piston, gas pressure, gas volume) at piston position ``x_p``."""
    p_charge = n * F_set / A_p if precharge_code == 1.0 else p_pre
    volume = V_g - A_p * x_p
    pressure = p_charge * (V_g / volume) ** chi
    return pressure * A_p, pressure, volume


def _drive(x_p, v_p, tension, F_set, n, A_p, V_g, p_pre, chi, c_p, precharge_code):
    """Every force on the piston except seal friction and the stops, > 0 releasing cable."""
    f_gas, _, _ = _gas_force(x_p, F_set, n, A_p, V_g, p_pre, chi, precharge_code)
    return n * tension - f_gas - c_p * v_p


@register
class RopeAccumulator(Block):
    r"""Moving sheave block (reeving ``n``) on a preloaded gas spring, with end stops.

    The cable passes ``n`` times over the sheaves, so the piston carries ``n F`` and moves
    ``1/n`` of the cable it releases (physics.md §7)::

        m_p x_p'' = n F - F_gas(x_p) - c_p x_p' - F_cp tanh(x_p' / v_eps)
        F_gas = p_pre A_p (V_g / (V_g - A_p x_p))^chi,       x_s = n x_p,   v_s = n x_p'

    ``precharge: fixed`` (default) is one fielded unit: ``p_pre`` holds for every set
    point. ``precharge: tension_set`` is physics.md's best case, a precharge scheduled with
    the set point, ``p_pre A_p = n F_set`` (adds the input ``F_set``).

    Linearised about ``x_p = 0`` with ``F_gas = n F``, the cable-side spring rate is
    ``k_c = chi F A_p / (n V_g)`` (``dF/F = chi dV/V_g``); the cable-side mass and damping
    are ``m_p / n^2`` and ``c_p / n^2``, the seal friction ``F_cp / n``. The static position
    under a tension ``F`` is ``x_p = (V_g / A_p) (1 - (p_pre A_p / (n F))^(1/chi))``.

    End stops at ``x_p = +-x_pmax`` are located events (``upper_stop``, ``lower_stop``):
    the piston hits with restitution ``e`` (default 0, a cushioned cylinder end) and rests
    on the stop (mode ``stop`` = +1 or -1, ``x_p`` held, ``v_s`` = 0: the cable then sees
    the bare cable stiffness) until the force on it points away from the stop
    (``lift_off``). Every hit and lift-off is logged by the engine.

    ==============  ======  ====================================================
    port            unit    meaning
    ==============  ======  ====================================================
    ``tension``     N       cable tension F (in)
    ``F_set``       N       tension set point (in; read only with ``precharge: tension_set``)
    ``x_p``         m       piston position, > 0 releasing cable (out)
    ``x_s``         m       cable released, ``n x_p`` (out)
    ``v_s``         m/s     cable release rate ``n x_p'``; subtract from ``v_reel`` (out)
    ``p_gas``       Pa      gas pressure (out)
    ``V_gas``       m^3     gas volume ``V_g - A_p x_p`` (out)
    ``stop``        1       +1/-1 resting on the upper/lower stop, 0 free (out)
    ==============  ======  ====================================================
    """

    type_name = "rope_accumulator"
    outputs = (Port("x_p", "m", doc="piston position, > 0 releasing cable and compressing "
                                    "the gas"),
               Port("x_s", "m", doc="cable released by the accumulator, n * x_p"),
               Port("v_s", "m/s", doc="cable release rate n * dx_p/dt (the cable's stretch "
                                      "rate is v_e + v_reel - v_s)"),
               Port("p_gas", "Pa", doc="gas pressure"),
               Port("V_gas", "m^3", doc="gas volume V_g - A_p x_p"),
               Port("stop", "1", doc="+1/-1 resting on the upper/lower end stop, 0 free"))
    states = (State("x_p", "m", atol=1e-8, doc="piston position"),
              State("v_p", "m/s", atol=1e-8, doc="piston velocity"))
    modes = (State("stop", "1", doc="+1/-1 resting on the upper/lower end stop, 0 free"),)
    zero_crossings = (
        ZeroCrossing("upper_stop", +1, "the piston reaches +x_pmax (gas side)"),
        ZeroCrossing("lower_stop", -1, "the piston reaches -x_pmax (rod side)"),
        ZeroCrossing("lift_off", +1, "the force on a resting piston points away from its "
                                     "stop", fire_at_start=True))

    @dataclass(frozen=True)
    class Params(Params):
        n: float = param("1", "reeving: cable parts on the moving sheave block, cable "
                         "released per piston travel (physics.md §7: 4)", 4.0, min=1.0)
        A_p: float = param("m^2", "gas piston area (physics.md §7: 100 mm bore)",
                           7.853981633974483e-3, positive=True)
        V_g: float = param("m^3", "gas volume at x_p = 0 (physics.md §7: 20 L design, 2-80 "
                           "L swept)", 20e-3, positive=True)
        p_pre: float = param("Pa", "gas pressure at x_p = 0, fixed precharge (chosen: 42 bar "
                             "centres the piston at 1844 lbf, the geometric mean of 850-4000 "
                             "lbf, with n = 4 and 100 mm bore; unused with precharge "
                             "tension_set)", 42e5, positive=True)
        chi: float = param("1", "polytropic exponent of the gas (1.4, adiabatic)", 1.4,
                           min=1.0)
        m_p: float = param("kg", "moving mass: sheave block, piston and rod (physics.md §7: "
                           "80 kg guessed, 5 kg cable side)", 80.0, positive=True)
        c_p: float = param("N*s/m", "viscous damping of the piston, orifice plus seals "
                           "(physics.md §7: 2000)", 2000.0, nonnegative=True)
        F_cp: float = param("N", "seal Coulomb friction of the piston (physics.md §7: 800 N, "
                            "45 lbf cable side)", 800.0, nonnegative=True)
        v_eps: float = param("m/s", "speed scale of the tanh seal friction (physics.md §7: "
                             "0.01 m/s)", 0.01, positive=True)
        x_pmax: float = param("m", "end stops at +-x_pmax (physics.md §7: 0.6 m, 2.4 m of "
                              "cable)", 0.6, positive=True)
        e: float = param("1", "coefficient of restitution at the end stops (0: cushioned, "
                         "the piston comes to rest)", 0.0, min=0.0, max=1.0)
        v_rest: float = param("m/s", "piston impact speed below which it comes to rest on "
                              "the stop (guards against Zeno chatter)", 1e-6,
                              nonnegative=True)
        precharge: str = param("1", "`fixed` (one unit, p_pre for every set point) or "
                               "`tension_set` (p_pre A_p = n F_set, physics.md's best case)",
                               "fixed", kind="choice", choices=tuple(PRECHARGE_CODES))
        F_rest: float = param("N", "tension whose gas-spring equilibrium is the piston's "
                              "start with the fixed precharge (0: start at x_p = 0; the "
                              "scheduled precharge always rests at 0); a rest beyond a stop "
                              "starts on that stop", 0.0, nonnegative=True)

        def validate(self):
            if not self.V_g > self.A_p * self.x_pmax:
                raise ValueError(f"`V_g` ({self.V_g:g} m^3) must exceed the volume swept to "
                                 f"the upper stop, A_p * x_pmax = "
                                 f"{self.A_p * self.x_pmax:g} m^3; raise V_g or lower "
                                 f"x_pmax")

    def __init__(self, params=None):
        super().__init__(params)
        # F_set is read only with the scheduled precharge; declared either way, so that one
        # diagram switches the precharge by a parameter
        self.inputs = (Port("tension", "N", doc="cable tension F"),
                       Port("F_set", "N", doc="tension set point (read only by the "
                                              "scheduled precharge p_pre A_p = n F_set)"))
        # only the scheduled precharge's outputs depend on F_set: the fixed unit's do not,
        # so it closes no algebraic loop when F_set is wired from the tension itself
        self.feedthrough = ("F_set",) if self.params.precharge == "tension_set" else ()

    def kernel(self, name):
        if name == "output" and self.params.precharge == "fixed":
            return RopeAccumulator.output_fixed
        return super().kernel(name)

    def derived(self):
        return {"precharge_code": PRECHARGE_CODES[self.params.precharge]}

    def initial(self):
        """At rest: x_p = 0, or with the fixed precharge and ``F_rest`` the equilibrium
        ``p_pre A_p (V_g / (V_g - A_p x_p))^chi = n F_rest``, clipped to the stops."""
        p = self.params
        if p.precharge != "fixed" or p.F_rest <= 0.0:
            return {"x_p": 0.0, "v_p": 0.0, "stop": 0.0}
        volume = p.V_g * (p.p_pre * p.A_p / (p.n * p.F_rest)) ** (1.0 / p.chi)
        x_p = (p.V_g - volume) / p.A_p
        stop = 1.0 if x_p >= p.x_pmax else -1.0 if x_p <= -p.x_pmax else 0.0
        return {"x_p": min(max(x_p, -p.x_pmax), p.x_pmax), "v_p": 0.0, "stop": stop}

    @staticmethod
    def output_fixed(x_p, v_p, stop, n, A_p, V_g, p_pre, chi):
        """The outputs with the fixed precharge (no F_set: no feedthrough)."""
        _, pressure, volume = _gas_force(x_p, 0.0, n, A_p, V_g, p_pre, chi, 0.0)
        return x_p, n * x_p, n * v_p, pressure, volume, stop

    @staticmethod
    def output(x_p, v_p, stop, F_set, n, A_p, V_g, p_pre, chi, precharge_code):
        _, pressure, volume = _gas_force(x_p, F_set, n, A_p, V_g, p_pre, chi, precharge_code)
        return x_p, n * x_p, n * v_p, pressure, volume, stop

    @staticmethod
    def derivative(x_p, v_p, stop, tension, F_set, n, A_p, V_g, p_pre, chi, m_p, c_p, F_cp,
                   v_eps, precharge_code):
        if stop != 0.0:
            return 0.0, 0.0  # resting on a stop
        drive = _drive(x_p, v_p, tension, F_set, n, A_p, V_g, p_pre, chi, c_p,
                       precharge_code)
        return v_p, (drive - friction_tanh(v_p, F_cp, v_eps)) / m_p

    @staticmethod
    def crossings(x_p, v_p, stop, tension, F_set, n, A_p, V_g, p_pre, chi, c_p, x_pmax,
                  precharge_code):
        if stop != 0.0:
            # resting: leave when the force pulls the piston away from its stop
            away = -stop * _drive(x_p, 0.0, tension, F_set, n, A_p, V_g, p_pre, chi, c_p,
                                  precharge_code)
            return -1.0, 1.0, away
        return x_p - x_pmax, x_p + x_pmax, -1.0

    @staticmethod
    def reset(event, x_p, v_p, x_pmax, e, v_rest):
        if event == 2.0:  # lift-off: free again, from rest on the stop
            return x_p, 0.0, 0.0
        x_hit = x_pmax if event == 0.0 else -x_pmax
        v_new = -e * v_p
        if abs(v_new) <= v_rest:
            return x_hit, 0.0, 1.0 if event == 0.0 else -1.0
        return x_hit, v_new, 0.0
