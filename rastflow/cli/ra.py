"""The RA application's commands: ``report`` (the paper's Table 1, the landing bounce and
the studies) and ``compare`` (several RA diagrams on the same scenarios)."""

from __future__ import annotations

import json
import os
from typing import Any

import click

from rastflow.cli.common import (
    EXIT_DIAGRAM,
    EXIT_DIFFERENT,
    EXIT_FAILURE,
    EXIT_USAGE,
    batch_options,
    check_executor_options,
    fail,
    handles_errors,
    with_progress,
)

_REPORT_EXIT = {"pass": 0, "fail": EXIT_DIFFERENT, "error": EXIT_FAILURE,
                "invalid": EXIT_DIAGRAM}


def _report_command(part, output, diagram, overrides, jobs, all_signals=False) -> str:
    import shlex

    words = ["rastflow", "report", part, "-o", output, "--diagram", diagram]
    if all_signals:
        words.append("--all-signals")
    for override in overrides:
        words += ["--set", override]
    if jobs is not None:
        words += ["--jobs", str(jobs)]
    return " ".join(shlex.quote(w) for w in words)


def _report_text(report: dict[str, Any], output: str) -> list[str]:
    lines = []
    for row in report["table1"] + ([report["bounce"]] if report["bounce"] else []):
        if "error" in row:
            continue
        verdict = "pass" if row["pass"] else "FAIL"
        if "deviation_lbf" in row:
            lines.append(f"{row['case']:<14} deviation \u00b1{row['deviation_lbf']:.1f} lbf "
                         f"(limit \u00b1{row['limit_lbf']:g}, paper \u00b1{row['paper_lbf']:g}, "
                         f"{row['label']}): {verdict}")
        else:
            lines.append(f"{row['case']:<14} peak {row['peak_lbf']:.0f} lbf (limit "
                         f"{row['limit_lbf']:g}, paper {row['paper_lbf']:g}, {row['label']}): "
                         f"{verdict}")
    pressure = report["pressure_bar"]
    if pressure["min"] is not None:
        lines.append(f"supply pressure {pressure['min']:.1f} to {pressure['max']:.1f} bar")
    studies = report.get("studies") or {}
    for study in ("sensitivity", "friction", "controller"):
        for e in studies.get(study, []):
            if "error" in e:
                continue
            change = (f", {e['change_pct']:+.1f}% vs as written"
                      if e.get("change_pct") is not None and study != "friction" else "")
            lines.append(f"{study}: {e['variant']}, {e['case']}: {e['kind']} "
                         f"{e['value_lbf']:.1f} lbf{change}: "
                         f"{'pass' if e['pass'] else 'FAIL'}")
    lines.append(f"wrote {os.path.join(output, 'report.md')} and report.json; total wall time "
                 f"{report['wall_s']:.1f} s on {report['jobs']} process(es)")
    return lines


@click.command()
@click.argument("part", type=click.Choice(["paper", "table1", "bounce", "studies", "all",
                                           "linear", "trend", "landing"]))
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True,
              help="Folder for report.md, report.json, one MCAP and one PNG per case.")
@click.option("--diagram", type=click.Path(exists=True, dir_okay=False), default=None,
              help="The RA diagram; its scenarios/ folder holds table1_*.yaml and bounce.yaml "
                   "[default: diagrams/secondary_control.yaml (landing: "
                   "diagrams/landing/landing.yaml) here, else in the rastflow checkout]")
@click.option("--runs", type=click.IntRange(min=1), default=100, show_default=True,
              help="landing: landings per condition.")
@click.option("--conditions", default="main", show_default=True,
              help="landing: main (1-6), all (1-6, 6b, 6c), extras (6b, 6c) or a comma list "
                   "such as 1,5,6.")
@click.option("--dask", metavar="ADDRESS",
              help="landing: run on Dask: tcp://host:port of a running scheduler, or local:N "
                   "for a LocalCluster of N worker processes (needs rastflow[dask]).")
