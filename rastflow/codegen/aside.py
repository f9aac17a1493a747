"""Compile the variable-step loops in a second process while this one compiles the model.

A numba run on an installation that has never run that solver compiles two things, one
after the other and each on one core: the diagram's own functions and the shared loop of
:mod:`rastflow.codegen.segments` (the README main job on the 2-core development VM: 13 s
and 23 s). The loop does not depend on the diagram, so when numba's cache has no machine
code for it yet, :func:`start` launches ``python -m rastflow.cli.compile_loop METHOD``: it
runs a one-block diagram with that method (a real run, so the loop is compiled for exactly
the types every run passes) and so writes the loop into the same cache, while this process
compiles the model. :meth:`Aside.wait`, called just before this process first calls the
loop, waits for it; the loop is then loaded from the cache instead of compiled.

Nothing depends on it: if the second process fails, takes longer than
:data:`TIMEOUT_S`, or is turned off (``RASTFLOW_COMPILE_ASIDE=0``), this process compiles
the loop itself, as before. A pool or Dask worker starts none (its parent's run, or the
first worker's, fills the cache; N workers would start N more compiling processes). The
second process ends when this one closes its stdin: :meth:`Aside.stop` does, and so does
the operating system when this process dies, however it dies. It writes only numba's
cache and rastflow's, as any run does. numba does not lock its cache index, but the two
processes only ever save the same entries (the loop and its helpers, for the same types),
so whichever writes last writes the same bytes.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys

#: the environment variable that turns the second process off ("0")
SWITCH = "RASTFLOW_COMPILE_ASIDE"
#: the module the second process runs
CHILD = "rastflow.cli.compile_loop"
#: how long a run waits for the second process before compiling the loop itself
TIMEOUT_S = 600.0


def loop(method: str):
    """The compiled loop of ``method`` ("dopri5", else the Rosenbrock-W "ros34pw2")."""
    from rastflow.codegen import segments

    return segments.dopri5_segment if method == "dopri5" else segments.rosenbrock_segment


def loop_cached(method: str) -> bool:
    """Whether ``method``'s loop is compiled in this process or numba's cache holds its
    machine code for the current source (an unreadable cache counts as holding it: then
    nothing is started)."""
    try:
        fn = loop(method)
        return bool(fn.signatures) or bool(fn._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba's cache internals; never start a process then
        return True


class Aside:
    """The second process compiling ``method``'s loop; :meth:`wait` for it or
    :meth:`stop` it."""

    def __init__(self, method: str, process: subprocess.Popen):
        self.method = method
        self.process = process

    def running(self) -> bool:
        """Whether the second process is still compiling (a run that calls :meth:`wait`
        now waits for it)."""
        return self.process.poll() is None

    def wait(self, timeout: float = TIMEOUT_S) -> float:
        """Wait for the loop to be in the cache; the seconds the second process spent
        compiling it (0.0 if it failed or timed out: this process then compiles the loop
        itself)."""
        try:
            code = self.process.wait(timeout)
            out = self.process.stdout.read() if code == 0 else ""
        except subprocess.TimeoutExpired:
            self.stop()
            return 0.0
        except BaseException:
            self.stop()
            raise
        self.stop()
        try:
            return float(json.loads(out.strip().splitlines()[-1])["loops"])
        except (ValueError, KeyError, IndexError, TypeError):
            return 0.0

    def stop(self) -> None:
        """End the second process if it still runs (a failed or interrupted run, a
        timeout): its stdin closed, then SIGTERM, then SIGKILL."""
        if self.process.stdin is not None and not self.process.stdin.closed:
            self.process.stdin.close()              # the second process exits on EOF
        if self.process.poll() is None:
            try:
                self.process.wait(2.0)
            except subprocess.TimeoutExpired:
                self.process.terminate()
                try:
                    self.process.wait(5.0)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()


def start(method: str) -> Aside | None:
    """Launch the second process for ``method`` ("dopri5" or "ros34pw2") if its loop is not
    compiled yet, else None (also when turned off, and in a pool or Dask worker)."""
    if (os.environ.get(SWITCH, "1").strip() == "0"
            or multiprocessing.parent_process() is not None or loop_cached(method)):
        return None
    env = dict(os.environ, **{SWITCH: "0"})     # its own run starts no third process
    try:
        process = subprocess.Popen([sys.executable, "-m", CHILD, method],
                                   stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                   stderr=subprocess.DEVNULL, env=env, text=True)
    except OSError:
        return None
    return Aside(method, process)
