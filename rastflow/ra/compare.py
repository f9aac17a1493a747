"""``rastflow compare``: several RA diagrams on the same scenarios, side by side.

Every diagram runs every scenario (``table1``: the ``table1_*.yaml`` files, ``bounce``,
``paper``: both, or scenario files), each run a :class:`rastflow.ra.report.Case` measured with
the report's metrics, in a process pool with progress. Writes ``compare.md`` (one table per
scenario kind), ``compare.json`` (a list of rows, one per diagram and scenario), one overlay
PNG per scenario (tension with the MIL limit band, cable speed, supply pressure, pump and
motor flow; one colour per diagram) and one MCAP per run.

The diagrams need only what every RA diagram has: the parameters the scenarios set and the
signal aliases the metrics read (``tension``, ``cable_speed``, ``supply_pressure``,
``q_pump``, ``q_motor``).
"""

from __future__ import annotations

import glob
import os
import re
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from rastflow.ra import metrics as mx
from rastflow.ra.cases import Case, ReportError, nominal_key
from rastflow.ra.report import make_output_folder, overall_status, run_cases, write_outputs
from rastflow.ra.report_md import fmt, override_notes, verdict

KIND_PART = {"deviation": "table1", "bounce_peak": "bounce"}


def _scenario_files(spec: str, folder: str) -> list[str]:
    if spec in ("table1", "paper"):
        tables = sorted(glob.glob(os.path.join(folder, "table1_*.yaml")), key=nominal_key)
        if not tables:
            raise ReportError(f"no Table 1 scenarios (table1_*.yaml) in {folder}")
        if spec == "table1":
            return tables
        return tables + _scenario_files("bounce", folder)
    if spec == "bounce":
        path = os.path.join(folder, "bounce.yaml")
        if not os.path.isfile(path):
            raise ReportError(f"no bounce scenario {path}")
        return [path]
    if not os.path.isfile(spec):
        raise ReportError(f"--scenario {spec}: not table1, bounce, paper or a scenario file")
    return [spec]


def _part(scenario: str) -> str:
    """table1 or bounce, from the scenario's ``metric: {kind: ...}``."""
    from rastflow.diagram.yamlio import load_yaml_file

    try:
        doc, _text = load_yaml_file(scenario)
    except Exception as exc:  # noqa: BLE001 - reported as a usage error with the file
        raise ReportError(f"{scenario}: cannot read the scenario ({exc})") from None
    kind = (doc.get("metric") or {}).get("kind") if isinstance(doc, dict) else None
    if kind not in KIND_PART:
        raise ReportError(f"{scenario}: a compared scenario needs `metric: {{kind: deviation "
                          f"| bounce_peak, ...}}` (it has {kind!r})")
    return KIND_PART[kind]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


def find_runs(diagrams: Sequence[str], scenarios: Sequence[str], out_dir: str,
              overrides: Sequence[str] = (), all_signals: bool = False) -> list[Case]:
    """One case per (scenario, diagram); scenarios resolve beside the first diagram."""
    if len(diagrams) < 1:
        raise ReportError("compare needs at least one diagram")
    folder = os.path.join(os.path.dirname(os.path.abspath(diagrams[0])), "scenarios")
    files: list[str] = []
    for spec in scenarios or ("paper",):
        files += [f for f in _scenario_files(spec, folder) if f not in files]
    names = [os.path.splitext(os.path.basename(d))[0] for d in diagrams]
    if len(set(names)) != len(names):
        raise ReportError("two compared diagrams have the same file name; the runs' files "
                          "would collide")
    cases = []
    for scenario in files:
        part = _part(scenario)
        stem = os.path.splitext(os.path.basename(scenario))[0]
        for diagram, name in zip(diagrams, names, strict=True):
            cases.append(Case(name=f"{name}/{stem}", part=part, diagram=diagram,
                              scenario=scenario, overrides=tuple(overrides),
                              mcap=os.path.join(out_dir, f"{_slug(name)}__{_slug(stem)}.mcap"),
                              png=None, all_signals=all_signals, keep_series=True))
    return cases


