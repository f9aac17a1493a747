"""What ``rastflow report`` writes for people: ``report.md`` and the per-case figures.

Kept apart from :mod:`rastflow.ra.cases` and :mod:`rastflow.ra.studies` (the numbers), which
import nothing from here, so the numbers can be used without matplotlib; :func:`fmt` and
:func:`verdict` are shared with ``compare``.
"""

from __future__ import annotations

import os
from typing import Any

from rastflow.ra import metrics as mx
from rastflow.ra.cases import Case

# -- the per-case figure ----------------------------------------------------------------

def plot_case(out: str, series: tuple, case: Case, row: dict[str, Any]) -> str:
    """Figure 8/9 style: tension with the MIL limit, cable speed, flows, pressure vs time."""
    from matplotlib.figure import Figure

    from rastflow.views.plot import BAND_COLOUR, envelope, save_figure

    t, tension, speed, q_pump, q_motor, p_s = envelope(*series)
    # fixed margins (room for the legends above the panels): the constrained layout engine
    # cost 0.15-0.4 s a figure, a sixth of a case
    fig = Figure(figsize=(9.0, 9.0))
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.06, top=0.92, hspace=0.28)
    axes = fig.subplots(4, 1, sharex=True)
    limit, paper = float(row["limit_lbf"]), float(row["paper_lbf"])
    f_set = row["tension_set_lbf"]
    ax = axes[0]
    ax.plot(t, tension / mx.LBF, color="C0", linewidth=0.9, label="tension")
    if case.part == "table1":
        ax.axhspan(f_set - limit, f_set + limit, color=BAND_COLOUR, alpha=0.12, linewidth=0,
                   label=f"MIL limit \u00b1{limit:g} lbf")
        for sign in (-1, 1):
            ax.axhline(f_set + sign * paper, color="0.3", linewidth=0.8, linestyle=":",
                       label=f"paper \u00b1{paper:g} lbf" if sign > 0 else None)
        lo, hi = row["window_s"]
        for a in axes:
            a.axvspan(lo, hi, color="0.85", alpha=0.5, linewidth=0)
        title = (f"{case.name}: {fmt(row['nominal_lbf'], 'g')} lbf, "
                 f"{fmt(row['peak_speed_ftps'], '.3g')} ft/s "
                 f"\u2014 deviation \u00b1{row['deviation_lbf']:.1f} lbf (limit "
                 f"\u00b1{limit:g}, paper \u00b1{paper:g}; grey: measured cycles)")
    else:
        ax.axhline(limit, color=BAND_COLOUR, linewidth=1.0, linestyle="--",
                   label=f"MIL limit {limit:g} lbf")
        ax.axhline(paper, color="0.3", linewidth=0.8, linestyle=":",
                   label=f"paper {paper:g} lbf")
        for a in axes:
            a.axvline(row["stop_time_s"], color="0.35", linewidth=0.9, linestyle="--",
                      zorder=3)
        title = (f"{case.name}: landing bounce \u2014 peak {row['peak_lbf']:.0f} lbf (limit "
                 f"{limit:g}, paper {paper:g}; dashed: stop begins)")
    ax.set_ylabel("tension [lbf]")
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncols=3, fontsize=8,
              frameon=False, borderaxespad=0.1)
    axes[1].plot(t, speed / mx.FT, color="C1", linewidth=0.9)
    axes[1].set_ylabel("cable speed [ft/s]")
    axes[2].plot(t, q_pump / mx.L_PER_MIN, color="C2", linewidth=0.9, label="pump")
    axes[2].plot(t, q_motor / mx.L_PER_MIN, color="C3", linewidth=0.9, label="motor")
    axes[2].set_ylabel("flow [L/min]")
    axes[2].legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncols=2, fontsize=8,
                   frameon=False, borderaxespad=0.1)
    axes[3].plot(t, p_s / mx.BAR, color="C4", linewidth=0.9)
    axes[3].set_ylabel("supply pressure [bar]")
    axes[3].set_xlabel("t [s]")
    axes[3].ticklabel_format(axis="y", useOffset=False)
    for a in axes:
        a.grid(True, linewidth=0.4, alpha=0.5)
    if len(t):
        axes[3].set_xlim(float(t[0]), float(t[-1]))
    fig.suptitle(title, fontsize=10)
    save_figure(fig, out)
    return out



# -- report.md ---------------------------------------------------------------------------

def override_notes(rows, name_key: str | None = None) -> list[str]:
    """A page's "Notes on the overrides" section, without a blank line after it: each
    row's ``load_notes`` (what ``run`` prints for a ``--set``), each note once, led by the
    row's ``name_key`` value where given (``compare``: the diagram); no lines without a
    note."""
    notes = list(dict.fromkeys((r.get(name_key) if name_key else None, n) for r in rows
                               for n in r.get("load_notes", [])))
    if not notes:
        return []
    return (["## Notes on the overrides", ""]
            + [f"- {name}: {note}" if name else f"- {note}" for name, note in notes])


