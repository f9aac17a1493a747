"""Slot layout: ordered, wired block instances -> :class:`CompiledModel`.

The last compilation step. Given the instances in execution order and the input drivers
(from :mod:`rastflow.model.compile`), it lays out the evaluation slots in the order
``[t | continuous states | discrete states and modes | output ports | per block: numeric
params, noise, event]``, building the flat initial state vectors ``x0``/``xd0`` on the way;
binds each block's kernels and resolves their arguments to slots; checks sample times and
kernels per block; builds the rate table; checks aliases and the solver name; and assembles
the :class:`CompiledModel` (then checks ``simulation.log.signals`` against it).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rastflow.block import KernelSpec, SampleTime, State, bind_kernel
from rastflow.diagram.spec import DiagramSpec
from rastflow.errors import CompileError, Location, RegistryError
from rastflow.model.checks import _check_log_signals, _to_ns
from rastflow.model.compiled import (
    CompiledBlock,
    CompiledKernel,
    CompiledModel,
    PortGraph,
    Rate,
    SignalInfo,
    StateInfo,
)

if TYPE_CHECKING:
    from rastflow.model.compile import Drivers, _Inst
    from rastflow.model.unitflow import Inference


@dataclass
class _StateSlots:
    """One state vector's slots (continuous, or discrete and modes), block by block."""

    infos: list[StateInfo]
    parts: list[np.ndarray]              # initial values, flattened, to concatenate
    first: int                           # slot range [first, last)
    last: int
    own: list[tuple[int, ...]]           # per block in order: its (discrete) state slots
    modes: list[tuple[int, ...]]         # per block in order: its mode slots


def layout_model(spec: DiagramSpec, order: list[_Inst], drivers: Drivers,
                 graph: PortGraph, calls: list[tuple[int, int]] | None = None,
                 units: Inference | None = None) -> CompiledModel:
    """Lay out the slots of ``order`` (instances in execution order) and build the model;
    ``calls``: the output calls in execution order (see ``CompiledModel.output_order``),
    default every block's ``output`` in block order; ``units``: the inferred port units
    (:mod:`rastflow.model.unitflow`), which outputs declared ``?`` take."""
    sim = spec.simulation
    slots: list[Any] = [0.0]  # slot 0: t
    cont = _continuous_states(order, slots)
    disc = _discrete_states(order, slots)
    out_slot, signals = _output_signals(order, slots, units)

    compiled: list[CompiledBlock] = []
    resolved_params: dict[str, dict[str, Any]] = {}
    x_cursor = 0
    xd_cursor = 0
    breakpoints: set[float] = set()
    for bi, inst in enumerate(order):
        blk = _compile_block(inst, slots, drivers, out_slot, cont.own[bi], disc.own[bi],
                             disc.modes[bi], x_cursor, xd_cursor)
        compiled.append(blk)
        x_cursor = blk.x_slice[1]
        xd_cursor = blk.xd_slice[1]
        resolved_params[blk.path] = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                     for k, v in inst.resolved.items()}
        breakpoints.update(b for b in inst.block.breakpoints(float(sim["t_end"]))
                           if 0.0 <= b <= float(sim["t_end"]))

    rates = _rate_table(compiled)
    x0 = _flat(cont.parts)
    xd0 = _flat(disc.parts)
    aliases = _checked_aliases(spec, out_slot)
    _check_solver(spec)
    model = CompiledModel(
        name=spec.name, path=spec.path, blocks=tuple(compiled),
        signals=tuple(signals), states=tuple(cont.infos), dstates=tuple(disc.infos),
        x0=x0, xd0=xd0, env_template=tuple(slots), n_slots=len(slots),
        x_slots=(cont.first, cont.last), xd_slots=(disc.first, disc.last), rates=rates,
        ports=graph, simulation=dict(sim), aliases=aliases, resolved_params=resolved_params,
        spec=spec, diagram_hash="", breakpoints=tuple(sorted(breakpoints)),
        # kept only where a block has per-output kernels: else block order says it all
        output_order=(tuple(calls) if calls and any(b.output_parts for b in compiled)
                      else ()),
        unresolved_units=tuple(units.unresolved) if units is not None else (),
    )
    _check_log_signals(model)
    return model


