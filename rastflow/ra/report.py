"""The paper report: run the Table 1 and landing-bounce scenarios, measure, compare, plot.

:func:`run_report` finds the scenarios in the diagram's ``scenarios/`` folder
(``table1_*.yaml`` and ``bounce.yaml``), runs each case in its own process
(:mod:`rastflow.runs.pool`; every worker loads the diagram itself from path, overrides and
scenario), writes one MCAP file and one PNG per case, and ``report.json`` and
``report.md`` into the output folder.

One way through the modules: :mod:`~rastflow.ra.metrics` (signals -> numbers) ->
:mod:`~rastflow.ra.cases` (one case -> its row) -> :mod:`~rastflow.ra.studies` (the study
runs and their summary) -> :mod:`~rastflow.ra.report_md` (rows -> markdown and figures) ->
this module (the parts, the pool, the files) -> :mod:`~rastflow.ra.compare`. The diagram
contract the report reads is in :mod:`rastflow.ra.cases`.
"""

from __future__ import annotations

import glob
import json
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from rastflow.ra.cases import Case, ReportError, measure_case, nominal_key, scenario_folder
from rastflow.ra.report_md import markdown, plot_case
from rastflow.ra.studies import study_cases, summarize

PARTS = ("paper", "table1", "bounce", "studies", "all")

__all__ = ["PARTS", "Case", "ReportError", "find_cases", "run_case", "run_cases",
           "run_report", "scenario_folder"]

def find_cases(diagram: str, part: str, out_dir: str, overrides: Sequence[str] = (),
               all_signals: bool = False) -> list[Case]:
    """The cases of ``part`` (``paper``, ``table1``, ``bounce``, ``studies`` or ``all``)
    for ``diagram``."""
    if part not in PARTS:
        raise ReportError(f"unknown report part `{part}`; use one of {', '.join(PARTS)}")
    cases: list[Case] = []
    if part in ("studies", "all"):
        cases = study_cases(diagram, scenario_folder(diagram), overrides)
        if part == "studies":
            return cases
        part = "paper"
    folder = scenario_folder(diagram)
    found: list[tuple[str, str]] = []
    if part in ("paper", "table1"):
        tables = sorted(glob.glob(os.path.join(folder, "table1_*.yaml")), key=nominal_key)
        if not tables:
            raise ReportError(f"no Table 1 scenarios (table1_*.yaml) in {folder}")
        found += [("table1", p) for p in tables]
    if part in ("paper", "bounce"):
        bounce = os.path.join(folder, "bounce.yaml")
        if not os.path.isfile(bounce):
            raise ReportError(f"no bounce scenario {bounce}")
        found.append(("bounce", bounce))
    paper = []
    for kind, path in found:
        stem = os.path.splitext(os.path.basename(path))[0]
        paper.append(Case(name=stem, part=kind, diagram=diagram, scenario=path,
                          overrides=tuple(overrides),
                          mcap=os.path.join(out_dir, f"{stem}.mcap"),
                          png=os.path.join(out_dir, f"{stem}.png"), all_signals=all_signals))
    return paper + cases


def run_case(case: Case, progress: Callable[[float], None] | None = None) -> dict[str, Any]:
    """Load, check, run, measure and plot one case; errors come back in ``row["error"]``.

    Module level (and taking only a picklable :class:`Case`) so that a spawned worker
    process can run it.
    """
    return measure_case(case, progress, finish=_plot)


def _plot(case: Case, row: dict[str, Any]) -> None:
    if case.png is not None:
        plot_case(case.png, row["_plot"], case, row)
        row["plot"] = case.png


# -- the whole report -------------------------------------------------------------------------

