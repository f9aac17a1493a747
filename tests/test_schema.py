"""The JSON Schemas of the YAML formats: valid, complete, and in step with the loader.

``jsonschema`` is not a dependency. When it is importable it checks the schemas against the
draft 2020-12 metaschema and validates the files; otherwise (and always, as a cross-check)
a small validator below handles the keywords rastflow's schemas use, and a structural walk
checks every keyword, ``$ref`` and pattern.
"""

from __future__ import annotations

import glob
import json
import os
import re
import textwrap

import pytest

from rastflow.diagram import load_diagram
from rastflow.diagram.parse import (
    BLOCK_KEYS,
    CONNECTION_KEYS,
    LOG_KEYS,
    PARAMETER_KEYS,
    PARAMS_FILE_KEYS,
    SCENARIO_KEYS,
    SIMULATION_KEYS,
    SUBSYSTEM_KEYS,
    TOP_KEYS,
    VARIANT_KEYS,
)
from rastflow.diagram.yamlio import load_yaml_file, load_yaml_text
from rastflow.errors import DiagramError
from rastflow.model.catalogue import describe_block
from rastflow.model.schema import (
    DIALECT,
    UNDESCRIBED,
    diagram_schema,
    params_file_schema,
    scenario_schema,
)
from rastflow.registry import block_types

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLE = os.path.join(ROOT, "diagrams", "examples", "mass_spring_damper.yaml")
SCHEMAS = {"diagram": diagram_schema, "params": params_file_schema,
           "scenario": scenario_schema}

try:
    import jsonschema
except ImportError:  # not a dependency: the structural checks and mini validator stand in
    jsonschema = None

# -- a small draft 2020-12 validator (the keywords the schemas use) ---------------------

KEYWORDS = {
    "$schema", "$id", "$ref", "$defs", "$comment", "title", "description", "default",
    "type", "enum", "const", "pattern", "properties", "additionalProperties", "required",
    "propertyNames", "items", "minItems", "maxItems", "anyOf", "oneOf", "allOf", "not",
    "if", "then", "else", "minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum",
}
TYPES = {"object", "array", "string", "number", "integer", "boolean", "null"}


def _resolve(root: dict, ref: str) -> dict:
    assert ref.startswith("#/"), ref
    node = root
    for part in ref[2:].split("/"):
        node = node[part.replace("~1", "/").replace("~0", "~")]
    return node


def _is_type(value, name: str) -> bool:
    if name == "integer":
        return isinstance(value, int) and not isinstance(value, bool) or (
            isinstance(value, float) and value.is_integer())
    if name == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, {"object": dict, "array": list, "string": str,
                              "boolean": bool, "null": type(None)}[name])


def errors(value, schema, root, where="$") -> list[str]:
    """Validation errors of ``value`` against ``schema`` (empty list: valid)."""
    if schema is True:
        return []
    if schema is False:
        return [f"{where}: not allowed"]
    out: list[str] = []
    if "$ref" in schema:
        out += errors(value, _resolve(root, schema["$ref"]), root, where)
    if "type" in schema:
        names = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(_is_type(value, n) for n in names):
            return out + [f"{where}: {value!r} is not of type {schema['type']}"]
    if "const" in schema and value != schema["const"]:
        out.append(f"{where}: {value!r} is not {schema['const']!r}")
    if "enum" in schema and value not in schema["enum"]:
        out.append(f"{where}: {value!r} is not one of {schema['enum']}")
    if isinstance(value, str) and "pattern" in schema and not re.search(schema["pattern"],
                                                                         value):
        out.append(f"{where}: {value!r} does not match {schema['pattern']}")
    if _is_type(value, "number"):
        for key, ok in (("minimum", lambda v, b: v >= b), ("maximum", lambda v, b: v <= b),
                        ("exclusiveMinimum", lambda v, b: v > b),
                        ("exclusiveMaximum", lambda v, b: v < b)):
            if key in schema and not ok(value, schema[key]):
                out.append(f"{where}: {value!r} violates {key} {schema[key]}")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for key in schema.get("required", []):
            if key not in value:
                out.append(f"{where}: `{key}` is required")
        for key, item in value.items():
            if "propertyNames" in schema:
                out += errors(key, schema["propertyNames"], root, f"{where}.{key} (name)")
            if key in props:
                out += errors(item, props[key], root, f"{where}.{key}")
            elif "additionalProperties" in schema:
                out += errors(item, schema["additionalProperties"], root, f"{where}.{key}")
    if isinstance(value, list):
        if "minItems" in schema and len(value) < schema["minItems"]:
            out.append(f"{where}: fewer than {schema['minItems']} items")
        if "maxItems" in schema and len(value) > schema["maxItems"]:
            out.append(f"{where}: more than {schema['maxItems']} items")
        if "items" in schema:
            for i, item in enumerate(value):
                out += errors(item, schema["items"], root, f"{where}[{i}]")
    for sub in schema.get("allOf", []):
        out += errors(value, sub, root, where)
    if "anyOf" in schema:
        branches = [errors(value, sub, root, where) for sub in schema["anyOf"]]
        if all(branches):
            out.append(f"{where}: {value!r} matches none of anyOf ({min(branches, key=len)})")
    if "oneOf" in schema:
        passing = sum(not errors(value, sub, root, where) for sub in schema["oneOf"])
        if passing != 1:
            out.append(f"{where}: {value!r} matches {passing} branches of oneOf")
    if "not" in schema and not errors(value, schema["not"], root, where):
        out.append(f"{where}: {value!r} matches `not`")
    if "if" in schema:
        branch = "then" if not errors(value, schema["if"], root, where) else "else"
        if branch in schema:
            out += errors(value, schema[branch], root, where)
    return out