@batch_options("report.json")
@handles_errors
def report(part, output, diagram, runs, conditions, dask, overrides, jobs, all_signals,
           quiet, as_json):
    """Run the paper's cases (Table 1 and/or the landing bounce), compare, plot.

    PART is `paper` (the seven cases), `table1`, `bounce`, `studies` (sensitivity +-20 %,
    friction form, 2 kHz controller), `all` (paper and studies) or `linear` (the tension
    loop's margins and bandwidth at each Table 1 row, at rest and paying out at the peak
    speed, and the root locus over k_a; no runs) or `trend` (candidate mechanisms for
    Table 1's rise with tension, each with M_w0 refitted on row 1, judged by the rule in
    rastflow/ra/trend_study.py) or `landing` (Figure 4: --runs landings under each
    --conditions of diagrams/landing/scenarios, each resumable, then their touchdown
    dispersion and Figure 4; on the local pool or --dask). Exit code 0: every case within
    its limit; 4: a case
    exceeded its limit; 1: a run, a metric or an operating point failed; 3: a scenario is
    invalid.
    """
    if part == "landing":
        _landing_report(output, diagram or _bundled(_LANDING_DIAGRAM), runs, conditions,
                        dask, overrides, jobs, quiet, as_json)
        return
    diagram = diagram or _bundled(_RA_DIAGRAM)
    if dask is not None:
        fail(f"error: rastflow report {part}: --dask is for `report landing`", EXIT_USAGE)
    if part == "linear":
        _linear_report(output, diagram, overrides, jobs, quiet, as_json)
        return
    if part == "trend":
        _trend_report(output, diagram, overrides, jobs, quiet, as_json)
        return
    from rastflow.runs.preload import start_server

    start_server(plots=True)        # the workers' imports beside ours (they draw figures)
    from rastflow.ra.report import run_report

    command = _report_command(part, output, diagram, overrides, jobs, all_signals)
    result = with_progress(f"report {part}", quiet or as_json, lambda progress: run_report(
        diagram, part, output, overrides, jobs=jobs, on_progress=progress, command=command,
        all_signals=all_signals))
    study_rows = [e for v in (result.get("studies") or {}).values() for e in v]
    rows = result["table1"] + ([result["bounce"]] if result["bounce"] else []) + study_rows
    if not quiet:
        _echo_load_notes(rows)
    for row in rows:
        if "error" in row:
            click.echo(f"{row['error']['where']}: {row['error']['kind']} error: "
                       f"{row['error']['message']}", err=True)
    if as_json:
        click.echo(json.dumps(result, indent=2))
    elif not quiet:
        click.echo("\n".join(_report_text(result, output)))
    code = _REPORT_EXIT[result["status"]]
    if code:
        raise SystemExit(code)


def _echo_load_notes(rows, by_diagram: bool = False) -> None:
    """The notes the cases' loads made on the overrides (as `run` prints them, also with
    --json: stdout has the JSON), each once, on stderr: the workers loaded the diagrams,
    so they come back with the rows. ``by_diagram``: each note names its diagram."""
    seen: set[str] = set()
    for row in rows:
        for note in row.get("load_notes", ()):
            text = f"{row.get('diagram_name', '')}: {note}" if by_diagram else note
            if text not in seen:
                seen.add(text)
                click.echo(f"note: {text}", err=True)


_LANDING_DIAGRAM = os.path.join("diagrams", "landing", "landing.yaml")
_RA_DIAGRAM = os.path.join("diagrams", "secondary_control.yaml")


def _bundled(relative: str) -> str:
    """A default diagram: ``relative`` to the current folder if it is there (a checkout, or
    a copy of its diagrams), else in the checkout rastflow runs from (an editable install),
    so `rastflow report paper` works from any folder; else a usage error saying so."""
    if os.path.isfile(relative):
        return relative
    import rastflow

    checkout = os.path.dirname(os.path.dirname(os.path.abspath(rastflow.__file__)))
    path = os.path.join(checkout, relative)
    if os.path.isfile(path):
        return os.path.relpath(path) if not os.path.relpath(path).startswith("..") else path
    fail(f"error: no {relative} here or in rastflow's checkout ({checkout}); give "
         f"--diagram PATH", EXIT_USAGE)


