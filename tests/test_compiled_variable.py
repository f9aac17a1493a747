"""The compiled (numba) Dormand-Prince and Rosenbrock-W loops: logging from the continuous
extension, events watched after every step, and agreement with the Python drivers."""

from __future__ import annotations

import os

import numpy as np
import pytest

import rastflow
from rastflow.codegen.jit import numba_available
from rastflow.engine import compiled_variable

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BALL = os.path.join(ROOT, "diagrams", "examples", "bouncing_ball.yaml")
SERVO = os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml")
STIFF = os.path.join(ROOT, "diagrams", "benchmarks", "stiff_servo_pi.yaml")
G, H0, E = 9.81, 10.0, 0.8


def python_callable(fn):
    """The loops' helpers have no Python entry point (rastflow.codegen.inner): a twin."""
    from rastflow.codegen.inner import python_callable as twin

    return twin(fn)


def impacts(result) -> np.ndarray:
    return np.array([t for t, rec in result.events
                     if rec["message"].startswith("event ")]) / 1e9


def closed_form_impacts(t_end: float) -> np.ndarray:
    v1 = np.sqrt(2.0 * G * H0)
    times = [np.sqrt(2.0 * H0 / G)]
    k = 1
    while times[-1] < t_end:
        times.append(times[-1] + 2.0 * E**k * v1 / G)
        k += 1
    return np.array([t for t in times if t < t_end])


@pytest.mark.parametrize("solver", ["dopri5", "rosenbrock"])
def test_compiled_loops_locate_every_bounce(solver):
    model = rastflow.load(BALL)
    res = rastflow.simulate(model, solver=solver, backend="numba")
    expected = closed_form_impacts(10.0)
    got = impacts(res)
    assert len(got) == len(expected) == 7
    # dopri5 is exact on the parabolas (1e-8 s as in test_events); the third-order
    # Rosenbrock-W at rtol 1e-9 lands within 1e-6 s
    tol = 1e-8 if solver == "dopri5" else 1e-6
    assert np.max(np.abs(got - expected)) < tol
    assert np.all(res["ball.x"] >= 0.0)


@pytest.mark.parametrize("solver", ["dopri5", "rosenbrock"])
def test_the_step_sequence_does_not_depend_on_the_log_rate(solver):
    # the loops no longer stop at log ticks: the same steps, so the same final state and
    # the same values at the ticks both runs share, bit for bit
    model = rastflow.load(SERVO, overrides=["simulation.t_end=2"])
    fast = rastflow.simulate(model, solver=solver, backend="numba", log_rate=1000.0)
    slow = rastflow.simulate(model, solver=solver, backend="numba", log_rate=10.0)
    assert fast.stats["steps"] == slow.stats["steps"]
    common = np.isin(fast.t_ns, slow.t_ns)
    assert common.sum() == len(slow.t_ns) == 21
    assert np.array_equal(fast.values[common], slow.values)


def test_a_small_log_buffer_gives_the_same_file(monkeypatch):
    # a step covering more ticks than the buffer holds is handed back, the buffer flushed
    # (and grown if needed) and the same step taken again: nothing changes
    model = rastflow.load(SERVO, overrides=["simulation.t_end=1"])
    ref = rastflow.simulate(model, solver="rosenbrock", backend="numba", log_rate=2000.0)
    monkeypatch.setattr(compiled_variable, "_LOG_ROWS", 3)
    small = rastflow.simulate(model, solver="rosenbrock", backend="numba", log_rate=2000.0)
    assert np.array_equal(ref.t_ns, small.t_ns)
    assert np.array_equal(ref.values, small.values)
    assert np.all(np.diff(small.t_ns) == 500_000)


