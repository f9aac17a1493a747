"""One case of the RA paper's report: what it is, what it needs, and its measured row.

A :class:`Case` names a diagram, a scenario and overrides; :func:`measure_case` loads it,
checks the scenario's ``metric:`` and the diagram contract below, runs it and measures it
with :mod:`rastflow.ra.metrics`. This is the data side: it draws nothing and writes no text
(:mod:`rastflow.ra.report_md` does), and knows nothing of the report's parts or studies
(:mod:`rastflow.ra.report`, :mod:`rastflow.ra.studies`), which build on it.

The report knows no physics. It reads, per case:

* the scenario's ``metric:`` section, ``{kind: deviation, limit_lbf, paper_lbf,
  nominal_lbf, peak_speed_ftps}`` or ``{kind: bounce_peak, limit_lbf, paper_lbf}``;
* the diagram parameters ``tension_set``, ``heave_rate`` (deviation), ``stop_time``
  (bounce, unless the metric says ``after:``), and where declared ``v_peak``, ``profile``,
  ``ramp_time`` (default 0 s),
  ``p_set`` (the pressure set point) and ``p0`` (the return pressure);
* the signal aliases ``tension``, ``cable_speed``, ``supply_pressure``, ``q_pump``,
  ``q_motor`` and, where exported, ``pump_power`` and ``motor_power`` (a missing one is
  estimated as ``(p_s - p0) q``, and the report says so).

The metrics themselves are :mod:`rastflow.ra.metrics`. A case is labelled ``calibrated`` when
a parameter note saying "calibrated", "fitted" or "to match" names its table or figure
(``Table 1``,
``Figure 8`` for the 850 lbf case, ``Figure 9`` or ``bounce``, or the case's file name),
else ``predicted``.
"""

from __future__ import annotations

import os
import re
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from rastflow.errors import DiagramError, Location, RastflowError
from rastflow.ra import metrics as mx

REQUIRED_ALIASES = ("tension", "cable_speed", "supply_pressure", "q_pump", "q_motor")
METRIC_KEYS = {"deviation": ("limit_lbf", "paper_lbf"), "bounce_peak": ("limit_lbf", "paper_lbf")}
"""Required numbers of a scenario's ``metric:``; ``nominal_lbf`` and ``peak_speed_ftps``
are optional (default: the diagram parameters ``tension_set`` and ``v_peak``), as are
``signal`` (the tension alias, default ``tension``) and, for the bounce, ``after`` (when the
stop begins, default the parameter ``stop_time``)."""
CALIBRATION_WORDS = ("calibrated", "fitted", "to match")
"""A parameter note with one of these that names a case's table or figure makes the case
``calibrated``."""
PART_KIND = {"table1": "deviation", "bounce": "bounce_peak"}


class ReportError(RastflowError):
    """The report cannot start (no scenarios found, bad output folder)."""

    exit_code = 2


@dataclass(frozen=True)
class Case:
    """One run of the report; picklable, so a worker process can load it on its own."""

    name: str
    part: str
    diagram: str
    scenario: str
    overrides: tuple[str, ...]
    mcap: str | None
    png: str | None
    #: log every signal (default: the signal aliases, which is what metrics, plots and
    #: compare read; every RA diagram exports the same ones)
    all_signals: bool = False
    #: for the studies (rastflow.ra.studies): which study and variant this run is
    study: str = ""
    variant: str = ""
    #: return the plotted series in ``row["series"]``, thinned for drawing
    #: (:func:`rastflow.views.plot.envelope`; rastflow compare overlays them)
    keep_series: bool = False

def nominal_key(path: str) -> tuple[float, str]:
    numbers = re.findall(r"\d+(?:\.\d+)?", os.path.basename(path).removeprefix("table1"))
    return (float(numbers[0]) if numbers else float("inf"), path)

def scenario_folder(diagram: str) -> str:
    """Where a diagram's scenarios live: ``scenarios/`` beside it."""
    return os.path.join(os.path.dirname(os.path.abspath(diagram)), "scenarios")

# -- one case -----------------------------------------------------

@dataclass(frozen=True)
class _Plan:
    """What a case needs from its scenario and diagram, in SI."""

    kind: str
    metric: dict[str, Any]
    tension_set: float
    signal: str
    frequency: float | None
    ramp_time: float
    stop_time: float | None
    v_peak: float | None
    p_set: float | None
    p0: float = 0.0
    p0_declared: bool = False


