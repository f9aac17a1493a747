"""The Python API: ``load`` a diagram, ``simulate`` it, get a :class:`Result`."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

from rastflow.diagram import load_diagram
from rastflow.engine.runner import RunOptions, run
from rastflow.model.compile import compile_model
from rastflow.model.compiled import CompiledModel
from rastflow.recording.base import (
    MemoryRecorder,
    Recorder,
    RunInfo,
    RunStatus,
    write_aux_records,
)
from rastflow.recording.result import Result


def load(path: str, overrides: Sequence[str] = (), scenario: str | None = None, *,
         confine_to: str | None = None, check_units: bool = True) -> CompiledModel:
    """Load and compile a diagram; ``overrides`` are ``--set`` strings (``"k=120 N/m"``).

    With ``simulation: {initial: steady, pin: [...]}`` the model starts at its steady state
    (:func:`rastflow.analysis.steady.steady_state`, the states in ``pin`` as written).
    ``confine_to``: read no file outside that folder and import no module (how a replay
    loads a run file it does not trust). ``check_units=False``: see
    :func:`rastflow.model.compile.compile_model`.
    """
    from rastflow.errors import DiagramError

    try:
        spec = load_diagram(path, tuple(overrides), scenario, confine_to)
    except DiagramError as exc:
        better = _described_override(exc, path, tuple(overrides), scenario, confine_to)
        if better is None:
            raise
        raise better from None
    model = compile_model(spec, check_units=check_units)
    if model.simulation.get("initial") == "steady":
        model = _start_steady(model, path, overrides, scenario, confine_to)
    return model


def _described_override(exc, path: str, overrides: tuple[str, ...], scenario: str | None,
                        confine_to: str | None):
    """For ``--set NAME=...`` naming no diagram parameter and no near name: the parameters
    whose note, or the meaning of a block parameter they set, holds every word of NAME
    (``cable_stiffness`` finds ``k_f``, which sets the cable's "cable stiffness (EA /
    length)"). The error with that hint, or None to keep the original."""
    import dataclasses as dc

    from rastflow.block import param_meta
    from rastflow.errors import RastflowError
    from rastflow.registry import lookup

    name = getattr(exc, "key", None)
    if not name or not exc.message.startswith("unknown diagram parameter") or \
            "did you mean" in exc.message or confine_to is not None:
        return None         # (an untrusted replay: the hint would look up block types)
    rest = tuple(o for o in overrides if o.split("=", 1)[0].strip() != name)
    if len(rest) == len(overrides):
        return None
    try:
        spec = load_diagram(path, rest, scenario, confine_to)
    except RastflowError:
        return None
    words = [w for w in name.lower().replace("-", "_").split("_") if len(w) > 2]
    if not words:
        return None
    hits = []
    for p in spec.parameters:
        texts = [p.name, p.value.note, p.doc]
        for b in spec.blocks:
            for pname, value in b.params.items():
                if p.name not in value.origins or ":" in b.type:
                    continue            # registered types only: a hint imports no module
                try:
                    fields = {f.name: f for f in dc.fields(lookup(b.type).Params)}
                except RastflowError:
                    continue
                if pname in fields:
                    texts.append(param_meta(fields[pname])["doc"])
        text = " ".join(t for t in texts if t).lower()
        if all(w in text for w in words):
            hits.append(p.name)
    if not hits:
        return None
    names = ", ".join(f"`{h}`" for h in hits[:3])
    return type(exc)(f"{exc.message}; did you mean {names} (by description)? `rastflow "
                     f"params {os.path.basename(path)}` lists every name", exc.loc, key=name)


def _start_steady(model: CompiledModel, path: str, overrides: Sequence[str],
                  scenario: str | None, confine_to: str | None = None) -> CompiledModel:
    """``model`` from its steady state (see :func:`start_steady`)."""
    return start_steady(model, steady_companion(model, path, overrides, scenario, confine_to))


def steady_companion(model: CompiledModel, path: str, overrides: Sequence[str],
                     scenario: str | None, confine_to: str | None = None
                     ) -> CompiledModel | None:
    """The model whose steady state ``model`` starts from when the diagram names
    ``simulation.steady_set`` (the diagram loaded with those settings added), else None
    (``model`` itself is solved): also where every setting is already the model's own,
    which the RA diagram's is (loading it again would make the same model)."""
    extra = tuple(model.simulation.get("steady_set") or ())
    if not extra or _already_set(model, extra):
        return None
    return compile_model(load_diagram(path, tuple(overrides) + extra, scenario, confine_to),
                         check_units=not model.unit_check_skipped)


