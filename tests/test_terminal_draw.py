"""Terminal events (a zero crossing that ends the run) and per-run draws (Block.draw).

A terminal event is applied (its reset runs), logged as the last row at the event's time,
and named in the run's status; every driver and backend stops at the same located time.
A block's draws come from its own stream of the run seed: the same seed gives the same
values on every backend, another seed other values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rftest_kit import Files

import rastflow

FALL = """
version: 1
name: fall
blocks:
  - {id: body, type: "rftest_kit:TerminalFall"}
simulation: {t_end: 5 s, solver: SOLVER, dt: 1 ms, rtol: 1e-10, atol: 1e-12}
"""
T_HIT = math.sqrt(2.0 * 10.0 / 9.81)


@pytest.mark.parametrize("solver,backend,tol", [
    ("dopri5", "numba", 1e-7), ("dopri5", "python", 1e-7), ("rosenbrock", "numba", 1e-6),
    ("rosenbrock", "python", 1e-6), ("rk4", "python", 1.01e-3), ("lsoda", "python", 1e-6)])
def test_terminal_event_ends_the_run_at_the_located_time(tmp_path, solver, backend, tol):
    path = Files(tmp_path).write("fall.yaml", FALL.replace("SOLVER", solver)).path
    res = rastflow.simulate(rastflow.load(path), backend=backend)
    t_hit = res["body.t_hit"]
    # the last row is at the event, after the reset: the modes hold the impact
    assert res.t[-1] == pytest.approx(T_HIT, abs=tol)
    assert t_hit[-1] == pytest.approx(T_HIT, abs=tol)
    assert res["body.v_hit"][-1] == pytest.approx(-9.81 * T_HIT, rel=1e-3)
    assert np.all(t_hit[:-1] == 0.0)          # before the event, no impact recorded
    assert res.status.state == "completed"
    assert res.status.t_stop == pytest.approx(T_HIT, abs=tol)
    assert "stopped by the terminal event body.floor" in res.status.reason
    assert np.all(np.diff(res.t) > 0)


def test_terminal_event_same_time_python_and_numba(tmp_path):
    path = Files(tmp_path).write("fall.yaml", FALL.replace("SOLVER", "dopri5")).path
    a = rastflow.simulate(rastflow.load(path), backend="python")
    b = rastflow.simulate(rastflow.load(path), backend="numba")
    assert a.status.t_stop == pytest.approx(b.status.t_stop, abs=1e-9)


DRAWN = """
version: 1
name: drawn
blocks:
  - {id: s, type: "rftest_kit:DrawnSine"}
simulation: {t_end: 1 s, solver: rk4, dt: 10 ms}
"""


def test_draws_follow_the_seed_on_every_backend(tmp_path):
    path = Files(tmp_path).write("d.yaml", DRAWN).path
    model = rastflow.load(path)
    runs = {(seed, backend): rastflow.simulate(model, seed=seed, backend=backend)["s.y"]
            for seed in (1, 2) for backend in ("python", "numba")}
    assert np.array_equal(runs[1, "python"], runs[1, "numba"])
    assert np.array_equal(runs[2, "python"], runs[2, "numba"])
    assert not np.allclose(runs[1, "python"], runs[2, "python"])
    again = rastflow.simulate(rastflow.load(path), seed=1, backend="python")["s.y"]
    assert np.array_equal(again, runs[1, "python"])
    # the values are the stream's: phase first, then the three phases
    from rastflow.engine.evaluator import stream_seed

    rng = np.random.Generator(np.random.PCG64(stream_seed(1, "s/draw")))
    phase, phases = rng.uniform(0.0, 2.0 * np.pi), rng.uniform(0.0, 1.0, 3)
    assert runs[1, "python"][0] == pytest.approx(np.sin(phase) + np.sum(np.sin(phases)))


STEP_STOP = """
version: 1
name: step_stop
blocks:
  - {id: s, type: step, params: {time: 0.5 s, after: 1, unit: "1"}}
  - {id: b, type: "rftest_kit:StepStop"}
connections:
  - {from: s.y, to: b.u}
simulation: {t_end: 2 s, solver: dopri5, log: {rate: 100 Hz}}
"""


def test_a_terminal_event_on_a_log_tick_ends_on_the_row_after_its_reset(tmp_path):
    path = Files(tmp_path).write("s.yaml", STEP_STOP).path
    last = {}
    for backend in ("python", "numba"):
        res = rastflow.simulate(rastflow.load(path), backend=backend)
        assert res.t[-1] == pytest.approx(0.5) and np.all(np.diff(res.t) > 0)
        last[backend] = res["b.hit"][-1]
    assert last == {"python": 1.0, "numba": 1.0}


def test_drawn_offsets_on_a_vector_state(tmp_path):
    doc = """
    version: 1
    name: vec
    blocks:
      - {id: v, type: "rftest_kit:DrawnVector"}
    simulation: {t_end: 10 ms, solver: rk4, dt: 1 ms}
    """
    path = Files(tmp_path).write("v.yaml", doc).path
    res = rastflow.simulate(rastflow.load(path), seed=3, backend="python")
    np.testing.assert_allclose([res["v.y"][0]], [6.0])     # 1 + 2 + 3 added to zeros