def _row(case: Case, r: dict[str, Any]) -> dict[str, Any]:
    """The compare.json row of one run."""
    diagram_name, scenario = case.name.split("/", 1)
    out: dict[str, Any] = {"diagram": case.diagram, "diagram_name": diagram_name,
                           "scenario": scenario, "scenario_file": case.scenario,
                           "kind": "deviation" if case.part == "table1" else "bounce_peak"}
    if case.part == "table1":
        out["deviation_lbf"] = r.get("deviation_lbf")
        out["deviation_no_reversal_lbf"] = r.get("deviation_no_reversal_lbf")
        out["nominal_lbf"] = r.get("nominal_lbf")
        out["peak_speed_ftps"] = r.get("peak_speed_ftps")
    else:
        out["peak_lbf"] = r.get("peak_lbf")
    out.update({"limit_lbf": r.get("limit_lbf"), "pass": r.get("pass"),
                "pressure_bar": r.get("pressure_bar"),
                "q_pump_peak_lpm": r.get("q_pump_peak_lpm"),
                "q_motor_peak_lpm": r.get("q_motor_peak_lpm"),
                "installed_power_kw": r.get("pump_power_peak_kw")})
    energy = r.get("energy_kj_per_cycle")
    if energy:
        out["energy_drawn_kj_per_cycle"] = energy["pump_delivered_kj"]
        out["energy_recovered_kj_per_cycle"] = energy["recoverable_kj"]
    for key in ("rmse_measured_lbf", "rmse_estimate_lbf"):
        if key in r:
            out[key] = r[key]
    out.update({"mcap": case.mcap, "wall_s": r.get("wall_s"), "notes": r.get("notes", []),
                "load_notes": r.get("load_notes", [])})
    if "error" in r:
        out["error"] = r["error"]
    return out


def run_compare(diagrams: Sequence[str], scenarios: Sequence[str], out_dir: str,
                overrides: Sequence[str] = (), jobs: int | None = None,
                on_progress: Callable[[float], None] | None = None, command: str = "",
                all_signals: bool = False) -> dict[str, Any]:
    """Run, measure, write ``compare.json``/``compare.md``/PNGs; returns the summary."""
    wall0 = time.perf_counter()
    make_output_folder(out_dir)
    cases = find_runs(diagrams, scenarios, out_dir, overrides, all_signals)
    results, workers = run_cases(cases, jobs, on_progress)
    rows = [_row(c, r) for c, r in zip(cases, results, strict=True)]
    plots = _overlays(cases, results, out_dir, workers)
    summary = {"rows": rows, "plots": plots, "status": overall_status(results),
               "wall_s": time.perf_counter() - wall0, "jobs": workers,
               "diagrams": list(diagrams), "command": command}
    write_outputs(out_dir, "compare", rows, markdown(summary, out_dir))
    return summary


# -- plots -------------------------------------------------------------------------------

#: what the overlay of a run needs of its row (besides its thinned series)
_OVERLAY_KEYS = ("limit_lbf", "tension_set_lbf", "deviation_lbf", "peak_lbf", "pass")


def _overlays(cases: list[Case], results: list[dict[str, Any]], out_dir: str,
              workers: int = 1) -> list[str]:
    """One PNG per scenario, every diagram's run overlaid (``results[i]["series"]`` as
    drawn: thinned by :func:`rastflow.views.plot.envelope`); the figures are drawn on
    ``workers`` processes (7 figures of 5 panels: 3.8-5 s on one core of the 2-core
    development VM, after the last run)."""
    from rastflow.runs.pool import run_jobs

    by_scenario: dict[str, list[tuple[Case, dict[str, Any]]]] = {}
    for case, r in zip(cases, results, strict=True):
        by_scenario.setdefault(case.scenario, []).append((case, r))
    jobs = []
    for scenario, runs in by_scenario.items():
        runs = [(c, r) for c, r in runs if r.get("series") is not None]
        if runs:
            # the series come thinned for drawing (by the worker that ran the case)
            jobs.append((os.path.splitext(os.path.basename(scenario))[0], out_dir,
                         [(c.name.split("/", 1)[0], c.part, r["series"],
                           {k: r[k] for k in _OVERLAY_KEYS if k in r}) for c, r in runs]))
    return run_jobs(_overlay, jobs, max_workers=max(1, min(workers, len(jobs))))


