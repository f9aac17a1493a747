"""The paper's landing study (Figure 4): 100 landings under each of six conditions, plus the
two drives of the RA winch on the same landings, through the sweep engine.

``run_landing_study`` runs ``diagrams/landing/study.yaml`` (a Monte Carlo over seeds alone)
once per condition, with the condition's scenario and seed ``1000 * condition``, into
``OUT/<condition>/`` (each resumable as any sweep), on one executor: the local pool by
default, Dask with ``dask=``. It then writes ``landing.json`` (one row per condition),
``landings.parquet`` (one row per landing), ``landing.md`` and Figure 4
(``figure4.png``: conditions 1-6; ``figure4_extras.png``: 6 beside 6b and 6c).

Definitions (the issue's): the touchdown point is the probe's, in deck axes from the trap;
``rms_radial_m`` = sqrt(mean(x^2 + y^2)) over the landings that touched down;
``cable_moment_pct_of_authority`` and ``tension_deviation_lbf`` are the means over the
landings of :mod:`rastflow.ra.landing_metrics`' per-landing peaks over the descent.
A landing that has not touched down by ``t_end`` (30 s after the step) is counted in
``runs`` but not in ``landed``, listed, and left out of the touchdown statistics.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

LBF = 4.4482216152605


@dataclass(frozen=True)
class Condition:
    key: str           # "1" .. "6", "6b", "6c"
    scenario: str      # file name in diagrams/landing/scenarios/
    seed: int          # the condition's sweep seed
    label: str
    extra: bool = False


CONDITIONS = (
    Condition("1", "c1.yaml", 1000, "no disturbance"),
    Condition("2", "c2.yaml", 2000, "steady wind"),
    Condition("3", "c3.yaml", 3000, "ship motion, quiescent period"),
    Condition("4", "c4.yaml", 4000, "wind + hangar turbulence"),
    Condition("5", "c5.yaml", 5000, "ship + wind + turbulence"),
    Condition("6", "c6.yaml", 6000, "as 5 with the RA cable (constant tension)"),
    Condition("6b", "c6b.yaml", 6200, "as 5 with the RA secondary-control winch", True),
    Condition("6c", "c6c.yaml", 6300, "as 5 with the legacy drive and rope accumulator",
              True),
)
MAIN = tuple(c.key for c in CONDITIONS if not c.extra)


def conditions(which: str) -> tuple[Condition, ...]:
    """``main`` (1-6), ``all`` (1-6, 6b, 6c), ``extras`` (6b, 6c) or a comma list of
    keys."""
    if which == "main":
        return tuple(c for c in CONDITIONS if not c.extra)
    if which == "all":
        return CONDITIONS
    if which == "extras":
        return tuple(c for c in CONDITIONS if c.extra)
    keys = [k.strip() for k in which.split(",") if k.strip()]
    known = {c.key: c for c in CONDITIONS}
    bad = [k for k in keys if k not in known]
    if bad or not keys:
        from rastflow.ra.report import ReportError

        raise ReportError(f"unknown landing condition(s) {', '.join(bad) or which!r}; use "
                          f"main, all, extras or keys of {', '.join(known)}")
    return tuple(known[k] for k in keys)


def condition_row(cond: Condition, table, t_step: float) -> dict[str, Any]:
    """One row of ``landing.json`` from a condition's sweep table."""
    ok = table[table["status"] != "failed"]
    landed = ok[ok["landed"] > 0.5]
    x, y = landed["x_td"].to_numpy(float), landed["y_td"].to_numpy(float)
    r2 = x * x + y * y

    def stat(values, fn):
        return float(fn(values)) if len(values) else None

    not_landed = [{"run": int(r.run), "seed": int(r.seed)}
                  for r in ok[ok["landed"] <= 0.5].itertuples()]
    failed = [{"run": int(r.run), "seed": int(r.seed), "error": str(r.error)}
              for r in table[table["status"] == "failed"].itertuples()]
    dev = landed["tension_dev"].to_numpy(float)
    return {
        # 1-6 as numbers, the extras "6b", "6c" as strings
        "condition": int(cond.key) if cond.key.isdigit() else cond.key,
        "label": cond.label, "runs": int(len(table)),
        "landed": int(len(landed)),
        "rms_radial_m": stat(r2, lambda v: math.sqrt(np.mean(v))),
        "max_radial_m": stat(r2, lambda v: math.sqrt(np.max(v))),
        "sigma_x_m": stat(x, lambda v: np.std(v, ddof=1) if len(v) > 1 else 0.0),
        "sigma_y_m": stat(y, lambda v: np.std(v, ddof=1) if len(v) > 1 else 0.0),
        "mean_x_m": stat(x, np.mean), "mean_y_m": stat(y, np.mean),
        "mean_touchdown_s": stat(landed["t_td"].to_numpy(float) - t_step, np.mean),
        "sink_rate_mean_mps": stat(landed["sink_td"].to_numpy(float), np.mean),
        "sink_rate_max_mps": stat(landed["sink_td"].to_numpy(float), np.max),
        "cable_moment_pct_of_authority": stat(landed["moment_pct"].to_numpy(float),
                                              np.mean),
        "cable_moment_pct_max": stat(landed["moment_pct"].to_numpy(float), np.max),
        "cable_moment_pct_above_1m": stat(landed["moment_pct_1m"].to_numpy(float), np.mean),
        "tension_moment_pct_of_authority": stat(
            landed["fluct_moment_pct"].to_numpy(float), np.mean),
        "tension_moment_pct_max": stat(landed["fluct_moment_pct"].to_numpy(float), np.max),
        "tension_deviation_lbf": stat(dev / LBF, np.mean),
        "tension_deviation_above_1m_lbf": stat(landed["tension_dev_1m"].to_numpy(float) / LBF,
                                               np.mean),
        "not_landed": not_landed, "failed": failed,
        "wall_per_landing_s": stat(table["wall_s"].to_numpy(float), np.mean),
    }


