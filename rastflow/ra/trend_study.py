"""What could make Table 1's deviation depend on tension: ``rastflow report trend``.

The paper's deviation is flat over rows 1-3 (108 lbf at 850, 1500 and 2000 lbf, all at
18 ft/s) and rises over rows 4-6 (114, 119, 122 lbf at 3000-4000 lbf, where the peak speed
falls to 13.3-10 ft/s); ours depends on the peak speed alone (107.9 x 3, then 105.5,
103.8, 102.2). Each :data:`CANDIDATES` entry is a physical mechanism that would tie the
deviation to the operating point, with the source of its form and magnitude. For each,
the drum's ``M_w0`` (the one calibrated value) is refitted on row 1 alone (the paper's
108 lbf, Brent's method), then all six rows are run; the verdict applies the rule of the
study: adopt a mechanism only if its magnitude is sourced, it moves rows 4-6 toward the
paper and keeps rows 1-3 within 2 % of it.

A candidate's magnitude is never fitted to rows 2-6. The data side only: :func:`run_trend`
returns the table, :func:`markdown` writes it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

#: the paper's Table 1 deviation (lbf), rows 1-6 (850 ... 4000 lbf)
PAPER = (108.0, 108.0, 108.0, 114.0, 119.0, 122.0)
#: rows 1-3 must stay within this fraction of the paper for a candidate to be adopted
KEEP = 0.02
#: a move of rows 4-6 toward the paper counts only above this (lbf): five times the 0.1 lbf
#: the report's figures are given to, so a refit's rounding is no move
MIN_MOVE = 0.5
#: the bracket of the row-1 refit of M_w0 [N m]
M_W0_BRACKET = (0.0, 60.0)


@dataclass(frozen=True)
class Candidate:
    key: str
    label: str
    overrides: tuple[str, ...]
    form: str
    source: str
    #: True when the magnitude itself is sourced (a candidate with only a bracketing value
    #: cannot be adopted, whatever it predicts)
    sourced: bool
    #: refit M_w0 on row 1 (False for the model as written, already calibrated there)
    #: False for the baseline, which cannot be adopted (every other candidate is judged
    #: against it)
    baseline: bool = False


CANDIDATES: tuple[Candidate, ...] = (
    Candidate("as_written", "the model as written", (),
              "constant Coulomb friction M_w0 (drum) and M_m (motor), paper eq 16",
              "M_w0 calibrated on row 1 (params/ra_cable.yaml), refitted here like every "
              "candidate", True, baseline=True),
    Candidate("motor_cf_0.01", "motor hydro-mechanical loss, C_f = 0.01",
              ("secondary.motor.C_f=0.01",),
              "Coulomb torque C_f V_phi |alpha| (p_s - p0) added to M_m: proportional to "
              "the motor's torque, so to the tension",
              "form: Wilson (1950) and McCandlish & Dorey (1984), the pressure-proportional "
              "friction term of piston-machine loss models; magnitude: a hydro-mechanical "
              "efficiency of 0.94-0.97 for axial-piston motors at rated pressure "
              "(Ivantysyn & Ivantysynova, Hydrostatic Pumps and Motors, 2001) bounds the "
              "whole loss at 3-6 % of the torque; 1 % is the low end for its Coulomb part",
              True),
    Candidate("motor_cf_0.03", "motor hydro-mechanical loss, C_f = 0.03",
              ("secondary.motor.C_f=0.03",),
              "as above", "as above: 3 %, the mid value of the whole loss", True),
    Candidate("mesh_0.01", "gear-mesh and bearing loss, mu_F = 0.01",
              ("mu_F=0.01",),
              "drum Coulomb torque mu_F |F| R_w: a loss proportional to the transmitted "
              "torque (paper eq 16 extended, physics.md section 2)",
              "form and magnitude: spur-gear mesh efficiency of 98-99 % per stage (gear "
              "textbooks, e.g. Niemann & Winter, Maschinenelemente II), a loss of 1-2 % of "
              "the transmitted torque; 1 % for the single stage of i_gear = 5", True),
    Candidate("swash_force", "swash-plate pressure moment, c_fg = 0.1",
              ("secondary.cylinder.c_fg=0.1",),
              "restoring force c_fg (p_s - p0) A alpha on the swash cylinder (eq 9's f_g): "
              "the pistons' pressure moment on the swash plate, rising with pressure and "
              "displacement",
              "form: the swash-plate moment of the piston pressure forces (Manring, "
              "Hydraulic Control Systems, 2005); magnitude: no data for this unit "
              "(physics.md: f_g undefined in the paper, the DS1's internals not public): "
              "0.1 is a bracketing value, not a source", False),
    Candidate("leakage_x10", "pressure-driven leakage x 10, k_leak = 1.6e-11 m^3/(s Pa)",
              ("k_leak=1.6e-11 m^3/(s*Pa)",),
              "laminar leakage k (p_s - p0) from the supply line, as a motor's internal "
              "and external slip flows (Wilson's C_s D (p_s - p0) / mu)",
              "magnitude: 20 L/min at 207 bar, 5 % of the 250 cc/rev motor's flow at "
              "1500 rpm, the low end of an axial-piston motor's volumetric efficiency "
              "(0.95-0.98, Ivantysyn & Ivantysynova 2001); as written 2 L/min (physics.md)",
              True),
)


def _cases(diagram: str, overrides: Sequence[str]):
    import glob

    from rastflow.ra.cases import Case, ReportError, nominal_key, scenario_folder

    folder = scenario_folder(diagram)
    tables = sorted(glob.glob(os.path.join(folder, "table1_*.yaml")), key=nominal_key)
    if len(tables) != len(PAPER):
        raise ReportError(f"the trend study needs the six Table 1 scenarios "
                          f"(table1_*.yaml) in {folder}; found {len(tables)}")
    return [Case(name=os.path.splitext(os.path.basename(p))[0], part="table1",
                 diagram=diagram, scenario=p, overrides=tuple(overrides), mcap=None,
                 png=None) for p in tables]


def _deviations(cases, jobs: int | None) -> list[dict[str, Any]]:
    from rastflow.ra.report import run_cases

    rows, _workers = run_cases(cases, jobs, None)
    return rows


def refit_m_w0(case, target: float = PAPER[0], xtol: float = 0.01
               ) -> tuple[float | None, int]:
    """``M_w0`` [N m] that gives ``case`` (row 1) the deviation ``target`` [lbf], by Brent's
    method over :data:`M_W0_BRACKET`; ``None`` when the bracket holds no such value (the
    candidate alone already exceeds the target at ``M_w0 = 0``). Also the runs it took."""
    import dataclasses

    from scipy.optimize import brentq

    from rastflow.ra.cases import measure_case

    runs = [0]

    def gap(m_w0: float) -> float:
        runs[0] += 1
        row = measure_case(dataclasses.replace(
            case, overrides=case.overrides + (f"M_w0={m_w0!r} N*m",)))
        if "error" in row:
            raise RuntimeError(row["error"]["message"])
        return row["deviation_lbf"] - target

    lo, hi = M_W0_BRACKET
    g_lo, g_hi = gap(lo), gap(hi)
    if g_lo * g_hi > 0:
        return None, runs[0]
    return float(brentq(gap, lo, hi, xtol=xtol)), runs[0]


def verdict(candidate: Candidate, deviations: Sequence[float],
            baseline: Sequence[float]) -> tuple[bool, str]:
    """The study's rule against the model as written (``baseline``): (adopted, why)."""
    worst = max(abs(d - p) / p for d, p in zip(deviations[:3], PAPER[:3], strict=True))
    keeps = worst <= KEEP
    toward = all(abs(a - p) - abs(d - p) > MIN_MOVE for d, a, p in
                 zip(deviations[3:], baseline[3:], PAPER[3:], strict=True))
    why = []
    if not keeps:
        why.append(f"rows 1-3 off the paper by up to {100 * worst:.1f} % (> 2 %)")
    if not toward:
        why.append(f"rows 4-6 not all closer to the paper than as written (by more than "
                   f"{MIN_MOVE:g} lbf)")
    if not candidate.sourced:
        why.append("magnitude not sourced")
    return (keeps and toward and candidate.sourced), "; ".join(why) or "meets the rule"


