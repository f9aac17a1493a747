"""Feedthrough declared per output (issue 17 item 4a): a block's state read-out beside a
feedthrough output closes no false algebraic loop, each kernel is checked against what its
outputs declare, the execution order is per output call, and every evaluation path (the
reference evaluator, generated Python, numba, the equivalent used by steady state and
linearization) computes the same thing."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

import rastflow
from rastflow.codegen.jit import numba_available
from rastflow.errors import AlgebraicLoopError, CompileError

TAU, D = 0.5, 0.25

LOOP = """
    version: 1
    blocks:
      - {{id: ref, type: constant, params: {{value: 1}}}}
      - {{id: lag, type: "rftest_kit:{cls}"}}
      - {{id: fb, type: sum, params: {{signs: "+-"}}}}
    connections:
      - {{from: ref.y, to: fb.in1}}
      - {{from: lag.{back}, to: fb.in2}}
      - {{from: fb.y, to: lag.u}}
    simulation: {{solver: rk4, dt: 1 ms, t_end: 1 s, log: {{rate: 100 Hz}}}}
"""


def loop(files, cls="SplitLag", back="y"):
    return files.write("loop.yaml", LOOP.format(cls=cls, back=back))


def closed_form(t):
    """u = 1 - x, tau x' = u - x: x = (1 - exp(-2 t / tau)) / 2."""
    x = 0.5 * (1.0 - np.exp(-2.0 * t / TAU))
    return x, x + D * (1.0 - x), 2.0 * x


def test_the_old_declaration_reports_a_false_loop(files):
    """The same block with ``u`` declared for every output: the read-out ``y`` fed back
    into ``u`` is reported as a loop, though ``y`` never reads ``u``."""
    doc = loop(files, "WholeLag")
    with pytest.raises(AlgebraicLoopError):
        rastflow.load(doc.path)


@pytest.mark.parametrize("backend", ["interpreted", "python"])
def test_read_out_fed_back_runs_and_matches_the_closed_form(files, backend):
    model = rastflow.load(loop(files).path)
    r = rastflow.simulate(model, backend=backend)
    x, z, w = closed_form(r.t)
    for name, want in (("lag.y", x), ("lag.z", z), ("lag.w", w)):
        assert np.max(np.abs(r[name] - want)) < 1e-10, name
    assert r["fb.y"][-1] == pytest.approx(1.0 - x[-1], abs=1e-10)


def test_the_order_is_per_output_call(files):
    """``lag``'s read-outs come first (``fb`` needs ``y``), its ``z`` after ``fb``."""
    model = rastflow.load(loop(files).path)
    calls = [(c.path, tuple(s for s in c.output_slots)) for c in model.output_calls()]
    paths = [p for p, _ in calls]
    assert paths == ["ref", "lag", "fb", "lag"]
    sig = {s.name: s.slot for s in model.signals}
    assert calls[1][1] == (sig["lag.y"], sig["lag.w"])     # not adjacent slots
    assert calls[3][1] == (sig["lag.z"],)


def test_a_real_loop_through_the_feedthrough_output_is_still_found(files):
    """``z`` reads ``u``: feeding it back is an algebraic loop, named by its ports."""
    doc = loop(files, back="z")
    with pytest.raises(AlgebraicLoopError) as info:
        rastflow.load(doc.path)
    assert "lag.u" in info.value.cycle and "lag.z" in info.value.cycle
    assert "(u -> z)" in str(info.value)


