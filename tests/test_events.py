"""System tests of zero-crossing events against closed-form piecewise solutions.

Event times come from the ``/_log`` records the engine writes at each event; their time
stamps are integer nanoseconds (so a located time is known to 0.5 ns from the stamp).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from rftest_kit import Files

import rastflow

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BALL = os.path.join(ROOT, "diagrams", "examples", "bouncing_ball.yaml")
G, H0, E = 9.81, 10.0, 0.8  # bouncing_ball.yaml: weight -9.81 N on 1 kg, from 10 m, e = 0.8


def events(result, name: str | None = None) -> list[tuple[int, str]]:
    """(t_ns, message) of the engine's event records, optionally of one event only."""
    out = [(t, rec["message"]) for t, rec in result.events
           if rec["message"].startswith("event ")]
    return [e for e in out if name is None or e[1].startswith(f"event {name} ")]


def ball_impacts(n: int) -> np.ndarray:
    """Closed-form impact times: t1 = sqrt(2h/g), t_{k+1} = t_k + 2 e^k v1 / g."""
    v1 = math.sqrt(2.0 * G * H0)
    times = [math.sqrt(2.0 * H0 / G)]
    for k in range(1, n):
        times.append(times[-1] + 2.0 * E**k * v1 / G)
    return np.array(times)


def ball_height(t: np.ndarray, impacts: np.ndarray) -> np.ndarray:
    """Closed-form height: free fall, then parabolas leaving the floor at e^k v1."""
    v1 = math.sqrt(2.0 * G * H0)
    k = np.searchsorted(impacts, t, side="right")  # bounces before t
    start = np.where(k > 0, impacts[np.maximum(k - 1, 0)], 0.0)
    s = t - start
    return np.where(k > 0, E**k * v1 * s - 0.5 * G * s**2, H0 - 0.5 * G * t**2)


# -- bouncing ball ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def ball():
    """The example as written: dopri5, rtol 1e-9, 10 s, logged at 1 kHz."""
    return rastflow.simulate(rastflow.load(BALL))


def test_ball_impact_times_match_closed_form(ball):
    hits = events(ball)
    assert all(msg.startswith("event ball.lower_stop at t = ") for _, msg in hits)
    reference = ball_impacts(20)
    expected = reference[reference < 10.0]
    assert len(hits) == len(expected) == 7
    located = np.array([t for t, _ in hits]) / 1e9
    # Located to ~1e-12 s on the dense output (dopri5's is exact for a parabola), stamped
    # in integer ns (0.5 ns); each impact resets v from the located state, so the error
    # carries over but stays ~1e-9 (observed < 0.5 ns). 1e-8 s is the brief's bar.
    assert np.max(np.abs(located - expected)) < 1e-8
    assert ball.stats["events"] == 7


def test_ball_never_goes_below_the_floor_and_follows_the_parabolas(ball):
    x = ball["ball.x"]
    assert np.all(x >= 0.0)  # the reset puts the ball exactly on x_min = 0
    # Between impacts dopri5 integrates a quadratic exactly; the only error is the
    # impact timing above (~1e-9 s times v1 = 14 m/s), so 1e-7 m.
    assert np.max(np.abs(x - ball_height(ball.t, ball_impacts(20)))) < 1e-7


def test_ball_energy_after_k_bounces_is_e_to_the_2k(ball):
    x, v = ball["ball.x"], ball["ball.v"]
    energy = G * x + 0.5 * v**2  # per unit mass
    impact_ns = np.array([t for t, _ in events(ball)])
    bounces = np.searchsorted(impact_ns, ball.t_ns, side="right")
    # Each impact keeps x = 0 and scales v by -e: kinetic energy by e^2. Between impacts
    # energy is conserved exactly by an integrator exact on quadratics; the velocity at a
    # located impact is off by g * 1e-9 s. Observed 1e-12; relative 1e-8.
    np.testing.assert_allclose(energy / (G * H0), E ** (2 * bounces), rtol=1e-8, atol=0)