def check(value, schema) -> list[str]:
    """Validate with jsonschema when it is there (and agree with the mini validator)."""
    mine = errors(value, schema, schema)
    if jsonschema is not None:
        theirs = list(jsonschema.Draft202012Validator(schema).iter_errors(value))
        assert bool(theirs) == bool(mine), (theirs, mine)
    return mine


def _subschemas(schema, where="$"):
    """Every (path, schema object) in a schema document."""
    if not isinstance(schema, dict):
        return
    yield where, schema
    for key in ("properties", "$defs"):
        for name, sub in schema.get(key, {}).items():
            yield from _subschemas(sub, f"{where}.{key}.{name}")
    for key in ("additionalProperties", "propertyNames", "items", "not", "if", "then",
                "else"):
        if isinstance(schema.get(key), dict):
            yield from _subschemas(schema[key], f"{where}.{key}")
    for key in ("anyOf", "oneOf", "allOf"):
        for i, sub in enumerate(schema.get(key, [])):
            yield from _subschemas(sub, f"{where}.{key}[{i}]")


def _yaml(text: str):
    return load_yaml_text(textwrap.dedent(text), "test.yaml")


def _example():
    doc, _ = load_yaml_file(EXAMPLE)
    return doc


# -- the schemas are JSON Schema --------------------------------------------------------


@pytest.mark.parametrize("kind", sorted(SCHEMAS))
def test_schema_is_valid_draft_2020_12(kind):
    schema = SCHEMAS[kind]()
    assert schema["$schema"] == DIALECT
    json.dumps(schema, allow_nan=False)  # plain JSON: no tuples of objects, NaN or inf
    if jsonschema is not None:
        jsonschema.Draft202012Validator.check_schema(schema)
    for where, sub in _subschemas(schema):
        unknown = set(sub) - KEYWORDS
        assert not unknown, f"{where}: unknown keywords {unknown}"
        if "type" in sub:
            names = sub["type"] if isinstance(sub["type"], list) else [sub["type"]]
            assert set(names) <= TYPES, where
        if "$ref" in sub:
            _resolve(schema, sub["$ref"])  # raises KeyError when dangling
        if "pattern" in sub:
            re.compile(sub["pattern"])
        for key in ("required", "enum"):
            if key in sub:
                assert isinstance(sub[key], list) and len(set(map(str, sub[key]))) == \
                    len(sub[key]), where
        if sub.get("additionalProperties") is False:
            assert set(sub.get("required", [])) <= set(sub.get("properties", {})), where
        for key in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum",
                    "minItems", "maxItems"):
            if key in sub:
                assert isinstance(sub[key], (int, float)) and not isinstance(sub[key], bool)


@pytest.mark.parametrize("kind", sorted(SCHEMAS))
def test_every_key_has_a_meaning(kind):
    schema = SCHEMAS[kind]()
    for where, sub in _subschemas(schema):
        assert sub.get("description") != UNDESCRIBED, f"{where} has no meaning in schema.py"


def test_keys_are_the_loaders():
    d = diagram_schema()
    defs = d["$defs"]
    assert set(d["properties"]) == TOP_KEYS | VARIANT_KEYS  # a diagram or a variant of one
    assert set(defs["block"]["properties"]) == BLOCK_KEYS
    assert set(defs["subsystem"]["properties"]) == SUBSYSTEM_KEYS
    assert set(defs["connection"]["properties"]) == CONNECTION_KEYS
    assert set(defs["simulation"]["properties"]) == set(SIMULATION_KEYS)
    assert set(defs["simulation"]["properties"]["log"]["properties"]) == set(LOG_KEYS)
    assert set(defs["parameter"]["anyOf"][1]["properties"]) == PARAMETER_KEYS
    assert set(params_file_schema()["properties"]) == PARAMS_FILE_KEYS
    assert set(scenario_schema()["properties"]) == SCENARIO_KEYS


