"""Generated code against the interpreted reference, on every installed backend."""

import os
import pickle

import numpy as np
import pytest

import rastflow
from rastflow.codegen.generate import generate
from rastflow.errors import SolverError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")
SERVO = os.path.join(ROOT, "diagrams", "benchmarks", "winch_servo.yaml")
DPI = """
version: 1
blocks:
  - {id: ref, type: constant, params: {value: 1.0}}
  - {id: noise, type: white_noise, params: {std: 0.01, period: 1 ms}}
  - {id: meas, type: sum, params: {signs: "++"}}
  - {id: ctrl, type: pi, params: {Kp: 2.0, Ki: 50.0, period: 1 ms}}
  - {id: plant, type: first_order_lag, params: {tau: 20 ms}}
connections:
  - {from: ref.y, to: ctrl.ref}
  - {from: plant.y, to: meas.in1}
  - {from: noise.y, to: meas.in2}
  - {from: meas.y, to: ctrl.meas}
  - {from: ctrl.u, to: plant.u}
simulation: {t_end: 0.2, solver: rk4, dt: 1e-4, seed: 7}
"""


def run(model, backend, **kw):
    return rastflow.simulate(model, backend=backend, **kw)


@pytest.mark.parametrize("solver", ["rk4", "dopri5", "rosenbrock"])
def test_generated_python_is_bit_identical_to_interpreted(solver, tmp_path):
    path = tmp_path / "dpi.yaml"
    path.write_text(DPI)
    for diagram in (MSD, SERVO, str(path)):
        model = rastflow.load(diagram, overrides=["simulation.t_end=0.2"])
        ref = run(model, "interpreted", solver=solver)
        gen = run(model, "python", solver=solver)
        # same kernels, same arguments, same order: the same floats, bit for bit
        assert np.array_equal(ref.values, gen.values), diagram
        assert ref.stats == gen.stats


def test_every_backend_agrees(backend, tmp_path):
    path = tmp_path / "dpi.yaml"
    path.write_text(DPI)
    for diagram in (MSD, SERVO, str(path)):
        model = rastflow.load(diagram, overrides=["simulation.t_end=0.2"])
        ref = run(model, "interpreted", solver="rk4")
        other = run(model, backend, solver="rk4")
        # numba compiles the same arithmetic; libm differences stay at rounding level
        np.testing.assert_allclose(other.values, ref.values, rtol=1e-12, atol=1e-12)


def test_variable_step_backends_agree_to_tolerance(backend):
    model = rastflow.load(SERVO, overrides=["simulation.t_end=2"])
    ref = run(model, "interpreted", solver="dopri5", rtol=1e-10, atol=1e-10)
    other = run(model, backend, solver="dopri5", rtol=1e-10, atol=1e-10)
    # the compiled Dormand-Prince loop has its own (equivalent) step controller: both are
    # within their tolerance of the truth, so of each other to ~1e-6 relative here
    np.testing.assert_allclose(other["cable.y"], ref["cable.y"], rtol=1e-6, atol=1e-3)


def test_generated_source_is_flat_and_parameter_free():
    model = rastflow.load(MSD)
    source = generate(model, "python").source
    assert "def rhs(t, x, e):" in source and "x.tolist()" in source
    assert "100.0" not in source  # k = 100 N/m is an argument, not a constant
    other = rastflow.load(MSD, overrides=["k=300 N/m"])
    assert generate(other, "python").key == generate(model, "python").key


def test_compiled_model_with_generated_code_pickles():
    model = rastflow.load(MSD, overrides=["simulation.t_end=0.5"])
    first = run(model, "python")
    clone = pickle.loads(pickle.dumps(model))
    again = run(clone, "python")
    assert np.array_equal(first.values, again.values)


def test_check_show_code_prints_the_source():
    from click.testing import CliRunner

    from rastflow.cli import main

    res = CliRunner().invoke(main, ["check", MSD, "--show-code"])
    assert res.exit_code == 0, res.output
    assert "def rhs(t, x, e):" in res.output and "(0.0 - s5 - s6)" in res.output


def test_simple_kernels_are_inlined_with_their_exact_operations():
    from rastflow.codegen.generate import inline_expression

    def spring(x, k, x_rest):
        return k * (x - x_rest)

    assert inline_expression(spring, ["s3", "e[9]", "e[10]"]) == "(e[9] * (s3 - e[10]))"
    # calls, attributes and branches are left as kernel calls
    assert inline_expression(lambda x: abs(x), ["s1"]) is None