def test_a_kernel_reading_an_undeclared_input_is_refused(files):
    doc = loop(files, "LyingLag")
    with pytest.raises(CompileError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert "`output_z` kernel" in text and "input `u`" in text and "for `z`" in text


def test_a_group_kernel_may_read_only_what_all_its_outputs_declare(files):
    """``output`` computes ``y`` and ``w``; ``u`` is declared for ``y`` only."""
    doc = loop(files, "GreedyGroupLag", back="w")
    with pytest.raises(CompileError) as info:
        rastflow.load(doc.path)
    text = str(info.value)
    assert "input `u`" in text and "for `w`, which it also computes" in text
    assert "own `output_<port>` kernels" in text


def test_a_declaration_naming_no_such_port_is_refused(files):
    import rftest_kit

    class Typo(rftest_kit.SplitLag):
        type_name = "rftest_typo_lag"
        feedthrough = {"zz": ("u",)}

    rftest_kit.Typo = Typo
    try:
        with pytest.raises(CompileError, match="`feedthrough` names `zz`, which is not an "
                                               "output"):
            rastflow.load(loop(files, "Typo").path)
    finally:
        del rftest_kit.Typo


def test_steady_state_and_linearization_see_the_split_block(files):
    """At rest x = 1/2; perturbing ``lag.u``: A = -2/tau, B = 1/tau, C = 1 - d (z through
    x and through u = 1 - x), D = d."""
    from rastflow.analysis.linear import linearize
    from rastflow.analysis.steady import steady_state

    model = rastflow.load(loop(files).path)
    op = steady_state(model)
    assert op.z[0] == pytest.approx(0.5, abs=1e-10)
    sys = linearize(model, inputs=["lag.u"], outputs=["lag.z", "lag.w"], at=op.z)
    assert float(sys.A[0, 0]) == pytest.approx(-2.0 / TAU)
    assert float(sys.B[0, 0]) == pytest.approx(1.0 / TAU)
    assert np.asarray(sys.C)[:, 0] == pytest.approx([1.0 - D, 2.0])
    assert np.asarray(sys.D)[:, 0] == pytest.approx([D, 0.0])


@pytest.mark.skipif(not numba_available(), reason="compares the numba backend")
def test_numba_computes_the_same_signals(files):
    model = rastflow.load(loop(files).path)
    a = rastflow.simulate(model, backend="python")
    b = rastflow.simulate(model, backend="numba")
    for name in ("lag.y", "lag.z", "lag.w", "fb.y"):
        assert np.array_equal(a[name], b[name]), name


def test_friction_mass_friction_output_beside_its_spring(files):
    """``friction_mass`` gained its friction-force output (it reads ``force``) without the
    spring loop on ``x`` becoming an algebraic loop: slipping it is ``F_c * mode``
    (0.1 m start, moving towards -x: mode -1), stuck at the end it balances the spring,
    ``-k x`` = 1 N at x = -0.01 m (the closed form of test_events)."""
    from test_events import STICK_SLIP

    doc = files.write("ss.yaml", STICK_SLIP)
    r = rastflow.simulate(rastflow.load(doc.path))
    early = r.t < 0.05
    assert np.allclose(r["body.friction"][early], -1.5)
    assert r["body.x"][-1] == pytest.approx(-0.01, abs=1e-6)
    assert r["body.friction"][-1] == pytest.approx(1.0, abs=1e-4)
    assert math.isclose(r["body.friction"][-1], r["restore.y"][-1], rel_tol=1e-9)


def test_check_and_blocks_show_feedthrough_per_output(files):
    from rastflow.cli import main

    doc = loop(files)
    runner = CliRunner()
    res = runner.invoke(main, ["check", doc.path, "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.output)
    lag = next(b for b in info["blocks"] if b["path"] == "lag")
    assert lag["feedthrough_per_output"] == {"y": [], "z": ["u"], "w": []}
    assert info["output_calls"] == ["ref.y", "lag.y,w", "fb.y", "lag.z"]
    text = runner.invoke(main, ["check", doc.path]).output
    assert "y <- none; z <- u; w <- none" in text
    assert "output calls in order: ref.y; lag.y,w; fb.y; lag.z" in text
    res = runner.invoke(main, ["blocks", "friction_mass"])
    assert "feedthrough: x <- none; v <- none; slip <- none; friction <- force" in res.output
