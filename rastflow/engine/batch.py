"""Parameter variants of one compiled model: ``with_params`` and ``simulate_batch``.

A variant differs from the model only in numeric parameter values, so it reuses the model's
generated (and compiled) code: the code depends on the diagram's structure, the values are
arguments. ``simulate_batch`` runs N variants; on the numba backend with a fixed-step solver
and a purely continuous model, all variants advance together in one compiled loop that is
parallel over the batch axis (``numba.prange``), and outputs are logged at log ticks from
compiled code. Anything else (discrete blocks, events, variable-step solvers) runs the
variants one after another through the ordinary engine.
"""

from __future__ import annotations

import dataclasses
import difflib
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rastflow.engine.interrupts import SHIELD, hold_signals
from rastflow.errors import RastflowError, closest
from rastflow.model.compiled import CompiledModel
from rastflow.recording.result import Result, normalize_signal_name


def parameter_slots(model: CompiledModel) -> dict[str, int]:
    """``block/path.param`` -> env slot, for every numeric parameter of every block."""
    out: dict[str, int] = {}
    for blk in model.blocks:
        for kernel in blk.kernels:
            for (source, name), slot in zip(kernel.spec.args, kernel.arg_slots, strict=False):
                if source == "param":
                    out[f"{blk.path}.{name}"] = slot
    return out


def _subsystem_parameters(model: CompiledModel) -> set[str]:
    return {p.name for p in getattr(model.spec, "subsystem_parameters", ())}


def parameter_targets(model: CompiledModel, name: str, slots: dict[str, int]) -> list[str]:
    """A name is a diagram parameter (every block parameter written as ``$name``), a
    subsystem's (``sub.name``: the same within that subsystem) or a ``block.param`` /
    ``sub.block.param``."""
    if "." in name:
        key = normalize_signal_name(name)
        if key in slots:
            return [key]
    if "." not in name or name in _subsystem_parameters(model):
        uses = [f"{b.path}.{pname}" for b in model.spec.blocks
                for pname, value in b.params.items() if name in value.origins]
        uses = [u for u in uses if u in slots]
        if uses or initial_targets(model, name):
            return uses
    known = (sorted(slots) + [p.name for p in model.spec.parameters]
             + sorted(_subsystem_parameters(model)))
    if name in known:
        raise RastflowError(f"`{name}` is a parameter that no numeric block parameter or "
                            f"initial state reads; setting it would change nothing")
    near = closest(name, known)
    hint = f"; did you mean `{near}`?" if near else ""
    raise RastflowError(f"`{name}` is not a numeric block parameter or a diagram parameter "
                        f"used by one{hint}")


def _own_units(model: CompiledModel) -> dict[str, str]:
    """``block/path.name`` -> SI unit of the parameters a block declares itself (an
    expression's constants, whose unit is what their written value says)."""
    out: dict[str, str] = {}
    for blk in model.blocks:
        hook = getattr(blk.block, "param_units", None)
        if hook is not None:
            out.update({f"{blk.path}.{n}": u for n, u in hook().items()})
    return out


def _own_value(raw: Any, unit: str, target: str) -> float:
    """A new value of such a parameter as a reload reads it: its own unit decides (a plain
    number is dimensionless), and that must be the parameter's dimension, or the reload's
    expression would compute another unit."""
    from rastflow.units import same_dimension, si_quantity

    value, written = si_quantity(raw, what=f"parameter `{target}`")
    if not same_dimension(written, unit):
        raise RastflowError(f"parameter `{target}`: {raw!r} is in {written}, but the "
                            f"parameter is in {unit}; give it in {unit}")
    return value


def _set_own(resolved: dict, path: str, pname: str, value: float) -> None:
    """The new value in the block's recorded constants (what a run file and the metrics
    read), ``(name, SI value, unit)`` entries of its ``extra`` field."""
    for field_name, entries in resolved.get(path, {}).items():
        if isinstance(entries, tuple) and entries and all(
                isinstance(e, tuple) and len(e) == 3 for e in entries):
            if any(e[0] == pname for e in entries):
                resolved[path][field_name] = tuple(
                    (e[0], value, e[2]) if e[0] == pname else e for e in entries)


def initial_targets(model: CompiledModel, name: str) -> list[tuple[str, Any]]:
    """(``block/path.state``, its Value) for every scalar initial state written as diagram
    parameter ``name`` (directly or through subsystem parameters)."""
    if "." in name and name not in _subsystem_parameters(model):
        return []
    return [(f"{b.path}.{sname}", value) for b in model.spec.blocks
            for sname, value in b.initial.items()
            if name in value.origins and not isinstance(value.raw, list)]


