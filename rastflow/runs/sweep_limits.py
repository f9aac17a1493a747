"""The ``metrics:`` and ``limits:`` of a sweep file -> ``MetricSpec`` tuples.

Owns the metric kinds (a generic statistic of one signal over an optional ``from``/``to``
window, or a registered ``metric:`` with its options as written), their limits and the
reader of limit tables:

* windows and limits are converted to SI; ``unit`` stays the display unit as written;
* a limit is a quantity or a table over one swept parameter
  (``{max: {table: limits.csv, x: tension_set, column: deviation_limit}}``), read here into
  a :class:`~rastflow.runs.sweep_spec.LimitTable` of SI values. :func:`parse_limits`
  returns the bytes of every table read with the metrics, for
  :attr:`~rastflow.runs.sweep_spec.SweepSpec.files` (not in the resume key: limits mark
  runs, they do not make them).

Errors in the sweep file point into it; errors in a table's text point at the CSV file's
line and column. :func:`parse_metrics` and :func:`parse_limits` are called by
:func:`rastflow.runs.sweep_file.load_sweep`.
"""

from __future__ import annotations

import csv
import dataclasses
import difflib
import math
import os
import re
from typing import Any

from rastflow.diagram.yamlio import LocDict, LocList
from rastflow.errors import DiagramError, Location, UnitError
from rastflow.runs.sweep_axes import quantity_parts
from rastflow.runs.sweep_spec import (
    LIMIT_KEYS,
    Axis,
    LimitTable,
    MetricSpec,
    check_keys,
    resolve_path,
)
from rastflow.units import WILDCARD, check_unit, to_si

#: generic metric kinds: a statistic of one signal over an optional time window.
GENERIC_METRICS = ("max", "min", "rms", "final", "peak_to_peak", "mean")
#: the key naming a registered metric (rastflow.runs.metrics).
REGISTERED_KEY = "metric"
METRIC_KINDS = GENERIC_METRICS + (REGISTERED_KEY,)
WINDOW_KEYS = ("from", "to")
METRIC_UNIT_KEY = "unit"
#: the keys of a limit read from a table: ``{table: FILE.csv, x: PARAMETER, column: NAME}``.
TABLE_KEYS = ("table", "x", "column")

#: a metric column's name.
ID_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*$"
_ID = re.compile(ID_PATTERN)   # used with fullmatch: no trailing newline
#: a table header cell: a name and an optional unit in brackets, ``tension [lbf]``.
_HEADER = re.compile(r"^\s*([^\[\]]+?)\s*(?:\[([^\]]*)\])?\s*$")

#: a limit table larger than this is refused (it is a few rows of data)
MAX_TABLE_BYTES = 16 * 2**20


def parse_metrics(doc: LocDict, axes: tuple[Axis, ...]) -> tuple[MetricSpec, ...]:
    """The metric columns of ``doc["metrics"]``, without limits (:func:`parse_limits`
    adds them); no column may share a swept parameter's name."""
    raw = doc.get("metrics")
    if raw is None:
        return ()
    if not isinstance(raw, LocDict):
        raise DiagramError("`metrics` must be a mapping of column name -> metric",
                           doc.loc_of("metrics"), key="metrics")
    names = {axis.name for axis in axes}
    out = []
    for name, entry in raw.items():
        key_loc = raw.key_locs[name]
        if not isinstance(name, str) or not _ID.fullmatch(name):
            raise DiagramError(f"metric name {name!r} must be a name of letters, digits and "
                               f"`_`", key_loc, key=str(name))
        if name in names:
            raise DiagramError(f"metric `{name}` has the name of a swept parameter; name the "
                               f"column differently", key_loc, key=name)
        out.append(_metric(name, entry, raw.loc_of(name)))
    return tuple(out)


