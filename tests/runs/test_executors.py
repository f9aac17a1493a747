"""The executors of rastflow.runs.executors: same results everywhere, the shared object
delivered once per worker, errors and Ctrl-C, and the ``--dask`` and version checks.

One Dask ``LocalCluster`` (two single-threaded worker processes) serves the whole module;
starting one costs a couple of seconds.
"""

from __future__ import annotations

import collections
import multiprocessing
import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

from rastflow.errors import RastflowError
from rastflow.runs.executors import (
    DaskExecutor,
    InProcess,
    LocalPool,
    check_versions,
    local_versions,
    make_executor,
    parse_dask_address,
)
from rastflow.runs.pool import WorkerError

HERE = os.path.dirname(os.path.abspath(__file__))
if HERE not in sys.path:          # pytest's default import mode puts it there already
    sys.path.insert(0, HERE)

import _exec_jobs as jobs  # noqa: E402 - needs the path above

BATCHES = [[0, 1], [2, 3], [4], [5, 6, 7], [8], [9, 10]]


@pytest.fixture(scope="module")
def dask_local2():
    executor = DaskExecutor("local:2")
    yield executor
    executor.close()


@pytest.fixture(params=["in-process", "local pool", "dask"])
def executor(request):
    if request.param == "in-process":
        return InProcess()
    if request.param == "local pool":
        return LocalPool(2)
    return request.getfixturevalue("dask_local2")


def run_collecting(executor, fn, shared, batches) -> dict[int, list]:
    done: dict[int, list] = {}

    def on_done(index, results):
        assert index not in done, f"batch {index} reported twice"
        done[index] = results

    executor.run(fn, shared, batches, on_done)
    return done


def test_every_executor_gives_the_same_results_for_every_batch(executor, tmp_path):
    shared = jobs.CountedShared(str(tmp_path / "unpickled.txt"), offset=100)
    done = run_collecting(executor, jobs.square_plus_offset, shared, BATCHES)
    # on_done ran once for every batch (any order), each with fn's values for that batch
    assert done == {i: [x * x + 100 for x in batch] for i, batch in enumerate(BATCHES)}


def test_no_batches_is_no_work(executor, tmp_path):
    shared = jobs.CountedShared(str(tmp_path / "unpickled.txt"))
    assert run_collecting(executor, jobs.square_plus_offset, shared, []) == {}


@pytest.mark.parametrize("kind", ["local pool", "dask"])
def test_shared_object_is_unpickled_once_per_worker(kind, request, tmp_path):
    executor = LocalPool(2) if kind == "local pool" else request.getfixturevalue("dask_local2")
    log = str(tmp_path / "unpickled.txt")
    batches = [[i] for i in range(10)]
    done = run_collecting(executor, jobs.pid_of_each, jobs.CountedShared(log), batches)

    unpickled = collections.Counter(jobs.unpickled_in(log))
    ran_in = {pid for results in done.values() for pid in results}
    assert os.getpid() not in unpickled          # this process only pickles it
    assert set(unpickled.values()) == {1}        # once per process, not once per task
    assert len(unpickled) <= 2                   # two workers
    assert ran_in <= set(unpickled)              # every worker that ran a batch had it


def test_a_local_pool_keeps_its_workers_across_runs_until_closed(tmp_path):
    """A study of several sweeps (report landing) starts the workers once; each run's
    shared object still reaches each worker once, and a run after a failed one starts
    new workers."""
    pool = LocalPool(2)
    try:
        logs = [str(tmp_path / f"run{k}.txt") for k in range(2)]
        ran = []
        for k, log in enumerate(logs):
            done = run_collecting(pool, jobs.pid_of_each, jobs.CountedShared(log, k),
                                  [[i] for i in range(6)])
            ran.append({pid for results in done.values() for pid in results})
            assert set(collections.Counter(jobs.unpickled_in(log)).values()) == {1}
        assert ran[0] & ran[1]          # the same worker processes served both runs
        done = run_collecting(pool, jobs.square_plus_offset,
                              jobs.CountedShared(str(tmp_path / "third.txt"), 5), [[2], [3]])
        assert done == {0: [9], 1: [14]}                      # the third run's own object
        with pytest.raises(ValueError):
            run_collecting(pool, jobs.fail_on_three, jobs.CountedShared(logs[0]), [[3]])
        done = run_collecting(pool, jobs.square_plus_offset,
                              jobs.CountedShared(str(tmp_path / "after.txt"), 1), [[1]])
        assert done == {0: [2]}
    finally:
        pool.close()
    assert pool._pool is None


