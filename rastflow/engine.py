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

import hashlib
import math
import operator
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from rastflow.compile import CompiledBlock, CompiledModel, check_fixed_step
from rastflow.errors import BlockError, RastflowError, SolverError
from rastflow.recording.base import AuxChannelSpec, ChannelSpec, Recorder, RunInfo, RunStatus
from rastflow.solvers import Solver, SolverStats, get_solver

SOLVER_SCHEMA = {
    "type": "object",
    "properties": {k: {"type": "integer"} for k in SolverStats().as_dict()},
}

_LOG_BUFFER_TICKS = 512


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

    @classmethod
    def from_model(cls, model: CompiledModel, **overrides: Any) -> RunOptions:
        sim = dict(model.simulation)
        values = {k: sim.get(k) for k in ("t_end", "solver", "dt", "log_rate", "log_signals",
                                          "seed", "rtol", "atol", "max_step", "min_step",
                                          "backend")}
        values.update({k: v for k, v in overrides.items() if v is not None})
        if values["log_signals"] is not None:
            values["log_signals"] = tuple(values["log_signals"])
        return cls(**values)

    def as_metadata(self) -> dict[str, str]:
        return {k: repr(v) if not isinstance(v, str) else v for k, v in self.__dict__.items()}


def stream_seed(seed: int, path: str) -> np.random.SeedSequence:
    """The random stream of block ``path`` in a run seeded ``seed`` (stable across machines)."""
    key = int.from_bytes(hashlib.sha256(path.encode()).digest()[:8], "little")
    return np.random.SeedSequence(entropy=seed, spawn_key=(key,))


def _getter(slots: tuple[int, ...]) -> Callable[[list], tuple]:
    if not slots:
        return lambda env: ()
    if len(slots) == 1:
        (i,) = slots
        return lambda env: (env[i],)
    return operator.itemgetter(*slots)


