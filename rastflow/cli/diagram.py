"""The commands that read a diagram or the block library: ``check`` (with the model
description it prints), ``params``, ``graph``, ``blocks`` and ``schema``."""

from __future__ import annotations

import json
import os
from typing import Any

import click

from rastflow.cli.common import EXIT_USAGE, common_run_options, fail, handles_errors, load_model


@click.command()
@click.argument("diagram", type=click.Path(exists=True, dir_okay=False))
@common_run_options
@click.option("--json", "as_json", is_flag=True, help="Print the model description as JSON.")
@click.option("--show-code", is_flag=True, help="Print the generated model code and exit.")
@click.option("--backend", type=click.Choice(["python", "numba"]), default="python",
              show_default=True, help="Dialect of the code --show-code prints.")
@handles_errors
def check(diagram, overrides, scenario, as_json, show_code, backend):
    """Load and compile DIAGRAM; list blocks, states, rates and where each block runs."""

    model = load_model(diagram, overrides, scenario)
    if show_code:
        from rastflow.codegen.generate import generate

        click.echo(generate(model, backend).source)
        return
    info = _describe_model(model)
    if as_json:
        click.echo(json.dumps(info, indent=2))
        return
    n_discrete = sum(len(b["discrete_states"]) for b in info["blocks"])
    n_modes = sum(len(b["modes"]) for b in info["blocks"])
    click.echo(f"{model.path}: `{model.name}` is valid: {len(model.blocks)} blocks, "
               f"{model.n_states} continuous states, {n_discrete} discrete states"
               + (f", {n_modes} event modes" if n_modes else "")
               + f", {len(model.rates)} discrete rate(s).")
    click.echo("")
    wb = max([len("block"), *(len(b["path"]) for b in info["blocks"])])
    wt = max([len("type"), *(len(b["type"]) for b in info["blocks"])])
    wr = max([len("rate"), *(len(b["rate"]) for b in info["blocks"])])
    click.echo(f"{'order':>5}  {'block':<{wb}}  {'type':<{wt}}  {'rate':<{wr}}  "
               f"states / feedthrough")
    for i, b in enumerate(info["blocks"]):
        states = ", ".join(b["states"] + [f"{d} (discrete)" for d in b["discrete_states"]]
                           + [f"{m} (event mode)" for m in b["modes"]])
        from rastflow.model.catalogue import feedthrough_text

        ft = feedthrough_text(b["feedthrough_per_output"])
        ft = "-" if ft == "none" else ft
        click.echo(f"{i:>5}  {b['path']:<{wb}}  {b['type']:<{wt}}  {b['rate']:<{wr}}  "
                   f"{states or '-'} / {ft}")
    if model.output_order:          # a block's outputs computed at more than one place
        click.echo("")
        click.echo("output calls in order: " + "; ".join(info["output_calls"]))
    loose = info["unresolved_units"]
    if loose:
        click.echo("")
        shown = ", ".join(loose[:8]) + (f" and {len(loose) - 8} more" if len(loose) > 8
                                        else "")
        click.echo(f"units: {len(loose)} wire{'s' if len(loose) != 1 else ''} without a "
                   f"unit (no declaration or unit rule reaches them; not unit-checked): "
                   f"{shown}")
    where = info["execution"]
    click.echo("")
    click.echo(f"execution: backend {where['asked']} -> " + (
        where["summary"] if where["summary"].startswith(where["backend"] + " (") else
        f"{where['backend']}; {where['summary']}"))
    if model.rates:
        click.echo("")
        click.echo("rates:")
        for r in info["rates"]:
            click.echo(f"  every {r['period_s']:g} s (offset {r['offset_s']:g} s): "
                       f"{', '.join(r['blocks'])}")
    sim = info["simulation"]
    click.echo("")
    click.echo("simulation: " + ", ".join(_setting(k, v, sim) for k, v in sim.items()
                                          if v is not None))
    if info["tolerances"]:
        groups: dict[float, list[str]] = {}
        for name, value in info["tolerances"].items():
            groups.setdefault(value, []).append(name)
        click.echo("absolute tolerance per state (variable-step runs): " + "; ".join(
            f"{value:g} for {', '.join(f'`{n}`' for n in names[:4])}"
            + (f" and {len(names) - 4} more" if len(names) > 4 else "")
            for value, names in sorted(groups.items())))
    st = info["stiffness"]
    if st.get("n_states"):
        click.echo("")
        if "lambda_max" in st and st["lambda_max"] > 0:
            click.echo(f"stiffness at t0: |lambda| from {st['lambda_min']:.3g} to "
                       f"{st['lambda_max']:.3g} 1/s (spread {st['spread']:.3g}); fastest "
                       f"mode in {', '.join(f'`{n}`' for n in st['fastest_states'])}")
        click.echo(f"suggestion: {st['suggestion']}")


