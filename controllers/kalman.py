"""A Kalman filter of the cable tension and its rate, from the sampled load cell.

The filter is filterpy's functional ``predict``/``update`` (module-level functions of
``x, P, F, Q`` and ``x, P, z, R, H``), called from the block's kernels; the engine owns its
memory: the estimate *and* the covariance are discrete states. Both are scalar states (the
covariance's upper triangle), not an ``(n,)``/``(n, n)`` pair, because a vector-valued held
slot sends the whole diagram off the compiled numba backend.

numba cannot compile filterpy, so the compiled backend runs :func:`_kalman_cycle` instead
(:func:`rastflow.block.compiled_as`): the same predict and Joseph-form update, the same
matrix products in the same order, in the numpy numba compiles; its test holds it to
filterpy's values. The filter cycle then runs inside the compiled loops at each sample hit
(about 1 us) instead of in Python (2 x 35 us per hit, plus the loop's return to Python).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from rastflow.block import Block, Params, Port, State, compiled_as, param
from rastflow.registry import register


def _filterpy():
    """filterpy's functional predict/update, imported on first use (it pulls in
    scipy.integrate, which `rastflow --help` and the catalogue must not pay for)."""
    from filterpy.kalman import predict, update

    return predict, update


def _constant_rate(period, q_jerk):
    """Transition and process noise of the constant-tension-rate model ``d2F/dt2 = w``,
    ``w`` white with spectral density ``q_jerk``: the exact discretization over ``T``
    (filterpy.common.Q_continuous_white_noise(2, T, q_jerk), written out)."""
    T = period
    transition = np.array([[1.0, T], [0.0, 1.0]])
    q = q_jerk * np.array([[T**3 / 3.0, T**2 / 2.0], [T**2 / 2.0, T]])
    return transition, q


def _rate_model(F, F_rate, P_FF, P_FR, P_RR, F_meas, period, q_jerk, noise_std):
    """The two-state model's (x, P, F, Q, z, R, H) for one cycle."""
    transition, q = _constant_rate(period, q_jerk)
    x = np.array([F, F_rate])
    P = np.array([[P_FF, P_FR], [P_FR, P_RR]])
    z = np.array([F_meas])
    R = np.array([[noise_std * noise_std]])
    H = np.array([[1.0, 0.0]])                  # the load cell reads F
    return x, P, transition, q, z, R, H


def _rate_v_e_model(F, F_rate, v_e, P_FF, P_FR, P_Fv, P_RR, P_Rv, P_vv, F_meas, v_reel,
                    period, q_jerk, q_v, k_f, noise_std, rate_law_std):
    """The three-state model's (x, P, F, Q, z, R, H): the constant-rate model plus ``v_e``
    as a random walk, measured by the load cell and the cable law
    ``dF/dt - k_f v_e = k_f v_reel`` (a pseudo-measurement whose noise is the neglected
    damping term)."""
    rate_transition, rate_q = _constant_rate(period, q_jerk)
    transition = np.eye(3)
    transition[:2, :2] = rate_transition
    q = np.zeros((3, 3))
    q[:2, :2] = rate_q
    q[2, 2] = q_v * period
    x = np.array([F, F_rate, v_e])
    P = np.array([[P_FF, P_FR, P_Fv], [P_FR, P_RR, P_Rv], [P_Fv, P_Rv, P_vv]])
    z = np.array([F_meas, k_f * v_reel])
    R = np.zeros((2, 2))
    R[0, 0] = noise_std * noise_std
    R[1, 1] = rate_law_std * rate_law_std
    H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -k_f]])
    return x, P, transition, q, z, R, H


def _filterpy_cycle(x, P, F, Q, z, R, H):
    """filterpy's predict over the period, then its update with ``z``; P symmetrized
    against rounding."""
    predict, update = _filterpy()
    x, P = predict(x, P, F, Q)
    x, P = update(x, P, z, R, H)
    return x, 0.5 * (P + P.T)


