"""JSON Schemas (draft 2020-12) of the YAML files, for editors and YAML language servers.

:func:`diagram_schema` covers diagram and subsystem files, :func:`params_file_schema` params
files and :func:`scenario_schema` scenario files (``rastflow schema --kind ...`` prints
them). Point an editor at one with a first-line comment such as
``# yaml-language-server: $schema=diagram.schema.json``.

Nothing here is a second list of the format. The keys of each mapping are the loader's own
key sets (:data:`rastflow.diagram.parse.TOP_KEYS` and friends) with ``additionalProperties:
false`` wherever the loader rejects unknown keys; simulation settings carry the kind and SI
unit of :data:`~rastflow.diagram.parse.SIMULATION_KEYS`; block ``type`` is an enum of
:func:`rastflow.registry.block_types` (or ``module:Class``), and each type's ``params`` and
``initial`` come from :func:`rastflow.model.catalogue.describe_block`. What this module adds is a
one-line meaning per key. A key the loader accepts but that has no meaning here still
appears, described as :data:`UNDESCRIBED` (a test fails on it), so the schema never
rejects a file the loader reads because a key was added to the loader.

The schema is at most as the loader, except that it asks quantity strings to start
with a number (``"850 lbf"``; pint would also read a bare ``"kg"``) and parameter names in
params files to be names (the loader checks that for inline ``parameters`` only) and a
diagram's ``name`` to be a string (the loader takes ``str()`` of anything).
"""

from __future__ import annotations

from typing import Any

from rastflow.block import NUMERIC_KINDS
from rastflow.diagram.parse import (
    _ID,
    _REF,
    BLOCK_KEYS,
    CONNECTION_KEYS,
    LOG_KEYS,
    PARAMETER_KEYS,
    PARAMS_FILE_KEYS,
    SCENARIO_KEYS,
    SIMULATION_DEFAULTS,
    SIMULATION_KEYS,
    SUBSYSTEM_KEYS,
    TOP_KEYS,
    VARIANT_KEYS,
)
from rastflow.model.catalogue import FROM_DEFAULTS, describe_block
from rastflow.registry import block_types

DIALECT = "https://json-schema.org/draft/2020-12/schema"

#: the description of a key the loader accepts but this module does not describe yet.
UNDESCRIBED = "(not described in rastflow.model.schema yet)"

#: keys of a `ports:` mapping (a literal in ``parse.py``, which has no constant for it).
PORTS_KEYS = ("inputs", "outputs")

_NAME = _ID.pattern[1:-1]                       # a name: letters, digits, `_`
_ENDPOINT = rf"^{_NAME}\.{_NAME}$"              # block.port or sub.port
_TARGET = rf"^{_NAME}(?:[./]{_NAME})*$"         # an override target, dots or slashes
_BLOCK_PARAM = rf"^{_NAME}(?:[./]{_NAME})+$"    # block.param, sub.block.param
_MODULE_CLASS = rf"^{_NAME}(?:\.{_NAME})*:{_NAME}$"
_FILE_CLASS = rf"^[^:]+\.py:{_NAME}$"
_NUMBER = r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"

_REF_STRING = {"type": "string", "pattern": _REF.pattern,
               "description": "a diagram parameter, `$name`"}
_QUANTITY = {"type": "string", "pattern": rf"^\s*{_NUMBER}[^$]*$",
             "description": "a number and a unit, like \"850 lbf\" (converted once to SI)"}
_PLAIN_STRING = {"type": "string", "pattern": r"^[^$]*$"}