def run_trend(diagram: str, out_dir: str, overrides: Sequence[str] = (),
              jobs: int | None = None, candidates: Sequence[Candidate] = CANDIDATES,
              on_progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Refit, run and judge every candidate; write ``trend.json`` and ``trend.md``."""
    import dataclasses
    import json

    from rastflow.files import atomic_write, check_writable

    wall0 = time.perf_counter()
    check_writable(out_dir, ["trend.json", "trend.md"])
    base_cases = _cases(diagram, overrides)
    entries = []
    baseline: list[float] | None = None
    for k, cand in enumerate(candidates):
        cases = [dataclasses.replace(c, overrides=c.overrides + cand.overrides)
                 for c in base_cases]
        entry: dict[str, Any] = {"key": cand.key, "label": cand.label, "form": cand.form,
                                 "source": cand.source, "sourced": cand.sourced,
                                 "overrides": list(cand.overrides)}
        try:
            m_w0, runs = refit_m_w0(cases[0])
            entry["refit_runs"] = runs
            entry["M_w0"] = m_w0
            if m_w0 is None:
                entry["adopted"] = False
                entry["why"] = ("row 1 exceeds the paper's 108 lbf even at M_w0 = 0: the "
                                "mechanism alone is larger than all the friction")
                entries.append(entry)
                continue
            cases = [dataclasses.replace(c, overrides=c.overrides + (f"M_w0={m_w0!r} N*m",))
                     for c in cases]
            rows = _deviations(cases, jobs)
            bad = [r for r in rows if "error" in r]
            if bad:
                raise RuntimeError(bad[0]["error"]["message"])
            devs = [float(r["deviation_lbf"]) for r in rows]
            entry["deviation_lbf"] = devs
            if cand.baseline:
                baseline = devs
                entry["adopted"], entry["why"] = False, "the baseline"
            elif baseline is None:
                raise RuntimeError("the first candidate must be the baseline")
            else:
                entry["adopted"], entry["why"] = verdict(cand, devs, baseline)
        except (RuntimeError, ValueError) as exc:
            entry["error"] = str(exc)
            entry["adopted"] = False
        entries.append(entry)
        if on_progress:
            on_progress((k + 1) / len(candidates))
    from rastflow.ra.linear_study import LinearCase, linear_rows

    loop = [{k: v for k, v in r.items() if k != "payout"} for r in linear_rows(
        [LinearCase(c.name, diagram, c.scenario, tuple(overrides)) for c in base_cases],
        jobs, None, payout=False)]
    report = {"diagram": diagram, "overrides": list(overrides), "paper_lbf": list(PAPER),
              "rows": [c.name for c in base_cases], "candidates": entries, "loop": loop,
              "wall_s": time.perf_counter() - wall0}
    text = json.dumps(report, indent=2, default=float) + "\n"
    md = markdown(report)
    atomic_write(os.path.join(out_dir, "trend.json"), lambda tmp: _write(tmp, text))
    atomic_write(os.path.join(out_dir, "trend.md"), lambda tmp: _write(tmp, md))
    return report


def markdown(report: dict[str, Any]) -> str:
    rows = report["rows"]
    lines = ["# Table 1's trend: candidate mechanisms", "",
             "Each candidate runs all six Table 1 rows with the drum's `M_w0` refitted on "
             "row 1 alone (to the paper's 108 lbf). Adopted only if its magnitude is "
             "sourced, rows 4-6 all move toward the paper and rows 1-3 stay within 2 % of "
             "it.", "",
             "| candidate | M_w0 [N m] | " + " | ".join(rows) + " | adopted | why |",
             "|---|---|" + "---|" * len(rows) + "---|---|",
             "| the paper | | " + " | ".join(f"{p:.0f}" for p in report["paper_lbf"])
             + " | | |"]
    for e in report["candidates"]:
        devs = e.get("deviation_lbf")
        cells = (" | ".join(f"{d:.1f}" for d in devs) if devs else
                 " | ".join(["-"] * len(rows)))
        m_w0 = e.get("M_w0")
        shown = "-" if m_w0 is None else f"{m_w0:.2f}"
        why = e.get("error") or e.get("why", "")
        lines.append(f"| {e['label']} | {shown} | {cells} | "
                     f"{'yes' if e.get('adopted') else '-'} | "
                     f"{why} |")
    loop = report.get("loop")
    if loop:
        lines += ["", "## The loop's operating point", "",
                  "The tension loop at each row's rest (`rastflow report linear`): a "
                  "mechanism acting through the loop's bandwidth would show here.", "",
                  "| row | gain margin [dB] | phase margin [deg] | crossover [Hz] | "
                  "bandwidth [Hz] |", "|---|---|---|---|---|"]
        for r in loop:
            if "error" in r:
                lines.append(f"| {r['case']} | error: {r['error']['message']} | | | |")
                continue
            m = r["rest"]
            lines.append(f"| {r['case']} | {m['gain_margin_db']:.2f} | "
                         f"{m['phase_margin_deg']:.2f} | {m['gain_crossover_hz']:.3f} | "
                         f"{m['bandwidth_hz']:.3f} |")
        spread = loop_spread(loop)
        if spread is not None:
            lines += ["", f"Across the rows the bandwidth varies by {100 * spread:.2g} %: the "
                          f"supply pressure, not the tension, sets the loop's gain under "
                          f"secondary control, so the operating point cannot make the "
                          f"deviation depend on tension."
                      if spread < 0.01 else
                      f"Across the rows the bandwidth varies by {100 * spread:.2g} %."]
    lines += ["", "## The candidates: form and source", ""]
    for e in report["candidates"]:
        lines.append(f"- **{e['label']}** (`{' '.join(e['overrides']) or 'no --set'}`): "
                     f"{e['form']}. Source: {e['source']}.")
    from rastflow.ra.report_md import override_notes

    notes = override_notes(report.get("loop") or [])
    lines += ([""] + notes if notes else []) + ["", f"Wall time {report['wall_s']:.1f} s.",
                                                    ""]
    return "\n".join(lines)


def loop_spread(loop: Sequence[dict[str, Any]]) -> float | None:
    """(max - min) / mean of the rows' rest bandwidths, None if any row failed."""
    if any("error" in r for r in loop):
        return None
    bw = [r["rest"]["bandwidth_hz"] for r in loop]
    return (max(bw) - min(bw)) / (sum(bw) / len(bw))


def _write(path: str, text: str) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)


__all__ = ["CANDIDATES", "Candidate", "markdown", "refit_m_w0", "run_trend", "verdict"]
