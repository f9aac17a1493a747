"""Cable-end velocity sources: the ramped MIL sinusoid and the landing-bounce stop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.blocks.heave  # noqa: F401 - registers the block
from rastflow.errors import CompileError

FT = 0.3048
ROUNDOFF = 1e-12  # absolute, on values of order 1 m/s or 1 m


def _source(files, params, t_end="10 s", dt="1 ms", log_rate="100 Hz"):
    # an integrator of v_e next to the source checks the closed-form x_e: RK4 on dx/dt = f(t)
    # is Simpson's rule, global error ~ h^4/2880 max|f''''| T, below 1e-11 here
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: end, type: cable_end_velocity, params: {{{params}}}}}
          - {{id: x, type: integrator, params: {{unit: m}}}}
        connections:
          - {{from: end.v_e, to: x.u}}
        simulation: {{t_end: {t_end}, dt: {dt}, log: {{rate: {log_rate}}}}}
    """)
    model = rastflow.load(doc.path)
    return model, rastflow.simulate(model)


def test_ramped_sine_in_literature_units(files):
    _, result = _source(files, "V_pk: 18 ft/s, frequency: 9.5 1/min, ramp_time: 3 s")
    t, v = result.t, result["end.v_e"]
    omega = 2 * math.pi * 9.5 / 60
    ramp = np.where(t < 3.0, 0.5 * (1 - np.cos(math.pi * t / 3.0)), 1.0)
    np.testing.assert_allclose(v, 18 * FT * ramp * np.sin(omega * t), rtol=0, atol=ROUNDOFF)
    # hand values: mid-ramp (w = 1/2) and after it
    k = int(np.argmin(np.abs(t - 1.5)))
    assert v[k] == pytest.approx(18 * FT * 0.5 * math.sin(omega * 1.5), abs=ROUNDOFF)
    k = int(np.argmin(np.abs(t - 5.0)))
    assert v[k] == pytest.approx(18 * FT * math.sin(omega * 5.0), abs=ROUNDOFF)
    np.testing.assert_allclose(result["end.x_e"], result["x.y"], rtol=0, atol=1e-10)


def test_sine_without_ramp(files):
    _, result = _source(files, "V_pk: 2 m/s, frequency: 0.5 Hz, ramp_time: 0", t_end="4 s")
    t = result.t
    np.testing.assert_allclose(result["end.v_e"], 2 * np.sin(math.pi * t), rtol=0,
                               atol=ROUNDOFF)
    np.testing.assert_allclose(result["end.x_e"], 2 * (1 - np.cos(math.pi * t)) / math.pi,
                               rtol=0, atol=ROUNDOFF)


def test_sine_whose_frequency_equals_the_ramp_rate(files):
    # omega = pi / ramp_time makes one of the closed form's terms 0/0; it must stay finite
    _, result = _source(files, "V_pk: 1 m/s, frequency: 0.25 Hz, ramp_time: 2 s", t_end="4 s")
    np.testing.assert_allclose(result["end.x_e"], result["x.y"], rtol=0, atol=1e-10)


def test_bounce_stops_within_the_stop_duration_and_holds(files):
    model, result = _source(files, "profile: bounce, v_bounce: -12 ft/s, ramp_time: 3 s, "
                                   "stop_time: 6 s, stop_duration: 0.2 s",
                            t_end="8 s", dt="1 ms", log_rate="1 kHz")
    t, v = result.t, result["end.v_e"]
    vb = -12 * FT
    assert model.breakpoints == (6.0, 6.2)
    assert np.all(v[(t >= 3.0) & (t <= 6.0)] == pytest.approx(vb, abs=ROUNDOFF))
    stopping = (t > 6.0) & (t < 6.2)
    np.testing.assert_allclose(v[stopping], vb * (1 - (t[stopping] - 6.0) / 0.2), rtol=0,
                               atol=1e-12)
    k = int(np.argmin(np.abs(t - 6.1)))
    assert v[k] == pytest.approx(vb / 2, abs=1e-12)        # half speed halfway
    assert np.all(v[t >= 6.2] == 0.0)                        # at rest from the stop's end
    x = result["end.x_e"]
    # ramp contributes vb * T/2, the hold vb * 3 s, the stop vb * 0.1 s
    assert x[-1] == pytest.approx(vb * (1.5 + 3.0 + 0.1), abs=ROUNDOFF)
    assert np.all(x[t >= 6.2] == x[-1])
    # the integrator runs across the kinks on the 1 ms grid (both on it): RK4 is exact on
    # the piecewise polynomials, the raised cosine costs ~1e-13
    np.testing.assert_allclose(x, result["x.y"], rtol=0, atol=1e-10)


def test_bounce_breakpoints_beyond_the_run_are_dropped(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - {id: e, type: cable_end_velocity, "
                                "params: {profile: bounce}}\nsimulation: {t_end: 6.1 s}\n")
    assert rastflow.load(doc.path).breakpoints == (6.0,)


@pytest.mark.parametrize(("param", "value", "word"), [
    ("stop_duration", "0 s", "positive"),
    ("frequency", "1 rad/s", "[angle]"),
    ("profile", "square", "one of"),
])
def test_bad_parameter_is_one_located_line(files, param, value, word):
    doc = files.write("d.yaml", f"version: 1\nblocks:\n  - {{id: e, type: cable_end_velocity, "
                                f"params: {{{param}: {value}}}}}\n")
    with raises_at(CompileError, doc.at(value), "`e`", f"`{param}`", word):
        rastflow.load(doc.path)


def test_stop_before_the_ramp_ends_is_refused(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n  - {id: e, type: cable_end_velocity, "
                                "params: {profile: bounce, ramp_time: 3 s, stop_time: 2 s}}\n")
    with raises_at(CompileError, doc.at("2 s"), "`e`", "`stop_time`", "`ramp_time`"):
        rastflow.load(doc.path)
