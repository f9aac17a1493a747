"""Motor speed and acceleration feed-forward, loops 3 and 4 of the secondary unit (paper
§2.2, physics.md §4): torque requests that cancel the drive's viscous friction and inertia,
reflected to the motor shaft (drum terms divided by ``i^2``).

Each runs continuous (``period: 0``) or discrete (``period > 0``).
"""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, param
from rastflow.registry import register

from .sampling import offset_param, period_param, sample_time_of


@register
class SpeedFeedforward(Block):
    """Loop 3, speed feed-forward: ``T_v = k_v (c_m + c_w / i^2) phi_dot``, the viscous
    torque of motor and drum at the measured motor speed.

    Discrete (``period > 0``): ``phi_dot`` sampled at the hits, the torque held between.

    ============  =======  ================================
    port          unit     meaning
    ============  =======  ================================
    ``phi_dot``   rad/s    measured motor speed (in)
    ``T_v``       N*m      motor torque request (out)
    ============  =======  ================================
    """

    type_name = "speed_feedforward"
    inputs = (Port("phi_dot", "rad/s", doc="measured motor speed, reel-in positive"),)
    outputs = (Port("T_v", "N*m", doc="speed feed-forward torque request"),)
    feedthrough = ("phi_dot",)

    @dataclass(frozen=True)
    class Params(Params):
        k_v: float = param("1", "feed-forward gain (1 cancels the modelled viscous torque)",
                           1.0)
        c_m: float = param("N*m*s/rad", "motor viscous friction coefficient", 0.10,
                           nonnegative=True)
        c_w: float = param("N*m*s/rad", "drum viscous friction coefficient", 5.0,
                           nonnegative=True)
        i: float = param("1", "gear ratio: motor turns per drum turn", 5.0, positive=True)
        period: float = period_param()
        offset: float = offset_param()

    def sample_time(self):
        return sample_time_of(self.params)

    @staticmethod
    def output(phi_dot, k_v, c_m, c_w, i):
        return k_v * (c_m + c_w / (i * i)) * phi_dot


@register
class AccelerationFeedforward(Block):
    """Loop 4, acceleration feed-forward: ``T_a = k_a (I_m + I_w / i^2) phi_ddot_est``.

    ``phi_ddot_est`` is a filtered derivative of the measured motor speed,
    ``s / (tau_a s + 1)``, built on a first-order lag ``z`` of the speed:

    * continuous: ``tau_a z' = phi_dot - z``, ``phi_ddot_est = (phi_dot - z) / tau_a``;
    * discrete (``period = T > 0``): backward Euler on the lag,
      ``z[k] = (tau_a z[k-1] + T phi_dot[k]) / (tau_a + T)``, whence
      ``phi_ddot_est[k] = (phi_dot[k] - z[k-1]) / (tau_a + T)``. Its pole
      ``tau_a / (tau_a + T)`` lies in (0, 1) for every T, so the estimate never rings, and
      it returns the exact slope of a ramp once the lag has settled.

    Start ``z`` at the initial motor speed (``initial: {z: ...}``) when the motor does not
    start at rest, or the estimate starts with a spike ``phi_dot(0) / tau_a``. Physics.md
    warns that this loop is positive feedback of the measured acceleration: ``k_a`` of 0.8
    or more destabilises the cable-drum mode; keep it near 0.3-0.5.

    ==============  ========  ==========================================
    port            unit      meaning
    ==============  ========  ==========================================
    ``phi_dot``     rad/s     measured motor speed (in)
    ``T_a``         N*m       motor torque request (out)
    ``phi_ddot``    rad/s^2   the acceleration estimate (out)
    ==============  ========  ==========================================
    """

    type_name = "acceleration_feedforward"
    inputs = (Port("phi_dot", "rad/s", doc="measured motor speed, reel-in positive"),)
    outputs = (Port("T_a", "N*m", doc="acceleration feed-forward torque request"),
               Port("phi_ddot", "rad/s^2", doc="filtered-derivative estimate of the motor "
                                               "acceleration"))
    feedthrough = ("phi_dot",)

    @dataclass(frozen=True)
    class Params(Params):
        k_a: float = param("1", "feed-forward gain (keep below about 0.5, see above)", 0.3)
        I_m: float = param("kg*m^2", "motor inertia", 0.06, nonnegative=True)
        I_w: float = param("kg*m^2", "drum inertia", 1.5, nonnegative=True)
        i: float = param("1", "gear ratio: motor turns per drum turn", 5.0, positive=True)
        tau_a: float = param("s", "time constant of the filtered derivative", 2e-3,
                             positive=True)
        period: float = period_param()
        offset: float = offset_param()

    def __init__(self, params=None):
        super().__init__(params)
        lag = State("z", "rad/s", atol=1e-6, doc="first-order lag of the motor speed")
        if self.params.period > 0:
            self.discrete_states = (lag,)
        else:
            self.states = (lag,)

    def sample_time(self):
        return sample_time_of(self.params)

    @staticmethod
    def output(z, phi_dot, k_a, I_m, I_w, i, tau_a, period):
        # period = 0 (continuous) gives (phi_dot - z) / tau_a; see the class docstring
        accel = (phi_dot - z) / (tau_a + period)
        return k_a * (I_m + I_w / (i * i)) * accel, accel

    @staticmethod
    def derivative(z, phi_dot, tau_a):
        return (phi_dot - z) / tau_a

    @staticmethod
    def update(z, phi_dot, tau_a, period):
        return (tau_a * z + period * phi_dot) / (tau_a + period)