def _kalman_cycle(x, P, F, Q, z, R, H):
    """:func:`_filterpy_cycle` in the numpy numba compiles, product for product as filterpy
    writes them: predict ``x = F x``, ``P = F P F' + Q``; update ``S = H P H' + R``,
    ``K = P H' S^-1``, ``x = x + K (z - H x)``, Joseph form
    ``P = (I - K H) P (I - K H)' + K R K'``."""
    x = np.dot(F, x)
    P = np.dot(np.dot(F, P), F.T) + Q
    y = z - np.dot(H, x)
    S = np.dot(np.dot(H, P), H.T) + R
    K = np.dot(np.dot(P, H.T), np.linalg.inv(S))
    x = x + np.dot(K, y)
    I_KH = np.eye(x.shape[0]) - np.dot(K, H)
    P = np.dot(np.dot(I_KH, P), I_KH.T) + np.dot(np.dot(K, R), K.T)
    return x, 0.5 * (P + P.T)


def _posterior_rate(x, P):
    return float(x[0]), float(x[1]), float(P[0, 0]), float(P[0, 1]), float(P[1, 1])


def _posterior_rate_v_e(x, P):
    return (float(x[0]), float(x[1]), float(x[2]), float(P[0, 0]), float(P[0, 1]),
            float(P[0, 2]), float(P[1, 1]), float(P[1, 2]), float(P[2, 2]))


def _cycle_rate_compiled(F, F_rate, P_FF, P_FR, P_RR, F_meas, period, q_jerk, noise_std):
    x, P = _kalman_cycle(*_rate_model(F, F_rate, P_FF, P_FR, P_RR, F_meas, period, q_jerk,
                                      noise_std))
    return _posterior_rate(x, P)


@compiled_as(_cycle_rate_compiled)
@functools.lru_cache(maxsize=8)
def _cycle_rate(F, F_rate, P_FF, P_FR, P_RR, F_meas, period, q_jerk, noise_std):
    """One filter cycle of the two-state model (predict over ``T``, update with
    ``F_meas``), as floats (x0, x1, P00, P01, P11). At a sample hit the block's output and
    its update run the same filter cycle on the same arguments; the memo (a pure function
    of its arguments, so runs stay independent and deterministic) makes the second a
    look-up."""
    x, P = _filterpy_cycle(*_rate_model(F, F_rate, P_FF, P_FR, P_RR, F_meas, period, q_jerk,
                                        noise_std))
    return _posterior_rate(x, P)


def _cycle_rate_v_e_compiled(F, F_rate, v_e, P_FF, P_FR, P_Fv, P_RR, P_Rv, P_vv, F_meas,
                             v_reel, period, q_jerk, q_v, k_f, noise_std, rate_law_std):
    x, P = _kalman_cycle(*_rate_v_e_model(F, F_rate, v_e, P_FF, P_FR, P_Fv, P_RR, P_Rv,
                                          P_vv, F_meas, v_reel, period, q_jerk, q_v, k_f,
                                          noise_std, rate_law_std))
    return _posterior_rate_v_e(x, P)


@compiled_as(_cycle_rate_v_e_compiled)
@functools.lru_cache(maxsize=8)
def _cycle_rate_v_e(F, F_rate, v_e, P_FF, P_FR, P_Fv, P_RR, P_Rv, P_vv, F_meas, v_reel,
                    period, q_jerk, q_v, k_f, noise_std, rate_law_std):
    """One filter cycle of the three-state model, as floats (x0, x1, x2, P00, P01, P02,
    P11, P12, P22), memoized as :func:`_cycle_rate`."""
    x, P = _filterpy_cycle(*_rate_v_e_model(F, F_rate, v_e, P_FF, P_FR, P_Fv, P_RR, P_Rv,
                                            P_vv, F_meas, v_reel, period, q_jerk, q_v, k_f,
                                            noise_std, rate_law_std))
    return _posterior_rate_v_e(x, P)