def test_two_sums_that_differ_only_in_signs_do_not_share_generated_code(files):
    """A sum's signs are written into the generated Python code (inlined), so they are part
    of its structure key: the second diagram in a process must not reuse the first's code
    (it did, silently: `-+` ran as `+-`)."""
    text = """
        version: 1
        blocks:
          - {id: one, type: constant, params: {value: 1}}
          - {id: two, type: constant, params: {value: 2}}
          - {id: s, type: sum, params: {signs: "+-"}}
        connections:
          - {from: one.y, to: s.in1}
          - {from: two.y, to: s.in2}
        simulation: {solver: rk4, dt: 0.1, t_end: 0.2}
    """
    a = files.write("a.yaml", text)
    b = files.write("b.yaml", text.replace('"+-"', '"-+"'))
    ra = rastflow.simulate(rastflow.load(a.path), backend="python")
    rb = rastflow.simulate(rastflow.load(b.path), backend="python")
    assert ra["s.y"][-1] == -1.0 and rb["s.y"][-1] == 1.0


needs_numba = pytest.mark.skipif(not __import__("rastflow.codegen.jit", fromlist=["x"])
                                 .numba_available(), reason="numba not installed")


def _ticks_pair(diagram, **kw):
    model = rastflow.load(diagram, overrides=["simulation.t_end=0.5"])
    return (rastflow.simulate(model, backend="python", **kw),
            rastflow.simulate(model, backend="numba", **kw))


@pytest.fixture
def python_loop_runs(monkeypatch):
    """Which runs took a Python ticks loop (True: a python-backend run): the python
    backend's :func:`~rastflow.engine.stepping.python_ticks`, or the bookkeeping loop
    ``_ticks_only`` where that is not taken."""
    from rastflow.engine import stepping

    python_loop, python_ticks = stepping._ticks_only, stepping.python_ticks
    runs = []

    def spy(run, *args):
        runs.append(run.ev.jit is None)
        return python_loop(run, *args)

    def spy_ticks(steps, env_at):
        runs.append(True)
        return python_ticks(steps, env_at)

    monkeypatch.setattr(stepping, "_ticks_only", spy)
    monkeypatch.setattr(stepping, "python_ticks", spy_ticks)
    return runs


@pytest.mark.parametrize("log_rate", [None, 200.0])
@pytest.mark.parametrize("diagram", [SERVO, MSD])
def test_the_python_ticks_loop_logs_bit_for_bit_what_the_bookkeeping_loop_logs(
        monkeypatch, diagram, log_rate):
    """The python backend's fixed-step ticks loop (python_ticks) against the loop it
    replaces (``_ticks_only``, taken where python_ticks is refused): the same rows, bit for
    bit, the same counts and progress records; also when it returns often (a buffer of 3
    rows; at every tick, as after its time budget)."""
    from rastflow.engine import stepping

    model = rastflow.load(diagram, overrides=["simulation.t_end=0.5"])
    kw = {"log_rate": log_rate} if log_rate else {}
    fast = rastflow.simulate(model, backend="python", **kw)
    monkeypatch.setattr(stepping, "_TICK_ROWS", 3)
    often = rastflow.simulate(model, backend="python", **kw)
    monkeypatch.setattr(stepping, "_TICK_ROWS", 1024)
    monkeypatch.setattr(stepping, "_PY_TICKS_S", 0.0)     # back to Python at every tick
    timed = rastflow.simulate(model, backend="python", **kw)
    taken = []
    monkeypatch.setattr(stepping, "_compiled_ticks", lambda *a: taken.append(1))
    ref = rastflow.simulate(model, backend="python", **kw)
    assert taken == [1]                          # the reference took the other loop
    for run in (fast, often, timed):
        assert np.array_equal(run.t_ns, ref.t_ns) and run.t.size > 50
        assert np.array_equal(run.values, ref.values)
        assert run.stats == ref.stats
        assert run.aux["/_solver"] == ref.aux["/_solver"]


def test_the_python_ticks_loop_stops_at_a_non_finite_state(files, monkeypatch):
    doc = files.write("d.yaml", """
        version: 1
        blocks:
          - {id: x, type: integrator, initial: {x: 1.0}}
          - {id: g, type: gain, params: {k: 800}}
        connections:
          - {from: x.y, to: g.u}
          - {from: g.y, to: x.u}
        simulation: {solver: rk4, dt: 0.1, t_end: 10}
    """)
    from rastflow.engine import stepping

    model = rastflow.load(doc.path)
    with pytest.raises(SolverError, match="non-finite") as fast:
        rastflow.simulate(model, backend="python")
    assert "state `x.x` became non-finite at t = " in str(fast.value)
    monkeypatch.setattr(stepping, "_compiled_ticks", lambda *a: None)   # the other loop
    with pytest.raises(SolverError, match="non-finite") as ref:
        rastflow.simulate(model, backend="python")
    assert str(fast.value) == str(ref.value)


