"""Ship deck motion from a sea spectrum, and the quiescent-period selector.

One seeded wave train drives heave, roll and pitch: ``n_waves`` components with jittered
frequencies over ``[omega_lo, omega_hi]``, Bretschneider amplitudes and random phases, each
degree of freedom through its own second-order response shape (amplitude and phase), then
scaled to its target standard deviation. The trap's displacement follows from the ship's
attitude and heave about its centre of gravity. Every random value is drawn per run from
the block's stream of the run seed (Block.draw).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rastflow.block import Block, Params, Port, param
from rastflow.registry import register


def bretschneider(omega: np.ndarray, H_s: float, T_p: float) -> np.ndarray:
    """Bretschneider (two-parameter Pierson-Moskowitz) wave spectrum, m^2 s/rad::

        S(w) = 5/16 H_s^2 w_p^4 / w^5 exp(-5/4 (w_p / w)^4),   w_p = 2 pi / T_p

    Its integral over all frequencies is ``H_s^2 / 16`` (significant height = 4 sigma)."""
    w = np.asarray(omega, dtype=float)
    wp = 2.0 * math.pi / T_p
    return 5.0 / 16.0 * H_s**2 * wp**4 / w**5 * np.exp(-1.25 * (wp / w) ** 4)


def response_shape(omega: np.ndarray, period: float, zeta: float) -> np.ndarray:
    """Second-order response ``w_n^2 / (w_n^2 - w^2 + 2 j zeta w_n w)``, ``w_n = 2 pi /
    period``: a degree of freedom's RAO shape (its level is set by the target sigma)."""
    wn = 2.0 * math.pi / period
    w = np.asarray(omega, dtype=float)
    return wn * wn / (wn * wn - w * w + 2j * zeta * wn * w)


def wave_train(rng: np.random.Generator, n: int, omega_lo: float, omega_hi: float,
               H_s: float, T_p: float, shapes: list[tuple[float, float, float]]):
    """Frequencies, phases and, per degree of freedom ``(period, zeta, sigma)``, the sine
    and cosine amplitudes of each component: ``dof(t) = sum(a_s sin(th) + a_c cos(th))``,
    ``th = omega t + phase``. Frequency ``i`` is drawn uniformly in its bin of width
    ``(omega_hi - omega_lo) / n`` (jittered, so the train does not repeat)."""
    d_omega = (omega_hi - omega_lo) / n
    omega = omega_lo + (np.arange(n) + rng.uniform(0.0, 1.0, n)) * d_omega
    phase = rng.uniform(0.0, 2.0 * math.pi, n)
    wave = np.sqrt(2.0 * bretschneider(omega, H_s, T_p) * d_omega)
    amps = []
    for period, zeta, sigma in shapes:
        a = wave * response_shape(omega, period, zeta)
        scale = sigma / math.sqrt(0.5 * float(np.sum(np.abs(a) ** 2))) if sigma > 0 else 0.0
        a = a * scale
        amps.append((a.real, a.imag))   # a sin(th + arg) = re(a) sin(th) + im(a) cos(th)
    return omega, phase, amps


def quiescent_start(times: np.ndarray, roll: np.ndarray, pitch: np.ndarray,
                    deck_rate: np.ndarray, window: float, percentile: float,
                    rng: np.random.Generator) -> float:
    """The quiescent-period selector: a start time whose coming ``window`` of deck motion is
    calm. The energy index ``E(t) = (roll/s_r)^2 + (pitch/s_p)^2 + (deck_rate/s_z)^2``,
    each normalised by its standard deviation over the series, is averaged over ``[t, t +
    window]``; one start is drawn uniformly among the grid times whose average lies below
    its ``percentile``. It LOOKS AHEAD: it knows the future motion, as an oracle does, where
    a shipboard quiescent-period predictor must forecast it."""
    def norm(s):
        sd = float(np.std(s))
        return (s / sd) ** 2 if sd > 0 else np.zeros_like(s)

    energy = norm(roll) + norm(pitch) + norm(deck_rate)
    dt = times[1] - times[0]
    k = max(1, round(window / dt))
    csum = np.concatenate([[0.0], np.cumsum(energy)])
    mean = (csum[k:] - csum[:-k]) / k            # mean over [t_i, t_i + window)
    starts = times[:mean.shape[0]]
    calm = np.flatnonzero(mean <= np.percentile(mean, percentile))
    return float(starts[calm[rng.integers(calm.shape[0])]])


