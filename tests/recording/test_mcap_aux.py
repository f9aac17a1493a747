"""Auxiliary JSON channels (/_solver, /_log) round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from rastflow.recording import (
    FOXGLOVE_LOG_SCHEMA,
    LogLevel,
    McapRecorder,
    RunStatus,
    foxglove_log_record,
    read_mcap,
)


def test_aux_records_round_trip(tmp_path, info, blocks):
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.open(info)
    rec.write_signals(*blocks[0])
    rec.write_aux("/_solver", 1_000, {"step": 1, "h": 1e-3, "err": 0.25})
    rec.write_aux("/_solver", 2_000, {"step": np.int64(2), "h": np.float64(2e-3),
                                      "err": float("nan")})
    log = foxglove_log_record(1_500_000_001, LogLevel.WARNING, "valve `v1` saturated",
                              name="engine", file="engine.py", line=42)
    rec.write_aux("/_log", 1_500_000_001, log)
    rec.close(RunStatus("completed", t_stop=0.063))

    res = read_mcap(path)
    assert res.aux["/_solver"] == [(1_000, {"step": 1, "h": 1e-3, "err": 0.25}),
                                   (2_000, {"step": 2, "h": 2e-3, "err": None})]  # NaN -> null
    assert res.aux["/_log"] == [(1_500_000_001, log)]
    assert log["timestamp"] == {"sec": 1, "nsec": 500_000_001} and log["level"] == 3

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    channel = next(c for c in summary.channels.values() if c.topic == "/_log")
    schema = summary.schemas[channel.schema_id]
    assert channel.message_encoding == "json"
    assert (schema.name, schema.encoding) == ("foxglove.Log", "jsonschema")
    assert json.loads(schema.data) == FOXGLOVE_LOG_SCHEMA


def test_an_undeclared_aux_topic_is_a_key_error_with_a_hint(tmp_path, info):
    rec = McapRecorder(tmp_path / "run.mcap")
    rec.open(info)
    with pytest.raises(KeyError, match="did you mean `/_solver`"):
        rec.write_aux("/_solvr", 0, {})
    rec.close(RunStatus("completed", t_stop=0.0))


def test_foxglove_log_schema_has_the_log_panel_fields():
    props = FOXGLOVE_LOG_SCHEMA["properties"]
    assert set(props) == {"timestamp", "level", "message", "name", "file", "line"}
    assert set(props["timestamp"]["properties"]) == {"sec", "nsec"}
    levels = {o["title"]: o["const"] for o in props["level"]["oneOf"]}
    assert levels == {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
