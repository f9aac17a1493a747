"""The ``rastflow`` command line: argv -> the library calls; the only place that prints.

Exit codes: 0 ok, 1 simulation failure, 2 usage error, 3 invalid diagram, 130 interrupted.
Errors print as ``file:line:col: error: message`` without a traceback (``--debug`` shows it).
Heavy modules are imported inside the commands, so ``rastflow --help`` answers at once.
This module holds only the ``rastflow`` group; the commands live in one module per command
group (``run``, ``diagram``, ``runfiles``, ``ra``, ``sweep``, ``analysis``, sharing
``common``). A new command goes
into the module of its group (or a new one) as a plain ``@click.command()`` and is added to
``main`` below with ``main.add_command``.
"""

from __future__ import annotations

import os
import sys

import click

from rastflow.cli.analysis import linearize
from rastflow.cli.common import EXIT_USAGE, one_line
from rastflow.cli.diagram import blocks, check, graph, params, schema
from rastflow.cli.ra import compare, report
from rastflow.cli.run import run
from rastflow.cli.runfiles import export, inspect_run, plot, recover, replay
from rastflow.cli.sweep import sweep


class _UsageLine(click.ClickException):
    """A usage error as one line (click's own prints the usage block and a hint too)."""

    exit_code = EXIT_USAGE

    def show(self, file=None) -> None:
        click.echo(one_line(f"error: {self.format_message()}"), err=True)


class _Main(click.Group):
    def invoke(self, ctx):
        given = list(ctx.args)       # the sub-command's arguments, before they are parsed
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:
            where = exc.ctx.command_path if exc.ctx is not None else ctx.command_path
            message = exc.format_message()
            if "unexpected extra argument" in message and "--set" in given:
                # `--set tau=20 ms`: the shell split the value at its space
                message += ('; a --set value with a space must be quoted, e.g. '
                            '--set "tau=20 ms"')
            raise _UsageLine(f"{where}: {message} (see `{where} --help`)") from None


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--debug", is_flag=True, help="Show tracebacks for errors.")
@click.version_option(package_name="rastflow")
def main(debug: bool) -> None:
    """rastflow: block-diagram simulation of hydraulic winch control.

    Diagrams are YAML files (see docs/diagram-format.md); runs are logged to MCAP files
    that Foxglove opens.
    """


main.add_command(blocks)
main.add_command(check)
main.add_command(compare)
main.add_command(export)
main.add_command(graph)
main.add_command(inspect_run)
main.add_command(linearize)
main.add_command(params)
main.add_command(plot)
main.add_command(recover)
main.add_command(replay)
main.add_command(report)
main.add_command(run)
main.add_command(schema)
main.add_command(sweep)


def entry() -> None:  # pragma: no cover - console script shim
    main(prog_name=os.path.basename(sys.argv[0]) or "rastflow")


if __name__ == "__main__":  # pragma: no cover
    main()
