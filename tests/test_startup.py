"""Start-up: a command imports only what it needs (issue 14). Timings are the benchmarks'
(benchmarks/bench_startup.py); these tests check what is imported, which is what decides
them, and the `auto` backend's choice for small runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import rastflow
from rastflow.engine.evaluator import AUTO_PYTHON_WORK, resolve_backend

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MSD = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")


def _modules_after(code: str, tmp_path) -> set[str]:
    env = {k: v for k, v in os.environ.items() if k != "RASTFLOW_BACKEND"}
    env["RASTFLOW_CACHE"] = str(tmp_path / "cache")
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps(sorted(m for m in sys.modules)))")
    done = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                          text=True, check=True, cwd=str(tmp_path))
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


def test_a_fixed_step_solver_loads_no_scipy(tmp_path):
    mods = _modules_after("from rastflow.solvers import get_solver, SOLVERS\n"
                          "get_solver('rk4'); sorted(SOLVERS)", tmp_path)
    assert "rastflow.solvers.base" in mods
    assert not {"scipy.integrate", "scipy.linalg", "rastflow.solvers.implicit",
                "rastflow.solvers.scipy_ivp"} & mods


def test_a_small_run_imports_neither_numba_nor_matplotlib_nor_scipy_solvers(tmp_path):
    # nor networkx (0.18-0.22 s): the compile orders the blocks with graphlib
    code = ("import sys\nfrom rastflow.cli import main\n"
            f"sys.argv = ['rastflow', 'run', {MSD!r}, '-o', 'msd.mcap', '-q']\n"
            "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n")
    mods = _modules_after(code, tmp_path)
    assert (tmp_path / "msd.mcap").stat().st_size > 0
    assert not {"numba", "matplotlib", "scipy.integrate", "scipy.linalg", "scipy.optimize",
                "networkx"} & mods


def test_auto_keeps_a_small_fixed_step_run_on_python(monkeypatch):
    monkeypatch.delenv("RASTFLOW_BACKEND", raising=False)
    model = rastflow.load(MSD)
    small = 0.5 * AUTO_PYTHON_WORK / len(model.blocks)
    assert resolve_backend(model, "auto", small) == "python"
    assert resolve_backend(model, "numba", small) == "numba"   # asked for, it is kept
    from rastflow.codegen.jit import numba_available

    expected = "numba" if numba_available() else "python"
    assert resolve_backend(model, "auto", 2.0 * AUTO_PYTHON_WORK / len(model.blocks)) \
        == expected
    assert resolve_backend(model, "auto") == expected           # variable-step: no count


def test_the_summary_says_which_backend_auto_chose(tmp_path, monkeypatch):
    monkeypatch.delenv("RASTFLOW_BACKEND", raising=False)
    from click.testing import CliRunner

    from rastflow.cli import main

    result = CliRunner().invoke(main, ["run", MSD, "-o", str(tmp_path / "m.mcap"), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output[result.output.index("{"):])
    assert summary["backend"] == "python"


@pytest.mark.parametrize("name", ["rk4", "rosenbrock", "lsoda", "dopri5"])
def test_every_solver_name_still_resolves(name):
    from rastflow.solvers import SOLVERS, get_solver

    assert name in SOLVERS
    assert get_solver(name).__class__ is SOLVERS[name]


def test_a_steady_start_near_rest_needs_no_scipy_optimize(tmp_path):
    # the RA diagram's rest: the pseudo-transient walk and plain Newton reach it, MINPACK
    # (scipy.optimize, half a second of imports) stays a fallback
    ra = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
    mods = _modules_after(f"import rastflow\nrastflow.load({ra!r})", tmp_path)
    assert "rastflow.analysis.steady" in mods
    assert not {"scipy.optimize", "scipy.linalg"} & mods


def test_a_batch_variant_runs_the_backend_a_single_run_would(monkeypatch):
    # auto keeps the small mass-spring-damper on python in a single run; the batch path must
    # choose alike, so a sweep row and `rastflow run` of it agree bit for bit
    monkeypatch.delenv("RASTFLOW_BACKEND", raising=False)
    from rastflow.engine.batch import batch_path_reason
    from rastflow.engine.runner import RunOptions

    model = rastflow.load(MSD, overrides=["simulation.t_end=1 s"])
    assert batch_path_reason(model, RunOptions.from_model(model)) is not None
    batch = rastflow.simulate_batch(model, {"k": [80.0, 120.0]})
    single = rastflow.simulate(rastflow.with_params(model, {"k": 120.0}))
    assert batch["mass.x"][1].tobytes() == single["mass.x"].tobytes()