def test_simulation_keys_carry_their_units():
    props = diagram_schema()["$defs"]["simulation"]["properties"]
    for key, (kind, unit) in SIMULATION_KEYS.items():
        if kind in ("time", "rate"):
            assert f"[{unit}]" in props[key]["description"], key
    for key, (kind, unit) in LOG_KEYS.items():
        if kind == "rate":
            assert f"[{unit}]" in props["log"]["properties"][key]["description"], key
    assert "rk4" in props["solver"]["enum"]


# -- the bundled files validate, misspellings do not ------------------------------------


def test_bundled_example_validates():
    assert check(_example(), diagram_schema()) == []


def test_every_diagram_the_loader_reads_validates():
    # The schema must not be stricter than the loader: whatever load_diagram accepts in
    # diagrams/ must validate.
    schema = diagram_schema()
    for path in sorted(glob.glob(os.path.join(ROOT, "diagrams", "**", "*.yaml"),
                                 recursive=True)):
        try:
            load_diagram(path)
        except DiagramError:
            continue  # a subsystem or params file, not a diagram of its own
        doc, _ = load_yaml_file(path)
        assert check(doc, schema) == [], path


@pytest.mark.parametrize("mutate, needle", [
    (lambda d: d.__setitem__("conections", d.pop("connections")), "conections"),
    (lambda d: d["blocks"][0].__setitem__("parmas", d["blocks"][0].pop("params")), "parmas"),
    (lambda d: d["simulation"].__setitem__("t_ned", d["simulation"].pop("t_end")), "t_ned"),
    (lambda d: d["simulation"].__setitem__("log", {"rates": 100}), "rates"),
    (lambda d: d["connections"][0].__setitem__("form", d["connections"][0].pop("from")),
     "form"),
    (lambda d: d["parameters"]["m"].__setitem__("valeu", 1), "valeu"),
    (lambda d: d["blocks"][0]["params"].__setitem__("mm", 2), "mm"),
    (lambda d: d["blocks"][0]["initial"].__setitem__("xx", 0), "xx"),
], ids=["top", "block", "simulation", "log", "connection", "parameter", "block-param",
        "initial"])
def test_misspelled_key_fails(mutate, needle):
    doc = json.loads(json.dumps(_example()))
    mutate(doc)
    problems = check(doc, diagram_schema())
    assert problems
    assert any(needle in p for p in problems), problems


def test_misspelled_top_key_fails_in_the_loader_too(tmp_path):
    text = open(EXAMPLE, encoding="utf-8").read().replace("connections:", "conections:")
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(DiagramError, match="conections"):
        load_diagram(str(path))


def test_unknown_block_type_fails_but_module_class_passes():
    schema = diagram_schema()
    doc = _yaml("""
        version: 1
        blocks:
          - {id: a, type: mas}
          - {id: b, type: "rastflow.blocks.mechanical:Mass", params: {m: 2}}
    """)
    problems = check(doc, schema)
    assert len(problems) == 1 and "blocks[0].type" in problems[0]


# -- per-type parameters ----------------------------------------------------------------


def test_type_enum_is_the_registry():
    block = diagram_schema()["$defs"]["block"]
    assert block["properties"]["type"]["anyOf"][0]["enum"] == list(block_types())


def test_every_parameter_of_every_type_is_in_the_schema_with_its_unit():
    defs = diagram_schema()["$defs"]
    for name in block_types():
        props = defs[f"params.{name}"]["properties"]
        desc = describe_block(name)
        # an `extra` field (the expr block's constants) is every undeclared parameter
        named = [p for p in desc["params"] if p["kind"] != "extra"]
        assert set(props) == {p["name"] for p in named}, name
        for p in named:
            text = props[p["name"]]["description"]
            assert text.startswith(p["doc"]), (name, p["name"])
            if p["kind"] in ("float", "array"):
                assert f"[{p['unit_text']}]" in text, (name, p["name"], text)
            if p["choices"]:
                assert props[p["name"]]["anyOf"][0]["enum"] == p["choices"]