@register
class ShipMotion(Block):
    """Heave, roll and pitch of a ship in a seaway, and the trap's motion on its deck::

        dof(t) = sum_i a_s[i] sin(omega_i (t + t0) + psi_i) + a_c[i] cos(...)
        trap displacement (small angles, trap at (x_t, 0, z_t) from the ship's CG, D axes):
            dx = theta_s z_t,   dy = -phi_s z_t,   dz = -theta_s x_t - heave

    ``heave`` is positive up; ``phi_s`` (starboard down) and ``theta_s`` (bow up) in rad.
    The wave train (:func:`wave_train`: Bretschneider spectrum, ``H_s``, ``T_p``) and each
    degree of freedom's second-order response shape (``*_period``, ``*_zeta``) set the
    shape of the motion; its level is the target ``sigma_*`` (0 turns a degree of freedom
    off). With ``quiescent`` the time offset ``t0`` puts the ship, at run time
    ``t_land``, at a start picked by :func:`quiescent_start` from ``[search_from,
    search_to]`` (an oracle: it looks ahead); else ``t0`` is drawn uniformly there.

    ============================  =====  ==========================================
    port                          unit   meaning
    ============================  =====  ==========================================
    ``heave``, ``heave_rate``     m, m/s ship CG heave (up) and its rate
    ``roll``, ``pitch``           1      ship roll and pitch, rad
    ``roll_rate``, ``pitch_rate`` 1/s    their rates
    ``trap_x/y/z``                m      trap displacement in D (z down)
    ``trap_u/v/w``                m/s    trap velocity in D
    ============================  =====  ==========================================
    """

    type_name = "ship_motion"
    outputs = tuple(Port(n, u, doc=d) for n, u, d in (
        ("heave", "m", "ship CG heave, up"), ("roll", "rad", "ship roll"),
        ("pitch", "rad", "ship pitch, bow up"), ("heave_rate", "m/s", "heave rate"),
        ("roll_rate", "rad/s", "roll rate"), ("pitch_rate", "rad/s", "pitch rate"),
        ("trap_x", "m", "trap displacement in D, x"),
        ("trap_y", "m", "trap displacement in D, y"),
        ("trap_z", "m", "trap displacement in D, z (down)"),
        ("trap_u", "m/s", "trap velocity in D, x"), ("trap_v", "m/s", "trap velocity, y"),
        ("trap_w", "m/s", "trap velocity in D, z (down)")))
    drawn = ("omega", "psi", "a_hs", "a_hc", "a_rs", "a_rc", "a_ps", "a_pc", "t0")

    @dataclass(frozen=True)
    class Params(Params):
        n_waves: int = param("1", "wave components", 100, kind="int", min=1, max=2000)
        H_s: float = param("m", "significant wave height", 3.25, positive=True)
        T_p: float = param("s", "peak period", 9.7, positive=True)
        omega_lo: float = param("rad/s", "lowest wave frequency", 0.3, positive=True)
        omega_hi: float = param("rad/s", "highest wave frequency", 2.0, positive=True)
        sigma_heave: float = param("m", "heave standard deviation", 0.7, nonnegative=True)
        sigma_roll: float = param("rad", "roll standard deviation", 4.0 * math.pi / 180,
                                  nonnegative=True)
        sigma_pitch: float = param("rad", "pitch standard deviation", 1.5 * math.pi / 180,
                                   nonnegative=True)
        heave_period: float = param("s", "heave response natural period", 8.0, positive=True)
        heave_zeta: float = param("1", "heave response damping ratio", 0.3, positive=True)
        roll_period: float = param("s", "roll natural period", 10.0, positive=True)
        roll_zeta: float = param("1", "roll damping ratio", 0.08, positive=True)
        pitch_period: float = param("s", "pitch natural period", 7.5, positive=True)
        pitch_zeta: float = param("1", "pitch damping ratio", 0.3, positive=True)
        x_t: float = param("m", "trap forward of the ship's CG (negative: aft)", -45.0)
        z_t: float = param("m", "trap below the ship's CG (negative: above)", -4.0)
        quiescent: bool = param("1", "pick the landing start in a quiescent period (an "
                                "oracle)", True, kind="bool")
        t_land: float = param("s", "run time the quiescent period starts at (the collective "
                              "step)", 20.0, nonnegative=True)
        window: float = param("s", "quiescent window length", 8.0, positive=True)
        percentile: float = param("1", "quiescent: energy index below this percentile",
                                  20.0, min=0.0, max=100.0)
        search_from: float = param("s", "earliest ship time of a start", 25.0,
                                   nonnegative=True)
        search_to: float = param("s", "latest ship time of a start", 180.0, positive=True)

        def validate(self):
            if not self.omega_hi > self.omega_lo:
                raise ValueError("`omega_hi` must be above `omega_lo`")
            if not self.search_to > self.search_from:
                raise ValueError("`search_to` must be after `search_from`")

    def derived(self):
        z = np.zeros(self.params.n_waves)
        return {"omega": z + 1.0, "psi": z, "a_hs": z, "a_hc": z, "a_rs": z, "a_rc": z,
                "a_ps": z, "a_pc": z, "t0": 0.0}

    def draw(self, rng):
        p = self.params
        omega, psi, amps = wave_train(rng, p.n_waves, p.omega_lo, p.omega_hi, p.H_s, p.T_p,
                                      [(p.heave_period, p.heave_zeta, p.sigma_heave),
                                       (p.roll_period, p.roll_zeta, p.sigma_roll),
                                       (p.pitch_period, p.pitch_zeta, p.sigma_pitch)])
        (hs, hc), (rs, rc), (ps, pc) = amps
        out = {"omega": omega, "psi": psi, "a_hs": hs, "a_hc": hc, "a_rs": rs, "a_rc": rc,
               "a_ps": ps, "a_pc": pc}
        if p.quiescent:
            times = np.arange(p.search_from, p.search_to + p.window, 0.1)
            th = np.outer(times, omega) + psi
            s, c = np.sin(th), np.cos(th)
            roll = s @ rs + c @ rc
            pitch = s @ ps + c @ pc
            heave_rate = (c * omega) @ hs - (s * omega) @ hc
            pitch_rate = (c * omega) @ ps - (s * omega) @ pc
            deck_rate = -pitch_rate * p.x_t - heave_rate
            start = quiescent_start(times, roll, pitch, deck_rate, p.window, p.percentile,
                                    rng)
        else:
            start = rng.uniform(p.search_from, p.search_to)
        out["t0"] = start - p.t_land
        return out

    @staticmethod
    def output(t, omega, psi, a_hs, a_hc, a_rs, a_rc, a_ps, a_pc, t0, x_t, z_t):
        h = r = pt = hd = rd = pd = 0.0
        ts = t + t0
        for i in range(omega.shape[0]):
            w = omega[i]
            th = w * ts + psi[i]
            s, c = math.sin(th), math.cos(th)
            h += a_hs[i] * s + a_hc[i] * c
            r += a_rs[i] * s + a_rc[i] * c
            pt += a_ps[i] * s + a_pc[i] * c
            hd += w * (a_hs[i] * c - a_hc[i] * s)
            rd += w * (a_rs[i] * c - a_rc[i] * s)
            pd += w * (a_ps[i] * c - a_pc[i] * s)
        return (h, r, pt, hd, rd, pd,
                pt * z_t, -r * z_t, -pt * x_t - h,
                pd * z_t, -rd * z_t, -pd * x_t - hd)
