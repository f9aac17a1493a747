"""YAML diagram files -> :class:`DiagramSpec`.

The format is documented in ``docs/diagram-format.md``. This module reads the main file,
its params files and subsystem files, substitutes ``$parameter`` references, applies
overrides (subsystem entries, scenario ``set:``, ``--set``) and flattens subsystems into
block paths (``primary/pump``). It converts only simulation settings to SI; block
parameters stay as written until compile time, where each field's unit is known.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import os
import re
from dataclasses import dataclass
from typing import Any

from rastflow.diagram.spec import (
    BlockSpec,
    Connection,
    DiagramSpec,
    ExposedPort,
    ParameterSpec,
    Value,
)
from rastflow.diagram.yamlio import LocDict, LocList, load_yaml_file, load_yaml_text
from rastflow.errors import DiagramError, Location, UnitError, closest
from rastflow.files import inside
from rastflow.units import factor_to_si, is_plain_number, non_si_unit

_ID = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")   # used with fullmatch: no trailing newline
_REF = re.compile(r"^\$([A-Za-z_][A-Za-z0-9_]*)$")

TOP_KEYS = {"version", "name", "description", "params", "parameters", "blocks", "subsystems",
            "connections", "ports", "aliases", "simulation"}
BLOCK_KEYS = {"id", "type", "params", "initial", "doc"}
SUBSYSTEM_KEYS = {"id", "file", "parameters", "params", "doc"}
CONNECTION_KEYS = {"from", "to"}
PARAMS_FILE_KEYS = {"version", "description", "parameters", "blocks"}
PARAMETER_KEYS = {"value", "source", "chosen", "calibrated", "doc", "unit"}
SCENARIO_KEYS = {"version", "name", "description", "set", "simulation", "metric"}
#: a variant diagram: another diagram with ``set:`` overrides under its own name
VARIANT_KEYS = {"version", "name", "description", "variant_of", "set"}

#: simulation keys -> (kind, SI unit). Kinds: time, float, int, str, rate, list.
SIMULATION_KEYS: dict[str, tuple[str, str]] = {
    "t_end": ("time", "s"),
    "dt": ("time", "s"),
    "solver": ("str", ""),
    "rtol": ("float", "1"),
    "atol": ("float", "1"),
    "max_step": ("time", "s"),
    "min_step": ("time", "s"),
    "seed": ("int", ""),
    "backend": ("str", ""),
    "initial": ("str", ""),
    "pin": ("list", ""),
    "steady_set": ("list", ""),
    "log": ("log", ""),
}
#: ``simulation.initial``: the states as written, or the steady state (rastflow.steady_state)
INITIAL_CHOICES = ("given", "steady")
LOG_KEYS = {"rate": ("rate", "Hz"), "signals": ("list", ""), "slow_rate": ("rate", "Hz"),
            "fast": ("list", "")}
SIMULATION_DEFAULTS: dict[str, Any] = {
    "t_end": 10.0, "solver": "rk4", "dt": 1e-3, "rtol": 1e-6, "atol": 1e-9, "seed": 0,
    "backend": "auto", "log_rate": None, "log_signals": None, "initial": "given", "pin": (),
    "steady_set": (), "log_slow_rate": None, "log_fast": (),
}

COMMAND_LINE = "command line"
#: a diagram's `name:`: a plain file name (it names the default output, NAME.mcap)
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}")


@dataclass(frozen=True)
class Override:
    """A ``target = value`` override; ``target`` split on dots (and ``/``)."""

    target: tuple[str, ...]
    value: Value
    text: str


class OverrideSyntaxError(DiagramError):
    """A ``--set`` that is not ``NAME=value``: a usage error (exit 2), not a bad diagram."""

    exit_code = 2


def _set_target(sets: LocDict, key, what: str) -> tuple[str, ...]:
    """The target of a ``set:`` key (``k``, ``block.param``, ``sub.block.param``,
    ``simulation.key``), or a located error for a key that names nothing."""
    parts = tuple(p for p in re.split(r"[./]", str(key)) if p)
    if not parts or not all(_ID.fullmatch(p) for p in parts):
        raise DiagramError(f"{what} key `{key}` must be NAME, block.param, sub.block.param "
                           f"or simulation.key", sets.key_locs.get(key, sets.loc),
                           key=str(key))
    return parts


def parse_override(text: str, source: str = COMMAND_LINE) -> Override:
    """Parse ``NAME=value`` as given to ``--set`` (the value is read as a YAML scalar)."""
    loc = Location(f"{source} (--set {text})")
    if "=" not in text:
        raise OverrideSyntaxError(f"override `{text}` must look like NAME=value", loc)
    target, _, raw = text.partition("=")
    target = target.strip()
    parts = tuple(p for p in re.split(r"[./]", target) if p)
    if not parts or not all(_ID.fullmatch(p) for p in parts):
        raise DiagramError(f"override target `{target}` must be NAME, block.param, "
                           f"sub.block.param or simulation.key", loc)
    value = load_yaml_text(raw, loc.file) if raw.strip() else ""
    return Override(parts, Value(value, loc), text)


def _not_another_kind(doc: LocDict) -> None:
    """A sweep or scenario file given where a diagram goes: say which it is (its keys would
    otherwise be refused one by one as unknown diagram keys)."""
    if not isinstance(doc, LocDict) or "blocks" in doc or "variant_of" in doc:
        return
    if "diagram" in doc and any(k in doc for k in ("design", "parameters", "metrics")):
        raise DiagramError("this is a sweep file (it names the `diagram` it sweeps), not a "
                           "diagram; run it with `rastflow sweep FILE`", doc.loc_of("diagram"))
    if "set" in doc and set(doc) <= SCENARIO_KEYS:       # (a variant's keys would not be)
        raise DiagramError("this looks like a scenario file (a `set` of overrides and no "
                           "`blocks`), not a diagram; give it as `--scenario FILE` beside "
                           "the diagram it sets", doc.loc_of("set"))


def load_diagram(path: str, overrides: tuple[str, ...] | list[str] = (),
                 scenario: str | None = None, confine_to: str | None = None) -> DiagramSpec:
    """Read ``path`` (and what it includes), apply ``scenario`` and ``--set`` ``overrides``.

    ``confine_to`` (a replay of a run file it does not trust): every file the diagram reads
    must be inside that folder, and block types that import a module are refused (see
    :attr:`DiagramSpec.confine_to`)."""
    path = os.fspath(path)
    files: dict[str, bytes] = {}
    root_dir = os.path.dirname(os.path.abspath(path))
    ctx = _Context(files=files, root_dir=root_dir,
                   confine_to=os.path.realpath(confine_to) if confine_to else None)
    doc = ctx.read(path, kind="diagram")
    _not_another_kind(doc)
    ovs: list[Override] = []
    metric: dict[str, Any] = {}
    variant: LocDict | None = None
    base_path = path
    seen = [os.path.abspath(path)]
    while "variant_of" in doc:
        # `variant_of: base.yaml` + `set:`: the base diagram with these overrides (the
        # variant's own come first, so a scenario and --set still win), under its own name
        _check_keys(doc, VARIANT_KEYS, "variant diagram")
        variant = variant or doc
        ref = doc.get("variant_of")
        if not isinstance(ref, str) or not ref.strip():
            raise DiagramError("`variant_of` must name a diagram file", doc.loc_of("variant_of"))
        base_path = os.path.join(os.path.dirname(base_path), ref)
        ctx.allowed(base_path, doc.loc_of("variant_of"), "`variant_of` diagram")
        if not os.path.isfile(base_path):
            raise DiagramError(f"`variant_of`: no diagram file {ref} (looked for "
                               f"{os.path.normpath(base_path)}, relative to this file)",
                               doc.loc_of("variant_of"))
        if os.path.abspath(base_path) in seen:
            raise DiagramError(f"`variant_of` cycle through {ref}", doc.loc_of("variant_of"))
        seen.append(os.path.abspath(base_path))
        sets = _need_mapping(doc.get("set"), doc.loc_of("set"), "variant `set`")
        ovs = [Override(_set_target(sets, key, "variant `set`"),
                        Value(raw, sets.loc_of(key)), f"{key}={raw}")
               for key, raw in sets.items()] + ovs
        doc = ctx.read(base_path, kind="diagram")
    if scenario is not None:
        scen = ctx.read(scenario, kind="scenario")
        _check_keys(scen, SCENARIO_KEYS, "scenario")
        sets = _need_mapping(scen.get("set"), scen.loc_of("set"), "scenario `set`")
        _need_mapping(scen.get("metric"), scen.loc_of("metric"), "scenario `metric`")
        for key, raw in sets.items():
            loc = sets.loc_of(key)
            parts = _set_target(sets, key, "scenario `set`")
            ovs.append(Override(parts, Value(raw, loc), f"{key}={raw}"))
        sim = _need_mapping(scen.get("simulation"), scen.loc_of("simulation"),
                            "scenario `simulation`")
        for key, raw in _flatten_mapping(sim):
            ovs.append(Override(("simulation",) + key, Value(raw, _deep_loc(sim, key)),
                                f"simulation.{'.'.join(key)}={raw}"))
        metric = dict(scen.get("metric") or {})
    cli = [parse_override(text) for text in overrides]
    ovs.extend(cli)
    sim_overrides = [o for o in ovs if o.target[0] == "simulation"]
    other = [o for o in ovs if o.target[0] != "simulation"]
    flattener = _Flattener(ctx)
    flat = flattener.flatten(doc, base_path, prefix="", overrides=other, stack=(base_path,))
    simulation, sim_locs, sim_written = _simulation(doc, sim_overrides, flattener.notes)
    top_params = tuple(ParameterSpec(name, value, value.note)
                       for name, value in flat.parameters.items())
    flattener.notes.extend(_unread_notes(cli, top_params, flat.blocks, flattener))
    named = variant if variant is not None else doc
    name = named.get("name")
    # the name is the default output file (NAME.mcap): a plain file name, never a path
    if name is not None and (not isinstance(name, str) or not _NAME.fullmatch(name)):
        raise DiagramError(f"`name` must be a plain name (letters, digits, `_`, `-`, `.`; "
                           f"not starting with `.`), not {name!r}: it names the default "
                           f"output file", named.loc_of("name"), key="name")
    return DiagramSpec(
        path=path,
        name=str(name or os.path.splitext(os.path.basename(path))[0]),
        blocks=tuple(flat.blocks),
        connections=tuple(flat.connections),
        simulation=simulation,
        simulation_locs=sim_locs,
        simulation_written=sim_written,
        parameters=top_params,
        aliases=flat.aliases,
        exposed=tuple(flat.exposed),
        files=files,
        overrides=tuple(overrides),
        scenario=scenario,
        metric=metric,
        description=str(named.get("description") or doc.get("description") or ""),
        confine_to=ctx.confine_to,
        notes=tuple(dict.fromkeys(flattener.notes)),
        subsystem_parameters=tuple(flattener.scoped),
    )


def _unread_notes(cli: list[Override], top_params, blocks, flattener: _Flattener) -> list[str]:
    """A note for each ``--set`` of a diagram (or subsystem) parameter that no block value,
    initial state or subsystem file choice reads (passed down or not): the run is as
    without it."""
    names = {p.name for p in top_params} | {p.name for p in flattener.scoped}
    read = set(flattener.read)
    for b in blocks:
        for value in (*b.params.values(), *b.initial.values()):
            read.update(value.origins)
    notes = []
    for ov in cli:
        name = ".".join(ov.target)
        if name in names and name not in read:
            notes.append(f"{ov.value.loc.file}: no block reads `{name}` (nothing uses "
                         f"`${ov.target[-1]}` there); the run is as without it")
    return notes


def diagram_hash(spec: DiagramSpec) -> str:
    """SHA-256 over every input file and override: same hash, same run."""
    h = hashlib.sha256()
    for name in sorted(spec.files):
        h.update(name.encode())
        h.update(b"\0")
        h.update(spec.files[name])
        h.update(b"\0")
    for text in spec.overrides:
        h.update(text.encode())
        h.update(b"\0")
    return h.hexdigest()


# -- internals --------------------------------------------------------------------------


@dataclass
class _Context:
    files: dict[str, bytes]
    root_dir: str
    confine_to: str | None = None

    def allowed(self, path: str, loc: Location | None, what: str) -> None:
        """Refuse ``path`` outside :attr:`confine_to` before anything looks at it."""
        if self.confine_to is not None and not inside(path, self.confine_to):
            raise DiagramError(f"{what} `{path}` is outside the files the run file carries; "
                               f"a replay reads nothing else unless told to "
                               f"(rastflow replay --trust)", loc)

    def key(self, path: str) -> str:
        full = os.path.abspath(path)
        try:
            rel = os.path.relpath(full, self.root_dir)
        except ValueError:  # pragma: no cover - other drive on Windows
            return full
        return rel if not rel.startswith("..") else full

    def read(self, path: str, kind: str) -> LocDict:
        self.allowed(path, None, f"{kind} file")
        doc, text = load_yaml_file(path)
        self.files[self.key(path)] = text.encode("utf-8")
        if not isinstance(doc, LocDict):
            raise DiagramError(f"a {kind} file must be a YAML mapping", Location(path, 1, 1))
        version = doc.get("version", None)
        if version is None:
            raise DiagramError(f"the {kind} file has no `version: 1` key", Location(path, 1, 1))
        if isinstance(version, bool) or version != 1:
            raise DiagramError(f"unsupported version {version!r}; this rastflow reads version 1",
                               doc.loc_of("version"), key="version")
        return doc


@dataclass
class _Flat:
    blocks: list[BlockSpec]
    connections: list[Connection]
    parameters: dict[str, Value]
    inputs: dict[str, list[str]]
    outputs: dict[str, str]
    aliases: dict[str, str]
    exposed: list[ExposedPort]


def _check_keys(mapping: LocDict, allowed: set[str], what: str) -> None:
    for key in mapping:
        if key not in allowed:
            near = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"; did you mean `{near[0]}`?" if near else \
                f"; allowed: {', '.join(sorted(allowed))}"
            raise DiagramError(f"unknown key `{key}` in {what}{hint}",
                               mapping.key_locs.get(key, mapping.loc), key=str(key))


def _need_mapping(value: Any, loc: Location, what: str) -> LocDict:
    if value is None:
        empty = LocDict()
        empty.loc, empty.key_locs, empty.value_locs = loc, {}, {}
        return empty
    if not isinstance(value, LocDict):
        raise DiagramError(f"{what} must be a mapping", loc)
    return value


def _need_list(value: Any, loc: Location, what: str) -> LocList:
    if value is None:
        empty = LocList()
        empty.loc, empty.item_locs = loc, []
        return empty
    if not isinstance(value, LocList):
        raise DiagramError(f"{what} must be a list", loc)
    return value


def _parameter_value(raw: Any, loc: Location, name: str) -> Value:
    """A parameter entry: a plain value or ``{value:, source:|chosen:|calibrated:, doc:}``."""
    if isinstance(raw, LocDict):
        _check_keys(raw, PARAMETER_KEYS, f"parameter `{name}`")
        if "value" not in raw:
            raise DiagramError(f"parameter `{name}` has no `value`", raw.loc, key=name)
        notes = [f"{k}: {raw[k]}" for k in ("source", "chosen", "calibrated") if k in raw]
        if "doc" in raw:
            notes.append(str(raw["doc"]))
        value = raw["value"]
        if "unit" in raw:
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise DiagramError(f"parameter `{name}`: `unit` goes with a plain number "
                                   f"`value`; write the quantity as one string instead",
                                   raw.loc_of("unit"), key=name)
            value = f"{value!r} {raw['unit']}"
        return Value(value, raw.loc_of("value"), note="; ".join(notes))
    return Value(raw, loc)


def _typed_on_command_line(ov: Override) -> bool:
    """``ov`` is a ``--set`` as the user typed it (or its pass-down into a subsystem), not a
    value that reaches a subsystem through its entry's ``parameters:``."""
    return str(ov.value.loc.file) == f"{COMMAND_LINE} (--set {ov.text})"