def _set_initial(model: CompiledModel, values: Mapping[str, Any], template: list) -> dict:
    """The initial states written as a diagram parameter in ``values`` set to its new value,
    as a reload converts it: in ``x0``/``xd0`` and in the state's slot of ``template``
    (changed in place). Returns the replaced ``x0``/``xd0`` (empty when none is)."""
    from rastflow.units import to_si

    modes = {slot for blk in model.blocks for slot in blk.mode_slots}
    where = {info.name: ("x0", info) for info in model.states if not info.shape}
    where.update({info.name: ("xd0", info) for info in model.dstates
                  if not info.shape and info.slot not in modes})
    out: dict[str, np.ndarray] = {}
    for name, raw in values.items():
        for state, _value in initial_targets(model, name):
            if state not in where:
                continue
            field_name, info = where[state]
            vec = out.setdefault(field_name, np.array(getattr(model, field_name), dtype=float))
            value = float(to_si(raw, info.unit, what=f"initial `{state}` (via ${name})"))
            vec[info.start] = value
            template[info.slot] = value
    return out


def with_params(model: CompiledModel, values: Mapping[str, Any]) -> CompiledModel:
    """A copy of ``model`` with numeric parameters replaced (SI numbers or unit strings).

    ``values`` maps ``"k"`` (a diagram parameter: every use, initial states written as
    ``$k`` included), ``"sub.k"`` (a subsystem's parameter: its uses in that subsystem) or
    ``"cable.k"`` to a value. Where two names reach the same parameter, the more specific
    wins, as on a reload with ``--set``: a subsystem's ``k`` over the parameter its
    including diagram passes to it, ``block.param`` over both, whatever their order here.
    Parameters that shape the diagram (ports, kernels, derived tables) cannot change here;
    reload the diagram with overrides for those.
    """
    from rastflow.units import to_si

    values = _in_precedence(model, values)
    slots = parameter_slots(model)
    template = list(model.env_template)
    resolved = {k: dict(v) for k, v in model.resolved_params.items()}
    units = parameter_units(model)
    own = _own_units(model)
    changes: dict[str, dict[str, tuple[float, str]]] = {}
    for name, raw in values.items():
        for target in parameter_targets(model, name, slots):
            if target in own:
                value = _own_value(raw, own[target], target)
            else:
                value = to_si(raw, units.get(target, "?"), what=f"parameter `{target}`")
            template[slots[target]] = float(value)
            path, pname = target.rsplit(".", 1)
            changes.setdefault(path, {})[pname] = (float(value), name)
            if pname in resolved.get(path, {}):
                resolved[path][pname] = float(value)
            elif target in own:
                _set_own(resolved, path, pname, float(value))
    _validate(model, changes)
    # a diagram parameter's declared value changes with its uses, so what reads the
    # parameters of a model (a report's or a sweep's metrics) sees the value it runs with
    # (and so does every parameter a changed one is passed down to, as on a reload)
    spec = model.spec
    for field_name in ("parameters", "subsystem_parameters"):
        declared = getattr(spec, field_name, ())
        changed = {}
        for p in declared:
            reaching = [n for n in values if n == p.name or n in p.value.origins]
            if reaching:
                changed[p.name] = values[reaching[-1]]      # the last applied: the winner
        if changed:
            spec = dataclasses.replace(spec, **{field_name: tuple(
                dataclasses.replace(p, value=dataclasses.replace(p.value, raw=changed[p.name]))
                if p.name in changed else p for p in declared)})
    started = _set_initial(model, values, template)
    return dataclasses.replace(model, env_template=tuple(template), resolved_params=resolved,
                               spec=spec, **started)


