"""Compile the variable-step loops in a second process while this one compiles the model.

A numba run on an installation that has never run that solver compiles two things, one
after the other and each on one core: the diagram's own functions and the shared loop of
:mod:`rastflow.codegen.segments` (the README main job on the 2-core development VM: 14 s
and 24 s). The loop does not depend on the diagram, so when numba's cache has no machine
code for it yet, :func:`start` launches ``python -m rastflow.codegen.aside METHOD``: it runs
a one-block diagram with that method (a real run, so the loop is compiled for exactly the
types every run passes) and so writes the loop into the same cache, while this process
compiles the model. :meth:`Aside.wait`, called just before this process first calls the
loop, waits for it; the loop is then loaded from the cache instead of compiled.

Nothing depends on it: if the second process fails or is turned off
(``RASTFLOW_COMPILE_ASIDE=0``), this process compiles the loop itself, as before. The
second process gets Ctrl-C with this one (the same process group) and is ended with the
run in any case; it writes only numba's cache and rastflow's, as any run does.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

#: the environment variable that turns the second process off ("0")
SWITCH = "RASTFLOW_COMPILE_ASIDE"

#: the smallest diagram that reaches the compiled variable-step loop
_DIAGRAM = """\
version: 1
name: aside
blocks:
  - {id: lag, type: first_order_lag, params: {tau: 0.1 s}}
  - {id: one, type: constant, params: {value: 1, unit: "1"}}
connections:
  - {from: one.y, to: lag.u}
simulation: {t_end: 0.01 s}
"""


def _loop(method: str):
    from rastflow.codegen import segments

    return segments.dopri5_segment if method == "dopri5" else segments.rosenbrock_segment


def loop_cached(method: str) -> bool:
    """Whether numba's cache holds machine code of ``method``'s loop for its current source
    (an unreadable cache counts as holding it: then nothing is started)."""
    try:
        return bool(_loop(method)._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba's cache internals; never start a process then
        return True


class Aside:
    """The second process compiling ``method``'s loop; :meth:`wait` or :meth:`stop` it."""

    def __init__(self, method: str, process: subprocess.Popen):
        self.method = method
        self.process = process
        self.started = time.perf_counter()

    def wait(self) -> float:
        """Wait for the loop to be in the cache; the seconds the second process spent
        compiling it (0.0 if it failed: this process then compiles the loop itself)."""
        try:
            out, _err = self.process.communicate()
        except BaseException:
            self.stop()
            raise
        if self.process.returncode != 0:
            return 0.0
        try:
            return float(json.loads(out.strip().splitlines()[-1])["loops"])
        except (ValueError, KeyError, IndexError, TypeError):
            return 0.0

    def stop(self) -> None:
        """End the second process if it still runs (a failed or interrupted run)."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        for pipe in (self.process.stdout, self.process.stderr):
            if pipe is not None:
                pipe.close()


def start(method: str) -> Aside | None:
    """Launch the second process for ``method`` ("dopri5" or "ros34pw2") if its loop is not
    cached, else None (also when turned off)."""
    if os.environ.get(SWITCH, "1").strip() == "0" or loop_cached(method):
        return None
    env = dict(os.environ, **{SWITCH: "0"})     # its own run starts no third process
    try:
        process = subprocess.Popen([sys.executable, "-m", "rastflow.codegen.aside", method],
                                   stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, env=env, text=True)
    except OSError:
        return None
    return Aside(method, process)


def main(argv: list[str]) -> int:
    """``python -m rastflow.codegen.aside METHOD``: compile ``METHOD``'s loop into numba's
    cache by running :data:`_DIAGRAM` with it; prints :func:`jit.compile_seconds` as JSON."""
    import rastflow
    from rastflow.codegen.jit import compile_seconds

    solver = {"ros34pw2": "rosenbrock"}.get(argv[0], argv[0])
    with tempfile.TemporaryDirectory(prefix="rastflow-aside-") as folder:
        path = os.path.join(folder, "aside.yaml")
        with open(path, "w", encoding="utf-8") as out:
            out.write(_DIAGRAM)
        rastflow.simulate(rastflow.load(path), solver=solver, backend="numba")
    print(json.dumps(compile_seconds()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