def _landing_report(output, diagram, runs, which, dask, overrides, jobs, quiet,
                    as_json) -> None:
    from rastflow.ra.landing_study import run_landing_study

    if overrides:
        fail("error: rastflow report landing: --set is not used here; edit the scenario "
             "files in diagrams/landing/scenarios/ (one parameter set serves every condition)",
             EXIT_USAGE)
    check_executor_options("report landing", jobs, dask)
    if not os.path.isfile(diagram):
        fail(f"error: {diagram}: no such landing diagram (run from the repository, or give "
             f"--diagram PATH/landing.yaml)", EXIT_USAGE)
    result = with_progress("report landing", quiet or as_json, lambda progress:
                           run_landing_study(output, diagram_dir=os.path.dirname(
                               os.path.abspath(diagram)), which=which, runs=runs, jobs=jobs,
                               dask=dask, on_progress=progress))
    if as_json:
        click.echo(json.dumps(result, indent=2, default=float))
    elif not quiet:
        for row in result["conditions"]:
            rms = row["rms_radial_m"]
            click.echo(f"condition {row['condition']:<3} {row['label']:<48} landed "
                       f"{row['landed']:>3}/{row['runs']:<3} RMS radial "
                       f"{'-' if rms is None else format(rms, '.3f')} m, sink "
                       f"{row['sink_rate_mean_mps'] or 0:.2f} m/s mean, cable moment "
                       f"{row['cable_moment_pct_of_authority'] or 0:.1f} % of authority "
                       f"({row['wall_s']:.1f} s, {row['solver']})")
        for c in result["ranking"]["checks"]:
            click.echo(f"{'pass' if c['pass'] else 'NOT SHOWN'}: {c['check']}: {c['detail']}")
        click.echo(f"wrote {os.path.join(output, 'landing.md')}, landing.json, "
                   f"landings.parquet and Figure 4; total wall time {result['wall_s']:.1f} s "
                   f"on {result['executor']}")
    if any(row["failed"] for row in result["conditions"]):
        raise SystemExit(EXIT_FAILURE)


def _linear_report(output, diagram, overrides, jobs, quiet, as_json) -> None:
    from rastflow.ra.linear_study import run_linear_report

    result = with_progress("report linear", quiet or as_json, lambda progress:
                           run_linear_report(diagram, output, overrides, jobs=jobs,
                                             on_progress=progress))
    if not quiet:
        _echo_load_notes(result["rows"])
    failed = [r for r in result["rows"] if "error" in r]
    for row in failed:
        click.echo(f"{row['error']['where']}: operating point error: "
                   f"{row['error']['message']}", err=True)
    if as_json:
        click.echo(json.dumps(result, indent=2, default=float))
    elif not quiet:
        for row in result["rows"]:
            if "error" in row:
                continue
            r, p = row["rest"], row["payout"]
            click.echo(f"{row['case']:<14} rest: GM {r['gain_margin_db']:.1f} dB, PM "
                       f"{r['phase_margin_deg']:.1f} deg at {r['gain_crossover_hz']:.2f} Hz, "
                       f"bandwidth {r['bandwidth_hz']:.2f} Hz; paying out: GM "
                       f"{p['gain_margin_db']:.1f} dB, PM {p['phase_margin_deg']:.1f} deg, "
                       f"bandwidth {p['bandwidth_hz']:.2f} Hz")
        crossing = (result.get("k_a_locus") or {}).get("crossing")
        if crossing:
            click.echo(f"k_a crossing into the right half plane: {crossing['k_a']:.3f} "
                       f"({crossing['frequency_hz']:.1f} Hz)")
        click.echo(f"wrote {os.path.join(output, 'linear.md')}, linear.json and the "
                   f"figures; total wall time {result['wall_s']:.1f} s on {result['jobs']} "
                   f"process(es)")
    if failed:
        raise SystemExit(EXIT_FAILURE)