def _resolved_raw(raw: Any, parameters: dict[str, Value]) -> Any:
    """``raw`` with ``$name`` references followed through ``parameters`` (as written, not
    yet converted), for the note below."""
    for _ in range(len(parameters) + 1):
        ref = _REF.fullmatch(raw) if isinstance(raw, str) else None
        if ref is None or ref.group(1) not in parameters:
            break
        raw = parameters[ref.group(1)].raw
    return raw


class _LastTyped:
    """Per target, the value the diagram gives it (its file, a subsystem entry, a variant
    or scenario ``set:``) and the last override, if the user typed it on the command line
    (a later override wins, so a note is for what is used)."""

    def __init__(self) -> None:
        self.given: dict[Any, Value] = {}
        self.typed: dict[Any, Override] = {}

    def add(self, key: Any, ov: Override) -> None:
        if _typed_on_command_line(ov):
            self.typed[key] = ov
        else:
            self.given[key] = ov.value
            self.typed.pop(key, None)


def _bare_number_note(ov: Override, old: Any) -> str | None:
    """A note for ``--set NAME=850`` over a value the diagram writes in another unit than
    SI (``850 lbf``): a bare number is read in SI, which the user may not have meant."""
    if not is_plain_number(ov.value.raw):
        return None
    unit = non_si_unit(old)
    if unit is None:
        return None
    name, _, typed = ov.text.partition("=")
    try:        # what the SI number is in the diagram's unit: 850 (N) is 191.1 lbf
        here = f"here {typed.strip()} = {float(ov.value.raw) / factor_to_si(unit):.4g} {unit}; "
    except Exception:  # noqa: BLE001 - pint raises several types; a note never fails a load
        here = ""
    return (f"{ov.value.loc.file}: a number without a unit is read in SI units ({here}not in "
            f"{unit}, as the diagram writes `{name.strip()}`); write \"{name.strip()}="
            f"{typed.strip()} {unit}\" if {unit} was meant")


