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


def test_a_failing_run_does_not_squash_the_passing_band(tmp_path):
    """Issue 17 item 13: a legacy curve reaching 13,000 lbf beside two passing drives near
    850 lbf: the tension axis stays on the passing runs and the MIL band, and the failing
    run is labelled off scale with the value it reaches."""
    import numpy as np

    from rastflow.ra import metrics as mx
    from rastflow.ra.cases import Case
    from rastflow.ra.compare import _overlays

    t = np.linspace(0.0, 10.0, 2001)
    ones = np.ones_like(t)

    def series(tension_lbf):
        return (t, tension_lbf * mx.LBF, ones, ones, ones, 200e5 * ones)

    cases, results = [], []
    for name, tension, ok in (("secondary", 850 + 100 * np.sin(t), True),
                              ("legacy_acc", 850 + 150 * np.sin(t), True),
                              ("legacy_bare", 850 + 12150 * np.abs(np.sin(t)), False)):
        cases.append(Case(f"{name}/table1_850", "table1", f"{name}.yaml", "table1_850.yaml",
                          (), None, None, keep_series=True))
        results.append({"series": series(tension), "pass": ok, "deviation_lbf":
                        float(np.max(np.abs(tension - 850))), "limit_lbf": 225,
                        "tension_set_lbf": 850.0})
    written = _overlays(cases, results, str(tmp_path))
    assert len(written) == 1 and os.path.getsize(written[0]) > 0

    from matplotlib.figure import Figure

    captured = {}
    real = Figure.savefig

    def spy(self, *args, **kwargs):
        ax = self.axes[0]
        captured["ylim"] = ax.get_ylim()
        captured["labels"] = [line.get_label() for line in ax.get_lines()]
        return real(self, *args, **kwargs)

    Figure.savefig = spy
    try:
        _overlays(cases, results, str(tmp_path))
    finally:
        Figure.savefig = real
    lo, hi = captured["ylim"]
    assert lo > 500 and hi < 1300               # the band 625-1075 lbf with a margin
    assert any("legacy_bare" in s and "FAIL, off scale (reaches 13,000 lbf)" in s
               for s in captured["labels"])
    assert not any("secondary" in s and "off scale" in s for s in captured["labels"])


def test_an_override_note_is_printed_once_as_run_prints_it(tmp_path):
    """The workers load the diagrams, so the load's note on a bare number where the diagram
    writes lbf comes back with the rows: printed once on stderr (four runs, one note), and
    listed with each case in the report's page."""
    a, b = _two_diagrams(tmp_path, ripple_b="50 lbf")
    scenario = os.path.join(os.path.dirname(a), "scenarios", "table1_850.yaml")
    out = tmp_path / "out"
    res = compare(a, b, "--scenario", scenario, "--scenario", "bounce", "-o", str(out),
                  "--set", "ripple=50")
    notes = [line for line in res.stderr.splitlines() if line.startswith("note: ")]
    # once per diagram (both write ripple in lbf), each naming its diagram
    assert [n.split(": ")[1] for n in notes] == ["synth_a", "synth_b"], res.stderr
    note = notes[0][len("note: synth_a: "):]
    assert "ripple=50" in note and "not in lbf" in note and notes[1].endswith(note)
    rows = json.loads((out / "compare.json").read_text())
    assert all(r["load_notes"] == [note] for r in rows)
    # 50 N, not 50 lbf: the bare number is SI, as the note says
    assert abs(rows[0]["deviation_lbf"] - 50 / 4.4482216152605) < 1e-6
    md = (out / "compare.md").read_text()
    assert f"## Notes on the overrides\n\n- synth_a: {note}\n- synth_b: {note}\n" in md
    one = compare(a, "--scenario", scenario, "-o", str(tmp_path / "one"), "--set",
                  "ripple=50", "--json")
    assert one.stderr.strip() == f"note: {note}"      # one diagram: no name; --json too
    quiet = compare(a, "--scenario", scenario, "-o", str(tmp_path / "q"), "--set",
                    "ripple=50", "-q")
    assert "note:" not in quiet.stderr


def test_the_overlays_drawn_on_two_workers_are_the_files_one_draws(tmp_path):
    """The scenario overlays are drawn on the pool, one job a scenario: the same PNG bytes
    as drawn one after another here."""
    from types import SimpleNamespace

    import numpy as np

    from rastflow.ra import compare

    t = np.linspace(0.0, 38.0, 20_000)
    cases, results = [], []
    for scenario in ("table1_850.yaml", "table1_4000.yaml", "bounce.yaml"):
        for k, name in enumerate(("secondary_control", "legacy_pump_control")):
            part = "bounce" if scenario == "bounce.yaml" else "table1"
            cases.append(SimpleNamespace(name=f"{name}/{scenario}", part=part,
                                         scenario=scenario))
            wave = np.sin(2 * np.pi * 0.16 * t + k)
            results.append({"series": (t, 4000 + 300 * wave, 3 * wave, 200 + 5 * wave,
                                       100 * wave, 50 * wave),
                            "limit_lbf": 225, "tension_set_lbf": 900.0,
                            "deviation_lbf": 60.0 + k, "pass": k == 0})
    files = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        out.mkdir()
        paths = compare._overlays(cases, results, str(out), workers)
        files[workers] = {os.path.basename(p): open(p, "rb").read() for p in paths}
    assert sorted(files[1]) == ["bounce.png", "table1_4000.png", "table1_850.png"]
    assert files[1] == files[2]