@pytest.mark.parametrize("diagram", [SERVO, STIFF])
def test_compiled_rosenbrock_is_the_twin_of_the_python_one(diagram):
    # same method, controller and Jacobian policy: the step counts match closely and the
    # signals agree to the tolerance (not bit for bit: numba's libm and op order differ)
    model = rastflow.load(diagram, overrides=["simulation.t_end=1"])
    py = rastflow.simulate(model, solver="rosenbrock", backend="python")
    nb = rastflow.simulate(model, solver="rosenbrock", backend="numba")
    assert abs(nb.stats["steps"] - py.stats["steps"]) <= 0.05 * py.stats["steps"] + 5
    assert np.array_equal(nb.t_ns, py.t_ns)
    scale = np.max(np.abs(py.values), axis=0) + 1e-12
    assert np.max(np.abs(nb.values - py.values) / scale) < 1e-4


def test_event_functions_numba_cannot_compile_fall_back_to_python_events(tmp_path):
    text = open(BALL, encoding="utf-8").read().replace(
        "type: stop_mass", 'type: "rftest_kit:PyOnlyEventsBall"')
    path = tmp_path / "ball.yaml"
    path.write_text(text)
    res = rastflow.simulate(rastflow.load(str(path)), solver="rosenbrock", backend="numba")
    got = impacts(res)
    assert len(got) == 7 and np.max(np.abs(got - closed_form_impacts(10.0))) < 1e-6
    notes = [rec["message"] for _t, rec in res.events]
    assert any("do not compile with numba" in m for m in notes)


@pytest.mark.parametrize("solver", ["dopri5", "rosenbrock"])
def test_the_compiled_event_hand_off_matches_the_python_driver(solver):
    model = rastflow.load(BALL)
    nb = rastflow.simulate(model, solver=solver, backend="numba")
    py = rastflow.simulate(model, solver=solver, backend="python")
    assert nb.stats["events"] == py.stats["events"] == 7
    assert np.array_equal(nb.t_ns, py.t_ns)
    np.testing.assert_allclose(nb["ball.x"], py["ball.x"], atol=1e-6)


@pytest.mark.parametrize("solver", ["dopri5", "rosenbrock"])
def test_compiled_runs_with_noise_hits_and_events_are_bit_for_bit_repeatable(solver, tmp_path):
    # seeded white noise at 1 kHz into a discrete PI over a continuous plant, and a
    # bouncing ball beside it: the same diagram and seed give the same signals, bit for bit
    from test_backends import DPI

    ball = """  - {id: weight, type: constant, params: {value: -9.81, unit: N}}
  - id: ball
    type: stop_mass
    params: {m: 1 kg, x_min: 0, e: 0.8, v_rest: 1 mm/s}
    initial: {x: 0.05 m, v: 0}
connections:
  - {from: weight.y, to: ball.force}
"""
    text = DPI.replace("connections:\n", ball, 1).replace(
        "simulation: {t_end: 0.2, solver: rk4, dt: 1e-4, seed: 7}",
        "simulation: {t_end: 0.3, seed: 7}")
    path = tmp_path / "mix.yaml"
    path.write_text(text)
    model = rastflow.load(str(path))
    a = rastflow.simulate(model, solver=solver, backend="numba")
    b = rastflow.simulate(rastflow.load(str(path)), solver=solver, backend="numba")
    assert a.stats["events"] >= 2
    assert np.array_equal(a.t_ns, b.t_ns) and np.array_equal(a.values, b.values)
    other = rastflow.simulate(rastflow.load(str(path), ["simulation.seed=8"]), solver=solver,
                              backend="numba")
    assert not np.array_equal(a["noise.y"], other["noise.y"])


HELD_CLAMP = """\
version: 1
blocks:
  - {id: wave, type: sine, params: {amplitude: 2.0, frequency: 3.0}}
  - {id: hold, type: zero_order_hold, params: {period: 10 ms}}
  - {id: clamp, type: saturation, params: {lo: -1, hi: 1}}
  - {id: area, type: integrator, params: {atol: 1e-12}}
connections:
  - {from: wave.y, to: hold.u}
  - {from: hold.y, to: clamp.u}
  - {from: clamp.y, to: area.u}
simulation: {t_end: 1.0, solver: rosenbrock, log: {rate: 1 kHz}}
"""