@click.command()
@click.argument("diagram", type=click.Path(exists=True, dir_okay=False))
@common_run_options
@click.option("--written", is_flag=True,
              help="Block parameters only where a file (or --set) writes them.")
@click.option("--json", "as_json", is_flag=True, help="Every row and field as JSON.")
@handles_errors
def params(diagram, overrides, scenario, written, as_json):
    """List every name --set takes: diagram parameters, block.param, simulation.key.

    Each with its value as written and in SI, its unit, its source/chosen/calibrated note,
    where it is written, and which block parameters and initial states a diagram parameter
    feeds.
    """
    from rastflow.views.params import parameter_rows, parameter_text

    model = load_model(diagram, overrides, scenario)
    rows = parameter_rows(model)
    if as_json:
        click.echo(json.dumps(rows, indent=2, default=str))
        return
    click.echo(parameter_text(model, rows, written_only=written))


def _execution(model) -> dict[str, Any]:
    """Which backend ``auto`` picks and which blocks run compiled vs in Python."""
    from rastflow.codegen.generate import generate
    from rastflow.codegen.jit import numba_available

    code = generate(model, "numba")
    backend = "numba" if numba_available() and code.jittable else "python"
    continuous = [b.path for b in model.blocks if not b.discrete]
    discrete = [b.path for b in model.blocks if b.discrete]
    if backend == "numba":
        from rastflow.solvers.settings import FIXED_STEP

        solver = str(model.simulation.get("solver") or "")
        compiled_loop = solver in ("dopri5", "rosenbrock", "ros34pw2")
        events = [b.path for b in model.blocks if b.crossings is not None]
        if solver in FIXED_STEP:
            loops = (f"right-hand side compiled; the fixed-step {solver} loop compiled "
                     + ("only without events: with this diagram's events it steps from Python"
                        if events else "between major times (sample hits, log ticks)"))
        elif compiled_loop:
            loops = (f"right-hand side and the {solver} loop compiled"
                     + (f"; zero-crossing events ({', '.join(events[:4])}"
                        f"{' ...' if len(events) > 4 else ''}) located and applied inside "
                        f"the loop where the resets compile, else in Python" if events else ""))
        else:
            loops = f"right-hand side compiled, called from scipy's {solver} loop"
        noisy = [b.path for b in model.blocks if b.discrete and b.block.noise]
        if not discrete:
            where = ""
        elif compiled_loop:
            where = (f"; {len(discrete)} discrete blocks run inside the compiled {solver} loop "
                     f"if their kernels compile with numba (checked when a run starts"
                     + (f"; noisy ones, {', '.join(noisy)}, from buffered seeded streams"
                        if noisy else "") + f"), else in Python at their sample hits: "
                     f"{', '.join(discrete)}")
        else:
            where = (f"; {len(discrete)} discrete blocks run in Python at their sample hits: "
                     f"{', '.join(discrete)}")
        summary = f"{len(continuous)} continuous blocks in compiled code ({loops}){where}"
    else:
        why = "numba is not installed" if not numba_available() else "; ".join(code.reasons)
        summary = (f"generated Python code for all {len(model.blocks)} blocks ({why})")
    # what a run picks: auto may keep a run this small on python (or RASTFLOW_BACKEND may
    # pin it); the text above is then what --backend numba compiles
    from rastflow.engine.evaluator import resolve_backend
    from rastflow.engine.runner import RunOptions, fixed_steps

    options = RunOptions.from_model(model)
    picked = resolve_backend(model, options.backend, fixed_steps(options))
    asked = options.backend
    if picked != backend and backend == "numba":
        why = ("RASTFLOW_BACKEND pins it" if os.environ.get("RASTFLOW_BACKEND") == picked
               else "too small a run to gain from compiling")
        summary = f"{picked} ({why}); with --backend numba: {summary}"
    backend = picked
    return {"backend": backend, "asked": asked,
            "compiled": continuous if backend == "numba" else [],
            "python": discrete if backend == "numba" else [b.path for b in model.blocks],
            "summary": summary}


def _tolerances(model) -> dict[str, float]:
    """Each continuous state's absolute tolerance in a variable-step run (its block's
    declared scale times the diagram's atol over the reference, or the diagram's atol)."""
    from rastflow.analysis.equivalent import state_names
    from rastflow.engine.stepping import state_tolerances

    atol = float(model.simulation.get("atol", 1e-9))
    values = state_tolerances(model, atol)
    names = state_names(model)[:model.n_states]
    return {name: float(v) for name, v in zip(names, values, strict=False)}


