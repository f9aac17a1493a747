"""`rastflow report` on a tiny synthetic stand-in for the RA diagram (generic blocks only).

The stand-in exports the RA aliases: tension = F_set + A sin(2 pi f t) + a step of `bump` at
`stop_time`, so the Table 1 deviation is A and the bounce peak F_set + bump, exactly.
A fast 4 Hz heave keeps the runs at 1.5 s (3000 RK4 steps).
"""

import json
import os
import textwrap

import pytest
from click.testing import CliRunner

import rastflow
from rastflow.cli import main

DIAGRAM = """\
    version: 1
    name: synth_ra
    parameters:
      tension_set: 850 lbf
      v_peak: 18 ft/s
      heave_rate: 4 Hz
      profile: sine
      stop_time: 0.5 s
      ramp_time: 0.25 s
      p_set: 207 bar
      ripple: {value: 100 lbf, calibrated: "fitted against Figure 8 (Table 1, 850 lbf)"}
      bump: 0 lbf
      growth: {value: 0, doc: "rate of a side state x' = growth x; large values blow up"}
    blocks:
      - {id: fset, type: constant, params: {value: $tension_set, unit: N}}
      - {id: wave, type: sine, params: {amplitude: $ripple, frequency: $heave_rate, unit: N}}
      - {id: stop, type: step, params: {time: $stop_time, before: 0, after: $bump, unit: N}}
      - {id: tension, type: sum, params: {signs: "+++", unit: N}}
      - {id: speed, type: sine,
         params: {amplitude: $v_peak, frequency: $heave_rate, phase: 1.5707963, unit: m/s}}
      - {id: ps, type: constant, params: {value: $p_set, unit: Pa}}
      - {id: qp, type: gain, params: {k: 0.001}}
      - {id: qm, type: gain, params: {k: -0.001}}
      - {id: side, type: integrator, initial: {x: 1}}
      - {id: grow, type: gain, params: {k: $growth}}
    connections:
      - {from: fset.y, to: tension.in1}
      - {from: wave.y, to: tension.in2}
      - {from: stop.y, to: tension.in3}
      - {from: speed.y, to: [qp.u, qm.u]}
      - {from: side.y, to: grow.u}
      - {from: grow.y, to: side.u}
    aliases:
      tension: tension.y
      cable_speed: speed.y
      supply_pressure: ps.y
      q_pump: qp.y
      q_motor: qm.y
    simulation: {t_end: 1.5 s, solver: rk4, dt: 0.5 ms, log: {rate: 2 kHz}}
    """

TABLE = """\
    version: 1
    set: {{tension_set: {nominal} lbf}}
    metric: {{kind: deviation, limit_lbf: {limit}, paper_lbf: 108, nominal_lbf: {nominal},
              peak_speed_ftps: 18}}
    """

# nominal_lbf and peak_speed_ftps left out: they come from tension_set and v_peak
TABLE_SHORT = """\
    version: 1
    set: {{tension_set: {nominal} lbf, v_peak: 12 ft/s}}
    metric: {{kind: deviation, signal: tension, limit_lbf: {limit}, paper_lbf: 108}}
    """

BOUNCE = """\
    version: 1
    set: {{tension_set: 4000 lbf, ripple: 0 lbf, bump: 460 lbf, profile: bounce}}
    simulation: {{t_end: 1 s{extra}}}
    metric: {{kind: bounce_peak, signal: tension, after: 0.5 s, limit_lbf: 5500,
              paper_lbf: 4460}}
    """


def write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return str(path)


@pytest.fixture
def diagram(tmp_path):
    path = write(tmp_path / "ra" / "synth.yaml", DIAGRAM)
    write(tmp_path / "ra" / "scenarios" / "table1_850.yaml", TABLE.format(nominal=850,
                                                                          limit=225))
    write(tmp_path / "ra" / "scenarios" / "bounce.yaml", BOUNCE.format(extra=""))
    return path


def report(*args):
    return CliRunner().invoke(main, ["report", *args], catch_exceptions=False)