class _Flattener:
    def __init__(self, ctx: _Context):
        self.ctx = ctx
        #: what the user may want to know about the overrides (the CLI prints them)
        self.notes: list[str] = []
        #: (block path, param) -> the block overrides, for the notes
        self._block_sets = _LastTyped()
        #: every subsystem's diagram parameters, as --set names them (``sub.name``)
        self.scoped: list[ParameterSpec] = []
        #: the parameters that choose a subsystem's file (``file: $name``), by their origins
        self.read: set[str] = set()

    def flatten(self, doc: LocDict, path: str, prefix: str, overrides: list[Override],
                stack: tuple[str, ...]) -> _Flat:
        _check_keys(doc, TOP_KEYS, "diagram")
        base_dir = os.path.dirname(path)
        parameters, file_block_params = self._parameters(doc, base_dir)
        blocks_raw = _need_list(doc.get("blocks"), doc.loc_of("blocks"), "`blocks`")
        subs_raw = _need_list(doc.get("subsystems"), doc.loc_of("subsystems"), "`subsystems`")

        block_entries: dict[str, LocDict] = {}
        sub_entries: dict[str, LocDict] = {}
        for i, entry in enumerate(blocks_raw):
            entry = _need_mapping(entry, blocks_raw.loc_of(i), "a block entry")
            _check_keys(entry, BLOCK_KEYS, "block entry")
            bid = self._id(entry, "block")
            if bid in block_entries:
                raise DiagramError(f"block id `{bid}` is used twice (first at line "
                                   f"{block_entries[bid].loc.line})", entry.loc_of("id"),
                                   key=bid)
            block_entries[bid] = entry
        for i, entry in enumerate(subs_raw):
            entry = _need_mapping(entry, subs_raw.loc_of(i), "a subsystem entry")
            _check_keys(entry, SUBSYSTEM_KEYS, "subsystem entry")
            sid = self._id(entry, "subsystem")
            if sid in block_entries or sid in sub_entries:
                raise DiagramError(f"id `{sid}` is used twice", entry.loc_of("id"), key=sid)
            sub_entries[sid] = entry

        # Sort overrides: this scope's parameters, block params, subsystem pass-downs.
        param_over: dict[str, Value] = {}
        block_over: dict[str, dict[str, Value]] = {}
        param_sets = _LastTyped()
        sub_over: dict[str, list[Override]] = {sid: [] for sid in sub_entries}
        for ov in overrides:
            head = ov.target[0]
            if len(ov.target) == 1:
                if head not in parameters:
                    near = closest(head, parameters)
                    hint = f"; did you mean `{near}`?" if near else ""
                    scope = f" of subsystem `{prefix.rstrip('/')}`" if prefix else ""
                    raise DiagramError(f"unknown diagram parameter `{head}`{scope} in override "
                                       f"`{ov.text}`{hint}", ov.value.loc, key=head)
                param_over[head] = ov.value
                param_sets.add(head, ov)
            elif head in block_entries and len(ov.target) == 2:
                block_over.setdefault(head, {})[ov.target[1]] = ov.value
                self._block_sets.add((prefix + head, ov.target[1]), ov)
            elif head in sub_entries:
                sub_over[head].append(Override(ov.target[1:], ov.value, ov.text))
            elif head in block_entries:
                raise DiagramError(f"override `{ov.text}`: `{head}` is a block; name one of "
                                   f"its parameters as {head}.<param>", ov.value.loc, key=head)
            else:
                known = list(block_entries) + list(sub_entries) + list(parameters)
                near = difflib.get_close_matches(head, known, n=1)
                hint = f"; did you mean `{near[0]}`?" if near else ""
                raise DiagramError(f"override `{ov.text}` names no parameter, block or "
                                   f"subsystem `{head}`{hint}", ov.value.loc, key=head)

        for bid, values in file_block_params.items():
            if bid not in block_entries:
                first = next(iter(values.values()))
                near = difflib.get_close_matches(bid, block_entries, n=1)
                hint = f"; did you mean `{near[0]}`?" if near else ""
                raise DiagramError(f"params file names block `{bid}`, which this diagram does "
                                   f"not have{hint}", first.loc, key=bid)
        if prefix and "simulation" in doc:
            raise DiagramError("a subsystem file cannot set `simulation`; the including "
                               "diagram's settings apply", doc.key_locs["simulation"],
                               key="simulation")
        for name, ov in param_sets.typed.items():
            given = param_sets.given.get(name, parameters[name])
            note = _bare_number_note(ov, _resolved_raw(given.raw, parameters))
            if note:
                self.notes.append(note)
        for name, value in param_over.items():
            parameters[name] = Value(value.raw, value.loc, note=f"overridden at {value.loc}",
                                     origins=value.origins)
        if not prefix:
            # the top level's parameters are the names --set and with_params take
            parameters = {name: dataclasses.replace(value, origins=(name,))
                          for name, value in parameters.items()}
        else:
            # and a subsystem's as `sub.name`, beside the top-level ones passed down to it
            dotted = prefix.rstrip("/").replace("/", ".")
            parameters = {name: dataclasses.replace(
                value, origins=value.origins + (f"{dotted}.{name}",))
                for name, value in parameters.items()}
        parameters = self._resolve_parameters(parameters)
        if prefix:
            self.scoped.extend(ParameterSpec(f"{dotted}.{name}", value, value.note)
                               for name, value in parameters.items())

        flat = _Flat([], [], parameters, {}, {}, {}, [])
        for bid, entry in block_entries.items():
            flat.blocks.append(self._block(entry, bid, prefix, parameters,
                                           file_block_params.get(bid, {}),
                                           block_over.get(bid, {})))
        sub_ports: dict[str, _Flat] = {}
        for sid, entry in sub_entries.items():
            sub_flat = self._subsystem(entry, sid, base_dir, prefix, parameters,
                                       sub_over[sid], stack)
            sub_ports[sid] = sub_flat
            flat.blocks.extend(sub_flat.blocks)
            flat.connections.extend(sub_flat.connections)
            flat.exposed.extend(sub_flat.exposed)
            for alias, target in sub_flat.aliases.items():
                flat.aliases[f"{sid}/{alias}"] = target

        endpoints = _Endpoints(prefix, block_entries, sub_ports)
        conns = _need_list(doc.get("connections"), doc.loc_of("connections"), "`connections`")
        for i, entry in enumerate(conns):
            entry = _need_mapping(entry, conns.loc_of(i), "a connection")
            _check_keys(entry, CONNECTION_KEYS, "connection")
            for key in ("from", "to"):
                if key not in entry:
                    raise DiagramError(f"connection has no `{key}`", entry.loc, key=key)
            src_loc = entry.loc_of("from")
            srcs = endpoints.output(entry["from"], src_loc)
            targets = entry["to"]
            targets = targets if isinstance(targets, LocList) else [targets]
            for j, target in enumerate(targets):
                tloc = targets.loc_of(j) if isinstance(targets, LocList) else entry.loc_of("to")
                for dst in endpoints.inputs(target, tloc):
                    flat.connections.append(Connection(srcs, dst, tloc, src_loc))

        ports = _need_mapping(doc.get("ports"), doc.loc_of("ports"), "`ports`")
        _check_keys(ports, {"inputs", "outputs"}, "`ports`")
        ins = _need_mapping(ports.get("inputs"), ports.loc_of("inputs"), "`ports.inputs`")
        for name, target in ins.items():
            self._port_name(name, ins.key_locs[name])
            targets = target if isinstance(target, LocList) else [target]
            flat.inputs[name] = []
            for j, tgt in enumerate(targets):
                tloc = targets.loc_of(j) if isinstance(targets, LocList) else ins.loc_of(name)
                for inner in endpoints.inputs(tgt, tloc):
                    flat.inputs[name].append(inner)
                    flat.exposed.append(ExposedPort(inner, "input", tloc))
        outs = _need_mapping(ports.get("outputs"), ports.loc_of("outputs"), "`ports.outputs`")
        for name, src in outs.items():
            self._port_name(name, outs.key_locs[name])
            flat.outputs[name] = endpoints.output(src, outs.loc_of(name))
            flat.exposed.append(ExposedPort(flat.outputs[name], "output", outs.loc_of(name)))
        aliases = _need_mapping(doc.get("aliases"), doc.loc_of("aliases"), "`aliases`")
        for name, src in aliases.items():
            self._port_name(name, aliases.key_locs[name])
            flat.aliases[name] = endpoints.output(src, aliases.loc_of(name))
        return flat

    # -- pieces ------------------------------------------------------------------------
    def _id(self, entry: LocDict, what: str) -> str:
        if "id" not in entry:
            raise DiagramError(f"{what} entry has no `id`", entry.loc, key="id")
        bid = entry["id"]
        if not isinstance(bid, str) or not _ID.fullmatch(bid):
            raise DiagramError(f"{what} id {bid!r} must be a name of letters, digits and `_`",
                               entry.loc_of("id"), key="id")
        return bid

    def _port_name(self, name: Any, loc: Location) -> None:
        if not isinstance(name, str) or not _ID.fullmatch(name):
            raise DiagramError(f"port name {name!r} must be a name of letters, digits and `_`",
                               loc)

    def _parameters(self, doc: LocDict, base_dir: str
                    ) -> tuple[dict[str, Value], dict[str, dict[str, Value]]]:
        """Diagram parameters (params files, then inline) and params-file block values."""
        parameters: dict[str, Value] = {}
        block_params: dict[str, dict[str, Value]] = {}
        files = doc.get("params")
        if files is not None:
            files = files if isinstance(files, LocList) else [files]
            for j, fname in enumerate(files):
                floc = files.loc_of(j) if isinstance(files, LocList) else doc.loc_of("params")
                if not isinstance(fname, str):
                    raise DiagramError("`params` lists file names", floc, key="params")
                fpath = os.path.join(base_dir, fname)
                self.ctx.allowed(fpath, floc, "params file")
                if not os.path.exists(fpath):
                    raise DiagramError(f"params file `{fname}` not found (looked for "
                                       f"{os.path.normpath(fpath)}, relative to this file)",
                                       floc, key="params")
                pdoc = self.ctx.read(fpath, kind="params")
                _check_keys(pdoc, PARAMS_FILE_KEYS, "params file")
                pmap = _need_mapping(pdoc.get("parameters"), pdoc.loc_of("parameters"),
                                     "`parameters`")
                for name, raw in pmap.items():
                    if not isinstance(name, str) or not _ID.fullmatch(name):
                        raise DiagramError(f"parameter name {name!r} must be a name of "
                                           f"letters, digits and `_`", pmap.key_locs[name])
                    if name in parameters:
                        raise DiagramError(f"parameter `{name}` is defined twice (also at "
                                           f"{parameters[name].loc})", pmap.key_locs[name],
                                           key=name)
                    parameters[name] = _parameter_value(raw, pmap.loc_of(name), name)
                bmap = _need_mapping(pdoc.get("blocks"), pdoc.loc_of("blocks"), "`blocks`")
                for bid, values in bmap.items():
                    values = _need_mapping(values, bmap.loc_of(bid), f"`blocks.{bid}`")
                    for pname, raw in values.items():
                        block_params.setdefault(bid, {})[pname] = \
                            _parameter_value(raw, values.loc_of(pname), f"{bid}.{pname}")
        inline = _need_mapping(doc.get("parameters"), doc.loc_of("parameters"), "`parameters`")
        for name, raw in inline.items():
            if not isinstance(name, str) or not _ID.fullmatch(name):
                raise DiagramError(f"parameter name {name!r} must be a name of letters, "
                                   f"digits and `_`", inline.key_locs[name])
            if name in parameters:
                raise DiagramError(f"parameter `{name}` is defined twice (also at "
                                   f"{parameters[name].loc})", inline.key_locs[name], key=name)
            parameters[name] = _parameter_value(raw, inline.loc_of(name), name)
        return parameters, block_params

    def _resolve_parameters(self, parameters: dict[str, Value]) -> dict[str, Value]:
        resolved: dict[str, Value] = {}

        def resolve(name: str, chain: tuple[str, ...]) -> Value:
            if name in resolved:
                return resolved[name]
            value = parameters[name]
            ref = _REF.fullmatch(value.raw) if isinstance(value.raw, str) else None
            if ref:
                target = ref.group(1)
                if target in chain:
                    cycle = chain[chain.index(target):] + (target,)
                    raise DiagramError(f"parameter `{name}` refers to itself through "
                                       f"{' -> '.join(cycle)}", value.loc, key=name)
                if target not in parameters:
                    raise self._unknown_ref(target, parameters, value.loc)
                inner = resolve(target, chain + (target,))
                value = Value(inner.raw, inner.loc, used_at=value.loc, note=value.note or
                              inner.note, via=f"${target}",
                              origins=value.origins + inner.origins)
            resolved[name] = value
            return value

        for name in parameters:
            resolve(name, (name,))
        return resolved

    def _unknown_ref(self, name: str, parameters: dict[str, Value], loc: Location):
        near = difflib.get_close_matches(name, parameters, n=1)
        hint = f"; did you mean `${near[0]}`?" if near else ""
        return DiagramError(f"unknown parameter `${name}`{hint}", loc, key=name)

    def _value(self, raw: Any, loc: Location, parameters: dict[str, Value]) -> Value:
        if isinstance(raw, str):
            ref = _REF.fullmatch(raw)
            if ref:
                name = ref.group(1)
                if name not in parameters:
                    raise self._unknown_ref(name, parameters, loc)
                target = parameters[name]
                return Value(target.raw, target.loc, used_at=loc, note=target.note,
                             via=f"${name}", origins=target.origins)
            if "$" in raw:
                raise DiagramError(f"{raw!r}: a parameter reference must be the whole value, "
                                   f"like `$tension_set`", loc)
        if isinstance(raw, (LocDict, dict)):
            raise DiagramError("a parameter value must be a number, string or list", loc)
        if isinstance(raw, LocList):
            return Value([self._value(item, raw.loc_of(i), parameters).raw
                          for i, item in enumerate(raw)], loc)
        return Value(raw, loc)

    def _block(self, entry: LocDict, bid: str, prefix: str, parameters: dict[str, Value],
               file_params: dict[str, Value], overrides: dict[str, Value]) -> BlockSpec:
        if "type" not in entry:
            raise DiagramError(f"block `{bid}` has no `type`", entry.loc, key="type")
        btype = entry["type"]
        if not isinstance(btype, str):
            raise DiagramError(f"block `{bid}`: `type` must be a string", entry.loc_of("type"))
        params: dict[str, Value] = {}
        for name, value in file_params.items():
            params[name] = self._value(value.raw, value.loc, parameters)
            if value.note:
                params[name] = Value(params[name].raw, params[name].loc, params[name].used_at,
                                     value.note, params[name].via, params[name].origins)
        raw_params = _need_mapping(entry.get("params"), entry.loc_of("params"),
                                   f"`params` of block `{bid}`")
        for name, raw in raw_params.items():
            params[str(name)] = self._value(raw, raw_params.loc_of(name), parameters)
        for name, value in overrides.items():
            typed = self._block_sets.typed.get((prefix + bid, name))
            given = self._block_sets.given.get((prefix + bid, name), params.get(name))
            if typed is not None and given is not None:
                note = _bare_number_note(typed, _resolved_raw(given.raw, parameters))
                if note:
                    self.notes.append(note)
            params[name] = self._value(value.raw, value.loc, parameters)
        initial: dict[str, Value] = {}
        raw_init = _need_mapping(entry.get("initial"), entry.loc_of("initial"),
                                 f"`initial` of block `{bid}`")
        for name, raw in raw_init.items():
            initial[str(name)] = self._value(raw, raw_init.loc_of(name), parameters)
        return BlockSpec(path=prefix + bid, type=btype, params=params, initial=initial,
                         loc=entry.loc, type_loc=entry.loc_of("type"))

    def _subsystem(self, entry: LocDict, sid: str, base_dir: str, prefix: str,
                   parameters: dict[str, Value], overrides: list[Override],
                   stack: tuple[str, ...]) -> _Flat:
        if "file" not in entry or not isinstance(entry["file"], str):
            raise DiagramError(f"subsystem `{sid}` needs `file: path.yaml`", entry.loc,
                               key="file")
        fname = entry["file"]
        if fname.startswith("$"):
            # `file: $name`: a diagram parameter picks the subsystem (one edit or one --set
            # swaps, e.g., the tension sensing); the name must be a string parameter
            chosen = self._value(fname, entry.loc_of("file"), parameters)
            self.read.update(chosen.origins)
            if not isinstance(chosen.raw, str):
                raise DiagramError(f"subsystem `{sid}`: `file: {fname}` must name a file, "
                                   f"not {chosen.raw!r}", chosen.loc, key="file")
            fname = chosen.raw
        fpath = os.path.normpath(os.path.join(base_dir, fname))
        self.ctx.allowed(fpath, entry.loc_of("file"), "subsystem file")
        if not os.path.exists(fpath):
            raise DiagramError(f"subsystem file `{fname}` not found (looked for {fpath}, "
                               f"relative to this file)", entry.loc_of("file"), key="file")
        if os.path.abspath(fpath) in map(os.path.abspath, stack):
            raise DiagramError(f"subsystem `{sid}` includes itself ({' -> '.join(stack)})",
                               entry.loc_of("file"), key="file")
        sub_doc = self.ctx.read(fpath, kind="subsystem")
        entry_overrides: list[Override] = []
        pmap = _need_mapping(entry.get("parameters"), entry.loc_of("parameters"),
                             f"`parameters` of subsystem `{sid}`")
        for name, raw in pmap.items():
            value = self._value(raw, pmap.loc_of(name), parameters)
            entry_overrides.append(Override((str(name),), value, f"{sid}.{name}"))
        bmap = _need_mapping(entry.get("params"), entry.loc_of("params"),
                             f"`params` of subsystem `{sid}`")
        for name, raw in bmap.items():
            parts = tuple(p for p in re.split(r"[./]", str(name)) if p)
            if len(parts) < 2:
                raise DiagramError(f"subsystem `{sid}`: `params` keys are block.param "
                                   f"(use `parameters` for diagram parameters)",
                                   bmap.key_locs[name], key=str(name))
            value = self._value(raw, bmap.loc_of(name), parameters)
            entry_overrides.append(Override(parts, value, f"{sid}.{name}"))
        return self.flatten(sub_doc, fpath, prefix + sid + "/", entry_overrides + overrides,
                            stack + (fpath,))