def test_fixed_step_ball_applies_impacts_at_the_end_of_the_step():
    """RK4 at 1 ms: the impact is detected after the step that crosses the floor and
    applied at that step's end, so impact k happens at ceil(t_cross / dt) * dt."""
    dt_ns = 1_000_000
    r = rastflow.simulate(rastflow.load(BALL), solver="rk4", dt=1e-3, t_end=6.0)
    got = [t for t, _ in events(r, "ball.lower_stop")]
    # Replay the rule in closed form: each arc is a parabola from the previous (late)
    # impact, RK4 integrates it exactly (a quadratic), v at the late impact is reversed.
    expected, crossings = [], []
    t_a, x_a, v_a = 0.0, H0, 0.0
    while len(expected) < len(got):
        t_cross = t_a + (v_a + math.sqrt(v_a**2 + 2.0 * G * x_a)) / G
        t_ns = math.ceil(t_cross * 1e9 / dt_ns) * dt_ns
        expected.append(t_ns)
        crossings.append(t_cross)
        tau = t_ns / 1e9 - t_a
        v_det = v_a - G * tau
        x_det = x_a + v_a * tau - 0.5 * G * tau**2
        # the reset uses the speed at the floor, from energy: v^2 + 2 g x_det
        v_hit = -math.sqrt(max(v_det**2 + 2.0 * G * x_det, 0.0))
        t_a, x_a, v_a = t_ns / 1e9, 0.0, -E * v_hit
    assert len(got) == 3 and got == expected  # integer ns: exact
    late = np.array(got) / 1e9 - np.array(crossings)
    assert np.all((late >= 0.0) & (late < 1e-3))  # located to within one step
    assert np.all(r["ball.x"] >= 0.0)  # applied before the tick is logged


def resting_impacts() -> int:
    """Impacts until the ball rests: the k-th leaves at e^k v1, and v_rest = 1 mm/s
    (bouncing_ball.yaml) stops the first one at or below it."""
    v1, k = math.sqrt(2.0 * G * H0), 1
    while E**k * v1 > 1e-3:
        k += 1
    return k


def test_ball_keeps_bouncing_until_it_rests_at_the_zeno_time():
    r = rastflow.simulate(rastflow.load(BALL), t_end=14.0)
    n = resting_impacts()
    assert n == 43
    hits = np.array([t for t, _ in events(r, "ball.lower_stop")]) / 1e9
    assert len(hits) == n
    # As for the first seven impacts (above); later arcs are shorter, errors do not grow.
    assert np.max(np.abs(hits - ball_impacts(n))) < 1e-8
    assert np.all(r["ball.x"] >= 0.0)
    after = r.t > hits[-1]
    assert np.all(r["ball.x"][after] == 0.0) and np.all(r["ball.v"][after] == 0.0)


def test_fixed_step_ball_never_falls_through_the_floor():
    # e = 0.3: after a few impacts the bounce lasts less than dt = 1 ms (v < g dt / 2).
    r = rastflow.simulate(rastflow.load(BALL, overrides=["ball.e=0.3"]), solver="rk4",
                          dt=1e-3, t_end=8.0, log_rate=100.0)
    assert np.all(r["ball.x"] >= 0.0)


def test_fixed_step_impacts_never_add_energy():
    r = rastflow.simulate(rastflow.load(BALL), solver="rk4", dt=1e-3, t_end=14.0)
    energy = G * r["ball.x"] + 0.5 * r["ball.v"] ** 2
    # In flight RK4 conserves it exactly for constant gravity (rounding ~1e-13 of 98 J/kg);
    # an impact scales the kinetic energy by e^2 < 1.
    assert np.max(np.diff(energy)) <= 1e-9
    # A late detection can merge bounces, never add them: at most the 43 of the exact run.
    assert r.stats["events"] <= resting_impacts()


# -- stick-slip ---------------------------------------------------------------------------

