"""A sweep's results on disk: the output folder, the run log and the results table.

- **the folder** (:func:`check_out_dir`): rastflow writes only regular files it names inside
  the folder the user gave, never through a symbolic link or over anything else;
- **the run log** ``runs.jsonl`` (:class:`RunLog`, :func:`read_done`): one JSON line per
  finished run, appended and synced as batches finish, keyed so that a rerun takes only the
  lines of the same inputs; a line cut short by a kill is skipped;
- **the table** (:func:`build_table`, :func:`write_table`, :func:`read_table`): a pandas
  DataFrame, one row per run in run order (``run``, ``seed``, per axis its SI value and its
  text ``name [written]``, per metric its SI value, ``status``, ``outside``, ``error``,
  ``wall_s``, ``mcap``), written as Parquet (the units in the schema metadata) and CSV, each
  replaced atomically (a temporary file beside it, then a rename).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from typing import Any

from rastflow.errors import RastflowError
from rastflow.files import OutputRefused, check_writable
from rastflow.files import atomic_write as _atomic_write

RUNS_FILE = "runs.jsonl"
TABLE_CSV = "results.csv"
TABLE_PARQUET = "results.parquet"
MCAP_DIR = "mcap"
STATUS_OK, STATUS_LIMIT, STATUS_FAILED = "ok", "outside limits", "failed"
#: the columns that differ between two runs of the same sweep (timing, where files are)
TIMING_COLUMNS = ("wall_s",)
_TABLE_EVERY_S = 5.0


class SweepError(RastflowError):
    """A sweep that cannot start (output folder unusable, diagram unusable for the design)."""


class SweepOutputRefused(SweepError, OutputRefused):
    """The output folder cannot be written, found before any run: a usage error, exit 2, as
    for every command's output."""




def check_out_dir(out: str, extra_files: tuple[str, ...] = ()) -> None:
    """Make ``out`` (a folder) and check that every file rastflow will write there
    (``extra_files``: the figures) is a regular file or absent, never a link."""
    check_writable(out, (RUNS_FILE, TABLE_CSV, TABLE_PARQUET, "summary.md", *extra_files),
                   SweepOutputRefused, folders=(MCAP_DIR,))


def read_done(path: str, keys: dict[str, int]) -> dict[int, dict[str, Any]]:
    """Finished runs in ``runs.jsonl`` whose key is one of ``keys`` (key -> run index).
    A line cut short by a kill is ignored; a later line for a run replaces an earlier one."""
    done: dict[int, dict[str, Any]] = {}
    if not os.path.isfile(path):
        return done
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            try:
                entry = json.loads(line)
            except json.JSONDecodeError:
                continue
            index = keys.get(entry.get("key")) if isinstance(entry, dict) else None
            if index is not None and entry.get("run") == index:
                done[index] = entry
    return done


