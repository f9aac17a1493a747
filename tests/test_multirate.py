"""System tests of multirate timing: discrete blocks on a continuous plant.

The reference is the closed-form discrete-time model of a sampled loop. A discrete PI
(``I[k+1] = I[k] + T e[k]``, ``u[k] = Kp e[k] + Ki I[k]``, held between samples) driving the
first-order lag ``tau y' = u - y`` is, at the sample instants, exactly (ZOH discretization)

    x[k+1] = a x[k] + (1 - a) u[k],   a = exp(-T / tau)

so the engine must reproduce that recursion to integration accuracy, which only holds if
the solver stops on every sample hit ``offset + k*T`` and the command is held in between.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import Files, raises_at

import rastflow
from rastflow.errors import CompileError

T = 1e-3  # controller period [s]
TAU = 20e-3  # plant time constant [s]
KP, KI = 2.0, 50.0
T_NS = 1_000_000

LOOP = """\
    version: 1
    name: sampled_pi
    blocks:
      - {{id: ref, type: constant, params: {{value: 1.0}}}}
      - {{id: ctrl, type: pi, params: {{Kp: 2, Ki: 50, period: {period}, offset: {offset}}}}}
      - {{id: plant, type: first_order_lag, params: {{tau: 20 ms}}}}
    connections:
      - {{from: ref.y, to: ctrl.ref}}
      - {{from: plant.y, to: ctrl.meas}}
      - {{from: ctrl.u, to: plant.u}}
    simulation: {{t_end: {t_end}, solver: rk4, dt: 1e-5, log: {{rate: 1 kHz}}}}
    """


def pi_recursion(n: int, *, period: float = T, tau: float = TAU, kp: float = KP,
                 ki: float = KI, ref: float = 1.0, hold: int = 1):
    """Plant output x[k], command u[k] and sensed value at the hits k = 0 .. n-1.

    ``hold``: the measurement is sampled every ``hold`` controller periods (a slower
    sensor), ``y_m[k] = x[hold * floor(k / hold)]``.
    """
    a = math.exp(-period / tau)
    x = integral = sensed = 0.0
    xs, us, ms = [], [], []
    for k in range(n):
        if k % hold == 0:
            sensed = x
        e = ref - sensed
        u = kp * e + ki * integral
        xs.append(x)
        us.append(u)
        ms.append(sensed)
        integral += period * e
        x = a * x + (1.0 - a) * u
    return np.array(xs), np.array(us), np.array(ms)


@pytest.fixture(scope="module")
def loop_path(tmp_path_factory):
    files = Files(tmp_path_factory.mktemp("multirate"))
    return files.write("loop.yaml", LOOP.format(period="1 ms", offset=0, t_end=0.1)).path


def test_discrete_pi_on_continuous_plant_matches_zoh_recursion_rk4(loop_path):
    r = rastflow.simulate(rastflow.load(loop_path))
    n = len(r.t)
    assert n == 101 and np.array_equal(r.t_ns, np.arange(n, dtype=np.int64) * T_NS)
    x, u, _ = pi_recursion(n)
    # RK4 on the lag with a held input: per step the relative error is (h/tau)^5/120
    # ~ 3e-19 at h = 1e-5 s, so 10^4 steps leave only rounding (~1e-15 observed);
    # 1e-12 is the brief's bar. Any mistimed hit would show as ~(1 - a) * du ~ 1e-2.
    assert np.max(np.abs(r["plant.y"] - x)) < 1e-12
    assert np.max(np.abs(r["ctrl.u"] - u)) < 1e-12


@pytest.mark.parametrize(("solver", "rtol", "t_end", "tol"), [
    # dopri5, rtol 1e-10: each of the 100 sample intervals restarts at the hit with local
    # errors <= rtol * |x|; observed 7e-11 (interpreted) and 1e-13 (compiled), 1e-8 bounds
    # the sum of ~250 local errors.
    ("dopri5", 1e-10, 0.1, 1e-8),
    # ros34pw2, order 3, rtol 1e-8 (tighter is slow in Python): observed ~1e-10;
    # 1e-7 bounds the accumulated local error of ~500 steps.
    ("rosenbrock", 1e-8, 0.05, 1e-7),
])
def test_variable_step_lands_on_every_hit(loop_path, solver, rtol, t_end, tol, backend):
    """On every installed backend (conftest ``backend``): the Python driver and, with
    numba, the compiled segment loops, which stop on the hits themselves."""
    model = rastflow.load(loop_path, overrides=[f"simulation.backend={backend}"])
    r = rastflow.simulate(model, solver=solver, rtol=rtol, atol=1e-12, t_end=t_end)
    n = len(r.t)
    assert n == round(t_end / T) + 1
    x, u, _ = pi_recursion(n)
    # A step across a hit would integrate with the old command for part of a period: an
    # error of order (1 - a) * |du| ~ 5e-2 * 1e-1, far above tol.
    assert np.max(np.abs(r["plant.y"] - x)) < tol
    assert np.max(np.abs(r["ctrl.u"] - u)) < 2 * tol  # u = Kp e + Ki I: ~Kp * error of x


def test_equal_rates_reproduce_the_single_rate_result(files):
    """One PI at 1 ms vs two PIs at 1 ms with half the gains each, summed, behind a 1 ms
    zero-order hold on the measurement: the same loop, now three blocks at one rate."""
    single = files.write("single.yaml", LOOP.format(period="1 ms", offset=0, t_end=0.05))
    split = files.write("split.yaml", """\
        version: 1
        name: split_pi
        blocks:
          - {id: ref, type: constant, params: {value: 1.0}}
          - {id: sensor, type: zero_order_hold, params: {period: 1 ms}}
          - {id: ctrl_a, type: pi, params: {Kp: 1, Ki: 25, period: 1 ms}}
          - {id: ctrl_b, type: pi, params: {Kp: 1, Ki: 25, period: "1000 us"}}
          - {id: total, type: sum, params: {signs: "++"}}
          - {id: plant, type: first_order_lag, params: {tau: 20 ms}}
        connections:
          - {from: ref.y, to: [ctrl_a.ref, ctrl_b.ref]}
          - {from: plant.y, to: sensor.u}
          - {from: sensor.y, to: [ctrl_a.meas, ctrl_b.meas]}
          - {from: ctrl_a.u, to: total.in1}
          - {from: ctrl_b.u, to: total.in2}
          - {from: total.y, to: plant.u}
        simulation: {t_end: 0.05, solver: rk4, dt: 1e-5, log: {rate: 10 kHz}}
        """)
    for solver in ("rk4", "dopri5"):
        kw = {"rtol": 1e-10, "atol": 1e-12} if solver == "dopri5" else {}
        a = rastflow.simulate(rastflow.load(single.path), solver=solver, log_rate=1e4, **kw)
        b = rastflow.simulate(rastflow.load(split.path), solver=solver, **kw)
        assert np.array_equal(a.t_ns, b.t_ns)
        # The ZOH samples the measurement at the hit before the PIs read it (data-flow
        # order at a shared hit), and 2*(e + 25 I) == 2 e + 50 I in floating point, so
        # the command is the same number; 1e-14 leaves room for rounding only.
        assert np.max(np.abs(a["plant.y"] - b["plant.y"])) < 1e-14
        assert np.max(np.abs(a["ctrl.u"] - b["total.y"])) < 1e-14
        assert np.array_equal(b["sensor.y"][::10], b["plant.y"][::10])  # sampled at hits


@pytest.mark.parametrize("solver", ["rk4", "dopri5"])
def test_discrete_output_changes_only_at_hits_and_is_held_between(loop_path, solver):
    r = rastflow.simulate(rastflow.load(loop_path), solver=solver, t_end=0.01,
                          log_rate=1e5, rtol=1e-10, atol=1e-12)
    assert np.array_equal(r.t_ns, np.arange(1001, dtype=np.int64) * 10_000)  # no tick lost
    u = r["ctrl.u"]
    changed = r.t_ns[1:][np.diff(u) != 0]
    # Exact comparisons: between hits the engine outputs the held value itself.
    assert np.array_equal(changed, np.arange(1, 11, dtype=np.int64) * T_NS)
    at_hits = r.t_ns % T_NS == 0
    _, u_ref, _ = pi_recursion(11)
    assert np.max(np.abs(u[at_hits] - u_ref)) < 1e-9  # same bar as the tests above
    assert np.all(r["plant.y"][1:] > 0.0)  # the plant (continuous) moves between hits


def test_sample_period_off_the_fixed_step_grid_is_an_error_naming_the_block(files):
    doc = files.write("d.yaml", LOOP.format(period="1 ms", offset=0, t_end=0.01))
    model = rastflow.load(doc.path)
    with raises_at(CompileError, doc.at("{id: ctrl"), "`ctrl`", "1 ms", "dt = 0.3 ms"):
        rastflow.simulate(model, dt=3e-4)
    doc = files.write("o.yaml", LOOP.format(period="1 ms", offset="0.25 ms", t_end=0.01))
    with raises_at(CompileError, doc.at("{id: ctrl"), "`ctrl`", "offset 0.25 ms"):
        rastflow.simulate(rastflow.load(doc.path), dt=1e-4)
    # Variable-step runs have no grid: the same diagram runs.
    r = rastflow.simulate(model, solver="dopri5", dt=3e-4)
    assert r.status.state == "completed"


@pytest.mark.parametrize("solver", ["rk4", "dopri5"])
def test_offset_sample_time_updates_at_offset_plus_k_periods(files, solver):
    doc = files.write("o.yaml", LOOP.format(period="1 ms", offset="0.25 ms", t_end=0.02))
    r = rastflow.simulate(rastflow.load(doc.path), solver=solver, log_rate=4000.0,
                          rtol=1e-10, atol=1e-12)
    assert len(r.t) == 81
    u = r["ctrl.u"]
    changed = r.t_ns[1:][np.diff(u) != 0]
    assert np.array_equal(changed, 250_000 + np.arange(20, dtype=np.int64) * T_NS)
    before = r.t_ns < 250_000
    # Before its first hit the controller outputs its initial held value (0), so the
    # plant stays exactly at rest.
    assert np.all(u[before] == 0.0) and np.all(r["plant.y"][before] == 0.0)
    hits = (r.t_ns - 250_000) % T_NS == 0
    hits &= ~before
    x, u_ref, _ = pi_recursion(int(hits.sum()))
    # From the first hit on, the loop is the recursion shifted by the offset; RK4 at
    # 1e-5 s agrees to rounding, dopri5 at rtol 1e-10 to ~1e-10 (see above).
    assert np.max(np.abs(r["plant.y"][hits] - x)) < 1e-8
    assert np.max(np.abs(u[hits] - u_ref)) < 2e-8


@pytest.mark.parametrize(("solver", "tol"), [
    ("rk4", 1e-12),  # as in the single-rate RK4 test: rounding only
    ("dopri5", 1e-8),  # as in the single-rate dopri5 test
])
def test_mixed_rates_match_closed_form(files, solver, tol):
    """A 250 Hz sensor (zero-order hold) feeding a 1 kHz PI on the continuous lag."""
    doc = files.write("mixed.yaml", """\
        version: 1
        name: mixed_rates
        blocks:
          - {id: ref, type: constant, params: {value: 1.0}}
          - {id: sensor, type: zero_order_hold, params: {period: 4 ms}}
          - {id: ctrl, type: pi, params: {Kp: 2, Ki: 50, period: 1 ms}}
          - {id: plant, type: first_order_lag, params: {tau: 20 ms}}
        connections:
          - {from: ref.y, to: ctrl.ref}
          - {from: plant.y, to: sensor.u}
          - {from: sensor.y, to: ctrl.meas}
          - {from: ctrl.u, to: plant.u}
        simulation: {t_end: 0.1, solver: rk4, dt: 1e-5, log: {rate: 1 kHz}}
        """)
    r = rastflow.simulate(rastflow.load(doc.path), solver=solver, rtol=1e-10, atol=1e-12)
    n = len(r.t)
    assert n == 101
    x, u, sensed = pi_recursion(n, hold=4)
    assert np.max(np.abs(r["plant.y"] - x)) < tol
    assert np.max(np.abs(r["ctrl.u"] - u)) < 2 * tol
    assert np.max(np.abs(r["sensor.y"] - sensed)) < tol
    # The slow sensor changes only every 4 ms, the controller every 1 ms.
    assert set(np.flatnonzero(np.diff(r["sensor.y"]) != 0) + 1) <= set(range(4, n, 4))


def test_discrete_pi_converges_to_the_continuous_pi_at_first_order(files):
    """Sampling with a zero-order hold delays the command by T/2 on average: the discrete
    loop differs from the continuous one by O(T)."""
    cont = files.write("c.yaml", LOOP.format(period=0, offset=0, t_end=0.1))
    opts = {"solver": "dopri5", "rtol": 1e-10, "atol": 1e-12}
    ref = rastflow.simulate(rastflow.load(cont.path), **opts)["plant.y"]
    periods = [1e-3, 5e-4, 2.5e-4]
    errors = []
    for i, period in enumerate(periods):
        doc = files.write(f"d{i}.yaml", LOOP.format(period=period, offset=0, t_end=0.1))
        y = rastflow.simulate(rastflow.load(doc.path), **opts)["plant.y"]
        assert y.shape == ref.shape
        errors.append(np.max(np.abs(y - ref)))
    slope = np.polyfit(np.log(periods), np.log(errors), 1)[0]
    # First order in T (observed 1.02-1.03 over these halvings; the solver error, ~1e-10,
    # is far below the smallest difference, ~3e-3).
    assert slope == pytest.approx(1.0, abs=0.1)
    # The O(T) constant: about 12 /s here (0.012 at T = 1 ms); the loop's initial rate
    # u0/tau = 100 /s times the T/2 delay bounds it by 0.05.
    assert errors[0] < 0.05


START_HIT = """\
    # The sampler's only hit in the run is at t = 0: it switches the lag's input from the
    # held initial 0 to 1 before the first step. `backend: interpreted` pins the Python
    # variable-step driver (numba's compiled loops restart after every major time).
    version: 1
    name: start_hit
    blocks:
      - {id: level, type: constant, params: {value: 1.0}}
      - {id: sampler, type: zero_order_hold, params: {period: 1 s}}
      - {id: lag, type: first_order_lag, params: {tau: 1 ms}}
    connections:
      - {from: level.y, to: sampler.u}
      - {from: sampler.y, to: lag.u}
    simulation: {t_end: 0.01, rtol: 1e-8, atol: 1e-12, backend: interpreted,
                 log: {rate: 1 kHz}}
    """


@pytest.mark.parametrize("solver", ["dopri5", "rosenbrock"])
def test_a_sample_hit_at_t0_is_seen_by_the_first_variable_step(files, solver):
    r = rastflow.simulate(rastflow.load(files.write("s.yaml", START_HIT).path), solver=solver)
    assert np.all(r["sampler.y"] == 1.0)
    # A unit step response of the lag from a consistent start: rtol 1e-8 gives ~5e-10
    # (observed with the fix); 1e-7 leaves room for the accumulated local errors.
    assert np.max(np.abs(r["lag.y"] - (1.0 - np.exp(-r.t / 1e-3)))) < 1e-7
    if solver == "dopri5":
        # Smooth from the start: at most the initial-step guess is rejected once (a stale
        # first stage, the bug this guards against, cost 17 rejections down to 1e-11 s).
        assert r.stats["rejected"] <= 1