def _overlay(job, _progress=None) -> str:
    """Draw one scenario's overlay (a pool job: ``(stem, out_dir, runs)``, each run its
    label, part, thinned series and row values); returns the PNG's path."""
    from matplotlib.figure import Figure

    from rastflow.views.plot import BAND_COLOUR, save_figure

    stem, out_dir, runs = job
    fig = Figure(figsize=(9.0, 10.0), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    first, part0 = runs[0][3], runs[0][1]
    if first.get("limit_lbf") is not None and first.get("tension_set_lbf") is not None:
        f_set, limit = first["tension_set_lbf"], float(first["limit_lbf"])
        if part0 == "table1":
            axes[0].axhspan(f_set - limit, f_set + limit, color=BAND_COLOUR, alpha=0.12,
                            linewidth=0, label=f"MIL limit \u00b1{limit:g} lbf")
        else:
            axes[0].axhline(limit, color=BAND_COLOUR, linestyle="--", linewidth=1.0,
                            label=f"MIL limit {limit:g} lbf")
    drawn = []
    for k, (label, part, series, r) in enumerate(runs):
        t, tension, speed, q_pump, q_motor, p_s = series
        metric = r.get("deviation_lbf", r.get("peak_lbf"))
        prefix = "\u00b1" if part == "table1" else "peak "
        shown = f"{label} ({prefix}{metric:.0f} lbf)" if metric is not None else label
        colour = f"C{k}"
        line, = axes[0].plot(t, tension / mx.LBF, color=colour, linewidth=0.8, label=shown)
        drawn.append((line, tension / mx.LBF, bool(r.get("pass"))))
        axes[1].plot(t, speed / mx.FT, color=colour, linewidth=0.8)
        axes[2].plot(t, p_s / mx.BAR, color=colour, linewidth=0.8)
        axes[3].plot(t, q_pump / mx.L_PER_MIN, color=colour, linewidth=0.8)
        axes[4].plot(t, q_motor / mx.L_PER_MIN, color=colour, linewidth=0.8)
    for ax, ylabel in zip(axes, ("tension [lbf]", "cable speed [ft/s]",
                                 "supply / loop pressure [bar]", "pump flow [L/min]",
                                 "motor flow [L/min]"), strict=True):
        ax.set_ylabel(ylabel)
        ax.grid(True, linewidth=0.4, alpha=0.5)
    band = ((f_set - limit, f_set + limit) if first.get("limit_lbf") is not None
            and first.get("tension_set_lbf") is not None and part0 == "table1" else None)
    _clip_to_passing(axes[0], drawn, band)
    axes[0].legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncols=2, fontsize=8,
                   frameon=False, borderaxespad=0.1)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"compare: {stem}", fontsize=10)
    path = os.path.join(out_dir, f"{_slug(stem)}.png")
    save_figure(fig, path)
    return path


def _clip_to_passing(ax, drawn: list, band: tuple[float, float] | None) -> None:
    """Keep a failing run from squashing the others: when a run that missed its limit
    reaches far beyond the passing runs (and the MIL band), the tension axis is clipped to
    those with a margin, and each run drawn off scale says so in its label, with its
    extreme value, and gets a marker on the axis edge where it leaves."""
    inside = [y for _line, y, passed in drawn if passed and y.size]
    if not inside or all(passed for _l, _y, passed in drawn):
        return
    lo = min(float(np.nanmin(y)) for y in inside)
    hi = max(float(np.nanmax(y)) for y in inside)
    if band is not None:
        lo, hi = min(lo, band[0]), max(hi, band[1])
    pad = 0.15 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.1
    lo, hi = lo - pad, hi + pad
    span = hi - lo
    off = [(line, y) for line, y, passed in drawn if not passed and y.size and
           (np.nanmax(y) > hi + 0.5 * span or np.nanmin(y) < lo - 0.5 * span)]
    if not off:
        return
    ax.set_ylim(lo, hi)
    for line, y in off:
        top, bottom = float(np.nanmax(y)), float(np.nanmin(y))
        extreme = top if top - hi >= lo - bottom else bottom
        line.set_label(f"{line.get_label()}: FAIL, off scale (reaches {extreme:,.0f} lbf)")
        x = line.get_xdata()
        beyond = np.flatnonzero((y > hi) | (y < lo))
        if beyond.size:
            edge = hi if y[beyond[0]] > hi else lo
            ax.plot([x[beyond[0]]], [edge], marker="^" if edge == hi else "v",
                    color=line.get_color(), markersize=7, clip_on=False, zorder=4)


