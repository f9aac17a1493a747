"""Reading time tables from CSV files, with units in the header (``v [ft/s]``)."""

from __future__ import annotations

import csv
import re

import numpy as np

from rastflow.errors import DiagramError, Location, UnitError
from rastflow.units import to_si

_HEADER = re.compile(r"^\s*([^\[\]]+?)\s*(?:\[([^\]]*)\])?\s*$")


def read_csv_column(path: str, column: str, unit: str) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and values (in ``unit``) of one column of a CSV time table.

    Errors name the file, line and column. Times must be strictly increasing.
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise DiagramError(f"cannot read table: {exc.strerror}", Location(path)) from None
    rows = [r for r in rows if r and not r[0].lstrip().startswith("#")]
    if len(rows) < 3:
        raise DiagramError("a table needs a header row and at least two data rows",
                           Location(path, 1, 1))
    names, units = [], []
    for cell in rows[0]:
        m = _HEADER.match(cell)
        names.append(m.group(1) if m else cell.strip())
        units.append(m.group(2) if m and m.group(2) else None)
    tcol = next((i for i, n in enumerate(names) if n in ("t", "time")), None)
    if tcol is None:
        raise DiagramError("the table has no time column `t`", Location(path, 1, 1))
    if column not in names:
        raise DiagramError(f"the table has no column `{column}`; it has {', '.join(names)}",
                           Location(path, 1, 1))
    vcol = names.index(column)
    t_scale = _scale(units[tcol], "s", path, tcol)
    v_scale = _scale(units[vcol], unit, path, vcol)
    times, values = [], []
    for lineno, row in enumerate(rows[1:], start=2):
        try:
            times.append(float(row[tcol]) * t_scale)
            values.append(float(row[vcol]) * v_scale)
        except (ValueError, IndexError):
            bad = tcol if len(row) <= tcol or not _is_float(row[tcol]) else vcol
            raise DiagramError(f"row {lineno - 1}: `{row[bad] if len(row) > bad else ''}` in "
                               f"column `{names[bad]}` is not a number",
                               Location(path, lineno, bad + 1)) from None
    t = np.array(times)
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0)) + 3
        raise DiagramError("table times must increase strictly", Location(path, i, tcol + 1))
    v = np.array(values)
    t.setflags(write=False)
    v.setflags(write=False)
    return t, v


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _scale(header_unit: str | None, unit: str, path: str, col: int) -> float:
    if header_unit is None or unit == "?":
        return 1.0 if header_unit is None else to_si(f"1 {header_unit}", "?")
    try:
        return to_si(f"1 {header_unit}", unit, what=f"table column {col + 1}")
    except UnitError as exc:
        raise DiagramError(exc.message, Location(path, 1, col + 1)) from None