@pytest.mark.parametrize("solver", ["rosenbrock", "dopri5"])
def test_sample_hits_inside_the_compiled_loop_match_hits_run_from_python(solver, tmp_path,
                                                                        monkeypatch):
    # a sampled sine into a clamp: the held value jumps across the limits at sample hits,
    # so the clamp's corner events fire at hits (status 6 of the compiled loop)
    path = tmp_path / "held_clamp.yaml"
    path.write_text(HELD_CLAMP)
    model = rastflow.load(str(path))
    inside = rastflow.simulate(model, backend="numba", solver=solver)
    monkeypatch.setattr(compiled_variable, "_compiled_hits_ok", lambda ev, x: False)
    outside = rastflow.simulate(model, backend="numba", solver=solver)
    assert inside.stats["events"] == outside.stats["events"] >= 4
    assert inside.stats["steps"] == outside.stats["steps"]
    assert np.array_equal(inside.t_ns, outside.t_ns)
    np.testing.assert_allclose(inside.values, outside.values, rtol=1e-12, atol=1e-12)
    msgs = [(t, rec["message"]) for t, rec in inside.events]
    assert msgs == [(t, rec["message"]) for t, rec in outside.events]
    # the held value is the sine sampled every 10 ms; the clamp holds it to [-1, 1]
    k = np.floor(inside.t / 0.01 + 1e-9) * 0.01
    np.testing.assert_allclose(inside["hold.y"], 2.0 * np.sin(2 * np.pi * 3.0 * k),
                               atol=1e-12)


def test_the_ra_diagram_with_its_2_khz_controller_runs_hits_inside_the_loop(monkeypatch):
    ra = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
    model = rastflow.load(ra, ["controller_period=0.5 ms", "simulation.t_end=0.3"])
    inside = rastflow.simulate(model, backend="numba", log_signals=("tension",))
    monkeypatch.setattr(compiled_variable, "_compiled_hits_ok", lambda ev, x: False)
    outside = rastflow.simulate(model, backend="numba", log_signals=("tension",))
    assert inside.stats["steps"] == outside.stats["steps"]
    np.testing.assert_allclose(inside["tension"], outside["tension"], rtol=1e-12)


