"""Event location on dense output: the bouncing ball against its closed form, direction
filters and a double crossing inside one step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rastflow.solvers import AdaptiveIntegrator, PIController, Status, find_event, get_solver

G = 9.81
H0 = 10.0
E_REST = 0.8


def ball(t, x):
    return np.array([x[1], -G])


def impact_times(n):
    """Closed form: first impact at sqrt(2 H0 / g); each flight after a bounce with
    restitution e lasts 2 e^k t1."""
    t1 = math.sqrt(2.0 * H0 / G)
    times, t = [t1], t1
    for k in range(1, n):
        t += 2.0 * E_REST ** k * t1
        times.append(t)
    return times


@pytest.mark.parametrize("name", ["dopri5", "rosenbrock"])
def test_bouncing_ball_impacts(name):
    integ = AdaptiveIntegrator(get_solver(name), PIController(rtol=1e-8, atol=1e-10), ball,
                               0.0, np.array([H0, 0.0]))
    t_end, hits = 6.0, []
    while integ.t < t_end:
        assert integ.step(t_end) is Status.SUCCESS
        hit = find_event(lambda t, x: x[0], integ.interpolate, integ.t_prev, integ.t,
                         direction=-1, xtol=1e-13)
        if hit is not None:
            assert hit.direction == -1 and hit.x[0] <= 0.0  # the post-crossing side
            hits.append(hit.t)
            integ.reset(hit.t, np.array([0.0, -E_REST * hit.x[1]]), rhs_changed=True)
    expected = [t for t in impact_times(8) if t < t_end]
    assert len(hits) == len(expected)
    # The flight is a quadratic, which both methods and their dense outputs reproduce up to
    # round-off; bracketing to 1e-13: the located times agree to 1e-9 after several bounces
    # (each bounce restarts from the located state, so location errors accumulate).
    np.testing.assert_allclose(hits, expected, rtol=0, atol=1e-9)


def linear(t):
    return np.array([t])


def test_direction_filter():
    g = lambda t, x: math.sin(x[0])  # noqa: E731 - falling at pi, rising at 2 pi
    assert find_event(g, linear, 3.0, 3.5, direction=+1) is None
    hit = find_event(g, linear, 3.0, 3.5, direction=-1)
    assert hit.t == pytest.approx(math.pi, abs=1e-12) and hit.direction == -1
    hit = find_event(g, linear, 6.0, 6.5, direction=0)
    assert hit.t == pytest.approx(2 * math.pi, abs=1e-12) and hit.direction == +1


def test_first_of_two_crossings_inside_one_step():
    # Positive at both ends, negative between 0.3 and 0.6: no sign change at the ends, the
    # samples of the dense output find the bracket and the first crossing is returned.
    def g(t, x):
        return (x[0] - 0.3) * (x[0] - 0.6)

    hit = find_event(g, linear, 0.0, 1.0, direction=0, samples=4)
    assert hit.t == pytest.approx(0.3, abs=1e-12) and hit.direction == -1
    assert find_event(g, linear, 0.0, 1.0, direction=+1, samples=1) is None


def test_zero_at_the_start_does_not_retrigger():
    hit = find_event(lambda t, x: x[0] - 1.0, linear, 1.0, 2.0, direction=0)
    assert hit is None


def test_bracket_tolerance_and_post_crossing_side():
    hit = find_event(lambda t, x: x[0] ** 3 - 0.125, linear, 0.0, 1.0, direction=+1,
                     xtol=1e-6)
    assert 0.5 <= hit.t < 0.5 + 1e-6  # right end of a bracket no wider than xtol