def _already_set(model: CompiledModel, settings: Sequence[str]) -> bool:
    """Whether each ``name=value`` of ``settings`` names a diagram parameter whose value,
    after the overrides and the scenario, is written as that very text (a file name is
    read relative to where the parameter is used, so the same text is the same file).
    Anything else (another spelling of the value, a block's parameter, ``simulation.*``)
    counts as a change."""
    written = {p.name: p.value.raw for p in model.spec.parameters}
    for item in settings:
        name, eq, value = str(item).partition("=")
        raw = written.get(name.strip())
        if not eq or not isinstance(raw, str) or raw.strip() != value.strip():
            return False
    return True


def start_steady(model: CompiledModel, companion: CompiledModel | None = None
                 ) -> CompiledModel:
    """``model`` (compiled, not yet started) from its steady state
    (:func:`rastflow.analysis.steady.steady_state`, the states in ``simulation.pin`` as
    written). With a ``companion`` (:func:`steady_companion`: ``steady_set``, e.g. a smooth
    friction law's rest for a non-smooth one, whose rest is a kink no Newton method can
    certify) the companion is solved and each state of ``model`` takes the solved value of
    the state of the same name; one the companion does not have keeps the diagram's value.
    A function of the two models alone, so a sweep may call it on models made in place."""
    from rastflow.analysis.equivalent import state_names, with_z
    from rastflow.analysis.steady import SteadyStateError, steady_state
    from rastflow.errors import DiagramError, Location

    sim = model.simulation
    where = model.spec.simulation_locs.get("initial") or Location(model.path)
    if companion is not None:
        where = model.spec.simulation_locs.get("steady_set") or where
    solved = companion if companion is not None else model
    try:
        point = steady_state(solved, pin=tuple(sim.get("pin") or ()))
    except SteadyStateError as exc:
        raise DiagramError(f"simulation.initial: steady: {exc.message}", where) from None
    if companion is None:
        return point.model
    from rastflow.analysis.equivalent import z_of

    value = dict(zip(state_names(solved), point.z, strict=True))
    z = z_of(model)
    for i, name in enumerate(state_names(model)):
        if name in value:
            z[i] = value[name]
    return with_z(model, z)


class _Tee:
    """Sends everything to several recorders (e.g. an MCAP file and memory)."""

    def __init__(self, *recorders: Recorder):
        self.recorders = recorders

    def open(self, info: RunInfo) -> None:
        for r in self.recorders:
            r.open(info)

    def write_signals(self, t_ns, values) -> None:
        for r in self.recorders:
            r.write_signals(t_ns, values)

    def write_aux(self, topic, t_ns, record) -> None:
        for r in self.recorders:
            r.write_aux(topic, t_ns, record)

    def write_aux_many(self, records) -> None:
        for r in self.recorders:
            write_aux_records(r, records)

    def close(self, status: RunStatus) -> None:
        for r in self.recorders:
            r.close(status)


def simulate(model: CompiledModel, *, t_end: float | None = None, solver: str | None = None,
             dt: float | None = None, seed: int | None = None, log_rate: float | None = None,
             log_signals: Sequence[str] | None = None, rtol: float | None = None,
             atol: float | None = None, backend: str | None = None, out: str | None = None,
             recorder: Recorder | None = None,
             progress: Callable[[float], None] | None = None) -> Result:
    """Run ``model``; settings default to the diagram's ``simulation:`` section.

    With ``out``, every signal also goes to that MCAP file; with ``recorder``, to that
    recorder. The returned :class:`Result` holds the logged signals as numpy arrays.
    """
    options = RunOptions.from_model(
        model, t_end=t_end, solver=solver, dt=dt, seed=seed, log_rate=log_rate,
        log_signals=tuple(log_signals) if log_signals is not None else None, rtol=rtol,
        atol=atol, backend=backend)
    memory = MemoryRecorder()
    sinks: list[Recorder] = [memory]
    if out is not None:
        from rastflow.recording import McapRecorder

        sinks.append(McapRecorder(out))
    if recorder is not None:
        sinks.append(recorder)
    run(model, _Tee(*sinks), options, progress=progress)
    return Result.from_recorder(memory, path=out)
