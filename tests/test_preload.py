"""The pools' forkserver (rastflow.runs.preload): workers fork with the engine imported;
commands that draw (report, compare) also have matplotlib preloaded there, so no worker
pays its import; other commands' workers do not carry it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from rastflow.runs.preload import start_method

HERE = os.path.dirname(os.path.abspath(__file__))

SCRIPT = textwrap.dedent("""
    import sys
    from rastflow.runs.preload import start_server
    from rastflow.runs.pool import run_jobs
    import rftest_kit
    print(start_server(plots={plots}))
    names = ("matplotlib.figure", "matplotlib.backends.backend_agg", "rastflow.engine.runner")
    print(run_jobs(rftest_kit.loaded_modules, [names, names], max_workers=2)[0])
""")


@pytest.mark.skipif(start_method() != "forkserver", reason="the forkserver start method")
@pytest.mark.parametrize("plots", [True, False])
def test_workers_of_drawing_commands_fork_with_matplotlib_loaded(plots):
    env = dict(os.environ, PYTHONPATH=HERE + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", SCRIPT.format(plots=plots)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    started, loaded = out.stdout.strip().splitlines()[-2:]
    assert started == "True"
    assert "rastflow.engine.runner" in loaded
    assert ("matplotlib.figure" in loaded) is plots
    assert ("matplotlib.backends.backend_agg" in loaded) is plots