def read_param(model, name: str, unit: str, loc: Location, required: bool = True,
               reader: str = "the report") -> float | None:
    """The SI value [``unit``] of the diagram parameter ``name`` (``None`` when it is not
    declared and not ``required``); an undeclared required one is a :class:`DiagramError`
    at ``loc`` saying ``reader`` needs it, a bad unit one where the value was written."""
    from rastflow.units import to_si

    values = {p.name: p.value for p in model.spec.parameters}
    if name not in values:
        if not required:
            return None
        raise DiagramError(f"diagram `{model.name}` declares no parameter `{name}`, which "
                           f"{reader} reads (see the RA diagram contract in "
                           f"rastflow/ra/cases.py)", loc)
    value = values[name]
    try:
        return to_si(value.raw, unit, what=f"diagram parameter `{name}`")
    except DiagramError as exc:  # UnitError: point at where the value was written
        raise DiagramError(exc.message, value.loc) from None


def _param(model, name: str, unit: str, case: Case, required: bool = True) -> float | None:
    return read_param(model, name, unit, Location(case.diagram), required)


def _plan(model, case: Case) -> _Plan:
    """Read and check the scenario's metric and the diagram parameters, before running."""
    where = Location(case.scenario)
    metric = dict(model.spec.metric)
    kind = metric.get("kind")
    if kind != PART_KIND[case.part]:
        raise DiagramError(f"scenario `{case.name}` has metric kind `{kind}`; a "
                           f"{case.part} scenario needs `metric: {{kind: "
                           f"{PART_KIND[case.part]}, ...}}`", where)
    for key in METRIC_KEYS[kind]:
        if not isinstance(metric.get(key), int | float) or isinstance(metric.get(key), bool):
            raise DiagramError(f"scenario `{case.name}` metric needs a number `{key}` "
                               f"(it has {metric.get(key)!r})", where)
    profile = {p.name: p.value.raw for p in model.spec.parameters}.get("profile")
    want = "sine" if kind == "deviation" else "bounce"
    if profile is not None and str(profile) != want:
        raise DiagramError(f"scenario `{case.name}` runs `profile: {profile}`, but its "
                           f"metric `{kind}` needs `profile: {want}`", where)
    p0 = _param(model, "p0", "Pa", case, required=False)
    plan = _Plan(
        kind=kind, metric=metric, tension_set=_param(model, "tension_set", "N", case),
        signal=str(metric.get("signal", "tension")),
        frequency=_param(model, "heave_rate", "Hz", case) if kind == "deviation" else None,
        ramp_time=_param(model, "ramp_time", "s", case, required=False) or 0.0,
        stop_time=_stop_time(model, metric, case) if kind == "bounce_peak" else None,
        v_peak=_param(model, "v_peak", "m/s", case, required=False),
        p_set=_param(model, "p_set", "Pa", case, required=False),
        p0=p0 or 0.0, p0_declared=p0 is not None)
    missing = [a for a in (plan.signal,) + REQUIRED_ALIASES[1:] if a not in model.aliases]
    if missing:
        raise DiagramError(f"diagram `{model.name}` exports no signal alias "
                           f"{', '.join(f'`{a}`' for a in missing)}; the report needs "
                           f"{', '.join(REQUIRED_ALIASES)} under `aliases:`",
                           Location(model.path))
    sim = model.simulation
    rate = sim.get("log_rate")
    if rate is None or rate < mx.MIN_LOG_RATE - 1e-9:
        shown = "the default rate (at most 1 kHz)" if rate is None else f"{rate:g} Hz"
        raise DiagramError(f"scenario `{case.name}` logs at {shown}; the report's metrics "
                           f"need {mx.MIN_LOG_RATE / 1000:g} kHz or faster: add `log: "
                           f"{{rate: 2 kHz}}` to its `simulation:` or pass --set "
                           f"simulation.log.rate=2kHz", where)
    t_end = float(sim["t_end"])
    if kind == "deviation":
        needed = mx.required_t_end(plan.frequency, plan.ramp_time)
        if t_end < needed - 1e-9:
            raise DiagramError(f"scenario `{case.name}` runs {t_end:g} s; {mx.SETTLE_CYCLES} "
                               f"settled + {mx.MEASURE_CYCLES} measured heave cycles after "
                               f"the {plan.ramp_time:g} s ramp need t_end >= {needed:.4g} s",
                               where)
    elif t_end <= plan.stop_time:
        raise DiagramError(f"scenario `{case.name}` ends at {t_end:g} s, before the stop at "
                           f"{plan.stop_time:g} s", where)
    return plan


