"""What a worker process needs before its first run, imported once per pool.

Where the platform has the ``forkserver`` start method (Linux, macOS), the pools start one
server process that imports this module, and fork their workers from it: a worker then
starts in milliseconds with numpy, numba and the engine loaded, where a ``spawn``
worker spends about 0.7 s importing them (2-core development VM, idle), once per worker. The
server is a fresh interpreter that imports only this (no compiled model, no thread but those
of the BLAS library; matplotlib or Dask's ``distributed`` only for the commands whose
workers use them, see :func:`start_server`), so a forked worker holds no state a spawned one
would not. The workers of a Dask ``LocalCluster`` that rastflow owns fork from the same
server (Dask's ``forkserver`` start method). Elsewhere (Windows) each spawned worker calls
:func:`warm` itself.

The environment: a forked worker starts with the server's, taken when the server started
(the first pool of the process), not the caller's of now. So every pool hands its workers
the caller's environment with their work (:func:`environment`, applied by
:func:`apply_environment`), as a spawned worker would have it; and a change to the
variables read when numba is imported (``NUMBA_*``), which no later assignment reaches,
makes that pool spawn its workers instead.

Set ``RASTFLOW_START_METHOD=spawn`` to spawn every worker anyway.
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing
import os
import signal
import threading
from collections.abc import Iterator

#: what the forkserver imports: the engine (:func:`warm`); and, for commands that draw,
#: matplotlib
PRELOAD = "rastflow.runs._server_preload"
PLOTS_PRELOAD = "rastflow.runs._server_plots"
#: and for the workers of an owned Dask cluster
DASK_PRELOAD = "distributed"

#: (not scipy.linalg and scipy.optimize, 0.3-0.4 s of the server's 1.0-1.4 s: a worker on
#: the numba backend needs neither, and the others import them on first use, beside each
#: other, where the server's import held every worker back)
MODULES = ("numpy", "rastflow.engine.runner", "rastflow.runs.worker",
           "rastflow.analysis.steady", "numba", "rastflow.codegen.jit")


def warm() -> None:
    """Import :data:`MODULES` and the block library (0.1 s that each worker's first
    diagram would otherwise pay). numba's compiler registries are not loaded (0.23 s of
    the server's start): a worker loads its models from numba's cache without them
    (:mod:`rastflow.codegen.cached`), and one that compiles loads them with the compile."""
    for name in MODULES:
        try:
            importlib.import_module(name)
        except ImportError:          # numba is optional
            pass
    from rastflow.registry import preload

    preload()


#: the NUMBA_* variables the forkserver started with (None: not started by a pool here)
_SERVER_NUMBA: dict[str, str] | None = None


def _numba_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k.startswith("NUMBA_")}


def start_method() -> str:
    """``forkserver`` where the platform has it, else ``spawn`` (see the module docstring)."""
    wanted = os.environ.get("RASTFLOW_START_METHOD", "").strip()
    methods = multiprocessing.get_all_start_methods()
    if wanted in ("spawn", "forkserver") and wanted in methods:
        return wanted
    if "forkserver" not in methods:
        return "spawn"
    if _SERVER_NUMBA is not None and _numba_env() != _SERVER_NUMBA:
        return "spawn"          # numba in the server was imported under other settings
    return "forkserver"


@contextlib.contextmanager
def children_deaf_to_ctrl_c() -> Iterator[None]:
    """Start processes that ignore Ctrl-C from birth.

    The terminal sends Ctrl-C to the whole process group; the parent handles it and stops
    the workers, which would otherwise each print a KeyboardInterrupt traceback, also from
    the middle of their start-up. An ignored signal stays ignored across fork and exec, and
    Python leaves SIGINT alone when it starts ignored; so it is ignored here while the
    processes are started (milliseconds), then the parent's handler is put back.
    """
    if threading.current_thread() is not threading.main_thread():
        yield                       # signal handlers belong to the main thread
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def start_server(plots: bool = False, dask: bool = False) -> bool:
    """Launch the forkserver now, if the pools will use one, and return at once: its import
    of the engine (0.7 s on the 2-core development VM, idle) then runs beside the caller's
    own imports and planning. ``plots``: the server also loads matplotlib and its font
    (:mod:`rastflow.runs._server_plots`), for commands whose workers draw figures (the
    reports, compare); ``dask``: it also imports ``distributed``, for the workers of an
    owned Dask ``LocalCluster`` (see :class:`rastflow.runs.executors.DaskExecutor`). A
    server already running keeps what it loaded (a worker imports the rest itself). The
    server ignores Ctrl-C from birth (the parent stops the workers). True if a server is
    (now) running; with ``dask`` and no Dask installed none is started (the caller's
    import of it fails with the install hint)."""
    ctx = context()
    if ctx.get_start_method() != "forkserver":
        return False
    if dask:
        import importlib.util

        if importlib.util.find_spec("distributed") is None:
            return False
    import multiprocessing.forkserver

    if plots or dask:
        ctx.set_forkserver_preload([PRELOAD] + [PLOTS_PRELOAD] * plots
                                   + [DASK_PRELOAD] * dask)

    with children_deaf_to_ctrl_c():
        multiprocessing.forkserver.ensure_running()
    return True


def environment() -> dict[str, str]:
    """The caller's environment, for :func:`apply_environment` in a worker."""
    return dict(os.environ)


def apply_environment(env: dict[str, str] | None) -> None:
    """In a worker: take the caller's environment (see the module docstring)."""
    if env is not None and env != os.environ:
        os.environ.clear()
        os.environ.update(env)


def context():
    """The multiprocessing context the pools start their workers with; a forkserver's
    server imports :mod:`rastflow.runs._server_preload`, which calls :func:`warm`."""
    global _SERVER_NUMBA
    method = start_method()
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload([PRELOAD])
        if _SERVER_NUMBA is None:
            _SERVER_NUMBA = _numba_env()
    return ctx
