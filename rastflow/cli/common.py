"""What more than one command group of the ``rastflow`` CLI shares.

The exit codes, :func:`handles_errors` (rastflow errors as one-line messages and exit
codes) with :func:`fail` and :func:`format_error`, ``--scenario`` lookup
(:func:`scenario_path`), unit-aware option values (:func:`quantity`), the option sets
:func:`common_run_options` (diagram commands) and :func:`batch_options` (``report`` and
``compare``), the terminal progress bar (:func:`progress`, :func:`with_progress`), reading
a run file with one-line errors (:func:`read_run`) and number formatting (:func:`num`).
It holds no command; at top level it imports only click and the standard library.
"""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from typing import Any

import click

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_DIAGRAM, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_DIFFERENT = 4


def fail(message: str, code: int) -> None:
    click.echo(one_line(message), err=True)
    raise SystemExit(code)


def format_error(exc: Exception) -> str:
    """The one line an error prints: located where it has a place; control characters and
    line separators that came from the input (a NEL in a --set, a newline in a name) shown
    escaped, so the message stays one line and prints nothing the terminal would act on."""
    from rastflow.errors import RastflowError

    if isinstance(exc, RastflowError):
        if exc.loc is not None:
            return one_line(f"{exc.loc}: error: {exc.message}")
        return one_line(f"error: {exc.message}")
    return one_line(f"error: {type(exc).__name__}: {exc}")


def one_line(text: str) -> str:
    """``text`` with every control, line- or paragraph-separator character escaped."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() or c == " " else
                   c.encode("unicode_escape", "backslashreplace").decode("ascii")
                   for c in text)


def handles_errors(fn):
    """Turn rastflow errors into one-line messages and exit codes."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from rastflow.errors import DiagramError, RastflowError

        debug = click.get_current_context().find_root().params.get("debug", False)

        def traceback_if_debug() -> None:
            # --debug: the traceback first, then the same line and exit code as without
            if debug:
                import traceback

                traceback.print_exc()

        try:
            return fn(*args, **kwargs)
        except KeyboardInterrupt:
            if debug:
                raise
            fail("interrupted", EXIT_INTERRUPTED)
        except DiagramError as exc:
            traceback_if_debug()
            fail(format_error(exc), getattr(exc, "exit_code", EXIT_DIAGRAM))
        except RastflowError as exc:
            traceback_if_debug()
            # 1, or the error's own code (2: an output named that cannot be written)
            fail(format_error(exc), getattr(exc, "exit_code", EXIT_FAILURE))
        except BrokenPipeError:
            # the reader went away (`rastflow check d.yaml | head -1`): it had what it
            # wanted; end as a process killed by SIGPIPE would, with no message
            import os
            import sys

            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            sys.exit(141)
        except OSError as exc:
            traceback_if_debug()
            where = f"{exc.filename}: " if exc.filename else ""
            fail(f"error: {where}{exc.strerror or exc}", EXIT_FAILURE)

    return wrapper


def load_model(diagram: str, overrides, scenario: str | None, quiet: bool = False,
               seen: set[str] | None = None):
    """``rastflow.api.load`` of a command's diagram (``scenario`` as the user wrote it),
    printing the load's notes on the overrides (a bare number over a value the diagram writes
    in lbf) on stderr unless ``quiet``; ``seen`` keeps a note from printing twice."""
    from rastflow.api import load

    model = load(diagram, overrides, scenario_path(diagram, scenario))
    for note in model.spec.notes:
        if not quiet and (seen is None or note not in seen):
            click.echo(f"note: {note}", err=True)
        if seen is not None:
            seen.add(note)
    return model


def scenario_path(diagram: str, scenario: str | None) -> str | None:
    """``--scenario``: a file, or a name in ``scenarios/`` beside the diagram."""
    if scenario is None or os.path.isfile(scenario):
        return scenario
    named = os.path.join(os.path.dirname(os.path.abspath(diagram)), "scenarios",
                         scenario if scenario.endswith((".yaml", ".yml")) else scenario + ".yaml")
    bare = os.sep not in scenario and "/" not in scenario
    if bare and os.path.isfile(named):
        return os.path.relpath(named)
    # a path is looked up as given; a bare name also in scenarios/ beside the diagram
    folder = os.path.dirname(named) if bare else os.path.dirname(scenario) or "."
    wanted = os.path.basename(named) if bare else os.path.basename(scenario)
    try:
        present = [f for f in os.listdir(folder) if f.endswith((".yaml", ".yml"))]
    except OSError:
        present = []
    import difflib

    near = difflib.get_close_matches(wanted, present, n=1)
    hint = f"; did you mean {os.path.join(os.path.relpath(folder), near[0])}?" if near else ""
    also = f" (nor {os.path.relpath(named)})" if bare else ""
    raise click.BadParameter(f"no scenario file {scenario!r}{also}{hint}",
                             param_hint="'--scenario'")


def quantity(value: str | None, unit: str, what: str) -> float | None:
    if value is None:
        return None
    from rastflow.errors import UnitError
    from rastflow.units import to_si

    try:
        return to_si(value, unit, what=what)
    except UnitError as exc:
        raise click.BadParameter(exc.message) from None


def common_run_options(fn):
    options = [
        click.option("--set", "overrides", multiple=True, metavar="NAME=VALUE",
                     help="Override a diagram parameter, block.param, sub.block.param or "
                          "simulation.key (repeatable)."),
        click.option("--scenario", metavar="FILE|NAME",
                     help="Scenario YAML file (set:, simulation:, metric:), or the name of "
                          "one in scenarios/ beside the diagram (e.g. bounce, table1_850)."),
    ]
    for opt in reversed(options):
        fn = opt(fn)
    return fn