@pytest.mark.parametrize("solver", ["rosenbrock", "dopri5"])
def test_an_event_hand_off_that_ends_on_a_sample_hit_still_runs_the_hit(solver, tmp_path,
                                                                        monkeypatch):
    # a bouncing ball with a 1 ms sampler beside it: every step lands on a hit, so each
    # impact is found in a step ending on one; the Python driver's located step ends there
    # and the compiled loop must run that hit before stepping on
    text = open(BALL, encoding="utf-8").read().replace(
        "connections:\n",
        "  - {id: sampler, type: zero_order_hold, params: {period: 1 ms}}\n"
        "connections:\n  - {from: ball.x, to: sampler.u}\n")
    path = tmp_path / "ball_sampled.yaml"
    path.write_text(text)
    model = rastflow.load(str(path), ["simulation.t_end=5"])
    inside = rastflow.simulate(model, solver=solver, backend="numba")
    monkeypatch.setattr(compiled_variable, "_compiled_hits_ok", lambda ev, x: False)
    outside = rastflow.simulate(model, solver=solver, backend="numba")
    assert inside.stats["events"] == outside.stats["events"] >= 2
    assert np.array_equal(inside.t_ns, outside.t_ns)
    np.testing.assert_allclose(inside.values, outside.values, rtol=1e-9, atol=1e-9)
    # the sampler holds x sampled every 1 ms: no hit was skipped
    k = np.floor(inside.t_ns / 1_000_000).astype(int)
    x_at_hits = {int(t // 1_000_000): v for t, v in zip(inside.t_ns, inside["ball.x"], strict=True)
                 if t % 1_000_000 == 0}
    held = inside["sampler.y"]
    assert all(held[i] == x_at_hits[k[i]] for i in range(len(held)) if k[i] in x_at_hits)


def test_compiled_hits_follow_the_wiring_of_their_update_kernels(tmp_path):
    # two diagrams differing only in what feeds a unit delay's update: one generated module
    # each (the structure key covers the update kernels the compiled hit calls)
    text = """
version: 1
blocks:
  - {id: a, type: constant, params: {value: 1.0}}
  - {id: b, type: constant, params: {value: 5.0}}
  - {id: ud, type: unit_delay, params: {period: 1 ms}}
  - {id: area, type: integrator}
connections: [{from: SRC.y, to: ud.u}, {from: ud.y, to: area.u}]
simulation: {t_end: 0.1, solver: rosenbrock}
"""
    for src, value in (("a", 1.0), ("b", 5.0)):
        path = tmp_path / f"ud_{src}.yaml"
        path.write_text(text.replace("SRC", src))
        res = rastflow.simulate(rastflow.load(str(path)), backend="numba")
        assert res["ud.y"][-1] == value
        assert res["area.y"][-1] == pytest.approx(value * 0.099, rel=1e-9)


@pytest.mark.parametrize("solver", ["dopri5", "rosenbrock"])
def test_events_located_inside_the_loop_match_the_python_hand_off(solver, monkeypatch):
    # the loop's own search and resets, never handing a step back, against the hand-off to
    # the Python driver (the path of a model whose resets do not compile)
    model = rastflow.load(BALL)

    def no_hand_off(*_args, **_kw):
        raise AssertionError("a step was handed to the Python driver")

    with monkeypatch.context() as m:
        m.setattr(compiled_variable._Segments, "redo_in_python", no_hand_off)
        inside = rastflow.simulate(model, solver=solver, backend="numba")
    monkeypatch.setattr(compiled_variable, "_compiled_resets_ok", lambda ev, x: False)
    handed = rastflow.simulate(model, solver=solver, backend="numba")
    assert inside.stats["events"] == handed.stats["events"] == 7
    np.testing.assert_allclose(impacts(inside), impacts(handed), atol=1e-9)
    np.testing.assert_allclose(impacts(inside), closed_form_impacts(10.0),
                               atol=1e-8 if solver == "dopri5" else 1e-6)
    assert np.all(inside["ball.x"] >= 0.0)


def test_a_full_event_buffer_is_flushed_and_the_step_taken_again(monkeypatch):
    model = rastflow.load(BALL)
    ref = rastflow.simulate(model, solver="rosenbrock", backend="numba")
    monkeypatch.setattr(compiled_variable, "_EVENT_ROWS", 3)   # the ball's 3 functions
    small = rastflow.simulate(model, solver="rosenbrock", backend="numba")
    assert np.array_equal(ref.values, small.values)
    assert [r["message"] for _t, r in ref.events] == \
        [r["message"] for _t, r in small.events]


def test_events_at_one_instant_beyond_the_bound_stop_the_compiled_loop(monkeypatch):
    # the bound is the Python driver's; lowered here so the ball's first impact exceeds it
    monkeypatch.setattr(compiled_variable, "MAX_EVENTS_AT_ONE_TIME", 0)
    with pytest.raises(rastflow.errors.SolverError, match=r"event ball\.\S+ fired more "
                                                          r"than 0 times at t = 1\.42"):
        rastflow.simulate(rastflow.load(BALL), solver="dopri5", backend="numba")


@pytest.mark.parametrize("solver", ["rosenbrock", "dopri5"])
def test_noisy_hits_inside_the_loop_draw_what_hits_from_python_draw(solver, tmp_path,
                                                                   monkeypatch):
    # white noise at 1 kHz into a discrete PI: the hits now run in the compiled loop, the
    # draws read from the block's buffered stream; a buffer shorter than the run is
    # refilled (status 9) on the way. The noise is the block's seeded stream, bit for bit
    from test_backends import DPI

    from rastflow.engine import evaluator
    from rastflow.engine.evaluator import stream_seed

    path = tmp_path / "dpi.yaml"
    path.write_text(DPI.replace("solver: rk4, dt: 1e-4, ", ""))
    model = rastflow.load(str(path))
    monkeypatch.setattr(evaluator, "NOISE_AHEAD", 64)
    monkeypatch.setattr(compiled_variable, "NOISE_AHEAD", 64)
    calls = []
    real = compiled_variable._Segments.step_until

    def counting(self, *args):
        out = real(self, *args)
        calls.append(out[2])
        return out

    monkeypatch.setattr(compiled_variable._Segments, "step_until", counting)
    inside = rastflow.simulate(model, solver=solver, backend="numba")
    assert calls.count(9) >= 2          # 200 hits through buffers of 64
    monkeypatch.setattr(compiled_variable, "_compiled_hits_ok", lambda ev, x: False)
    outside = rastflow.simulate(model, solver=solver, backend="numba")
    assert np.array_equal(inside.t_ns, outside.t_ns)
    assert np.array_equal(inside["noise.y"], outside["noise.y"])
    np.testing.assert_allclose(inside.values, outside.values, rtol=1e-12, atol=1e-12)
    rng = np.random.Generator(np.random.PCG64(stream_seed(7, "noise")))
    draws = 0.01 * rng.standard_normal(201)
    held = inside["noise.y"][inside.t_ns % 1_000_000 == 0]
    assert np.array_equal(held, draws[:held.size])


def test_a_stream_drawn_ahead_is_the_stream_drawn_hit_by_hit():
    rng_a = np.random.Generator(np.random.PCG64(11))
    rng_b = np.random.Generator(np.random.PCG64(11))
    one_by_one = np.concatenate([rng_a.standard_normal(3) for _ in range(5000)])
    ahead = np.concatenate([rng_b.standard_normal((1000, 3)).reshape(-1) for _ in range(5)])
    assert np.array_equal(one_by_one, ahead)


@pytest.mark.parametrize("solver", ["dopri5", "rosenbrock"])
def test_a_reset_numba_cannot_compile_hands_event_steps_to_python(solver, tmp_path):
    # the loops that apply events call the generated reset; a model whose reset does not
    # compile runs the hand-off variant, which never calls it
    text = open(BALL, encoding="utf-8").read().replace(
        "type: stop_mass", 'type: "rftest_kit:PyOnlyResetBall"')
    path = tmp_path / "ball.yaml"
    path.write_text(text)
    res = rastflow.simulate(rastflow.load(str(path)), solver=solver, backend="numba")
    np.testing.assert_allclose(impacts(res), closed_form_impacts(10.0),
                               atol=1e-8 if solver == "dopri5" else 1e-6)
    assert res.stats["events"] == 7


def test_an_event_buffer_smaller_than_the_event_functions_still_steps(monkeypatch):
    # the buffer always holds every function firing at once (the ball has three)
    model = rastflow.load(BALL)
    ref = rastflow.simulate(model, solver="dopri5", backend="numba")
    monkeypatch.setattr(compiled_variable, "_EVENT_ROWS", 1)
    small = rastflow.simulate(model, solver="dopri5", backend="numba")
    assert np.array_equal(ref.values, small.values)


def test_a_step_ending_exactly_on_the_surface_is_an_event():
    # the search takes the step's end state itself at the step's end (as the Python
    # driver's dense output does), not the continuous extension there, which is only
    # within rounding of it: a function ending the step at exactly 0 is found there
    from rastflow.engine.evaluator import Evaluator

    model = rastflow.load(BALL)
    ev = Evaluator(model, 0, "numba")
    from rastflow.codegen import segments

    fa = ev.jit.addresses(True, True, False)
    dirs = ev.directions.astype(np.int64)
    x, x_new = np.array([0.3, -2.0]), np.array([0.0, -2.5])    # the floor's g: 0.3 -> 0
    R = np.zeros((4, 2))
    R[0] = x_new - x
    t, hh = 3.7, 0.3
    t1 = t + hh
    assert (t1 - t) / hh != 1.0                              # the extension misses x_new
    g = np.empty(3)
    ev.jit.crossings(t, x, ev.p, ev.d, g)
    g_new = np.empty(3)
    assert python_callable(segments.watch_events)(fa, t1, x_new, ev.p, ev.d, g, g_new, dirs)
    which = np.empty(3, dtype=np.int64)
    t_hit, nw = python_callable(segments.locate_events)(fa, 1, R, x, t, t1, hh, ev.p, ev.d, g,
                                                        g_new, dirs,
                                       np.empty(3), np.empty(2), which)
    assert nw == 1 and t_hit == t1


def test_the_loops_are_compiled_once_for_every_diagram(tmp_path):
    """The variable-step loops (codegen/segments.py) do not depend on the diagram: a second
    diagram's first run compiles its own functions and not the loops again. In a fresh
    process with an empty rastflow cache (the loops' machine code may come from numba's
    cache: then neither run compiles them)."""
    import json
    import subprocess
    import sys

    code = f"""
import json, rastflow
from rastflow.codegen.jit import compile_seconds
seen = []
for path in ({BALL!r}, {os.path.join(ROOT, "diagrams", "examples", "van_der_pol.yaml")!r}):
    before = compile_seconds()
    rastflow.simulate(rastflow.load(path), solver="dopri5", backend="numba", t_end=1.0)
    after = compile_seconds()
    seen.append({{k: after[k] - before[k] for k in after}})
print(json.dumps(seen))
"""
    env = dict(os.environ, RASTFLOW_CACHE=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=600, check=False)
    assert out.returncode == 0, out.stderr
    first, second = json.loads(out.stdout.strip().splitlines()[-1])
    assert first["model"] > 0.0 and second["model"] > 0.0      # each its own functions
    assert second["loops"] == 0.0                               # and the loops once


def test_the_run_summary_says_what_numba_compiled():
    from rastflow.cli.run import _compiled_text

    assert _compiled_text({"model": 0.0, "loops": 0.0}) == ""
    text = _compiled_text({"model": 5.4, "loops": 18.2})
    assert "model's functions in 5.4 s" in text and "solver loops in 18.2 s" in text
    assert "loops" not in _compiled_text({"model": 0.8, "loops": 0.0})


def test_the_loops_refuse_an_array_they_would_misread():
    """The calls through an address take exactly the arrays the model's functions were
    compiled for: numba's array conversion would read a strided one as contiguous."""
    from numba import njit
    from numba.core.errors import TypingError

    from rastflow.codegen import segments

    @njit
    def call(fa, x, p, d):
        return segments.call_rhs(fa[0], 0.0, x, p, d)

    with pytest.raises(TypingError):
        call(np.zeros(6, dtype=np.int64), np.zeros(4)[::2], np.zeros(1), np.zeros(1))
    with pytest.raises(TypingError):      # an integer state vector
        call(np.zeros(6, dtype=np.int64), np.zeros(2, dtype=np.int64), np.zeros(1),
             np.zeros(1))


def test_the_compile_clock_counts_only_finished_compiles():
    from types import SimpleNamespace

    from rastflow.codegen.jit import _CompileClock

    def event(failed=False, module="rastflow_gen_x"):
        fn = SimpleNamespace(__module__=module)
        return SimpleNamespace(data={"dispatcher": SimpleNamespace(py_func=fn)},
                               _exc_details=(TypeError, TypeError("x"), None) if failed
                               else None)

    clock = _CompileClock()
    clock.on_end(event())                       # started while a compile ran: ignored
    clock.on_start(event())
    clock.on_start(event(module="rastflow.codegen.segments"))   # nested: the outer's
    clock.on_end(event())
    clock.on_end(event())
    assert clock.seconds["model"] > 0.0 and clock.seconds["loops"] == 0.0
    before = dict(clock.seconds)
    clock.on_start(event(module="rastflow.codegen.segments"))
    clock.on_end(event(failed=True))            # a failed compile is no cached code
    assert clock.seconds == before


@pytest.mark.parametrize("n", [1, 2, 5, 23, 40])
def test_the_loops_lu_is_scipys(n):
    """The Rosenbrock loop factors I/(h gamma) - J once and solves its four stages with it:
    the factors, the row swaps and the solutions are scipy.linalg.lu_factor's and
    lu_solve's (to rounding), also for a matrix that needs pivoting."""
    import scipy.linalg

    from rastflow.codegen import segments

    rng = np.random.default_rng(n)
    A = rng.normal(size=(n, n)) + 0.5 * np.eye(n)
    if n > 1:
        A[0, 0] = 0.0                               # row 0 must be swapped away
    b = rng.normal(size=n)
    LU, piv = A.copy(), np.zeros(n, dtype=np.int64)
    python_callable(segments.lu_factor)(LU, piv)
    want_lu, want_piv = scipy.linalg.lu_factor(A)
    assert np.array_equal(piv, want_piv)
    np.testing.assert_allclose(LU, want_lu, rtol=1e-10, atol=1e-12)
    x = python_callable(segments.lu_solve)(LU, piv, b)
    np.testing.assert_allclose(x, scipy.linalg.lu_solve((want_lu, want_piv), b), rtol=1e-9)
    np.testing.assert_allclose(A @ x, b, atol=1e-9 * np.abs(A).sum(axis=1).max())


def test_the_loops_copy_without_slice_assignment():
    """numba compiles, for every slice assignment from an array, the formatting of its
    shape-mismatch message: 4.8 s of the Rosenbrock loop's first compile. The loops copy
    with ``segments.put`` instead; this keeps a new one out (scalar fills such as
    ``a[:] = 0.0`` compile no message and stay)."""
    import ast

    from rastflow.codegen import segments

    tree = ast.parse(open(segments.__file__, encoding="utf-8").read())
    found = []
    for node in ast.walk(tree):
        targets = node.targets if isinstance(node, ast.Assign) else \
            [node.target] if isinstance(node, ast.AugAssign) else []
        for target in targets:
            if isinstance(target, ast.Subscript) and \
                    any(isinstance(n, ast.Slice) for n in ast.walk(target.slice)) and \
                    not isinstance(node.value, ast.Constant):
                found.append(f"line {node.lineno}: {ast.unparse(node)}")
    assert not found, found


def test_put_copies_and_refuses_what_does_not_fit():
    from rastflow.codegen import segments

    dst, src = np.zeros(3), np.array([1.0, -2.0, np.nan])
    python_callable(segments.put)(dst, src)
    assert np.array_equal(dst, src, equal_nan=True)
    with pytest.raises(ValueError, match="lengths differ"):
        python_callable(segments.put)(np.zeros(2), src)


def test_the_loops_products_are_numpys_to_rounding():
    """The continuous extension's coefficients (tdense @ stages) and the contraction
    rate's J dx are plain loops in index order, not BLAS: numpy's products to rounding."""
    import scipy.linalg

    from rastflow.codegen import segments

    rng = np.random.default_rng(7)
    tdense, u = rng.normal(size=(3, 4)), rng.normal(size=(4, 23))
    C = np.empty((3, 23))
    python_callable(segments.dense_coefficients)(tdense, u, C)
    np.testing.assert_allclose(C, tdense @ u, rtol=1e-13, atol=1e-14)
    n = 23
    J = rng.normal(size=(n, n))
    W = np.eye(n) / 0.01 - J
    LU, piv = W.copy(), np.zeros(n, dtype=np.int64)
    python_callable(segments.lu_factor)(LU, piv)
    df, dx, weight = rng.normal(size=n), rng.normal(size=n), rng.uniform(0.5, 2.0, size=n)
    q = scipy.linalg.solve(W, df - J @ dx)
    want = np.max(np.abs(q) * weight) / np.max(np.abs(dx) * weight)
    got = python_callable(segments.contraction)(df, dx, LU, piv, J, weight)
    assert got == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("method,called,stubbed", [("ros34pw2", "rhs", "rhs_into"),
                                                   ("dopri5", "rhs_into", "rhs")])
def test_a_loop_gets_only_the_derivative_it_calls(method, called, stubbed):
    """A run compiles one of ``rhs``/``rhs_into`` (the one its loop calls); the other is a
    stub that gives NaN, so a call by mistake could never pass for a derivative."""
    from numba.experimental.function_type import _get_jit_address

    from rastflow.codegen import segments
    from rastflow.engine.evaluator import Evaluator

    ev = Evaluator(rastflow.load(BALL), 0, "numba")
    fa = ev.jit.addresses(True, True, False, method)
    i_called = segments.RHS if called == "rhs" else segments.RHS_INTO
    i_stub = segments.RHS_INTO if called == "rhs" else segments.RHS
    assert fa[i_called] == _get_jit_address(getattr(ev.jit.module, called),
                                            segments.SIGNATURES[i_called])
    assert fa[i_stub] == _get_jit_address(segments.STUBS[i_stub],
                                          segments.SIGNATURES[i_stub])
    assert fa[i_stub] != _get_jit_address(getattr(ev.jit.module, stubbed),
                                          segments.SIGNATURES[i_stub])
    x = np.array([1.0, 0.5])
    assert np.isnan(segments.no_rhs(0.0, x, ev.p, ev.d)).all()
    out = np.zeros(2)
    segments.no_rhs_into(0.0, x, ev.p, ev.d, out)
    assert np.isnan(out).all()
    # a run with that method in a fresh process compiles the one it calls, not the other
    import json
    import subprocess
    import sys
    import tempfile

    solver = "rosenbrock" if method == "ros34pw2" else "dopri5"
    code = f"""
import json, rastflow
from rastflow.engine.evaluator import Evaluator
m = rastflow.load({BALL!r})
rastflow.simulate(m, solver={solver!r}, backend="numba", t_end=1.0)
module = Evaluator(m, 0, "numba").jit.module
print(json.dumps([len(module.rhs.signatures), len(module.rhs_into.signatures)]))
"""
    with tempfile.TemporaryDirectory() as cache:
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env=dict(os.environ, RASTFLOW_CACHE=cache), timeout=600,
                             check=False)
    assert out.returncode == 0, out.stderr
    n_rhs, n_into = json.loads(out.stdout.strip().splitlines()[-1])
    assert (n_rhs > 0, n_into > 0) == ((called == "rhs"), (called == "rhs_into"))
    # and the run with that method gives what the Python driver gives
    model = rastflow.load(BALL)
    fast = rastflow.simulate(model, solver=solver, backend="numba", t_end=3.0)
    slow = rastflow.simulate(model, solver=solver, backend="python", t_end=3.0)
    np.testing.assert_allclose(fast.values, slow.values, rtol=1e-9, atol=1e-9)


