"""Executors: where the batches of a sweep run (this process, a local pool, or Dask).

An executor calls ``fn(shared, batch)`` for every batch and hands each returned list to
``on_done(batch_index, results)`` in this process as it arrives, in any order. The rules an
implementer keeps (and a caller may rely on):

- ``fn`` is a module-level function (workers import it by name); batches and results pickle.
- ``shared`` (a :class:`~rastflow.model.compiled.CompiledModel`, say) is pickled once here
  and unpickled once per worker process, never once per task.
- An exception raised by ``fn`` propagates from :meth:`Executor.run`; ``fn`` catches the
  errors of single runs itself and returns them as values.
- ``KeyboardInterrupt``, an exception in ``on_done``, or one from ``fn``: what is pending is
  cancelled, the workers of the run are stopped, and the exception is re-raised. Results
  already handed to ``on_done`` stay handed. A Dask executor is closed by an interrupt or
  an ``on_done`` error (it cannot stop a running task otherwise), not by an error of ``fn``.
- :meth:`Executor.close` frees what the executor owns (a ``LocalCluster``), never what it
  was lent (a running Dask scheduler and its workers).

:func:`make_executor` turns the command line's ``--jobs`` and ``--dask`` into one of
:class:`InProcess`, :class:`LocalPool` and :class:`DaskExecutor`. Dask is imported only by
:class:`DaskExecutor`, so rastflow runs without it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import re
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from rastflow.errors import RastflowError
from rastflow.runs.pool import WorkerError, stop_pool
from rastflow.runs.preload import children_deaf_to_ctrl_c as _children_deaf_to_ctrl_c
from rastflow.runs.preload import context as worker_context
from rastflow.runs.preload import environment

BatchFn = Callable[[Any, Any], list]
OnDone = Callable[[int, list], None]

DASK_INSTALL_HINT = "Dask executor needs dask: pip install 'rastflow[dask]'"
_LOCAL = re.compile(r"local:(\d+)")
_TCP = re.compile(r"tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})")


class Executor(Protocol):
    """Runs ``fn(shared, batch)`` for each batch; see the module docstring for the rules."""

    workers: int          # batches that can run at the same time
    name: str             # "in-process" | "local pool" | "dask local:N" | "dask tcp://..."

    def run(self, fn: BatchFn, shared: Any, batches: Sequence[Any], on_done: OnDone) -> None:
        ...

    def close(self) -> None:
        ...


def make_executor(jobs: int | None = None, dask: str | None = None) -> Executor:
    """The executor for ``--jobs`` and ``--dask``.

    ``dask=None``: ``jobs == 1`` runs in this process, otherwise a :class:`LocalPool` of
    ``jobs`` processes (default: one per core). ``dask="local:N"`` starts a local Dask
    cluster of N single-threaded worker processes; ``dask="tcp://host:port"`` connects to a
    running scheduler. ``jobs`` and ``dask`` together are an error: ``local:N`` says N.
    """
    if dask is not None:
        if jobs is not None:
            raise RastflowError("--jobs and --dask cannot be combined; with Dask the workers "
                                "are set by local:N or by the cluster behind tcp://host:port")
        return DaskExecutor(parse_dask_address(dask))
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise RastflowError(f"--jobs must be a whole number of at least 1, not {jobs!r}")
    workers = jobs if jobs is not None else (os.cpu_count() or 1)
    return InProcess() if workers == 1 else LocalPool(workers)


def parse_dask_address(text: str) -> str:
    """Check a ``--dask`` value: ``local:N`` (N >= 1) or ``tcp://host:port``; returned as is."""
    text = text.strip()
    local = _LOCAL.fullmatch(text)
    if local:
        if int(local.group(1)) < 1:
            raise RastflowError(f"--dask {text}: local:N needs at least one worker (N >= 1)")
        return text
    tcp = _TCP.fullmatch(text)
    if tcp:
        if not 1 <= int(tcp.group(2)) <= 65535:
            raise RastflowError(f"--dask {text}: the port must be 1..65535")
        return text
    raise RastflowError(f"--dask {text!r} is neither local:N (N worker processes on this "
                        f"machine) nor tcp://host:port (a running Dask scheduler)")


class InProcess:
    """Every batch in this process, one after another (``--jobs 1``; debugging, profiling)."""

    workers = 1
    name = "in-process"

    def run(self, fn: BatchFn, shared: Any, batches: Sequence[Any], on_done: OnDone) -> None:
        for index, batch in enumerate(batches):
            on_done(index, fn(shared, batch))

    def close(self) -> None:
        pass


