"""Block classes from a Python file beside the diagram: ``type: "myblocks.py:Twice"``
(issue 17 item 2): found relative to the diagram, attached to the run file, shipped to
worker processes, refused by an untrusted replay and replayed bit for bit with --trust."""

from __future__ import annotations

import json
import os

import pytest
from rftest_kit import raises_at

import rastflow
from rastflow.errors import CompileError
from rastflow.views.replay import ReplayError, replay

BLOCKS = '''
from dataclasses import dataclass

from rastflow import Block, Port, param
from rastflow.block import Params


class Twice(Block):
    """y = 2 * gain * u."""

    type_name = "twice_user"
    inputs = (Port("u", "?"),)
    outputs = (Port("y", "?"),)
    feedthrough = ("u",)

    @dataclass(frozen=True)
    class Params(Params):
        gain: float = param("1", "gain", 1.0)

    @staticmethod
    def output(u, gain):
        return 2.0 * gain * u
'''

DIAGRAM = """
    version: 1
    blocks:
      - {id: src, type: constant, params: {value: 3}}
      - {id: t, type: "lib/myblocks.py:Twice", params: {gain: 1.5}}
    connections:
      - {from: src.y, to: t.u}
    simulation: {solver: rk4, dt: 0.1, t_end: 0.2}
"""


@pytest.fixture
def user_diagram(files):
    os.makedirs(os.path.join(files.root, "lib"), exist_ok=True)
    with open(os.path.join(files.root, "lib", "myblocks.py"), "w", encoding="utf-8") as fh:
        fh.write(BLOCKS)
    return files.write("d.yaml", DIAGRAM)


def test_a_block_from_a_file_beside_the_diagram_runs_and_is_an_input(user_diagram, tmp_path,
                                                                     monkeypatch):
    monkeypatch.chdir(tmp_path.parent)          # named relative to the diagram, not here
    model = rastflow.load(user_diagram.path)
    assert rastflow.simulate(model)["t.y"][-1] == 9.0
    assert os.path.join("lib", "myblocks.py") in model.input_files


def test_an_edited_block_file_is_a_new_module(user_diagram, files):
    first = rastflow.load(user_diagram.path)
    with open(os.path.join(files.root, "lib", "myblocks.py"), "w", encoding="utf-8") as fh:
        fh.write(BLOCKS.replace("2.0 * gain * u", "3.0 * gain * u"))
    second = rastflow.load(user_diagram.path)
    assert rastflow.simulate(first)["t.y"][-1] == 9.0
    assert rastflow.simulate(second)["t.y"][-1] == 13.5


@pytest.mark.parametrize("change,message", [
    (("lib/myblocks.py:Twice", "lib/nothere.py:Twice"), "block file `lib/nothere.py` not found"),
    (("lib/myblocks.py:Twice", "lib/myblocks.py:Twise"),
     "`myblocks.py` has no class `Twise`; did you mean `Twice`?"),
])
def test_a_bad_block_file_reference_is_a_located_error(user_diagram, files, change, message):
    doc = files.write("d.yaml", DIAGRAM.replace(*change))
    with raises_at(CompileError, doc.at(chr(34) + change[1]), "block `t`", message):
        rastflow.load(doc.path)


def test_a_block_file_that_does_not_import_names_its_line(user_diagram, files):
    with open(os.path.join(files.root, "lib", "myblocks.py"), "w", encoding="utf-8") as fh:
        fh.write(BLOCKS + "\nraise RuntimeError('broken on purpose')\n")
    with raises_at(CompileError, user_diagram.at("\"lib/myblocks.py"),
                   "block file `myblocks.py` does not import: RuntimeError: broken on purpose",
                   f"(line {BLOCKS.count(chr(10)) + 2})"):
        rastflow.load(user_diagram.path)


