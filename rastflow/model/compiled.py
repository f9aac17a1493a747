"""The compiled model: what every stage after compilation consumes.

Immutable, picklable data types only: :class:`CompiledModel` (blocks in execution order, the
flat initial state vectors, the evaluation-slot template, the rate table, the port-level graph)
and its parts :class:`CompiledBlock`, :class:`CompiledKernel`, :class:`SignalInfo`,
:class:`StateInfo`, :class:`Rate` and :class:`PortGraph`. Built by
:mod:`rastflow.model.compile` (with :mod:`rastflow.model.layout`); read by the engine, code
generation, views and analysis.

Evaluation slots ("env"): one flat list per evaluation,
``[t | continuous states | discrete states | output ports | numeric params | noise]``,
one slot per port/state/parameter (a float, or an array view for shaped ones). Each kernel's
arguments are resolved to slot indices at compile time, once.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rastflow.block import Block, KernelSpec
from rastflow.diagram.spec import DiagramSpec
from rastflow.errors import Location


@dataclass(frozen=True)
class CompiledKernel:
    """A kernel with its argument slots; ``out`` are the slots its results go to."""

    spec: KernelSpec
    arg_slots: tuple[int, ...]
    out_slots: tuple[int, ...]


@dataclass(frozen=True)
class CompiledBlock:
    path: str
    type_name: str
    block: Block
    loc: Location
    x_slice: tuple[int, int]
    xd_slice: tuple[int, int]
    state_slots: tuple[int, ...]
    dstate_slots: tuple[int, ...]
    input_slots: tuple[int, ...]     # env slot of the output port driving each input
    output_slots: tuple[int, ...]
    output: CompiledKernel | None
    derivative: CompiledKernel | None
    update: CompiledKernel | None
    noise_slots: tuple[int, ...]
    period_ns: int | None = None
    offset_ns: int = 0
    mode_slots: tuple[int, ...] = ()
    crossings: CompiledKernel | None = None
    reset: CompiledKernel | None = None
    event_slot: int = -1
    directions: tuple[int, ...] = ()
    #: kernels computing one output each (``output_<port>``), in port order; ``output``
    #: then computes the outputs left (None if none are). Each is its own call in
    #: :attr:`CompiledModel.output_order`.
    output_parts: tuple[CompiledKernel, ...] = ()

    @property
    def discrete(self) -> bool:
        return self.period_ns is not None

    @property
    def kernels(self) -> tuple[CompiledKernel, ...]:
        """Every kernel of the block that is bound."""
        return tuple(k for k in (self.output, *self.output_parts, self.derivative,
                                 self.update, self.crossings, self.reset) if k is not None)


@dataclass(frozen=True)
class OutputCall:
    """One output-kernel call of the schedule: block ``bi``'s kernel ``output``,
    computing ``output_slots`` (a whole block, or the part a per-output kernel computes).
    Has the attributes code generation reads from a block (``path``, ``type_name``,
    ``discrete``, ``block``), so it stands in for one."""

    bi: int
    part: int                     # -1: the block's ``output`` kernel; k: output_parts[k]
    path: str
    type_name: str
    discrete: bool
    block: Block
    output: CompiledKernel
    output_slots: tuple[int, ...]


@dataclass(frozen=True)
class SignalInfo:
    name: str          # "block/path.port"
    unit: str
    shape: tuple[int, ...]
    slot: int


@dataclass(frozen=True)
class StateInfo:
    name: str          # "block/path.state"
    unit: str
    shape: tuple[int, ...]
    slot: int
    start: int         # offset in the flat (continuous or discrete) state vector
    atol: float | None
    atol_absolute: bool = False     # atol as written, not a scale of simulation.atol


@dataclass(frozen=True)
class Rate:
    period_ns: int
    offset_ns: int
    blocks: tuple[int, ...]      # indices into CompiledModel.blocks


@dataclass(frozen=True)
class PortGraph:
    """The port-level graph as plain data: ``nodes`` ``(node, attributes)`` and ``edges``
    ``(u, v, attributes)``, nodes ``("block", path)``, ``("out"|"in", path, port)``; edges
    ``kind`` "wire" (with the connection's ``loc``) or "feedthrough" (a block's input to an
    output it reads). :meth:`to_networkx` gives it as a ``networkx.DiGraph``; the engine
    itself walks it without networkx, whose import (0.18-0.22 s on the 2-core development
    VM) a run need not pay."""

    name: str
    nodes: tuple[tuple[tuple, dict[str, Any]], ...]
    edges: tuple[tuple[tuple, tuple, dict[str, Any]], ...]

    def successors(self, node: tuple) -> tuple[tuple, ...]:
        """The nodes ``node`` has an edge to, in the order the edges were added."""
        adjacency = self.__dict__.get("_adjacency")
        if adjacency is None:
            adjacency = {}
            for u, v, _data in self.edges:
                adjacency.setdefault(u, []).append(v)
            adjacency = {u: tuple(vs) for u, vs in adjacency.items()}
            object.__setattr__(self, "_adjacency", adjacency)
        return adjacency.get(node, ())

    def to_networkx(self):
        """A new ``networkx.DiGraph`` of the same nodes, edges and attributes."""
        import networkx as nx

        g = nx.DiGraph(name=self.name)
        g.add_nodes_from((node, dict(data)) for node, data in self.nodes)
        g.add_edges_from((u, v, dict(data)) for u, v, data in self.edges)
        return g

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_adjacency", None)
        return state


@dataclass(frozen=True)
class CompiledModel:
    """Everything a run needs, immutable and picklable.

    ``blocks`` are in execution order. ``x0``/``xd0`` are the flat initial continuous and
    discrete state vectors. ``env_template`` holds constants (parameters) and initial values
    for every slot. ``ports`` is the port-level graph (nodes ``("out"|"in", path, port)``),
    ``graph`` the same as a ``networkx.DiGraph`` (built on first use).
    """

    name: str
    path: str
    blocks: tuple[CompiledBlock, ...]
    signals: tuple[SignalInfo, ...]
    states: tuple[StateInfo, ...]
    dstates: tuple[StateInfo, ...]
    x0: np.ndarray
    xd0: np.ndarray
    env_template: tuple[Any, ...]
    n_slots: int
    x_slots: tuple[int, int]
    xd_slots: tuple[int, int]
    rates: tuple[Rate, ...]
    ports: PortGraph
    simulation: dict[str, Any]
    aliases: dict[str, str]
    resolved_params: dict[str, dict[str, Any]]
    spec: DiagramSpec
    diagram_hash: str
    breakpoints: tuple[float, ...] = ()
    input_files: dict[str, bytes] = field(default_factory=dict)
    #: the output calls in execution order, as (block index, part): part -1 is the
    #: block's ``output`` kernel, k its ``output_parts[k]``. Empty: every block's
    #: ``output`` in block order (a model whose blocks have no per-output kernels).
    output_order: tuple[tuple[int, int], ...] = ()
    #: wires whose unit no declaration or unit rule reaches (``src -> dst``): not
    #: unit-checked (:mod:`rastflow.model.unitflow`)
    unresolved_units: tuple[str, ...] = ()
    #: the unit-inference error a compile with ``check_units=False`` went past ("": none)
    unit_check_skipped: str = ""

    @property
    def graph(self):
        """The port-level graph as a ``networkx.DiGraph`` (:meth:`PortGraph.to_networkx`),
        built the first time it is asked for and kept."""
        graph = self.__dict__.get("_graph")
        if graph is None:
            graph = self.ports.to_networkx()
            object.__setattr__(self, "_graph", graph)
        return graph

    @property
    def n_states(self) -> int:
        return int(self.x0.shape[0])

    def output_calls(self) -> list[OutputCall]:
        """Every output-kernel call, in execution order."""
        order = self.output_order or tuple((bi, -1) for bi in range(len(self.blocks)))
        calls = []
        for bi, part in order:
            blk = self.blocks[bi]
            kernel = blk.output if part < 0 else blk.output_parts[part]
            if kernel is None:
                continue
            calls.append(OutputCall(bi, part, blk.path, blk.type_name, blk.discrete,
                                    blk.block, kernel, kernel.out_slots))
        return calls

    def __getstate__(self) -> dict[str, Any]:
        # generated code memoized on the instance is rebuilt on demand, not shipped
        state = dict(self.__dict__)
        state.pop("_generated", None)
        state.pop("_graph", None)         # rebuilt from ``ports`` on demand
        return state

    def signal(self, name: str) -> SignalInfo:
        from rastflow.recording.result import normalize_signal_name

        key = normalize_signal_name(self.aliases.get(name, name))
        for sig in self.signals:
            if sig.name == key:
                return sig
        near = difflib.get_close_matches(key, [s.name for s in self.signals], n=1)
        hint = f"; did you mean `{near[0]}`?" if near else ""
        raise KeyError(f"no signal `{name}`{hint}")

    def block(self, path: str) -> CompiledBlock:
        for blk in self.blocks:
            if blk.path == path:
                return blk
        raise KeyError(path)