def test_in_process_uses_the_object_itself(tmp_path):
    log = str(tmp_path / "unpickled.txt")
    done = run_collecting(InProcess(), jobs.pid_of_each, jobs.CountedShared(log), [[1], [2]])
    assert done == {0: [os.getpid()], 1: [os.getpid()]}
    assert jobs.unpickled_in(log) == []


def test_an_exception_in_fn_propagates(executor, tmp_path):
    shared = jobs.CountedShared(str(tmp_path / "unpickled.txt"))
    with pytest.raises(ValueError, match="job 3 failed"):
        run_collecting(executor, jobs.fail_on_three, shared, BATCHES)
    # and the executor is still usable for the next run (Dask keeps its cluster)
    assert run_collecting(executor, jobs.fail_on_three, shared, [[1], [2]]) == {0: [1], 1: [2]}


def test_a_dying_pool_worker_is_a_worker_error(tmp_path):
    shared = jobs.CountedShared(str(tmp_path / "unpickled.txt"))
    with pytest.raises(WorkerError, match="worker process died while running batch"):
        run_collecting(LocalPool(2), jobs.die_on_three, shared, BATCHES)


def test_a_lambda_cannot_go_to_a_pool(tmp_path):
    shared = jobs.CountedShared(str(tmp_path / "unpickled.txt"))
    with pytest.raises(RastflowError, match="must be a module-level function"):
        LocalPool(2).run(lambda s, b: b, shared, [[1]], lambda i, r: None)


def interrupt_after_first(executor, shared) -> tuple[list, float]:
    """Batch 0 is quick, the others sleep 5 s; on_done raises KeyboardInterrupt at the first
    result. Returns what on_done received and the seconds until the interrupt came out."""
    received = []

    def on_done(index, results):
        received.append((index, results))
        raise KeyboardInterrupt

    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        executor.run(jobs.sleep_seconds, shared, [[0.0], [5.0], [5.0], [5.0]], on_done)
    return received, time.monotonic() - start


def test_ctrl_c_in_a_pool_stops_its_workers_at_once(tmp_path):
    log = str(tmp_path / "unpickled.txt")
    before = {child.pid for child in multiprocessing.active_children()}   # a Dask cluster's
    managers = set(pool_manager_threads())
    received, seconds = interrupt_after_first(LocalPool(2), jobs.CountedShared(log))
    assert received == [(0, [0.0])]              # what was delivered stays delivered
    # not waiting for the 5 s batches: two spawned workers start in well under 4 s here
    assert seconds < 4.0
    assert jobs.unpickled_in(log)                # a worker ran, and ...
    # ... the pool's processes have ended. active_children() reaps those it can; with a
    # Dask cluster in this process one may already be reaped yet still listed, so a
    # listed child is checked for itself
    left = {child.pid for child in multiprocessing.active_children()} - before
    assert not [pid for pid in left if process_alive(pid)]
    # and the pool's manager thread has ended too: left running at the interpreter's exit it
    # can close its wake-up pipe while the exit hook writes to it ("Exception ignored ... Bad
    # file descriptor" on stderr after a Ctrl-C; shutdown() forgets the thread, so it must be
    # taken before)
    assert set(pool_manager_threads()) <= managers


def test_ctrl_c_in_run_jobs_stops_its_workers_at_once():
    """The reports' pool (run_jobs) stops the same way: the 30 s jobs are not waited for."""
    from rastflow.runs.pool import run_jobs

    before = {child.pid for child in multiprocessing.active_children()}
    managers = set(pool_manager_threads())

    def on_progress(index, fraction):
        if index == 0 and fraction == 1.0:
            raise KeyboardInterrupt

    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        run_jobs(jobs.sleep_job, [0.0, 30.0, 30.0], max_workers=2, on_progress=on_progress)
    assert time.monotonic() - start < 10.0
    left = {child.pid for child in multiprocessing.active_children()} - before
    assert not [pid for pid in left if process_alive(pid)]
    assert set(pool_manager_threads()) <= managers