# -- local process pool -------------------------------------------------------------------

_SHARED: dict[str, Any] = {}   # in each pool worker: token -> the run's shared object


def _init_pool_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # also when started outside the above


def _warm_worker() -> None:
    """Import what a worker's first run would (see :meth:`LocalPool.start`); a no-op in a
    worker forked from the preloaded forkserver."""
    from rastflow.runs.preload import warm

    warm()


def _call_with_shared(fn: BatchFn, token: str, payload: bytes, batch: Any,
                      env: dict[str, str] | None = None) -> list:
    """A task: ``fn(shared, batch)``, ``shared`` unpickled from ``payload`` the first time
    this worker sees the run's ``token`` (once per worker and run; the previous run's
    object is dropped), the caller's environment ``env`` taken then too."""
    if token not in _SHARED:
        from rastflow.runs.preload import apply_environment

        apply_environment(env)
        _SHARED.clear()
        _SHARED[token] = pickle.loads(payload)
    return fn(_SHARED[token], batch)


class LocalPool:
    """Batches on up to ``workers`` processes of this machine (``spawn``, as ``pool.py``).

    The worker processes start with the first :meth:`run` and serve every later one until
    :meth:`close` (a study of several sweeps, as ``report landing``, starts them once).
    ``shared`` is pickled once per run here; each task carries those bytes and a fresh
    token, and a worker unpickles them the first time it sees the token, once per run.
    An interrupted or failed run stops the workers; the next run starts new ones.
    """

    name = "local pool"      # with the worker count, set in __init__
    #: the workers use this machine's numba cache (a sweep says when they compile)
    shares_cache = True

    def __init__(self, workers: int):
        if workers < 1:
            raise RastflowError(f"a local pool needs at least one worker, not {workers}")
        self.workers = workers
        self.name = f"local pool of {workers} workers"
        self._pool: ProcessPoolExecutor | None = None
        self._warming: list = []

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            # workers start on demand, as tasks are submitted (none idle)
            self._pool = ProcessPoolExecutor(max_workers=self.workers,
                                             mp_context=worker_context(),
                                             initializer=_init_pool_worker)
        return self._pool

    def start(self) -> None:
        """Start the worker processes now and have each import what a run needs (numpy,
        numba, the engine: about 0.7 s on the 2-core development VM, idle; once for
        all workers where they fork from the preloaded forkserver, see
        :mod:`rastflow.runs.preload`), so that this happens while the caller plans, not
        after its first submit."""
        if self._pool is not None:
            return
        pool = self._executor()
        if pool._mp_context.get_start_method() == "forkserver":
            # launch the server (it imports the engine) and return at once: a worker's
            # start waits for that import, so it is left to the first submit
            from rastflow.runs.preload import start_server

            start_server()
        else:
            with _children_deaf_to_ctrl_c():
                self._warming = [pool.submit(_warm_worker) for _ in range(self.workers)]

    def run(self, fn: BatchFn, shared: Any, batches: Sequence[Any], on_done: OnDone) -> None:
        batches = list(batches)
        if not batches:
            return
        _check_module_level(fn)
        token = uuid.uuid4().hex
        payload = pickle.dumps(shared, protocol=pickle.HIGHEST_PROTOCOL)
        pool = self._executor()
        try:
            with _children_deaf_to_ctrl_c():       # submit() starts the worker processes
                env = environment()
                futures = {pool.submit(_call_with_shared, fn, token, payload, batch, env): index
                           for index, batch in enumerate(batches)}
            for future in as_completed(futures):
                index = futures[future]
                try:
                    results = future.result()
                except BrokenProcessPool as exc:
                    raise WorkerError(f"a worker process died while running batch {index} "
                                      f"({exc}); rerun with one worker (--jobs 1, or jobs=1 "
                                      f"from Python) to see why. From a script, start the "
                                      f"sweep under `if __name__ == \"__main__\":` (worker "
                                      f"processes import the script again)") from None
                on_done(index, results)
        except BaseException:
            self._pool = None
            stop_pool(pool)
            raise

    def close(self) -> None:
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.shutdown(wait=True)


def _check_module_level(fn: BatchFn) -> None:
    try:
        pickle.dumps(fn)
    except (pickle.PicklingError, AttributeError, TypeError) as exc:
        raise RastflowError(f"{getattr(fn, '__qualname__', fn)!s} cannot be sent to a worker "
                            f"process ({exc}); the batch function must be a module-level "
                            f"function") from None