def test_a_sweep_ships_the_block_file_to_its_workers(user_diagram, files):
    from rastflow.runs.sweep import run_sweep

    sweep = files.write("s.yaml", f"""
        version: 1
        diagram: {user_diagram.path}
        design: list
        parameters:
          t.gain: {{values: [1, 2, 3]}}
        metrics:
          y: {{final: t.y}}
    """)
    table = run_sweep(sweep.path, jobs=2).table
    assert list(table["y"]) == [6.0, 12.0, 18.0]


def test_a_run_file_with_a_block_file_replays_only_with_trust(user_diagram, tmp_path):
    out = str(tmp_path / "run.mcap")
    rastflow.simulate(rastflow.load(user_diagram.path), out=out)
    with pytest.raises(ReplayError, match="would import Python code.*--trust"):
        replay(out, out=str(tmp_path / "untrusted.mcap"))
    report = replay(out, out=str(tmp_path / "trusted.mcap"), trust=True)
    assert report.identical


def test_a_block_file_kernel_runs_on_the_numba_backend(user_diagram):
    pytest.importorskip("numba")
    model = rastflow.load(user_diagram.path)
    assert rastflow.simulate(model, backend="numba")["t.y"][-1] == 9.0


VECTOR_STATE = '''
from dataclasses import dataclass

from rastflow import Block, Port, State


class Decay(Block):
    """x' = -x for a 3-vector x (a shaped state)."""

    type_name = "rftest_vector_decay"
    outputs = (Port("y", "1", shape=(3,)),)
    states = (State("x", "1", shape=(3,), atol=1e-6),)

    def initial(self):
        return {"x": [1.0, 2.0, 3.0]}

    @staticmethod
    def output(x):
        return x

    @staticmethod
    def derivative(x):
        return -x
'''


def test_check_describes_a_model_with_a_shaped_state(files):
    """`check`'s stiffness estimate indexed per-state tolerances by element (IndexError on
    any shaped state); its tolerance line lists each element."""
    from click.testing import CliRunner

    from rastflow.cli import main

    with open(os.path.join(files.root, "vec.py"), "w", encoding="utf-8") as fh:
        fh.write(VECTOR_STATE)
    doc = files.write("vec.yaml", """
        version: 1
        blocks:
          - {id: d, type: "vec.py:Decay"}
        simulation: {solver: dopri5, t_end: 1 s}
    """)
    res = CliRunner().invoke(main, ["check", doc.path])
    assert res.exit_code == 0, res.output
    assert "1e-06 for `d.x[0]`, `d.x[1]`, `d.x[2]`" in res.output


PICKY = '''
from rastflow import Block, Port


class Picky(Block):
    """y = u, refusing u above 0.5."""

    type_name = "picky_user"
    inputs = (Port("u", "?"),)
    outputs = (Port("y", "?"),)
    feedthrough = ("u",)

    @staticmethod
    def output(u):
        if u > 0.5:
            raise ValueError("u beyond 0.5")
        return u
'''


