"""The standing fuzz test (issue 16): hostile and broken input in every format rastflow reads.

Hypothesis mutates valid diagrams, params files, scenario files and sweep files (values of
the wrong type, hostile quantity strings, paths, deleted and unknown keys, raw byte edits),
and draws ``--set`` strings from the quantity grammar. Each case runs the real command line
in-process and must end with exit code 0-3 (4 for a sweep with limits), at most one line on
stderr when it fails, no traceback, and within a time limit (no hang). Simulations are
capped (``--t-end 0.01``).

Budget: ``RASTFLOW_FUZZ_EXAMPLES`` cases per format (default 40, about a minute for the
module on the 2-core development VM at load 1); ``RASTFLOW_LONG=1`` raises the default to
1,000 per format.
"""

from __future__ import annotations

import copy
import os
import signal
import textwrap

import pytest
import yaml
from rftest_kit import OSC

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")
LONG = os.environ.get("RASTFLOW_LONG") == "1"
EXAMPLES = int(os.environ.get("RASTFLOW_FUZZ_EXAMPLES", "1000" if LONG else "40"))
CASE_SECONDS = 30            # a case taking longer is a hang

FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=not LONG,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow, HealthCheck.data_too_large])

# -- the files mutated -------------------------------------------------------------------------

MAIN = """
    version: 1
    name: fuzzed
    params: [p.yaml]
    blocks:
      - {id: drive, type: sine, params: {amplitude: $f0, frequency: 2 Hz, unit: N}}
    subsystems:
      - {id: osc, file: osc.yaml, parameters: {k: 200 N/m}}
    connections:
      - {from: drive.y, to: osc.force}
    simulation: {t_end: 0.05 s, dt: 1 ms, solver: rk4}
"""

PARAMS = """
    version: 1
    parameters:
      f0: {value: 3 N, chosen: "a small drive, enough to move the mass"}
"""

SCENARIO = """
    version: 1
    set: {osc.k: 250 N/m, f0: 2 N}
    simulation: {t_end: 0.04 s}
"""

SWEEP = """
    version: 1
    diagram: main.yaml
    design: grid
    parameters:
      f0: {values: [1 N, 2 N]}
      osc.k: {values: [100 N/m, 300 N/m]}
    metrics:
      peak: {max: osc/mass.x, unit: m}
    limits:
      peak: {max: 1 m}
"""

FILES = {"main.yaml": MAIN, "osc.yaml": OSC, "p.yaml": PARAMS, "s.yaml": SCENARIO,
         "sweep.yaml": SWEEP}

# -- strategies --------------------------------------------------------------------------------

HOSTILE_TEXT = st.sampled_from([
    "", " ", "~", "null", "1e308 N", "-1e308 m", "nan", ".inf", "9**9**9 kg", "2**2**2**2 N",
    "10**400 m", "1/0 N", "(((((((1))))))) m", "1 N/m/m/m/m", "3000 psi", "250 cc/rev",
    "1 ft**99", "1 m²", "1 m⁹⁹", "1_000 N", "0x10 N", "$k", "$nope", "$$", "${k}", "../osc.yaml",
    "/dev/zero", "/etc/passwd", "a:b", ".foo:X", ":", "os:system", "mass\n", "x" * 300,
    "\x00", "\x1b[31m", "\u202e", "日本", "-", "+-+-+-+-", "in1", "osc.mass.x", "*",
    "rk4", "bogus", "dopri5", "numba", "1 s", "-1 s", "0 s", "1e-300 s", "1 GHz", "1e300 s",
])
SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-10**30, 10**30), st.floats(allow_nan=True),
    HOSTILE_TEXT, st.text(max_size=40),
)
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.one_of(HOSTILE_TEXT, st.text(max_size=8)),
                                                 inner, max_size=4)), max_leaves=12)


def _paths(doc, prefix=()):
    """Every (path, value) inside a YAML document."""
    yield prefix, doc
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