def _stop_time(model, metric: dict[str, Any], case: Case) -> float:
    if "after" not in metric:
        return _param(model, "stop_time", "s", case)
    from rastflow.units import to_si

    try:
        return to_si(metric["after"], "s", what=f"scenario `{case.name}` metric `after`")
    except DiagramError as exc:
        raise DiagramError(exc.message, Location(case.scenario)) from None


def _signal(result, model, name: str) -> np.ndarray:
    target = model.aliases.get(name, name)
    if target not in result:
        raise DiagramError(f"diagram `{model.name}` exports no logged signal alias `{name}`; "
                           f"the report needs the aliases {', '.join(REQUIRED_ALIASES)}",
                           Location(model.path))
    return result[target]


def _common_time(result, model, names) -> np.ndarray:
    """The log times [s] the report's signals share (a two-rate log must keep them fast)."""
    from rastflow.runs.metrics import MetricError, common_time

    present = [n for n in names if model.aliases.get(n, n) in result]
    try:
        return common_time(result, [model.aliases.get(n, n) for n in present])
    except MetricError as exc:
        raise DiagramError(f"diagram `{model.name}`: {exc.message}",
                           Location(model.path)) from None


def _calibration(model, case: Case, nominal: float | None) -> list[str]:
    """Parameters whose ``calibrated`` note names this case's table or figure."""
    keys = [case.name.lower()]
    if case.part == "table1":
        keys += ["table 1", "table1"]
        if nominal is not None and abs(nominal - 850) < 0.5:
            keys += ["figure 8", "fig. 8", "fig 8"]
    else:
        keys += ["bounce", "figure 9", "fig. 9", "fig 9"]
    notes = [(p.name, p.doc) for p in model.spec.parameters]
    # block values written as `$name` carry that parameter's note: count the parameter once
    notes += [(f"{b.path}.{k}", v.note) for b in model.spec.blocks
              for k, v in b.params.items() if not v.via]
    hits = []
    for name, note in notes:
        text = (note or "").lower()
        if (any(w in text for w in CALIBRATION_WORDS) and any(k in text for k in keys)
                and name not in hits):
            hits.append(name)
    return hits


def _controller(model) -> str:
    rates: dict[float, list[str]] = {}
    for blk in model.blocks:
        if blk.period_ns is not None:
            rates.setdefault(blk.period_ns / 1e9, []).append(blk.path)
    if not rates:
        return "continuous"
    return "discrete (" + "; ".join(f"{p * 1e3:g} ms: {', '.join(b)}"
                                    for p, b in sorted(rates.items())) + ")"


def _compare(value: float, metric: dict[str, Any]) -> dict[str, Any]:
    paper = float(metric["paper_lbf"])
    ratio = value / paper - 1.0
    return {"pass": bool(value <= float(metric["limit_lbf"])), "vs_paper": ratio,
            "within_10pct": bool(abs(ratio) <= 0.10), "within_25pct": bool(abs(ratio) <= 0.25)}


POWER_FLOWS = (("pump_power", "q_pump"), ("motor_power", "q_motor"))
"""The hydraulic power aliases and the flow each is estimated from when not exported."""


def power_signals(model) -> tuple[str, ...]:
    """The aliases :func:`supply_powers` reads from ``model``'s runs."""
    names: list[str] = []
    for name, flow in POWER_FLOWS:
        wanted = (name,) if name in model.aliases else ("supply_pressure", flow)
        names += [n for n in wanted if n not in names]
    return tuple(names)


def supply_powers(model, signal: Callable[[str], np.ndarray], p0: float
                  ) -> tuple[dict[str, np.ndarray], list[str]]:
    """The pump and motor hydraulic powers [W] of a run, by alias (``signal(alias)`` gives
    the logged array): the diagram's ``pump_power``/``motor_power`` where it exports them,
    else estimated as ``(p_s - p0) q``; also the names that were estimated."""
    powers: dict[str, np.ndarray] = {}
    estimated: list[str] = []
    for name, flow in POWER_FLOWS:
        if name in model.aliases:
            powers[name] = signal(name)
        else:
            powers[name] = mx.hydraulic_power(signal("supply_pressure"), signal(flow), p0)
            estimated.append(name)
    return powers, estimated


