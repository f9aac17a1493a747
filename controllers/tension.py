"""Cable-tension loops 1 and 2 of the secondary unit (paper §2.2, physics.md §4).

Both turn a tension into a motor torque request through the lever ``R_w / i`` (drum radius
over gear ratio): a tension ``F`` on the drum is the motor torque ``F R_w / i`` at steady
state. Each runs continuous (``period: 0``) or discrete (``period > 0``, e.g. 0.5 ms).
"""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, param
from rastflow.numerics import saturate
from rastflow.registry import register

from .pi import _windup_rate
from .sampling import offset_param, period_param, sample_time_of


@register
class TensionForward(Block):
    """Loop 1, tension forward control: the torque that holds the set tension at rest,
    ``T_ff = (R_w / i) F_set``.

    Discrete (``period > 0``): ``F_set`` sampled at the hits and the torque held between.

    ===========  ======  ================================
    port         unit    meaning
    ===========  ======  ================================
    ``F_set``    N       tension set point (in)
    ``T_ff``     N*m     motor torque request (out)
    ===========  ======  ================================
    """

    type_name = "tension_forward"
    inputs = (Port("F_set", "N", doc="tension set point"),)
    outputs = (Port("T_ff", "N*m", doc="feed-forward motor torque request (R_w/i) F_set"),)
    feedthrough = ("F_set",)

    @dataclass(frozen=True)
    class Params(Params):
        R_w: float = param("m", "drum radius", 0.15, positive=True)
        i: float = param("1", "gear ratio: motor turns per drum turn", 5.0, positive=True)
        period: float = period_param()
        offset: float = offset_param()

    def sample_time(self):
        return sample_time_of(self.params)

    @staticmethod
    def output(F_set, R_w, i):
        return R_w / i * F_set


def _pi_rate(e, raw, T_min, T_max, saturated):
    """Conditional integration: hold the integral while the PI's own output, or (with
    ``saturated`` = +1/-1) the actuator downstream, is saturated and the error pushes further
    into the saturation."""
    if saturated * e > 0.0:
        return 0.0
    return _windup_rate(e, raw, T_min, T_max)


@register
class TensionPI(Block):
    """Loop 2, tension PI feedback with anti-windup::

        T_pi = sat[(R_w / i) (K_p e + K_i I), T_min, T_max],   e = F_set - F_m,   I' = e

    Anti-windup is conditional integration: ``I`` is held while the output is clamped at
    ``T_min``/``T_max`` and ``e`` pushes further out. With ``windup_input: true`` the block
    takes an extra input ``saturated`` (-1/0/+1, e.g. ``swash_position_loop.saturated``, set
    when the *total* torque request exceeds what the motor can give) and holds ``I`` while
    ``saturated * e > 0`` too. It is read by the integrator only, so it closes no
    algebraic loop.

    Continuous (``period: 0``): ``dI/dt = e``. Discrete (``period > 0``): forward Euler,
    ``I[k+1] = I[k] + T e[k]``, the output computed at the hits and held (zero-order hold);
    it agrees with the continuous law to O(T).

    ===============  ======  ==========================================
    port             unit    meaning
    ===============  ======  ==========================================
    ``F_set``        N       tension set point (in)
    ``F_m``          N       measured (filtered) tension (in)
    ``saturated``    1       -1/0/+1 downstream saturation (in, only with ``windup_input``)
    ``T_pi``         N*m     motor torque request (out)
    ``e``            N       tension error ``F_set - F_m`` (out)
    ===============  ======  ==========================================
    """

    type_name = "tension_pi"
    outputs = (Port("T_pi", "N*m", doc="PI motor torque request"),
               Port("e", "N", doc="tension error F_set - F_m"))
    feedthrough = ("F_set", "F_m")

    @dataclass(frozen=True)
    class Params(Params):
        K_p: float = param("1", "proportional gain (tension per tension error)", 0.2)
        K_i: float = param("1/s", "integral gain", 5.0)
        R_w: float = param("m", "drum radius", 0.15, positive=True)
        i: float = param("1", "gear ratio: motor turns per drum turn", 5.0, positive=True)
        T_min: float = param("N*m", "lower limit of the PI torque request (the default is no "
                             "limit in practice)", -1e6)
        T_max: float = param("N*m", "upper limit of the PI torque request (the default is no "
                             "limit in practice)", 1e6)
        windup_input: bool = param("1", "add the input `saturated` (downstream saturation "
                                   "flag) to the anti-windup", False, kind="bool")
        period: float = period_param()
        offset: float = offset_param()

        def validate(self):
            if not self.T_max > self.T_min:
                raise ValueError("`T_max` must be above `T_min`")

    def __init__(self, params=None):
        super().__init__(params)
        ports = [Port("F_set", "N", doc="tension set point"),
                 Port("F_m", "N", doc="measured (filtered) tension")]
        if self.params.windup_input:
            ports.append(Port("saturated", "1", doc="downstream saturation: +1 high, -1 low, "
                                                    "0 none (anti-windup)"))
        self.inputs = tuple(ports)
        integral = State("I", "N*s", atol=1e-6, doc="integral of the tension error")
        if self.params.period > 0:
            self.discrete_states = (integral,)
        else:
            self.states = (integral,)

    def sample_time(self):
        return sample_time_of(self.params)

    def derived(self):
        # without the input, a constant 0 stands in for it (same kernels either way)
        return {} if self.params.windup_input else {"saturated": 0.0}

    @staticmethod
    def output(I, F_set, F_m, K_p, K_i, R_w, i, T_min, T_max):
        e = F_set - F_m
        return saturate(R_w / i * (K_p * e + K_i * I), T_min, T_max), e

    @staticmethod
    def derivative(I, F_set, F_m, saturated, K_p, K_i, R_w, i, T_min, T_max):
        e = F_set - F_m
        return _pi_rate(e, R_w / i * (K_p * e + K_i * I), T_min, T_max, saturated)

    @staticmethod
    def update(I, F_set, F_m, saturated, K_p, K_i, R_w, i, T_min, T_max, period):
        e = F_set - F_m
        return I + period * _pi_rate(e, R_w / i * (K_p * e + K_i * I), T_min, T_max,
                                     saturated)