def test_paper_report_passes_and_writes_everything(diagram, tmp_path):
    out = tmp_path / "out"
    res = report("paper", "-o", str(out), "--diagram", diagram, "--jobs", "1")
    assert res.exit_code == 0, res.output
    assert "total wall time" in res.output
    for name in ("report.md", "report.json", "table1_850.mcap", "table1_850.png",
                 "bounce.mcap", "bounce.png"):
        assert (out / name).stat().st_size > 0, name
    data = json.loads((out / "report.json").read_text())
    assert {"table1", "bounce", "pressure_bar", "wall_s"} <= set(data)
    (row,) = data["table1"]
    assert {"nominal_lbf", "peak_speed_ftps", "limit_lbf", "paper_lbf", "deviation_lbf",
            "pass", "deviation_from_mean_lbf", "deviation_no_reversal_lbf", "mcap",
            "wall_s"} <= set(row)
    # tension is F_set + 100 lbf sin(...), sampled on its crest (2 kHz is a multiple of 4 Hz
    # times 4): the deviation is the ripple amplitude to float rounding
    assert row["deviation_lbf"] == pytest.approx(100.0, rel=1e-9)
    assert row["pass"] is True and row["nominal_lbf"] == 850
    assert row["label"] == "calibrated" and row["calibrated_by"] == ["ripple"]
    assert row["window_s"] == [1.0, 1.5]
    assert row["energy_kj_per_cycle"]["recoverable_kj"] > 0
    bounce = data["bounce"]
    assert {"peak_lbf", "limit_lbf", "paper_lbf", "pass"} <= set(bounce)
    assert bounce["peak_lbf"] == pytest.approx(4460.0) and bounce["pass"] is True
    assert bounce["label"] == "predicted"
    assert data["pressure_bar"] == {"set": pytest.approx(207.0), "min": pytest.approx(207.0),
                                    "max": pytest.approx(207.0)}
    assert data["status"] == "pass" and data["run"]["solver"] == "rk4"
    result = rastflow.read_mcap(row["mcap"])
    assert result.status.state == "completed"
    # the report logs what its metrics, plots and compare read: the signal aliases
    assert row["logged"] == "the signal aliases"
    assert sorted(result.names) == ["ps.y", "qm.y", "qp.y", "speed.y", "tension.y"]
    md = (out / "report.md").read_text()
    assert "| table1_850 | 850 | 18 | 225 | 108 | 100.0 |" in md
    assert "rastflow report paper -o" in md and "![bounce](bounce.png)" in md


def test_an_override_note_is_printed_and_listed_in_the_report(diagram, tmp_path):
    """`--set ripple=50` over a value the diagram writes in lbf is 50 N, as `run` would note:
    the report prints the note once and lists it once in report.md, with the cases it
    applies to (every case's load made it)."""
    out = tmp_path / "out"
    res = report("paper", "-o", str(out), "--diagram", diagram, "--jobs", "1",
                 "--set", "ripple=50")
    notes = [line for line in res.stderr.splitlines() if line.startswith("note: ")]
    assert len(notes) == 1 and "not in lbf" in notes[0], res.stderr
    md = (out / "report.md").read_text()
    note = notes[0][len("note: "):]
    assert f"- table1_850, bounce: {note}" in md and md.count(note) == 1


def test_a_case_over_its_limit_exits_4_on_two_processes(diagram, tmp_path):
    scenarios = os.path.join(os.path.dirname(diagram), "scenarios")
    write(tmp_path / scenarios / "table1_1500.yaml", TABLE_SHORT.format(nominal=1500, limit=1))
    out = tmp_path / "out"
    res = report("table1", "-o", str(out), "--diagram", diagram, "--jobs", "2", "--json")
    assert res.exit_code == 4, res.output
    data = json.loads(res.output)
    assert [r["nominal_lbf"] for r in data["table1"]] == [850, 1500]  # sorted by nominal
    assert [r["pass"] for r in data["table1"]] == [True, False]
    assert data["table1"][1]["peak_speed_ftps"] == 12.0
    assert data["bounce"] is None and data["jobs"] == 2 and data["status"] == "fail"
    assert not (out / "bounce.mcap").exists()
    assert "**FAIL**" in (out / "report.md").read_text()


def test_slow_logging_is_refused_before_running(diagram, tmp_path):
    bounce = write(tmp_path / "ra" / "scenarios" / "bounce.yaml",
                   BOUNCE.format(extra=", log: {rate: 1 kHz}"))
    res = report("bounce", "-o", str(tmp_path / "out"), "--diagram", diagram, "--jobs", "1")
    assert res.exit_code == 3
    (line,) = res.stderr.strip().splitlines()
    assert line.startswith(f"{bounce}: diagram error: ") and "1000 Hz" in line
    assert "simulation.log.rate=2kHz" in line
    assert not (tmp_path / "out" / "bounce.mcap").exists()


def test_a_failing_run_exits_1(diagram, tmp_path):
    res = report("bounce", "-o", str(tmp_path / "out"), "--diagram", diagram, "--jobs", "1",
                 "--set", "growth=1e5")  # x' = 1e5 x overflows within a few RK4 steps
    assert res.exit_code == 1
    assert "simulation error: " in res.stderr
    data = json.loads((tmp_path / "out" / "report.json").read_text())
    assert data["bounce"]["error"]["kind"] == "simulation" and data["bounce"]["pass"] is None


def test_missing_scenarios_are_a_usage_error(tmp_path):
    lone = write(tmp_path / "lone.yaml", DIAGRAM)
    res = report("paper", "-o", str(tmp_path / "out"), "--diagram", lone)
    assert res.exit_code == 2
    assert "no Table 1 scenarios" in res.stderr


STUDY_PARAMETERS = """\
      k_a: {value: 1, chosen: "the ripple's gain, so the k_a study scales the deviation"}
      M_m: 2 N*m
      M_w0: 20 N*m
      v_eps_motor: 0.5 rad/s
      v_eps_drum: 0.1 rad/s
      v_eps_piston: 1 mm/s
      friction: tanh
      controller_period: 0 s
"""


