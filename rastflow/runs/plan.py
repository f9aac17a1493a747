"""How a sweep's rows become runs: the base model, the fast path and its check, the keys.

:func:`plan_sweep` loads and compiles the diagram once (the *base* model) and decides how a
row becomes a model. A row's ``--set`` values go into the base model's parameter slots
(``with_params``: no reload, no recompile) only when that is checked to be exact: for row 0
and, per axis, the first row whose value differs from row 0's, the model so made must equal
the model ``rastflow run DIAGRAM --set ...`` compiles, structure key, slots, initial states,
rates, settings and declared parameters alike. Otherwise (an axis that shapes the diagram,
a ``simulation.*`` axis) every run reloads the diagram with its overrides, as ``rastflow
run`` does. :func:`input_hash` and :func:`run_key` key the finished runs for resume.
"""

from __future__ import annotations

import hashlib
import os
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rastflow.errors import DiagramError, Location, RastflowError
from rastflow.runs.table import MCAP_DIR


@dataclass(frozen=True)
class Plan:
    """What every worker needs, shipped once per worker: the base model and how to run."""

    model: Any                                # CompiledModel of diagram + sets + scenario
    diagram: str
    scenario: str | None
    sets: tuple[str, ...]
    fast: bool                                # rows go into the model by with_params
    batch: bool                               # and several rows run in one compiled loop
    signals: tuple[str, ...]                  # what the runs log (metrics + save.signals)
    metrics: tuple[Any, ...]                  # MetricSpec
    save_mcap: str                            # none | failed | all
    mcap_dir: str | None
    backend: str | None = None
    # ``simulation.initial: steady``: ``model`` is compiled but not started, and a fast row
    # is started from its own steady state (``api.start_steady``), solved on ``companion``
    # (the ``steady_set`` model, made in place alike) or on the row's model itself
    steady: bool = False
    companion: Any = None