class _Endpoints:
    """Resolves ``block.port`` / ``sub.port`` text in one scope to flat ``path.port``."""

    def __init__(self, prefix: str, blocks: dict[str, Any], subs: dict[str, _Flat]):
        self.prefix = prefix
        self.blocks = blocks
        self.subs = subs

    def _split(self, text: Any, loc: Location) -> tuple[str, str]:
        if text is None or text == "":
            raise DiagramError("the endpoint is empty; write block.port", loc)
        if not isinstance(text, str) or text.count(".") != 1:
            shown = f"`{text}`" if isinstance(text, str | int | float) else \
                f"a {type(text).__name__}"
            raise DiagramError(f"endpoint {shown} must look like block.port", loc)
        owner, port = text.split(".")
        if owner not in self.blocks and owner not in self.subs:
            near = difflib.get_close_matches(owner, list(self.blocks) + list(self.subs), n=1)
            hint = f"; did you mean `{near[0]}`?" if near else ""
            raise DiagramError(f"no block or subsystem `{owner}` (in `{text}`){hint}", loc,
                               key=owner)
        return owner, port

    def output(self, text: Any, loc: Location) -> str:
        owner, port = self._split(text, loc)
        if owner in self.subs:
            outs = self.subs[owner].outputs
            if port not in outs:
                raise _sub_port_error(owner, port, outs, "output", loc)
            return outs[port]
        return f"{self.prefix}{owner}.{port}"

    def inputs(self, text: Any, loc: Location) -> list[str]:
        owner, port = self._split(text, loc)
        if owner in self.subs:
            ins = self.subs[owner].inputs
            if port not in ins:
                raise _sub_port_error(owner, port, ins, "input", loc)
            return list(ins[port])
        return [f"{self.prefix}{owner}.{port}"]