@st.composite
def mutated(draw, text: str):
    """A YAML text: the document with a few values replaced, keys deleted or added, or the
    text itself edited byte by byte."""
    doc = yaml.safe_load(textwrap.dedent(text))
    kind = draw(st.sampled_from(["replace", "replace", "delete", "add", "bytes"]))
    if kind == "bytes":
        raw = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)
        for _ in range(draw(st.integers(1, 4))):
            at = draw(st.integers(0, len(raw)))
            edit = draw(st.sampled_from(["insert", "delete"]))
            if edit == "insert":
                raw = raw[:at] + draw(st.sampled_from(["\t", ":", "- ", "{", "]", "&a", "*a",
                                                       "!!python/object:os.system ", "\n  ",
                                                       "'", '"', "#", "%YAML 1.1\n", "? "]))\
                    + raw[at:]
            else:
                raw = raw[:at] + raw[at + draw(st.integers(1, 8)):]
        return raw
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(doc) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if kind == "replace":
            parent[path[-1]] = draw(VALUES)
        elif kind == "delete":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.one_of(HOSTILE_TEXT, st.text(max_size=8)))] = draw(VALUES)
        else:
            parent.append(draw(VALUES))
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


SET_TEXT = st.one_of(
    st.builds(lambda n, v: f"{n}={v}",
              st.sampled_from(["f0", "osc.k", "osc.spring.k", "drive.frequency", "osc.mass.m",
                               "simulation.t_end", "simulation.dt", "simulation.solver",
                               "simulation.log.rate", "simulation.seed", "nope", "osc.",
                               ".k", "osc..k", "drive.unit", "simulation.rtol"]),
              st.one_of(HOSTILE_TEXT,
                        st.text(alphabet="0123456789.eE+-*/() ^_²³⁹kgmsNPaHz", max_size=30))),
    st.text(max_size=40),
)

# -- running a case ----------------------------------------------------------------------------


class _Hang(BaseException):     # not an Exception: no broad `except` in rastflow takes it
    pass


def _alarm(signum, frame):
    raise _Hang


def _cli(args: list[str]) -> None:
    """The command line in-process: exit 0-4, one line of error at most, no traceback, no
    hang."""
    from click.testing import CliRunner

    from rastflow.cli import main

    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_SECONDS)
    try:
        result = CliRunner().invoke(main, args, catch_exceptions=True)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    if isinstance(result.exception, _Hang):
        pytest.fail(f"no answer within {CASE_SECONDS} s: rastflow {' '.join(args)}")
    exc = result.exception
    if exc is not None and not isinstance(exc, SystemExit):
        import traceback

        trace = "".join(traceback.format_exception(exc))
        pytest.fail(f"rastflow {' '.join(args)} raised {type(exc).__name__}: {exc}\n{trace}")
    assert result.exit_code in (0, 1, 2, 3, 4), (result.exit_code, args, result.stderr)
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout
    if result.exit_code:
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        if result.exit_code == 2 and lines and lines[0].startswith("Usage:"):
            return                      # click's own usage message: "Usage:", a hint, the error
        errors = [line for line in lines if "error" in line.lower()]
        assert len(errors) <= 1 and len(lines) <= 2, (args, result.stderr)


def _reset(folder) -> None:
    """Every base file as it is: each example starts from them (hypothesis reuses the
    fixture's folder across examples)."""
    for name, text in FILES.items():
        (folder / name).write_text(textwrap.dedent(text).lstrip(), encoding="utf-8")
    for extra in ("o.mcap", "o.mcap.partial"):
        if (folder / extra).exists():
            (folder / extra).unlink()


@pytest.fixture
def folder(tmp_path):
    _reset(tmp_path)
    return tmp_path


def test_the_base_files_are_valid(folder):
    """The files mutated below load, run and sweep as they are (else every case would only
    test one error)."""
    from click.testing import CliRunner

    from rastflow.cli import main

    run = CliRunner().invoke(main, ["run", str(folder / "main.yaml"), "--scenario",
                                    str(folder / "s.yaml"), "-o", str(folder / "o.mcap"), "-q"])
    assert run.exit_code == 0, run.output
    sweep = CliRunner().invoke(main, ["sweep", str(folder / "sweep.yaml"), "--dry-run"])
    assert sweep.exit_code == 0, sweep.output