def _metric(name: str, raw: Any, loc: Location) -> MetricSpec:
    what = f"metric `{name}`"
    if not isinstance(raw, LocDict):
        raise DiagramError(f"{what} must be a mapping such as {{max: block.port}} or "
                           f"{{metric: NAME}}", loc, key=name)
    kinds = [k for k in raw if k in METRIC_KINDS]
    if not kinds:
        known = set(WINDOW_KEYS) | {METRIC_UNIT_KEY}
        other = [k for k in raw if k not in known]
        listed = f"one of {', '.join(GENERIC_METRICS)} (signal) or `metric: NAME`"
        if other:
            near = difflib.get_close_matches(str(other[0]), METRIC_KINDS, n=1)
            hint = f"; did you mean `{near[0]}`?" if near else f"; give {listed}"
            raise DiagramError(f"unknown metric kind `{other[0]}` in {what}{hint}",
                               raw.key_locs[other[0]], key=name)
        raise DiagramError(f"{what} names nothing to measure; give {listed}", raw.loc,
                           key=name)
    if len(kinds) > 1:
        raise DiagramError(f"{what}: give one of `{kinds[0]}` and `{kinds[1]}`, not both",
                           raw.key_locs[kinds[1]], key=name)
    kind = kinds[0]
    target = raw[kind]
    target_loc = raw.loc_of(kind)
    if not isinstance(target, str) or not target.strip():
        noun = "a registered metric's name" if kind == REGISTERED_KEY else \
            "a signal (an alias or block.port)"
        raise DiagramError(f"{what}: `{kind}` must name {noun}", target_loc, key=name)
    unit = _display_unit(raw, what)
    unit_loc = raw.loc_of(METRIC_UNIT_KEY) if METRIC_UNIT_KEY in raw else None
    if kind == REGISTERED_KEY:
        options = tuple(sorted((str(k), _option(v, raw.loc_of(k), what))
                               for k, v in raw.items() if k not in (kind, METRIC_UNIT_KEY)))
        return MetricSpec(name, "registered", metric=target, unit=unit, options=options,
                          loc=target_loc, unit_loc=unit_loc)
    check_keys(raw, (kind, *WINDOW_KEYS, METRIC_UNIT_KEY), what)
    window = {}
    for key in WINDOW_KEYS:
        if key in raw:
            try:
                window[key] = to_si(raw[key], "s", what=f"{what}: `{key}`")
            except UnitError as exc:
                raise DiagramError(exc.message, raw.loc_of(key), key=name) from None
            if window[key] < 0:
                raise DiagramError(f"{what}: `{key}` must not be negative, not {raw[key]!r}",
                                   raw.loc_of(key), key=name)
    if "from" in window and "to" in window and not window["from"] < window["to"]:
        raise DiagramError(f"{what}: `from` ({raw['from']!r}) must be before `to` "
                           f"({raw['to']!r})", raw.loc_of("from"), key=name)
    return MetricSpec(name, kind, signal=target, t_from=window.get("from"),
                      t_to=window.get("to"), unit=unit, loc=target_loc, unit_loc=unit_loc)


def _display_unit(raw: LocDict, what: str) -> str:
    if METRIC_UNIT_KEY not in raw:
        return ""
    unit = raw[METRIC_UNIT_KEY]
    loc = raw.loc_of(METRIC_UNIT_KEY)
    if not isinstance(unit, str):
        raise DiagramError(f"{what}: `unit` must be a unit name like lbf, not {unit!r}", loc)
    try:
        check_unit(unit)
    except UnitError as exc:
        raise DiagramError(f"{what}: {exc.message}", loc) from None
    return unit


def _option(value: Any, loc: Location, what: str) -> Any:
    if isinstance(value, LocList):
        return tuple(_option(v, loc, what) for v in value)
    if isinstance(value, LocDict):
        raise DiagramError(f"{what}: an option must be a number, string or list", loc)
    return value


def parse_limits(doc: LocDict, metrics: tuple[MetricSpec, ...], axes: tuple[Axis, ...],
                 base_dir: str) -> tuple[tuple[MetricSpec, ...], dict[str, bytes]]:
    """The metrics with their limits, and the bytes of the limit tables read.

    Limit tables are found relative to ``base_dir``, the sweep file's folder, and their x
    column is one of ``axes``.
    """
    raw = doc.get("limits")
    if raw is None:
        return metrics, {}
    if not isinstance(raw, LocDict):
        raise DiagramError("`limits` must be a mapping of metric -> {min:, max:}",
                           doc.loc_of("limits"), key="limits")
    by_name = {m.name: m for m in metrics}
    files: dict[str, bytes] = {}
    for name, entry in raw.items():
        if name not in by_name:
            near = difflib.get_close_matches(str(name), by_name, n=1)
            hint = f"; did you mean `{near[0]}`?" if near else \
                (f"; the metrics are {', '.join(by_name)}" if by_name else
                 "; the sweep has no `metrics`")
            raise DiagramError(f"`limits` names no metric `{name}`{hint}", raw.key_locs[name],
                               key=str(name))
        what = f"limits of `{name}`"
        if not isinstance(entry, LocDict) or not entry:
            raise DiagramError(f"{what} must be a mapping such as {{max: \"75 lbf\"}}",
                               raw.loc_of(name), key=name)
        check_keys(entry, LIMIT_KEYS, what)
        metric = by_name[name]
        fixed, tables = {}, {}
        for side in LIMIT_KEYS:
            if side not in entry:
                continue
            where = f"{what}: `{side}`"
            if isinstance(entry[side], LocDict):
                tables[side], data = _limit_table(entry[side], metric.unit, axes, base_dir,
                                                  entry.loc_of(side), where)
                files[tables[side].path] = data
            else:
                fixed[side] = _limit(entry[side], metric.unit, entry.loc_of(side), where)
        # a table limit is not compared with the other side: it may cross it only outside
        # the values the sweep visits
        if "min" in fixed and "max" in fixed and not fixed["min"] <= fixed["max"]:
            raise DiagramError(f"{what}: `min` ({entry['min']!r}) is above `max` "
                               f"({entry['max']!r})", entry.loc_of("max"), key=name)
        by_name[name] = dataclasses.replace(
            metric, limit_min=fixed.get("min"), limit_max=fixed.get("max"),
            limit_min_table=tables.get("min"), limit_max_table=tables.get("max"))
    return tuple(by_name[m.name] for m in metrics), files


