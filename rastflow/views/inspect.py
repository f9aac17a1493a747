"""What is in a run file: :func:`describe_run` summarizes an MCAP file rastflow wrote.

The summary is plain JSON-able data (``rastflow inspect --json`` prints it as is):

- ``channels``: one entry per block topic with its fields, units, sample counts and the
  min / max / mean / RMS of each signal over its finite samples (``None`` when there is none);
- ``time``: first and last log time, number of ticks, median log period;
- ``run``: the ``rastflow.run`` metadata (diagram, hash, overrides, scenario, aliases), the
  ``sim.*`` settings decoded back to numbers, versions, seed and backend;
- ``parameters``: the resolved block parameters (``resolved_params.json`` attachment, SI), with
  the unit of each where the block type is installed;
- ``status``: completed / failed / interrupted, ``t_stop``, reason, wall time;
- ``solver``: the solver statistics (last ``/_solver`` record, else the status record);
- ``log``: the number of ``/_log`` (``foxglove.Log``) events, per level, and the warnings and
  errors among them;
- ``attachments``: name and size of every attachment.

Nothing is printed here; the CLI formats the dictionary.
"""

from __future__ import annotations

import ast
import json
import math
import os
import re
from typing import Any

import numpy as np

#: ``foxglove.LogLevel`` names by value.
LOG_LEVELS = {0: "UNKNOWN", 1: "DEBUG", 2: "INFO", 3: "WARNING", 4: "ERROR", 5: "FATAL"}

#: at most this many warning/error log messages are kept in the summary.
MAX_LOG_MESSAGES = 20

_RUN_KEYS = ("diagram", "diagram_name", "diagram_hash", "scenario", "backend")
_VERSION_KEYS = ("rastflow_version", "numpy_version", "python_version", "platform")


def decode_setting(text: str) -> Any:
    """A ``sim.*`` metadata value (written with ``repr``) back as a Python value.

    ``"0.001"`` -> 0.001, ``"None"`` -> None, ``"('a.x', 'b.y')"`` -> tuple; a plain word
    such as a solver name stays a string.
    """
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return text


def sim_settings(metadata: dict[str, str]) -> dict[str, Any]:
    """The ``sim.*`` entries of a run's metadata, decoded, without the prefix."""
    return {k[4:]: decode_setting(v) for k, v in metadata.items() if k.startswith("sim.")}


def _json_list(text: str | None) -> Any:
    if not text:
        return None
    try:
        return json.loads(text)
    except ValueError:
        return text


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def signal_stats(values: np.ndarray) -> dict[str, Any]:
    """Sample count, non-finite count, min, max, mean and RMS over the finite samples."""
    finite = values[np.isfinite(values)]
    out: dict[str, Any] = {"samples": int(values.size),
                           "non_finite": int(values.size - finite.size)}
    if finite.size:
        # scaled by the largest magnitude, so values near 1e300 do not overflow the squares
        scale = float(np.max(np.abs(finite)))
        rms = scale * float(np.sqrt(np.mean(np.square(finite / scale)))) if scale > 0 else 0.0
        with np.errstate(over="ignore"):
            mean = float(finite.mean())
        out.update(min=float(finite.min()), max=float(finite.max()),
                   mean=_finite_or_none(mean), rms=_finite_or_none(rms))
    else:
        out.update(min=None, max=None, mean=None, rms=None)
    return out


def _param_units(types: dict[str, str], params: dict[str, dict[str, Any]],
                 attachments: dict[str, bytes]) -> dict[str, dict[str, str]]:
    """The declared SI unit of each resolved parameter: as the run recorded them
    (``param_units.json``, every block's, user blocks' too), else, for a file from before
    that, from the block types that are installed."""
    recorded = attachments.get("param_units.json")
    if recorded is not None:
        try:
            units = json.loads(recorded)
        except ValueError:
            units = None
        if isinstance(units, dict):
            return {str(p): {str(k): str(v) for k, v in u.items()}
                    for p, u in units.items() if isinstance(u, dict)}
    try:
        from rastflow.block import numeric_param_units
        from rastflow.registry import lookup
    except ImportError:  # pragma: no cover - rastflow itself is broken
        return {}
    units: dict[str, dict[str, str]] = {}
    for path, values in params.items():
        type_name = types.get(path)
        if not type_name or ":" in type_name:
            continue    # a run file is data: `module:Class` types would import code
        try:
            block_units = numeric_param_units(lookup(type_name).Params, values)
        except Exception:  # an uninstalled plugin type: units stay unknown
            continue
        if block_units:
            units[path] = block_units
    return units


