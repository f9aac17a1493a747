"""The cable-tension load cell: a sampled, band-limited, noisy tension measurement.

The sensing element and its conditioning amplifier are a first-order low-pass of bandwidth
``f_c``; the amplifier's electronic noise and the ADC add white noise after it; the ADC
samples at ``period`` (1 kHz by default) and the reading is held between samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, param
from rastflow.registry import register


@register
class LoadCell(Block):
    """A load cell sampled at ``period``: a first-order bandwidth plus seeded white noise::

        tau dF_lag/dt = tension - F_lag,        tau = 1 / (2 pi f_c)
        F_lag[k+1] = a F_lag[k] + (1 - a) tension[k],   a = exp(-2 pi f_c T)
        F_meas[k]  = F_lag[k] + noise_std w[k],          w[k] ~ N(0, 1)

    The discrete law is the exact zero-order-hold equivalent of the continuous lag (exact for
    a tension held over each sample, stable for every ``T`` and ``f_c``): at the sample
    instants a step response is ``F (1 - exp(-t_k / tau))``, the continuous one. The reading
    at hit ``k`` is ``F_lag[k]``, built from the tension up to the previous hit, so the block
    has no feedthrough (it never closes an algebraic loop). ``f_c`` above the Nyquist
    frequency ``1 / (2 T)`` lets the tension alias: a real load cell's anti-alias filter
    sits below it.

    ``w`` is one standard-normal draw per sample hit from the block's own random stream,
    which the engine derives from the run seed and the block's path: runs are reproducible
    and two load cells in one diagram have independent noise. The noise is white at the
    sample rate (it is added after the bandwidth, as an amplifier's and ADC's is).

    Start ``F_lag`` at the expected tension (``initial: {F_lag: 850 lbf}``) to avoid a
    start-up transient from zero.

    ==============  ======  ==================================================
    port            unit    meaning
    ==============  ======  ==================================================
    ``tension``     N       true cable tension (in)
    ``F_meas``      N       measured tension, sampled and held (out)
    ==============  ======  ==================================================
    """

    type_name = "load_cell"
    inputs = (Port("tension", "N", doc="true cable tension"),)
    outputs = (Port("F_meas", "N", doc="measured tension: band-limited, noisy, sampled and "
                                       "held"),)
    discrete_states = (State("F_lag", "N", doc="output of the load cell's first-order "
                                               "bandwidth (the noise-free reading)"),)
    noise = ("w",)

    @dataclass(frozen=True)
    class Params(Params):
        bandwidth: float = param("Hz", "-3 dB bandwidth f_c of the sensing element and its "
                                 "amplifier (first-order low-pass)", 200.0, positive=True)
        noise_std: float = param("N", "standard deviation of the white measurement noise "
                                 "per sample (0: an ideal sensor)", 20.0, nonnegative=True)
        period: float = param("s", "sample period of the load cell's ADC", 1e-3,
                              positive=True)
        offset: float = param("s", "sample offset", 0.0, nonnegative=True)

    def derived(self):
        p = self.params
        return {"a_hold": math.exp(-2.0 * math.pi * p.bandwidth * p.period)}

    @staticmethod
    def output(F_lag, noise_std, w):
        return F_lag + noise_std * w

    @staticmethod
    def update(F_lag, tension, a_hold):
        return a_hold * F_lag + (1.0 - a_hold) * tension
