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
    names = ("matplotlib.figure", "matplotlib.backends.backend_agg", "rastflow.engine.runner",
             "rastflow.blocks.pump", "rastflow.controllers.tension", "scipy.optimize",
             "scipy.linalg")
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
    # the block library too, so a worker's first diagram does not import it (0.1 s)
    assert "rastflow.blocks.pump" in loaded and "rastflow.controllers.tension" in loaded
    assert ("matplotlib.figure" in loaded) is plots
    assert ("matplotlib.backends.backend_agg" in loaded) is plots
    # nor scipy's solvers, which a numba-backend worker does not use (0.3-0.4 s of the
    # server's start, that every worker waited for)
    assert "scipy.optimize" not in loaded and "scipy.linalg" not in loaded


def test_a_plugin_that_fails_in_the_preload_is_reported_by_the_lookup(monkeypatch):
    """The server's preload of the block library swallows a failing plugin, and leaves
    the registry to load again: the lookup that needs it then raises the error naming
    it, as without the preload."""
    from types import SimpleNamespace

    from rastflow import registry
    from rastflow.errors import RegistryError

    def broken():
        raise ImportError("no module named shiny")

    fake = SimpleNamespace(name="shiny", value="shiny.blocks", load=broken)
    group = registry.PluginGroup("rastflow.blocks", "block", RegistryError)
    monkeypatch.setattr(registry, "_PLUGINS", group)
    monkeypatch.setattr(registry, "entry_points", lambda group: [fake])
    assert registry.preload() is False
    with pytest.raises(RegistryError, match="plugin `shiny` .* failed to import"):
        registry.lookup("pump_not_loaded")
