"""The ``sweep`` command: a sweep file -> many runs -> a results table, summary and figures.

Exit codes: 0 every run ok, 1 a run failed (wins over 4), 4 a run outside its limits,
3 an invalid sweep file (or its diagram), 2 a usage error, 130 interrupted (the partial
table is on disk; the same command resumes).
"""

from __future__ import annotations

import json
import sys

import click

from rastflow.cli.common import (
    EXIT_DIFFERENT,
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    check_executor_options,
    compile_notices,
    fail,
    handles_errors,
)


class _SweepBar:
    def __init__(self, total: int, resumed: int):
        from tqdm import tqdm

        # the resumed runs are the bar's start, not progress: the rate and ETA count the
        # runs this command runs
        self.bar = tqdm(total=total, initial=resumed, unit="run", file=sys.stderr,
                        leave=False, delay=0.5,
                        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} runs "
                                   "[{elapsed}<{remaining}{postfix}]")

    def __call__(self, state) -> None:
        if state.done > self.bar.n:
            self.bar.update(state.done - self.bar.n)
        self.bar.set_postfix_str(f"{state.failed} failed"
                                 + (f", {state.skipped} resumed" if state.skipped else ""),
                                 refresh=False)

    def close(self) -> None:
        self.bar.close()


def _print_notes(sweep_file: str, spec=None, rows=None) -> None:
    """The notes on the sweep's own values (a bare number where the diagram writes lbf), on
    stderr, as ``run`` prints those on ``--set``; after the runs, as ``compare`` does."""
    from rastflow.runs.design import design_rows
    from rastflow.runs.plan import sweep_notes
    from rastflow.runs.sweep_file import load_sweep

    spec = spec if spec is not None else load_sweep(sweep_file)
    for note in sweep_notes(spec, rows if rows is not None else design_rows(spec)):
        click.echo(f"note: {note}", err=True)


def _dry_run(sweep_file: str, as_json: bool, backend: str | None, quiet: bool) -> None:
    from rastflow.runs.plan import plan_sweep
    from rastflow.runs.sweep_file import load_sweep

    spec = load_sweep(sweep_file)
    # the design, and the checks a real sweep makes before its first run (every swept
    # parameter, metric and saved signal names something in the diagram; the first rows
    # load), so a dry run that passes is a sweep that starts
    rows, _plan, how = plan_sweep(spec, backend=backend)
    if not as_json and not quiet:
        _print_notes(sweep_file, spec, rows)
    if as_json:
        click.echo(json.dumps({"runs": len(rows), "design": spec.design, "how": how,
                               "rows": [{"run": r.index, "seed": r.seed,
                                         "set": list(r.overrides())} for r in rows]},
                              indent=2))
        return
    if quiet:            # the checks passed (exit 0); errors alone are printed
        return
    click.echo(f"{sweep_file}: {spec.design} design, {len(rows)} runs of {spec.diagram}"
               + (f" with scenario {spec.scenario}" if spec.scenario else ""))
    click.echo(f"  checked as a run would (its parameters, metrics and first rows load); "
               f"runs: {how}")
    for r in rows[:10]:
        click.echo(f"  run {r.index:>4}  seed {r.seed:>10}  " + "  ".join(r.overrides()))
    if len(rows) > 10:
        click.echo(f"  ... {len(rows) - 10} more")


@click.command()
@click.argument("sweep_file", type=click.Path(dir_okay=False))
@click.option("-o", "--output", metavar="DIR",
              help="Folder for results.parquet, results.csv, summary.md, figures and saved "
                   "MCAPs (default: the sweep file's name beside it, e.g. mil_envelope.out/).")
@click.option("--jobs", type=click.IntRange(min=1),
              help="Local worker processes (default: one per core; 1 runs in this process).")
@click.option("--dask", metavar="ADDRESS",
              help="Run on Dask: tcp://HOST:PORT of a running scheduler, or local:N for a "
                   "LocalCluster of N worker processes (needs rastflow[dask]).")
@click.option("--backend", type=click.Choice(["auto", "python", "numba"]),
              help="Backend of every run (default: the diagram's, else auto).")
@click.option("--dry-run", is_flag=True,
              help="Check the sweep as a run would and print its design (runs, first rows); "
                   "run nothing.")
@click.option("-q", "--quiet", is_flag=True, help="Print only errors.")
@click.option("--json", "as_json", is_flag=True, help="Print the outcome as JSON.")
@handles_errors
def sweep(sweep_file, output, jobs, dask, backend, dry_run, quiet, as_json):
    """Run SWEEP_FILE: one run per row of its design, results to a table.

    Results are written as runs finish; after an interrupt, the same command skips the
    runs already done. Each row reproduces with `rastflow run DIAGRAM --seed SEED --set ...`
    (summary.md prints the command).
    """
    import os

    if dry_run:
        _dry_run(sweep_file, as_json, backend, quiet)
        return
    check_executor_options("sweep", jobs, dask)
    if (dask is None and jobs != 1) or (dask or "").strip().startswith("local:"):
        # the pool's forkserver (also that of an owned Dask cluster's workers) imports the
        # engine while this process does the same
        from rastflow.runs.preload import start_server

        start_server(dask=dask is not None)
    from rastflow.runs.sweep import run_sweep

    if output is None:
        stem = os.path.splitext(sweep_file)[0]
        output = stem + ".out"
    if not quiet and not as_json and sys.stderr.isatty():
        bar_holder: dict = {}

        def progress(state):
            if "bar" not in bar_holder:
                bar_holder["bar"] = _SweepBar(state.total, state.skipped)
            bar_holder["bar"](state)
    else:
        bar_holder, progress = {}, None
    try:
        # this process plans with the compiled model: on a new diagram structure, numba
        # compiles (some of) it here first; and the workers say nothing, so the sweep says
        # when they compile
        with compile_notices(quiet or as_json):
            outcome = run_sweep(sweep_file, out=output, jobs=jobs, dask=dask,
                                backend=backend, progress=progress)
    except KeyboardInterrupt:
        fail(f"interrupted: the runs done so far are in {output}; the same command resumes",
             EXIT_INTERRUPTED)
    finally:
        bar = bar_holder.get("bar")
        if bar is not None:
            bar.close()
    code = EXIT_FAILURE if outcome.failed else EXIT_DIFFERENT if outcome.outside else 0
    if not quiet and not as_json:
        _print_notes(sweep_file)
    if as_json:
        click.echo(json.dumps({
            "runs": outcome.runs, "ran": outcome.ran, "resumed": outcome.resumed,
            "ok": outcome.runs - outcome.failed - outcome.outside,
            "failed": outcome.failed, "outside_limits": outcome.outside,
            "wall_s": round(outcome.wall_s, 3), "executor": outcome.executor,
            "how": outcome.how, "files": outcome.files,
            "phases_s": {k: round(v, 3) for k, v in outcome.phases.items()},
            "exit_code": code}, indent=2))
    elif not quiet:
        ok = outcome.runs - outcome.failed - outcome.outside
        resumed = f" ({outcome.resumed} already done, resumed)" if outcome.resumed else ""
        click.echo(
            f"{outcome.runs} runs{resumed}: {ok} ok, {outcome.outside} outside limits, "
            f"{outcome.failed} failed, in {outcome.wall_s:.1f} s ({outcome.executor}; "
            f"{outcome.how}). Table: {outcome.files.get('parquet')} and "
            f"{outcome.files.get('csv')}; summary: {outcome.files.get('summary')}.")
    if code:
        raise SystemExit(code)
