"""``rastflow params``: every name a diagram lets ``--set`` (and a sweep) change.

One row per settable name: the diagram's parameters (``NAME``), its subsystems' parameters
(``sub.NAME``), every block parameter (``block.param``, ``sub.block.param``) and the run
settings (``simulation.key``), each with
its value as written, in SI, its unit, its note (``source:``/``chosen:``/``calibrated:``),
where it was written, and, for a diagram parameter, the block parameters and initial states
that read it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from rastflow.model.compiled import CompiledModel


def _si(raw: Any) -> tuple[Any, str]:
    """(SI value, SI unit) of a number or quantity string; (None, "") otherwise."""
    from rastflow.errors import RastflowError
    from rastflow.units import si_quantity

    if isinstance(raw, bool):
        return None, ""
    try:
        return si_quantity(raw)
    except RastflowError:
        return None, ""


def _dotted(path: str) -> str:
    return path.replace("/", ".")


def parameter_rows(model: CompiledModel) -> list[dict[str, Any]]:
    """The rows described in the module docstring, diagram parameters first."""
    from rastflow.block import param_meta
    from rastflow.engine.batch import parameter_units

    spec = model.spec
    uses: dict[str, list[str]] = {}
    param_uses: dict[str, list[str]] = {}       # the same, as parameter_units names them
    for b in spec.blocks:
        for pname, value in b.params.items():
            for origin in value.origins:
                uses.setdefault(origin, []).append(f"{_dotted(b.path)}.{pname}")
                param_uses.setdefault(origin, []).append(f"{b.path}.{pname}")
        for sname, value in b.initial.items():
            for origin in value.origins:
                uses.setdefault(origin, []).append(f"{_dotted(b.path)}.{sname} (initial)")
                param_uses.setdefault(origin, []).append(f"{b.path}.{sname}")
    units = parameter_units(model)
    # an initial state's unit stands in where a parameter sets no block parameter (p_set:
    # only the supply's initial pressure, Pa rather than kg/m/s**2); parameters first
    units = {f"{s.name}": s.unit for s in model.states} | units
    rows: list[dict[str, Any]] = []
    for p in spec.parameters:
        si, unit = _si(p.value.raw)
        # the unit its first use declares (Pa, not kg/m/s**2), where one is declared
        declared = [units.get(u) for u in param_uses.get(p.name, [])]
        declared = [u for u in declared if u and u not in ("?", "1")]
        if si is not None and declared and unit != "1":
            unit = declared[0]
        rows.append({"name": p.name, "kind": "diagram parameter", "written": p.value.raw,
                     "si": si, "unit": unit, "note": p.value.note or p.doc,
                     "at": str(p.value.loc), "used_by": uses.get(p.name, [])})
    rows += _subsystem_rows(spec, units)      # (units: with the initial states')
    by_path = {b.path: b for b in spec.blocks}
    for blk in model.blocks:
        bspec = by_path.get(blk.path)
        written = bspec.params if bspec is not None else {}
        own = getattr(blk.block, "param_units", None)
        declared = [f.name for f in dataclasses.fields(blk.block.params)
                    if param_meta(f)["kind"] != "extra"]
        # an expression's constants (not declared fields; a gain's `k` is one, listed once)
        extra = {n: u for n, u in (own() if own is not None else {}).items()
                 if n not in declared}
        names = declared + list(extra)
        for pname in names:
            value = written.get(pname)
            if pname in extra:
                si = blk.block.derived().get(pname)
                kind = "float"
            else:
                fld = next(f for f in dataclasses.fields(blk.block.params) if f.name == pname)
                kind = param_meta(fld)["kind"]
                si = getattr(blk.block.params, pname)
            if hasattr(si, "tolist"):
                si = si.tolist()
            rows.append({
                "name": f"{_dotted(blk.path)}.{pname}", "kind": f"{blk.block.type_name} "
                f"parameter ({kind})", "written": value.raw if value is not None else None,
                "si": si, "unit": units.get(f"{blk.path}.{pname}", "") if kind in
                ("float", "array") else "", "note": value.note if value is not None else "",
                "at": str(value.used_at or value.loc) if value is not None else "(default)",
                "used_by": [], "via": value.via if value is not None else ""})
    from rastflow.solvers.settings import SETTING_UNITS

    locs, written = spec.simulation_locs, getattr(spec, "simulation_written", {})
    for key, value in model.simulation.items():
        # the flat keys of `simulation.log: {...}` are set as simulation.log.<key>
        shown = "log." + key[4:] if key.startswith("log_") else key
        given = key in locs
        rows.append({"name": f"simulation.{shown}", "kind": "run setting",
                     "written": written.get(key, value) if given else None,
                     "si": value, "unit": SETTING_UNITS.get(key, ""),
                     "note": "" if given else "default",
                     "at": str(locs[key]) if given else "(default)", "used_by": []})
    return rows


def _subsystem_rows(spec, units: dict[str, str]) -> list[dict[str, Any]]:
    """A row per subsystem parameter (``sub.NAME``): what it was given, the block parameters
    and initial states that read it (``$NAME`` in its subsystem, or passed further down),
    and the parameters it is passed down from."""
    rows = []
    scoped = getattr(spec, "subsystem_parameters", ())
    for p in scoped:
        used: list[str] = []
        unit_of: list[str] = []
        for b in spec.blocks:
            for pname, value in b.params.items():
                if p.name in value.origins:
                    used.append(f"{_dotted(b.path)}.{pname}")
                    unit_of.append(units.get(f"{b.path}.{pname}", ""))
            for sname, value in b.initial.items():
                if p.name in value.origins:
                    used.append(f"{_dotted(b.path)}.{sname} (initial)")
                    unit_of.append(units.get(f"{b.path}.{sname}", ""))
        si, unit = _si(p.value.raw)
        declared = [u for u in unit_of if u and u not in ("?", "1")]
        if si is not None and declared and unit != "1":
            unit = declared[0]
        rows.append({"name": p.name, "kind": "subsystem parameter", "written": p.value.raw,
                     "si": si, "unit": unit, "note": p.value.note or p.doc,
                     "at": str(p.value.loc), "used_by": used,
                     # the parameters it is passed down from (``$NAME`` of the includer)
                     "from": [o for o in p.value.origins if o != p.name]})
    return rows


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        text = ", ".join(_cell(v) for v in value[:4])
        return f"[{text}{', ...' if len(value) > 4 else ''}]"
    return str(value)


def parameter_text(model: CompiledModel, rows: list[dict[str, Any]],
                   written_only: bool = False) -> str:
    """The table ``rastflow params`` prints: one section per kind of name."""
    out = [f"{model.path}: the names `--set` takes ({len(rows)}; `--json` for every "
           f"field)"]
    sections = (("diagram parameters", lambda r: r["kind"] == "diagram parameter"),
                ("subsystem parameters", _shown_subsystem_row),
                ("block parameters" + (" (as written in the files)" if written_only else ""),
                 lambda r: r["kind"].endswith(")") and (not written_only
                                                       or r["written"] is not None)),
                ("run settings", lambda r: r["kind"] == "run setting"))
    hidden = sum(1 for r in rows if r["kind"] == "subsystem parameter"
                 and not _shown_subsystem_row(r))
    for title, keep in sections:
        chosen = [r for r in rows if keep(r)]
        if not chosen:
            if title == "subsystem parameters" and hidden:
                out += ["", f"{title}:", _hidden_note(hidden, shown=False)]
            continue
        out += ["", f"{title}:"]
        table = [[r["name"], _cell(r["written"]),
                  _cell(r["si"]) if _cell(r["si"]) != _cell(r["written"]) else "",
                  r["unit"] if r["unit"] not in ("", "1", "?") else "",
                  "; ".join(part for part in (
                      r["note"] or "",
                      (f"used by {', '.join(r['used_by'][:6])}"
                       + (" ..." if len(r["used_by"]) > 6 else "")) if r["used_by"] else "")
                      if part)
                  + (f" (via {r['via']})" if r.get("via") else "")]
                 for r in chosen]
        head = ["name", "as written", "SI", "unit", "note / used by"]
        widths = [max(len(head[i]), *(len(row[i]) for row in table)) for i in range(4)]
        out.append("  " + "  ".join(h.ljust(w) for h, w in zip(head, widths, strict=False))
                   + "  " + head[4])
        for row in table:
            out.append("  " + "  ".join(c.ljust(w) for c, w in zip(row, widths,
                                                                     strict=False))
                       + "  " + row[4])
        if title == "subsystem parameters" and hidden:
            out.append(_hidden_note(hidden, shown=True))
    return "\n".join(line.rstrip() for line in out)


def _hidden_note(hidden: int, shown: bool) -> str:
    """The line for the subsystem parameters the table leaves out."""
    return (f"  ({hidden}{' more' if shown else ''}: passed down from another parameter (set "
            f"that one), or read by nothing; `--json` lists them)")


def _shown_subsystem_row(row: dict[str, Any]) -> bool:
    """A subsystem parameter the table shows: one that a block reads and no other parameter
    is passed down to (those are that parameter's, in its ``used by``)."""
    return row["kind"] == "subsystem parameter" and bool(row["used_by"]) and not row["from"]
