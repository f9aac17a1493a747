"""The ``linearize`` command: a diagram -> its linear model at an operating point: poles,
modes, margins of an opened loop, Bode plot and a root locus over one parameter.

Exit codes: 0 ok, 1 no operating point (or a linear model that cannot be formed),
2 a usage error, 3 an invalid diagram.
"""

from __future__ import annotations

import json

import click

from rastflow.cli.common import (
    EXIT_USAGE,
    common_run_options,
    fail,
    handles_errors,
    load_model,
    quantity,
    scenario_path,
)


@click.command()
@click.argument("diagram", type=click.Path(exists=True, dir_okay=False))
@click.option("--in", "inputs", multiple=True, metavar="PORT",
              help="A block input port to perturb (block.port; repeatable).")
@click.option("--out", "outputs", multiple=True, metavar="SIGNAL",
              help="A signal to observe (block.port or an alias; repeatable).")
@click.option("--open-at", metavar="PORT",
              help="Cut the loop at this input port: the input replaces its driver, the "
                   "driver's signal is the output, margins are those of L = -G.")
@click.option("--at", "at", type=click.Choice(["steady", "initial"]), default="steady",
              show_default=True, help="The operating point: the steady state or the "
                                      "diagram's initial state.")
@click.option("--time", "t_frozen", metavar="T", default=None,
              help="Freeze the inputs at time T (e.g. '3.8 s'): the operating point is the "
                   "rest under the inputs held there.")
@click.option("--pin", multiple=True, metavar="STATE",
              help="A state with no equilibrium, held at its initial value (repeatable; "
                   "default: the diagram's simulation.pin).")
@click.option("--sweep", "sweep", metavar="PARAM=A:B:N",
              help="Root locus: the closed loop's poles at N values of PARAM from A to B "
                   "(units allowed, e.g. k_a=0:1.5:16 or k_f=1e5:4e5:7 N/m).")
@click.option("-o", "--output", "out", type=click.Path(file_okay=False), default=None,
              help="Folder for linear.json, summary.md, bode.png, root_locus.png.")
@click.option("--json", "as_json", is_flag=True, help="Print the JSON document.")
@common_run_options
@handles_errors
def linearize(diagram, inputs, outputs, open_at, at, t_frozen, pin, sweep, out, as_json,
              overrides, scenario):
    """Linearize DIAGRAM at an operating point and report poles, modes and margins."""
    from rastflow.analysis.linear import linearize as linear_model
    from rastflow.api import load
    from rastflow.views import linear as view

    scen = scenario_path(diagram, scenario)
    t = quantity(t_frozen, "s", "--time") or 0.0
    pins = tuple(pin) if pin else None
    swept = None
    if sweep:
        try:
            swept = view.parse_sweep(sweep)
        except ValueError as exc:
            fail(f"error: {exc}", EXIT_USAGE)

    seen: set[str] = set()

    def model_for(extra=(), closed=False):
        # the notes of the user's own --set (a root locus's values are SI numbers)
        model = (load_model(diagram, overrides, scenario, seen=seen) if not extra else
                 load(diagram, tuple(overrides) + tuple(extra), scen))
        if closed:   # the root locus: the closed loop's poles
            return linear_model(model, at=at, t=t, pin=pins)
        return linear_model(model, inputs=inputs, outputs=outputs, open_at=open_at,
                            at=at, t=t, pin=pins)

    sys = model_for()
    info = view.analyse(sys, opened=bool(open_at), name=sys.name)
    if swept is not None:
        param, values = swept
        info["root_locus"] = view.root_locus(param, values,
                                             lambda v: model_for([f"{param}={v}"], closed=True))
    if as_json:
        click.echo(json.dumps(info, indent=2))
    else:
        click.echo("\n".join(view.summary_lines(info)))
    if out:
        written = view.write_outputs(out, info, sys, opened=bool(open_at))
        if not as_json:
            click.echo("")
            click.echo("wrote " + ", ".join(written))