@pytest.mark.parametrize("log_rate", ["1 kHz", "50 Hz"])
def test_a_block_that_raises_in_the_fixed_step_loop_is_named_where_it_raised(files, tmp_path,
                                                                             log_rate):
    """The generated loop raises inside a stretch between log ticks (the block is in the
    derivative of `area`); the run goes on in Python from the stretch's start and fails
    naming the block, at the step where its input passed 0.5, with the ticks before it in
    the file."""
    with open(os.path.join(files.root, "picky.py"), "w", encoding="utf-8") as fh:
        fh.write(PICKY)
    doc = files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: one, type: constant, params: {{value: 1}}}}
          - {{id: ramp, type: integrator}}
          - {{id: p, type: "picky.py:Picky"}}
          - {{id: area, type: integrator}}
        connections:
          - {{from: one.y, to: ramp.u}}
          - {{from: ramp.y, to: p.u}}
          - {{from: p.y, to: area.u}}
        simulation: {{solver: rk4, dt: 1 ms, t_end: 1 s, log: {{rate: {log_rate}}}}}
    """)
    out = str(tmp_path / "run.mcap")
    with pytest.raises(rastflow.RastflowError) as info:
        rastflow.simulate(rastflow.load(doc.path), backend="python", out=out)
    text = str(info.value)
    assert "`p`" in text and "u beyond 0.5" in text, text
    result = rastflow.read_mcap(out)
    assert result.status.state == "failed"
    assert 0.5 - 0.021 < result.t[-1] <= 0.5 and 0.499 <= result.status.t_stop <= 0.5


LAG = '''
from dataclasses import dataclass

from rastflow import Block, Port, param
from rastflow.block import Params, State


class Lag(Block):
    type_name = "lag_user"
    inputs = (Port("u", "1"),)
    outputs = (Port("y", "1"),)
    states = (State("y", "1"),)

    @dataclass(frozen=True)
    class Params(Params):
        tau: float = param("s", "time constant", 0.1)

    @staticmethod
    def derivative(u, y, tau):
        return (u - y) / tau

    @staticmethod
    def output(y):
        return y


class TwoDerivatives(Lag):
    type_name = "lag_two_derivatives"

    @staticmethod
    def derivative(u, y, tau):
        return (u - y) / tau, 0.0


class TwoOutputs(Lag):
    type_name = "lag_two_outputs"

    @staticmethod
    def output(y):
        return y, y


class OneTupleOutput(Lag):
    type_name = "lag_one_tuple_output"

    @staticmethod
    def output(y):
        return (y,)


class OneTupleDerivative(Lag):
    type_name = "lag_one_tuple_derivative"

    @staticmethod
    def derivative(u, y, tau):
        return ((u - y) / tau,)
'''


def _lag_diagram(files, source: str, cls: str, solver: str = "rk4"):
    """``source`` as lag.py beside a diagram: a constant into its block ``cls``, whose
    output feeds a sum."""
    with open(os.path.join(files.root, "lag.py"), "w", encoding="utf-8") as fh:
        fh.write(source)
    return files.write("d.yaml", f"""
        version: 1
        blocks:
          - {{id: one, type: constant, params: {{value: 1, unit: "1"}}}}
          - {{id: lag, type: "lag.py:{cls}"}}
          - {{id: f, type: sum, params: {{signs: "++", unit: "1"}}}}
        connections:
          - {{from: one.y, to: lag.u}}
          - {{from: lag.y, to: f.in1}}
          - {{from: one.y, to: f.in2}}
        simulation: {{solver: {solver}, dt: 1 ms, t_end: 0.1 s}}
    """)


@pytest.mark.parametrize("cls,message", [
    ("TwoDerivatives", "its derivative kernel returns 2 values, but the block has 1 state (y)"),
    ("TwoOutputs", "its output kernel returns 2 values, but the block has 1 output (y)"),
    # a one-element tuple for one output (state) used to fail downstream, naming `f`
    ("OneTupleOutput", "its output kernel returns a one-element tuple for its one output (y); "
                       "return the bare value (`return v`, not `return (v,)`)"),
    ("OneTupleDerivative", "its derivative kernel returns a one-element tuple for its one "
                           "state (y); return the bare value (`return v`, not `return (v,)`)"),
])
@pytest.mark.parametrize("backend", ["python", "interpreted"])
def test_a_kernel_returning_more_values_than_its_block_declares_is_named(files, cls, message,
                                                                         backend):
    # the tuple used to travel on as one value and the error name the block downstream
    doc = _lag_diagram(files, LAG, cls)
    with pytest.raises(rastflow.RastflowError) as info:
        rastflow.simulate(rastflow.load(doc.path), backend=backend)
    assert str(info.value) == f"block `lag` (lag.py:{cls}): {message}"


UNCOMPILABLE = LAG + '''

import statistics


class Fmean(Lag):
    type_name = "lag_fmean"

    @staticmethod
    def derivative(u, y, tau):
        return (statistics.fmean([u, u]) - y) / tau
'''


@pytest.mark.parametrize("solver", ["rk4", "dopri5"])
def test_a_kernel_numba_cannot_compile_ends_a_numba_run_in_one_line(files, solver):
    # it used to run the whole model interpreted (ten times slower, compiling again at
    # every call) while the summary said numba; on dopri5 the error was kilobytes long
    pytest.importorskip("numba")
    from rastflow.codegen.jit import compile_failure

    model = rastflow.load(_lag_diagram(files, UNCOMPILABLE, "Fmean", solver).path)
    with pytest.raises(rastflow.RastflowError) as info:
        rastflow.simulate(model, backend="numba")
    text = str(info.value)
    line = UNCOMPILABLE.splitlines().index("        return (statistics.fmean([u, u]) - y) / tau")
    assert text.startswith(f"numba cannot compile `Fmean.derivative` (lag.py:{line + 1}): "
                           f"Unknown attribute 'fmean'"), text
    assert "--backend python" in text and "\n" not in text and len(text) < 300
    assert rastflow.simulate(model, backend="python")["lag.y"][-1] > 0.6
    assert compile_failure(ZeroDivisionError("a kernel raising as it runs")) is None


def test_blocks_describes_a_class_from_a_block_file(user_diagram, files, monkeypatch):
    import json

    from click.testing import CliRunner

    from rastflow.cli import main

    monkeypatch.chdir(files.root)
    out = CliRunner().invoke(main, ["blocks", "lib/myblocks.py:Twice"])
    assert out.exit_code == 0, out.output
    assert out.output.startswith("lib/myblocks.py:Twice: y = 2 * gain * u.")
    assert f"class Twice in {os.path.join(files.root, 'lib', 'myblocks.py')}" in out.output
    assert "gain" in out.output
    data = json.loads(CliRunner().invoke(main, ["blocks", "lib/myblocks.py:Twice",
                                                "--json"]).output)
    assert [p["name"] for p in data["inputs"]] == ["u"]
    for typed, message in (("lib/nope.py:Twice", "block file `lib/nope.py` not found"),
                           ("lib/myblocks.py:Twce", "did you mean `Twice`?"),
                           ("lib/myblocks.py:Other", "its block classes: `Twice`")):
        bad = CliRunner().invoke(main, ["blocks", typed])
        assert bad.exit_code == 2 and message in bad.output and "Traceback" not in bad.output


def test_inspect_shows_a_user_blocks_parameter_units_from_the_run_file(files, tmp_path):
    from rastflow.recording.mcap_reader import read_attachments
    from rastflow.views.inspect import describe_run

    doc = _lag_diagram(files, LAG, "Lag")
    out = str(tmp_path / "lag.mcap")
    rastflow.simulate(rastflow.load(doc.path), out=out)
    attached = read_attachments(out)
    assert json.loads(attached["param_units.json"])["lag"] == {"tau": "s"}
    info = describe_run(out)               # reads the file only: the block is not imported
    assert info["parameter_units"]["lag"] == {"tau": "s"}
    assert "signs" not in info["parameter_units"].get("f", {})


def test_a_block_file_with_a_syntax_error_names_its_own_line(files):
    with open(os.path.join(files.root, "bad.py"), "w", encoding="utf-8") as fh:
        fh.write("from rastflow import Block\n\nclass X(Block:\n    pass\n")
    doc = files.write("d.yaml", 'version: 1\nblocks:\n  - {id: x, type: "bad.py:X"}\n')
    with pytest.raises(rastflow.RastflowError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert "block file `bad.py` does not import: SyntaxError: " in text and "(line 3)" in text
    assert " @" not in text                  # not rastflow's internal name of the copy


def test_a_block_file_named_without_its_class_says_how_to_write_it(files):
    doc = files.write("d.yaml", 'version: 1\nblocks:\n  - {id: x, type: "lib.py"}\n')
    with pytest.raises(rastflow.RastflowError, match="written `lib.py:ClassName`"):
        rastflow.load(doc.path)
