"""`rastflow compare` on the synthetic RA stand-in of test_report (generic blocks only):
two diagrams, the same scenarios, one row per run, overlays, one MCAP per run, exit codes."""

import json
import os

from click.testing import CliRunner
from test_report import BOUNCE, DIAGRAM, TABLE, write

from rastflow.cli import main


def compare(*args):
    return CliRunner().invoke(main, ["compare", *args], catch_exceptions=False)


def _two_diagrams(tmp_path, ripple_b="300 lbf"):
    a = write(tmp_path / "ra" / "synth_a.yaml", DIAGRAM)
    # a variant by YAML alone: the same diagram with more ripple
    b = write(tmp_path / "ra" / "synth_b.yaml",
              f"version: 1\nname: synth_b\nvariant_of: synth_a.yaml\nset: {{ripple: {ripple_b}}}\n")
    write(tmp_path / "ra" / "scenarios" / "table1_850.yaml", TABLE.format(nominal=850,
                                                                          limit=225))
    write(tmp_path / "ra" / "scenarios" / "bounce.yaml", BOUNCE.format(extra=""))
    return a, b


def test_compare_writes_rows_overlays_and_one_mcap_per_run(tmp_path):
    a, b = _two_diagrams(tmp_path)
    out = tmp_path / "out"
    res = compare(a, b, "--scenario", "paper", "-o", str(out), "--jobs", "2")
    assert res.exit_code == 4, res.output  # synth_b's 300 lbf ripple exceeds +-225 lbf
    rows = json.loads((out / "compare.json").read_text())
    assert [(r["diagram_name"], r["scenario"]) for r in rows] == [
        ("synth_a", "table1_850"), ("synth_b", "table1_850"),
        ("synth_a", "bounce"), ("synth_b", "bounce")]
    dev_a, dev_b = rows[0], rows[1]
    assert abs(dev_a["deviation_lbf"] - 100.0) < 1e-6 and dev_a["pass"] is True
    assert abs(dev_b["deviation_lbf"] - 300.0) < 1e-6 and dev_b["pass"] is False
    for r in rows:
        assert {"diagram", "scenario", "limit_lbf", "pass", "pressure_bar",
                "q_pump_peak_lpm", "q_motor_peak_lpm", "installed_power_kw", "mcap"} <= set(r)
        assert os.path.getsize(r["mcap"]) > 0
    assert "energy_recovered_kj_per_cycle" in dev_a and rows[2]["peak_lbf"] > 4000
    for png in ("table1_850.png", "bounce.png"):
        assert (out / png).stat().st_size > 0
    md = (out / "compare.md").read_text()
    assert "| table1_850 | synth_b | 300.0 | 225 |" in md and "**FAIL**" in md


def test_compare_passes_with_exit_0_and_one_scenario_file(tmp_path):
    a, b = _two_diagrams(tmp_path, ripple_b="50 lbf")
    scenario = os.path.join(os.path.dirname(a), "scenarios", "table1_850.yaml")
    res = compare(a, b, "--scenario", scenario, "-o", str(tmp_path / "out"), "--json")
    assert res.exit_code == 0, res.output
    rows = json.loads(res.output)
    assert [round(r["deviation_lbf"], 3) for r in rows] == [100.0, 50.0]


def test_compare_refuses_an_unknown_scenario_with_a_usage_error(tmp_path):
    a, b = _two_diagrams(tmp_path)
    res = compare(a, b, "--scenario", "tabel1", "-o", str(tmp_path / "out"))
    assert res.exit_code == 2
    assert "tabel1" in res.stderr and len(res.stderr.strip().splitlines()) == 1