@pytest.fixture
def study_diagram(tmp_path):
    text = DIAGRAM.replace("      bump: 0 lbf\n", "      bump: 0 lbf\n" + STUDY_PARAMETERS)
    text = text.replace("  - {from: wave.y, to: tension.in2}",
                        "  - {from: wave.y, to: ka.u}\n      - {from: ka.y, to: tension.in2}")
    text = text.replace("      - {id: side,", "      - {id: ka, type: gain, params: {k: $k_a}}\n"
                                               "      - {id: side,")
    path = write(tmp_path / "ra" / "synth.yaml", text)
    write(tmp_path / "ra" / "scenarios" / "table1_850.yaml", TABLE.format(nominal=850,
                                                                          limit=225))
    write(tmp_path / "ra" / "scenarios" / "bounce.yaml", BOUNCE.format(extra=""))
    return path


def test_study_cases_scale_the_diagram_values_by_20_percent():
    from rastflow.ra.studies import study_cases

    ra = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                      "diagrams", "secondary_control.yaml")
    cases = study_cases(ra, os.path.join(os.path.dirname(ra), "scenarios"))
    by = {(c.study, c.variant, c.part): c for c in cases}
    low = by[("sensitivity", "friction torques M_m, M_w0 x0.8", "table1")]
    # params/ra_cable.yaml: M_m = 2.5 N*m, M_w0 = 19.9 N*m
    assert low.overrides == (f"M_m={2.5 * 0.8!r} N*m", f"M_w0={19.9 * 0.8!r} N*m")
    assert low.scenario.endswith("table1_850.yaml") and low.mcap is None and low.png is None
    assert by[("controller", "discrete 2 kHz", "bounce")].overrides == (
        "controller_period=0.5 ms",)
    assert ("friction", "sign", "table1") in by and ("friction", "sign", "bounce") not in by
    assert len(cases) == 2 + 3 * 2 * 2 + 2 + 2


def test_studies_run_and_measure_each_change(study_diagram, tmp_path):
    out = tmp_path / "out"
    res = report("studies", "-o", str(out), "--diagram", study_diagram, "--jobs", "2")
    assert res.exit_code == 0, res.output
    data = json.loads((out / "report.json").read_text())
    assert data["table1"] == [] and data["bounce"] is None
    studies = data["studies"]
    ka = {(e["variant"], e["case"]): e for e in studies["sensitivity"]}
    low = ka[("acceleration feed-forward gain k_a x0.8", "table1_850")]
    # deviation = k_a * 100 lbf here, so -20 % exactly; the bounce has no ripple
    assert low["value_lbf"] == pytest.approx(80.0, rel=1e-9)
    assert low["change_pct"] == pytest.approx(-20.0, abs=1e-6) and low["pass"] is True
    assert ka[("acceleration feed-forward gain k_a x1.2", "bounce")]["change_pct"] == \
        pytest.approx(0.0, abs=1e-9)
    forms = [e["variant"] for e in studies["friction"]]
    assert forms == ["tanh (as written)", "sign", "karnopp"]
    assert [e["case"] for e in studies["controller"]] == ["table1_850", "bounce"]
    md = (out / "report.md").read_text()
    assert "### Sensitivity (+-20 %)" in md and "| discrete 2 kHz | bounce |" in md
    assert "## Supply pressure" not in md
    assert not list(out.glob("*.mcap"))  # the studies write no MCAP files


def test_the_studies_print_an_override_note_too(study_diagram, tmp_path):
    # the study rows are summarized before the CLI sees them: the load's note rides along
    res = report("studies", "-o", str(tmp_path / "out"), "--diagram", study_diagram,
                 "--jobs", "2", "--set", "bump=0", "--json")
    assert res.exit_code == 0, res.output
    notes = [line for line in res.stderr.splitlines() if line.startswith("note: ")
             and "no block reads" not in line]    # (the study's parameters this one lacks)
    assert len(notes) == 1 and "bump=0" in notes[0] and "not in lbf" in notes[0], res.stderr
    data = json.loads(res.stdout)
    assert all(notes[0][len("note: "):] in e["load_notes"]
               for e in data["studies"]["sensitivity"])


def test_the_default_diagram_is_found_from_any_folder(tmp_path, monkeypatch):
    """`rastflow report paper` from outside the checkout: the default diagram is the
    checkout's (a newcomer got "File 'diagrams/secondary_control.yaml' does not exist")."""
    from rastflow.cli.ra import _bundled

    monkeypatch.chdir(tmp_path)
    path = _bundled(os.path.join("diagrams", "secondary_control.yaml"))
    assert os.path.isabs(path) and os.path.samefile(
        path, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           "diagrams", "secondary_control.yaml"))
    (tmp_path / "diagrams").mkdir()
    (tmp_path / "diagrams" / "secondary_control.yaml").write_text("version: 1\n")
    assert _bundled(os.path.join("diagrams", "secondary_control.yaml")) == os.path.join(
        "diagrams", "secondary_control.yaml")                  # the folder's own comes first
    with pytest.raises(SystemExit) as info:
        _bundled(os.path.join("diagrams", "nothing.yaml"))
    assert info.value.code == 2
