"""The high-pressure supply node with its gas accumulator (paper eq 8, corrected)."""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.registry import register


@register
class SupplyNode(Block):
    r"""Line volume plus a gas-charged accumulator: owns the supply pressure ``p_s``.

    Differential form of eq 8, with the capacitance switching at the precharge:

    .. math:: \dot p_s = \frac{Q_{pump} - Q_{reg} - Q_{pilot} - Q_{servo} - Q_{motor}
              - k_{leak}(p_s - p_0)}{C(p_s)}

    .. math:: C = \frac{V_1 + V_{ao}\left[1 - (p_{ao}/p_s)^{1/\chi}\right]}{E}
              + \frac{V_{ao} (p_{ao}/p_s)^{1/\chi}}{\chi\, p_s}\quad (p_s > p_{ao}),
              \qquad C = \frac{V_1}{E}\quad (p_s \le p_{ao})

    The gas (polytropic, ``p V^chi = p_ao V_ao^chi``) takes part only above its precharge;
    the oil that has entered the accumulator, ``V_ao - V_gas``, is compressible like the
    line oil. ``C`` jumps by ``V_ao / (chi p_ao)`` at the precharge (the bladder engages).
    The switch is declared as a zero crossing (``precharge``, whose reset changes nothing),
    so a variable-step solver stops on it instead of stepping across the jump; it only
    fires while the system starts up or blows down.

    ============  ======  ====================================================
    port          unit    meaning
    ============  ======  ====================================================
    ``q_pump``    m^3/s   pump delivery into the node (in; < 0 when it motors)
    ``q_reg``     m^3/s   drawn by the pump regulator, the pump's q_c2 (in)
    ``q_pilot``   m^3/s   drawn by the pilot valve's supply edge, its q_c1 (in)
    ``q_servo``   m^3/s   drawn by the servo valve's P port, its q_p (in)
    ``q_motor``   m^3/s   drawn by the motor, its q_m (< 0 when it pumps) (in)
    ``p_s``       Pa      supply pressure (out)
    ``v_gas``     m^3     accumulator gas volume (out)
    ============  ======  ====================================================

    Resolutions applied (physics.md section 3):

    * eq 8's two cases are swapped in the paper: the gas takes part only for
      ``p_s > p_ao``; the differential form is used because ``C`` varies with ``p_s``.
    * eq 8's ``Q_c`` is ``q_reg + q_pilot``, ``Q_s`` is ``q_servo + q_motor``, and
      ``Q_leak = k_leak (p_s - p0)``.
    * The pump's bias chamber (eq 3's "V0", its compressibility lumped here) belongs in
      ``V1``. ``V_ao: 0`` removes the accumulator.
    """

    type_name = "supply_node"
    inputs = (Port("q_pump", "m^3/s", doc="pump delivery into the node (< 0 motoring)"),
              Port("q_reg", "m^3/s", doc="flow drawn by the pump regulator (pump q_c2)"),
              Port("q_pilot", "m^3/s", doc="flow drawn by the pilot valve's supply edge "
                                            "(valve q_c1)"),
              Port("q_servo", "m^3/s", doc="flow drawn by the servo valve's P port (servo "
                                            "q_p)"),
              Port("q_motor", "m^3/s", doc="flow drawn by the motor (motor q_m; < 0 when "
                                            "it pumps back)"))
    outputs = (Port("p_s", "Pa", doc="supply pressure"),
               Port("v_gas", "m^3", doc="accumulator gas volume"))
    states = (State("p_s", "Pa", atol=1e2, doc="supply pressure"),)
    zero_crossings = (ZeroCrossing("precharge", 0, "p_s crosses the gas precharge p_ao"),)

    @dataclass(frozen=True)
    class Params(Params):
        V1: float = param("m^3", "line volume, including the pump's bias chamber "
                          "(physics.md: 5 L)", 5e-3, positive=True)
        V_ao: float = param("m^3", "accumulator size: gas volume at precharge (physics.md: "
                            "10 L bladder)", 10e-3, nonnegative=True)
        p_ao: float = param("Pa", "accumulator gas precharge pressure (physics.md: 140 bar, "
                            "about 0.68 p_set)", 140e5, positive=True)
        chi: float = param("1", "polytropic exponent of the gas (physics.md: 1.4, adiabatic)",
                           1.4, min=1.0)
        E: float = param("Pa", "effective bulk modulus of the oil (physics.md)", 1.4e9,
                         positive=True)
        k_leak: float = param("m^3/(s*Pa)", "external leakage coefficient to the case "
                              "(physics.md: about 2 L/min at 207 bar)", 1.6e-12,
                              nonnegative=True)
        p0: float = param("Pa", "case / tank pressure the leakage drains to (physics.md)",
                          2e5, nonnegative=True)

    def initial(self):
        return {"p_s": self.params.p0}

    @staticmethod
    def output(p_s, V_ao, p_ao, chi):
        if p_s > p_ao:
            return p_s, V_ao * (p_ao / p_s) ** (1.0 / chi)
        return p_s, V_ao

    @staticmethod
    def derivative(p_s, q_pump, q_reg, q_pilot, q_servo, q_motor, V1, V_ao, p_ao, chi, E,
                   k_leak, p0):
        if p_s > p_ao:
            v_gas = V_ao * (p_ao / p_s) ** (1.0 / chi)
            cap = (V1 + V_ao - v_gas) / E + v_gas / (chi * p_s)
        else:
            cap = V1 / E
        return (q_pump - q_reg - q_pilot - q_servo - q_motor - k_leak * (p_s - p0)) / cap

    @staticmethod
    def crossings(p_s, p_ao):
        return p_s - p_ao

    @staticmethod
    def reset(p_s):
        return p_s  # nothing jumps: the event only makes the solver restart at the switch