@needs_numba
@pytest.mark.parametrize("solver", ["rk4", "euler"])
def test_the_compiled_ticks_loop_logs_what_the_python_loop_logs(solver, python_loop_runs):
    """The numba backend's fixed-step loop logs its ticks itself (the generated
    ``<solver>_ticks``): the same times, the same step counts and the same progress records
    as the Python loop, values to rounding (numba's libm)."""
    ref, fast = _ticks_pair(SERVO, solver=solver, log_rate=200.0)
    assert python_loop_runs == [True]           # the numba run never took the Python loop
    assert np.array_equal(ref.t, fast.t)
    assert ref.t.size == 101
    np.testing.assert_allclose(fast.values, ref.values, rtol=1e-12, atol=1e-12)
    assert ref.stats == fast.stats
    assert ref.aux["/_solver"] == fast.aux["/_solver"]      # times and counts


@needs_numba
def test_the_compiled_ticks_loop_returns_when_its_buffer_is_full(monkeypatch,
                                                                  python_loop_runs):
    from rastflow.codegen import jit
    from rastflow.engine import stepping

    _, whole = _ticks_pair(SERVO, solver="rk4", log_rate=2000.0)
    monkeypatch.setattr(stepping, "_TICK_ROWS", 3)       # a buffer full every third tick
    statuses = []
    model = rastflow.load(SERVO, overrides=["simulation.t_end=0.5"])
    ticks = jit.JitModel.for_model(model).rk4_ticks

    def counted(*args):
        out = ticks(*args)
        statuses.append(out[-1])
        return out

    monkeypatch.setattr(jit.JitModel, "rk4_ticks", staticmethod(counted), raising=False)
    cut = rastflow.simulate(model, backend="numba", solver="rk4", log_rate=2000.0)
    assert statuses.count(1) > 100 and python_loop_runs == [True]
    assert np.array_equal(cut.t, whole.t) and np.array_equal(cut.values, whole.values)
    assert cut.stats == whole.stats and cut.aux["/_solver"] == whole.aux["/_solver"]


@needs_numba
def test_the_compiled_ticks_loop_slices_as_the_python_loop(monkeypatch, python_loop_runs):
    from rastflow.engine import stepping

    _, whole = _ticks_pair(SERVO, solver="rk4", log_rate=1000.0)
    monkeypatch.setattr(stepping, "_SLICE_STEPS", 7)     # slices of at most 7 steps
    ref, cut = _ticks_pair(SERVO, solver="rk4", log_rate=1000.0)
    assert python_loop_runs == [True, True]
    assert np.array_equal(cut.t, whole.t) and np.array_equal(cut.values, whole.values)
    assert cut.stats == whole.stats == ref.stats
    # the progress records come where the slices end: the Python loop's, slice for slice
    assert cut.aux["/_solver"] == ref.aux["/_solver"] != whole.aux["/_solver"]


@needs_numba
def test_both_ticks_loops_write_a_file_in_the_same_order(tmp_path):
    """The log's blocks reach the file at the same tick counts from either loop, so the
    signal and progress messages lie in the same order (the values to rounding)."""
    from mcap.reader import make_reader

    model = rastflow.load(SERVO, overrides=["simulation.t_end=2"])
    order = {}
    for backend in ("python", "numba"):
        path = tmp_path / f"{backend}.mcap"
        rastflow.simulate(model, backend=backend, solver="rk4", log_rate=1000.0,
                          out=str(path))
        with open(path, "rb") as fh:
            order[backend] = [(ch.topic, msg.log_time) for _s, ch, msg in
                              make_reader(fh).iter_messages(log_time_order=False)]
    assert len(order["python"]) > 40_000 and order["python"] == order["numba"]


@needs_numba
def test_the_compiled_ticks_loop_stops_at_a_non_finite_state_as_python_does(
        tmp_path, python_loop_runs):
    path = tmp_path / "blowup.yaml"
    path.write_text("""
version: 1
blocks:
  - {id: a, type: gain, params: {k: 1.0e6}}
  - {id: x, type: integrator, initial: {x: 1.0}}
connections:
  - {from: x.y, to: a.u}
  - {from: a.y, to: x.u}
simulation: {t_end: 1.0, solver: euler, dt: 0.01}
""")
    errors = {}
    for backend in ("python", "numba"):
        model = rastflow.load(str(path))
        with pytest.raises(SolverError) as info:
            rastflow.simulate(model, backend=backend)
        errors[backend] = str(info.value)
    assert errors["python"] == errors["numba"] and python_loop_runs == [True]
    assert "became non-finite at t = " in errors["numba"]


@needs_numba
def test_the_compiled_ticks_loop_leaves_a_short_last_step_to_the_caller(python_loop_runs):
    ref, fast = _ticks_pair(MSD, solver="rk4", dt=0.004, t_end=0.102, log_rate=125.0)
    assert np.array_equal(ref.t, fast.t) and python_loop_runs == [True]
    np.testing.assert_allclose(fast.values, ref.values, rtol=1e-12, atol=1e-12)
    assert ref.stats == fast.stats
    assert fast.stats["steps"] == 26            # 25 of 4 ms, then the caller's 2 ms