STICK_SLIP = """\
    version: 1
    name: stick_slip
    blocks:
      - id: body
        type: friction_mass
        params: {m: 1, F_c: 1.5, F_s: 2}
        initial: {x: 0.1, v: 0, mode: -1}
      - {id: spring, type: spring, params: {k: 100}}
      - {id: restore, type: gain, params: {k: -1, unit: N}}
    connections:
      - {from: body.x, to: spring.x}
      - {from: spring.force, to: restore.u}
      - {from: restore.y, to: body.force}
    simulation: {t_end: 1.5, solver: dopri5, rtol: 1e-10, atol: 1e-12, log: {rate: 1 kHz}}
    """


def test_stick_slip_oscillator_stops_where_the_closed_form_says(files):
    """m x'' = -k x - F_c sign(v): each half cycle is a cosine about x = F_c/k * mode,
    so the amplitude drops by 2 F_c / k = 0.03 m per half cycle (0.1, -0.07, 0.04, -0.01);
    at v = 0 the mass sticks once |k x| <= F_s = 2 N, i.e. at x = -0.01 m, t = 3 pi / 10."""
    doc = files.write("ss.yaml", STICK_SLIP)
    r = rastflow.simulate(rastflow.load(doc.path))
    omega, half = 10.0, math.pi / 10.0  # sqrt(k/m), half period
    stops = events(r)
    assert [m.split(" at ")[0] for _, m in stops] == ["event body.stop"] * 3
    # Located on the dense output to ~1e-12 s, stamped to 1 ns.
    np.testing.assert_allclose(np.array([t for t, _ in stops]) / 1e9,
                               half * np.arange(1, 4), rtol=0, atol=1e-8)
    turns = [0.1, -0.07, 0.04, -0.01]
    centres = [0.015, -0.015, 0.015]  # F_c / k on the side opposite to the motion
    modes = [-1.0, 1.0, -1.0]
    t = r.t
    x_ref = np.full_like(t, -0.01)
    slip_ref = np.zeros_like(t)
    for k in range(3):
        arc = (t >= k * half) & (t < (k + 1) * half)
        x_ref[arc] = centres[k] + (turns[k] - centres[k]) * np.cos(omega * (t[arc] - k * half))
        slip_ref[arc] = modes[k]
    # dopri5 at rtol 1e-10 on three cosine arcs; the states declare atol 1e-9 m (m/s),
    # which bounds the local error. Observed 2e-10.
    assert np.max(np.abs(r["body.x"] - x_ref)) < 1e-8
    assert np.array_equal(r["body.slip"], slip_ref)
    stuck = t > 3 * half
    assert np.all(r["body.v"][stuck] == 0.0)  # held exactly while sticking
    assert np.all(r["body.x"][stuck] == r["body.x"][stuck][0])
    assert r["body.x"][-1] == pytest.approx(-0.01, abs=1e-8)


# -- saturation ---------------------------------------------------------------------------

SATURATION = """\
    version: 1
    name: clipped_sine
    blocks:
      - {id: wave, type: sine, params: {amplitude: 2, frequency: 10 Hz}}
      - {id: clamp, type: saturation, params: {lo: -1, hi: 1}}
      - {id: area, type: integrator, params: {atol: 1e-12}}
    connections:
      - {from: wave.y, to: clamp.u}
      - {from: clamp.y, to: area.u}
    simulation: {t_end: 0.1, solver: dopri5, rtol: 1e-10, atol: 1e-12, log: {rate: 1 kHz}}
    """
W = 2.0 * math.pi * 10.0
# 2 sin(w t) = +-1 at w t = pi/6, 5pi/6 (upper), 7pi/6, 11pi/6 (lower)
CORNERS = [("clamp.upper", 1 / 120), ("clamp.upper", 5 / 120), ("clamp.lower", 7 / 120),
           ("clamp.lower", 11 / 120)]