def test_inner_functions_refuse_python_and_have_a_callable_twin():
    """The loops' helpers, the block kernels' compiled copies and ``rhs_s`` are compiled
    without a Python entry point (rastflow.codegen.inner): a call from Python would jump
    to no code, so it is refused; python_callable gives a twin that computes the same."""
    from rastflow.codegen import segments
    from rastflow.codegen.inner import InnerDispatcher
    from rastflow.engine.evaluator import Evaluator

    with pytest.raises(TypeError, match="called from compiled code only"):
        segments.put(np.zeros(2), np.ones(2))
    # cached under a name of its own: a dispatcher with the wrappers never loads it
    assert segments.put.py_func.__qualname__ == "put__inner"
    ev = Evaluator(rastflow.load(BALL), 0, "numba")
    kernels = [getattr(ev.jit.module, name) for name, _, _ in ev.jit.code.kernels]
    assert kernels and all(isinstance(k, InnerDispatcher) for k in kernels)
    assert isinstance(ev.jit.module.rhs_s, InnerDispatcher)
    assert not isinstance(ev.jit.module.rhs, InnerDispatcher)       # Python calls it
    x = np.array([3.0, -1.0])
    dx = ev.jit.rhs(0.0, x, ev.p, ev.d)
    twin = python_callable(ev.jit.module.rhs_s)(0.0, *x, ev.p, ev.d)
    assert np.array_equal(dx, np.array(twin)) and dx[1] == -G
