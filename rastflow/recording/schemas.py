"""Message schemas of the MCAP files rastflow writes.

Signal channels use ROS 1 message encoding (schema encoding ``ros1msg``, message encoding
``ros1``): a block with outputs ``tension`` and ``speed`` gets the schema ::

    float64 tension
    float64 speed

and each message is the two values as little-endian float64, i.e. ``row.tobytes()``. A vector
port ``q`` of shape (2,), logged as fields ``q[0]``, ``q[1]``, becomes the fixed-size array
``float64[2] q`` (ROS 1 writes fixed arrays without a length prefix, so the bytes are the
same), which Foxglove plots as ``/pump.q[0]``. Foxglove decodes both encodings natively.

Field names that a ``ros1msg`` schema cannot spell are replaced in the schema by an
identifier (``a-b`` -> ``a_b``); the exact names are always also in the channel metadata
(``fields``), which is what :func:`rastflow.recording.read_mcap` prefers.

Auxiliary channels (``/_solver``, ``/_log``) are JSON with a jsonschema; ``/_log`` carries
``foxglove.Log`` records (:data:`FOXGLOVE_LOG_SCHEMA`, :func:`foxglove_log_record`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from enum import IntEnum
from typing import Any

RUN_METADATA_NAME = "rastflow.run"
"""Name of the metadata record holding ``RunInfo.metadata``."""

STATUS_METADATA_NAME = "rastflow.status"
"""Name of the metadata record holding ``RunStatus.as_metadata()``, written on close."""

_IDENT = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_ELEMENT = re.compile(r"([A-Za-z][A-Za-z0-9_]*)\[(\d+)\]\Z")
_DECL = re.compile(r"float64(?:\[(\d+)\])?\s+([A-Za-z][A-Za-z0-9_]*)\Z")


def ros1msg_definition(fields: Sequence[str]) -> str:
    """The ``ros1msg`` schema text for a message of float64 ``fields``, in order.

    Runs ``name[0] .. name[n-1]`` become ``float64[n] name``; any other name that is not an
    identifier is rewritten to one (and made unique). The payload layout is always
    ``len(fields)`` packed little-endian float64s.
    """
    lines: list[str] = []
    used: set[str] = set()
    i = 0
    while i < len(fields):
        match = _ELEMENT.match(fields[i])
        if match and match.group(2) == "0" and match.group(1) not in used:
            base = match.group(1)
            n = 1
            while i + n < len(fields) and fields[i + n] == f"{base}[{n}]":
                n += 1
            used.add(base)
            lines.append(f"float64[{n}] {base}")
            i += n
            continue
        name = fields[i]
        if not _IDENT.match(name) or name in used:
            name = _unique_identifier(name, used | set(fields))
        used.add(name)
        lines.append(f"float64 {name}")
        i += 1
    return "\n".join(lines)


def _unique_identifier(name: str, taken: set[str]) -> str:
    base = re.sub(r"\W", "_", name).strip("_") or "field"
    if not base[0].isalpha():
        base = "f_" + base
    candidate, k = base, 2
    while candidate in taken:
        candidate, k = f"{base}_{k}", k + 1
    return candidate


def ros1msg_fields(definition: str) -> tuple[str, ...]:
    """The field names of a ``ros1msg`` schema of float64 scalars and fixed arrays.

    The inverse of :func:`ros1msg_definition` for names it keeps. Raises ``ValueError`` on any
    other field type, since rastflow signal messages hold float64 only.
    """
    fields: list[str] = []
    for raw in definition.splitlines():
        if raw.startswith("==="):  # dependent message definitions follow; we have none
            break
        line = raw.split("#", 1)[0].strip()
        if not line or "=" in line:  # blank, comment or constant
            continue
        decl = _DECL.match(" ".join(line.split()))
        if decl is None:
            raise ValueError(f"ros1msg field `{line}` is not float64 or float64[n]; "
                             "rastflow signal channels hold float64 values only")
        size, name = decl.groups()
        if size is None:
            fields.append(name)
        else:
            fields.extend(f"{name}[{k}]" for k in range(int(size)))
    return tuple(fields)


class LogLevel(IntEnum):
    """``foxglove.LogLevel``."""

    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5


FOXGLOVE_LOG_SCHEMA: dict[str, Any] = {
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "title": "time",
            "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
            },
            "description": "Timestamp of log message",
        },
        "level": {
            "title": "foxglove.LogLevel",
            "description": "Log level",
            "oneOf": [
                {"title": level.name, "const": int(level),
                 "description": f"{level.name.capitalize()} log level"}
                for level in LogLevel
            ],
        },
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}
"""jsonschema of ``foxglove.Log`` (the fields of Foxglove's ``schemas/jsonschema/Log.json``
that the Log panel reads). Register it under the schema name ``foxglove.Log``."""

FOXGLOVE_LOG_SCHEMA_NAME = "foxglove.Log"


def foxglove_log_record(t_ns: int, level: LogLevel | int, message: str, name: str = "",
                        file: str = "", line: int = 0) -> dict[str, Any]:
    """A ``foxglove.Log`` record for ``Recorder.write_aux("/_log", t_ns, record)``."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"timestamp": {"sec": sec, "nsec": nsec}, "level": int(level), "message": message,
            "name": name, "file": file, "line": int(line)}