class Evaluator:
    """Interpreted evaluation of a compiled model over a flat slot list.

    Holds the run's discrete state and held outputs (in ``self.held``); everything else is
    recomputed per call. One evaluator serves one run.
    """

    def __init__(self, model: CompiledModel, seed: int):
        self.model = model
        self.held = list(model.env_template)
        xd0 = model.xd0
        for info in model.dstates:
            self.held[info.slot] = (float(xd0[info.start]) if not info.shape else
                                    xd0[info.start:info.start + math.prod(info.shape)]
                                    .reshape(info.shape).copy())
        self.x_first, self.x_last = model.x_slots
        self.scalar_states = all(not s.shape for s in model.states)
        self.state_views = [(s.slot, s.start, s.shape) for s in model.states]
        self.cont_out = []
        self.all_out = []
        self.derivs = []
        self.scalar_derivs = True
        for bi, blk in enumerate(model.blocks):
            if blk.output is not None:
                entry = (bi, blk.output.spec.fn, _getter(blk.output.arg_slots),
                         blk.output_slots, len(blk.output_slots) == 1)
                self.all_out.append(entry)
                if not blk.discrete:
                    self.cont_out.append(entry)
            if blk.derivative is not None:
                self.derivs.append((bi, blk.derivative.spec.fn,
                                    _getter(blk.derivative.arg_slots),
                                    len(blk.derivative.out_slots) == 1))
        self.rngs = {bi: np.random.Generator(np.random.PCG64(stream_seed(seed, blk.path)))
                     for bi, blk in enumerate(model.blocks) if blk.block.noise}

    # -- continuous part ----------------------------------------------------------------
    def _load_states(self, env: list, x: np.ndarray) -> None:
        if self.scalar_states:
            env[self.x_first:self.x_last] = x.tolist()
        else:
            for slot, start, shape in self.state_views:
                if shape:
                    env[slot] = x[start:start + math.prod(shape)].reshape(shape)
                else:
                    env[slot] = float(x[start])

    def _outputs(self, env: list, plan) -> None:
        bi = -1
        try:
            for bi, fn, get, outs, single in plan:  # noqa: B007 - read in except
                if single:
                    env[outs[0]] = fn(*get(env))
                else:
                    env[outs[0]:outs[-1] + 1] = fn(*get(env))
        except Exception as exc:
            raise self._block_error(bi, "output", env, exc) from exc

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """dx/dt at (t, x), with discrete outputs held."""
        env = self.held.copy()
        env[0] = t
        self._load_states(env, x)
        self._outputs(env, self.cont_out)
        dx: list = []
        bi = -1
        try:
            for bi, fn, get, single in self.derivs:  # noqa: B007 - read in except
                if single:
                    dx.append(fn(*get(env)))
                else:
                    dx.extend(fn(*get(env)))
        except Exception as exc:
            raise self._block_error(bi, "derivative", env, exc) from exc
        if self.scalar_states:
            return np.array(dx, dtype=float)
        return np.concatenate([np.atleast_1d(np.asarray(d, dtype=float)).reshape(-1)
                               for d in dx]) if dx else np.zeros(0)

    # -- major times --------------------------------------------------------------------
    def major_outputs(self, t: float, x: np.ndarray, hits: frozenset[int]) -> list:
        """All outputs at a major time; discrete blocks in ``hits`` recompute theirs."""
        env = self.held.copy()
        env[0] = t
        self._load_states(env, x)
        blocks = self.model.blocks
        plan = [e for e in self.all_out if not blocks[e[0]].discrete or e[0] in hits]
        self._outputs(env, plan)
        for bi in hits:
            for slot in blocks[bi].output_slots:
                self.held[slot] = env[slot]
        return env

    def update(self, env: list, hits: frozenset[int]) -> None:
        """Discrete updates of the blocks in ``hits`` (in execution order)."""
        for bi in sorted(hits):
            blk = self.model.blocks[bi]
            if blk.update is None:
                continue
            if blk.noise_slots:
                draws = self.rngs[bi].standard_normal(len(blk.noise_slots))
                for slot, w in zip(blk.noise_slots, draws, strict=True):
                    env[slot] = float(w)
            try:
                result = blk.update.spec.fn(*_getter(blk.update.arg_slots)(env))
            except Exception as exc:
                raise self._block_error(bi, "update", env, exc) from exc
            outs = blk.update.out_slots
            if len(outs) == 1:
                result = (result,)
            for slot, value in zip(outs, result, strict=True):
                self.held[slot] = value if not isinstance(value, np.ndarray) else value.copy()

    def xd(self) -> np.ndarray:
        parts = [np.atleast_1d(np.asarray(self.held[s.slot], dtype=float)).reshape(-1)
                 for s in self.model.dstates]
        return np.concatenate(parts) if parts else np.zeros(0)

    def _block_error(self, bi: int, kernel: str, env: list, exc: Exception) -> BlockError:
        if bi < 0:
            return BlockError(f"evaluation failed: {exc}")
        blk: CompiledBlock = self.model.blocks[bi]
        t = env[0]
        x = [env[s] for s in blk.state_slots]
        u = {p.name: env[s] for p, s in zip(blk.block.inputs, blk.input_slots, strict=True)}
        return BlockError(f"block `{blk.path}` ({blk.type_name}): {kernel} kernel raised "
                          f"{type(exc).__name__}: {exc} at t = {t:.9g} s with inputs {u} and "
                          f"states {x}", block=blk.path, kernel=kernel, t=t, x=x, u=u)


class _LogPlan:
    """Which slots are logged, as channels, and how a row is taken from the env."""

    def __init__(self, model: CompiledModel, signals: tuple[str, ...] | None):
        from rastflow.result import normalize_signal_name

        wanted = None
        if signals:
            wanted = {normalize_signal_name(model.aliases.get(s, s)) for s in signals}
        channels: list[ChannelSpec] = []
        slots: list[int] = []
        shapes: list[tuple[int, ...]] = []
        for blk in model.blocks:
            fields: list[str] = []
            units: list[str] = []
            for port, slot in zip(blk.block.outputs, blk.output_slots, strict=True):
                name = f"{blk.path}.{port.name}"
                if wanted is not None and name not in wanted and blk.path not in wanted:
                    continue
                unit = "" if port.unit == "?" else port.unit
                if port.shape:
                    for idx in np.ndindex(*port.shape):
                        fields.append(f"{port.name}[{','.join(map(str, idx))}]")
                        units.append(unit)
                else:
                    fields.append(port.name)
                    units.append(unit)
                slots.append(slot)
                shapes.append(port.shape)
            if fields:
                channels.append(ChannelSpec(f"/{blk.path}", tuple(fields), tuple(units),
                                            blk.type_name))
        self.channels = tuple(channels)
        self.scalar = all(not s for s in shapes)
        self.slots = tuple(slots)
        self.get = _getter(self.slots)

    def row(self, env: list):
        if self.scalar:
            return self.get(env)
        return np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)).reshape(-1)
                               for v in self.get(env)])