def _measure(result, model, plan: _Plan, case: Case) -> dict[str, Any]:
    tension = _signal(result, model, plan.signal)
    t = _common_time(result, model, [plan.signal, "cable_speed", "supply_pressure", "q_pump",
                                     "q_motor", "pump_power", "motor_power",
                                     "tension_measured", "tension_estimate"])
    speed = _signal(result, model, "cable_speed")
    p_s = _signal(result, model, "supply_pressure")
    q_pump = _signal(result, model, "q_pump")
    q_motor = _signal(result, model, "q_motor")
    metric, row, notes = plan.metric, {}, []
    if plan.kind == "deviation":
        dev = mx.tension_deviation(t, tension, plan.tension_set, speed, plan.frequency,
                                   plan.ramp_time)
        row.update(dev.in_report_units())
        row.update(_compare(row["deviation_lbf"], metric))
        mask = dev.window.mask(t)
        powers, estimated = supply_powers(model, lambda n: _signal(result, model, n), plan.p0)
        for name in estimated:
            notes.append(f"no `{name}` alias: estimated as (p_s - p0) q with p0 = "
                         f"{plan.p0 / mx.BAR:g} bar" + ("" if plan.p0_declared else
                                                        " (no parameter `p0`)"))
        row["energy_kj_per_cycle"] = mx.cycle_energy(
            t, powers["pump_power"], powers["motor_power"], dev.window).in_report_units()
        nominal = _number(metric.get("nominal_lbf"), None)
        speed_ftps = _number(metric.get("peak_speed_ftps"), None)
        if nominal is not None and abs(row["tension_set_lbf"] - nominal) > 0.5:
            notes.append(f"tension_set is {row['tension_set_lbf']:.1f} lbf, the scenario's "
                         f"nominal_lbf {nominal:g}")
        if speed_ftps is not None and plan.v_peak is not None and abs(
                plan.v_peak / mx.FT - speed_ftps) > 0.05:
            notes.append(f"v_peak is {plan.v_peak / mx.FT:.2f} ft/s, the scenario's "
                         f"peak_speed_ftps {speed_ftps:g}")
    else:
        peak = mx.bounce_peak(t, tension, plan.stop_time)
        row.update(peak.in_report_units())
        row["tension_set_lbf"] = plan.tension_set / mx.LBF
        row.update(_compare(row["peak_lbf"], metric))
        mask = t >= plan.ramp_time
    p_min, p_max = mx.value_range(p_s, mask)
    row["pressure_bar"] = {"min": p_min / mx.BAR, "max": p_max / mx.BAR}
    pump_power = (_signal(result, model, "pump_power") if "pump_power" in model.aliases
                  else mx.hydraulic_power(p_s, q_pump, plan.p0))
    row["pump_power_peak_kw"] = mx.peak_abs(pump_power, mask) / 1e3
    # tension sensing, where the diagram exports it (a sensing subsystem's aliases end in
    # these names): RMS error of the raw reading and of the estimate against the tension
    for key, name in (("rmse_measured_lbf", "tension_measured"),
                      ("rmse_estimate_lbf", "tension_estimate")):
        alias = next((a for a in model.aliases if a == name or a.endswith("/" + name)), None)
        if alias is not None:
            err = (result[model.aliases[alias]] - tension)[mask]
            row[key] = float(np.sqrt(np.mean(err * err))) / mx.LBF if err.size else None
    row["q_pump_peak_lpm"] = mx.peak_abs(q_pump, mask) / mx.L_PER_MIN
    row["q_motor_peak_lpm"] = mx.peak_abs(q_motor, mask) / mx.L_PER_MIN
    row["measured_cable_speed_peak_ftps"] = mx.peak_abs(speed, mask) / mx.FT
    meta = result.metadata
    row.update({"solver": meta.get("sim.solver"), "dt": _float(meta.get("sim.dt")),
                "rtol": _float(meta.get("sim.rtol")),
                "max_step": _float(meta.get("sim.max_step")),
                "log_rate_hz": _float(meta.get("sim.log_rate")),
                "backend": meta.get("backend"), "backend_requested": meta.get("sim.backend"),
                "controller": _controller(model),
                "sim_wall_s": result.status.wall_s if result.status else None,
                "t_end_s": float(t[-1]) if t.size else 0.0, "notes": notes})
    # the bounce figure starts after the ramp-in, as the stop is what it shows
    shown = t >= (min(plan.ramp_time, plan.stop_time) if plan.kind == "bounce_peak" else 0.0)
    row["_plot"] = tuple(a[shown] for a in (t, tension, speed, q_pump, q_motor, p_s))
    return row