# -- Dask ---------------------------------------------------------------------------------

def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise RastflowError(DASK_INSTALL_HINT) from None
    return distributed


def local_versions() -> dict[str, str]:
    """The versions a client and its workers must share: rastflow, dask, distributed and
    Python (major.minor: pickles of functions and code do not cross Python versions)."""
    import dask
    import distributed

    import rastflow

    return {"rastflow": rastflow.__version__, "dask": dask.__version__,
            "distributed": distributed.__version__,
            "python": f"{sys.version_info.major}.{sys.version_info.minor}"}


def check_versions(here: Mapping[str, str],
                   there: Mapping[str, Mapping[str, str | None] | BaseException]) -> None:
    """Raise :class:`RastflowError` when a remote side runs other versions than this client.

    ``there`` maps a side (``"worker tcp://10.0.0.5:4001"``, ``"scheduler tcp://..."``) to
    its versions, or to the exception raised there when they were asked for (a worker
    without rastflow cannot load the question). A side is compared on the packages it
    reports (a scheduler has no need of rastflow); one it lacks is "not installed".
    """
    bad = []
    for side, versions in there.items():
        if isinstance(versions, BaseException):
            bad.append(f"the Dask {side} could not report its versions "
                       f"({type(versions).__name__}: {versions}); is rastflow "
                       f"{here.get('rastflow', '')} installed there?")
            continue
        differ = [pkg for pkg in here if pkg in versions and versions[pkg] != here[pkg]]
        if differ:
            theirs = ", ".join(f"{pkg} {versions[pkg] or 'not installed'}" for pkg in differ)
            ours = ", ".join(f"{pkg} {here[pkg]}" for pkg in differ)
            bad.append(f"the Dask {side} runs {theirs} but this client runs {ours}; "
                       f"install the same versions on both sides")
    if bad:
        more = f" ({len(bad) - 1} other side(s) differ too)" if len(bad) > 1 else ""
        raise RastflowError(bad[0] + more)


