"""The winch gearbox: a compliant reduction between the hydraulic motor and the drum (eq 15).

Sign convention (physics.md §3): the motor angle ``phi`` and the drum angle ``theta`` are
positive reeling in. The *twist* is the drum-side angle ``delta = phi / i - theta``; a
positive twist means the motor leads and the gear drives the drum in the reel-in sense.

The gearbox owns the twist as its state, integrated from the two speeds, as the cable owns
its stretch: the twist is a few milliradians while ``phi`` and ``theta`` run to hundreds of
radians, so forming ``phi / i - theta`` from the angles would throw its accuracy away (at
rtol 1e-6 and theta ~ 100 rad the difference carries ~1e-4 rad of error, 10 N*m through
``k_g``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, ZeroCrossing, param
from rastflow.registry import register

#: numeric codes of the ``backlash`` choice, passed to the kernels
BACKLASH_CODES = {"none": 0.0, "linear": 1.0, "smooth": 2.0}


def _ramp(x: float, eps: float) -> float:
    """Smooth ramp ``(x + sqrt(x^2 + eps^2)) / 2`` (-> max(x, 0) as eps -> 0), written
    without cancellation for x < 0."""
    root = math.sqrt(x * x + eps * eps)
    if x >= 0.0:
        return 0.5 * (x + root)
    return 0.5 * eps * eps / (root - x)


def _ramp_integral(x: float, eps: float) -> float:
    """An antiderivative of :func:`_ramp`:
    ``(x (x + sqrt(x^2 + eps^2)) + eps^2 asinh(x / eps)) / 4``."""
    return 0.5 * x * _ramp(x, eps) + 0.25 * eps * eps * math.asinh(x / eps)


def _dead_zone(delta: float, code: float, half: float, eps: float) -> tuple[float, float]:
    """The effective twist ``z(delta)`` and its slope ``dz/d delta`` for a backlash form.

    none: ``z = delta``; linear: ``z = delta -/+ half`` outside the gap, 0 inside; smooth:
    ``z = ramp(delta - half) - ramp(-delta - half)`` (odd, C-infinity, within ~eps of the
    linear dead zone away from the corners).
    """
    if code == 0.0:
        return delta, 1.0
    if code == 1.0:
        if delta > half:
            return delta - half, 1.0
        if delta < -half:
            return delta + half, 1.0
        return 0.0, 0.0
    a = delta - half
    b = -delta - half
    z = _ramp(a, eps) - _ramp(b, eps)
    slope = 0.5 * (1.0 + a / math.sqrt(a * a + eps * eps)) \
        + 0.5 * (1.0 + b / math.sqrt(b * b + eps * eps))
    return z, slope


def _twist_potential(delta: float, code: float, half: float, eps: float) -> float:
    """``integral_0^delta z(s) ds``: the stored energy per unit drum-side stiffness."""
    if code == 0.0:
        return 0.5 * delta * delta
    if code == 1.0:
        z, _ = _dead_zone(delta, code, half, eps)
        return 0.5 * z * z
    r0 = _ramp_integral(-half, eps)
    return (_ramp_integral(delta - half, eps) - r0) + (_ramp_integral(-delta - half, eps) - r0)


def _gear_torque(delta, delta_dot, k_g, c_g, code, half, eps):
    """(M_g, effective twist z): the torque of eq 15 with the backlash form."""
    z, slope = _dead_zone(delta, code, half, eps)
    torque = k_g * z + c_g * slope * delta_dot
    if code == 1.0:
        # flanks in contact push, never pull: the damper cannot hold separating flanks
        if z > 0.0:
            torque = max(torque, 0.0)
        elif z < 0.0:
            torque = min(torque, 0.0)
        else:
            torque = 0.0
    return torque, z


@register
class Gearbox(Block):
    """Compliant gear reduction between motor and drum (paper eq 15), optional backlash.

    Without backlash (the paper's form), with the twist ``delta = phi/i - theta``::

        d(delta)/dt = phi_dot/i - theta_dot
        M_g = k_g delta + c_g d(delta)/dt,     M_drum = i M_g

    ``M_g`` loads the motor (eq 13: ``I_m phi'' = ... - M_g``) and ``i M_g`` drives the drum
    (eq 16). ``k_g`` is a motor-side torque per *drum-side* twist, so the drum-side stiffness
    is ``i k_g``; with this reading the gear is energy-consistent: ``M_g phi_dot =
    M_drum theta_dot + dE/dt + power_loss`` with stored energy ``E = i k_g delta^2 / 2`` and
    loss ``i c_g delta_dot^2`` (both outputs). The twist is a state of the block (see the
    module docstring); ``initial: {twist: ...}`` sets a preload, e.g. ``F R_w / (i k_g)``
    for a drum holding tension ``F``.

    Backlash (``backlash: linear | smooth``) is a dead band of total width ``b`` on the
    drum-side twist: the spring and damper act on the effective twist ``z(delta)``,
    ``M_g = k_g z + c_g dz/dt``, and ``E = i k_g int_0^delta z``.

    * ``linear``: piecewise-linear dead zone ``z = delta - sign(delta) b/2`` outside the gap,
      0 inside (no torque); the contact torque is clamped to push only (Modelica's
      ElastoBacklash: separating flanks cannot be held together by the damper), and the
      flank contacts are located as zero-crossing events (``contact``, ``separation``).
    * ``smooth``: the corners rounded over ``b_eps`` (``z = ramp(delta - b/2) -
      ramp(-delta - b/2)``, ``ramp(x) = (x + sqrt(x^2 + b_eps^2))/2``), C-infinity for
      variable-step solvers, no clamp and no events; a residual stiffness of about
      ``k_g b_eps^2 / (2 (b/2)^2)`` remains at the gap centre.

    ==============  ======  ==================================================
    port            unit    meaning
    ==============  ======  ==================================================
    ``phi_dot``     rad/s   motor speed, positive reeling in (in)
    ``theta_dot``   rad/s   drum speed, positive reeling in (in)
    ``M_g``         N*m     torque on the motor, opposing it when positive (out)
    ``M_drum``      N*m     ``i M_g``, torque driving the drum (out)
    ``twist``       rad     drum-side twist ``phi/i - theta`` (out)
    ``power_in``    W       ``M_g phi_dot``, power taken from the motor (out)
    ``power_out``   W       ``M_drum theta_dot``, power delivered to the drum (out)
    ``power_loss``  W       power dissipated in the gear damping, >= 0 (out)
    ``energy``      J       elastic energy stored in the twist (out)
    ==============  ======  ==================================================
    """

    type_name = "gearbox"
    inputs = (Port("phi_dot", "rad/s", doc="motor speed, positive reeling in"),
              Port("theta_dot", "rad/s", doc="drum speed, positive reeling in"))
    outputs = (Port("M_g", "N*m", doc="gear torque on the motor (eq 15), opposing the motor "
                                      "when positive"),
               Port("M_drum", "N*m", doc="torque on the drum, i * M_g, reel-in positive"),
               Port("twist", "rad", doc="drum-side twist phi/i - theta"),
               Port("power_in", "W", doc="M_g * phi_dot: power taken from the motor"),
               Port("power_out", "W", doc="M_drum * theta_dot: power delivered to the drum"),
               Port("power_loss", "W", doc="power dissipated in the gear damping (>= 0)"),
               Port("energy", "J", doc="elastic energy stored in the twist"))
    states = (State("twist", "rad", atol=1e-10, doc="drum-side twist phi/i - theta"),)
    feedthrough = ("phi_dot", "theta_dot")

    @dataclass(frozen=True)
    class Params(Params):
        i: float = param("1", "gear ratio: motor turns per drum turn", 5.0, positive=True)
        k_g: float = param("N*m/rad", "stiffness: motor-side torque per drum-side twist "
                           "(drum-side stiffness is i * k_g)", 1.0e5, nonnegative=True)
        c_g: float = param("N*m*s/rad", "damping: motor-side torque per drum-side twist rate",
                           50.0, nonnegative=True)
        backlash: str = param("1", "backlash form: `none` (eq 15), `linear` dead zone or "
                              "`smooth` dead zone", "none", kind="choice",
                              choices=tuple(BACKLASH_CODES))
        b: float = param("rad", "total backlash (width of the dead band) on the drum-side "
                         "twist", 0.0, nonnegative=True)
        b_eps: float = param("rad", "corner rounding of the `smooth` dead zone", 1e-4,
                             positive=True)

        def validate(self):
            if self.backlash != "none" and not self.b > 0.0:
                raise ValueError(f"`b` must be positive with backlash `{self.backlash}`; "
                                 f"use `backlash: none` for a gear without play")

    def __init__(self, params=None):
        super().__init__(params)
        if self.params.backlash == "linear":
            self.zero_crossings = (
                ZeroCrossing("contact", +1, "the gear flanks close (|twist| reaches b/2)"),
                ZeroCrossing("separation", -1, "the gear flanks open (|twist| drops below "
                                               "b/2)"))

    def derived(self):
        return {"backlash_code": BACKLASH_CODES[self.params.backlash],
                "half_gap": 0.5 * self.params.b}

    @staticmethod
    def output(twist, phi_dot, theta_dot, i, k_g, c_g, backlash_code, half_gap, b_eps):
        rate = phi_dot / i - theta_dot
        torque, z = _gear_torque(twist, rate, k_g, c_g, backlash_code, half_gap, b_eps)
        drum = i * torque
        energy = i * k_g * _twist_potential(twist, backlash_code, half_gap, b_eps)
        # M_g phi_dot - M_drum theta_dot = i M_g rate = dE/dt + loss, dE/dt = i k_g z rate
        loss = i * (torque - k_g * z) * rate
        return torque, drum, twist, torque * phi_dot, drum * theta_dot, loss, energy

    @staticmethod
    def derivative(phi_dot, theta_dot, i):
        return phi_dot / i - theta_dot

    @staticmethod
    def crossings(twist, half_gap):
        gap = abs(twist) - half_gap
        return gap, gap

    @staticmethod
    def reset(twist):
        return twist
