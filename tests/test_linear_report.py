"""``rastflow report linear``: the RA tension loop's margins and bandwidth at each Table 1
row (at rest and paying out at the peak speed) and the k_a root locus."""

from __future__ import annotations

import json
import math
import os
import shutil

import pytest

from rastflow.ra.linear_study import LinearCase, ka_locus, linear_row, run_linear_report

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RA = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
ROW_4000 = os.path.join(ROOT, "diagrams", "scenarios", "table1_4000.yaml")


def test_a_row_has_margins_at_rest_and_paying_out_at_its_peak_speed():
    row = linear_row(LinearCase("table1_4000", RA, ROW_4000))
    assert "error" not in row, row.get("error")
    assert row["tension_lbf"] == pytest.approx(4000.0)
    assert row["peak_speed_ftps"] == pytest.approx(10.0)
    for point in ("rest", "payout"):
        m = row[point]
        assert m["stable"]
        assert m["gain_margin_db"] > 6.0 and m["phase_margin_deg"] > 30.0
        assert 0.1 < m["gain_crossover_hz"] < m["phase_crossover_hz"]
        assert 0.1 < m["bandwidth_hz"] < 10.0
    # paying out: three quarters of a 9.5 /min heave period (the sine's outward peak after
    # the 3 s ramp-in), the drum turning at the peak speed over its radius, outwards
    pay = row["payout"]
    assert pay["t_s"] == pytest.approx(0.75 * 60.0 / 9.5, rel=1e-12)
    assert pay["drum_speed_rad_s"] < 0.0
    # the rest's servo kink (|flow| drawn from supply at a centred spool) is named
    assert any("servo.y2" in k for k in row["rest"]["kinks"])


def test_a_row_carries_the_loads_note_on_a_bare_number():
    # `report linear` prints it, as `run` would: 4000 is newtons here (899 lbf), not lbf
    case = LinearCase("table1_850", RA, os.path.join(ROOT, "diagrams", "scenarios",
                                                     "table1_850.yaml"),
                      overrides=("tension_set=4000",), payout=False)
    row = linear_row(case)
    assert "error" not in row, row.get("error")
    (note,) = row["load_notes"]
    assert "tension_set=4000" in note and "not in lbf" in note
    assert row["tension_lbf"] == pytest.approx(4000 / 4.4482216152605)


def test_the_ka_locus_finds_where_the_cable_drum_mode_goes_unstable():
    case = LinearCase("table1_850", RA, os.path.join(ROOT, "diagrams", "scenarios",
                                                     "table1_850.yaml"))
    locus = ka_locus(case, [0.8, 1.3])
    first, last = locus["rows"]
    assert first["pole"][0] < 0.0 <= last["pole"][0]   # physics.md's 0.8 is still stable
    crossing = locus["crossing"]
    assert 0.8 < crossing["k_a"] < 1.3
    assert 10.0 < crossing["frequency_hz"] < 60.0
    states = {s["state"] for s in crossing["states"]}
    assert "secondary/acceleration_feedforward:z" in states


def test_the_report_writes_its_table_and_figures(tmp_path):
    # one row (a copy of the diagrams with only the 850 lbf scenario) and a two-point locus
    shutil.copytree(os.path.join(ROOT, "diagrams"), tmp_path / "d")
    for name in os.listdir(tmp_path / "d" / "scenarios"):
        if name != "table1_850.yaml":
            os.remove(tmp_path / "d" / "scenarios" / name)
    out = tmp_path / "out"
    report = run_linear_report(str(tmp_path / "d" / "secondary_control.yaml"), str(out),
                               jobs=1, ka_values=(0.8, 1.3))
    assert [r["case"] for r in report["rows"]] == ["table1_850"]
    for name in ("linear.json", "linear.md", "linear_bode.png", "linear_ka_locus.png"):
        assert (out / name).stat().st_size > 0
    data = json.loads((out / "linear.json").read_text())
    assert math.isfinite(data["rows"][0]["rest"]["gain_margin_db"])
    text = (out / "linear.md").read_text()
    assert "| table1_850 | 850 | 18.0 |" in text
    assert "crosses into the right half plane at k_a = 1.0" in text


def _row(case, tension, gm, pm, t):
    part = {"t_s": t, "gain_margin_db": gm, "phase_margin_deg": pm, "phase_crossover_hz": 40.5,
            "gain_crossover_hz": 0.74, "bandwidth_hz": 0.89, "kinks": []}
    return {"case": case, "tension_lbf": tension, "peak_speed_ftps": 18.0, "rest": part,
            "payout": dict(part, t_s=4.737)}


def test_rows_that_agree_are_explained_and_rows_that_differ_are_not():
    from rastflow.ra.linear_study import markdown

    base = {"diagram": "d.yaml", "open_at": "pi.F_m", "setpoint": "pi.F_set", "jobs": 1,
            "wall_s": 1.0}
    same = markdown(dict(base, rows=[_row("a", 850, 24.774, 79.842, 0),
                                     _row("b", 4000, 24.794, 79.842, 0)]))
    assert "The rows agree closely (at rest: GM 24.774 to 24.794 dB" in same
    assert "same time in every row" in same
    apart = markdown(dict(base, rows=[_row("a", 850, 24.0, 79.8, 0),
                                      _row("b", 4000, 18.0, 60.0, 0)]))
    assert "The rows agree" not in apart


def test_linear_md_lists_an_override_note_once():
    from rastflow.ra.linear_study import markdown

    note = "command line (--set tension_set=4000): read in SI units (not in lbf)"
    report = {"diagram": "secondary_control.yaml", "open_at": "u", "setpoint": "F_set",
              "wall_s": 0.0, "jobs": 1,
              "rows": [{"case": c, "error": {"message": "stood in for"}, "load_notes": [note]}
                       for c in ("table1_850", "table1_1500")]}
    text = markdown(report)
    assert "## Notes on the overrides" in text and text.count(note) == 1