def fmt(value: Any, spec: str = ".1f") -> str:
    return "-" if value is None else format(value, spec)


def _vs_paper(row: dict[str, Any]) -> str:
    if "vs_paper" not in row:
        return "-"
    within = ("within 10%" if row["within_10pct"] else "within 25%" if row["within_25pct"]
              else "no")
    return f"{round(row['vs_paper'] * 100):+d}% ({within})"


def _where(error: dict[str, Any]) -> str:
    return f"{error['where']}: {error['message']}"


def verdict(row: dict[str, Any], message: bool = False) -> str:
    """pass, **FAIL** or the error's kind (and with ``message``, what it says)."""
    if "error" in row:
        text = f"**{row['error']['kind']} error**"
        return f"{text}: {row['error']['message']}" if message else text
    return "pass" if row["pass"] else "**FAIL**"


def _solver_text(run: dict[str, Any]) -> str:
    from rastflow.engine.runner import FIXED_STEP

    if run["solver"] in FIXED_STEP:
        return f"{run['solver']} (fixed step {run['dt']} s)"
    step = f", max step {run['max_step']} s" if run["max_step"] is not None else ""
    return f"{run['solver']} (variable step, rtol {run['rtol']}{step})"


def markdown(report: dict[str, Any], out_dir: str = ".") -> str:
    """``report.md``: one table per part, pressure, energy, wall time, the command."""
    lines = ["# rastflow paper report", ""]
    run = report["run"]
    lines += [f"- diagram: `{report['diagram']}`"
              + (f" with `{' '.join(report['overrides'])}`" if report["overrides"] else ""),
              f"- solver: {_solver_text(run)}, logged at {run['log_rate_hz']} Hz; "
              f"backend {run['backend']} (requested {run['backend_requested']}); "
              f"controller {run['controller']}",
              f"- result: **{report['status']}**", ""]
    errors = []
    if report["table1"]:
        lines += ["## Table 1: tension deviation, sinusoidal heave (MIL-R-85111A)", "",
                  "max |F - F_set| over the last two full heave cycles after at least three "
                  "settled ones; `about mean` is about the window's mean, `no reversal` "
                  "leaves out the samples with |cable speed| <= 10 % of its peak.", "",
                  "| case | nominal lbf | peak speed ft/s | limit ±lbf | paper ±lbf | rastflow "
                  "±lbf | vs paper | about mean ±lbf | no reversal ±lbf | label | pass |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in report["table1"]:
            lines.append(f"| {r['case']} | {fmt(r.get('nominal_lbf'), 'g')} | "
                         f"{fmt(r.get('peak_speed_ftps'), 'g')} | "
                         f"{fmt(r.get('limit_lbf'), 'g')} | {fmt(r.get('paper_lbf'), 'g')} | "
                         f"{fmt(r.get('deviation_lbf'))} | {_vs_paper(r)} | "
                         f"{fmt(r.get('deviation_from_mean_lbf'))} | "
                         f"{fmt(r.get('deviation_no_reversal_lbf'))} | "
                         f"{r.get('label', '-')} | {verdict(r)} |")
            errors += [(r["case"], _where(r["error"]))] if "error" in r else []
        lines.append("")
    b = report["bounce"]
    if b is not None:
        lines += ["## Landing bounce: peak tension after the stop", "",
                  "| case | limit lbf | paper lbf | rastflow lbf | at t s | vs paper | label "
                  "| pass |", "|---|---|---|---|---|---|---|---|",
                  f"| {b['case']} | {fmt(b.get('limit_lbf'), 'g')} | "
                  f"{fmt(b.get('paper_lbf'), 'g')} | {fmt(b.get('peak_lbf'), '.0f')} | "
                  f"{fmt(b.get('t_peak_s'), '.3f')} | {_vs_paper(b)} | "
                  f"{b.get('label', '-')} | {verdict(b)} |", ""]
        errors += [(b["case"], _where(b["error"]))] if "error" in b else []
    rows = report["table1"] + ([b] if b is not None else [])
    pr = report["pressure_bar"]
    if rows:
        lines += ["## Supply pressure", "",
                  f"set {fmt(pr['set'])} bar; over every measured window {fmt(pr['min'])} to "
                  f"{fmt(pr['max'])} bar.", "",
                  "| case | min bar | max bar | peak pump L/min | peak motor L/min |",
                  "|---|---|---|---|---|"]
        for r in rows:
            if "pressure_bar" in r:
                lines.append(f"| {r['case']} | {fmt(r['pressure_bar']['min'])} | "
                             f"{fmt(r['pressure_bar']['max'])} | {fmt(r['q_pump_peak_lpm'])} | "
                             f"{fmt(r['q_motor_peak_lpm'])} |")
        lines.append("")
    energy = [r for r in report["table1"] if "energy_kj_per_cycle" in r]
    if energy:
        lines += ["## Hydraulic energy per heave cycle", "",
                  "Integrated over the measured cycles. In the reversed cycle the motor "
                  "pumps and the pump motors; what the motor pumps is what an accumulator "
                  "on the supply line could recover.", "",
                  "| case | pump delivers kJ | pump motors kJ | motor drives kJ | motor pumps "
                  "(recoverable) kJ |", "|---|---|---|---|---|"]
        for r in energy:
            e = r["energy_kj_per_cycle"]
            lines.append(f"| {r['case']} | {e['pump_delivered_kj']:.2f} | "
                         f"{e['pump_motoring_kj']:.2f} | {e['motor_driving_kj']:.2f} | "
                         f"{e['recoverable_kj']:.2f} |")
        lines.append("")
    calibrated = sorted({n for r in rows for n in r.get("calibrated_by", [])})
    if calibrated:
        lines += ["## Calibrated parameters", "",
                  "Cases labelled `calibrated` were used to fit these parameters (their "
                  "notes say so); only the `predicted` ones test the model: "
                  + ", ".join(f"`{n}`" for n in calibrated) + ".", ""]
    # a note several cases share (an override's, from each case's load) is listed once,
    # with the cases it applies to
    notes: dict[str, list[str]] = {}
    for r in rows:
        for n in r.get("notes", []):
            notes.setdefault(n, []).append(r["case"])
    if errors or notes:
        lines += ["## Errors and notes", ""]
        lines += [f"- {case}: {msg}" for case, msg in errors]
        lines += [f"- {', '.join(cases)}: {note}" for note, cases in notes.items()]
        lines.append("")
    if report.get("studies"):
        lines += studies_markdown(report["studies"])
    plots = [r for r in rows if r.get("plot")]
    if plots:
        lines += ["## Plots", ""]
        lines += [f"![{r['case']}]({os.path.relpath(r['plot'], out_dir)})" for r in plots]
        lines.append("")
    n_study = sum(len(v) for k, v in report.get("studies", {}).items() if k != "friction")
    lines += ["## Wall time", "",
              f"{report['wall_s']:.1f} s in all, {len(rows)} cases"
              + (f" and {n_study} study runs" if n_study else "")
              + f" on {report['jobs']} process(es); per case: "
              + ", ".join(f"{r['case']} {r['wall_s']:.1f} s" for r in rows) + ".", "",
              "Produced by:", "", f"    {report['command'] or '(python API)'}", ""]
    return "\n".join(lines)


def studies_markdown(studies: dict[str, Any]) -> list[str]:
    """The studies' section of report.md."""
    lines = ["## Studies", "",
             "Extra runs of the calibration case and the bounce, one change at a time, "
             "measured with the same metrics (`rastflow report studies`).", ""]
    lines += ["### Sensitivity (+-20 %)", "",
              "| varied | case | metric | lbf | baseline lbf | change | pass |",
              "|---|---|---|---|---|---|---|"]
    for e in studies.get("sensitivity", []):
        lines.append(f"| {e['variant']} | {e['case']} | {e['kind']} | "
                     f"{fmt(e['value_lbf'])} | {fmt(e['baseline_lbf'])} | "
                     f"{fmt(e['change_pct'], '+.1f')}% | {verdict(e, True)} |")
    lines += ["", "### Friction form (the paper's spikes at speed reversals)", "",
              "`no reversal` leaves out the samples with |cable speed| <= 10 % of its peak "
              "(the paper: about 5 % of nominal without the spikes).", "",
              "| friction | case | deviation lbf | no reversal lbf | no reversal % of nominal "
              "| spike share | pass |", "|---|---|---|---|---|---|---|"]
    for e in studies.get("friction", []):
        dev, nr, nominal = e["value_lbf"], e["deviation_no_reversal_lbf"], e["tension_set_lbf"]
        pct = 100.0 * nr / nominal if nr is not None and nominal else None
        spike = 100.0 * (1.0 - nr / dev) if nr is not None and dev else None
        lines.append(f"| {e['variant']} | {e['case']} | {fmt(dev)} | {fmt(nr)} | "
                     f"{fmt(pct)}% | {fmt(spike, '.0f')}% | {verdict(e, True)} |")
    lines += ["", "### Controller rate", "",
              "| controller | case | metric | lbf | limit lbf | continuous lbf | pass |",
              "|---|---|---|---|---|---|---|"]
    for e in studies.get("controller", []):
        lines.append(f"| {e['variant']} | {e['case']} | {e['kind']} | {fmt(e['value_lbf'])} "
                     f"| {fmt(e['limit_lbf'], 'g')} | {fmt(e['baseline_lbf'])} | "
                     f"{verdict(e, True)} |")
    lines.append("")
    return lines