_EVENT = re.compile(r"^event (?P<name>\S+) at t = (?P<t>\S+) s(?:: (?P<change>.*))?$")


def event_rows(log_records) -> list[dict[str, Any]]:
    """The events of a run from its ``/_log`` records: time, block, event (the block's
    zero crossing) and the state change its reset made (``block.state a -> b; ...``,
    empty when the reset changed nothing)."""
    rows = []
    for t_ns, rec in log_records:
        match = _EVENT.match(str(rec.get("message", "")))
        if match is None:
            continue
        block, _, event = match.group("name").rpartition(".")
        rows.append({"t": t_ns / 1e9, "block": block, "event": event,
                     "change": match.group("change") or ""})
    return rows


def describe_run(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Summarize the run file ``path`` (see the module docstring for the keys).

    Raises ``OSError`` if the file cannot be read and ``ValueError`` if it is not an MCAP
    file of rastflow signals.
    """
    from rastflow.recording import read_attachments, read_mcap

    path = os.fspath(path)
    result = read_mcap(path)
    attachments = read_attachments(path)
    meta = result.metadata

    channels = []
    for ch in result.channels:
        fields = []
        messages = int(result.t_ns.size)
        for name, unit in zip(ch.fields, ch.units, strict=True):
            signal = f"{ch.topic.lstrip('/')}.{name}"
            fields.append({"name": name, "signal": signal,
                           "unit": unit, **signal_stats(result[signal])})
            messages = int(result.t_ns_of(signal).size)
        channels.append({"topic": ch.topic, "block_type": ch.block_type,
                         "messages": messages, "fields": fields})

    t_ns = result.t_ns
    period = float(np.median(np.diff(t_ns))) / 1e9 if t_ns.size > 1 else None
    time_range = {"t_start": float(t_ns[0]) / 1e9 if t_ns.size else None,
                  "t_end": float(t_ns[-1]) / 1e9 if t_ns.size else None,
                  "ticks": int(t_ns.size), "log_period": period}

    sim = sim_settings(meta)
    run = {k: meta.get(k, "") for k in _RUN_KEYS}
    run["overrides"] = _json_list(meta.get("overrides")) or []
    run["aliases"] = _json_list(meta.get("aliases")) or {}
    run["backend_requested"] = sim.get("backend")
    run["seed"] = sim.get("seed")
    run["solver"] = sim.get("solver")
    run["versions"] = {k.removesuffix("_version"): meta[k] for k in _VERSION_KEYS if k in meta}
    run["settings"] = sim
    run["other"] = {k: v for k, v in meta.items()
                    if not k.startswith("sim.") and k not in _RUN_KEYS + _VERSION_KEYS
                    and k not in ("overrides", "aliases")}

    params: dict[str, dict[str, Any]] = {}
    if "resolved_params.json" in attachments:
        try:
            params = json.loads(attachments["resolved_params.json"])
        except ValueError:
            params = {}
    types = {ch.topic.lstrip("/"): ch.block_type for ch in result.channels if ch.block_type}

    status = result.status
    status_info = ({"state": status.state, "t_stop": _finite_or_none(status.t_stop),
                    "reason": status.reason, "wall_s": status.wall_s} if status else
                   {"state": "unknown", "t_stop": None,
                    "reason": "the file has no rastflow.status record", "wall_s": None})

    solver_records = result.aux.get("/_solver", [])
    solver_stats = dict(solver_records[-1][1]) if solver_records else \
        (dict(status.stats) if status else {})

    log_records = result.events     # without the run's own start and end records
    by_level: dict[str, int] = {}
    notable = []
    for t, rec in log_records:
        level = LOG_LEVELS.get(int(rec.get("level", 0)), str(rec.get("level")))
        by_level[level] = by_level.get(level, 0) + 1
        if int(rec.get("level", 0)) >= 3 and len(notable) < MAX_LOG_MESSAGES:
            notable.append({"t": t / 1e9, "level": level, "message": rec.get("message", "")})

    return {
        "path": path,
        "channels": channels,
        "signals": sum(len(c["fields"]) for c in channels),
        "time": time_range,
        "run": run,
        "parameters": params,
        "parameter_units": _param_units(types, params, attachments),
        "status": status_info,
        "solver": {"name": sim.get("solver"), "records": len(solver_records),
                   "stats": solver_stats},
        "log": {"events": len(log_records), "by_level": by_level, "notable": notable},
        "events": event_rows(log_records),
        "attachments": {name: len(data) for name, data in sorted(attachments.items())},
    }