class _Bar:
    def __init__(self, t_end: float):
        from tqdm import tqdm

        self.t_end = t_end
        self.bar = tqdm(total=1000, unit="‰", delay=1.0, file=sys.stderr, leave=False,
                        bar_format="{l_bar}{bar}| {elapsed}<{remaining}",
                        desc=f"simulating {t_end:g} s")

    def update(self, fraction: float) -> None:
        target = min(1000, int(fraction * 1000))
        if target > self.bar.n:
            self.bar.update(target - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def on_terminal() -> bool:
    """Whether stderr is a terminal (a person watching): progress bars and notices."""
    return sys.stderr.isatty()


def progress(silent: bool, t_end: float) -> _Bar | None:
    if silent or not on_terminal():
        return None
    return _Bar(t_end)


#: what a run on a terminal says when numba starts compiling (the first run of a diagram
#: structure, or of a solver on a new installation: seconds to a minute of silence)
COMPILE_NOTICES = {
    "model": "numba is compiling this diagram's functions (a diagram structure its cache "
             "does not hold yet); what compiles is cached for the next run",
    "loops": "numba is compiling the solver's loop: the first run of this solver on an "
             "installation does, once; it is cached for every later run",
    "workers": "numba is compiling this diagram's functions in the worker processes (a "
               "diagram structure its cache does not hold yet): the first runs wait for "
               "it; what compiles is cached for the next sweep",
}


@contextlib.contextmanager
def compile_notices(silent: bool):
    """For a ``with`` block on a terminal (unless ``silent``): a line on stderr as numba
    starts compiling each part (see :data:`COMPILE_NOTICES`), once per part."""
    if silent or not on_terminal():
        yield
        return
    from rastflow.codegen.jit import on_compiling

    said: set[str] = set()

    def say(part: str) -> None:
        if part not in said and part in COMPILE_NOTICES:
            said.add(part)
            text = f"note: {COMPILE_NOTICES[part]}"
            bars = sys.modules.get("tqdm")
            if bars is not None:        # above a progress bar that shows, not through it
                bars.tqdm.write(text, file=sys.stderr)
            else:
                click.echo(text, err=True)

    remove = on_compiling(say)
    try:
        yield
    finally:
        remove()


def with_progress(label: str, silent: bool, job):
    """``job(on_progress)`` under a progress bar (on a terminal, unless ``silent``); a
    :class:`ReportError` (cannot start) is a one-line usage error."""
    from rastflow.ra.report import ReportError

    bar = progress(silent, 1.0)
    if bar:
        bar.bar.set_description(label)
    try:
        return job(bar.update if bar else None)
    except ReportError as exc:
        fail(f"error: {exc.message}", EXIT_USAGE)
    finally:
        if bar:
            bar.close()


def check_executor_options(command: str, jobs, dask) -> None:
    """``--jobs`` and ``--dask`` of a many-run command: not both, and a valid address (a
    usage error, exit 2, naming ``command``)."""
    if jobs is not None and dask is not None:
        fail(f"error: rastflow {command}: give --jobs or --dask, not both", EXIT_USAGE)
    if dask is not None:
        from rastflow.errors import RastflowError
        from rastflow.runs.executors import parse_dask_address

        try:
            parse_dask_address(dask)
        except RastflowError as exc:
            fail(f"error: rastflow {command}: {exc.message}", EXIT_USAGE)


def batch_options(json_name: str):
    """The options `report` and `compare` share: --set, --jobs, --all-signals, -q, --json."""
    options = [
        click.option("--set", "overrides", multiple=True, metavar="NAME=VALUE",
                     help="Override a parameter or simulation setting in every run "
                          "(repeatable)."),
        click.option("--jobs", type=click.IntRange(min=1),
                     help="Worker processes (default: one per run, at most one per core)."),
        click.option("--all-signals", is_flag=True,
                     help="Log every signal to the MCAPs (default: the signal aliases, at "
                          "2 kHz)."),
        click.option("-q", "--quiet", is_flag=True, help="Print only errors."),
        click.option("--json", "as_json", is_flag=True, help=f"Print {json_name} to stdout."),
    ]

    def decorate(fn):
        for opt in reversed(options):
            fn = opt(fn)
        return fn

    return decorate


def _unreadable(path: str, exc: Exception) -> None:
    from mcap.exceptions import InvalidMagic

    if isinstance(exc, InvalidMagic):
        hint = (" (a diagram? `rastflow run` it, or `rastflow check` it)"
                if path.endswith((".yaml", ".yml")) else "")
        fail(f"{path}: error: not an MCAP file: it does not start with the MCAP magic "
             f"bytes{hint}", EXIT_FAILURE)
    detail = str(exc) or type(exc).__name__
    fail(f"{path}: error: not a readable rastflow run file ({detail})", EXIT_FAILURE)


def read_run(fn, path: str, *args, **kwargs):
    """Call ``fn(path, ...)``; a corrupt or foreign file is a one-line error, exit 1."""
    import struct

    from mcap.exceptions import McapError

    try:
        return fn(path, *args, **kwargs)
    except (ValueError, EOFError, struct.error, McapError) as exc:
        if click.get_current_context().find_root().params.get("debug", False):
            raise
        _unreadable(path, exc)


def num(value: Any) -> str:
    return "-" if value is None else f"{value:.6g}"
