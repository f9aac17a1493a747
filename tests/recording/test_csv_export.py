"""export_csv: time column in s, one column per signal with its unit, full precision."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from rastflow.recording import McapRecorder, RunStatus, export_csv


@pytest.fixture
def mcap_file(tmp_path, info, blocks):
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    rec.open(info)
    for block in blocks:
        rec.write_signals(*block)
    rec.close(RunStatus("completed", t_stop=0.249))
    return path


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(x) for x in row] for row in rows[1:]])


def test_all_signals_with_units_and_exact_values(tmp_path, mcap_file, blocks):
    out = tmp_path / "run.csv"
    export_csv(mcap_file, out)
    header, table = read_csv(out)
    assert header == ["t", "cable.tension [N]", "cable.speed [m/s]", "primary/pump.q[0] [m^3/s]",
                      "primary/pump.q[1] [m^3/s]", "primary/pump.p_s [Pa]", "drum.omega [rad/s]"]
    t_ns = np.concatenate([t for t, _ in blocks])
    values = np.concatenate([v for _, v in blocks], axis=0)
    assert np.array_equal(table[:, 0], t_ns / 1e9)
    # repr() round-trips every float64, NaN payloads aside (text has a single `nan`).
    nan = np.isnan(values)
    assert np.array_equal(np.isnan(table[:, 1:]), nan)
    assert table[:, 1:][~nan].tobytes() == values[~nan].tobytes()


def test_selected_signals_in_the_given_order(tmp_path, mcap_file, blocks):
    out = tmp_path / "sel.csv"
    export_csv(mcap_file, out, signals=["/drum.omega", "primary.pump.q[1]"])
    header, table = read_csv(out)
    assert header == ["t", "drum.omega [rad/s]", "primary/pump.q[1] [m^3/s]"]
    values = np.concatenate([v for _, v in blocks], axis=0)
    assert table[:, 1].tobytes() == values[:, 5].tobytes()


def test_an_unknown_signal_is_a_key_error_with_a_hint(tmp_path, mcap_file):
    out = tmp_path / "bad.csv"
    with pytest.raises(KeyError, match="did you mean `cable.tension`"):
        export_csv(mcap_file, out, signals=["cable.tensoin"])
    assert not out.exists()