def _limit(raw: Any, unit: str, loc: Location, what: str) -> float:
    """A fixed limit in SI; with a display ``unit``, it must have that unit's dimension."""
    plain = isinstance(raw, (int, float)) and not isinstance(raw, bool) or (
        isinstance(raw, str) and quantity_parts(raw) is not None and
        not quantity_parts(raw)[1])
    if unit not in ("", "1") and plain:
        raise DiagramError(f"{what}: {raw!r} has no unit; the metric is shown in {unit}, so "
                           f"write the limit with a unit, like \"{raw} {unit}\"", loc)
    if isinstance(raw, LocList) or not isinstance(raw, (int, float, str)):
        raise DiagramError(f"{what} must be a quantity like \"75 lbf\" or a table "
                           f"{{table: FILE.csv, x: PARAMETER, column: NAME}}", loc)
    try:
        if unit:
            to_si(raw, unit, what=what)  # the dimension check
        return to_si(raw, WILDCARD, what=what)
    except UnitError as exc:
        raise DiagramError(exc.message, loc) from None


# -- limits from a table ----------------------------------------------------------------


def _limit_table(raw: LocDict, unit: str, axes: tuple[Axis, ...], base_dir: str,
                 loc: Location, what: str) -> tuple[LimitTable, bytes]:
    """``{table:, x:, column:}`` -> the table (SI) and the file's bytes.

    Errors in the mapping point into the sweep file; errors in the table's text point at
    the CSV file's line and column.
    """
    check_keys(raw, TABLE_KEYS, what)
    for key in TABLE_KEYS:
        if key not in raw:
            raise DiagramError(f"{what}: a table limit needs `table`, `x` and `column` "
                               f"(missing `{key}`)", loc)
        if not isinstance(raw[key], str) or not raw[key].strip():
            raise DiagramError(f"{what}: `{key}` must be a name, not {raw[key]!r}",
                               raw.loc_of(key))
    axis_unit = _table_axis(raw["x"], axes, raw.loc_of("x"), what)
    ref = raw["table"]
    path = resolve_path(base_dir, ref)
    if os.path.exists(path) and not os.path.isfile(path):
        raise DiagramError(f"{what}: limit table `{ref}` is not a regular file",
                           raw.loc_of("table"))
    if os.path.isfile(path) and os.path.getsize(path) > MAX_TABLE_BYTES:
        raise DiagramError(f"{what}: limit table `{ref}` is over {MAX_TABLE_BYTES // 2**20} MiB; "
                           f"a limit table is a few rows", raw.loc_of("table"))
    try:
        with open(path, "rb") as fh:
            data = fh.read()
        text = data.decode("utf-8-sig")
    except FileNotFoundError:
        raise DiagramError(f"{what}: limit table `{ref}` not found (looked for {path}, "
                           f"relative to the sweep file)", raw.loc_of("table")) from None
    except OSError as exc:
        raise DiagramError(f"{what}: cannot read limit table `{ref}`: {exc.strerror}",
                           raw.loc_of("table")) from None
    except UnicodeDecodeError:
        raise DiagramError(f"{what}: limit table `{ref}` is not UTF-8 text",
                           raw.loc_of("table")) from None
    rows = _csv_rows(text)
    if not rows:
        raise DiagramError("the limit table is empty; it needs a header row `x [unit],limit "
                           "[unit]` and at least two data rows", Location(path, 1, 1))
    head_line, header, head_cols = rows[0]
    names, units = [], []
    for cell in header:
        match = _HEADER.match(cell)
        names.append(match.group(1) if match else cell.strip())
        units.append(match.group(2).strip() if match and match.group(2) else "")
    for i, name in enumerate(names):
        if name in names[:i]:
            raise DiagramError(f"the limit table names column `{name}` twice",
                               Location(path, head_line, head_cols[i]))
    column = raw["column"]
    if column not in names:
        near = difflib.get_close_matches(column, names, n=1)
        hint = f"; did you mean `{near[0]}`?" if near else ""
        raise DiagramError(f"{what}: limit table `{ref}` has no column `{column}`; it has "
                           f"{', '.join(names)}{hint}", raw.loc_of("column"))
    ycol = names.index(column)
    if ycol == 0:
        raise DiagramError(f"{what}: `{column}` is the first column of `{ref}`, the x column "
                           f"(`{raw['x']}`); name the column holding the limit",
                           raw.loc_of("column"))
    for col, want, owner in ((0, axis_unit, f"parameter `{raw['x']}`"),
                             (ycol, unit, "metric")):
        _check_column_unit(names[col], units[col], want, owner,
                           Location(path, head_line, head_cols[col]))
    if len(rows) < 3:
        raise DiagramError(f"the limit table has {len(rows) - 1} data row(s); it needs at "
                           f"least two to interpolate between",
                           Location(path, head_line, 1))
    xs: list[float] = []
    ys: list[float] = []
    for line, cells, cols in rows[1:]:
        x_value = _table_number(cells, cols, 0, names, units, Location(path, line))
        if xs and not x_value > xs[-1]:
            raise DiagramError(f"`{cells[0].strip()}` in column `{names[0]}` is not above the "
                               f"row before; the x column must increase strictly",
                               Location(path, line, cols[0]))
        xs.append(x_value)
        ys.append(_table_number(cells, cols, ycol, names, units, Location(path, line)))
    table = LimitTable(path=path, x=raw["x"], xs=tuple(xs), ys=tuple(ys), x_unit=units[0],
                       y_unit=units[ycol], loc=raw.loc_of("table"))
    return table, data


