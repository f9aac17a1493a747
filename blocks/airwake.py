"""Wind over deck behind the hangar: the steady wind with its wake deficit, MIL-F-8785C
Dryden turbulence and the hangar wake's own turbulence, sampled and seeded."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, param
from rastflow.registry import register

FT = 0.3048


def dryden_low_altitude(W20: float, h: float) -> tuple[float, float, float, float, float]:
    """MIL-F-8785C low-altitude Dryden intensities and scales (h in m, W20 in m/s):
    ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``,
    ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, ``L_w = h`` (h and L in ft there).
    Returns (sigma_u, sigma_v, sigma_w, L_uv, L_w) in SI."""
    h_ft = h / FT
    k = 0.177 + 0.000823 * h_ft
    sigma_w = 0.1 * W20
    sigma_uv = sigma_w / k**0.4
    return sigma_uv, sigma_uv, sigma_w, h_ft / k**1.2 * FT, h


def first_order(a_dt: float) -> tuple[float, float]:
    """Exact AR(1) of a first-order Dryden (longitudinal) filter sampled at ``a_dt = T V /
    L``: ``s[k+1] = a s[k] + sqrt(1 - a^2) w[k]`` has unit variance and the continuous
    autocorrelation ``exp(-V tau / L)`` at the samples."""
    a = math.exp(-a_dt)
    return a, math.sqrt(1.0 - a * a)


def second_order_gain(a: float) -> float:
    """Unit-variance gain of the sampled transverse Dryden form used here: the cascade
    ``z[k+1] = a z[k] + (1 - a) w[k]``, ``l[k+1] = a l[k] + (1 - a) z[k]``, output ``sqrt(3)
    z + (1 - sqrt(3)) l`` (the form ``(1 + sqrt(3) tau s) / (1 + tau s)^2`` written as
    ``sqrt(3) / (1 + tau s) + (1 - sqrt(3)) / (1 + tau s)^2``). Returns ``1 / std`` of the
    output for unit white ``w``, from the stationary covariance of (z, l) in closed form."""
    b = 1.0 - a
    # stationary moments of z[k+1] = a z + b w and l[k+1] = a l + b z (unit white w)
    zz = b * b / (1.0 - a * a)
    zl = a * b * zz / (1.0 - a * a)               # E[z l] = a b zz + a^2 E[z l]
    ll = (2.0 * a * b * zl + b * b * zz) / (1.0 - a * a)
    r3 = math.sqrt(3.0)
    var = 3.0 * zz + 2.0 * r3 * (1.0 - r3) * zl + (1.0 - r3) ** 2 * ll
    return 1.0 / math.sqrt(var)


@register
class AirWake(Block):
    """The air velocity at the helicopter in D, sampled at ``period``::

        u_air = -(1 - D(h)) U cos(beta) + g_u,   v_air = -(1 - D(h)) U sin(beta) + g_v,
        w_air = k_w g_w,    D(h) = deficit exp(-h / h_deficit)

    ``U`` is the wind over deck, from ``beta`` to starboard of the bow (the air moves aft
    and to port), ``h`` the probe height above the deck. The gusts ``g`` are the sum of
    the MIL-F-8785C low-altitude Dryden field at ``h_rotor`` with ``W20 = U``
    (:func:`dryden_low_altitude`) and the hangar wake's isotropic Dryden field
    (``sigma = wake_intensity U``, scale ``L_wake``), both frozen and convected at ``U``
    (``tau = L / U``). Longitudinal components are the exact sampled first-order form;
    transverse and vertical ones the sampled second-order form of
    :func:`second_order_gain`, scaled to unit variance. ``k_w`` scales the vertical gusts
    (the deck blocks them). ``turbulence: 0`` leaves the steady wind; ``U = 0`` still air.
    The draws are the block's noise (seeded per run).

    =============  =====  ===============================================
    port           unit   meaning
    =============  =====  ===============================================
    ``h``          m      probe height above the deck (in)
    ``u_air``      m/s    air velocity in D, x (out, held between samples)
    ``v_air``      m/s    air velocity in D, y
    ``w_air``      m/s    air velocity in D, z (down)
    =============  =====  ===============================================
    """

    type_name = "air_wake"
    inputs = (Port("h", "m", doc="probe height above the deck"),)
    outputs = (Port("u_air", "m/s", doc="air velocity in D, x"),
               Port("v_air", "m/s", doc="air velocity in D, y"),
               Port("w_air", "m/s", doc="air velocity in D, z (down)"))
    feedthrough = ("h",)
    discrete_states = tuple(State(n, "1", doc=d) for n, d in (
        ("mu", "MIL longitudinal filter"), ("mv1", "MIL lateral, first lag"),
        ("mv2", "MIL lateral, second lag"), ("mw1", "MIL vertical, first lag"),
        ("mw2", "MIL vertical, second lag"), ("hu", "wake longitudinal filter"),
        ("hv1", "wake lateral, first lag"), ("hv2", "wake lateral, second lag"),
        ("hw1", "wake vertical, first lag"), ("hw2", "wake vertical, second lag")))
    noise = ("n_mu", "n_mv", "n_mw", "n_hu", "n_hv", "n_hw")

    @dataclass(frozen=True)
    class Params(Params):
        U: float = param("m/s", "wind over deck", 0.0, nonnegative=True)
        beta: float = param("rad", "wind direction from the bow, to starboard", 0.0)
        deficit: float = param("1", "hangar-wake mean-speed deficit at the deck", 0.3,
                               min=0.0, max=1.0)
        h_deficit: float = param("m", "height scale of the wake deficit", 3.0,
                                 positive=True)
        turbulence: float = param("1", "turbulence on (1) or off (0), or a scale", 0.0,
                                  nonnegative=True)
        h_rotor: float = param("m", "height of the rotor above the sea (MIL-F-8785C h)",
                               36 * FT, positive=True)
        wake_intensity: float = param("1", "hangar-wake turbulence intensity, of U", 0.12,
                                      nonnegative=True)
        L_wake: float = param("m", "hangar-wake turbulence scale", 6.0, positive=True)
        k_w: float = param("1", "scale of the vertical gusts", 0.5, nonnegative=True)
        period: float = param("s", "sample period", 0.01, positive=True)
        offset: float = param("s", "sample offset", 0.0, nonnegative=True)

    def derived(self):
        p = self.params
        U = max(p.U, 1e-3)   # still air: the filters' constants stay finite (gains 0)
        su, sv, sw, L_uv, L_w = dryden_low_altitude(p.U, p.h_rotor)
        s_wake = p.wake_intensity * p.U
        out = {}
        for name, sigma, L, second in (("mu", su, L_uv, False), ("mv", sv, L_uv, True),
                                       ("mw", sw * p.k_w, L_w, True),
                                       ("hu", s_wake, p.L_wake, False),
                                       ("hv", s_wake, p.L_wake, True),
                                       ("hw", s_wake * p.k_w, p.L_wake, True)):
            a = math.exp(-p.period * U / L)
            if p.turbulence == 0.0 or p.U == 0.0:
                # no gusts: the filters have nothing to remember (their gains are 0), and a
                # memoryless filter keeps the steady solve's Jacobian well conditioned
                a = 0.0
            if second:
                out[f"a_{name}"] = a
                out[f"k_{name}"] = p.turbulence * sigma * second_order_gain(a)
            else:
                a_u, b = first_order(p.period * U / L)
                out[f"a_{name}"] = a if a == 0.0 else a_u
                out[f"k_{name}"] = p.turbulence * sigma * b
        return out

    @staticmethod
    def output(mu, mv1, mv2, mw1, mw2, hu, hv1, hv2, hw1, hw2, h, U, beta, deficit,
               h_deficit, k_mv, k_mw, k_hv, k_hw):
        r3 = math.sqrt(3.0)
        mean = (1.0 - deficit * math.exp(-max(h, 0.0) / h_deficit)) * U
        g_u = mu + hu
        g_v = k_mv * (r3 * mv1 + (1.0 - r3) * mv2) + k_hv * (r3 * hv1 + (1.0 - r3) * hv2)
        g_w = k_mw * (r3 * mw1 + (1.0 - r3) * mw2) + k_hw * (r3 * hw1 + (1.0 - r3) * hw2)
        return -mean * math.cos(beta) + g_u, -mean * math.sin(beta) + g_v, g_w

    @staticmethod
    def update(mu, mv1, mv2, mw1, mw2, hu, hv1, hv2, hw1, hw2, a_mu, k_mu, a_mv, a_mw,
               a_hu, k_hu, a_hv, a_hw, n_mu, n_mv, n_mw, n_hu, n_hv, n_hw):
        return (a_mu * mu + k_mu * n_mu,
                a_mv * mv1 + (1.0 - a_mv) * n_mv, a_mv * mv2 + (1.0 - a_mv) * mv1,
                a_mw * mw1 + (1.0 - a_mw) * n_mw, a_mw * mw2 + (1.0 - a_mw) * mw1,
                a_hu * hu + k_hu * n_hu,
                a_hv * hv1 + (1.0 - a_hv) * n_hv, a_hv * hv2 + (1.0 - a_hv) * hv1,
                a_hw * hw1 + (1.0 - a_hw) * n_hw, a_hw * hw2 + (1.0 - a_hw) * hw1)
