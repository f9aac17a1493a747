"""The commands that read run files (MCAP logs): ``export``, ``inspect``, ``plot`` and
``replay``, with the text layouts of ``inspect`` and ``replay``."""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any

import click

from rastflow.cli.common import (
    EXIT_DIFFERENT,
    EXIT_USAGE,
    compile_notices,
    fail,
    handles_errors,
    num,
    progress,
    read_run,
)


@click.command()
@click.argument("run_file", type=click.Path(exists=True, dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="CSV file to write.")
@click.option("--signals", help="Comma-separated block.port names (default: all).")
@handles_errors
def export(run_file, output, signals):
    """Export signals of a run (read back from its MCAP file) as a time-indexed CSV."""
    from rastflow.recording import export_csv

    names = [s.strip() for s in signals.split(",") if s.strip()] if signals else None
    try:
        read_run(export_csv, run_file, output, names)
    except KeyError as exc:
        fail(f"{run_file}: error: {exc.args[0]}", EXIT_USAGE)
    click.echo(f"wrote {output}")


def _inspect_text(info: dict[str, Any]) -> list[str]:
    from rastflow.solvers.settings import FIXED_STEP

    run, status, tr = info["run"], info["status"], info["time"]
    t_stop = f" at t = {status['t_stop']:g} s" if status["t_stop"] is not None else ""
    lines = [f"{info['path']}: `{run['diagram_name'] or '?'}` {status['state']}{t_stop}"
             + (f" ({status['reason']})" if status["reason"] else "")]
    settings = run["settings"]
    solver = f"{run['solver']}"
    fixed = settings.get("solver") in FIXED_STEP
    if settings.get("dt") is not None and fixed:       # a variable-step run uses no dt
        solver += f", dt = {settings['dt']:g} s"
    if settings.get("rtol") is not None and settings.get("solver") is not None and not fixed:
        solver += f", rtol = {settings['rtol']:g}, atol = {settings.get('atol', 0):g}"
    versions = ", ".join(f"{k} {v}" for k, v in run["versions"].items() if k != "platform")
    rows = [
        ("diagram", f"{run['diagram']} (hash {run['diagram_hash'][:12]})"),
        ("overrides", " ".join(run["overrides"]) or "-"),
        ("scenario", run["scenario"] or "-"),
        ("solver", solver),
        ("seed", str(run["seed"])),
        ("backend", f"{run['backend_requested']} requested; recorded `{run['backend']}`"),
        ("versions", f"{versions} on {run['versions'].get('platform', '?')}"),
    ]
    if tr["ticks"]:
        period = f" every {tr['log_period']:g} s" if tr["log_period"] else ""
        rows.append(("time", f"{tr['t_start']:g} to {tr['t_end']:g} s, {tr['ticks']} "
                             f"ticks{period}"))
    else:
        rows.append(("time", "no samples"))
    stats = info["solver"]["stats"]
    rows.append(("statistics", ", ".join(f"{k} {v}" for k, v in stats.items()) or "-"))
    log = info["log"]
    levels = ", ".join(f"{n} {k.lower()}" for k, n in log["by_level"].items())
    rows.append(("log", f"{log['events']} events" + (f" ({levels})" if levels else "")))
    if status["wall_s"] is not None:
        rows.append(("wall time", f"{status['wall_s']:.3g} s"))
    if info["attachments"]:
        rows.append(("attached", ", ".join(f"{name} ({_size(n)})" for name, n in
                                           info["attachments"].items())))
    lines += [f"  {k:<11}{v}" for k, v in rows]
    for note in log["notable"]:
        lines.append(f"  {'':<11}t = {note['t']:g} s {note['level']}: {note['message']}")
    if info["parameters"]:
        lines += ["", "parameters (SI):"]
        units = info["parameter_units"]
        for block, values in info["parameters"].items():
            for name, value in values.items():
                unit = units.get(block, {}).get(name, "")
                lines.append(f"  {block}.{name} = {value}" + (f" {unit}" if unit else ""))
    lines += ["", f"signals ({info['signals']} in {len(info['channels'])} channels):"]
    width = max([30] + [len(f["signal"]) for ch in info["channels"] for f in ch["fields"]])
    head = (f"  {'signal':<{width}} {'unit':<10} {'samples':>8} {'min':>12} {'max':>12} "
            f"{'mean':>12} {'rms':>12}")
    lines.append(head)
    for ch in info["channels"]:
        for f in ch["fields"]:
            bad = f" ({f['non_finite']} non-finite)" if f["non_finite"] else ""
            lines.append(f"  {f['signal']:<{width}} {f['unit'] or '1':<10} {f['samples']:>8} "
                         f"{num(f['min']):>12} {num(f['max']):>12} {num(f['mean']):>12} "
                         f"{num(f['rms']):>12}{bad}")
    if run["aliases"]:
        lines += ["", "aliases (plot, export and sweep metrics take these names too):"]
        width = max(len(a) for a in run["aliases"])
        lines += [f"  {a:<{width}} = {sig}" for a, sig in run["aliases"].items()]
    return lines


@click.command("inspect")
@click.argument("run_file", type=click.Path(exists=True, dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the description as JSON.")
@click.option("-q", "--quiet", is_flag=True, help="Print only the one-line status.")
@click.option("--events", "events", is_flag=True,
              help="List every event: time, block, event and the state change of its reset.")
@handles_errors
def inspect_run(run_file, as_json, quiet, events):
    """Describe a run file: channels, units, statistics, metadata, status, solver, log."""
    from rastflow.views.inspect import describe_run

    info = read_run(describe_run, run_file)
    if as_json:
        if events:
            info = {"path": info["path"], "events": info["events"]}
        click.echo(json.dumps(info, indent=2))
        return
    if events:
        rows = info["events"]
        click.echo(f"{info['path']}: {len(rows)} event{'s' if len(rows) != 1 else ''}")
        wb = max([len("block"), *(len(r["block"]) for r in rows)])
        we = max([len("event"), *(len(r["event"]) for r in rows)])
        if rows:
            click.echo(f"  {'t [s]':>14}  {'block':<{wb}}  {'event':<{we}}  state change")
        for r in rows:
            click.echo(f"  {r['t']:>14.9g}  {r['block']:<{wb}}  {r['event']:<{we}}  "
                       f"{r['change'] or '-'}")
        return
    lines = _inspect_text(info)
    click.echo("\n".join(lines[:1] if quiet else lines))


@click.command()
@click.argument("items", nargs=-1, required=True, metavar="RUN.mcap... SIGNAL...")
@click.option("-o", "--output", type=click.Path(dir_okay=False), required=True,
              help="Image to write (.png, .svg or .pdf).")
@click.option("--limits", "limit_specs", multiple=True, metavar="SIGNAL=LO:HI",
              help="Shade a band, e.g. 'cable.tension=3558:4448' (bare numbers in the "
                   "signal's SI unit) or 'tension=800 lbf:1000 lbf' (repeatable).")
@click.option("--unit", "unit_specs", multiple=True, metavar="FROM:TO",
              help="Display unit: 'N:lbf' for every signal in N, or 'cable.tension:kN' "
                   "(repeatable; default: SI as logged).")
@click.option("--title", help="Figure title (default: the diagram name).")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing on success.")
@click.option("--json", "as_json", is_flag=True, help="Print what was plotted as JSON.")
@handles_errors
def plot(items, output, limit_specs, unit_specs, title, quiet, as_json):
    """Stacked time plots of SIGNALs from one or more runs (overlaid, one colour each).

    Arguments ending in .mcap are runs; the others are signals (block.port, or an alias
    of the diagram, e.g. `tension`).
    """
    from rastflow.errors import UnitError
    from rastflow.views.plot import parse_limit, parse_unit, plot_runs

    runs = [i for i in items if i.lower().endswith(".mcap")]
    signals = [i for i in items if not i.lower().endswith(".mcap")]
    if not runs:
        fail("error: give at least one run file (RUN.mcap)", EXIT_USAGE)
    if not signals:
        fail("error: give at least one signal to plot (e.g. cable.tension)", EXIT_USAGE)
    for run_file in runs:
        if not os.path.isfile(run_file):
            fail(f"{run_file}: error: no such run file", EXIT_USAGE)
    try:
        limits = [parse_limit(spec) for spec in limit_specs]
        units = dict(parse_unit(spec) for spec in unit_specs)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    from rastflow.recording import read_mcap

    results = [read_run(read_mcap, r) for r in runs]
    try:
        path = plot_runs(results, signals, output, limits=limits, units=units, title=title)
    except KeyError as exc:
        fail(f"error: {exc.args[0]}", EXIT_USAGE)
    except UnitError as exc:
        fail(f"error: {exc.message}", EXIT_USAGE)
    except ValueError as exc:
        fail(f"error: {exc}", EXIT_USAGE)
    if as_json:
        click.echo(json.dumps({"output": path, "runs": runs, "signals": signals,
                               "limits": [vars(lim) for lim in limits], "units": units},
                              indent=2))
    elif not quiet:
        click.echo(f"wrote {path}")


def _replay_text(report) -> list[str]:
    verdict = "identical, bit for bit" if report.identical else "DIFFERENT"
    where = report.output or "a temporary file (removed; -o FILE keeps it)"
    lines = [f"replayed {report.source} -> {where}: {verdict} "
             f"({len(report.signals)} signals, {report.ticks[0]} ticks recorded, "
             f"{report.ticks[1]} replayed)"]
    status = report.status
    if not status.get("same", True):
        rec, rep = status["recorded"], status["replayed"]
        lines.append(f"  status: recorded {rec['state']} at t = {rec['t_stop']}, replay "
                     f"{rep['state']} at t = {rep['t_stop']}")
    if not report.ticks_equal:
        lines.append("  the log ticks differ; values are compared at the common ticks")
    if report.missing:
        lines.append(f"  missing from the replay: {', '.join(report.missing)}")
    if report.extra:
        lines.append(f"  only in the replay: {', '.join(report.extra)}")
    differing = report.differing
    if differing:
        lines.append(f"  {'signal':<30} {'unit':<10} {'max |diff|':>12} {'max rel':>12}")
        for d in differing:
            nan = f" ({d.nan_mismatch} ticks NaN in one run only)" if d.nan_mismatch else ""
            lines.append(f"  {d.name:<30} {d.unit or '1':<10} {num(d.max_abs):>12} "
                         f"{num(d.max_rel):>12}{nan}")
    for note in report.notes:
        lines.append(f"  note: {note}")
    if report.environment:
        env = "; ".join(f"{k} {a} -> {b}" for k, (a, b) in report.environment.items())
        lines.append(f"  note: the environment differs from the recording ({env}); "
                     f"bit-for-bit equality is only expected for the same rastflow version, "
                     f"backend and platform")
    return lines


@click.command()
@click.argument("run_file", type=click.Path(exists=True, dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="MCAP file for the replay, kept (default: a temporary file, removed "
                   "after the comparison).")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing; the exit code tells.")
@click.option("--json", "as_json", is_flag=True, help="Print the comparison as JSON.")
@click.option("--trust", is_flag=True,
              help="Let the embedded diagram import the Python modules its block types name "
                   "and read files outside what RUN_FILE carries (only for a file you "
                   "trust).")
@handles_errors
def replay(run_file, output, quiet, as_json, trust):
    """Re-run RUN_FILE from the inputs and settings it embeds and compare bit for bit.

    A run file is data: the replay reads only the files it carries and uses only the
    installed block registry, unless --trust. Exit code 0: identical; 4: the signals
    differ; 1: the file cannot be replayed; 2: the -o file cannot be written.
    """
    import shutil
    import tempfile

    from rastflow.views.replay import recorded_t_end
    from rastflow.views.replay import replay as replay_run

    t_end = read_run(recorded_t_end, run_file)
    bar = progress(quiet or as_json, t_end) if t_end else None
    # without -o the replay's file is only for the comparison: removed after it, so
    # nothing is left where the user did not ask for a file
    scratch = tempfile.mkdtemp(prefix="rastflow-replay-") if output is None else None
    try:
        stem = os.path.splitext(os.path.basename(run_file))[0]
        with compile_notices(quiet or as_json):
            report = read_run(replay_run, run_file,
                              output or os.path.join(scratch, f"{stem}.replay.mcap"),
                              progress=bar.update if bar else None, trust=trust)
    finally:
        if bar:
            bar.close()
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
    if scratch is not None:
        report = dataclasses.replace(report, output="")
    if as_json:
        click.echo(json.dumps(report.as_dict(), indent=2))
    elif not quiet:
        click.echo("\n".join(_replay_text(report)))
    if not report.identical:
        raise SystemExit(EXIT_DIFFERENT)


@click.command()
@click.argument("partial_file", type=click.Path(exists=True, dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="The recovered MCAP file (default: PARTIAL_FILE without `.partial`, if "
                   "no such file exists).")
@click.option("--json", "as_json", is_flag=True, help="Print what was kept and lost as JSON.")
@click.option("-q", "--quiet", is_flag=True, help="Print nothing on success.")
@handles_errors
def recover(partial_file, output, as_json, quiet):
    """Salvage a run file whose run was killed before it finished (RUN.mcap.partial).

    Keeps every complete chunk, the whole log ticks in them, the run's metadata and inputs
    (so the result replays), adds a status record saying it was recovered and up to when,
    and reports what was lost. PARTIAL_FILE is only read. Exit 1 if it is not an MCAP file
    or holds no rastflow run metadata.
    """
    import os

    from rastflow.recording.recover import recover as recover_file
    from rastflow.recording.recover import report_json, report_text

    if output is None:
        if not partial_file.endswith(".partial"):
            raise click.UsageError("name the recovered file with -o (PARTIAL_FILE does not "
                                   "end in .partial)")
        output = partial_file[: -len(".partial")]
        if os.path.lexists(output):
            raise click.UsageError(f"{output} exists; name the recovered file with -o")
    report = recover_file(partial_file, output)
    if as_json:
        click.echo(report_json(report))
    elif not quiet:
        click.echo(report_text(report))


def _size(n: int) -> str:
    return f"{n} B" if n < 1000 else f"{n / 1000:.1f} kB" if n < 1_000_000 else \
        f"{n / 1e6:.1f} MB"
