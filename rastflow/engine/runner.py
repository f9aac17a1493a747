"""The engine: a compiled model + a solver + a recorder -> a run.

The engine owns every state. Per major time ``t`` (integer nanoseconds, never accumulated
floats) it

1. evaluates outputs in execution order: continuous blocks always, discrete blocks only at
   their sample hits (between hits their outputs are held: zero-order hold);
2. logs the outputs at log ticks;
3. updates the discrete states of the blocks with a hit at ``t``;
4. advances the continuous states to the next major time with the solver, whose right-hand
   side sees the held discrete outputs.

Ordering rule at a shared hit: blocks run in the data-flow (topological) order of the
diagram, whatever their rates, so a fast block reading a slow block sees the value the slow
block computes at that same hit.

The engine knows nothing about YAML or MCAP: it takes a :class:`Recorder`.
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from rastflow.engine.evaluator import LogPlan, stream_seed  # noqa: F401 - re-exported
from rastflow.engine.interrupts import SHIELD, hold_signals
from rastflow.engine.stepping import run_fixed, run_variable
from rastflow.errors import RastflowError, reraise_interrupt
from rastflow.model.compiled import CompiledModel
from rastflow.recording.base import (
    AuxChannelSpec,
    ChannelSpec,
    Recorder,
    RunInfo,
    RunStatus,
    write_aux_records,
)
from rastflow.solvers import SolverStats, get_solver
from rastflow.solvers.settings import FIXED_STEP, check_settings  # noqa: F401 - re-exported

#: the ``name`` of the run's start and end records on ``/_log``
RUN_LOG_NAME = "rastflow.run"

SOLVER_SCHEMA = {
    "type": "object",
    "properties": {k: {"type": "integer"} for k in SolverStats().as_dict()},
}

_LOG_BUFFER_TICKS = 512
#: the most auxiliary records the sink holds before it writes them (when few ticks are
#: logged, they would otherwise wait for the run's end)
_AUX_BUFFER = 50



@dataclass(frozen=True)
class RunOptions:
    """Settings of one run (defaults come from the diagram's ``simulation:`` section)."""

    t_end: float
    solver: str
    dt: float
    log_rate: float | None
    log_signals: tuple[str, ...] | None
    seed: int
    rtol: float = 1e-6
    atol: float = 1e-9
    max_step: float | None = None
    min_step: float | None = None
    backend: str = "auto"
    log_slow_rate: float | None = None
    log_fast: tuple[str, ...] = ()

    @classmethod
    def from_model(cls, model: CompiledModel, **overrides: Any) -> RunOptions:
        sim = dict(model.simulation)
        values = {k: sim.get(k) for k in ("t_end", "solver", "dt", "log_rate", "log_signals",
                                          "seed", "rtol", "atol", "max_step", "min_step",
                                          "backend", "log_slow_rate")}
        values["log_fast"] = tuple(sim.get("log_fast") or ())
        given = {k: v for k, v in overrides.items() if v is not None}
        if ("log_signals" in given or "log_rate" in given) and "log_slow_rate" not in given:
            # the diagram's two rates serve its own logging; signals or a rate the caller
            # names are logged at that one rate
            values["log_slow_rate"] = None
        values.update(given)
        if values["log_signals"] is not None:
            values["log_signals"] = tuple(values["log_signals"])
        return cls(**values)

    @property
    def log_every(self) -> int:
        """Every how many log ticks a slow channel is written (1: one rate for all)."""
        if self.log_slow_rate is None or self.log_rate is None:
            return 1
        return log_every(self.log_rate, self.log_slow_rate)

    def as_metadata(self) -> dict[str, str]:
        return {k: repr(v) if not isinstance(v, str) else v for k, v in self.__dict__.items()}


def log_every(rate: float, slow_rate: float) -> int:
    """``rate / slow_rate`` as a whole number of ticks; anything else is an error."""
    ratio = rate / slow_rate
    every = round(ratio)
    if every < 1 or not math.isclose(ratio, every, rel_tol=1e-9):
        raise RastflowError(f"simulation.log.slow_rate ({slow_rate:g} Hz) must divide "
                            f"simulation.log.rate ({rate:g} Hz) a whole number of times")
    return every


def fixed_steps(options: RunOptions) -> float | None:
    """The number of steps of a fixed-step run (``None`` for a variable-step one, whose
    count the solver decides)."""
    from rastflow.solvers import SOLVERS

    cls = SOLVERS.get(options.solver)
    if options.solver in FIXED_STEP or (cls is not None and not _adaptive(cls)):
        return options.t_end / options.dt if options.dt and options.dt > 0 else None
    return None


def _adaptive(cls) -> bool:
    try:
        return bool(cls().adaptive)
    except Exception:
        return True


def run_info(model: CompiledModel, options: RunOptions, channels: tuple[ChannelSpec, ...],
             extra_metadata: dict[str, str] | None = None) -> RunInfo:
    """The recorder header of a run: channels, metadata and every input file."""
    import json
    import platform

    import rastflow
    from rastflow.recording.base import Attachment

    meta = {
        "diagram": model.path,
        # where the diagram was (a replay lays out files from outside it, `../blocks.py`,
        # against this, from any folder)
        "diagram_folder": os.path.dirname(os.path.abspath(model.path)),
        "diagram_name": model.name,
        "diagram_hash": model.diagram_hash,
        "overrides": json.dumps(list(model.spec.overrides)),
        "scenario": model.spec.scenario or "",
        "aliases": json.dumps(model.aliases),
        "rastflow_version": rastflow.__version__,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "platform": platform.platform(),
        "backend": options.backend,
        "scipy_version": _version("scipy"),
        "numba_version": _version("numba") if options.backend == "numba" else "",
        "diagram_key": os.path.basename(model.path),
        "scenario_key": (os.path.relpath(os.path.abspath(model.spec.scenario),
                                         os.path.dirname(os.path.abspath(model.path)))
                         if model.spec.scenario else ""),
    }
    meta.update({f"sim.{k}": v for k, v in options.as_metadata().items()})
    meta.update(extra_metadata or {})
    attachments = [Attachment(f"input/{name}", _media_type(name), data)
                   for name, data in sorted(model.input_files.items())]
    attachments.append(Attachment("resolved_params.json", "application/json",
                                  json.dumps(model.resolved_params, indent=1,
                                             sort_keys=True).encode()))
    attachments.append(Attachment("param_units.json", "application/json",
                                  json.dumps(_param_units(model), sort_keys=True).encode()))
    attachments.append(Attachment("overrides.json", "application/json",
                                  json.dumps(list(model.spec.overrides)).encode()))
    from rastflow.recording import FOXGLOVE_LOG_SCHEMA, FOXGLOVE_LOG_SCHEMA_NAME

    aux = (AuxChannelSpec("/_solver", "rastflow.SolverStats", SOLVER_SCHEMA),
           AuxChannelSpec("/_log", FOXGLOVE_LOG_SCHEMA_NAME, FOXGLOVE_LOG_SCHEMA))
    return RunInfo(channels=channels, metadata=meta, attachments=tuple(attachments),
                   aux_channels=aux)


@functools.cache
def _version(package: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return ""


def _param_units(model) -> dict[str, dict[str, str]]:
    """Each block's numeric parameters' SI units (``resolved_params.json``'s), so that a
    reader of the run file shows them without importing the block's code."""
    from rastflow.block import numeric_param_units

    out = {}
    for blk in model.blocks:
        units = numeric_param_units(type(blk.block.params),
                                    model.resolved_params.get(blk.path, {}))
        if units:
            out[blk.path] = units
    return out


def _media_type(name: str) -> str:
    if name.endswith((".yaml", ".yml")):
        return "application/yaml"
    if name.endswith(".csv"):
        return "text/csv"
    return "application/octet-stream"


class _LogSink:
    """Where the drivers send logged ticks: ``sink(t_ns, env)`` one tick from an env,
    ``sink.rows(t_ns, values)`` a block of ticks a compiled loop computed itself (``slots``:
    the env slots of the columns). Both are buffered, in order, and written to the recorder
    in blocks of about ``_LOG_BUFFER_TICKS`` (a compiled loop hands over a few rows at each
    return to Python, 200 times a run for the progress bar)."""

    def __init__(self, plan: LogPlan, recorder: Recorder):
        # blocks are written at the same tick counts (multiples of _LOG_BUFFER_TICKS) on
        # either path, so a run's file holds its messages in the same order whichever of
        # the two logged its ticks
        self.plan = plan
        self.recorder = recorder
        self.slots = plan.slots if plan.scalar else None
        # (t_ns, row) pairs: one append per tick, so a signal (the handler raises
        # KeyboardInterrupt between any two bytecodes) never leaves a time without its row
        self._ticks: list[tuple[int, Any]] = []
        # blocks of rows before those ticks, (t_ns, values) arrays, and the rows they hold
        self._blocks: list[tuple[np.ndarray, np.ndarray]] = []
        self._held = 0
        # (topic, t_ns, record) auxiliary records, written in one call at the next flush
        self._aux: list[tuple[str, int, dict]] = []

    def aux(self, topic: str, t_ns: int, record: dict) -> None:
        """Hold an auxiliary record (a progress record of ``/_solver``) for the next flush."""
        self._aux.append((topic, t_ns, record))
        if len(self._aux) >= _AUX_BUFFER:
            self._flush_aux()

    def _flush_aux(self) -> None:
        # a signal waits until the records are out of the buffer and written (SHIELD), so
        # the error path's flush neither loses nor repeats them
        with SHIELD:
            records, self._aux = self._aux, []
            write_aux_records(self.recorder, records)

    def __call__(self, t_ns: int, env: list) -> None:
        self._ticks.append((t_ns, self.plan.row(env)))
        self._held += 1
        if self._held >= _LOG_BUFFER_TICKS:
            self.flush()

    def drop_last(self, t_ns: int) -> bool:
        """Take back the last tick if it is at ``t_ns`` and was given alone (True), else
        leave it (a row of a block from :meth:`rows` is not taken back)."""
        if self._ticks and self._ticks[-1][0] == t_ns:
            self._ticks.pop()
            self._held -= 1
            return True
        return False

    def rows(self, t_ns: np.ndarray, values: np.ndarray) -> None:
        """Take a block of rows (arrays the caller no longer changes)."""
        if not t_ns.shape[0]:
            return
        if self._ticks:
            self._blocks.append(self._tick_block())
        self._blocks.append((t_ns, values))
        self._held += t_ns.shape[0]
        if self._held >= _LOG_BUFFER_TICKS:
            self.flush(keep=self._held % _LOG_BUFFER_TICKS)

    def _tick_block(self) -> tuple[np.ndarray, np.ndarray]:
        ticks, self._ticks = self._ticks, []
        t_ns = np.fromiter((t for t, _row in ticks), dtype=np.int64, count=len(ticks))
        values = np.array([row for _t, row in ticks], dtype=np.float64).reshape(
            len(ticks), -1)
        return t_ns, values

    def flush(self, keep: int = 0) -> None:
        """Write what is held but the last ``keep`` rows (of blocks); the auxiliary records
        first, all of them."""
        if self._aux:
            self._flush_aux()
        if self._ticks:
            self._blocks.append(self._tick_block())
        if self._blocks:
            # take the blocks out of the buffer first: if the write raises (Ctrl-C), the
            # error path's flush must not write the same ticks again
            blocks, self._blocks, self._held = self._blocks, [], 0
            if len(blocks) == 1:
                t_ns, values = blocks[0]
            else:
                t_ns = np.concatenate([b[0] for b in blocks])
                values = np.concatenate([b[1] for b in blocks])
            if keep:
                self._blocks, self._held = [(t_ns[-keep:], values[-keep:])], keep
                t_ns, values = t_ns[:-keep], values[:-keep]
            self.recorder.write_signals(t_ns, values)


def run(model: CompiledModel, recorder: Recorder, options: RunOptions,
        progress: Callable[[float], None] | None = None,
        extra_metadata: dict[str, str] | None = None) -> RunStatus:
    """Simulate ``model`` to ``options.t_end``, sending logged signals to ``recorder``.

    Fixed-step solvers (``euler``, ``rk4``, ``backward_euler``, ...) step ``dt``; adaptive
    ones (``dopri5``, ``rosenbrock``, ``lsoda``, ...) are driven variable-step. Always
    closes the recorder, also on failure or interrupt (with a status saying why and when);
    re-raises the failure after closing.
    """
    import dataclasses

    from rastflow.engine.evaluator import resolve_backend
    from rastflow.recording import LogLevel, foxglove_log_record

    # the settings first: a bad one is an error before any file is opened
    problems = check_settings(options.__dict__, grid=False)
    if problems:
        raise RastflowError(f"run settings: {problems[0][1]}")

    # resolve `auto` once, so the metadata says what ran and a replay runs the same
    options = dataclasses.replace(options, backend=resolve_backend(
        model, options.backend, fixed_steps(options)))
    solver = get_solver(options.solver)
    plan = LogPlan(model, options.log_signals, options.log_fast, options.log_every)
    info = run_info(model, options, plan.channels, extra_metadata)
    stats = SolverStats()
    wall0 = time.perf_counter()
    state = {"t": 0.0}
    recorder.open(info)
    log = _LogSink(plan, recorder)
    def note(t_ns: int, message: str, level=LogLevel.INFO, name="rastflow.engine") -> None:
        recorder.write_aux("/_log", t_ns, foxglove_log_record(t_ns, level, message,
                                                              name=name))

    # the run's start and end on /_log (name RUN_LOG_NAME, not counted as events by
    # `inspect`), so the channel exists in every file, for the viewer's Log panel
    note(0, f"run started: `{model.name}`, {options.solver}, t_end = {options.t_end:g} s, "
            f"seed {options.seed}", name=RUN_LOG_NAME)
    t_end_ns = round(options.t_end * 1e9)

    def on_progress(fraction: float) -> None:
        # the solver statistics through the run (about 200 records), not only at its end
        log.aux("/_solver", round(fraction * t_end_ns), stats.as_dict())
        if progress is not None:
            progress(fraction)

    driver = run_variable if solver.adaptive and options.solver not in FIXED_STEP else run_fixed
    status: RunStatus | None = None
    errstate = np.errstate(over="ignore", invalid="ignore", divide="ignore")
    errstate.__enter__()  # non-finite states are detected and reported by the drivers
    try:
        try:
            with hold_signals():  # none is raised inside a compiled call (see interrupts.py)
                driver(model, solver, options, stats, log, state, on_progress, note)
        except Exception as exc:
            reraise_interrupt(exc)  # a Ctrl-C that surfaced inside a compiled function
            raise
        log.flush()
        stopped = state.get("stopped")
        status = RunStatus("completed", stopped[0] if stopped else options.t_end,
                           f"stopped by the terminal event {stopped[1]} at t = "
                           f"{stopped[0]:.9g} s" if stopped else "", stats.as_dict(),
                           time.perf_counter() - wall0)
    except KeyboardInterrupt as exc:
        log.flush()
        name = getattr(exc, "signal_name", None)
        status = RunStatus("interrupted", state["t"],
                           f"interrupted by {name}" if name else
                           "interrupted by the user (Ctrl-C)",
                           stats.as_dict(), time.perf_counter() - wall0)
        raise
    except RastflowError as exc:
        log.flush()
        status = RunStatus("failed", state["t"], str(exc), stats.as_dict(),
                           time.perf_counter() - wall0)
        note(round(state["t"] * 1e9), f"run failed: {exc}", LogLevel.ERROR)
        raise
    except Exception as exc:
        log.flush()
        status = RunStatus("failed", state["t"], f"{type(exc).__name__}: {exc}",
                           stats.as_dict(), time.perf_counter() - wall0)
        raise
    finally:
        errstate.__exit__(None, None, None)
        aside = state.pop("loops_aside", None)
        if aside is not None:   # a second compile (codegen.aside) its loop never waited for
            aside.stop()
        if status is None:  # a BaseException other than Ctrl-C (SystemExit, say)
            try:
                log.flush()     # what is held is written, as on the other paths
            except Exception:  # noqa: BLE001 - the exception on its way out is the news
                pass
            status = RunStatus("failed", state["t"], "aborted", stats.as_dict(),
                               time.perf_counter() - wall0)
        t_stop_ns = round(status.t_stop * 1e9)
        recorder.write_aux("/_solver", t_stop_ns, status.stats)
        note(t_stop_ns, f"run {status.state} at t = {status.t_stop:.9g} s"
                        + (f": {status.reason}" if status.reason else ""), name=RUN_LOG_NAME)
        recorder.close(status)
    return status