_TOP = {
    "version": "format version; must be 1",
    "name": "diagram name, used for the run and its MCAP file (default: the file name)",
    "description": "free text describing the diagram",
    "params": "params file or list of params files (relative to this file), read before "
              "`parameters`; they supply parameters and per-block values",
    "parameters": "named diagram parameters, used in values as `$name`; a value or "
                  "{value, source | chosen | calibrated, doc}",
    "blocks": "the blocks of this diagram: {id, type, params, initial, doc}",
    "subsystems": "other diagram files included as subsystems: {id, file, parameters, "
                  "params, doc}; their blocks get paths `id/block`",
    "connections": "wires from an output to one or more inputs: {from: block.port, to: "
                   "block.port or a list}",
    "ports": "the ports a subsystem file exposes to the diagram that includes it: inputs "
             "(name -> block.port or a list) and outputs (name -> block.port); unused in "
             "the top-level file",
    "aliases": "extra names for output signals: alias -> block.port (honoured in the "
               "top-level file only)",
    "simulation": "run settings (t_end, dt, solver, tolerances, seed, log); quantities are "
                  "converted to SI",
    "variant_of": "a variant diagram: the diagram file (relative to this one) it changes; "
                  "with `set:` and, besides, only version, name and description",
    "set": "a variant's overrides, as --set: NAME, block.param or sub.block.param -> value",
}
_BLOCK = {
    "id": "block name, unique in this file; inside subsystem `sub` its path is `sub/id` "
          "and its MCAP topic `/sub/id`",
    "type": "a registered block type (`rastflow blocks` lists them) or `module:Class`",
    "params": "parameter values: numbers (SI), quantity strings like \"850 lbf\", or "
              "`$name`",
    "initial": "initial values of states by name (default 0), converted to the state's unit",
    "doc": "free text, ignored by the loader",
}
_SUBSYSTEM = {
    "id": "subsystem name, unique among the blocks and subsystems of this file",
    "file": "the subsystem's diagram file, relative to this file",
    "parameters": "values for the subsystem file's own `parameters` (name -> value or "
                  "`$name` of this file)",
    "params": "values for parameters of blocks inside the subsystem: `block.param` (or "
              "`sub.block.param`) -> value",
    "doc": "free text, ignored by the loader",
}
_CONNECTION = {
    "from": "the driving output, `block.port` (or `sub.port` for a subsystem's output)",
    "to": "the driven input(s), `block.port` or a list of them",
}
_PORTS = {
    "inputs": "exposed inputs: name -> block.port (or a list: one input feeding several)",
    "outputs": "exposed outputs: name -> block.port",
}
_PARAMETER = {
    "value": "the value: a number (SI), a quantity string like \"850 lbf\", a list, or "
             "`$name` of another parameter",
    "source": "where the number comes from (datasheet, paper, drawing)",
    "chosen": "why this value was chosen",
    "calibrated": "how the value was fitted, and against what",
    "doc": "what the parameter means",
    "unit": "accepted and ignored by the loader: put the unit in `value` (\"850 lbf\"); a "
            "bare number is read as SI",
}
_PARAMS_FILE = {
    "version": "format version; must be 1",
    "description": "free text describing the parameter set",
    "parameters": "named parameters, as in a diagram's `parameters`",
    "blocks": "per-block values: block id -> {param: value}; used as defaults by the blocks "
              "of that id in the diagram naming this file (its inline `params` win)",
}
_SCENARIO = {
    "version": "format version; must be 1",
    "name": "scenario name",
    "description": "free text describing the scenario",
    "set": "overrides, as with `--set`: NAME, block.param, sub.block.param, sub.param or "
           "simulation.key -> value",
    "simulation": "simulation settings that replace the diagram's",
    "metric": "free-form mapping handed to analysis tools (kept in the spec as `metric`, "
              "not read by the loader)",
}
_SIMULATION = {
    "t_end": "simulated duration",
    "dt": "step of fixed-step solvers",
    "solver": "integration method",
    "rtol": "relative tolerance of variable-step solvers",
    "atol": "absolute tolerance of variable-step solvers",
    "max_step": "largest step of variable-step solvers",
    "min_step": "smallest step of variable-step solvers",
    "seed": "run seed; each random block draws from a stream derived from it and the "
            "block's path",
    "backend": "evaluation backend",
    "initial": "`given` (the states as written, default) or `steady`: start at the steady "
               "state (rastflow.steady_state: the continuous states and the discrete "
               "blocks' fixed points)",
    "pin": "with `initial: steady`, the states kept as written (no equilibrium: a position "
           "under a moving input), as `block.state`",
    "steady_set": "with `initial: steady`, `NAME=VALUE` settings (as `--set`) that hold only "
                  "while the steady state is solved, e.g. `friction=tanh` so that a "
                  "non-smooth friction model starts from the smooth one's rest",
    "log": "what is logged: rate and signals (optionally two rates: `fast` signals at `rate`, "
           "the rest at `slow_rate`)",
}
_LOG = {
    "rate": "log rate (default: every step, at most 1 kHz: every ceil(1 ms / dt) steps)",
    "signals": "signals to log, `block.port` or a whole block path (a list, or a "
               "comma-separated string); default: every output",
    "slow_rate": "a second, slower rate dividing `rate` a whole number of times: every "
                 "logged block without a signal in `fast` is written at it (default: none, "
                 "all at `rate`)",
    "fast": "with `slow_rate`: the signals (`block.port`, block paths or aliases) whose "
            "blocks are written at `rate`",
}