# -- compare.md --------------------------------------------------------------------------



def markdown(summary: dict[str, Any], out_dir: str = ".") -> str:
    rows = summary["rows"]
    lines = ["# rastflow compare", "",
             "- diagrams: " + ", ".join(f"`{d}`" for d in summary["diagrams"]),
             f"- result: **{summary['status']}**", ""]
    table = [r for r in rows if r["kind"] == "deviation"]
    if table:
        lines += ["## Table 1: tension deviation (MIL-R-85111A)", "",
                  "max |F - F_set| over the last two full heave cycles; pressures over the "
                  "measured cycles (the legacy drive's is its high loop pressure p_A); energy "
                  "per heave cycle; installed power = peak hydraulic power at the pump.", "",
                  "| scenario | diagram | deviation ±lbf | limit ±lbf | no reversal ±lbf | "
                  "pressure bar | peak pump L/min | peak motor L/min | drawn kJ | recovered "
                  "kJ | installed kW | pass |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in table:
            pr = r.get("pressure_bar") or {}
            lines.append(f"| {r['scenario']} | {r['diagram_name']} | "
                         f"{fmt(r.get('deviation_lbf'))} | {fmt(r.get('limit_lbf'), 'g')} | "
                         f"{fmt(r.get('deviation_no_reversal_lbf'))} | "
                         f"{fmt(pr.get('min'))}-{fmt(pr.get('max'))} | "
                         f"{fmt(r.get('q_pump_peak_lpm'), '.0f')} | "
                         f"{fmt(r.get('q_motor_peak_lpm'), '.0f')} | "
                         f"{fmt(r.get('energy_drawn_kj_per_cycle'))} | "
                         f"{fmt(r.get('energy_recovered_kj_per_cycle'))} | "
                         f"{fmt(r.get('installed_power_kw'), '.0f')} | {verdict(r, True)} |")
        lines.append("")
    bounce = [r for r in rows if r["kind"] == "bounce_peak"]
    if bounce:
        lines += ["## Landing bounce: peak tension after the stop", "",
                  "| scenario | diagram | peak lbf | limit lbf | pressure bar | peak pump "
                  "L/min | installed kW | pass |", "|---|---|---|---|---|---|---|---|"]
        for r in bounce:
            pr = r.get("pressure_bar") or {}
            lines.append(f"| {r['scenario']} | {r['diagram_name']} | "
                         f"{fmt(r.get('peak_lbf'), '.0f')} | {fmt(r.get('limit_lbf'), 'g')} | "
                         f"{fmt(pr.get('min'))}-{fmt(pr.get('max'))} | "
                         f"{fmt(r.get('q_pump_peak_lpm'), '.0f')} | "
                         f"{fmt(r.get('installed_power_kw'), '.0f')} | {verdict(r, True)} |")
        lines.append("")
    sensing = [r for r in rows if "rmse_measured_lbf" in r]
    if sensing:
        lines += ["## Tension sensing", "",
                  "RMS error against the true cable tension over the measured window: the raw "
                  "load-cell reading and, where the diagram has one, the estimate the "
                  "controller uses.", "",
                  "| scenario | diagram | raw reading RMSE lbf | estimate RMSE lbf | "
                  "deviation or peak lbf |", "|---|---|---|---|---|"]
        for r in sensing:
            value = r.get("deviation_lbf", r.get("peak_lbf"))
            lines.append(f"| {r['scenario']} | {r['diagram_name']} | "
                         f"{fmt(r.get('rmse_measured_lbf'))} | "
                         f"{fmt(r.get('rmse_estimate_lbf'))} | {fmt(value)} |")
        lines.append("")
    notes = override_notes(rows, "diagram_name")
    lines += notes + [""] if notes else []
    if summary["plots"]:
        lines += ["## Plots", ""]
        lines += [f"![{os.path.basename(p)}]({os.path.relpath(p, out_dir)})"
                  for p in summary["plots"]]
        lines.append("")
    lines += ["## Wall time", "",
              f"{summary['wall_s']:.1f} s for {len(rows)} runs on {summary['jobs']} "
              f"process(es).", "", "Produced by:", "",
              f"    {summary['command'] or '(python API)'}", ""]
    return "\n".join(lines)
