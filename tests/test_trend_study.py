"""``rastflow report trend``: candidate mechanisms for Table 1's rise with tension, each
refitted on row 1 alone and judged by the study's rule."""

from __future__ import annotations

import os

import pytest

from rastflow.ra.cases import Case, measure_case
from rastflow.ra.trend_study import CANDIDATES, MIN_MOVE, PAPER, refit_m_w0, verdict

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RA = os.path.join(ROOT, "diagrams", "secondary_control.yaml")
ROW_1 = os.path.join(ROOT, "diagrams", "scenarios", "table1_850.yaml")
BASELINE = [108.0, 108.0, 108.0, 105.5, 103.8, 102.2]
SOURCED = CANDIDATES[1]
UNSOURCED = next(c for c in CANDIDATES if not c.sourced)


def test_the_rule_adopts_only_a_sourced_move_toward_the_paper_that_keeps_rows_1_to_3():
    good = [108.5, 107.0, 109.0, 110.0, 115.0, 120.0]
    assert verdict(SOURCED, good, BASELINE) == (True, "meets the rule")
    adopted, why = verdict(UNSOURCED, good, BASELINE)
    assert not adopted and why == "magnitude not sourced"
    # row 3 off by 3 %: rows 4-6 at the paper do not save it
    adopted, why = verdict(SOURCED, [108.0, 108.0, 111.3, *PAPER[3:]], BASELINE)
    assert not adopted and "rows 1-3 off the paper by up to 3.1 %" in why
    # a move smaller than the figures' resolution is no move
    tiny = [*BASELINE[:3], *(b + 0.9 * MIN_MOVE for b in BASELINE[3:])]
    adopted, why = verdict(SOURCED, tiny, BASELINE)
    assert not adopted and "rows 4-6 not all closer" in why
    # overshooting the paper by more than the baseline misses it is not closer
    adopted, _ = verdict(SOURCED, [108.0, 108.0, 108.0, 123.0, 135.0, 142.0], BASELINE)
    assert not adopted


@pytest.fixture
def compiled(monkeypatch):
    from rastflow.codegen.jit import numba_available

    if not numba_available():
        pytest.skip("the refit runs row 1 eight times: numba backend only")
    monkeypatch.setenv("RASTFLOW_BACKEND", "numba")


def test_a_candidate_is_refitted_on_row_1_alone(compiled):
    # the motor's hydro-mechanical loss adds friction at 850 lbf: the refit takes it out of
    # the drum's M_w0 (19.9 N m as written) and row 1 returns to the paper's 108 lbf
    case = Case(name="table1_850", part="table1", diagram=RA, scenario=ROW_1,
                overrides=("secondary.motor.C_f=0.01",), mcap=None, png=None)
    m_w0, runs = refit_m_w0(case)
    assert runs <= 10
    # the loss at rest: C_f F R_w (the motor torque times the gear ratio, at the drum)
    assert 19.9 - 2.0 * 0.01 * 850 * 4.448 * 0.15 < m_w0 < 19.9 - 0.01 * 850 * 4.448 * 0.15
    again = measure_case(Case(name="table1_850", part="table1", diagram=RA, scenario=ROW_1,
                              overrides=case.overrides + (f"M_w0={m_w0!r} N*m",), mcap=None,
                              png=None))
    assert again["deviation_lbf"] == pytest.approx(PAPER[0], abs=0.1)


@pytest.mark.long
def test_the_whole_trend_study(tmp_path, compiled):
    from rastflow.ra.trend_study import run_trend

    report = run_trend(RA, str(tmp_path), jobs=2)
    by_key = {e["key"]: e for e in report["candidates"]}
    assert all("error" not in e for e in by_key.values())
    base = by_key["as_written"]["deviation_lbf"]
    assert base == pytest.approx(BASELINE, abs=0.15)
    # friction proportional to the load (motor C_f, mesh mu_F) lifts rows 2-3 far off the
    # paper's flat 108: rejected whatever it does to rows 4-6
    for key in ("motor_cf_0.01", "motor_cf_0.03", "mesh_0.01"):
        devs = by_key[key]["deviation_lbf"]
        assert devs[2] > 1.1 * PAPER[2] and not by_key[key]["adopted"]
    # a pressure-driven leakage is the same in every row (p_s is held): no move
    leak = by_key["leakage_x10"]["deviation_lbf"]
    assert max(abs(a - b) for a, b in zip(leak, base, strict=True)) < MIN_MOVE
    assert not any(e["adopted"] for e in by_key.values())
    assert (tmp_path / "trend.md").read_text().count("\n| ") >= len(CANDIDATES) + 1


def test_report_trend_prints_the_notes_its_loop_rows_carry(tmp_path, monkeypatch):
    # the CLI's part: the loop rows (loaded with the user's overrides alone, as in
    # test_linear_report) carry the load's notes; each is printed once. The study itself
    # is stood in for: it takes minutes
    from click.testing import CliRunner

    from rastflow.cli import main
    from rastflow.ra import trend_study

    note = "command line (--set tension_set=4000): read in SI units (not in lbf)"

    def fake(diagram, out_dir, overrides=(), jobs=None, on_progress=None, **_):
        assert list(overrides) == ["tension_set=4000"]
        return {"paper_lbf": list(PAPER), "candidates": [], "wall_s": 0.0,
                "loop": [{"case": "table1_850", "load_notes": [note]},
                         {"case": "table1_1500", "load_notes": [note]}]}

    monkeypatch.setattr(trend_study, "run_trend", fake)
    res = CliRunner().invoke(main, ["report", "trend", "-o", str(tmp_path), "--set",
                                    "tension_set=4000"])
    assert res.exit_code == 0, res.output
    assert [line for line in res.stderr.splitlines() if line.startswith("note: ")] == \
        [f"note: {note}"]


def test_trend_md_lists_an_override_note_once():
    from rastflow.ra import trend_study

    note = "command line (--set tension_set=4000): read in SI units (not in lbf)"
    report = {"rows": ["table1_850", "table1_1500"], "paper_lbf": list(PAPER[:2]),
              "candidates": [], "wall_s": 0.0,
              "loop": [{"case": c, "error": {"message": "stood in for"}, "load_notes": [note]}
                       for c in ("table1_850", "table1_1500")]}
    text = trend_study.markdown(report)
    assert "## Notes on the overrides" in text and text.count(note) == 1
    report["loop"] = [dict(r, load_notes=[]) for r in report["loop"]]
    assert "Notes on the overrides" not in trend_study.markdown(report)