# -- states and signals ------------------------------------------------------------------


def _init_value(inst: _Inst, st: State) -> Any:
    value = inst.initial.get(st.name, 0.0)
    arr = np.broadcast_to(np.asarray(value, dtype=float), st.shape or ()).copy()
    return arr


def _continuous_states(order: list[_Inst], slots: list[Any]) -> _StateSlots:
    """Append every block's continuous states to ``slots``."""
    infos: list[StateInfo] = []
    parts: list[np.ndarray] = []
    per_block: list[tuple[int, ...]] = []
    n_x = 0
    first = len(slots)
    for inst in order:
        own = []
        for st in inst.block.states:
            arr = _init_value(inst, st)
            infos.append(StateInfo(f"{inst.spec.path}.{st.name}", st.unit, st.shape,
                                   len(slots), n_x, st.atol, st.atol_absolute))
            own.append(len(slots))
            slots.append(float(arr) if not st.shape else arr)
            parts.append(arr.reshape(-1))
            n_x += max(arr.size, 1) if st.shape else 1
        per_block.append(tuple(own))
    return _StateSlots(infos, parts, first, len(slots), per_block, [() for _ in order])


def _discrete_states(order: list[_Inst], slots: list[Any]) -> _StateSlots:
    """Append every block's discrete states, then its modes, to ``slots``."""
    infos: list[StateInfo] = []
    parts: list[np.ndarray] = []
    per_block: list[tuple[int, ...]] = []
    per_block_modes: list[tuple[int, ...]] = []
    n_xd = 0
    first = len(slots)
    for inst in order:
        own = []
        modes = []
        for st in tuple(inst.block.discrete_states) + tuple(inst.block.modes):
            arr = _init_value(inst, st)
            infos.append(StateInfo(f"{inst.spec.path}.{st.name}", st.unit, st.shape,
                                   len(slots), n_xd, st.atol, st.atol_absolute))
            (own if st in inst.block.discrete_states else modes).append(len(slots))
            slots.append(float(arr) if not st.shape else arr)
            parts.append(arr.reshape(-1))
            n_xd += arr.size if st.shape else 1
        per_block.append(tuple(own))
        per_block_modes.append(tuple(modes))
    return _StateSlots(infos, parts, first, len(slots), per_block, per_block_modes)


def _output_signals(order: list[_Inst], slots: list[Any], units: Inference | None = None,
                    ) -> tuple[dict[tuple[str, str], int], list[SignalInfo]]:
    """Append every output port to ``slots``: its slot by (path, port), and the signals."""
    out_slot: dict[tuple[str, str], int] = {}
    signals: list[SignalInfo] = []
    for inst in order:
        for p in inst.block.outputs:
            out_slot[(inst.spec.path, p.name)] = len(slots)
            unit = p.unit
            if unit == "?" and units is not None:
                unit = units.units.get(("out", inst.spec.path, p.name), unit)
            signals.append(SignalInfo(f"{inst.spec.path}.{p.name}", unit, p.shape,
                                      len(slots)))
            slots.append(0.0 if not p.shape else np.zeros(p.shape))
    return out_slot, signals


def _flat(parts: list[np.ndarray]) -> np.ndarray:
    """The read-only flat state vector of ``parts``."""
    vec = np.concatenate(parts) if parts else np.zeros(0)
    vec.setflags(write=False)
    return vec


# -- blocks ------------------------------------------------------------------------------