def _float(text: str | None) -> float | None:
    try:
        return float(text) if text not in (None, "None") else None
    except ValueError:
        return None


def measure_case(case: Case, progress: Callable[[float], None] | None = None,
                 finish: Callable[[Case, dict[str, Any]], None] | None = None
                 ) -> dict[str, Any]:
    """Load, check, run and measure one case; errors come back in ``row["error"]``.

    ``finish(case, row)`` runs once the row is measured (the report draws its figure there),
    inside the same error handling, before the plotted series leave the row.
    """
    from rastflow.api import load, simulate

    wall0 = time.perf_counter()
    row: dict[str, Any] = {"case": case.name, "scenario": case.scenario, "mcap": case.mcap}
    if case.study:
        row.update({"study": case.study, "variant": case.variant,
                    "overrides": list(case.overrides)})
    metric: dict[str, Any] = {}
    load_notes: list[str] = []
    try:
        model = load(case.diagram, case.overrides, case.scenario)
        # the load's notes on the overrides (a bare number where the diagram writes lbf):
        # `run` prints them before it runs; a case's notes travel with its row
        load_notes = list(model.spec.notes)
        metric = dict(model.spec.metric)
        row.update({k: metric.get(k) for k in METRIC_KEYS[PART_KIND[case.part]]})
        plan = _plan(model, case)
        if plan.kind == "deviation":
            row["nominal_lbf"] = _number(metric.get("nominal_lbf"), plan.tension_set / mx.LBF)
            speed = plan.v_peak / mx.FT if plan.v_peak is not None else None
            row["peak_speed_ftps"] = _number(metric.get("peak_speed_ftps"), speed)
        calibrated = _calibration(model, case, row.get("nominal_lbf"))
        row.update({"label": "calibrated" if calibrated else "predicted",
                    "calibrated_by": calibrated, "pressure_set_bar":
                    plan.p_set / mx.BAR if plan.p_set is not None else None})
        signals = None if case.all_signals or model.simulation.get("log_signals") else \
            tuple(model.aliases)
        result = simulate(model, out=case.mcap, progress=progress, log_signals=signals)
        row["status"] = result.status.state if result.status else "completed"
        row.update(_measure(result, model, plan, case))
        row["logged"] = "every signal" if signals is None else "the signal aliases"
        if finish is not None:
            finish(case, row)
    except DiagramError as exc:
        row["error"] = _error("diagram", exc, case)
    except mx.MetricError as exc:
        row["error"] = _error("metric", exc, case)
    except RastflowError as exc:
        row["error"] = _error("simulation", exc, case)
        row["error"]["partial_mcap"] = (case.mcap if case.mcap and os.path.exists(case.mcap)
                                        else None)
    except Exception as exc:  # report it with the case rather than lose the other cases
        row["error"] = {"kind": "internal", "where": case.scenario,
                        "message": f"{type(exc).__name__}: {exc}",
                        "traceback": traceback.format_exc()}
    # the CLI prints `load_notes`; the report's page lists `notes`, which include them
    row["load_notes"] = load_notes
    if load_notes:
        row["notes"] = load_notes + list(row.get("notes", []))
    series = row.pop("_plot", None)
    if case.keep_series and series is not None:
        from rastflow.views.plot import envelope

        # thinned here as a figure draws them: a fraction of the arrays goes back
        row["series"] = envelope(*series)
    row.setdefault("pass", None)
    row["wall_s"] = time.perf_counter() - wall0
    return row


def _error(kind: str, exc: RastflowError, case: Case) -> dict[str, Any]:
    """``{kind, where, message}``: ``where`` is the error's file position, else the scenario."""
    return {"kind": kind, "where": str(exc.loc) if exc.loc is not None else case.scenario,
            "message": exc.message}


def _number(given: Any, default: float | None) -> float | None:
    if isinstance(given, int | float) and not isinstance(given, bool):
        return given
    return round(default, 3) if default is not None else None