def pool_manager_threads() -> list:
    import threading
    from concurrent.futures.process import _ExecutorManagerThread

    return [thread for thread in threading.enumerate()
            if isinstance(thread, _ExecutorManagerThread) and thread.is_alive()]


def process_alive(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def test_ctrl_c_on_dask_shuts_the_owned_cluster_down(tmp_path):
    shared = jobs.CountedShared(str(tmp_path / "unpickled.txt"))
    before = {child.pid for child in multiprocessing.active_children()}
    executor = DaskExecutor("local:1")
    started = {child.pid for child in multiprocessing.active_children()} - before
    assert len(started) == 1                     # its worker process
    received, seconds = interrupt_after_first(executor, shared)
    assert received == [(0, [0.0])]
    # the cluster was up before the clock started; closing it killed the busy worker
    # after the 0.5 s grace given to its nanny, not after the 5 s batch
    assert seconds < 3.0
    assert not [pid for pid in started if process_alive(pid)]
    with pytest.raises(RastflowError, match="is closed"):
        executor.run(jobs.sleep_seconds, shared, [[0.0]], lambda i, r: None)


def test_make_executor_picks_by_jobs():
    assert isinstance(make_executor(jobs=1), InProcess)
    pool = make_executor(jobs=3)
    assert isinstance(pool, LocalPool) and pool.workers == 3
    assert pool.name == "local pool of 3 workers"
    default = make_executor()
    assert default.workers == (os.cpu_count() or 1)


@pytest.mark.parametrize("jobs_value", [0, -2, 1.5, True])
def test_bad_jobs_is_an_error(jobs_value):
    with pytest.raises(RastflowError, match="--jobs must be a whole number of at least 1"):
        make_executor(jobs=jobs_value)


def test_jobs_and_dask_together_is_an_error():
    with pytest.raises(RastflowError, match="cannot be combined"):
        make_executor(jobs=2, dask="local:2")


@pytest.mark.parametrize("good", ["local:1", "local:16", "tcp://127.0.0.1:8786",
                                  "tcp://scheduler.lab-3.example:8786", "tcp://[::1]:8786"])
def test_good_dask_addresses_pass(good):
    assert parse_dask_address(good) == good


@pytest.mark.parametrize("bad, says", [
    ("local:0", "at least one worker"),
    ("local:", "neither local:N"),
    ("local:two", "neither local:N"),
    ("local", "neither local:N"),
    ("tcp://127.0.0.1", "neither local:N"),
    ("tcp://:8786", "neither local:N"),
    ("http://127.0.0.1:8786", "neither local:N"),
    ("127.0.0.1:8786", "neither local:N"),
    ("tcp://127.0.0.1:99999", "port must be 1..65535"),
    ("tcp://127.0.0.1:0", "port must be 1..65535"),
    ("", "neither local:N"),
])
def test_bad_dask_addresses_are_one_line_errors(bad, says):
    with pytest.raises(RastflowError, match=says) as caught:
        make_executor(dask=bad)
    assert "\n" not in str(caught.value)
    assert f"--dask {bad}".strip() in str(caught.value).replace("'", "")


def test_missing_dask_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)    # import distributed fails
    with pytest.raises(RastflowError, match=r"pip install 'rastflow\[dask\]'"):
        make_executor(dask="local:2")


HERE_VERSIONS = {"rastflow": "0.1.0", "dask": "2026.11.0", "distributed": "2026.11.0",
                 "python": "3.11"}


def test_equal_versions_pass():
    scheduler = {"dask": "2026.11.0", "distributed": "2026.11.0"}     # no rastflow there
    check_versions(HERE_VERSIONS, {"scheduler tcp://10.0.0.1:8786": scheduler,
                                   "worker tcp://10.0.0.2:4001": dict(HERE_VERSIONS)})