def _sub_port_error(owner: str, port: str, known, kind: str, loc: Location) -> DiagramError:
    near = difflib.get_close_matches(port, known, n=1)
    hint = f"; did you mean `{near[0]}`?" if near else \
        (f"; it exposes {', '.join(known)}" if known else "; it exposes none")
    return DiagramError(f"subsystem `{owner}` exposes no {kind} `{port}`{hint}", loc, key=port)


def _flatten_mapping(mapping: dict, prefix: tuple[str, ...] = ()):
    for key, value in mapping.items():
        if isinstance(value, dict) and key == "log":
            yield from _flatten_mapping(value, prefix + (str(key),))
        else:
            yield prefix + (str(key),), value


def _deep_loc(mapping: LocDict, key: tuple[str, ...]) -> Location:
    node = mapping
    for part in key[:-1]:
        node = node[part]
    return node.loc_of(key[-1]) if isinstance(node, LocDict) else mapping.loc


def _simulation(doc: LocDict, overrides: list[Override], notes: list[str] | None = None
                ) -> tuple[dict[str, Any], dict[str, Location], dict[str, Any]]:
    """The settings (SI), where each was written and how (``"2 kHz"``); ``notes`` gets a
    note for a bare number typed over a setting the diagram writes in another unit
    (``dt: 1 ms``)."""
    from rastflow.units import to_si

    sim = _need_mapping(doc.get("simulation"), doc.loc_of("simulation"), "`simulation`")
    _check_keys(sim, set(SIMULATION_KEYS), "`simulation`")
    entries: list[tuple[tuple[str, ...], Any, Location]] = []
    for key, raw in sim.items():
        if key == "log":
            log = _need_mapping(raw, sim.loc_of("log"), "`simulation.log`")
            _check_keys(log, set(LOG_KEYS), "`simulation.log`")
            for lkey, lraw in log.items():
                entries.append((("log", lkey), lraw, log.loc_of(lkey)))
        else:
            entries.append(((key,), raw, sim.loc_of(key)))
    for ov in overrides:
        key = ov.target[1:]
        if not key or (key[0] not in SIMULATION_KEYS) or (key[0] == "log" and (
                len(key) != 2 or key[1] not in LOG_KEYS)) or (key[0] != "log" and len(key) != 1):
            allowed = sorted(set(SIMULATION_KEYS) - {"log"}) + [f"log.{k}" for k in LOG_KEYS]
            raise DiagramError(f"unknown simulation setting `{'.'.join(key)}` in override "
                               f"`{ov.text}`; known: {', '.join(allowed)}", ov.value.loc)
        entries.append((key, ov.value.raw, ov.value.loc))
    if notes is not None:
        sets = _LastTyped()
        for key, raw, loc in entries[:len(entries) - len(overrides)]:
            sets.given[key] = Value(raw, loc)
        for ov in overrides:
            sets.add(ov.target[1:], ov)
        for key, ov in sets.typed.items():
            given = sets.given.get(key)
            note = _bare_number_note(ov, given.raw) if given is not None else None
            if note:
                notes.append(note)

    out = dict(SIMULATION_DEFAULTS)
    locs: dict[str, Location] = {}
    written: dict[str, Any] = {}
    for key, raw, loc in entries:
        if key[0] == "log":
            kind, unit = LOG_KEYS[key[1]]
            name = f"log_{key[1]}"
        else:
            kind, unit = SIMULATION_KEYS[key[0]]
            name = key[0]
        what = f"simulation.{'.'.join(key)}"
        try:
            if kind in ("time", "float", "rate"):
                value: Any = to_si(raw, unit, what=what)
                if not value > 0:
                    raise DiagramError(f"{what} must be positive, not {raw!r}", loc, key=name)
            elif kind == "int":
                if isinstance(raw, bool) or not isinstance(raw, int) or raw < 0:
                    raise DiagramError(f"{what} must be a non-negative integer, not {raw!r}",
                                       loc, key=name)
                value = raw
            elif kind == "str":
                if not isinstance(raw, str):
                    raise DiagramError(f"{what} must be a name, not {raw!r}", loc, key=name)
                if name == "initial" and raw not in INITIAL_CHOICES:
                    raise DiagramError(f"{what} must be one of {', '.join(INITIAL_CHOICES)}, "
                                       f"not {raw!r}", loc, key=name)
                value = raw
            else:  # list of signals
                if isinstance(raw, str):
                    raw = [s.strip() for s in raw.split(",") if s.strip()]
                if not isinstance(raw, list) or not all(isinstance(s, str) for s in raw):
                    kind_of = {"pin": "block.state names",
                               "steady_set": "NAME=VALUE settings"}.get(name, "block.port names")
                    raise DiagramError(f"{what} must be a list of {kind_of}", loc, key=name)
                value = tuple(raw)
        except UnitError as exc:
            raise DiagramError(exc.message, loc, key=name) from None
        out[name] = value
        locs[name] = loc
        written[name] = raw
    return out, locs, written