def _trend_report(output, diagram, overrides, jobs, quiet, as_json) -> None:
    from rastflow.ra.trend_study import run_trend

    result = with_progress("report trend", quiet or as_json, lambda progress:
                           run_trend(diagram, output, overrides, jobs=jobs,
                                     on_progress=progress))
    if not quiet:     # the loop rows are loaded with the user's overrides alone
        _echo_load_notes(result.get("loop") or [])
    failed = [e for e in result["candidates"] if "error" in e]
    for e in failed:
        click.echo(f"{diagram}: trend candidate `{e['key']}` failed: {e['error']}", err=True)
    if as_json:
        click.echo(json.dumps(result, indent=2, default=float))
    elif not quiet:
        paper = " ".join(f"{p:.0f}" for p in result["paper_lbf"])
        click.echo(f"{'the paper':<44} {paper}")
        for e in result["candidates"]:
            devs = " ".join(f"{d:.1f}" for d in e.get("deviation_lbf") or [])
            verdict = "ADOPTED" if e.get("adopted") else e.get("why", "")
            click.echo(f"{e['label']:<44} {devs or '-'}: {verdict}")
        click.echo(f"wrote {os.path.join(output, 'trend.md')} and trend.json; total wall "
                   f"time {result['wall_s']:.1f} s")
    if failed:
        raise SystemExit(EXIT_FAILURE)


@click.command()
@click.argument("diagrams", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False))
@click.option("--scenario", "scenarios", multiple=True, metavar="table1|bounce|paper|FILE",
              help="What to run on every diagram (repeatable; default: paper, i.e. the six "
                   "Table 1 cases and the bounce, from scenarios/ beside the first diagram).")
@click.option("-o", "--output", type=click.Path(file_okay=False), required=True,
              help="Folder for compare.md, compare.json, overlay PNGs and one MCAP per run.")
@batch_options("compare.json")
@handles_errors
def compare(diagrams, scenarios, output, overrides, jobs, all_signals, quiet, as_json):
    """Run several RA diagrams on the same scenarios and compare them side by side.

    Exit code 0: every run within its limit; 4: a run exceeded its limit; 1: a run or a
    metric failed; 3: a diagram or scenario is invalid.
    """
    import shlex

    from rastflow.runs.preload import start_server

    start_server(plots=True)        # the workers' imports beside ours (they draw figures)
    from rastflow.ra.compare import run_compare

    words = ["rastflow", "compare", *diagrams]
    for spec in scenarios:
        words += ["--scenario", spec]
    words += ["-o", output] + [w for o in overrides for w in ("--set", o)]
    if all_signals:
        words.append("--all-signals")
    command = " ".join(shlex.quote(w) for w in words)
    result = with_progress("compare", quiet or as_json, lambda progress: run_compare(
        diagrams, scenarios, output, overrides, jobs=jobs, on_progress=progress,
        command=command, all_signals=all_signals))
    if not quiet:
        _echo_load_notes(result["rows"], by_diagram=len(set(diagrams)) > 1)
    for row in result["rows"]:
        if "error" in row:
            click.echo(f"{row['error']['where']}: {row['error']['kind']} error: "
                       f"{row['error']['message']}", err=True)
    if as_json:
        click.echo(json.dumps(result["rows"], indent=2, default=float))
    elif not quiet:
        for row in result["rows"]:
            if "error" in row:
                continue
            what = (f"deviation \u00b1{row['deviation_lbf']:.1f} lbf (limit "
                    f"\u00b1{row['limit_lbf']:g})" if row["kind"] == "deviation" else
                    f"peak {row['peak_lbf']:.0f} lbf (limit {row['limit_lbf']:g})")
            click.echo(f"{row['scenario']:<12} {row['diagram_name']:<24} {what}: "
                       f"{'pass' if row['pass'] else 'FAIL'}")
        click.echo(f"wrote {os.path.join(output, 'compare.md')} and compare.json; total wall "
                   f"time {result['wall_s']:.1f} s on {result['jobs']} process(es)")
    code = _REPORT_EXIT[result["status"]]
    if code:
        raise SystemExit(code)
