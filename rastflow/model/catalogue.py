"""The block catalogue: what each block type declares, read from the class itself.

:func:`describe_block` gathers a block type's docstring, ports, states, feedthrough, sample
time, noise draws and parameters (unit, kind, default, bounds, choices, meaning) from its
declarations, never from a hand-written list; :func:`format_block` and
:func:`format_catalogue` render that as the plain text of ``rastflow blocks TYPE`` and
``rastflow blocks``. :mod:`rastflow.model.schema` builds its per-type parameter schemas from the
same descriptions.

Ports and states may depend on structural parameters (``sum`` has one input per sign). A
type is therefore described as instantiated with its default parameters, ``cls(cls.Params())``;
when a parameter has no default, or the default instance cannot be built (``table`` reads
its file), the class attributes are used instead and the description says so.

Importing this module loads no plotting or integration libraries: the catalogue must stay
fast enough for a command-line listing.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from typing import Any

from rastflow.block import NUMERIC_KINDS, Block, Port, State, output_reads, param_meta
from rastflow.errors import RastflowError
from rastflow.registry import FILE_TYPE, block_types, lookup, lookup_in_folder
from rastflow.units import WILDCARD

#: ``describe_block(...)["ports_from"]`` values.
FROM_DEFAULTS = "default parameters"
FROM_CLASS = "class attributes"


def unit_text(unit: str) -> str:
    """A declared parameter unit as a reader should see it.

    ``"?"`` takes a quantity of any dimension (converted to SI base units); ``"@name"`` takes
    the unit named by the structural parameter ``name``; ``"1"`` is dimensionless.
    """
    if unit == WILDCARD:
        return "any (to SI base units)"
    if unit.startswith("@") and "/" not in unit:
        return f"unit of `{unit[1:]}`"
    if "@" in unit:          # `@out_unit/@unit/s`: the units those parameters name
        import re

        return "units " + re.sub(r"@(\w+)", r"`\1`", unit)
    return unit or "1"


def describe_block(type_name: str, folder: str | None = None) -> dict[str, Any]:
    """Everything a block type declares, as plain JSON-friendly data.

    ``type_name`` is a registered name (``"mass"``), ``"module:Class"`` or
    ``"file.py:Class"`` (a block file, relative to ``folder``, default the current folder);
    an unknown name raises :class:`~rastflow.errors.RegistryError` with a suggestion. Keys:
    ``type``, ``class`` (``module.Class``, or ``Class in /path/file.py``), ``summary`` and
    ``doc`` (the class docstring's first paragraph and the rest), ``inputs``/``outputs``
    (name, unit, shape, doc), ``states``/``discrete_states`` (name, unit, shape, atol, doc),
    ``feedthrough``, ``sample_time`` (``kind`` ``"discrete"`` with ``period``/``offset`` in
    s, or ``"continuous"``), ``noise``, ``params`` (per parameter: name, unit, unit_text,
    kind, required, default, shape, choices, minimum, maximum and exclusive_minimum in SI,
    bounds as text, doc), ``ports_from`` (:data:`FROM_DEFAULTS` or :data:`FROM_CLASS`),
    ``depends_on_params`` (the class sets its declarations in ``__init__``, so ports and
    states may change with structural parameters) and ``note`` (why the class attributes
    were used, else ``""``).
    """
    cls = lookup_in_folder(type_name, folder) if FILE_TYPE.fullmatch(type_name) else \
        lookup(type_name)
    fields = dataclasses.fields(cls.Params)
    params = [_describe_param(fld) for fld in fields]
    source: Block | type[Block] = cls
    note = ""
    required = [p["name"] for p in params if p["required"]]
    fallback = ("so ports and states are the class attributes; they may depend on the "
                "parameters")
    if required:
        names = ", ".join(f"`{n}`" for n in required)
        note = f"no default for {names}, {fallback}"
    else:
        try:
            source = cls(cls.Params())
        except Exception as exc:  # any failure of a third-party constructor: fall back
            note = (f"the default instance could not be built ({type(exc).__name__}: {exc}), "
                    f"{fallback}")
    summary, body = _split_doc(cls)
    return {
        "type": cls.type_name if ":" not in type_name else type_name,
        "class": _class_name(cls),
        "summary": summary,
        "doc": body,
        "inputs": [_describe_port(p) for p in source.inputs],
        "outputs": [_describe_port(p) for p in source.outputs],
        "states": [_describe_state(s) for s in source.states],
        "discrete_states": [_describe_state(s) for s in source.discrete_states],
        "feedthrough": feedthrough_union(source),
        "feedthrough_per_output": {o: list(r) for o, r in output_reads(source).items()},
        "sample_time": _sample_time(source, {f.name: f for f in fields}),
        "noise": list(source.noise),
        "params": params,
        "ports_from": FROM_CLASS if note else FROM_DEFAULTS,
        "depends_on_params": _has_own_init(cls),
        "note": note,
    }


def _class_name(cls: type) -> str:
    """``module.Class``; for a class from a block file, ``Class in /path/file.py`` (its
    module's name is rastflow's own encoding of the file)."""
    import sys

    from rastflow._user import PREFIX

    if cls.__module__.startswith(PREFIX):
        where = getattr(sys.modules.get(cls.__module__), "__file__", None)
        if where:
            return f"{cls.__qualname__} in {where}"
    return f"{cls.__module__}.{cls.__qualname__}"


def format_block(type_name: str, folder: str | None = None) -> str:
    """Plain text for ``rastflow blocks TYPE``: docstring, ports, states, parameters."""
    d = describe_block(type_name, folder)
    lines = [f"{d['type']}: {_plain(d['summary'])}", f"class {d['class']}"]
    if d["doc"]:
        lines += [""] + ["  " + _plain(line) if line else "" for line in d["doc"].splitlines()]
    lines.append("")
    if d["note"]:
        lines += [f"note: {d['note']}", ""]
    else:
        lines += ["ports and states shown for the default parameters", ""]
    lines += _section("inputs", [[p["name"], p["unit"], _shape(p["shape"]), p["doc"]]
                                 for p in d["inputs"]])
    lines += _section("outputs", [[p["name"], p["unit"], _shape(p["shape"]), p["doc"]]
                                  for p in d["outputs"]])
    lines += _section("continuous states", [_state_row(s) for s in d["states"]])
    lines += _section("discrete states", [_state_row(s) for s in d["discrete_states"]])
    lines.append(f"feedthrough: {feedthrough_text(d['feedthrough_per_output'])}")
    st = d["sample_time"]
    if st["kind"] == "discrete":
        text = f"discrete, every {_num(st['period'])} s" if st["period"] is not None else \
            "discrete (period set by parameters)"
        if st["offset"]:
            text += f", offset {_num(st['offset'])} s"
    else:
        text = "continuous (evaluated at every step)"
    lines.append(f"sample time: {text}")
    lines.append(f"noise draws: {', '.join(d['noise']) or 'none'} "
                 f"{'(standard normal, from the block stream)' if d['noise'] else ''}".rstrip())
    if any(x["unit"] == WILDCARD for key in ("inputs", "outputs", "states", "discrete_states")
           for x in d[key]):
        lines.append(f"(unit `{WILDCARD}`: takes the unit of what it is wired to; values are SI)")
    lines.append("")
    rows = []
    for p in d["params"]:
        default = "(required)" if p["required"] else _value_text(p["default"])
        extra = []
        if p["bounds"]:
            extra.append(p["bounds"])
        if p["choices"]:
            extra.append("one of " + ", ".join(p["choices"]))
        rows.append([p["name"], p["unit_text"] if p["kind"] in NUMERIC_KINDS else "-",
                     p["kind"], default, "; ".join(extra), p["doc"]])
    if rows:
        rows.insert(0, ["name", "unit", "kind", "default", "allowed", "meaning"])
    lines += _section("parameters", rows)
    return "\n".join(lines).rstrip()


def format_catalogue() -> str:
    """Plain text for ``rastflow blocks``: one line per registered type.

    Each line: type name, ports summary ``inputs -> outputs`` (with default parameters; a
    ``*`` marks types whose ports come from the class attributes, see :func:`describe_block`)
    and the docstring's summary (its first paragraph, on one line).
    """
    rows = []
    for name in block_types():
        d = describe_block(name)
        ins = ", ".join(p["name"] for p in d["inputs"])
        outs = ", ".join(p["name"] for p in d["outputs"])
        ports = f"{ins} -> {outs}".strip() + ("*" if d["ports_from"] == FROM_CLASS else "")
        rows.append([name, ports, _plain(d["summary"])])
    lines = _columns(rows)
    if any(r[1].endswith("*") for r in rows):
        lines.append("* the ports the type declares: its actual ports depend on parameters it "
                     "has no default for (a file, a size); see `rastflow blocks TYPE`")
    return "\n".join(lines)


# -- pieces -----------------------------------------------------------------------------


def _describe_param(fld: dataclasses.Field) -> dict[str, Any]:
    """One parameter: name, unit, unit_text, kind, required, default, shape, choices,
    minimum, maximum, exclusive_minimum (JSON Schema's words, SI), bounds (text), doc."""
    meta = param_meta(fld)
    if fld.default is not dataclasses.MISSING:
        default, required = _jsonable(fld.default), False
    elif fld.default_factory is not dataclasses.MISSING:
        default, required = _jsonable(fld.default_factory()), False
    else:
        default, required = None, True
    minimum = meta.get("min")
    exclusive_minimum = None
    if meta.get("nonnegative"):
        minimum = 0.0 if minimum is None else max(minimum, 0.0)
    if meta.get("positive"):
        if minimum is None or minimum <= 0:
            exclusive_minimum, minimum = 0.0, None
    maximum = meta.get("max")
    bounds = []
    if exclusive_minimum is not None:
        bounds.append(f"> {_num(exclusive_minimum)}")
    if minimum is not None:
        bounds.append(f">= {_num(minimum)}")
    if maximum is not None:
        bounds.append(f"<= {_num(maximum)}")
    return {
        "name": fld.name,
        "unit": meta["unit"],
        "unit_text": unit_text(meta["unit"]),
        "kind": meta["kind"],
        "required": required,
        "default": default,
        "shape": list(meta["shape"]) if meta.get("shape") else None,
        "choices": list(meta["choices"]) if meta.get("choices") else None,
        "minimum": minimum,
        "maximum": maximum,
        "exclusive_minimum": exclusive_minimum,
        "bounds": ", ".join(bounds),
        "doc": meta["doc"],
    }


def _describe_port(port: Port) -> dict[str, Any]:
    return {"name": port.name, "unit": port.unit, "shape": list(port.shape), "doc": port.doc}


def _describe_state(state: State) -> dict[str, Any]:
    return {"name": state.name, "unit": state.unit, "shape": list(state.shape),
            "atol": state.atol, "doc": state.doc}


def _sample_time(source: Block | type[Block], fields: dict[str, dataclasses.Field]
                 ) -> dict[str, Any]:
    if isinstance(source, Block):
        try:
            st = source.sample_time()
        except RastflowError:  # discrete states without a `period`: a malformed class
            return {"kind": "discrete", "period": None, "offset": None}
        if st is None:
            return {"kind": "continuous", "period": None, "offset": None}
        return {"kind": "discrete", "period": st.period, "offset": st.offset}
    # Class attributes only: Block.sample_time reads `period`/`offset` parameters.
    if "period" in fields or source.discrete_states:
        return {"kind": "discrete", "period": _field_default(fields.get("period")),
                "offset": _field_default(fields.get("offset"))}
    return {"kind": "continuous", "period": None, "offset": None}


def _has_own_init(cls: type[Block]) -> bool:
    """True when a class between ``cls`` and :class:`Block` defines ``__init__``."""
    for klass in cls.__mro__:
        if klass is Block:
            return False
        if "__init__" in klass.__dict__:
            return True
    return False


def _field_default(fld: dataclasses.Field | None) -> Any:
    if fld is None or fld.default is dataclasses.MISSING:
        return None
    return fld.default


def _split_doc(cls: type) -> tuple[str, str]:
    """(first paragraph, the rest) of the class's *own* docstring (not Block's)."""
    doc = inspect.cleandoc(cls.__dict__.get("__doc__") or "")
    if not doc:
        return "", ""
    head, _, rest = doc.partition("\n\n")
    return " ".join(head.split()), rest.strip("\n")


def _jsonable(value: Any) -> Any:
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        value = value.tolist()
    if isinstance(value, (tuple, list)):
        return [_jsonable(v) for v in value]
    return value


def _num(value: float) -> str:
    if isinstance(value, float) and math.isfinite(value) and value.is_integer() \
            and abs(value) < 1e15:
        return str(int(value))
    return f"{value:g}" if isinstance(value, float) else str(value)


def _value_text(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    return _num(value)


def _shape(shape: list[int]) -> str:
    return "x".join(map(str, shape)) if shape else ""


def _state_row(state: dict[str, Any]) -> list[str]:
    atol = f"atol {state['atol']:g}" if state["atol"] is not None else ""
    return [state["name"], state["unit"], _shape(state["shape"]), atol, state["doc"]]


def _plain(text: str) -> str:
    """reST as plain text: inline literals (````x````) as `x`; a literal-block marker
    ``text::`` as ``text:`` (``text ::`` as ``text``), as reST itself renders them."""
    text = text.replace("``", "`")
    if text.endswith(" ::"):
        return text[:-3]
    if text.endswith("::"):
        return text[:-1]
    return text


def _section(title: str, rows: list[list[str]]) -> list[str]:
    if not rows:
        return [f"{title}: none"]
    return [f"{title}:"] + ["  " + line for line in _columns(rows)]


def _columns(rows: list[list[str]]) -> list[str]:
    """Left-aligned columns, empty columns dropped, no trailing spaces."""
    keep = [i for i in range(len(rows[0])) if any(r[i] for r in rows)]
    widths = {i: max(len(r[i]) for r in rows) for i in keep}
    out = []
    for r in rows:
        cells = [r[i].ljust(widths[i]) for i in keep]
        out.append("  ".join(cells).rstrip())
    return out


def feedthrough_union(block) -> list[str]:
    """The inputs some output of ``block`` reads in the same instant, in input order."""
    reads = output_reads(block)
    return [p.name for p in block.inputs if any(p.name in r for r in reads.values())]


def feedthrough_text(reads: dict[str, Any]) -> str:
    """``u, v`` where every output reads the same inputs; else per output
    (``F <- u; x <- none``)."""
    values = [tuple(v) for v in reads.values()]
    if not values or all(v == values[0] for v in values):
        return ", ".join(values[0]) if values and values[0] else "none"
    return "; ".join(f"{o} <- {', '.join(v) or 'none'}" for o, v in reads.items())