class RunLog:
    def __init__(self, out: str, keys_by_index: dict[int, str]):
        self.path = os.path.join(out, RUNS_FILE)
        self.keys = keys_by_index
        self.fh = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def add(self, entries: list[dict[str, Any]]) -> None:
        for entry in entries:
            entry = dict(entry, key=self.keys[entry["run"]])
            self.fh.write(json.dumps(entry, sort_keys=True, allow_nan=True) + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        self.fh.close()


def _si(written: str) -> Any:
    from rastflow.runs.design import si_value

    return si_value(written)


def _limit_ok(value: float, spec, row_si: dict[str, Any]) -> bool:
    lo, hi = limit_bounds(spec, row_si)
    return not ((lo is not None and value < lo) or (hi is not None and value > hi))


def limit_bounds(spec, row_si: dict[str, Any]) -> tuple[float | None, float | None]:
    """The metric's (min, max) limits for a row (SI); a limit may be a table over an axis."""
    bounds = []
    for which in ("min", "max"):
        fixed = getattr(spec, f"limit_{which}")
        table = getattr(spec, f"limit_{which}_table", None)
        if table is not None:
            bounds.append(table.at(row_si))
        else:
            bounds.append(fixed)
    return bounds[0], bounds[1]


def build_table(spec, rows, done: dict[int, dict[str, Any]], units: dict[str, str]):
    """The results DataFrame of the runs in ``done``, in run order."""
    import pandas as pd

    records = []
    for row in rows:
        entry = done.get(row.index)
        if entry is None:
            continue
        rec: dict[str, Any] = {"run": row.index, "seed": row.seed}
        row_si = {}
        for name, written in row.written:
            value = _si(written)
            row_si[name] = value
            rec[name] = value
            rec[f"{name} [written]"] = written
        outside = []
        for m in spec.metrics:
            value = entry.get("metrics", {}).get(m.name)
            rec[m.name] = float(value) if value is not None else math.nan
            if value is not None and not _limit_ok(float(value), m, row_si):
                outside.append(m.name)
        rec["status"] = (STATUS_FAILED if entry.get("failed") else
                         STATUS_LIMIT if outside else STATUS_OK)
        rec["outside"] = ",".join(outside)
        rec["error"] = entry.get("error", "")
        rec["wall_s"] = float(entry.get("wall_s", math.nan))
        rec["mcap"] = entry.get("mcap", "")
        records.append(rec)
    columns = ["run", "seed"]
    for ax in spec.axes:
        columns += [ax.name, f"{ax.name} [written]"]
    columns += [m.name for m in spec.metrics] + ["status", "outside", "error", "wall_s", "mcap"]
    df = pd.DataFrame.from_records(records, columns=columns)
    df.attrs["units"] = dict(units)
    df.attrs["sweep"] = spec.path
    return df


def column_units(spec, model, rows) -> dict[str, str]:
    """The SI unit of every numeric column: an axis takes the unit of the parameter it
    sets (else pint's base units of what is written), a metric its definition's unit."""
    from rastflow.engine.batch import parameter_slots, parameter_targets, parameter_units
    from rastflow.runs.metrics import metric_unit

    units: dict[str, str] = {"wall_s": "s"}
    slots, declared = parameter_slots(model), parameter_units(model)
    for ax in spec.axes:
        unit = ""
        try:
            targets = parameter_targets(model, ax.name, slots)
            unit = declared.get(targets[0], "")
        except RastflowError:
            unit = ""
        if unit in ("", "?") and rows:
            unit = _base_unit(dict(rows[0].written)[ax.name])
        units[ax.name] = unit
    for m in spec.metrics:
        units[m.name] = metric_unit(m, model)
    return units


def _base_unit(written: str) -> str:
    from rastflow.units import registry

    try:
        q = registry().Quantity(written)
    except Exception:  # noqa: BLE001 - not a quantity: a text axis has no unit
        return ""
    return f"{q.to_base_units().units:~}" or "1"


def write_table(df, out: str) -> tuple[str, str]:
    """``results.parquet`` and ``results.csv`` in ``out``, each replaced atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parquet = os.path.join(out, TABLE_PARQUET)
    csv = os.path.join(out, TABLE_CSV)
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta[b"rastflow.units"] = json.dumps(df.attrs.get("units", {})).encode()
    table = table.replace_schema_metadata(meta)
    atomic_write(parquet, lambda tmp: pq.write_table(table, tmp))
    atomic_write(csv, lambda tmp: df.to_csv(tmp, index=False))
    return parquet, csv


def atomic_write(path: str, write: Callable[[str], None]) -> None:
    _atomic_write(path, write, SweepError)


def read_table(out: str):
    """The results table a sweep wrote in ``out`` (with ``attrs["units"]``)."""
    import pyarrow.parquet as pq

    table = pq.read_table(os.path.join(out, TABLE_PARQUET))
    df = table.to_pandas()
    raw = (table.schema.metadata or {}).get(b"rastflow.units")
    df.attrs["units"] = json.loads(raw) if raw else {}
    return df