def _write(folder, name: str, text: str) -> str:
    path = folder / name
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    return str(path)


def _mutate_one(folder, data, names: list[str]) -> None:
    """The base files, then one of ``names`` replaced by a mutation of itself."""
    _reset(folder)
    which = data.draw(st.sampled_from(names))
    _write(folder, which, data.draw(mutated(FILES[which])))


def _run_args(folder) -> list[str]:
    return ["run", str(folder / "main.yaml"), "--t-end", "0.01", "-o", str(folder / "o.mcap"),
            "-q"]


@FUZZ
@given(st.data())
def test_fuzzed_diagrams(folder, data):
    _mutate_one(folder, data, ["main.yaml", "osc.yaml"])
    _cli(["check", str(folder / "main.yaml")])
    _cli(_run_args(folder))


@FUZZ
@given(st.data())
def test_fuzzed_params_and_scenario_files(folder, data):
    _mutate_one(folder, data, ["p.yaml", "s.yaml"])
    _cli([*_run_args(folder), "--scenario", str(folder / "s.yaml")])


@FUZZ
@given(st.data())
def test_fuzzed_sweep_files(folder, data):
    _reset(folder)
    _write(folder, "sweep.yaml", data.draw(mutated(SWEEP)))
    _cli(["sweep", str(folder / "sweep.yaml"), "--dry-run"])


@FUZZ
@given(st.lists(SET_TEXT, min_size=1, max_size=3))
def test_fuzzed_set_strings(folder, sets):
    _reset(folder)
    args = _run_args(folder)
    for s in sets:
        args += ["--set", s]
    _cli(args)


@FUZZ
@given(st.one_of(HOSTILE_TEXT, st.text(max_size=60)))
def test_fuzzed_quantities(text):
    """Every quantity string is a value or a one-line UnitError, quickly."""
    from rastflow.errors import RastflowError
    from rastflow.units import to_si

    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_SECONDS)
    try:
        to_si(text, "N")
    except RastflowError as exc:
        assert "\n" not in str(exc)
    except _Hang:
        pytest.fail(f"no answer within {CASE_SECONDS} s for {text!r}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# -- expressions (the expr block, issue 17) ----------------------------------------------------

_EXPR_TOKENS = st.sampled_from([
    "x", "v", "k", "pi", "2", "0.5", "1e400", "9" * 30, "-", "+", "*", "/", "**", "(", ")",
    ",", "<", ">=", "==", " and ", " or ", "not ", " if ", " else ", "where(", "min(", "max(",
    "sqrt(", "exp(", "log(", "abs(", "atan2(", "__import__(", "x.real", "[", "]", "'s'",
    "lambda", "np.", "^", "%", "@", "\\", "\n",
])
EXPR_TEXT = st.one_of(st.lists(_EXPR_TOKENS, min_size=1, max_size=25).map("".join),
                      st.text(max_size=40))

EXPR_DIAGRAM = """
version: 1
blocks:
  - {id: src, type: sine, params: {amplitude: 1, frequency: 1 Hz, unit: m}}
  - {id: e, type: expr, params: {expr: EXPR, inputs: "x [m], v [m]", k: 2}}
  - {id: i, type: integrator}
connections:
  - {from: src.y, to: e.x}
  - {from: src.y, to: e.v}
  - {from: e.y, to: i.u}
simulation: {t_end: 0.01 s, dt: 1 ms, solver: rk4}
"""


@FUZZ
@given(EXPR_TEXT)
def test_fuzzed_expressions(folder, text):
    """An expression is a value, or a one-line located error, quickly: never a traceback
    (the tree is checked, the source that runs is written from it)."""
    import json as _json

    path = _write(folder, "e.yaml", EXPR_DIAGRAM.replace("EXPR", _json.dumps(text)))
    _cli(["run", path, "-o", str(folder / "o.mcap"), "-q", "--backend", "python"])