def diagram_schema() -> dict[str, Any]:
    """The JSON Schema of a diagram (or subsystem) file."""
    defs = _common_defs()
    blocks = block_types()
    type_schema: dict[str, Any] = {"anyOf": [
        {"enum": list(blocks), "description": "a registered block type"},
        {"type": "string", "pattern": _MODULE_CLASS,
         "description": "a block class by import path, `package.module:Class`"},
        {"type": "string", "pattern": _FILE_CLASS,
         "description": "a block class from a Python file beside the diagram, "
                        "`myblocks.py:Class`"},
    ]}
    block_props = {
        "id": {"type": "string", "pattern": _ID.pattern},
        "type": type_schema,
        "params": {"type": "object", "propertyNames": {"pattern": _ID.pattern},
                   "additionalProperties": {"$ref": "#/$defs/value"}},
        "initial": {"type": "object", "propertyNames": {"pattern": _ID.pattern},
                    "additionalProperties": {"$ref": "#/$defs/value"}},
        "doc": {"type": "string"},
    }
    per_type = []
    for name in blocks:
        desc = describe_block(name)
        params_key, initial_key = f"params.{name}", f"initial.{name}"
        defs[params_key] = _params_schema(desc)
        defs[initial_key] = _initial_schema(desc)
        then: dict[str, Any] = {"properties": {
            "params": {"$ref": _pointer(params_key)},
            "initial": {"$ref": _pointer(initial_key)},
        }}
        if defs[params_key].get("required"):
            then["required"] = ["params"]
        per_type.append({"if": {"properties": {"type": {"const": name}}, "required": ["type"]},
                         "then": then})
    defs["block"] = {
        "type": "object",
        "description": "a block: its id, type and parameter values",
        "properties": _properties(BLOCK_KEYS, _BLOCK, block_props),
        "required": ["id", "type"],
        "additionalProperties": False,
        "allOf": per_type,
    }
    defs["subsystem"] = {
        "type": "object",
        "description": "a diagram file included as a subsystem",
        "properties": _properties(SUBSYSTEM_KEYS, _SUBSYSTEM, {
            "id": {"type": "string", "pattern": _ID.pattern},
            "file": {"type": "string"},
            "parameters": {"type": "object", "propertyNames": {"pattern": _ID.pattern},
                           "additionalProperties": {"$ref": "#/$defs/value"}},
            "params": {"type": "object", "propertyNames": {"pattern": _BLOCK_PARAM},
                       "additionalProperties": {"$ref": "#/$defs/value"}},
            "doc": {"type": "string"},
        }),
        "required": ["id", "file"],
        "additionalProperties": False,
    }
    endpoint = {"type": "string", "pattern": _ENDPOINT}
    endpoints = {"anyOf": [endpoint, {"type": "array", "items": endpoint}]}
    defs["connection"] = {
        "type": "object",
        "description": "a wire from one output to one or more inputs",
        "properties": _properties(CONNECTION_KEYS, _CONNECTION,
                                  {"from": endpoint, "to": endpoints}),
        "required": sorted(CONNECTION_KEYS),
        "additionalProperties": False,
    }
    top = {
        "version": {"const": 1},
        "name": {"type": "string"},
        "description": {"type": "string"},
        "params": {"anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}}]},
        "parameters": {"$ref": "#/$defs/parameters"},
        "blocks": {"type": "array", "items": {"$ref": "#/$defs/block"}},
        "subsystems": {"type": "array", "items": {"$ref": "#/$defs/subsystem"}},
        "connections": {"type": "array", "items": {"$ref": "#/$defs/connection"}},
        "ports": {
            "type": "object",
            "properties": _properties(PORTS_KEYS, _PORTS, {
                "inputs": {"type": "object", "propertyNames": {"pattern": _ID.pattern},
                           "additionalProperties": endpoints},
                "outputs": {"type": "object", "propertyNames": {"pattern": _ID.pattern},
                            "additionalProperties": endpoint},
            }),
            "additionalProperties": False,
        },
        "aliases": {"type": "object", "propertyNames": {"pattern": _ID.pattern},
                    "additionalProperties": endpoint},
        "simulation": {"$ref": "#/$defs/simulation"},
        "variant_of": {"type": "string"},
        "set": {"type": "object", "additionalProperties": {"$ref": "#/$defs/value"}},
    }
    return _document("rastflow diagram", "A rastflow block diagram (or subsystem) file, "
                     "version 1; see docs/diagram-format.md.",
                     _properties(TOP_KEYS | VARIANT_KEYS, _TOP, top), ["version"], defs)


def params_file_schema() -> dict[str, Any]:
    """The JSON Schema of a params file (named by a diagram's ``params:``)."""
    defs = _common_defs()
    props = _properties(PARAMS_FILE_KEYS, _PARAMS_FILE, {
        "version": {"const": 1},
        "description": {"type": "string"},
        "parameters": {"$ref": "#/$defs/parameters"},
        "blocks": {"type": "object", "propertyNames": {"pattern": _ID.pattern},
                   "additionalProperties": {
                       "type": "object", "propertyNames": {"pattern": _ID.pattern},
                       "additionalProperties": {"$ref": "#/$defs/parameter"}}},
    })
    return _document("rastflow params file", "Parameters (and per-block values) shared by "
                     "diagrams, version 1; see docs/diagram-format.md.", props, ["version"],
                     defs)


def scenario_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file (``--scenario``)."""
    defs = _common_defs()
    props = _properties(SCENARIO_KEYS, _SCENARIO, {
        "version": {"const": 1},
        "name": {"type": "string"},
        "description": {"type": "string"},
        "set": {"type": "object", "propertyNames": {"pattern": _TARGET},
                "additionalProperties": {"$ref": "#/$defs/value"}},
        "simulation": {"$ref": "#/$defs/simulation"},
        "metric": {"type": "object"},
    })
    return _document("rastflow scenario", "Overrides and settings applied to a diagram for "
                     "one run, version 1; see docs/diagram-format.md.", props, ["version"],
                     defs)


# -- pieces -----------------------------------------------------------------------------


def _document(title: str, description: str, properties: dict[str, Any], required: list[str],
              defs: dict[str, Any]) -> dict[str, Any]:
    return {"$schema": DIALECT, "title": title, "description": description, "type": "object",
            "properties": properties, "required": required, "additionalProperties": False,
            "$defs": defs}


def _properties(keys, meanings: dict[str, str], shapes: dict[str, Any]) -> dict[str, Any]:
    """One property per key the loader accepts, in a stable order, with its meaning."""
    out = {}
    for key in _ordered(keys, meanings):
        out[key] = {"description": meanings.get(key, UNDESCRIBED), **shapes.get(key, {})}
    return out


def _pointer(def_name: str) -> str:
    return "#/$defs/" + def_name.replace("~", "~0").replace("/", "~1")


def _common_defs() -> dict[str, Any]:
    scalar = {"anyOf": [{"type": "number"}, {"type": "boolean"}, _QUANTITY, _REF_STRING,
                        _PLAIN_STRING]}
    value = {"description": "a number (SI), a quantity string like \"850 lbf\", a name, "
                            "`$name` or a list of those",
             "anyOf": [scalar, {"type": "array", "items": scalar}]}
    parameter = {"anyOf": [
        {"$ref": "#/$defs/value"},
        {"type": "object", "properties": _properties(PARAMETER_KEYS, _PARAMETER, {
            "value": {"$ref": "#/$defs/value"},
            "source": {"type": "string"}, "chosen": {"type": "string"},
            "calibrated": {"type": "string"}, "doc": {"type": "string"},
            "unit": {"type": "string"},
        }), "required": ["value"], "additionalProperties": False},
    ]}
    return {
        "value": value,
        "parameter": parameter,
        "parameters": {"type": "object", "propertyNames": {"pattern": _ID.pattern},
                       "additionalProperties": {"$ref": "#/$defs/parameter"}},
        "simulation": _simulation_schema(),
    }


def _simulation_schema() -> dict[str, Any]:
    from rastflow.solvers import SOLVERS  # imported here: it loads the solver library

    def setting(kind: str, unit: str, meaning: str, default: Any) -> dict[str, Any]:
        shown = f" [{unit}]" if unit and kind in ("time", "float", "rate") else ""
        out: dict[str, Any] = {"description": meaning + shown}
        if kind in ("time", "float", "rate"):
            out["anyOf"] = [{"type": "number", "exclusiveMinimum": 0}, _QUANTITY]
        elif kind == "int":
            out.update(type="integer", minimum=0)
        elif kind == "str":
            out["type"] = "string"
        elif kind == "list":
            out["anyOf"] = [{"type": "array", "items": {"type": "string"}}, {"type": "string"}]
        if default is not None:
            out["default"] = default
        return out

    props: dict[str, Any] = {}
    for key in _ordered(SIMULATION_KEYS, _SIMULATION):
        kind, unit = SIMULATION_KEYS[key]
        if kind == "log":
            log_props = {k: setting(*LOG_KEYS[k], _LOG.get(k, UNDESCRIBED),
                                    SIMULATION_DEFAULTS.get(f"log_{k}"))
                         for k in _ordered(LOG_KEYS, _LOG)}
            props[key] = {"description": _SIMULATION.get(key, UNDESCRIBED), "type": "object",
                          "properties": log_props, "additionalProperties": False}
        else:
            props[key] = setting(kind, unit, _SIMULATION.get(key, UNDESCRIBED),
                                 SIMULATION_DEFAULTS.get(key))
    if "solver" in props:  # the loader takes any name; a run refuses unknown ones
        props["solver"]["enum"] = sorted(SOLVERS)
        props["solver"]["description"] += f" ({', '.join(sorted(SOLVERS))})"
    return {"type": "object", "description": "run settings", "properties": props,
            "additionalProperties": False}


def _ordered(keys, meanings: dict[str, str]) -> list[str]:
    return sorted(keys, key=lambda k: (list(meanings).index(k) if k in meanings
                                       else len(meanings), k))


def _value_schema(kind: str, p: dict[str, Any]) -> dict[str, Any]:
    """What a parameter of ``kind`` accepts in YAML (``p`` from describe_block)."""
    if kind == "float":
        return {"anyOf": [_number(p), _QUANTITY, _REF_STRING]}
    if kind == "array":
        item = {"anyOf": [_number(p), _QUANTITY, _REF_STRING]}
        listed: dict[str, Any] = {"type": "array", "items": item}
        if p["shape"]:
            size = 1
            for n in p["shape"]:
                size *= n
            listed.update(minItems=size, maxItems=size)
        return {"anyOf": [listed, _number(p), _QUANTITY, _REF_STRING]}
    if kind == "choice":
        return {"anyOf": [{"enum": p["choices"]}, _REF_STRING]}
    if kind == "int":
        number = _number(p)
        number["type"] = "integer"
        return {"anyOf": [number, _REF_STRING]}
    if kind == "bool":
        return {"anyOf": [{"type": "boolean"}, _REF_STRING]}
    return {"anyOf": [_PLAIN_STRING, _REF_STRING]}  # str, path


def _number(p: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "number"}
    for key, word in (("minimum", "minimum"), ("maximum", "maximum"),
                      ("exclusive_minimum", "exclusiveMinimum")):
        if p[key] is not None:
            out[word] = p[key]
    return out


def _params_schema(desc: dict[str, Any]) -> dict[str, Any]:
    props = {}
    extra = any(p["kind"] == "extra" for p in desc["params"])
    for p in desc["params"]:
        if p["kind"] == "extra":
            continue              # gathered from the undeclared parameters, never named
        if p["kind"] in NUMERIC_KINDS:
            meaning = f"{p['doc']} [{p['unit_text']}]"
        else:
            meaning = f"{p['doc']} ({p['kind']})"
        if p["bounds"]:
            meaning += f"; {p['bounds']}"
        schema = {"description": meaning, **_value_schema(p["kind"], p)}
        if not p["required"]:
            schema["default"] = p["default"]
        props[p["name"]] = schema
    out: dict[str, Any] = {"type": "object", "description": f"parameters of `{desc['type']}`",
                           "properties": props, "additionalProperties": False}
    if extra:
        # an expression's named constants: any other name, a number or a quantity
        out["additionalProperties"] = {"anyOf": [{"type": "number"}, _QUANTITY, _REF_STRING]}
    required = [p["name"] for p in desc["params"] if p["required"]]
    if required:
        out["required"] = required
    return out


def _initial_schema(desc: dict[str, Any]) -> dict[str, Any]:
    props = {}
    for s in desc["states"] + desc["discrete_states"]:
        unit = "any unit" if s["unit"] == "?" else s["unit"]
        item = {"anyOf": [{"type": "number"}, _QUANTITY, _REF_STRING]}
        schema = {"description": f"{s['doc'] or s['name']} [{unit}]"}
        if s["shape"]:
            schema.update(type="array", items=item)
        else:
            schema.update(item)
        props[s["name"]] = schema
    out: dict[str, Any] = {"type": "object",
                           "description": f"initial states of `{desc['type']}` (default 0)",
                           "properties": props}
    # State names may depend on structural parameters when the class sets its declarations
    # in __init__, or when only class attributes could be read: then stay open.
    fixed = desc["ports_from"] == FROM_DEFAULTS and not desc["depends_on_params"]
    out["additionalProperties"] = False if fixed else {"$ref": "#/$defs/value"}
    return out
