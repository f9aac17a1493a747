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
    process = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    return aside.Aside("dopri5", process)


def test_no_second_process_when_the_loop_is_cached_or_it_is_turned_off(monkeypatch):
    monkeypatch.setattr(aside, "loop_cached", lambda method: True)
    assert aside.start("dopri5") is None
    monkeypatch.setattr(aside, "loop_cached", lambda method: False)
    monkeypatch.setenv(aside.SWITCH, "0")
    assert aside.start("ros34pw2") is None


def test_a_cache_it_cannot_read_counts_as_holding_the_loop(monkeypatch):
    def unreadable(method):
        raise OSError("no cache here")

    monkeypatch.setattr(aside, "_loop", unreadable)
    assert aside.loop_cached("dopri5") is True


def test_waiting_gives_the_seconds_the_second_process_compiled():
    done = _child("import json; print(json.dumps({'model': 0.2, 'loops': 3.5}))")
    assert done.wait() == 3.5
    assert _child("import sys; sys.exit(3)").wait() == 0.0        # failed: 0, no error
    assert _child("print('not json')").wait() == 0.0


def test_a_run_waits_for_its_loop_and_counts_it(monkeypatch):
    """The run hands the loop's first call to the second process: it waits, counts what
    that process compiled, and gives the same result as a run without it."""
    model = rastflow.load(SERVO, ["simulation.t_end=0.2"])
    ref = rastflow.simulate(model, solver="dopri5", backend="numba")
    started = []

    def fake_start(method):
        started.append(method)
        return _child("import json, time; time.sleep(0.3); "
                      "print(json.dumps({'model': 0.1, 'loops': 2.5}))")

    monkeypatch.setattr(aside, "start", fake_start)
    before = compile_seconds()
    res = rastflow.simulate(model, solver="dopri5", backend="numba")
    after = compile_seconds()
    assert started == ["dopri5"]
    assert after["aside"] - before.get("aside", 0.0) == pytest.approx(2.5)
    assert after["loops"] - before["loops"] == pytest.approx(2.5)
    assert np.array_equal(res.values, ref.values)


def test_a_run_that_never_calls_the_loop_ends_the_second_process(monkeypatch):
    """A run driven from Python (its event functions do not compile, say) ends the second
    process with it instead of leaving it running."""
    from rastflow.engine import stepping

    children = []

    def fake_start(method):
        children.append(_child("import time; time.sleep(60)"))
        return children[-1]

    monkeypatch.setattr(aside, "start", fake_start)
    monkeypatch.setattr(stepping, "compiled_events_ok", lambda ev, x: False)
    start = time.monotonic()
    rastflow.simulate(rastflow.load(SERVO, ["simulation.t_end=0.05"]), solver="dopri5",
                      backend="numba")
    assert time.monotonic() - start < 30.0
    assert len(children) == 1 and children[0].process.poll() is not None


def test_the_run_summary_says_the_loops_compiled_beside_the_model():
    from rastflow.cli.run import _compiled_text

    text = _compiled_text({"model": 12.7, "loops": 22.0, "aside": 22.0})
    assert "solver loops in 22.0 s (once per installation, in a second process" in text
    assert "second process" not in _compiled_text({"model": 5.4, "loops": 18.2})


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