def clipped_area(t: np.ndarray) -> np.ndarray:
    """Closed-form integral of clip(2 sin(w t), -1, 1) from 0 to t (t in [0, 0.1])."""
    tc = [c for _, c in CORNERS]
    pieces = [(0.0, tc[0], None), (tc[0], tc[1], 1.0), (tc[1], tc[2], None),
              (tc[2], tc[3], -1.0), (tc[3], 0.1, None)]
    out = np.zeros_like(t)
    for a, b, level in pieces:
        end = np.clip(t, a, b)
        if level is None:
            out += 2.0 / W * (np.cos(W * a) - np.cos(W * end))
        else:
            out += level * (end - a)
    return out


@pytest.fixture(scope="module")
def saturation_path(tmp_path_factory):
    return Files(tmp_path_factory.mktemp("events")).write("sat.yaml", SATURATION).path


def test_saturation_output_is_clamped_exactly_and_corners_are_located(saturation_path):
    r = rastflow.simulate(rastflow.load(saturation_path))
    u, y = r["wave.y"], r["clamp.y"]
    # Exact: inside, the block passes u through; at a limit it outputs the limit itself.
    assert np.array_equal(y, np.clip(u, -1.0, 1.0))
    assert np.sum(y == 1.0) > 20 and np.sum(y == -1.0) > 20
    got = events(r)
    assert [m.split(" at ")[0] for _, m in got] == [f"event {n}" for n, _ in CORNERS]
    # Located by regula falsi to ~1e-12 s on the dense output, stamped to 1 ns.
    np.testing.assert_allclose(np.array([t for t, _ in got]) / 1e9,
                               [c for _, c in CORNERS], rtol=0, atol=1e-8)


def test_variable_step_across_corners_is_as_accurate_as_a_tiny_fixed_step(saturation_path):
    model = rastflow.load(saturation_path)
    variable = rastflow.simulate(model)
    fixed = rastflow.simulate(model, solver="rk4", dt=1e-5)
    err_variable = np.max(np.abs(variable["area.y"] - clipped_area(variable.t)))
    err_fixed = np.max(np.abs(fixed["area.y"] - clipped_area(fixed.t)))
    # The clamp is exact in both; what differs is integrating its kink. Fixed step at
    # dt = 1e-5 s straddles each corner in one step (RK4 on a kinked integrand: ~1e-14 here,
    # the corners are slope changes of a sine). Variable step with located corners stops on
    # them and is limited by its tolerance (rtol 1e-10, atol 1e-12; observed ~1e-10), with
    # ~40 steps against the fixed run's 10^4.
    assert err_fixed < 1e-8
    assert err_variable < 1e-9
    assert variable.stats["steps"] < fixed.stats["steps"] / 100


def test_fixed_step_corners_are_applied_at_the_end_of_the_step(saturation_path):
    dt_ns = 10_000
    r = rastflow.simulate(rastflow.load(saturation_path), solver="rk4", dt=dt_ns / 1e9)
    got = events(r)
    assert [m.split(" at ")[0] for _, m in got] == [f"event {n}" for n, _ in CORNERS]
    t_ns = np.array([t for t, _ in got])
    assert np.all(t_ns % dt_ns == 0)  # at a step end (integer ns: exact)
    late = t_ns / 1e9 - np.array([c for _, c in CORNERS])
    assert np.all((late >= 0.0) & (late < dt_ns / 1e9))  # the first step end past the corner
    # The mode switched at the step end, before the tick there was logged.
    assert np.array_equal(r["clamp.y"], np.clip(r["wave.y"], -1.0, 1.0))


def test_variable_step_logs_every_tick_through_events(saturation_path):
    # At 10 kHz the first dopri5 step ends at 9.999999999999999e-05 s, just short of the
    # first tick at 100000 ns; the next step starts at round(t * 1e9) == 100000.
    r = rastflow.simulate(rastflow.load(saturation_path), log_rate=1e4)
    assert np.array_equal(r.t_ns, np.arange(1001, dtype=np.int64) * 100_000)