def ranking(rows: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The paper's ranking, measured: each check with its numbers."""
    def rms(key):
        row = rows.get(key)
        return None if row is None else row["rms_radial_m"]

    checks = []

    def check(name, ok, detail):
        checks.append({"check": name, "pass": bool(ok), "detail": detail})

    r = {k: rms(k) for k in ("1", "2", "3", "4", "5", "6", "6b", "6c")}
    if all(r[k] is not None for k in MAIN):
        for k in ("3", "4", "5"):
            check(f"condition {k} above condition 1", r[k] > r["1"],
                  f"{r[k]:.3f} m vs {r['1']:.3f} m (x{r[k] / r['1']:.2f})")
        check("condition 5 the largest of 1-5", r["5"] >= max(r[k] for k in "1234"),
              ", ".join(f"{k}: {r[k]:.3f} m" for k in "12345"))
        check("condition 6 clearly below condition 5 (ratio < 0.8)", r["6"] < 0.8 * r["5"],
              f"6/5 = {r['6'] / r['5']:.2f}")
        moment = rows["6"]["cable_moment_pct_of_authority"]
        check("the cable's moment within 10 % of the cyclic authority, peak from the step "
              "to touchdown (mean over the landings)", moment is not None and moment <= 10.0,
              f"{moment:.1f} %")
        high = rows["6"]["cable_moment_pct_above_1m"]
        check("the same while the probe is 1 m or more above the deck", high is not None
              and high <= 10.0, f"{high:.1f} %")
        for key in ("6", "6b", "6c"):
            if rows.get(key) is None:
                continue
            fluct = rows[key]["tension_moment_pct_of_authority"]
            worst = rows[key]["tension_moment_pct_max"]
            what = ("condition 6 (the paper's cable)" if key == "6" else
                    f"beyond the paper, condition {key}")
            check(f"{what}: the moment of the tension's fluctuation within 10 % of the "
                  "cyclic authority, peak from the step to touchdown (the paper's "
                  "requirement; mean over the landings, and the worst landing)",
                  fluct is not None and worst <= 10.0,
                  "-" if fluct is None else f"mean {fluct:.1f} %, worst {worst:.1f} %")
        check("condition 2 above condition 1 (the paper; see landing.md)", r["2"] > r["1"],
              f"{r['2']:.3f} m vs {r['1']:.3f} m")
    ratios = {f"{k}/5": (r[k] / r["5"]) for k in ("6", "6b", "6c")
              if r.get(k) is not None and r.get("5")}
    return {"checks": checks, "ratios_to_5": ratios}


def closed_loop(diagram: str, scenario: str) -> dict[str, Any]:
    """The closed loop at a condition's trimmed hover (rastflow.linearize): every mode
    damped? and the least damped oscillation, with the states that take part."""
    from rastflow.analysis.linear import linearize, modes
    from rastflow.api import load

    # the model loads at its trimmed hover (the diagram's steady start): linearized there
    found = modes(linearize(load(diagram, (), scenario), at="initial"))
    oscillatory = [m for m in found if m["pole"][1] > 1e-9]
    least = min(oscillatory, key=lambda m: m["damping"]) if oscillatory else None
    return {"all_damped": all(m["stable"] for m in found), "modes": len(found),
            "slowest_real_pole": max((m["pole"][0] for m in found), default=None),
            "least_damped": None if least is None else {
                "pole": least["pole"], "damping": least["damping"],
                "frequency_hz": least["frequency_hz"],
                "states": [s["state"] for s in least["states"][:4]]}}


def run_landing_study(out: str, *, diagram_dir: str, which: str = "main", runs: int = 100,
                      jobs: int | None = None, dask: str | None = None,
                      backend: str | None = None,
                      on_progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Run the study into ``out``; returns what ``landing.json`` holds."""
    import pandas as pd

    from rastflow.runs.executors import make_executor
    from rastflow.runs.sweep import run_sweep
    from rastflow.runs.sweep_file import load_sweep

    wall0 = time.perf_counter()
    chosen = conditions(which)
    os.makedirs(out, exist_ok=True)
    base = load_sweep(os.path.join(diagram_dir, "study.yaml"))
    # before any Monte Carlo: the closed loop at the trimmed hover, still air and with the
    # wind and cable of condition 6 (the study's extremes of trim)
    executor = make_executor(jobs=jobs, dask=dask)
    start = getattr(executor, "start", None)
    if start is not None:
        start()                      # the workers import the engine during the checks
    checks = {}
    rows: dict[str, dict[str, Any]] = {}
    tables = []
    timing = {}
    try:
        for key in ("1", "6"):
            checks[key] = closed_loop(os.path.join(diagram_dir, "landing.yaml"),
                                      os.path.join(diagram_dir, "scenarios", f"c{key}.yaml"))
        for i, cond in enumerate(chosen):
            spec = dataclasses.replace(
                base, scenario=os.path.join(diagram_dir, "scenarios", cond.scenario),
                seed=cond.seed, samples=runs)

            def progress(state, i=i):
                if on_progress is not None and state.total:
                    on_progress((i + state.done / state.total) / len(chosen))

            t0 = time.perf_counter()
            outcome = run_sweep(spec, out=os.path.join(out, f"c{cond.key}"),
                                executor=executor, backend=backend, progress=progress)
            timing[cond.key] = time.perf_counter() - t0
            t_step, solver = _spec_facts(spec)
            table = outcome.table
            rows[cond.key] = condition_row(cond, table, t_step)
            rows[cond.key]["wall_s"] = timing[cond.key]
            rows[cond.key]["solver"] = solver
            tables.append(table.assign(condition=cond.key))
    finally:
        executor.close()
    landings = pd.concat(tables, ignore_index=True)
    landings.to_parquet(os.path.join(out, "landings.parquet"), index=False)
    result = {
        "conditions": [rows[c.key] for c in chosen],
        "ranking": ranking(rows),
        "closed_loop": checks,
        "runs_per_condition": runs, "executor": executor.name,
        "wall_s": time.perf_counter() - wall0,
    }
    from rastflow.ra.landing_md import write_landing_outputs

    result["files"] = write_landing_outputs(result, landings, out)
    with open(os.path.join(out, "landing.json"), "w", encoding="utf-8") as fh:
        json.dump(result, fh, indent=1, default=float)
    return result


def _spec_facts(spec) -> tuple[float, str]:
    """(t_step [s], solver) of a condition's diagram as its scenario sets them (the diagram
    as written, compiled; no steady solve)."""
    from rastflow.diagram.parse import load_diagram
    from rastflow.errors import Location
    from rastflow.model.compile import compile_model
    from rastflow.ra.cases import read_param

    model = compile_model(load_diagram(spec.diagram, spec.sets, spec.scenario))
    return (read_param(model, "t_step", "s", Location(spec.diagram)),
            str(model.simulation.get("solver")))
