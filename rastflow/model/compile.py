"""DiagramSpec + block registry -> immutable, picklable :class:`CompiledModel`.

Compilation instantiates blocks (parameters converted to SI against each field's declared
unit), builds the port-level graph (:class:`~rastflow.model.compiled.PortGraph`, a
``networkx.DiGraph`` on demand), checks it (unknown ports, unconnected or doubly driven
inputs, unit and shape mismatches, algebraic loops) and orders blocks by a topological sort
of the direct-feedthrough subgraph; this module owns those steps. The sort and the loop
check use the standard library's ``graphlib``, so that compiling a diagram does not import
networkx (0.18-0.22 s, a third of a small run's whole process); an algebraic loop is
described from networkx's ``find_cycle``. The slot
layout, kernel binding and rate table are :mod:`rastflow.model.layout`; the data types are
:mod:`rastflow.model.compiled`; checks on the result are :mod:`rastflow.model.checks`. It
knows nothing about YAML text or MCAP.
"""

from __future__ import annotations

import dataclasses
import difflib
import graphlib
import heapq
import math
import os
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from rastflow.block import Block, Port, group_reads, output_groups, output_reads, param_meta
from rastflow.diagram.spec import BlockSpec, DiagramSpec, Value
from rastflow.errors import (
    AlgebraicLoopError,
    CompileError,
    DiagramError,
    InferredUnitError,
    PortError,
    RegistryError,
    UnitError,
)
from rastflow.files import inside
from rastflow.model.compiled import CompiledModel, PortGraph
from rastflow.model.layout import layout_model
from rastflow.model.unitflow import infer_units
from rastflow.registry import FILE_TYPE, lookup
from rastflow.units import check_unit, conversion_factor, same_dimension, to_si

__all__ = ["compile_model"]

WILDCARD = "?"

# every input (path, port) -> its driver (path, port, connection)
Drivers = dict[tuple[str, str], tuple[str, str, Any]]


def compile_model(spec: DiagramSpec, *, check_units: bool = True) -> CompiledModel:
    """Build the :class:`CompiledModel` of a loaded diagram (raises ``CompileError``).
    ``check_units=False``: a disagreement of the units inferred along wires does not stop
    the compile; the model then carries no inferred units and says why in
    ``unit_check_skipped`` (a replay of a run recorded before that check existed)."""
    check_simulation(spec)
    return _Compiler(spec, check_units).run()


def check_simulation(spec: DiagramSpec) -> None:
    """The diagram's run settings (``simulation:`` with its ``--set simulation.*``) within
    :mod:`rastflow.solvers.settings`' limits, or a located error (exit 3)."""
    from rastflow.errors import DiagramError, Location
    from rastflow.solvers.settings import check_settings

    # the fixed-step grid is checked where the run's solver is known (rastflow run before
    # its file opens, the engine at the start): a --solver may change the diagram's
    problems = check_settings(spec.simulation, grid=False)
    if problems:
        key, message = problems[0]
        loc = spec.simulation_locs.get(key) or Location(spec.path)
        raise DiagramError(f"simulation: {message}", loc, key=key)


# -- the compiler ------------------------------------------------------------------------


@dataclass
class _Inst:
    spec: BlockSpec
    block: Block
    resolved: dict[str, Any]
    initial: dict[str, Any]
    #: each output's feedthrough inputs (``Block.feedthrough``, per output)
    reads: dict[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)
    #: the output calls, as (kernel name, outputs computed): ``rastflow.block.output_groups``
    output_groups: list[tuple[str, tuple[str, ...]]] = dataclasses.field(
        default_factory=list)