def run_report(diagram: str, part: str, out_dir: str, overrides: Sequence[str] = (),
               jobs: int | None = None, on_progress: Callable[[float], None] | None = None,
               command: str = "", all_signals: bool = False) -> dict[str, Any]:
    """Run the cases of ``part``, write ``report.json``, ``report.md``, MCAPs and PNGs.

    ``on_progress(fraction)`` gets the mean progress of all cases. Returns the report
    (the content of ``report.json``); ``report["status"]`` is ``pass``, ``fail`` (a case
    exceeded its limit), ``error`` (a run or a metric failed) or ``invalid`` (a scenario
    or the diagram is invalid).
    """
    wall0 = time.perf_counter()
    make_output_folder(out_dir)
    cases = find_cases(diagram, part, out_dir, overrides, all_signals)
    rows, workers = run_cases(cases, jobs, on_progress)

    paper = [(r, c) for r, c in zip(rows, cases, strict=True) if not c.study]
    table = [r for r, c in paper if c.part == "table1"]
    bounce = next((r for r, c in paper if c.part == "bounce"), None)
    studies = summarize([r for r, c in zip(rows, cases, strict=True) if c.study])
    paper_rows = [r for r, _c in paper]
    report = {"table1": table, "bounce": bounce,
              "pressure_bar": _pressure(paper_rows),
              "wall_s": time.perf_counter() - wall0,
              "status": overall_status(rows), "part": part, "diagram": diagram,
              "overrides": list(overrides), "jobs": workers, "command": command}
    if studies:
        report["studies"] = studies
    report["run"] = _run_settings(paper_rows or rows)
    write_outputs(out_dir, "report", report, markdown(report, out_dir))
    return report


def write_outputs(out_dir: str, stem: str, data: Any, md: str) -> None:
    """``OUT/<stem>.json`` and ``OUT/<stem>.md``, each written whole or not at all (to a
    temporary name, then renamed), so an interrupted report leaves no half file."""
    from rastflow.files import atomic_write

    text = json.dumps(data, indent=2, default=_json_default) + "\n"
    for name, content in ((f"{stem}.json", text), (f"{stem}.md", md)):
        def write(tmp, content=content):
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(content)
        atomic_write(os.path.join(out_dir, name), write)


def make_output_folder(out_dir: str) -> None:
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"cannot create the output folder {out_dir}: {exc.strerror}") \
            from None


def run_cases(cases: Sequence[Case], jobs: int | None,
              on_progress: Callable[[float], None] | None) -> tuple[list[dict[str, Any]], int]:
    """:func:`run_case` over ``cases`` in a process pool (``jobs`` workers, default one per
    case up to one per core); ``on_progress`` gets the mean progress. Returns the rows and
    the number of workers."""
    from rastflow.runs.pool import default_workers, run_jobs

    workers = default_workers(len(cases)) if jobs is None else max(1, min(jobs, len(cases)))
    done = [0.0] * len(cases)

    def progress(index: int, fraction: float) -> None:
        done[index] = fraction
        if on_progress is not None:
            on_progress(sum(done) / len(done))

    return run_jobs(run_case, cases, max_workers=workers, on_progress=progress), workers


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def _pressure(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ranges = [r["pressure_bar"] for r in rows if "pressure_bar" in r]
    sets = [r.get("pressure_set_bar") for r in rows if r.get("pressure_set_bar") is not None]
    out = {"set": sets[0] if sets else None,
           "min": min((p["min"] for p in ranges), default=None),
           "max": max((p["max"] for p in ranges), default=None)}
    return out


def overall_status(rows: list[dict[str, Any]]) -> str:
    kinds = {r["error"]["kind"] for r in rows if "error" in r}
    if "diagram" in kinds:
        return "invalid"
    if kinds:
        return "error"
    return "pass" if all(r["pass"] for r in rows) else "fail"


def _run_settings(rows: list[dict[str, Any]]) -> dict[str, Any]:
    keys = ("solver", "dt", "rtol", "max_step", "log_rate_hz", "backend",
            "backend_requested", "controller")
    out: dict[str, Any] = {}
    for key in keys:
        seen = []
        for r in rows:
            if r.get(key) is not None and r[key] not in seen:
                seen.append(r[key])
        out[key] = seen[0] if len(seen) == 1 else (seen or None)
    return out