def _table_axis(name: str, axes: tuple[Axis, ...], loc: Location, what: str) -> str:
    """The unit the swept parameter ``name`` is written in ("" for plain numbers, SI)."""
    by_name = {axis.name: axis for axis in axes}
    if name not in by_name:
        near = difflib.get_close_matches(name, by_name, n=1)
        hint = f"; did you mean `{near[0]}`?" if near else \
            f"; the parameters are {', '.join(by_name)}"
        raise DiagramError(f"{what}: `x` names no swept parameter `{name}`{hint}", loc)
    axis = by_name[name]
    if axis.distribution not in (None, "choice"):
        return axis.unit
    unit = ""
    for value in axis.values or axis.args:
        parts = quantity_parts(value)
        if parts is None:
            raise DiagramError(f"{what}: parameter `{name}` takes {value!r}, not a number; a "
                               f"limit table needs a numeric parameter", loc)
        unit = unit or parts[1]
    return unit


def _csv_rows(text: str) -> list[tuple[int, list[str], list[int]]]:
    """``(line number, cells, 1-based column of each cell)`` of the non-comment lines."""
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = next(csv.reader([line]))
        cols, quoted = [1], False
        for i, char in enumerate(line):
            if char == '"':
                quoted = not quoted
            elif char == "," and not quoted:
                cols.append(i + 2)
        rows.append((number, cells, cols))
    return rows


def _check_column_unit(name: str, unit: str, want: str, owner: str, loc: Location) -> None:
    """A column's header unit must have the dimension of ``want``, the unit ``owner`` (the
    parameter or the metric) is written in; any unit fits ``""`` (SI numbers, or a metric
    in its own SI unit). With ``want`` a unit and none in the header, the header lacks it."""
    try:
        check_unit(unit)
    except UnitError as exc:
        raise DiagramError(f"column `{name}`: {exc.message}", loc) from None
    if not want or (want == "1" and not unit):
        return
    if not unit:
        raise DiagramError(f"column `{name}` has no unit, but the {owner} is in {want}; "
                           f"write the header like `{name} [{want}]`", loc)
    _convert(f"1 {unit}", want, f"column `{name}` (for the {owner}, in {want})", loc)


def _convert(text: str, unit: str, what: str, loc: Location) -> float:
    try:
        return to_si(text, unit, what=what)
    except UnitError as exc:
        raise DiagramError(exc.message, loc) from None


def _table_number(cells: list[str], cols: list[int], col: int, names: list[str],
                  units: list[str], row: Location) -> float:
    """Cell ``col`` of a data row, in SI."""
    if col >= len(cells):
        raise DiagramError(f"the row has {len(cells)} cell(s); column `{names[col]}` is "
                           f"number {col + 1} of the header", Location(row.file, row.line, 1))
    cell = cells[col].strip()
    loc = Location(row.file, row.line, cols[col])
    try:
        number = float(cell)
    except ValueError:
        number = math.nan
    if not math.isfinite(number):
        raise DiagramError(f"`{cell}` in column `{names[col]}` is not a number", loc)
    if not units[col]:
        return number
    return _convert(f"{number!r} {units[col]}", WILDCARD, f"column `{names[col]}`", loc)
