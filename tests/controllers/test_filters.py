"""The measurement filter: continuous lag and its zero-order-hold discrete equivalent."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import raises_at

import rastflow
import rastflow.controllers.filters  # noqa: F401 - registers the block
from rastflow.errors import CompileError


def _step_response(files, period, dt, log_rate):
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: raw, type: constant, params: {{value: 850 lbf, unit: N}}}}
          - {{id: f, type: measurement_filter, params: {{tau: 2 ms, unit: N, period: {period}}}}}
        connections:
          - {{from: raw.y, to: f.u}}
        simulation: {{t_end: 20 ms, dt: {dt}, log: {{rate: {log_rate}}}}}
    """)
    return rastflow.simulate(rastflow.load(doc.path))


F0 = 850 * 4.4482216152605


def test_continuous_step_response(files):
    # RK4 at z = dt/tau = 0.05: per-step error z^5/120 = 2.6e-9 of the step, summed over
    # the decaying response below (tau/dt) * 2.6e-9 = 5e-8
    result = _step_response(files, "0", "0.1 ms", "10 kHz")
    np.testing.assert_allclose(result["f.y"], F0 * (1 - np.exp(-result.t / 2e-3)), rtol=0,
                               atol=1e-7 * F0)
    assert result.unit("f.y") == "N"


def test_discrete_step_response_is_the_zoh_equivalent(files):
    # y[k] = (1 - a^k) F0 at the hits t = k T, a = exp(-T/tau): on the hits the discrete
    # filter equals the continuous one exactly for a held input; held between hits
    result = _step_response(files, "0.5 ms", "0.25 ms", "4 kHz")
    k = np.arange(len(result.t)) // 2
    a = math.exp(-0.25)
    np.testing.assert_allclose(result["f.y"], F0 * (1 - a**k), rtol=1e-12, atol=1e-9)
    assert result["f.y"][-1] == pytest.approx(F0 * (1 - math.exp(-10)), rel=1e-12)


def test_bad_parameter_is_one_located_line(files):
    doc = files.write("d.yaml", "version: 1\nblocks:\n"
                                "  - {id: b, type: measurement_filter, params: {tau: 0 s}}\n")
    with raises_at(CompileError, doc.at("0 s"), "`b`", "`tau`", "positive"):
        rastflow.load(doc.path)