def _compile_block(inst: _Inst, slots: list[Any], drivers: Drivers,
                   out_slot: dict[tuple[str, str], int], state_slots: tuple[int, ...],
                   dstate_slots: tuple[int, ...], mode_slots: tuple[int, ...],
                   x_cursor: int, xd_cursor: int) -> CompiledBlock:
    """One block: its own slots appended, kernels bound and checked, sample time in ns."""
    block = inst.block
    path = inst.spec.path
    names, input_slots, noise_slots = _block_slots(inst, slots, drivers, out_slot,
                                                   state_slots, dstate_slots, mode_slots)
    outs = tuple(out_slot[(path, p.name)] for p in block.outputs)
    kernels, st_time = _bind_kernels(inst)

    def ck(kname: str, out_slots: tuple[int, ...]) -> CompiledKernel | None:
        return _slot_kernel(kernels[kname], names, out_slots)

    port_slot = dict(zip((p.name for p in block.outputs), outs, strict=True))
    parts = []
    main_out: CompiledKernel | None = None
    for kname, computes in inst.output_groups:
        kernel = _slot_kernel(kernels[kname], names, tuple(port_slot[o] for o in computes))
        if kname == "output":
            main_out = kernel
        else:
            parts.append(kernel)

    period_ns, offset_ns = _sample_ns(inst, st_time)
    if block.zero_crossings and (kernels["crossings"] is None or
                                 kernels["reset"] is None):
        raise CompileError(f"block `{path}` declares zero crossings but lacks a "
                           f"`crossings` or `reset` kernel", inst.spec.loc)
    n_own_x = sum(max(s.size, 1) for s in block.states)
    n_own_xd = sum(max(s.size, 1) for s in tuple(block.discrete_states) +
                   tuple(block.modes))
    return CompiledBlock(
        path=path, type_name=inst.spec.type, block=block, loc=inst.spec.loc,
        x_slice=(x_cursor, x_cursor + n_own_x),
        xd_slice=(xd_cursor, xd_cursor + n_own_xd),
        state_slots=state_slots, dstate_slots=dstate_slots,
        input_slots=tuple(input_slots), output_slots=outs,
        output=main_out, output_parts=tuple(parts),
        derivative=ck("derivative", state_slots),
        update=ck("update", dstate_slots),
        noise_slots=tuple(noise_slots), period_ns=period_ns, offset_ns=offset_ns or 0,
        mode_slots=mode_slots,
        crossings=ck("crossings", ()),
        reset=ck("reset", state_slots + mode_slots),
        event_slot=names.get("event", -1),
        directions=tuple(int(z.direction) for z in block.zero_crossings),
    )


def _block_slots(inst: _Inst, slots: list[Any], drivers: Drivers,
                 out_slot: dict[tuple[str, str], int], state_slots: tuple[int, ...],
                 dstate_slots: tuple[int, ...], mode_slots: tuple[int, ...],
                 ) -> tuple[dict[str, int], list[int], list[int]]:
    """The slot of every name a kernel of ``inst`` may take; appends its own parameter,
    noise and event slots. Returns (names, input slots, noise slots)."""
    block = inst.block
    path = inst.spec.path
    names: dict[str, int] = {"t": 0}
    for st, slot in zip(block.states, state_slots, strict=True):
        names[st.name] = slot
    for st, slot in zip(block.discrete_states, dstate_slots, strict=True):
        names[st.name] = slot
    for st, slot in zip(block.modes, mode_slots, strict=True):
        names[st.name] = slot
    input_slots = []
    for p in block.inputs:
        spath, sport, _conn = drivers[(path, p.name)]
        names[p.name] = out_slot[(spath, sport)]
        input_slots.append(out_slot[(spath, sport)])
    for pname, pvalue in block.numeric_params().items():
        names[pname] = len(slots)
        if isinstance(pvalue, np.ndarray) or isinstance(pvalue, (list, tuple)):
            arr = np.asarray(pvalue, dtype=float)
            arr.setflags(write=False)
            slots.append(arr)
        else:
            slots.append(float(pvalue))
    noise_slots = []
    for nname in block.noise:
        names[nname] = len(slots)
        noise_slots.append(len(slots))
        slots.append(0.0)
    if block.zero_crossings:
        names["event"] = len(slots)
        slots.append(0.0)
    return names, input_slots, noise_slots