@pytest.mark.parametrize("block, ok", [
    ("{id: a, type: mass, params: {m: 2}}", True),
    ("{id: a, type: mass, params: {m: \"4.4 lbs\"}}", True),  # pound-mass is a mass
    ("{id: a, type: mass, params: {m: $m}}", True),
    ("{id: a, type: mass, params: {m: -1}}", False),   # declared positive
    ("{id: a, type: mass, params: {m: true}}", False),
    ("{id: a, type: mass, params: {m: \"2 $m\"}}", False),
    ("{id: a, type: mass, params: {k: 2}}", False),    # a spring's parameter
    ("{id: a, type: spring, params: {k: 2}}", True),
    ("{id: a, type: sum, params: {signs: \"+-\", unit: N}}", True),
    ("{id: a, type: table, params: {file: t.csv, interpolation: hold}}", True),
    ("{id: a, type: table, params: {file: t.csv, interpolation: cubic}}", False),
    ("{id: a, type: table}", False),                   # `file` has no default
    ("{id: a, type: mass, initial: {x: \"10 cm\", v: 0}}", True),
    ("{id: 1a, type: mass}", False),
])
def test_block_entries(block, ok):
    doc = _yaml(f"version: 1\nblocks:\n  - {block}\n")
    assert (check(doc, diagram_schema()) == []) is ok


def test_subsystem_ports_and_aliases():
    doc = _yaml("""
        version: 1
        parameters: {k: 3}
        subsystems:
          - {id: s, file: sub.yaml, parameters: {gain: $k}, params: {g.k: 2, "in/g.k": 1}}
        ports:
          inputs: {u: [s.u, s.v]}
          outputs: {y: s.y}
        aliases: {out: s.y}
        connections:
          - {from: s.y, to: [s.u]}
    """)
    assert check(doc, diagram_schema()) == []
    doc["subsystems"][0]["params"] = {"k": 2}  # the loader wants block.param here
    assert check(doc, diagram_schema()) != []


# -- params files and scenarios ---------------------------------------------------------


PARAMS_FILE = """
    version: 1
    description: shared values
    parameters:
      k: {value: "100 N/m", source: "datasheet p. 3"}
      c: 2
    blocks:
      mass: {m: {value: "1 kg", calibrated: "drop test"}}
"""
SCENARIO = """
    version: 1
    name: stiff
    set: {k: "200 N/m", mass.m: 2, simulation.t_end: 2}
    simulation: {t_end: 5 s, dt: 0.5 ms, log: {rate: 100 Hz, signals: [mass.x]}}
    metric: {signal: mass.x, kind: overshoot}
"""


def test_params_file_validates_and_loads(tmp_path):
    schema = params_file_schema()
    assert check(_yaml(PARAMS_FILE), schema) == []
    bad = _yaml(PARAMS_FILE)
    bad["block"] = bad.pop("blocks")
    assert check(bad, schema)
    # The same file is one the loader reads.
    (tmp_path / "p.yaml").write_text(textwrap.dedent(PARAMS_FILE), encoding="utf-8")
    text = open(EXAMPLE, encoding="utf-8").read()
    text = text.replace("  k: {value: \"100 N/m\", chosen: \"textbook example (10 rad/s "
                        "natural frequency)\"}\n", "").replace("  c: {value: \"2 N*s/m\", "
                        "chosen: \"textbook example (damping ratio 0.1)\"}\n", "")
    (tmp_path / "d.yaml").write_text("params: p.yaml\n" + text, encoding="utf-8")
    spec = load_diagram(str(tmp_path / "d.yaml"))
    assert {p.name for p in spec.parameters} >= {"k", "c", "m"}


def test_scenario_validates_and_loads(tmp_path):
    schema = scenario_schema()
    assert check(_yaml(SCENARIO), schema) == []
    for key, value in [("sets", {}), ("simulation", {"tend": 1}), ("metric", "rms")]:
        bad = _yaml(SCENARIO)
        bad[key] = value
        assert check(bad, schema), key
    (tmp_path / "s.yaml").write_text(textwrap.dedent(SCENARIO), encoding="utf-8")
    spec = load_diagram(EXAMPLE, scenario=str(tmp_path / "s.yaml"))
    assert spec.simulation["t_end"] == 5.0  # `simulation:` is applied after `set:`
    assert spec.simulation["log_rate"] == 100.0


# -- the format document ----------------------------------------------------------------

DOC = os.path.join(ROOT, "docs", "diagram-format.md")


def test_format_doc_shows_the_bundled_example_and_every_key():
    text = open(DOC, encoding="utf-8").read()
    example = open(EXAMPLE, encoding="utf-8").read()
    assert f"```yaml\n{example}```" in text, "docs/diagram-format.md: example out of date"
    keys = (TOP_KEYS | BLOCK_KEYS | SUBSYSTEM_KEYS | CONNECTION_KEYS | PARAMS_FILE_KEYS
            | PARAMETER_KEYS | SCENARIO_KEYS | set(SIMULATION_KEYS)
            | {f"log.{k}" for k in LOG_KEYS})
    missing = sorted(k for k in keys if not re.search(rf"`{re.escape(k)}[`:.]", text))
    assert not missing, f"docs/diagram-format.md does not mention {missing}"