def _in_precedence(model: CompiledModel, values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` in the order to apply them so the most specific name wins where two reach
    the same parameter (the last applied wins): a parameter after those passed down to it
    (its ``origins``), ``block.param`` names last; otherwise as given."""
    spec = model.spec
    origins = {p.name: set(p.value.origins) - {p.name}
               for p in tuple(spec.parameters) + tuple(getattr(spec, "subsystem_parameters", ()))}

    def rank(name: str) -> tuple[int, int]:
        if name not in origins:                     # block.param (or unknown: refused later)
            return (1, 0)
        return (0, sum(1 for other in values if other in origins[name]))

    return {name: values[name] for name in sorted(values, key=rank)}


def _validate(model: CompiledModel, changes: dict[str, dict[str, tuple[float, str]]]) -> None:
    """The block's own checks on its new values (``positive``, bounds, ``validate``), as a
    reload with ``--set`` would run them: a bad value fails here, never runs silently."""
    for blk in model.blocks:
        if blk.path not in changes:
            continue
        params = blk.block.params
        fields = {f.name for f in dataclasses.fields(params)}
        new = {p: v for p, (v, _) in changes[blk.path].items() if p in fields}
        try:
            dataclasses.replace(params, **new)
        except ValueError as exc:
            via = {n for _, n in changes[blk.path].values()}
            raise RastflowError(f"block `{blk.path}`: {exc} (set as "
                                f"{', '.join(f'`{n}`' for n in sorted(via))})") from None


def parameter_units(model: CompiledModel) -> dict[str, str]:
    """``block/path.param`` -> the SI unit its block declares (``?`` for a unit set by
    another parameter)."""
    from rastflow.block import param_meta

    units: dict[str, str] = {}
    for blk in model.blocks:
        for fld in dataclasses.fields(blk.block.params):
            unit = param_meta(fld)["unit"]
            if unit.startswith("@"):
                unit = "?"
            units[f"{blk.path}.{fld.name}"] = unit
    units.update(_own_units(model))                        # an expression's constants
    return units


@dataclass
class BatchResult:
    """Signals of N variants on a common time base: ``values[i, k, j]`` is variant i at
    ``t[k]`` for field ``names[j]``; ``summary`` holds what ``summarize`` returned;
    ``aliases`` the diagram's, so ``batch["tension"]`` reads as ``simulate``'s result does."""

    t: np.ndarray
    values: np.ndarray
    names: tuple[str, ...]
    params: dict[str, np.ndarray]
    summary: list[Any] = field(default_factory=list)
    wall_s: float = 0.0
    mode: str = ""
    aliases: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.values.shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        """All variants of one signal (``block.port`` or an alias), shape (N, n_ticks)."""
        if not isinstance(name, str):
            raise TypeError(f"a batch result is indexed by signal name, not {name!r}: "
                            f"batch[\"mass.x\"][i] is variant i's mass.x")
        key = normalize_signal_name(self.aliases.get(name, name))
        if key not in self.names:
            near = difflib.get_close_matches(key, [*self.names, *self.aliases], n=1)
            hint = f"; did you mean `{near[0]}`?" if near else ""
            raise KeyError(f"no logged signal `{name}`{hint}")
        return self.values[:, :, self.names.index(key)]


def _table(params: Mapping[str, Sequence[Any]] | Sequence[Mapping[str, Any]]
           ) -> tuple[list[dict[str, Any]], dict[str, np.ndarray]]:
    if isinstance(params, Mapping):
        names = list(params)
        lengths = {len(params[n]) for n in names}
        if len(lengths) != 1:
            raise RastflowError("every column of the parameter table needs the same length")
        n = lengths.pop()
        rows = [{name: params[name][i] for name in names} for i in range(n)]
    else:
        rows = [dict(r) for r in params]
        names = sorted({k for r in rows for k in r})
    cols = {name: np.array([r.get(name, np.nan) for r in rows], dtype=object) for name in names}
    return rows, cols


def simulate_batch(model: CompiledModel,
                   params: Mapping[str, Sequence[Any]] | Sequence[Mapping[str, Any]], *,
                   t_end: float | None = None, solver: str | None = None,
                   dt: float | None = None, log_rate: float | None = None,
                   log_signals: Sequence[str] | None = None, backend: str | None = None,
                   summarize: Callable[[Result], Any] | None = None) -> BatchResult:
    """Run one variant of ``model`` per row of ``params`` (a table of columns, or a list of
    rows, naming diagram parameters, a subsystem's ``sub.name`` or ``block.param``, as
    :func:`with_params` takes them), on one time base.

    ``summarize(result)`` is called per variant (with a :class:`Result` view of its
    signals) and its return values are collected in ``BatchResult.summary``.
    """
    from rastflow.engine.runner import RunOptions

    rows, cols = _table(params)
    variants = [with_params(model, row) for row in rows]
    # one time base for every variant and signal: a diagram's two-rate log is not used
    options = RunOptions.from_model(model, t_end=t_end, solver=solver, dt=dt,
                                    log_rate=log_rate, backend=backend,
                                    log_signals=tuple(log_signals) if log_signals else None)
    options = dataclasses.replace(options, log_slow_rate=None)
    wall0 = time.perf_counter()
    fast = batch_path_reason(model, options)
    if fast is None:
        result = _run_compiled_batch(model, variants, options)
    else:
        result = _run_sequential(variants, options)
    result.params = cols
    result.aliases = dict(model.aliases)
    result.mode = "compiled batch" if fast is None else f"sequential ({fast})"
    if summarize is not None:
        for i in range(len(result)):
            result.summary.append(summarize(variant_result(result, model, i)))
    result.wall_s = time.perf_counter() - wall0
    return result


def batch_path_reason(model: CompiledModel, options) -> str | None:
    """None if ``simulate_batch`` runs the variants together in its compiled loop, else why
    not (they then run one after another)."""
    from rastflow.engine.evaluator import resolve_backend
    from rastflow.engine.runner import fixed_steps

    # the choice a single run makes (`auto` keeps a small fixed-step run on python), so a
    # batch variant and `rastflow run` of the same row run the same code, bit for bit
    if resolve_backend(model, options.backend, fixed_steps(options)) != "numba":
        return "the batched loop needs the numba backend"
    if options.solver not in ("rk4", "euler"):
        return f"solver `{options.solver}` is not fixed-step"
    if model.rates:
        return "the model has discrete blocks"
    if any(b.crossings is not None for b in model.blocks):
        return "the model has zero-crossing events"
    return None


def _run_sequential(variants: list[CompiledModel], options) -> BatchResult:
    from rastflow.engine.runner import run
    from rastflow.recording.base import MemoryRecorder

    results = []
    for variant in variants:
        rec = MemoryRecorder()
        run(variant, rec, options)
        results.append(Result.from_recorder(rec))
    first = results[0]
    if any(r.values.shape != first.values.shape for r in results):
        raise RastflowError("the variants stopped at different times (a terminal event), so "
                            "they share no time base; run them one by one, or as a sweep "
                            "(rastflow sweep), whose rows each keep their own")
    values = np.stack([r.values for r in results])
    return BatchResult(first.t, values, tuple(first.names), {})


def _run_compiled_batch(model: CompiledModel, variants: list[CompiledModel], options
                        ) -> BatchResult:
    from rastflow.codegen.jit import JitModel
    from rastflow.engine.evaluator import LogPlan, draw_into
    from rastflow.solvers.settings import log_period_ns

    jm = JitModel.for_model(model)
    plan = LogPlan(model, options.log_signals)
    dt_ns = round(options.dt * 1e9)
    log_ns = log_period_ns(options.log_rate, dt_ns)
    if log_ns % dt_ns:
        raise RastflowError(f"the log period {log_ns / 1e6:g} ms is not a multiple of dt")
    t_end_ns = round(options.t_end * 1e9)
    n_var = len(variants)
    envs, starts = [], []
    for v in variants:   # each block's per-run draws, as a single run makes them
        env = list(v.env_template)
        x0 = np.array(v.x0, dtype=float)
        draw_into(v, options.seed, env, x0)
        envs.append(env)
        starts.append(x0)
    P = np.stack([jm.params(env) for env in envs])
    D = np.stack([jm.held(env) for env in envs])
    X = np.stack(starts)
    y_index = {slot: i for i, slot in enumerate(jm.layout.signal_slots)}
    cols = np.array([y_index[s] for s in plan.slots], dtype=np.int64)
    ticks = list(range(0, t_end_ns + 1, log_ns))
    out = np.empty((n_var, len(ticks), len(cols)))
    with hold_signals(), SHIELD:   # a Ctrl-C waits for the loop (see engine/interrupts.py)
        X = jm.batch_run(X, dt_ns, log_ns // dt_ns, len(ticks), P, D, out, cols,
                         len(jm.layout.signal_slots), 0 if options.solver == "rk4" else 1)
    if not np.all(np.isfinite(X)):
        bad = np.flatnonzero(~np.all(np.isfinite(X), axis=1))
        raise RastflowError(f"variants {bad.tolist()[:10]} became non-finite")
    names = tuple(f"{ch.topic.lstrip('/')}.{f}" for ch in plan.channels for f in ch.fields)
    return BatchResult(np.array(ticks) / 1e9, out, names, {})


def variant_result(batch: BatchResult, model: CompiledModel, i: int) -> Result:
    """Variant ``i`` of a batch as a :class:`Result` (signals by name, aliases resolved)."""
    import json

    from rastflow.engine.evaluator import LogPlan

    plan = LogPlan(model, None)
    channels = []
    for ch in plan.channels:
        fields = tuple(f for f in ch.fields if f"{ch.topic.lstrip('/')}.{f}" in batch.names)
        if fields:
            units = tuple(u for f, u in zip(ch.fields, ch.units, strict=True) if f in fields)
            channels.append(dataclasses.replace(ch, fields=fields, units=units))
    order = [batch.names.index(f"{c.topic.lstrip('/')}.{f}") for c in channels for f in c.fields]
    return Result(t_ns=np.round(batch.t * 1e9).astype(np.int64),
                  values=np.ascontiguousarray(batch.values[i][:, order]),
                  channels=tuple(channels),
                  metadata={"aliases": json.dumps(dict(model.aliases))})