def test_a_worker_with_another_rastflow_is_named_with_both_versions():
    other = dict(HERE_VERSIONS, rastflow="0.2.0")
    with pytest.raises(RastflowError) as caught:
        check_versions(HERE_VERSIONS, {"worker tcp://10.0.0.2:4001": dict(HERE_VERSIONS),
                                       "worker tcp://10.0.0.3:4001": other})
    message = str(caught.value)
    assert "worker tcp://10.0.0.3:4001 runs rastflow 0.2.0" in message
    assert "this client runs rastflow 0.1.0" in message
    assert "10.0.0.2" not in message and "\n" not in message


def test_a_scheduler_with_another_dask_is_named():
    with pytest.raises(RastflowError, match=r"scheduler tcp://h:1 runs dask 2025\.1\.0, "
                                            r"distributed 2025\.1\.0 but this client runs "
                                            r"dask 2026\.11\.0, distributed 2026\.11\.0"):
        check_versions(HERE_VERSIONS, {"scheduler tcp://h:1": {"dask": "2025.1.0",
                                                                "distributed": "2025.1.0"}})


def test_several_differing_sides_are_counted():
    old = dict(HERE_VERSIONS, dask="2025.1.0")
    with pytest.raises(RastflowError, match=r"\(2 other side\(s\) differ too\)"):
        check_versions(HERE_VERSIONS, {f"worker tcp://w{i}:1": old for i in range(3)})


def test_a_worker_that_cannot_answer_is_reported():
    with pytest.raises(RastflowError, match=r"worker tcp://w:1 could not report its versions "
                                            r"\(ModuleNotFoundError: No module named "
                                            r"'rastflow'\); is rastflow 0\.1\.0 installed"):
        check_versions(HERE_VERSIONS,
                       {"worker tcp://w:1": ModuleNotFoundError("No module named 'rastflow'")})


def test_local_versions_are_this_installation():
    import dask
    import distributed

    import rastflow

    versions = local_versions()
    assert versions["rastflow"] == rastflow.__version__
    assert versions["dask"] == dask.__version__
    assert versions["distributed"] == distributed.__version__
    assert versions["python"] == f"{sys.version_info.major}.{sys.version_info.minor}"


@pytest.mark.skipif(sys.platform == "win32", reason="process groups and SIGINT are POSIX")
@pytest.mark.parametrize("target", ["2", "local:1"])
def test_a_real_ctrl_c_stops_quickly_and_quietly(target):
    """SIGINT to the whole process group, as a terminal sends it: the workers get it too.
    The driver must stop within seconds (not after the 30 s batches) and print nothing on
    stderr: no worker tracebacks, no Dask warnings."""
    driver = subprocess.Popen([sys.executable, os.path.join(HERE, "_exec_jobs.py"), target],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              start_new_session=True, env=dict(os.environ, PYTHONPATH=HERE))
    try:
        lines = []
        for line in driver.stdout:            # until batch 0 is delivered
            lines.append(line.strip())
            if line.startswith("done"):
                break
        assert lines == ["ready", "done 0"]
        interrupted = time.monotonic()
        os.killpg(driver.pid, signal.SIGINT)
        out, err = driver.communicate(timeout=20)
        seconds = time.monotonic() - interrupted
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait()
    assert out.split() == ["interrupted"] and driver.returncode == 0
    assert err == ""
    assert seconds < 3.0          # observed 0.1-0.3 s (pool), 0.2-0.5 s (Dask), 2 cores


def test_pool_workers_see_the_callers_environment_of_now(monkeypatch):
    """Workers fork from a server started with the environment of the first pool's time;
    each run hands them the caller's environment as it is now (a test's monkeypatched
    RASTFLOW_BACKEND reached the in-process runs but not the workers: the landing study's
    pool ran on another backend than its in-process twin)."""
    from rastflow.runs.pool import run_jobs

    monkeypatch.delenv("RF_ENV_PROBE", raising=False)
    first = LocalPool(2)
    try:
        first.start()                       # the forkserver starts now, without the probe
        seen: list = []
        first.run(jobs.env_of_worker, None, [["RF_ENV_PROBE"]] * 2,
                  lambda _i, r: seen.extend(r))
        assert seen == [None, None]
        monkeypatch.setenv("RF_ENV_PROBE", "set later")
        seen.clear()
        first.run(jobs.env_of_worker, None, [["RF_ENV_PROBE"]] * 2,
                  lambda _i, r: seen.extend(r))
        assert seen == ["set later", "set later"]
    finally:
        first.close()
    out = run_jobs(_probe_job, [0, 1], max_workers=2)
    assert out == ["set later", "set later"]