def _bind_kernels(inst: _Inst) -> tuple[dict[str, KernelSpec | None], SampleTime | None]:
    """Bind the block's kernels and check they match what it declares; also its sample
    time. Returns (kernels by name, sample time or None)."""
    block = inst.block
    path = inst.spec.path
    try:
        # A kernel binds only where the block has what it computes (a PI class
        # carries both a derivative and an update; its period picks one).
        wanted = {"derivative": bool(block.states),
                  "update": bool(block.discrete_states),
                  "crossings": bool(block.zero_crossings),
                  "reset": bool(block.zero_crossings)}
        kernels = {k: bind_kernel(block, k) if on else None
                   for k, on in wanted.items()}
        kernels["output"] = None
        for kname, computes in inst.output_groups:
            kernels[kname] = bind_kernel(block, kname, computes)
    except RegistryError as exc:
        raise CompileError(f"block `{path}`: {exc.message}", inst.spec.loc) from None
    missing = [o for kname, computes in inst.output_groups if kernels[kname] is None
               for o in computes]
    if missing:
        raise CompileError(f"block `{path}` ({inst.spec.type}) declares outputs but "
                           f"has no output kernel for {', '.join(f'`{o}`' for o in missing)}",
                           inst.spec.loc)
    if block.states and kernels["derivative"] is None:
        raise CompileError(f"block `{path}` has states but no derivative kernel",
                           inst.spec.loc)
    st_time = block.sample_time()
    if block.discrete_states and kernels["update"] is None:
        raise CompileError(f"block `{path}` has discrete states but no update kernel",
                           inst.spec.loc)
    if block.noise and st_time is None:
        raise CompileError(f"block `{path}` draws noise but has no sample time; "
                           f"random draws are made at sample hits", inst.spec.loc)
    if st_time is not None and block.states:
        raise CompileError(f"block `{path}` mixes continuous states with a sample "
                           f"time; split it into a continuous and a discrete block",
                           inst.spec.loc)
    return kernels, st_time


def _slot_kernel(ks: KernelSpec | None, names: dict[str, int],
                 out_slots: tuple[int, ...]) -> CompiledKernel | None:
    """``ks`` with its arguments resolved to slots (None if the kernel is not bound)."""
    if ks is None:
        return None
    arg_slots = tuple(names[a] for _, a in ks.args) + tuple(
        names[v] for v in ks.varargs)
    return CompiledKernel(ks, arg_slots, out_slots)


def _sample_ns(inst: _Inst, st_time: SampleTime | None) -> tuple[int | None, int | None]:
    """(period, offset) of a sampled block in whole nanoseconds; (None, None) if continuous."""
    if st_time is None:
        return None, None
    path = inst.spec.path
    period_ns = _to_ns(st_time.period, f"sample period of block `{path}`",
                       inst.spec.loc)
    offset_ns = _to_ns(st_time.offset, f"sample offset of block `{path}`",
                       inst.spec.loc, allow_zero=True)
    if period_ns <= 0:
        raise CompileError(f"block `{path}`: sample period must be positive",
                           inst.spec.loc)
    return period_ns, offset_ns


# -- model-wide --------------------------------------------------------------------------


def _rate_table(compiled: list[CompiledBlock]) -> tuple[Rate, ...]:
    """One rate per distinct (period, offset), sorted, listing its blocks by index."""
    rate_map: dict[tuple[int, int], list[int]] = {}
    for i, blk in enumerate(compiled):
        if blk.period_ns is not None:
            rate_map.setdefault((blk.period_ns, blk.offset_ns), []).append(i)
    return tuple(Rate(p, o, tuple(ix)) for (p, o), ix in sorted(rate_map.items()))


def _checked_aliases(spec: DiagramSpec, out_slot: dict[tuple[str, str], int],
                     ) -> dict[str, str]:
    """The diagram's aliases, each checked to name an output port."""
    aliases = dict(spec.aliases)
    for alias, target in aliases.items():
        path, port = target.rsplit(".", 1)
        if (path, port) not in out_slot:
            raise CompileError(f"alias `{alias}` names `{target}`, which is not an output",
                               Location(spec.path))
    return aliases


def _check_solver(spec: DiagramSpec) -> None:
    solver = spec.simulation.get("solver")
    from rastflow.solvers import SOLVERS

    if solver not in SOLVERS:
        near = difflib.get_close_matches(str(solver), SOLVERS, n=1)
        hint = f"; did you mean `{near[0]}`?" if near else \
            f"; known: {', '.join(sorted(SOLVERS))}"
        raise CompileError(f"unknown solver `{solver}`{hint}",
                           spec.simulation_locs.get("solver", Location(spec.path)),
                           key="solver")