def _describe_model(model) -> dict[str, Any]:
    from rastflow.block import output_reads
    from rastflow.model.catalogue import feedthrough_union

    blocks = []
    for blk in model.blocks:
        rate = "continuous" if blk.period_ns is None else f"{blk.period_ns / 1e9:g} s"
        blocks.append({
            "path": blk.path, "type": blk.type_name, "rate": rate,
            "states": [s.name for s in blk.block.states],
            "discrete_states": [s.name for s in blk.block.discrete_states],
            "modes": [s.name for s in blk.block.modes],
            "feedthrough": feedthrough_union(blk.block),
            "feedthrough_per_output": {o: list(r)
                                       for o, r in output_reads(blk.block).items()},
            "inputs": [p.name for p in blk.block.inputs],
            "outputs": [p.name for p in blk.block.outputs],
        })
    rates = [{"period_s": r.period_ns / 1e9, "offset_s": r.offset_ns / 1e9,
              "blocks": [model.blocks[i].path for i in r.blocks]} for r in model.rates]
    from rastflow.analysis.stiffness import stiffness_report

    return {"execution": _execution(model), "diagram": model.path, "name": model.name,
            "hash": model.diagram_hash,
            "blocks": blocks, "rates": rates, "n_states": model.n_states,
            # each output-kernel call in execution order: block.outputs it computes
            "output_calls": [f"{c.path}." + ",".join(
                p.name for p, slot in zip(c.block.outputs, model.blocks[c.bi].output_slots,
                                          strict=True) if slot in c.output_slots)
                for c in model.output_calls()],
            "simulation": {k: v for k, v in model.simulation.items()},
            "tolerances": _tolerances(model),
            "unresolved_units": list(model.unresolved_units),
            "stiffness": stiffness_report(model)}


@click.command()
@click.argument("diagram", type=click.Path(exists=True, dir_okay=False))
@click.option("-o", "--output", type=click.Path(dir_okay=False),
              help="File to write: .dot/.gv (DOT text, needs nothing), .svg, .png or .pdf "
                   "(need Graphviz's `dot`). Default: DOT text on stdout.")
@common_run_options
@click.option("-q", "--quiet", is_flag=True, help="Print nothing on success.")
@click.option("--json", "as_json", is_flag=True,
              help="Print blocks, wires, feedback wires and subsystems as JSON.")
@handles_errors
def graph(diagram, output, overrides, scenario, quiet, as_json):
    """Draw DIAGRAM's blocks and wires (subsystems as clusters, feedback wires dashed)."""
    from rastflow.views.graph import describe_graph, diagram_dot, output_format, write_graph

    if output is not None:
        try:
            output_format(output)
        except ValueError as exc:
            raise click.BadParameter(str(exc), param_hint="'-o'") from None
    model = load_model(diagram, overrides, scenario, quiet=quiet)
    if output is None:
        if as_json:
            click.echo(json.dumps(describe_graph(model), indent=2))
        else:
            click.echo(diagram_dot(model), nl=False)
        return
    summary = write_graph(model, output)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
    elif not quiet:
        click.echo(f"wrote {output} ({summary['blocks']} blocks, {summary['wires']} wires, "
                   f"{len(summary['feedback'])} feedback)")


@click.command()
@click.argument("type_name", required=False)
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@handles_errors
def blocks(type_name, as_json):
    """The block catalogue, or the full description of one block TYPE.

    TYPE is a registered name, package.module:Class, or file.py:Class (a block file, read
    relative to the current folder).
    """
    from rastflow.model import catalogue

    if type_name is None:
        if as_json:
            from rastflow.registry import block_types

            click.echo(json.dumps({t: catalogue.describe_block(t) for t in block_types()},
                                  indent=2, default=str))
        else:
            click.echo(catalogue.format_catalogue())
        return
    from rastflow.errors import RegistryError

    try:
        text = (json.dumps(catalogue.describe_block(type_name), indent=2, default=str)
                if as_json else catalogue.format_block(type_name))
    except RegistryError as exc:      # a name the user typed: a usage error, as click's own
        fail(f"error: rastflow blocks: {exc}", EXIT_USAGE)
    click.echo(text)


@click.command()
@click.option("--kind", type=click.Choice(["diagram", "params", "scenario", "sweep"]),
              default="diagram", show_default=True, help="Which file format.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write to a file.")
@handles_errors
def schema(kind, output):
    """Print the JSON Schema of the diagram format (for editors)."""
    from rastflow.model import schema as schema_mod

    if kind == "sweep":
        from rastflow.runs.sweep_schema import sweep_schema as fn
    else:
        fn = {"diagram": schema_mod.diagram_schema, "params": schema_mod.params_file_schema,
              "scenario": schema_mod.scenario_schema}[kind]
    text = json.dumps(fn(), indent=2)
    if output:
        with open(output, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    else:
        click.echo(text)


def _setting(key: str, value, sim: dict) -> str:
    from rastflow.solvers.settings import FIXED_STEP, SETTING_UNITS

    unit = SETTING_UNITS.get(key)
    text = f"{key} = {value:g} {unit}" if unit and isinstance(value, int | float) else \
        f"{key} = {value}"
    if key == "dt" and sim.get("solver") not in (None, *FIXED_STEP):
        text += " (fixed-step solvers only)"
    return text
