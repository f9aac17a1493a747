"""The sweeps shipped in diagrams/sweeps/: they load, their designs have the runs their
comments say, and a two-point cut of the MIL envelope runs the RA diagram through the
registered Table 1 metric and its table limit, matching single `rastflow run`s."""

from __future__ import annotations

import os

import numpy as np
import pytest

import rastflow
from rastflow.codegen.jit import numba_available
from rastflow.runs.design import design_rows
from rastflow.runs.sweep import run_sweep
from rastflow.runs.sweep_file import load_sweep

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SWEEPS = os.path.join(ROOT, "diagrams", "sweeps")
LBF = 4.4482216152605


def absolute_paths(text: str) -> str:
    """A shipped sweep's text with its relative file names made absolute, so the copy can
    live in a temporary folder."""
    for key in ("diagram", "scenario", "table"):
        for line in text.splitlines():
            head = line.split("#")[0]
            marker = f"{key}: "
            if marker in head:
                ref = head.split(marker, 1)[1].split(",")[0].split("}")[0].strip()
                text = text.replace(f"{marker}{ref}",
                                    f"{marker}{os.path.normpath(os.path.join(SWEEPS, ref))}")
    return text


@pytest.mark.parametrize("name,runs", [("mil_envelope.yaml", 64),
                                       ("friction_tolerance.yaml", 48),
                                       ("winch_servo_k.yaml", 30)])
def test_shipped_sweeps_load_with_their_designs(name, runs):
    spec = load_sweep(os.path.join(SWEEPS, name))
    rows = design_rows(spec)
    assert len(rows) == runs
    assert os.path.isfile(spec.diagram)
    # every row's --set strings load as a diagram would on the command line
    rastflow.load(spec.diagram, list(spec.sets) + list(rows[-1].overrides()), spec.scenario)


@pytest.mark.skipif(not numba_available(), reason="the RA runs take 38 s of model time")
def test_two_points_of_the_mil_envelope_match_single_runs(tmp_path):
    with open(os.path.join(SWEEPS, "mil_envelope.yaml"), encoding="utf-8") as fh:
        text = fh.read()
    text = text.replace("{start: 850 lbf, stop: 4000 lbf, num: 8}", '{values: ["850 lbf"]}')
    text = text.replace("{start: 6 ft/s, stop: 18 ft/s, num: 8}",
                        '{values: ["10 ft/s", "18 ft/s"]}')
    path = str(tmp_path / "two_points.yaml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(absolute_paths(text))
    out = run_sweep(path, out=str(tmp_path / "out"), jobs=1, backend="numba")
    spec = load_sweep(path)
    df = out.table
    assert list(df["status"]) == ["ok", "ok"] and out.how.startswith("parameters set in place")
    # the paper's Table 1 row 1 (850 lbf, 18 ft/s): +-108 lbf, limit +-225 lbf
    dev_lbf = df["deviation"] / LBF
    assert 60 < dev_lbf[1] < 225 and 60 < dev_lbf[0] < 225
    for row in design_rows(spec):
        model = rastflow.load(spec.diagram, list(row.overrides()), spec.scenario)
        single = rastflow.simulate(model, seed=row.seed, backend="numba",
                                   log_signals=["tension"])
        t, f = single.t, single["tension"]
        assert df["tension_max"][row.index] == np.max(f[t >= 25.26 - 1e-12])
    assert os.path.isfile(tmp_path / "out" / "deviation.png")


@pytest.mark.skipif(not numba_available(), reason="the RA runs take 38 s of model time")
def test_tension_points_start_from_their_own_steady_state_as_single_runs_do(tmp_path):
    """tension_set is also the sensing filter's initial state (through the subsystem's
    tension0) and the diagram starts at rest: rows set it in place, each is started from
    its own steady state, and each equals `rastflow run --set ...` bit for bit."""
    with open(os.path.join(SWEEPS, "mil_envelope.yaml"), encoding="utf-8") as fh:
        text = fh.read()
    text = text.replace("{start: 850 lbf, stop: 4000 lbf, num: 8}",
                        '{values: ["850 lbf", "1300 lbf"]}')
    text = text.replace("{start: 6 ft/s, stop: 18 ft/s, num: 8}", '{values: ["10 ft/s"]}')
    path = str(tmp_path / "two_tensions.yaml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(absolute_paths(text))
    out = run_sweep(path, jobs=1, backend="numba")
    assert out.how.startswith("parameters set in place") and "own steady state" in out.how
    df = out.table
    for row in design_rows(load_sweep(path)):
        model = rastflow.load(os.path.join(ROOT, "diagrams", "secondary_control.yaml"),
                              list(row.overrides()),
                              os.path.join(ROOT, "diagrams", "scenarios", "table1_850.yaml"))
        single = rastflow.simulate(model, seed=row.seed, backend="numba",
                                   log_signals=["tension"])
        t, f = single.t, single["tension"]
        assert df["tension_max"][row.index] == np.max(f[t >= 25.26 - 1e-12])
    assert df["tension_max"][1] > df["tension_max"][0] + 400 * LBF
