"""An attitude SCAS (attitude command / attitude hold) for a hovering helicopter."""

from __future__ import annotations

from dataclasses import dataclass

from rastflow.block import Block, Params, Port, State, param
from rastflow.numerics import saturate
from rastflow.registry import register


@register
class AttitudeSCAS(Block):
    """Attitude command / attitude hold on roll and pitch, saturated at the cyclic
    authority::

        e_theta_cmd = sat(K_theta (theta_c - theta) - K_q q + K_itheta i_theta, e_max_lon)
        e_phi_cmd   = sat(K_phi   (phi_c - phi)     - K_p p + K_iphi   i_phi,   e_max_lat)
        di_theta/dt = theta_c - theta,   di_phi/dt = phi_c - phi

    except that an integrator stops while its axis is saturated and its error would drive
    it further (conditional integration, so a saturated axis does not wind up). The
    integral gains stay small (../shared/reference/landing.md section 5: a roll integral
    near the loop crossover leaves a nearly undamped mode at 2.9 rad/s).

    ==================  =====  ===========================================
    port                unit   meaning
    ==================  =====  ===========================================
    ``phi``, ``theta``  rad     attitude, rad (in)
    ``p``, ``q``        1/s    body rates (in)
    ``phi_c``           1      commanded roll, rad (in, from the pilot)
    ``theta_c``         1      commanded pitch, rad (in)
    ``e_phi_cmd``       1      lateral disc-tilt command, rad (out)
    ``e_theta_cmd``     1      longitudinal disc-tilt command, rad (out)
    ==================  =====  ===========================================
    """

    type_name = "attitude_scas"
    inputs = (Port("phi", "rad", doc="roll angle, rad"), Port("theta", "rad", doc="pitch, rad"),
              Port("p", "rad/s", doc="roll rate"), Port("q", "rad/s", doc="pitch rate"),
              Port("phi_c", "rad", doc="commanded roll, rad"),
              Port("theta_c", "rad", doc="commanded pitch, rad"))
    outputs = (Port("e_phi_cmd", "rad", doc="lateral disc-tilt command, rad"),
               Port("e_theta_cmd", "rad", doc="longitudinal disc-tilt command, rad"))
    states = (State("i_phi", "rad*s", atol=1e-6, doc="integral of the roll error, rad s"),
              State("i_theta", "rad*s", atol=1e-6, doc="integral of the pitch error, rad s"))
    feedthrough = ("phi", "theta", "p", "q", "phi_c", "theta_c")

    @dataclass(frozen=True)
    class Params(Params):
        K_theta: float = param("1", "pitch attitude gain", 1.64, nonnegative=True)
        K_q: float = param("s", "pitch rate gain", 0.71, nonnegative=True)
        K_itheta: float = param("1/s", "pitch integral gain", 0.3, nonnegative=True)
        K_phi: float = param("1", "roll attitude gain", 0.40, nonnegative=True)
        K_p: float = param("s", "roll rate gain", 0.10, nonnegative=True)
        K_iphi: float = param("1/s", "roll integral gain", 0.1, nonnegative=True)
        e_max_lon: float = param("rad", "longitudinal cyclic authority (disc tilt), rad", 0.17,
                                 positive=True)
        e_max_lat: float = param("rad", "lateral cyclic authority (disc tilt), rad", 0.14,
                                 positive=True)

    @staticmethod
    def output(i_phi, i_theta, phi, theta, p, q, phi_c, theta_c, K_theta, K_q, K_itheta,
               K_phi, K_p, K_iphi, e_max_lon, e_max_lat):
        lat = K_phi * (phi_c - phi) - K_p * p + K_iphi * i_phi
        lon = K_theta * (theta_c - theta) - K_q * q + K_itheta * i_theta
        return saturate(lat, -e_max_lat, e_max_lat), saturate(lon, -e_max_lon, e_max_lon)

    @staticmethod
    def derivative(i_phi, i_theta, phi, theta, p, q, phi_c, theta_c, K_theta, K_q,
                   K_itheta, K_phi, K_p, K_iphi, e_max_lon, e_max_lat):
        e_phi = phi_c - phi
        e_theta = theta_c - theta
        lat = K_phi * e_phi - K_p * p + K_iphi * i_phi
        lon = K_theta * e_theta - K_q * q + K_itheta * i_theta
        d_phi = 0.0 if (lat > e_max_lat and e_phi > 0.0) or \
            (lat < -e_max_lat and e_phi < 0.0) else e_phi
        d_theta = 0.0 if (lon > e_max_lon and e_theta > 0.0) or \
            (lon < -e_max_lon and e_theta < 0.0) else e_theta
        return d_phi, d_theta
