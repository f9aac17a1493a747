"""The variable-step loop compiled in a second process while a run compiles its model
(rastflow.codegen.aside): started only when numba's cache lacks the loop, waited for before
the loop's first call, ended with the run, and never needed for a correct run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

import rastflow
from rastflow.codegen import aside
from rastflow.codegen.jit import compile_seconds, numba_available

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SERVO = os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml")


def _child(code: str) -> aside.Aside:
    process = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    return aside.Aside("dopri5", process)


def test_no_second_process_when_the_loop_is_cached_turned_off_or_in_a_worker(monkeypatch):
    monkeypatch.setattr(aside, "loop_cached", lambda method: True)
    assert aside.start("dopri5") is None
    monkeypatch.setattr(aside, "loop_cached", lambda method: False)
    monkeypatch.setattr(aside.multiprocessing, "parent_process", lambda: object())
    assert aside.start("dopri5") is None             # a pool or Dask worker
    monkeypatch.undo()
    monkeypatch.setattr(aside, "loop_cached", lambda method: False)
    monkeypatch.setenv(aside.SWITCH, "0")
    assert aside.start("ros34pw2") is None


def test_a_loop_this_process_has_run_counts_as_compiled():
    rastflow.simulate(rastflow.load(SERVO, ["simulation.t_end=0.01"]), solver="dopri5",
                      backend="numba")
    assert aside.loop_cached("dopri5") is True


def test_the_second_process_compiles_the_loop_and_says_what_it_compiled():
    """The real child (caches as they are here: it may find everything compiled)."""
    child = aside.Aside("dopri5", subprocess.Popen(
        [sys.executable, "-m", aside.CHILD, "dopri5"], stdin=subprocess.PIPE,
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True))   # as start() does
    assert child.process.wait(timeout=600) == 0
    seconds = json.loads(child.process.stdout.read().strip().splitlines()[-1])
    child.stop()
    assert set(seconds) >= {"model", "loops"}


def test_the_second_process_ends_when_its_stdin_closes():
    """As when the run that started it dies: the operating system closes the pipe."""
    process = subprocess.Popen([sys.executable, "-m", aside.CHILD, "dopri5"],
                               stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    process.stdin.close()
    assert process.wait(timeout=30) == 1


def test_a_cache_it_cannot_read_counts_as_holding_the_loop(monkeypatch):
    def unreadable(method):
        raise OSError("no cache here")

    monkeypatch.setattr(aside, "loop", unreadable)
    assert aside.loop_cached("dopri5") is True


def test_waiting_gives_the_seconds_the_second_process_compiled():
    done = _child("import json; print(json.dumps({'model': 0.2, 'loops': 3.5}))")
    assert done.wait() == 3.5
    assert _child("import sys; sys.exit(3)").wait() == 0.0        # failed: 0, no error
    assert _child("print('not json')").wait() == 0.0


def test_a_run_waits_for_its_loop_and_counts_it(monkeypatch):
    """The run waits for the second process before the loop's first call, counts what that
    process compiled, and gives the same result as a run without it."""
    from rastflow.codegen import segments

    model = rastflow.load(SERVO, ["simulation.t_end=0.2"])
    ref = rastflow.simulate(model, solver="dopri5", backend="numba")
    order = []

    class Child(aside.Aside):
        def wait(self, timeout=aside.TIMEOUT_S):
            order.append("wait")
            return super().wait(timeout)

    def fake_start(method):
        order.append(f"start {method}")
        process = _child("import json, time; time.sleep(0.3); "
                         "print(json.dumps({'model': 0.1, 'loops': 2.5}))").process
        return Child(method, process)

    loop = segments.dopri5_segment

    def traced_loop(*args):
        order.append("loop")
        return loop(*args)

    monkeypatch.setattr(aside, "start", fake_start)
    monkeypatch.setattr(segments, "dopri5_segment", traced_loop)
    from rastflow.codegen.jit import on_compiling

    told = []                          # what a command's compile notice hears
    remove = on_compiling(told.append)
    before = compile_seconds()
    try:
        res = rastflow.simulate(model, solver="dopri5", backend="numba")
    finally:
        remove()
    after = compile_seconds()
    assert order[:3] == ["start dopri5", "wait", "loop"]
    assert "loops" in told             # the run waited for the second process
    assert after["aside"] - before.get("aside", 0.0) == pytest.approx(2.5)
    assert after["loops"] - before["loops"] == pytest.approx(2.5)
    assert np.array_equal(res.values, ref.values)


def test_a_run_that_fails_before_its_loop_ends_the_second_process(monkeypatch):
    from rastflow.codegen.jit import JitModel
    from rastflow.errors import SolverError

    children = []

    def fake_start(method):
        children.append(_child("import sys, time; time.sleep(60)"))
        return children[-1]

    def no_addresses(self, *args):
        raise ValueError("no address today")

    monkeypatch.setattr(aside, "start", fake_start)
    monkeypatch.setattr(JitModel, "addresses", no_addresses)
    start = time.monotonic()
    with pytest.raises(SolverError, match="no address today"):
        rastflow.simulate(rastflow.load(SERVO, ["simulation.t_end=0.05"]), solver="dopri5",
                          backend="numba")
    assert time.monotonic() - start < 30.0
    assert len(children) == 1 and children[0].process.poll() is not None


def test_a_run_driven_from_python_ends_its_second_process_at_once(monkeypatch):
    """Its event functions do not compile, say: it will never call the loop, so the second
    process started before that was known is ended then, not at the end of the run."""
    from rastflow.engine import stepping

    children = []

    def fake_start(method):
        children.append(_child("import time; time.sleep(60)"))
        return children[-1]

    def no_compiled_events(ev, x):
        return False

    def check_ended(*args, **kwargs):
        assert children and children[0].process.poll() is not None
        return make_integrator(*args, **kwargs)

    from rastflow.solvers import make_integrator

    monkeypatch.setattr(aside, "start", fake_start)
    monkeypatch.setattr(stepping, "compiled_events_ok", no_compiled_events)
    monkeypatch.setattr("rastflow.solvers.make_integrator", check_ended)
    rastflow.simulate(rastflow.load(SERVO, ["simulation.t_end=0.05"]), solver="dopri5",
                      backend="numba")
    assert len(children) == 1 and children[0].process.poll() is not None


def test_a_second_process_that_takes_too_long_is_ended_and_left_to_the_run():
    slow = _child("import time; time.sleep(60)")
    start = time.monotonic()
    assert slow.wait(timeout=0.5) == 0.0
    assert time.monotonic() - start < 15.0 and slow.process.poll() is not None


def test_the_run_summary_says_the_loops_compiled_beside_the_model():
    from rastflow.cli.run import _compiled_text

    text = _compiled_text({"model": 12.7, "loops": 22.0, "aside": 22.0})
    assert ("solver loops in 22.0 s (once per installation and solver, in a second process"
            in text)
    assert "the wall time above includes the wait" in text
    assert "second process" not in _compiled_text({"model": 5.4, "loops": 18.2})
    only_loops = _compiled_text({"model": 0.0, "loops": 13.1, "aside": 13.1})
    assert only_loops.endswith("the wait, and it is cached for the next run.")


@pytest.mark.long
def test_a_fresh_installation_compiles_the_loop_in_the_second_process(tmp_path):
    """Empty caches, as on a fresh clone: the run's own process compiles the model and
    none of the loop, and its result is the run's without the second process."""
    env = dict(os.environ, RASTFLOW_CACHE=str(tmp_path / "rf"),
               NUMBA_CACHE_DIR=str(tmp_path / "nb"))
    env.pop(aside.SWITCH, None)
    code = f"""
import json, numpy as np, rastflow
from rastflow.codegen.jit import compile_seconds
m = rastflow.load({SERVO!r}, ["simulation.t_end=0.5"])
r = rastflow.simulate(m, solver="rosenbrock", backend="numba")
np.save({str(tmp_path / "values.npy")!r}, r.values)
print(json.dumps(compile_seconds()))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=900, check=False)
    assert out.returncode == 0, out.stderr
    seconds = json.loads(out.stdout.strip().splitlines()[-1])
    # of the loop module this process compiled at most the stubs it takes addresses of
    # before waiting (when the second process had not cached them yet): well under the
    # loop's own 20 s
    assert seconds["aside"] > 5.0 and seconds["loops"] - seconds["aside"] < 2.0, seconds
    assert seconds["model"] > 0.0
    off = subprocess.run([sys.executable, "-c", code.replace("values.npy", "off.npy")],
                         capture_output=True, text=True, timeout=900, check=False,
                         env=dict(env, **{aside.SWITCH: "0"}))
    assert off.returncode == 0, off.stderr
    assert np.array_equal(np.load(tmp_path / "values.npy"), np.load(tmp_path / "off.npy"))
