"""Run independent jobs on a process pool, with progress reported from inside the workers.

:func:`run_jobs` calls ``fn(job, progress)`` for every job and returns the values in job
order. ``fn`` must be a module-level function and the jobs picklable (workers are forked
from a fresh, preloaded forkserver where the platform has one, else spawned; either way no
worker holds a forked copy of this process's numba, matplotlib or thread state, see
:mod:`rastflow.runs.preload`). Inside ``fn``, ``progress(fraction)``
sends 0..1 to the parent, which calls ``on_progress(index, fraction)`` there. With one
worker, or one job, everything runs in this process and no pool is started.

An exception raised by ``fn`` propagates from :func:`run_jobs` once it is seen; callers
that want every job's outcome catch errors inside ``fn`` and return them as values. On any
exception here (a Ctrl-C, say: the workers ignore it, this process handles it) what is
queued is cancelled and the workers are ended at once, not after their current job.
"""

from __future__ import annotations

import os
import queue as queue_mod
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from rastflow.errors import RastflowError
from rastflow.runs.preload import children_deaf_to_ctrl_c, environment
from rastflow.runs.preload import context as worker_context

Progress = Callable[[float], None]

_QUEUE: Any = None  # set in each worker by _init_worker


class WorkerError(RastflowError):
    """A worker process died (killed, out of memory, or could not start)."""


def default_workers(n_jobs: int) -> int:
    """Processes to use for ``n_jobs`` jobs: one per job, at most one per core."""
    return max(1, min(n_jobs, os.cpu_count() or 1))


def _init_worker(progress_queue: Any, env: dict[str, str] | None = None) -> None:
    global _QUEUE
    from rastflow.runs.preload import apply_environment

    apply_environment(env)          # a forked worker has the server's environment
    _QUEUE = progress_queue


def _call(fn: Callable[[Any, Progress], Any], index: int, job: Any) -> Any:
    def progress(fraction: float) -> None:
        if _QUEUE is not None:
            _QUEUE.put((index, float(fraction)))

    return fn(job, progress)


def run_jobs(fn: Callable[[Any, Progress], Any], jobs: Sequence[Any],
             max_workers: int | None = None,
             on_progress: Callable[[int, float], None] | None = None,
             poll_s: float = 0.1) -> list[Any]:
    """``[fn(job, progress) for job in jobs]``, over up to ``max_workers`` processes.

    ``max_workers`` defaults to :func:`default_workers`; ``on_progress(index, fraction)``
    runs in this process, also with 1.0 when a job finishes.
    """
    jobs = list(jobs)
    workers = default_workers(len(jobs)) if max_workers is None else max(1, max_workers)
    workers = min(workers, max(1, len(jobs)))

    seen = [0.0] * len(jobs)

    def report(index: int, fraction: float) -> None:
        # late messages from a worker may arrive after its job is done: never go back
        if on_progress is not None and fraction > seen[index]:
            seen[index] = fraction
            on_progress(index, fraction)

    if workers == 1:
        values = []
        for i, job in enumerate(jobs):
            values.append(fn(job, lambda f, i=i: report(i, f)))
            report(i, 1.0)
        return values

    context = worker_context()
    progress_queue = context.Queue()
    results: dict[int, Any] = {}
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_init_worker,
                               initargs=(progress_queue, environment()))
    try:
        with children_deaf_to_ctrl_c():       # submit() starts the worker processes
            futures: dict[Future, int] = {pool.submit(_call, fn, i, job): i
                                          for i, job in enumerate(jobs)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=poll_s, return_when=FIRST_COMPLETED)
            _drain(progress_queue, report)
            for future in done:
                index = futures[future]
                try:
                    results[index] = future.result()
                except BrokenProcessPool as exc:
                    raise WorkerError(f"a worker process died while running job {index} "
                                      f"({exc}); rerun with one worker (--jobs 1) to see "
                                      f"why") from None
                report(index, 1.0)
    except BaseException:
        stop_pool(pool)
        raise
    else:
        pool.shutdown(wait=True)
    finally:
        progress_queue.close()
    return [results[i] for i in range(len(jobs))]


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what is queued and end the workers now, not after their current batch."""
    # the processes and the manager thread first: shutdown() forgets them
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    terminate = getattr(pool, "terminate_workers", None)       # Python >= 3.14
    if terminate is not None:
        terminate()                                            # shuts the pool down too
    else:
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
    for process in processes:
        process.join(timeout=5)
    # and let the pool's manager thread finish closing its wake-up pipe now: left running,
    # it can close the pipe while the interpreter's exit hook writes to it ("Exception
    # ignored ... Bad file descriptor" on stderr after a Ctrl-C, seen twice in CI)
    if manager is not None and manager.is_alive():
        manager.join(timeout=5)


def _drain(progress_queue: Any, report: Callable[[int, float], None]) -> None:
    while True:
        try:
            index, fraction = progress_queue.get_nowait()
        except queue_mod.Empty:
            return
        report(index, fraction)