def dask_setup(worker: Any) -> None:
    """Preload hook of the workers of an owned ``LocalCluster`` (Dask calls it at start-up,
    in the worker process's main thread): ignore Ctrl-C, which the terminal sends to the
    whole process group. The client handles it and closes the cluster at once; a worker
    that reacted by itself would start a graceful close that waits for its running task,
    racing the client's close (logged errors, a kill after 4 s)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _owned_worker_environment() -> dict[str, str]:
    """The ``os.environ`` a worker of an owned ``LocalCluster`` would have, spawned now:
    this process's environment (which Dask's nannies, living here, gave their
    ``pre-spawn-environ``), and Dask's ``distributed.nanny.environ`` where this process
    sets no value. Only what is read from ``os.environ`` as a run goes: what a process
    reads once as it starts comes, in a forked worker, from the server, as in the pool's
    workers: the BLAS library's thread count (``OMP_NUM_THREADS`` = 1 reaches a spawned
    Dask worker, not a forked one, which runs one BLAS thread per core as the pool's
    workers do; rastflow's matrices are too small for BLAS to thread) and the string hash
    seed (``PYTHONHASHSEED``; the forked workers share the server's, and rastflow's results
    depend on no string hash: the executors give the same tables)."""
    import dask

    env = environment()
    for key, value in (dask.config.get("distributed.nanny.environ") or {}).items():
        if value is not None:
            env.setdefault(key, str(value))
    return env


def _call_in_environment(fn: BatchFn, env: dict[str, str], shared: Any, batch: Any) -> list:
    """A task of an owned Dask cluster: ``fn(shared, batch)`` in ``env``."""
    from rastflow.runs.preload import apply_environment

    apply_environment(env)
    return fn(shared, batch)


@contextlib.contextmanager
def _holding_ctrl_c():
    """Hold a Ctrl-C that arrives inside (the list yielded gets an entry) until the end,
    where the caller acts on it. A LocalCluster interrupted half-built cannot be closed by
    its owner (the constructor never returned it) and made distributed's exit hook print a
    traceback; held, the cluster is built whole (a second or two), then closed."""
    held: list[bool] = []
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        yield held
        return
    previous = signal.signal(signal.SIGINT, lambda *_: held.append(True))
    try:
        yield held
    finally:
        signal.signal(signal.SIGINT, previous)


def _wait_until(condition: Callable[[], bool], timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)


async def _close_nanny_now(dask_worker: Any) -> None:
    # client.run(..., nanny=True) hands the function the nanny as `dask_worker`
    await dask_worker.close(timeout=0.5, reason="rastflow run interrupted")


class DaskExecutor:
    """Batches on a Dask cluster: ``local:N`` (started here, owned, closed by :meth:`close`)
    or ``tcp://host:port`` (a running scheduler: only the client is closed, never it).

    ``shared`` is scattered once per run with ``broadcast=True`` (each worker unpickles it
    once); each batch is one task ``fn(shared_future, batch)``. Versions are compared with
    every worker's (and the scheduler's dask and distributed) on connecting and before
    every run. Give ``dask worker`` one thread per process (``--nthreads 1``): the runs
    are Python code that holds the GIL; and turn its statistical profiler off
    (``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False``), as an owned cluster does: its
    stack sample every 10 ms made each run a third slower. ``workers`` counts worker
    threads.
    """

    def __init__(self, address: str, connect_timeout_s: float = 10.0):
        address = parse_dask_address(address)
        self.name = f"dask {address}"
        #: the workers use this machine's numba cache: an owned LocalCluster's do
        self.shares_cache = address.startswith("local:")
        self._cluster = None
        self._client = None
        if not address.startswith("local:"):
            self._connect(address, connect_timeout_s)
            return
        from rastflow.runs.preload import start_server

        # the workers fork from the pools' forkserver, its engine and distributed imported
        # once (where the platform has one; launched first, so that its imports run beside
        # this process's of distributed): a spawned Dask worker imports distributed, then
        # in its first task the engine, 1.5-1.8 s each on the 2-core development VM, and
        # it closes slower (0.6 s against 0.05 s). (A worker its nanny restarts later, after
        # a crash, is spawned as before: the nanny reads the start method at each start.)
        method = "forkserver" if start_server(dask=True) else "spawn"
        self.workers = int(address.split(":")[1])          # one thread each
        with _holding_ctrl_c() as held:
            self._start_owned(address, method, connect_timeout_s)
        if held:
            self.close()
            raise KeyboardInterrupt

    def _connect(self, address: str, connect_timeout_s: float) -> None:
        distributed = _import_distributed()
        try:
            self._client = distributed.Client(address, timeout=connect_timeout_s)
        except (OSError, TimeoutError) as exc:
            raise RastflowError(f"cannot reach the Dask scheduler at {address} ({exc}); "
                                f"start one with `dask scheduler` or check the "
                                f"address") from None
        try:
            self._ready(address, connect_timeout_s)
        except BaseException:
            self.close()
            raise
        self.workers = max(1, sum(self._client.nthreads().values()))

    def _start_owned(self, address: str, method: str, connect_timeout_s: float) -> None:
        distributed = _import_distributed()
        import dask

        if method == "forkserver":
            # Dask's first forkserver start imports its packages here (numpy, pandas, lz4,
            # ... on its event-loop thread) and replaces the server's preload list with
            # them; the server is running already with what the workers need, so tell Dask
            # its preload is set (a private flag of distributed.utils, where it exists)
            import distributed.utils as dask_utils

            if hasattr(dask_utils, "_forkserver_preload_set"):
                dask_utils._forkserver_preload_set = True
        try:
            # (process-wide settings: the scheduler and nannies live in this process and
            # read them as they start, and each nanny hands its worker a copy)
            with dask.config.set({"distributed.worker.multiprocessing-method": method,
                                  # the workers' statistical profiler samples the running
                                  # task's stack every 10 ms for a dashboard an owned
                                  # cluster does not serve: it made each run 36 % slower
                                  # (sum of the 64 envelope runs 20.8 s against 14.7 s,
                                  # 2-core development VM, load about 1)
                                  "distributed.worker.profile.enabled": False,
                                  # the scheduler's, nannies' and workers' system monitor
                                  # (CPU, memory, disk and network counters for the
                                  # dashboard, every 0.5 s) and event-loop watchdog (every
                                  # 20 ms, for the warnings silenced below): 0.5-1.5 s of
                                  # this process's CPU over a 64-run sweep, on the cores
                                  # the workers run on; the workers' memory limits keep
                                  # their own monitor
                                  "distributed.admin.system-monitor.interval": "10s",
                                  "distributed.admin.tick.interval": "500ms"}):
                self._cluster = self._local_cluster(distributed, dask, address)
            self._client = distributed.Client(self._cluster)
            self._ready(address, connect_timeout_s)
        except BaseException:
            self.close()
            raise

    def _ready(self, address: str, connect_timeout_s: float) -> None:
        try:
            self._client.wait_for_workers(1, timeout=connect_timeout_s)
        except TimeoutError:
            raise RastflowError(f"the Dask scheduler at {address} has no workers after "
                                f"{connect_timeout_s:g} s; start some with `dask worker "
                                f"{address} --nthreads 1`") from None
        self._check_versions()

    @staticmethod
    def _local_cluster(distributed: Any, dask: Any, address: str) -> Any:
        return distributed.LocalCluster(
            n_workers=int(address.split(":")[1]), threads_per_worker=1, processes=True,
            dashboard_address=None,
            # no dashboard, but the scheduler still serves HTTP (health, metrics) on
            # 8787 by default and warns when that is taken (another cluster, a second
            # sweep): a free port instead
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            # an owned cluster is an implementation detail: distributed's warnings
            # ("Event loop was unresponsive" while a run holds the GIL, ...) are noise
            # to a sweep's user; its errors still show
            silence_logs=logging.ERROR,
            # Ctrl-C reaches the workers too (one process group); see dask_setup
            preload=[*dask.config.get("distributed.worker.preload"), __name__])

    def _check_versions(self) -> None:
        client = self._client
        there: dict[str, Any] = {}
        scheduler = client.get_versions()["scheduler"]["packages"]
        there[f"scheduler {client.scheduler.address}"] = {
            pkg: scheduler.get(pkg) for pkg in ("dask", "distributed")}
        for worker, versions in client.run(local_versions, on_error="return").items():
            there[f"worker {worker}"] = versions
        check_versions(local_versions(), there)

    def run(self, fn: BatchFn, shared: Any, batches: Sequence[Any], on_done: OnDone) -> None:
        batches = list(batches)
        if self._client is None:
            raise RastflowError(f"the {self.name} executor is closed")
        if not batches:
            return
        distributed = _import_distributed()
        client = self._client
        futures: dict[Any, int] = {}
        scattered: list[Any] = []     # the scattered `shared`, once it is
        fn_raised = False
        try:
            self._check_versions()
            shared_future = client.scatter(shared, broadcast=True, hash=False)
            scattered.append(shared_future)
            if self._cluster is not None:
                # owned workers (forked from a server started earlier) take this process's
                # environment of now, as spawned ones would; a lent cluster's keep theirs
                env = _owned_worker_environment()
                futures = {client.submit(_call_in_environment, fn, env, shared_future,
                                         batch, pure=False): index
                           for index, batch in enumerate(batches)}
            else:
                futures = {client.submit(fn, shared_future, batch, pure=False): index
                           for index, batch in enumerate(batches)}
            for future in distributed.as_completed(futures):
                index = futures[future]
                try:
                    results = future.result()
                except distributed.KilledWorker as exc:
                    raise WorkerError(f"Dask workers died while running batch {index} "
                                      f"({exc}); rerun with one worker (--jobs 1) to see "
                                      f"why") from None
                except Exception:
                    fn_raised = True
                    raise
                on_done(index, results)
        except BaseException:
            # Pending tasks never start. After an error raised by fn the executor stays
            # usable for the caller's next run; on Ctrl-C or an error in on_done it is closed
            # (a lent cluster finishes a running task, its result dropped).
            client.cancel([*futures, *scattered], force=True)
            if not fn_raised:
                self._abort([future.key for future in scattered])
            raise
        finally:
            futures.clear()       # release the batch futures and `shared` on the workers
            scattered.clear()

    def _abort(self, cancelled_data: list[str]) -> None:
        """Close at once, after a cancel.

        A running task cannot be interrupted in its thread, and a plain close of an owned
        cluster would wait for it (its nannies kill the workers after 4 s). So each nanny is
        closed with a short grace instead, which kills its worker process if the task holds
        it. First the scheduler must have forgotten the cancelled scattered data (a few
        milliseconds), or removing the workers logs an error that it was lost.
        """
        cluster = self._cluster
        if cluster is not None and self._client is not None:
            tasks = cluster.scheduler.tasks             # the owned scheduler runs here
            _wait_until(lambda: not any(key in tasks for key in cancelled_data))
            with contextlib.suppress(Exception):        # a nanny already gone is fine
                self._client.run(_close_nanny_now, nanny=True, wait=False)
            _wait_until(lambda: all(nanny.status.name == "closed"
                                    for nanny in list(cluster.workers.values())))
        self.close()

    def close(self) -> None:
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