def run_info(model: CompiledModel, options: RunOptions, channels: tuple[ChannelSpec, ...],
             extra_metadata: dict[str, str] | None = None) -> RunInfo:
    """The recorder header of a run: channels, metadata and every input file."""
    import json
    import platform

    import rastflow
    from rastflow.recording.base import Attachment

    meta = {
        "diagram": model.path,
        "diagram_name": model.name,
        "diagram_hash": model.diagram_hash,
        "overrides": json.dumps(list(model.spec.overrides)),
        "scenario": model.spec.scenario or "",
        "aliases": json.dumps(model.aliases),
        "rastflow_version": rastflow.__version__,
        "numpy_version": np.__version__,
        "python_version": platform.python_version(),
        "platform": platform.platform(),
        "backend": "python",
    }
    meta.update({f"sim.{k}": v for k, v in options.as_metadata().items()})
    meta.update(extra_metadata or {})
    attachments = [Attachment(f"input/{name}", _media_type(name), data)
                   for name, data in sorted(model.input_files.items())]
    attachments.append(Attachment("resolved_params.json", "application/json",
                                  json.dumps(model.resolved_params, indent=1,
                                             sort_keys=True).encode()))
    attachments.append(Attachment("overrides.json", "application/json",
                                  json.dumps(list(model.spec.overrides)).encode()))
    aux = (AuxChannelSpec("/_solver", "rastflow.SolverStats", SOLVER_SCHEMA),)
    return RunInfo(channels=channels, metadata=meta, attachments=tuple(attachments),
                   aux_channels=aux)


def _media_type(name: str) -> str:
    if name.endswith((".yaml", ".yml")):
        return "application/yaml"
    if name.endswith(".csv"):
        return "text/csv"
    return "application/octet-stream"


def run(model: CompiledModel, recorder: Recorder, options: RunOptions,
        progress: Callable[[float], None] | None = None,
        extra_metadata: dict[str, str] | None = None) -> RunStatus:
    """Simulate ``model`` to ``options.t_end``, sending logged signals to ``recorder``.

    Always closes the recorder, also on failure or interrupt (with a status saying why and
    when); re-raises the failure after closing.
    """
    solver = get_solver(options.solver)
    plan = _LogPlan(model, options.log_signals)
    info = run_info(model, options, plan.channels, extra_metadata)
    stats = SolverStats()
    wall0 = time.perf_counter()
    state = {"t": 0.0}
    recorder.open(info)
    buffer_t: list[int] = []
    buffer_v: list = []

    def flush() -> None:
        if buffer_t:
            recorder.write_signals(np.array(buffer_t, dtype=np.int64),
                                   np.array(buffer_v, dtype=np.float64).reshape(
                                       len(buffer_t), -1))
            buffer_t.clear()
            buffer_v.clear()

    def log(t_ns: int, env: list) -> None:
        buffer_t.append(t_ns)
        buffer_v.append(plan.row(env))
        if len(buffer_t) >= _LOG_BUFFER_TICKS:
            flush()

    status: RunStatus | None = None
    try:
        if solver.adaptive and options.solver not in ("euler", "rk4"):
            _run_adaptive(model, solver, options, stats, log, state, progress)
        else:
            _run_fixed(model, solver, options, stats, log, state, progress)
        flush()
        status = RunStatus("completed", options.t_end, "", stats.as_dict(),
                           time.perf_counter() - wall0)
    except KeyboardInterrupt:
        flush()
        status = RunStatus("interrupted", state["t"], "interrupted by the user (Ctrl-C)",
                           stats.as_dict(), time.perf_counter() - wall0)
        raise
    except RastflowError as exc:
        flush()
        status = RunStatus("failed", state["t"], str(exc), stats.as_dict(),
                           time.perf_counter() - wall0)
        raise
    except Exception as exc:
        flush()
        status = RunStatus("failed", state["t"], f"{type(exc).__name__}: {exc}",
                           stats.as_dict(), time.perf_counter() - wall0)
        raise
    finally:
        if status is None:  # pragma: no cover - BaseException other than Ctrl-C
            status = RunStatus("failed", state["t"], "aborted", stats.as_dict(),
                               time.perf_counter() - wall0)
        t_stop_ns = round(status.t_stop * 1e9)
        recorder.write_aux("/_solver", t_stop_ns, status.stats)
        recorder.close(status)
    return status


