"""Sweeps: a sweep file -> one run per design row, on an executor -> a results table on disk.

:func:`sweep` owns the steps, in order:

1. **plan** (:mod:`~rastflow.runs.plan`): the sweep file and its design rows; the base model
   compiled once; whether rows are set in place (checked) or reload.
2. **resume** (:mod:`~rastflow.runs.table`): finished runs are read back from
   ``OUT/runs.jsonl``, each under a key hashing every input file (the diagram's, the sweep
   file, its limit tables), the rastflow version and the run index.
3. **run** (:mod:`~rastflow.runs.worker`): the pending rows go to the executor in batches of
   several runs (one task each), the plan shipped once per worker.
4. **record**: every finished batch is appended to ``runs.jsonl`` (flushed and synced) as
   it arrives, and the tables are rewritten atomically every few seconds and at the end,
   so an interrupt leaves a valid partial table and a rerun completes it; then
   :mod:`~rastflow.runs.outputs` writes ``summary.md`` and the figures.

The table is a pandas DataFrame (one row per run, in run order): ``run``, ``seed``, per axis
its SI value (``name``) and its text (``name [written]``), per metric its SI value, then
``status`` (``ok``, ``outside limits``, ``failed``), ``outside`` (the metrics that missed
their limits), ``error``, ``wall_s`` and ``mcap``. ``df.attrs["units"]`` maps columns to SI
units; the Parquet file carries the same map in its schema metadata.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rastflow.runs.plan import input_hash, plan_sweep, run_backend, run_key
from rastflow.runs.table import (
    MCAP_DIR,
    RUNS_FILE,
    STATUS_FAILED,
    STATUS_LIMIT,
    RunLog,
    build_table,
    check_out_dir,
    column_units,
    read_done,
    write_table,
)
from rastflow.runs.worker import run_batch

_TABLE_EVERY_S = 5.0


@dataclass
class SweepProgress:
    """What the progress callback sees."""

    total: int
    done: int = 0
    failed: int = 0
    skipped: int = 0


@dataclass
class SweepOutcome:
    """The table and how it was made (the CLI's summary reads this)."""

    table: Any
    out: str | None
    runs: int
    ran: int
    resumed: int
    failed: int
    outside: int
    wall_s: float
    how: str
    executor: str
    files: dict[str, str] = dataclasses.field(default_factory=dict)
    #: wall seconds of each phase: plan (load, check, resume), runs (the executor, its
    #: workers' start and stop included), outputs (table, summary, figures)
    phases: dict[str, float] = dataclasses.field(default_factory=dict)


#: the most runs in one task (one compiled batch loop at most advances this many together)
MAX_BATCH = 16


def batch_sizes(total: int, workers: int, size: int | None = None) -> list[int]:
    """The task sizes that cut ``total`` runs: ``size`` each if given, else guided (each task
    takes a share ``1 / (2 workers)`` of the runs still to hand out, at most
    :data:`MAX_BATCH`, at least one): large tasks first to amortize their overhead, single
    runs at the end so no worker waits long for the last task of another."""
    sizes: list[int] = []
    left = total
    while left > 0:
        n = size if size is not None else min(MAX_BATCH,
                                                max(1, math.ceil(left / (2 * max(1, workers)))))
        n = min(n, left)
        sizes.append(n)
        left -= n
    return sizes


def _batches(rows: list, pending: list, workers: int, size: int | None) -> list[list]:
    """Tasks of several pending rows. The cut follows the whole sweep (every row, done or
    not), so a resumed sweep cuts its rows as an uninterrupted one would."""
    todo = {row.index for row in pending}
    out, start = [], 0
    for n in batch_sizes(len(rows), workers, size):
        batch = [row for row in rows[start:start + n] if row.index in todo]
        start += n
        if batch:
            out.append(batch)
    return out


def _prefetch_outputs(plots: bool) -> None:
    """Import what the outputs need (pandas, pyarrow, matplotlib: 0.5-1 s on the 2-core
    development VM) on a daemon thread while the workers run, so the figures and the
    table follow the last run at once. An import that fails here fails again, reported, when
    the outputs are written. ``plots`` False (no run to do: the table is the last one, and
    so are the figures it keeps, see :mod:`rastflow.runs.outputs`): not matplotlib."""
    import threading

    def work() -> None:
        try:
            if plots:
                import matplotlib

                matplotlib.use("Agg")
                import matplotlib.pyplot  # noqa: F401
            import pandas  # noqa: F401
            import pyarrow.parquet  # noqa: F401
        except Exception:  # noqa: BLE001, S110 - see the docstring
            pass

    threading.Thread(target=work, name="rastflow-prefetch", daemon=True).start()


def _compiles(plan) -> bool:
    """Whether a run of the plan compiles its model with numba (not in numba's cache)."""
    from rastflow.engine.runner import RunOptions

    options = RunOptions.from_model(plan.model, backend=plan.backend)
    if run_backend(plan.model, plan.backend) != "numba":
        return False
    from rastflow.codegen.jit import machine_code_cached

    # outputs: every run's log; and the loop the runs step in where it is the model's own
    names = ("outputs", "batch_run") if plan.batch else ("outputs",)
    if not plan.batch and options.solver in ("rk4", "euler"):
        names += (f"{options.solver}_steps",)
    return not machine_code_cached(plan.model, names)


def run_sweep(spec_or_path, *, out: str | None = None, executor=None, jobs: int | None = None,
              dask: str | None = None, backend: str | None = None,
              batch_size: int | None = None,
              progress: Callable[[SweepProgress], None] | None = None) -> SweepOutcome:
    """Run a sweep; see the module docstring. ``out`` None keeps the table in memory only."""
    from rastflow.runs.sweep_file import load_sweep
    from rastflow.runs.sweep_spec import SweepSpec

    wall0 = time.perf_counter()
    spec = spec_or_path if isinstance(spec_or_path, SweepSpec) else load_sweep(spec_or_path)
    made = _missing_folders(out) if out is not None else []
    if out is not None:
        from rastflow.runs.outputs import figure_files

        check_out_dir(out, figure_files(spec))
    try:
        return _with_executor(spec, out, executor, jobs, dask, backend, batch_size, progress,
                             wall0)
    except BaseException:
        # a sweep refused before its first run leaves none of the folders it made
        _remove_if_empty([os.path.join(made[0], MCAP_DIR), *made] if made else [])
        raise


def _missing_folders(out: str) -> list[str]:
    """The folders of ``out`` (normalised, as the output check makes them) that do not
    exist yet, deepest first."""
    missing = []
    folder = os.path.abspath(out)
    while not os.path.lexists(folder):
        missing.append(folder)
        parent = os.path.dirname(folder)
        if parent == folder:
            break
        folder = parent
    return missing


def _remove_if_empty(folders: list[str]) -> None:
    for folder in folders:
        try:
            os.rmdir(folder)         # only an empty folder (a partial table stays)
        except OSError:
            pass


def _with_executor(spec, out, executor, jobs, dask, backend, batch_size, progress, wall0):
    own = executor is None
    if own:
        from rastflow.runs.design import design_rows
        from rastflow.runs.executors import make_executor

        if dask is None and len(design_rows(spec)) <= 1:
            jobs = 1                    # one run: no pool to start
        # made before planning, so a Dask cluster or the pool's processes start (and
        # import the engine) while this process plans
        executor = make_executor(jobs=jobs, dask=dask)
    start = getattr(executor, "start", None)
    if start is not None:
        start()
    try:
        return _run(spec, out, executor, backend, batch_size, progress, wall0)
    finally:
        if own:
            executor.close()


def _run(spec, out, executor, backend, batch_size, progress, wall0) -> SweepOutcome:
    keys: dict[int, str] = {}
    done: dict[int, dict[str, Any]] = {}

    def finished(model, rows) -> set[int]:
        inputs = input_hash(spec, model, run_backend(model, backend))
        keys.update({row.index: run_key(inputs, row.index) for row in rows})
        if out is not None:
            done.update(read_done(os.path.join(out, RUNS_FILE),
                                  {k: i for i, k in keys.items()}))
        return set(done)

    rows, plan, why = plan_sweep(spec, backend=backend, out=out, finished=finished)
    if plan.mcap_dir is not None:
        os.makedirs(plan.mcap_dir, exist_ok=True)
    units = column_units(spec, plan.model, rows)
    resumed = len(done)
    pending = [row for row in rows if row.index not in done]
    state = SweepProgress(total=len(rows), done=resumed, skipped=resumed,
                          failed=sum(1 for e in done.values() if e.get("failed")))
    if progress is not None:
        progress(state)
    store = RunLog(out, keys) if out is not None else None
    last_table = [time.monotonic()]

    def on_done(_index: int, entries: list[dict[str, Any]]) -> None:
        if store is not None:
            store.add(entries)
        for entry in entries:
            done[entry["run"]] = entry
            state.done += 1
            state.failed += bool(entry.get("failed"))
        if progress is not None:
            progress(state)
        if out is not None and time.monotonic() - last_table[0] > _TABLE_EVERY_S:
            write_table(build_table(spec, rows, done, units), out)
            last_table[0] = time.monotonic()

    t_runs = time.perf_counter()
    if out is not None:
        _prefetch_outputs(plots=bool(pending))
    try:
        batches = _batches(rows, pending, executor.workers, batch_size)
        if getattr(executor, "shares_cache", False) and pending and _compiles(plan):
            # the workers compile the model first (each its own copy, at the same time: on
            # as many cores, no later than one would); a command says so, as for its own
            from rastflow.codegen.jit import notify_compiling

            notify_compiling("workers")
        executor.run(run_batch, plan, batches, on_done)
    except BaseException:
        if store is not None:            # Ctrl-C or a failure: the partial table, valid
            store.close()
            # from the run log, the record of what finished: Ctrl-C may have come between
            # a batch's lines reaching the disk and this process taking them in
            logged = read_done(os.path.join(out, RUNS_FILE), {k: i for i, k in keys.items()})
            write_table(build_table(spec, rows, logged, units), out)
        raise
    t_out = time.perf_counter()
    if store is not None:
        store.close()
    df = build_table(spec, rows, done, units)
    files: dict[str, str] = {}
    if out is not None:
        from rastflow.runs.outputs import write_outputs

        files.update(dict(zip(("parquet", "csv"), write_table(df, out), strict=True)))
        files.update(write_outputs(spec, df, out, why=why, executor=executor.name, backend=backend,
                                   wall_s=time.perf_counter() - wall0))
    end = time.perf_counter()
    return SweepOutcome(
        table=df, out=out, runs=len(rows), ran=len(pending), resumed=resumed,
        failed=int((df["status"] == STATUS_FAILED).sum()),
        outside=int((df["status"] == STATUS_LIMIT).sum()),
        wall_s=end - wall0, how=why, executor=executor.name, files=files,
        phases={"plan": t_runs - wall0, "runs": t_out - t_runs, "outputs": end - t_out})


def sweep(spec_or_path, *, out: str | None = None, executor=None, jobs: int | None = None,
          dask: str | None = None, backend: str | None = None,
          progress: Callable[[SweepProgress], None] | None = None):
    """Run a sweep file (or a loaded spec) and return its results table (pandas DataFrame).

    ``executor`` is any :mod:`rastflow.runs.executors` executor; else ``jobs`` processes of
    the local pool (default: one per core) or ``dask`` (``"local:N"`` or
    ``"tcp://host:port"``). With ``out``, results go to that folder as runs finish, and a
    rerun resumes.
    """
    return run_sweep(spec_or_path, out=out, executor=executor, jobs=jobs, dask=dask,
                     backend=backend, progress=progress).table