def _file_hash(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def run_backend(model, backend: str | None) -> str:
    """The backend a run of ``model`` takes, asked for ``backend`` (None: the diagram's,
    else auto, resolved as a run resolves it: installed numba, ``RASTFLOW_BACKEND``, the
    run's size)."""
    from rastflow.engine.evaluator import resolve_backend
    from rastflow.engine.runner import RunOptions, fixed_steps

    options = RunOptions.from_model(model, backend=backend)
    return resolve_backend(model, options.backend, fixed_steps(options))


def input_hash(spec, model, backend: str | None = None) -> str:
    """One hash over what a run's numbers come from: every input file of the diagram, the
    sweep file's content but its ``limits`` (what the table marks, from the runs' values:
    new limits mark finished runs again without running them; its limit tables likewise),
    the rastflow version and ``backend``, the one the runs take (:func:`run_backend`)."""
    import rastflow

    h = hashlib.sha256()
    for name in sorted(model.input_files):
        h.update(name.encode() + b"\0" + _file_hash(model.input_files[name]).encode() + b"\0")
    h.update(b"sweep\0" + _runs_part(spec).encode())
    h.update(b"\0rastflow " + rastflow.__version__.encode())
    if backend is not None:
        # the backends agree to rounding, not bit for bit (and not at all where a run is
        # chaotic: the envelope's far corner): a row made on one is not the other's
        h.update(b"\0backend " + backend.encode())
    return h.hexdigest()


def _runs_part(spec) -> str:
    """A digest of the sweep file's document without ``limits``, as rastflow reads it (its
    own YAML 1.2 loader: ``010`` is 10, ``on`` a string), in document order (the order of
    ``parameters`` decides what each run index is), with each value's type (1, 1.0 and
    "1" differ); comments and layout leave it alone. A node reached twice (an alias) is
    digested once."""
    from rastflow.diagram.yamlio import load_yaml_text

    doc = load_yaml_text(spec.text, spec.path)
    if isinstance(doc, dict):
        doc = {k: v for k, v in doc.items() if k != "limits"}
    memo: dict[int, bytes] = {}

    def digest(value) -> bytes:
        if isinstance(value, dict | list):
            if id(value) in memo:
                return memo[id(value)]
            h = hashlib.sha256(b"{" if isinstance(value, dict) else b"[")
            for item in (value.items() if isinstance(value, dict) else value):
                for part in (item if isinstance(value, dict) else (item,)):
                    h.update(digest(part))
            memo[id(value)] = h.digest()
            return memo[id(value)]
        return hashlib.sha256(repr((type(value).__name__, value)).encode()).digest()

    return digest(doc).hex()


def run_key(inputs: str, index: int) -> str:
    return hashlib.sha256(f"{inputs}:{index}".encode()).hexdigest()[:32]


def row_values(row) -> dict[str, str]:
    return dict(row.written)


def reload_model(diagram: str, sets: Sequence[str], scenario: str | None, row):
    from rastflow.api import load

    return load(diagram, tuple(sets) + tuple(row.overrides()), scenario)


def _compiled(diagram: str, sets: Sequence[str], scenario: str | None, row=None):
    """(model, companion) as ``load`` makes them before a steady start: the diagram with
    the row's overrides, compiled, and its ``steady_set`` model (None without one)."""
    from rastflow.api import steady_companion
    from rastflow.diagram import load_diagram
    from rastflow.model.compile import compile_model

    overrides = tuple(sets) + (tuple(row.overrides()) if row is not None else ())
    model = compile_model(load_diagram(diagram, overrides, scenario))
    return model, steady_companion(model, diagram, overrides, scenario)


def fast_model(plan: Plan, row):
    """The row's model made in place from the plan's: its values set into the slots, then
    (a steady-start diagram) started from the steady state of those values, as a reload
    would start it."""
    from rastflow.engine.batch import with_params

    values = row_values(row)
    model = with_params(plan.model, values)
    if plan.steady:
        from rastflow.api import start_steady

        companion = (with_params(plan.companion, values) if plan.companion is not None
                     else None)
        model = start_steady(model, companion)
    return model


def _same_value(a: Any, b: Any) -> bool:
    import numpy as np

    if isinstance(a, float) and isinstance(b, float):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same_value(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list) and isinstance(b, tuple | list):
        return len(a) == len(b) and all(_same_value(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def same_run(a, b) -> str | None:
    """None if models ``a`` and ``b`` run identically (same structure, the same numbers in
    every slot and initial state), else what differs."""
    from rastflow.codegen.generate import structure_key

    if structure_key(a, "python") != structure_key(b, "python"):
        return "the structure"
    for name in ("x0", "xd0", "env_template", "rates", "breakpoints"):
        if not _same_value(getattr(a, name), getattr(b, name)):
            return f"`{name}`"
    if a.simulation != b.simulation:
        return "the simulation settings"
    pa = {p.name: _param_si(p.value.raw) for p in a.spec.parameters}
    pb = {p.name: _param_si(p.value.raw) for p in b.spec.parameters}
    if not _same_value(pa, pb):
        names = sorted(n for n in pa.keys() | pb.keys() if not _same_value(pa.get(n), pb.get(n)))
        return "the diagram parameters " + ", ".join(f"`{n}`" for n in names[:3])
    return None


def _param_si(raw: Any) -> Any:
    """A declared parameter's value as the metrics read it: SI if it is a quantity."""
    from rastflow.units import WILDCARD, to_si

    try:
        return to_si(raw, WILDCARD)
    except RastflowError:
        return raw


def _check_rows(rows) -> list:
    """Row 0 and, per axis, the first row whose value differs from row 0's: every axis then
    takes two values among the checked rows, so a parameter that with_params would miss
    shows up in at least one of them."""
    if not rows:
        return []
    picked = {0}
    first = row_values(rows[0])
    for name in first:
        for row in rows[1:]:
            if row_values(row)[name] != first[name]:
                picked.add(row.index)
                break
    return [rows[i] for i in sorted(picked)]


def fast_path(spec, model, rows, companion=None) -> tuple[bool, str]:
    """Can rows be applied with ``with_params``? (yes/no, why). ``model`` and ``companion``
    are :func:`_compiled`'s, before any steady start: what a steady start then does is a
    function of those two models alone, so they are what is compared with a reload."""
    from rastflow.engine.batch import with_params

    if any(ax.name.startswith("simulation.") for ax in spec.axes):
        return False, "a `simulation.*` axis changes run settings: every run reloads"
    if not spec.axes:
        # a Monte Carlo over seeds alone: every run is the loaded model, nothing is set
        return True, "the loaded model for every run (the runs differ by their seeds alone)"
    drawing = {b.path for b in model.blocks if b.block.drawn}
    for ax in spec.axes:
        if "." in ax.name and ax.name.rsplit(".", 1)[0].replace(".", "/") in drawing:
            # a block's draw() reads its parameters, which with_params does not change
            return False, (f"every run reloads the diagram: `{ax.name}` is a parameter of a "
                           f"block that draws per run")
    checked, first_error = 0, None
    for row in _check_rows(rows):
        values = row_values(row)
        try:
            fast = with_params(model, values)
            fast_c = with_params(companion, values) if companion is not None else None
        except RastflowError as exc:
            fast, fast_error = None, exc
        try:
            ref, ref_c = _compiled(spec.diagram, spec.sets, spec.scenario, row)
        except RastflowError as exc:
            ref, first_error = None, first_error or (row, exc)
        if ref is None or fast is None:
            if ref is None and fast is None:
                continue            # a bad value both ways: that run fails either way
            why = (f"every run reloads the diagram ({fast_error.message})" if fast is None
                   else f"every run reloads the diagram: run {row.index}'s values fail to "
                        f"load but set in place would run")
            return False, why
        checked += 1
        diff = same_run(fast, ref)
        if diff is None and (fast_c is None) != (ref_c is None):
            diff = "`simulation.steady_set`"
        if diff is None and fast_c is not None:
            diff = same_run(fast_c, ref_c)
            diff = None if diff is None else f"the steady_set model's {diff.strip('`')}"
        if diff is not None:
            return False, (f"every run reloads the diagram: for run {row.index}, setting the "
                           f"parameters in place differs from a reload in {diff}")
    if checked == 0 and first_error is not None:
        # not one of the checked rows loads: a misspelt parameter, not a bad value
        row, exc = first_error
        raise DiagramError(f"run {row.index} ({' '.join(row.overrides())}) does not load: "
                           f"{exc.message}", spec.axes[0].loc or Location(spec.path))
    return True, "parameters set in place (checked against a reload)"


def _batch_ok(model, backend: str | None) -> bool:
    from rastflow.engine.batch import batch_path_reason
    from rastflow.engine.runner import RunOptions

    options = RunOptions.from_model(model, backend=backend)
    if any(b.noise_slots for b in model.blocks):
        return False
    return batch_path_reason(model, options) is None


def _signals(spec, model) -> tuple[str, ...]:
    """What every run logs: the metrics' signals and ``save.signals``, each checked against
    the model here, so a misspelt name is a located error before any run (exit 3)."""
    from rastflow.runs.metrics import metric_signals

    names: list[str] = []
    for m in spec.metrics:
        try:
            wanted = metric_signals(m, model)
        except RastflowError as exc:
            if isinstance(exc, DiagramError):
                raise
            raise DiagramError(exc.message, exc.loc or m.loc or Location(spec.path)) from None
        names += [s for s in wanted if s not in names]
        _check_display_unit(m, model, spec)
        _check_window(m, model, spec)
    for name in spec.save.signals:
        try:
            model.signal(name)
        except KeyError as exc:
            raise DiagramError(f"save.signals: {exc.args[0]}",
                               getattr(spec.save, "loc", None) or Location(spec.path)) from None
        if name not in names:
            names.append(name)
    return tuple(names)


def _check_window(m, model, spec) -> None:
    """A metric's window must start before the run ends: one from after ``t_end`` would make
    every run a failed row (unless the sweep changes ``simulation.t_end`` itself)."""
    if m.t_from is None or any(tuple(p for p in re.split(r"[./]", a.name) if p)
                               == ("simulation", "t_end") for a in spec.axes):
        return                    # (axis names are --set paths: `simulation/t_end` too)
    t_end = float(model.simulation["t_end"])
    if m.t_from > t_end:
        raise DiagramError(f"metric `{m.name}`: its window starts at {m.t_from:g} s, after the "
                           f"runs end (t_end = {t_end:g} s); no run would log a sample in it",
                           m.loc or Location(spec.path))


def _check_display_unit(m, model, spec) -> None:
    """A metric's ``unit:`` must measure what the metric does (its SI unit, from the
    signal's port or the registered definition); one that does not would mislabel every
    value (a length shown as lbf). A metric of a port that declares no unit is not checked."""
    from rastflow.runs.metrics import metric_unit
    from rastflow.units import same_dimension

    si = metric_unit(m, model)
    if not m.unit or not si:
        return
    try:
        same = same_dimension(si, m.unit)
    except Exception:  # noqa: BLE001 - an SI unit pint cannot read: shown as SI (outputs)
        return
    if not same:
        what = f"`{m.signal}`" if m.signal else f"`{m.metric}`"
        raise DiagramError(f"metric `{m.name}`: unit `{m.unit}` does not measure what "
                           f"{what} does ({si}); write a unit of that dimension, or leave "
                           f"`unit` out for {si}",
                           m.unit_loc or m.loc or Location(spec.path))


def sweep_notes(spec, rows) -> tuple[str, ...]:
    """What the user may want to know about the sweep's own values, each at its line of the
    sweep file: a bare number (a ``set:`` entry, an axis's first value) where the diagram
    writes the value in a unit other than SI (``850`` read as 850 N where the diagram says
    ``850 lbf``), as ``rastflow run --set`` notes it."""
    from rastflow.diagram import load_diagram
    from rastflow.diagram.parse import COMMAND_LINE

    first = rows[0].overrides() if rows else ()
    try:
        notes = load_diagram(spec.diagram, tuple(spec.sets) + tuple(first), spec.scenario).notes
    except RastflowError:
        return ()         # the plan reports the error itself
    places: dict[str, tuple[str, str | None]] = {}
    for text, loc in zip(spec.sets, spec.set_locs, strict=False):      # the first of a text
        places.setdefault(f"{COMMAND_LINE} (--set {text}):", (str(loc), None))
    axes = {ax.name: ax for ax in spec.axes}
    for text in first:
        name = text.partition("=")[0]
        if name in axes:
            places[f"{COMMAND_LINE} (--set {text}):"] = (
                str(axes[name].loc or Location(spec.path)), name)
    out = []
    for note in notes:
        for prefix, (where, axis) in places.items():
            if note.startswith(prefix):
                body = note[len(prefix):]
                if axis is not None:
                    body = (f" parameter `{axis}`, its first value:"
                            + body.replace(f'write "{axis}=', 'write "'))
                out.append(where + ":" + body)
                break
    return tuple(out)


def _in_sweep_file(spec, exc: DiagramError) -> DiagramError:
    """``exc`` located at the sweep file's ``set:`` entry it is about, where it names one
    as an override from the command line (the loader's place for every override)."""
    from rastflow.diagram.parse import COMMAND_LINE

    where = str(exc.loc.file) if exc.loc is not None else ""
    for text, loc in zip(spec.sets, spec.set_locs, strict=False):
        if where == f"{COMMAND_LINE} (--set {text})":        # the first entry of that text
            # the same error (its type, key and exit code), at the sweep file's line
            exc.message, exc.loc = f"`set` entry `{text}`: {exc.message}", loc
            exc.args = (exc.message,)
            return exc
    return exc


def plan_sweep(spec, *, backend: str | None = None, out: str | None = None,
               finished: Callable[[Any, list], set[int]] | None = None):
    """(rows, plan, why) for a loaded sweep spec: the design and how runs are made.

    ``finished(model, rows)`` names the rows already done (a resumed sweep); when that is
    all of them, the fast-path check and its reloads are skipped."""
    from rastflow.runs.design import design_rows

    rows = design_rows(spec)
    try:
        model, companion = _compiled(spec.diagram, spec.sets, spec.scenario)
    except DiagramError as exc:
        raise _in_sweep_file(spec, exc) from None
    steady = model.simulation.get("initial") == "steady"
    if finished is not None and len(finished(model, rows)) == len(rows):
        fast, why = False, "every run was already done"
    else:
        fast, why = fast_path(spec, model, rows, companion)
    if steady and not spec.axes:
        # every run is the loaded model: started once, here
        from rastflow.api import start_steady

        model, companion, steady = start_steady(model, companion), None, False
    if fast and steady:
        why += "; each run starts from its own steady state"
    batch = fast and not steady and _batch_ok(model, backend)
    if batch:
        why += "; runs of a task advance together in the compiled batch loop"
    mcap_dir = None
    if out is not None and spec.save.mcap != "none":
        mcap_dir = os.path.abspath(os.path.join(out, MCAP_DIR))
    plan = Plan(model=model, diagram=spec.diagram, scenario=spec.scenario, sets=spec.sets,
                fast=fast, batch=batch, signals=_signals(spec, model), metrics=spec.metrics,
                save_mcap=spec.save.mcap, mcap_dir=mcap_dir, backend=backend,
                steady=fast and steady, companion=companion if fast and steady else None)
    return rows, plan, why