#: without ``log.rate``, fixed-step runs log every step up to this rate (1 kHz).
DEFAULT_LOG_PERIOD_NS = 1_000_000


def _log_period_ns(options: RunOptions, dt_ns: int) -> int:
    if options.log_rate is None:
        return -(-DEFAULT_LOG_PERIOD_NS // dt_ns) * dt_ns
    return round(1e9 / options.log_rate)


def _hit_schedule(model: CompiledModel):
    """Per rate: (period_ns, next_hit_ns, block indices)."""
    return [[r.period_ns, r.offset_ns, frozenset(r.blocks)] for r in model.rates]


def _run_fixed(model, solver: Solver, options: RunOptions, stats: SolverStats, log, state,
               progress) -> None:
    dt_ns = round(options.dt * 1e9)
    if dt_ns <= 0:
        raise SolverError(f"dt = {options.dt!r} s is below 1 ns")
    log_period_ns = _log_period_ns(options, dt_ns)
    check_fixed_step(model, dt_ns, log_period_ns)
    t_end_ns = round(options.t_end * 1e9)
    ev = Evaluator(model, options.seed)
    rhs = ev.rhs
    schedule = _hit_schedule(model)
    x = np.array(model.x0, dtype=float)
    t_ns = 0
    next_log = 0
    report_every = max(1, (t_end_ns // dt_ns) // 200)
    k = 0
    empty: frozenset[int] = frozenset()
    while True:
        t = t_ns / 1e9
        state["t"] = t
        hits = empty
        if schedule:
            hit_set: set[int] = set()
            for entry in schedule:
                if entry[1] == t_ns:
                    hit_set |= entry[2]
                    entry[1] += entry[0]
            hits = frozenset(hit_set)
        if hits or t_ns == next_log:
            env = ev.major_outputs(t, x, hits)
            if t_ns == next_log:
                log(t_ns, env)
                next_log += log_period_ns
            if hits:
                ev.update(env, hits)
        if t_ns >= t_end_ns:
            break
        h_ns = min(dt_ns, t_end_ns - t_ns)
        x = solver.step(rhs, t, x, h_ns / 1e9, None, stats).x
        stats.steps += 1
        if not math.isfinite(float(np.sum(x))):
            bad = [s.name for s in model.states if not np.all(np.isfinite(
                x[s.start:s.start + max(1, math.prod(s.shape))]))]
            state["t"] = (t_ns + h_ns) / 1e9
            raise SolverError(f"state {', '.join(f'`{b}`' for b in bad[:5])} became non-finite "
                              f"at t = {(t_ns + h_ns) / 1e9:.9g} s (step {stats.steps}); try a "
                              f"smaller dt or a stiff solver", t=(t_ns + h_ns) / 1e9,
                              step=stats.steps)
        t_ns += h_ns
        k += 1
        if progress is not None and k % report_every == 0:
            progress(t_ns / max(t_end_ns, 1))


def _run_adaptive(model, solver, options, stats, log, state, progress) -> None:  # noqa: ARG001
    raise SolverError(f"solver `{options.solver}` is variable-step, which this engine build "
                      f"does not drive yet")