class _Compiler:
    def __init__(self, spec: DiagramSpec, check_units: bool = True):
        self.spec = spec
        self.check_units = check_units
        self.input_files: dict[str, bytes] = {}

    def run(self) -> CompiledModel:
        from rastflow.diagram import diagram_hash

        insts = [self._instantiate(b) for b in self.spec.blocks]
        by_path = {i.spec.path: i for i in insts}
        drivers = self._wire(by_path)
        skipped = ""
        try:
            units = infer_units(insts, drivers)
        except InferredUnitError as exc:
            if self.check_units:
                raise
            units, skipped = None, str(exc)
        graph = self._graph(insts, drivers)
        order, calls = self._order(insts, drivers, graph)
        model = layout_model(self.spec, order, drivers, graph, calls, units)
        files = dict(self.spec.files)
        files.update(self.input_files)
        return dataclasses.replace(model, input_files=files, unit_check_skipped=skipped,
                                   diagram_hash=diagram_hash(dataclasses.replace(
                                       self.spec, files=files)))

    # -- blocks -------------------------------------------------------------------------
    def _instantiate(self, bspec: BlockSpec) -> _Inst:
        if self.spec.confine_to is not None and ":" in bspec.type:
            raise CompileError(f"block `{bspec.path}`: type `{bspec.type}` would import Python "
                               f"code, and the run file is not trusted: a replay uses only "
                               f"the installed block registry unless told to "
                               f"(rastflow replay --trust)", bspec.type_loc, key="type")
        try:
            file_type = FILE_TYPE.fullmatch(bspec.type)
            cls = self._file_type(bspec, *file_type.groups()) if file_type else \
                lookup(bspec.type)
        except RegistryError as exc:
            raise CompileError(f"block `{bspec.path}`: {exc.message}", bspec.type_loc,
                               key="type") from None
        fields = {f.name: f for f in dataclasses.fields(cls.Params)}
        params = self._params(bspec, cls, fields)
        block = self._block(bspec, cls, params)
        initial = self._initial(bspec, block)
        resolved = {f: getattr(params, f) for f in fields}
        try:
            reads = output_reads(block)
            groups = output_groups(block)
        except RegistryError as exc:
            raise CompileError(f"block `{bspec.path}`: {exc.message}", bspec.loc) from None
        return _Inst(bspec, block, resolved, initial, reads, groups)

    def _file_type(self, bspec: BlockSpec, fname: str, attr: str) -> type[Block]:
        """``type: "myblocks.py:Product"``: the class from the Python file named relative
        to the file where the type is written; the file joins the run's inputs."""
        from rastflow.registry import lookup_file

        where = bspec.type_loc.file if bspec.type_loc and bspec.type_loc.file else \
            self.spec.path
        full = os.path.abspath(os.path.join(os.path.dirname(where), fname))
        if not os.path.isfile(full):
            raise RegistryError(f"block file `{fname}` not found (looked for {full})")
        with open(full, "rb") as fh:
            data = fh.read()
        root = os.path.dirname(os.path.abspath(self.spec.path))
        rel = os.path.relpath(os.path.abspath(full), root)
        self.input_files[rel if not rel.startswith("..") else full] = data
        return lookup_file(os.path.abspath(full), data, attr)

    @staticmethod
    def _referenced_unit(text: str, kwargs: dict, fields: dict) -> str:
        """A unit written with references to the block's unit parameters: ``@unit``,
        ``@out_unit/@unit/s`` (each ``@name`` the unit that parameter has, or its default);
        a wildcard if any of them is one."""
        units = []

        def sub(match: re.Match) -> str:
            unit = kwargs.get(match.group(1), fields[match.group(1)].default)
            unit = unit if isinstance(unit, str) else WILDCARD
            units.append(unit)
            return f"({unit})"

        out = re.sub(r"@(\w+)", sub, text)
        if any(u == WILDCARD for u in units):
            return WILDCARD
        if out.startswith("(") and out.endswith(")") and out.count("(") == 1:
            out = out[1:-1]                 # `@unit` alone: that unit as written
        return out

    def _params(self, bspec: BlockSpec, cls: type[Block],
                fields: dict[str, dataclasses.Field]) -> Any:
        """The block's ``Params``: names checked, values converted to SI, defaults filled."""
        kwargs: dict[str, Any] = {}
        extra = getattr(cls, "extra_params", None)
        if extra is not None:
            kwargs[extra] = self._extra_params(bspec, fields)
        for name, value in bspec.params.items():
            if extra is not None and name not in fields:
                continue
            if name not in fields or param_meta(fields[name])["kind"] == "extra":
                near = difflib.get_close_matches(name, fields, n=1)
                hint = f"; did you mean `{near[0]}`?" if near else \
                    (f"; it has {', '.join(fields)}" if fields else "; it has no parameters")
                raise CompileError(f"block `{bspec.path}` ({bspec.type}) has no parameter "
                                   f"`{name}`{hint}", value.used_at or value.loc, key=name)
        # Structural parameters first: a numeric field may take its unit from one of them
        # (declared as unit="@name", e.g. a constant whose unit the user chooses).
        ordered = sorted((n for n in bspec.params if n in fields),
                         key=lambda n: param_meta(fields[n])["kind"] in ("float", "array"))
        for name in ordered:
            meta = param_meta(fields[name])
            ref = re.fullmatch(r"@(\w+)", meta["unit"])
            if (ref and meta["kind"] == "float" and ref.group(1) in fields
                    and kwargs.get(ref.group(1), fields[ref.group(1)].default) == ""):
                # its unit parameter left empty: the unit the value is written in
                kwargs[name], kwargs[ref.group(1)] = self._own_quantity(bspec, name)
                continue
            if "@" in meta["unit"]:
                meta = dict(meta, unit=self._referenced_unit(meta["unit"], kwargs, fields))
            kwargs[name] = self._convert(bspec, name, bspec.params[name], meta)
        missing = [n for n, f in fields.items() if n not in kwargs and
                   f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
        if missing:
            raise CompileError(f"block `{bspec.path}` ({bspec.type}) needs parameter "
                               f"`{missing[0]}` ({param_meta(fields[missing[0]])['doc']})",
                               bspec.loc, key=missing[0])
        try:
            return cls.Params(**kwargs)
        except ValueError as exc:
            name = _backticked(str(exc))
            loc = bspec.loc
            via = ""
            if name in bspec.params:
                loc = bspec.params[name].where
                via = f" (via {bspec.params[name].via})" if bspec.params[name].via else ""
            raise CompileError(f"block `{bspec.path}` ({bspec.type}): {exc}{via}", loc,
                               key=name) from None

    @staticmethod
    def _own_quantity(bspec: BlockSpec, name: str) -> tuple[float, str]:
        """(SI value, SI unit) of parameter ``name`` as written (a plain number: ``1``)."""
        from rastflow.units import si_quantity

        value = bspec.params[name]
        via = f" (via {value.via})" if value.via else ""
        if isinstance(value.raw, bool):
            raise UnitError(f"block `{bspec.path}` ({bspec.type}) parameter `{name}`{via} "
                            f"must be a number, not {value.raw!r}", value.loc, key=name)
        try:
            return si_quantity(value.raw, what=f"block `{bspec.path}` ({bspec.type}) "
                                               f"parameter `{name}`{via}")
        except UnitError as exc:
            raise UnitError(exc.message, value.loc, key=name) from None

    @staticmethod
    def _extra_params(bspec: BlockSpec, fields: dict[str, dataclasses.Field]) -> tuple:
        """The parameters a block with ``extra_params`` does not declare, each a number or
        a quantity: (name, SI value, SI unit), in the order written."""
        from rastflow.units import si_quantity

        out = []
        for name, value in bspec.params.items():
            if name in fields:
                continue
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
                raise CompileError(f"block `{bspec.path}` ({bspec.type}): parameter name "
                                   f"`{name}` must be letters, digits and `_`",
                                   value.used_at or value.loc, key=name)
            via = f" (via {value.via})" if value.via else ""
            try:
                si, unit = si_quantity(value.raw, what=f"block `{bspec.path}` ({bspec.type}) "
                                                       f"parameter `{name}`{via}")
            except UnitError as exc:
                raise UnitError(exc.message, value.loc, key=name) from None
            out.append((name, si, unit))
        return tuple(out)

    def _block(self, bspec: BlockSpec, cls: type[Block], params: Any) -> Block:
        """The block instance, its port units checked."""
        try:
            block = cls(params)
        except (ValueError, RegistryError) as exc:
            raise CompileError(f"block `{bspec.path}` ({bspec.type}): {exc}", bspec.loc) \
                from None
        except DiagramError:
            raise
        for port in tuple(block.inputs) + tuple(block.outputs):
            if port.unit != WILDCARD:
                try:
                    check_unit(port.unit)
                except UnitError as exc:
                    raise CompileError(f"block `{bspec.path}` port `{port.name}`: "
                                       f"{exc.message}", bspec.loc) from None
        return block

    def _initial(self, bspec: BlockSpec, block: Block) -> dict[str, Any]:
        """The block's initial values with the diagram's ``initial:`` applied, in SI."""
        initial = dict(block.initial())
        all_states = {s.name: s for s in tuple(block.states) + tuple(block.discrete_states)
                      + tuple(block.modes)}
        for name, value in bspec.initial.items():
            if name not in all_states:
                near = difflib.get_close_matches(name, all_states, n=1)
                hint = f"; did you mean `{near[0]}`?" if near else \
                    (f"; it has {', '.join(all_states)}" if all_states else "; it has none")
                raise CompileError(f"block `{bspec.path}` has no state `{name}`{hint}",
                                   value.used_at or value.loc, key=name)
            state = all_states[name]
            via = f" (via {value.via})" if value.via else ""
            what = f"initial `{name}` of block `{bspec.path}`{via}"
            try:
                if state.shape:
                    raw = value.raw if isinstance(value.raw, list) else [value.raw]
                    initial[name] = np.array([to_si(r, state.unit, what=what) for r in raw])
                else:
                    initial[name] = to_si(value.raw, state.unit, what=what)
            except UnitError as exc:
                raise UnitError(exc.message, value.loc) from None
        return initial

    def _convert(self, bspec: BlockSpec, name: str, value: Value, meta: dict[str, Any]) -> Any:
        kind = meta["kind"]
        via = f" (via {value.via})" if value.via else ""
        what = f"block `{bspec.path}` ({bspec.type}) parameter `{name}`{via}"
        loc = value.loc
        raw = value.raw
        try:
            if kind == "float":
                if isinstance(raw, bool):
                    raise UnitError(f"{what} must be a number, not {raw!r}")
                return to_si(raw, meta["unit"], what=what)
            if kind == "array":
                if isinstance(raw, str) and raw.strip().startswith("["):
                    raise UnitError(f"{what}: write a YAML list of quantities")
                items = raw if isinstance(raw, list) else [raw]
                return [to_si(r, meta["unit"], what=what) for r in items]
        except UnitError as exc:
            raise UnitError(exc.message, loc, key=name) from None
        if kind == "path":
            if not isinstance(raw, str):
                raise CompileError(f"{what} must be a file name", loc, key=name)
            base = os.path.dirname(loc.file) if loc.file and os.path.exists(loc.file) else \
                os.path.dirname(bspec.loc.file)
            full = os.path.normpath(os.path.join(base, raw))
            if self.spec.confine_to is not None and not inside(full, self.spec.confine_to):
                raise CompileError(f"{what}: file `{raw}` is outside the files the run file "
                                   f"carries; a replay reads nothing else unless told to "
                                   f"(rastflow replay --trust)", loc, key=name)
            if not os.path.exists(full):
                raise CompileError(f"{what}: file `{raw}` not found", loc, key=name)
            with open(full, "rb") as fh:
                root = os.path.dirname(os.path.abspath(self.spec.path))
                rel = os.path.relpath(os.path.abspath(full), root)
                self.input_files[rel if not rel.startswith("..") else full] = fh.read()
            return full
        if kind == "int" and isinstance(raw, float) and raw.is_integer():
            return int(raw)
        return raw

    # -- wiring -------------------------------------------------------------------------
    def _wire(self, by_path: dict[str, _Inst]) -> Drivers:
        """Map every input (path, port) to its driver (path, port, connection)."""
        drivers: Drivers = {}
        for exposed in self.spec.exposed:
            path, port = exposed.target.rsplit(".", 1)
            self._port(by_path, path, port, exposed.kind, exposed.loc)
        for conn in self.spec.connections:
            spath, sport = conn.src.rsplit(".", 1)
            dpath, dport = conn.dst.rsplit(".", 1)
            src = self._port(by_path, spath, sport, "output", conn.src_loc or conn.loc)
            dst = self._port(by_path, dpath, dport, "input", conn.loc)
            key = (dpath, dport)
            if key in drivers:
                first = drivers[key][2]
                raise PortError(f"input `{conn.dst}` has two drivers: `{drivers[key][0]}."
                                f"{drivers[key][1]}` (line {first.loc.line}) and `{conn.src}`",
                                conn.loc, key=conn.dst)
            self._check_compatible(conn, src, dst)
            drivers[key] = (spath, sport, conn)
        for inst in by_path.values():
            for port in inst.block.inputs:
                if (inst.spec.path, port.name) not in drivers:
                    raise PortError(f"input `{inst.spec.path}.{port.name}` is not connected; "
                                    f"wire it with `connections: - {{from: <block>.<port>, "
                                    f"to: {inst.spec.path.split('/')[-1]}.{port.name}}}`",
                                    inst.spec.loc, key=f"{inst.spec.path}.{port.name}")
        return drivers

    def _port(self, by_path, path, port, kind, loc) -> Port:
        if path not in by_path:  # pragma: no cover - the diagram stage checks owners
            raise PortError(f"no block `{path}`", loc)
        block = by_path[path].block
        ports = block.outputs if kind == "output" else block.inputs
        for p in ports:
            if p.name == port:
                return p
        names = [p.name for p in ports]
        near = difflib.get_close_matches(port, names, n=1)
        hint = f"; did you mean `{near[0]}`?" if near else \
            (f"; it has {', '.join(names)}" if names else f"; it has no {kind}s")
        raise PortError(f"block `{path}` has no {kind} `{port}`{hint}", loc,
                        key=f"{path}.{port}")

    def _check_compatible(self, conn, src: Port, dst: Port) -> None:
        if src.shape != dst.shape:
            raise PortError(f"shape mismatch: `{conn.src}` is {src.shape or 'scalar'} but "
                            f"`{conn.dst}` expects {dst.shape or 'scalar'}", conn.loc)
        if WILDCARD in (src.unit, dst.unit):
            return
        if not same_dimension(src.unit, dst.unit):
            raise UnitError(f"unit mismatch: `{conn.src}` is in {src.unit} but `{conn.dst}` "
                            f"expects {dst.unit}", conn.loc)
        if not math.isclose(conversion_factor(src.unit, dst.unit), 1.0, rel_tol=1e-12):
            raise UnitError(f"unit scale mismatch: `{conn.src}` is in {src.unit} but "
                            f"`{conn.dst}` expects {dst.unit}; ports carry SI values",
                            conn.loc)

    def _graph(self, insts: list[_Inst], drivers) -> PortGraph:
        nodes: list[tuple[tuple, dict[str, Any]]] = []
        edges: list[tuple[tuple, tuple, dict[str, Any]]] = []
        for inst in insts:
            path = inst.spec.path
            nodes.append((("block", path), {"type": inst.spec.type,
                                             "discrete": inst.block.sample_time() is not None}))
            for p in inst.block.outputs:
                nodes.append((("out", path, p.name), {"unit": p.unit, "shape": p.shape}))
            for p in inst.block.inputs:
                nodes.append((("in", path, p.name), {"unit": p.unit, "shape": p.shape}))
            for q in inst.block.outputs:
                for name in inst.reads[q.name]:
                    edges.append((("in", path, name), ("out", path, q.name),
                                  {"kind": "feedthrough"}))
        for (dpath, dport), (spath, sport, conn) in drivers.items():
            edges.append((("out", spath, sport), ("in", dpath, dport),
                          {"kind": "wire", "loc": conn.loc}))
        return PortGraph(self.spec.name, tuple(nodes), tuple(edges))

    def _order(self, insts: list[_Inst], drivers, graph: PortGraph,
               ) -> tuple[list[_Inst], list[tuple[int, int]]]:
        preds: dict[tuple, list[tuple]] = {}
        for u, v, _data in graph.edges:
            preds.setdefault(v, []).append(u)
        try:
            graphlib.TopologicalSorter(preds).prepare()
        except graphlib.CycleError:
            raise self._loop_error(graph) from None
        return _call_order(insts, drivers)

    @staticmethod
    def _loop_error(graph: PortGraph) -> AlgebraicLoopError:
        """The error for a port graph with a cycle, described from networkx's ``find_cycle``
        (imported on this path only)."""
        import networkx as nx

        full = graph.to_networkx()
        port_graph = full.subgraph(n for n in full if n[0] != "block")
        cycle = nx.find_cycle(port_graph)
        names: list[str] = []
        closers: list[str] = []
        loc = None
        for u, v in cycle:
            data = port_graph.edges[u, v]
            if data["kind"] == "wire":
                names.append(f"{u[1]}.{u[2]} -> {v[1]}.{v[2]}")
                loc = loc or data["loc"]
            else:
                closers.append(f"`{u[1]}` ({u[2]} -> {v[2]})")
        blocks = sorted({u[1] for u, _ in cycle})
        return AlgebraicLoopError(
            f"algebraic loop through blocks {', '.join(f'`{b}`' for b in blocks)}: "
            f"{'; '.join(names)}; closed by the direct feedthrough of "
            f"{', '.join(closers)}; break it with a block without feedthrough "
            f"(an integrator, a state or a delay)", loc,
            cycle=tuple(f"{u[1]}.{u[2]}" for u, _ in cycle))


def _call_order(insts: list[_Inst], drivers: Drivers,
                ) -> tuple[list[_Inst], list[tuple[int, int]]]:
    """The execution order: every output call (a block's ``output`` kernel, or one of its
    ``output_<port>`` kernels) after the calls computing the inputs it reads, ties kept
    in diagram order. Returns the blocks in the order of their first call (a block
    without outputs where the diagram has it) and the calls as (index in that block
    order, part: -1 for ``output``, else the per-output kernel's index). Acyclic once
    the port graph is: a call's inputs are declared for each output it computes."""
    index = {inst.spec.path: i for i, inst in enumerate(insts)}
    producer: dict[tuple[str, str], tuple[str, int]] = {}
    nodes: list[tuple[str, int]] = []
    needs: dict[tuple[str, int], tuple[str, ...]] = {}
    for inst in insts:
        path = inst.spec.path
        groups = inst.output_groups or [("", ())]
        k = 0
        for kname, computes in groups:
            part = -1 if kname in ("output", "") else k
            k += kname not in ("output", "")
            node = (path, part)
            nodes.append(node)
            # a block without outputs keeps the place its declared feedthrough gives it
            needs[node] = (group_reads(inst.block, computes, inst.reads) if computes else
                           tuple(n for n in inst.block.feedthrough
                                 if not isinstance(inst.block.feedthrough, dict)))
            for out in computes:
                producer[(path, out)] = node
    preds: dict[tuple[str, int], set[tuple[str, int]]] = {node: set() for node in nodes}
    for node, names in needs.items():
        for name in names:
            spath, sport, _conn = drivers[(node[0], name)]
            src = producer[(spath, sport)]
            if src != node:
                preds[node].add(src)
    rank = {node: (index[node[0]], node[1] if node[1] >= 0 else 1 << 30) for node in nodes}
    calls = lexicographic_order(preds, rank)
    paths = list(dict.fromkeys(p for p, _ in calls))
    where = {p: i for i, p in enumerate(paths)}
    by_path = {inst.spec.path: inst for inst in insts}
    groups_of = {inst.spec.path: inst.output_groups for inst in insts}
    order = [by_path[p] for p in paths]
    out = [(where[p], part) for p, part in calls if groups_of[p]]
    return order, out


def lexicographic_order(preds: dict[Any, Any], rank: dict[Any, Any]) -> list[Any]:
    """A topological order of the graph ``preds`` (node -> the nodes it comes after) that
    takes, whenever several nodes could come next, the one of least ``rank`` (unique per
    node): the order networkx's ``lexicographical_topological_sort`` gives with that key
    (the same algorithm: Kahn's, its ready nodes in a heap), on the standard library's
    ``graphlib``. Raises ``graphlib.CycleError`` on a cycle."""
    sorter = graphlib.TopologicalSorter(preds)
    sorter.prepare()
    ready = [(rank[n], i, n) for i, n in enumerate(sorter.get_ready())]
    heapq.heapify(ready)
    order, count = [], len(ready)
    while ready:
        _rank, _i, node = heapq.heappop(ready)
        order.append(node)
        sorter.done(node)
        for n in sorter.get_ready():
            heapq.heappush(ready, (rank[n], count, n))
            count += 1
    return order


def _backticked(text: str) -> str | None:
    m = re.search(r"`([^`]+)`", text)
    return m.group(1) if m else None
