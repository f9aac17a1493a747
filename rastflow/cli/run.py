"""The ``run`` command (simulate a diagram, log it to MCAP) and its summary helpers."""

from __future__ import annotations

import contextlib
import json
import signal
import time
from typing import Any

import click

from rastflow.cli.common import (
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    common_run_options,
    compile_notices,
    fail,
    format_error,
    handles_errors,
    load_model,
    progress,
    quantity,
)


@click.command()
@click.argument("diagram", type=click.Path(exists=True, dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="MCAP file to write (default: <diagram name>.mcap).")
@click.option("--t-end", help="Simulated duration, e.g. 5 or '500 ms'.")
@click.option("--solver", help="Solver name (rk4, euler, ...).")
@click.option("--dt", help="Fixed step, e.g. 1e-4 or '0.1 ms'.")
@click.option("--seed", type=int, help="Seed of every random source.")
@click.option("--backend", type=click.Choice(["auto", "python", "numba", "interpreted"]),
              help="How the model is evaluated (default: the diagram's, else auto).")
@common_run_options
@click.option("-q", "--quiet", is_flag=True, help="Print nothing on success.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@handles_errors
def run(diagram, output, t_end, solver, dt, seed, backend, overrides, scenario, quiet,
        as_json):
    """Simulate DIAGRAM and log every signal to an MCAP file."""
    from rastflow.codegen.jit import compile_seconds
    from rastflow.engine.runner import RunOptions
    from rastflow.engine.runner import run as run_engine
    from rastflow.errors import RastflowError
    from rastflow.recording import McapRecorder

    compiled0 = compile_seconds()
    model = load_model(diagram, overrides, scenario, quiet=quiet)
    options = RunOptions.from_model(model, t_end=quantity(t_end, "s", "--t-end"),
                                    solver=solver, dt=quantity(dt, "s", "--dt"), seed=seed,
                                    backend=backend)
    from rastflow.solvers.settings import check_settings

    problems = check_settings(options.__dict__, grid=False)
    if problems:   # the diagram's own settings passed at load: the command line's did not
        fail(f"error: rastflow run: {problems[0][1]}", EXIT_USAGE)
    from rastflow.engine.runner import fixed_steps
    from rastflow.solvers.settings import FIXED_STEP

    if dt is not None and fixed_steps(options) is None:
        fail(f"error: rastflow run: --dt is the step of a fixed-step solver "
             f"({', '.join(FIXED_STEP)}); `{options.solver}` chooses its own steps from "
             f"rtol and atol (--set simulation.rtol=...), so --dt would be ignored",
             EXIT_USAGE)
    _check_grid(model, options)
    output = output or f"{model.name}.mcap"
    recorder = McapRecorder(output)
    bar = progress(quiet or as_json, options.t_end)
    wall0 = time.perf_counter()
    try:
        with _termination_as_interrupt(), compile_notices(quiet or as_json):
            status = run_engine(model, recorder, options,
                                progress=bar.update if bar else None)
    except RastflowError as exc:
        if bar:
            bar.close()
        click.echo(format_error(exc), err=True)
        if recorder.finished:
            click.echo(f"partial results up to the failure are in {output}", err=True)
        raise SystemExit(EXIT_FAILURE) from None
    except KeyboardInterrupt as exc:
        if bar:
            bar.close()
        name = getattr(exc, "signal_name", None)
        where = (f"; results up to then are in {output}" if recorder.finished else
                 "; no file was written")
        click.echo(f"interrupted{f' by {name}' if name else ''}{where}", err=True)
        raise SystemExit(128 + exc.signum if name else EXIT_INTERRUPTED) from None
    if bar:
        bar.close()
    # the run's own wall time, as its status record (and so `inspect`) gives it
    wall = status.wall_s if status.wall_s > 0 else time.perf_counter() - wall0
    summary = _summary(model, options, status, output, wall)
    summary["compile_s"] = {part: round(s - compiled0.get(part, 0.0), 3)
                            for part, s in compile_seconds().items()}
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    elif not quiet:
        click.echo(_summary_text(summary))


def _check_grid(model, options) -> None:
    """A fixed-step run's sample and log grid, before any file is written (the run would
    stop there at once): a located error naming the block, else the log period."""
    from rastflow.engine.runner import fixed_steps
    from rastflow.model.checks import check_fixed_step
    from rastflow.solvers.settings import log_period_ns

    if fixed_steps(options) is None:
        return
    dt_ns = round(options.dt * 1e9)
    check_fixed_step(model, dt_ns, log_period_ns(options.log_rate, dt_ns))


@contextlib.contextmanager
def _termination_as_interrupt():
    """SIGTERM and SIGHUP end a run as Ctrl-C does (a finished file, status interrupted,
    naming the signal), for the run's duration; the previous handlers come back after."""
    from rastflow.errors import Interrupted

    def handler(signum, _frame):
        raise Interrupted(signum)

    wanted = [getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n)]
    try:
        previous = {s: signal.signal(s, handler) for s in wanted}
    except ValueError:          # not the main thread: leave the handlers alone
        previous = {}
    try:
        yield
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


def _resolved_backend(options, model) -> str:
    from rastflow.engine.evaluator import resolve_backend
    from rastflow.engine.runner import fixed_steps

    return resolve_backend(model, options.backend, fixed_steps(options))


def _summary(model, options, status, output, wall) -> dict[str, Any]:
    from rastflow.engine.runner import FIXED_STEP
    from rastflow.solvers import get_solver

    stats = status.stats
    return {
        "diagram": model.path,
        "name": model.name,
        "output": output,
        "status": status.state,
        "t_end": options.t_end,
        # where the run ended: t_end, or earlier at a terminal event (a touchdown)
        "t_stop": status.t_stop,
        "stopped_by": status.reason or None,
        "solver": options.solver,
        "fixed_step": not get_solver(options.solver).adaptive or options.solver in FIXED_STEP,
        "dt": options.dt,
        "rtol": options.rtol,
        "backend": _resolved_backend(options, model),
        "seed": options.seed,
        "wall_s": round(wall, 4),
        "real_time_factor": (status.t_stop / wall) if wall > 0 else None,
        "blocks": len(model.blocks),
        "states": model.n_states,
        "stats": stats,
    }


def _summary_text(s: dict[str, Any]) -> str:
    st = s["stats"]
    rtf = s["real_time_factor"]
    speed = f"{rtf:.3g}x real time" if rtf else "instant"
    step = (f"dt = {s['dt']:g} s" if s.get("fixed_step") else f"rtol = {s['rtol']:g}")
    stopped = (f" ({s['stopped_by']}, before t_end = {s['t_end']:g} s)"
               if s.get("stopped_by") else "")
    return (f"Simulated {s['t_stop']:g} s of `{s['name']}`{stopped} ({s['blocks']} blocks, "
            f"{s['states']} states) with {s['solver']} ({step}, {s['backend']} backend) in "
            f"{s['wall_s']:.3g} s wall ({speed}): {st.get('steps', 0)} steps, "
            f"{_rejected(s['solver'], st)}, {st.get('rhs_evals', 0)} RHS evaluations, "
            f"{st.get('jac_evals', 0)} Jacobians, {st.get('events', 0)} events"
            + (f", {st['newton_substeps']} Newton recovery sub-steps"
               if st.get("newton_substeps") else "")
            + f". Signals written to {s['output']}." + _compiled_text(s.get("compile_s")))


def _compiled_text(seconds: dict[str, float] | None) -> str:
    """What numba compiled during the command (nothing when its cache had it all)."""
    if not seconds or sum(seconds.values()) < 0.05:
        return ""
    parts = ([f"the model's functions in {seconds['model']:.1f} s"]
             if seconds["model"] >= 0.05 else [])
    if seconds["loops"] >= 0.05:
        parts.append(f"the solver loops in {seconds['loops']:.1f} s (once per installation "
                     f"and solver" + (", in a second process at the same time"
                                      if seconds.get("aside") else "") + ")")
    if seconds.get("aside"):
        return (" numba compiled " + " and ".join(parts) + "; the wall time above includes "
                "the wait, and " + ("both are" if len(parts) > 1 else "it is")
                + " cached for the next run.")
    return (" numba compiled " + " and ".join(parts) + ", included in the wall time above "
            "and cached for the next run.")


def _rejected(solver: str, stats: dict[str, Any]) -> str:
    """scipy's solvers do not report their rejected steps: say so rather than print 0."""
    if solver in ("lsoda", "bdf", "radau", "rk45"):
        return "rejected steps not reported by scipy"
    return f"{stats.get('rejected', 0)} rejected"