def _probe_job(_job, _progress):
    return os.environ.get("RF_ENV_PROBE")


@pytest.mark.skipif("forkserver" not in multiprocessing.get_all_start_methods()
                    or os.environ.get("RASTFLOW_START_METHOD") == "spawn",
                    reason="the workers fork from a server only where the platform has one")
def test_owned_dask_workers_fork_from_the_preloaded_server(dask_local2):
    """An owned LocalCluster's workers come from the pools' forkserver with the engine
    imported (a spawned Dask worker imported it in its first task, 1.5-1.8 s each)."""
    seen: list = []
    dask_local2.run(jobs.loaded_before_the_task, None,
                    [["rastflow.engine.runner", "numba", "distributed"]] * 4,
                    lambda _i, r: seen.append(r))
    assert seen == [[True, True, True]] * 4


def test_owned_dask_workers_see_the_callers_environment_of_now(dask_local2, monkeypatch):
    """Forked from a server started earlier, the workers of an owned cluster still see the
    caller's ``os.environ`` as it is at each run, as spawned ones would: set, changed
    and removed variables; a variable Dask's nanny gives its workers (its
    ``pre-spawn-environ``) stays. (What a process reads once at its start, the BLAS thread
    count, comes from the server: see ``_owned_worker_environment``.)"""
    import dask

    nanny_gives = str(dask.config.get("distributed.nanny.pre-spawn-environ")["OMP_NUM_THREADS"])
    monkeypatch.setenv("RF_ENV_PROBE", "set after the cluster started")
    seen: list = []
    names = [["RF_ENV_PROBE", "OMP_NUM_THREADS"]] * 2
    dask_local2.run(jobs.env_of_worker, None, names, lambda _i, r: seen.extend(r))
    assert seen == ["set after the cluster started", nanny_gives] * 2
    monkeypatch.delenv("RF_ENV_PROBE")
    seen.clear()
    dask_local2.run(jobs.env_of_worker, None, names, lambda _i, r: seen.extend(r))
    assert seen == [None, nanny_gives] * 2


def test_owned_dask_workers_do_not_profile_their_tasks(dask_local2):
    """Dask's statistical profiler (a stack sample every 10 ms, for the dashboard) made each
    run a third slower; an owned cluster has no dashboard and turns it off, and samples its
    system counters every 10 s rather than 0.5 s."""
    seen: list = []
    keys = ["distributed.worker.profile.enabled", "distributed.admin.system-monitor.interval"]
    dask_local2.run(jobs.dask_config_of_worker, None, [keys] * 2, lambda _i, r: seen.extend(r))
    assert seen == [False, "10s"] * 2


def test_ctrl_c_while_an_owned_cluster_starts_closes_it_whole(monkeypatch):
    """A Ctrl-C during the LocalCluster's start is held until the cluster is whole, then
    it is closed and the interrupt raised: nothing half-built is left for distributed's
    exit hook (which printed a traceback)."""
    real = DaskExecutor._local_cluster
    built = []

    def interrupted_start(*args):
        os.kill(os.getpid(), signal.SIGINT)       # arrives while the cluster is built
        cluster = real(*args)
        built.append(cluster)
        return cluster

    monkeypatch.setattr(DaskExecutor, "_local_cluster", staticmethod(interrupted_start))
    before = {child.pid for child in multiprocessing.active_children()}
    with pytest.raises(KeyboardInterrupt):
        DaskExecutor("local:1")
    started = {child.pid for child in multiprocessing.active_children()} - before
    assert len(built) == 1 and built[0].status.name == "closed"   # built whole, then closed
    assert not [pid for pid in started if process_alive(pid)]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