@register
class KalmanTensionEstimator(Block):
    """Kalman estimate of the cable tension ``F`` and its rate from the load cell, sampled
    at ``period``; optionally (``estimate_v_e: true``) the cable-end velocity too.

    **Model** (``estimate_v_e: false``, state ``x = [F, dF/dt]``): a constant tension rate
    driven by white jerk of spectral density ``q_jerk``::

        x[k+1] = [[1, T], [0, 1]] x[k] + process noise,
        Q = q_jerk [[T^3/3, T^2/2], [T^2/2, T]]          (exact for white jerk)
        F_meas[k] = F[k] + v[k],   R = noise_std^2        (the load cell's noise)

    The model needs no plant parameters, so it holds whatever drives the tension (heave,
    friction reversals at zero speed, the 6 Hz cable-drum mode, slack). Its steady-state
    filter is, for small ``T``, the second-order low-pass with a zero
    ``(sqrt2 w_n s + w_n^2) / (s^2 + sqrt2 w_n s + w_n^2)`` with ``w_n = (q_jerk / (R T))^(1/4)``:
    it follows a tension ramp without lag, and ``q_jerk`` is its one tuning knob.

    **Default** ``q_jerk = 1e9 N^2/s^3``, chosen for the bandwidth it gives with the default
    load cell (20 N at 1 kHz): ``w_n = 2 pi 36 Hz``. The filter's error transfer is
    ``s^2 / (s^2 + sqrt2 w_n s + w_n^2)``, so at the 6 Hz cable-drum mode (physics.md §2) it
    tracks to ``(w / w_n)^2`` = 3 % with under half a degree of phase (the 2 ms measurement
    filter lags 4 degrees there), while its noise is half the load cell's (that of the 2 ms
    filter) and ``w_n`` stays far below the 500 Hz Nyquist frequency. In jerk terms: the
    rate's random walk moves ``sqrt(q_jerk t)`` = 13 kN/s in one 0.17 s period of the cable
    mode, the rate amplitude of that mode at 80 lbf. Ten times less ``q_jerk`` lowers ``w_n``
    1.8-fold (``w_n ~ q_jerk^(1/4)``) and triples the error at the cable mode; ten times
    more brings the noise up to 0.65 of the load cell's. A noisier load cell (larger
    ``noise_std``) lowers ``w_n`` by itself, as it should.

    **With** ``estimate_v_e: true`` (state ``x = [F, dF/dt, v_e]``, extra input ``v_reel``):
    ``v_e`` is a random walk of spectral density ``q_v``, tied to the tension rate by the
    cable law of a taut cable (physics.md §3, paper eq 17),
    ``dF/dt = k_f (v_e + v_reel) + c_f d(v_e + v_reel)/dt``, whose damping term is treated
    as noise: a second measurement row ``k_f v_reel = dF/dt - k_f v_e`` with standard
    deviation ``rate_law_std``. Default ``q_v = 25 m^2/s^3``: the heave's cable-end speed
    changes by about 5 m/s per second (18 ft/s at 9.5/min, physics.md §5);
    ``rate_law_std = 3000 N/s``: ``c_f`` times the stretch acceleration of the cable mode
    (about 1 m/s^2 at 30 lbf). ``v_e`` is then observable (``(dF/dt) / k_f - v_reel``,
    filtered); it does not sharpen ``F``, because an unknown random-walk ``v_e`` absorbs
    whatever the tension rate does. The cable law holds while the cable is taut only: in
    slack ``v_e_est`` is meaningless. Drum speed enters as the cable speed ``v_reel`` (m/s,
    the drum's ``v_reel`` port, reel-in positive), so no drum radius is needed here; the
    default model does not use it, so it has no such input.

    **Timing.** At each hit the filter predicts over ``T``, updates with the measurement of
    that hit and outputs the posterior, held until the next hit (feedthrough ``F_meas``; a
    load cell breaks any algebraic loop, its reading is built from earlier tension). Run it
    at the load cell's period and offset: a faster filter would re-read a held sample as
    fresh independent noise. The estimate is of the load cell's band-limited tension: the
    load cell's lag (``1 / (2 pi f_c)`` plus one sample) is not undone. The output kernel
    and the update kernel run the same cycle (the engine calls both at a hit, and a kernel
    cannot hand its result to the other): on the python backend 2 x 35 us per hit (2 x 55
    us with ``v_e``), compiled about 1 us. ``P`` is stored
    as its upper triangle and symmetrized after each update (the Joseph form, so it stays
    positive definite).

    Start ``F`` at the expected tension (``initial: {F: 850 lbf}``); the initial
    uncertainty comes from ``F_std0`` etc., or from ``initial: {P_FF: ...}``.

    The secondary unit switches its tension measurement to the estimate with one wire:
    ``{from: <estimator>.F_est, to: tension_pi.F_m}`` (both N).

    ===============  ======  ==================================================
    port             unit    meaning
    ===============  ======  ==================================================
    ``F_meas``       N       load-cell reading (in)
    ``v_reel``       m/s     cable speed at the drum, reel-in positive (in, only with
                             ``estimate_v_e``)
    ``F_est``        N       tension estimate (out)
    ``F_rate_est``   N/s     tension-rate estimate (out)
    ``F_std``        N       standard deviation of ``F_est``, ``sqrt(P_FF)`` (out)
    ``v_e_est``      m/s     cable-end velocity estimate, positive away from the winch
                             (out, only with ``estimate_v_e``)
    ===============  ======  ==================================================
    """

    type_name = "kalman_tension_estimator"

    @dataclass(frozen=True)
    class Params(Params):
        noise_std: float = param("N", "standard deviation of the load cell's noise; the "
                                 "measurement noise is R = noise_std^2 (set it to the load "
                                 "cell's `noise_std`)", 20.0, positive=True)
        q_jerk: float = param("N^2/s^3", "process noise: spectral density of the white "
                              "tension jerk d2F/dt2 driving the tension-rate random walk",
                              1e9, positive=True)
        estimate_v_e: bool = param("1", "also estimate the cable-end velocity v_e from the "
                                   "cable law (adds the input `v_reel` and the output "
                                   "`v_e_est`)", False, kind="bool")
        k_f: float = param("N/m", "cable stiffness in the cable law (estimate_v_e only)",
                           1.85e5, positive=True)
        q_v: float = param("m^2/s^3", "process noise: spectral density of the cable-end "
                           "acceleration driving the v_e random walk (estimate_v_e only)",
                           25.0, positive=True)
        rate_law_std: float = param("N/s", "standard deviation of the cable-law residual "
                                    "c_f d(v_e + v_reel)/dt, the damping term the rate model "
                                    "neglects (estimate_v_e only)", 3000.0, positive=True)
        F_std0: float = param("N", "initial standard deviation of the tension estimate",
                              5000.0, positive=True)
        F_rate_std0: float = param("N/s", "initial standard deviation of the tension-rate "
                                   "estimate", 5000.0, positive=True)
        v_e_std0: float = param("m/s", "initial standard deviation of the v_e estimate "
                                "(estimate_v_e only)", 5.0, positive=True)
        period: float = param("s", "sample period (use the load cell's)", 1e-3,
                              positive=True)
        offset: float = param("s", "sample offset (use the load cell's)", 0.0,
                              nonnegative=True)

    def __init__(self, params=None):
        super().__init__(params)
        inputs = [Port("F_meas", "N", doc="load-cell reading")]
        outputs = [Port("F_est", "N", doc="tension estimate"),
                   Port("F_rate_est", "N/s", doc="tension-rate estimate"),
                   Port("F_std", "N", doc="standard deviation of the tension estimate")]
        states = [State("F", "N", doc="tension estimate (posterior)"),
                  State("F_rate", "N/s", doc="tension-rate estimate (posterior)")]
        if self.params.estimate_v_e:
            inputs.append(Port("v_reel", "m/s", doc="cable speed at the drum (R_w "
                                                    "theta_dot), reel-in positive"))
            outputs.append(Port("v_e_est", "m/s", doc="cable-end velocity estimate, "
                                                      "positive away from the winch"))
            states.append(State("v_e", "m/s", doc="cable-end velocity estimate (posterior)"))
            states += [State("P_FF", "N^2", doc="covariance of F"),
                       State("P_FR", "N^2/s", doc="covariance of F and F_rate"),
                       State("P_Fv", "N*m/s", doc="covariance of F and v_e"),
                       State("P_RR", "N^2/s^2", doc="covariance of F_rate"),
                       State("P_Rv", "N*m/s^2", doc="covariance of F_rate and v_e"),
                       State("P_vv", "m^2/s^2", doc="covariance of v_e")]
        else:
            states += [State("P_FF", "N^2", doc="covariance of F"),
                       State("P_FR", "N^2/s", doc="covariance of F and F_rate"),
                       State("P_RR", "N^2/s^2", doc="covariance of F_rate")]
        self.inputs = tuple(inputs)
        self.outputs = tuple(outputs)
        self.discrete_states = tuple(states)
        self.feedthrough = tuple(p.name for p in inputs)

    def initial(self):
        p = self.params
        values = {"P_FF": p.F_std0**2, "P_FR": 0.0, "P_RR": p.F_rate_std0**2}
        if p.estimate_v_e:
            values.update({"P_Fv": 0.0, "P_Rv": 0.0, "P_vv": p.v_e_std0**2})
        return values

    def kernel(self, name):
        if self.params.estimate_v_e and name in ("output", "update"):
            return getattr(type(self), f"{name}_v_e")
        return super().kernel(name)

    # -- x = [F, dF/dt] -------------------------------------------------------------------
    @staticmethod
    def output(F, F_rate, P_FF, P_FR, P_RR, F_meas, period, q_jerk, noise_std):
        x0, x1, p00, _p01, _p11 = _cycle_rate(F, F_rate, P_FF, P_FR, P_RR, F_meas, period,
                                              q_jerk, noise_std)
        return x0, x1, math.sqrt(p00)

    @staticmethod
    def update(F, F_rate, P_FF, P_FR, P_RR, F_meas, period, q_jerk, noise_std):
        return _cycle_rate(F, F_rate, P_FF, P_FR, P_RR, F_meas, period, q_jerk, noise_std)

    # -- x = [F, dF/dt, v_e] --------------------------------------------------------------
    @staticmethod
    def output_v_e(F, F_rate, v_e, P_FF, P_FR, P_Fv, P_RR, P_Rv, P_vv, F_meas, v_reel,
                   period, q_jerk, q_v, k_f, noise_std, rate_law_std):
        post = _cycle_rate_v_e(F, F_rate, v_e, P_FF, P_FR, P_Fv, P_RR, P_Rv, P_vv, F_meas,
                               v_reel, period, q_jerk, q_v, k_f, noise_std, rate_law_std)
        return post[0], post[1], math.sqrt(post[3]), post[2]

    @staticmethod
    def update_v_e(F, F_rate, v_e, P_FF, P_FR, P_Fv, P_RR, P_Rv, P_vv, F_meas, v_reel,
                   period, q_jerk, q_v, k_f, noise_std, rate_law_std):
        return _cycle_rate_v_e(F, F_rate, v_e, P_FF, P_FR, P_Fv, P_RR, P_Rv, P_vv, F_meas,
                               v_reel, period, q_jerk, q_v, k_f, noise_std, rate_law_std)
