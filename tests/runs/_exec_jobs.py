"""Batch functions and a shared object for the executor tests, importable by the workers.

Workers find these by module name. Spawned pool processes and the workers of a Dask
``LocalCluster`` receive this process's ``sys.path`` (multiprocessing's spawn start-up data
carries it), and pytest puts ``tests/runs`` on it; the separate ``dask worker`` processes
of ``test_dask_processes.py`` get it through ``PYTHONPATH``.
"""

from __future__ import annotations

import os
import time


class CountedShared:
    """A shared object that appends this process's pid to ``log`` each time it is unpickled."""

    def __init__(self, log: str, offset: int = 0):
        self.log = log
        self.offset = offset

    def __getstate__(self) -> dict:
        return {"log": self.log, "offset": self.offset}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        with open(self.log, "a") as out:
            out.write(f"{os.getpid()}\n")


def unpickled_in(log: str) -> list[int]:
    """The pids that unpickled a :class:`CountedShared` writing to ``log``, one per time."""
    if not os.path.exists(log):
        return []
    with open(log) as lines:
        return [int(line) for line in lines if line.strip()]


def square_plus_offset(shared: CountedShared, batch: list[int]) -> list[int]:
    return [x * x + shared.offset for x in batch]


def pid_of_each(shared: CountedShared, batch: list[int]) -> list[int]:
    return [os.getpid() for _ in batch]


def fail_on_three(shared: CountedShared, batch: list[int]) -> list[int]:
    if 3 in batch:
        raise ValueError(f"job 3 failed in batch {batch}")
    return list(batch)


def die_on_three(shared: CountedShared, batch: list[int]) -> list[int]:
    if 3 in batch:
        os._exit(7)          # a worker killed mid-batch (out of memory, segfault)
    return list(batch)


def sleep_seconds(shared: CountedShared, batch: list[float]) -> list[float]:
    """Sleep for each value of the batch, in seconds; returns the batch."""
    for seconds in batch:
        time.sleep(seconds)
    return list(batch)


def sleep_job(seconds: float, progress) -> float:
    """A :func:`rastflow.runs.pool.run_jobs` job: sleep ``seconds``, return them."""
    time.sleep(seconds)
    return seconds


def env_of_worker(shared, batch: list[str]) -> list[str | None]:
    """The worker's value of each environment variable named in ``batch``."""
    return [os.environ.get(name) for name in batch]


def loaded_before_the_task(shared, batch: list[str]) -> list[bool]:
    """Whether each module named in ``batch`` was imported in the worker (this module
    imports none of them)."""
    import sys

    return [name in sys.modules for name in batch]


def dask_config_of_worker(shared, batch: list[str]) -> list:
    """The worker's Dask configuration value of each key named in ``batch``."""
    import dask

    return [dask.config.get(key) for key in batch]


def main(argv: list[str]) -> int:
    """``python _exec_jobs.py JOBS|DASK``: a sweep-like driver for the Ctrl-C tests. Prints
    ``ready``, then ``done I`` per batch; batch 0 is quick, the others sleep 30 s."""
    from rastflow.runs.executors import make_executor

    target = argv[0]
    executor = make_executor(dask=target) if ":" in target else make_executor(int(target))
    print("ready", flush=True)
    try:
        executor.run(sleep_seconds, CountedShared(os.devnull), [[0.0], [30.0], [30.0]],
                     lambda index, results: print(f"done {index}", flush=True))
    except KeyboardInterrupt:
        print("interrupted", flush=True)
    finally:
        executor.close()
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main(sys.argv[1:]))
