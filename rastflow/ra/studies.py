"""The report's studies: sensitivity, friction form and controller rate.

Each study is a set of extra runs of the calibration case (the first Table 1 scenario) and
the landing bounce with ``--set`` overrides, measured with the same metrics as the paper's
cases (:mod:`rastflow.ra.report` runs them in its process pool, without MCAP files or plots;
their section of report.md is :func:`rastflow.ra.report_md.studies_markdown`):

``sensitivity``
    +-20 % on the friction torques (``M_m`` and ``M_w0`` together), on the tanh friction
    smoothing speeds (``v_eps_motor``, ``v_eps_drum``, ``v_eps_piston``) and on the
    acceleration feed-forward gain ``k_a``: deviation and bounce peak against the baseline.
``friction``
    the paper's observation: exact ``sign`` friction (zero-crossing events) and ``karnopp``
    stick-slip against the smoothed ``tanh`` default, with the deviation with and without
    the speed-reversal spikes.
``controller``
    every controller block discrete at 2 kHz (``controller_period=0.5 ms``) against the
    continuous (analog) controller: both must meet the limits.

A study needs the diagram to declare the parameters it varies; one that does not shows up
as a diagram error in its row, the other rows still run.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Sequence
from typing import Any

from rastflow.ra.cases import Case, ReportError, nominal_key

#: (label, ((parameter, SI unit), ...)) varied together by +-20 %
SENSITIVITY: tuple[tuple[str, tuple[tuple[str, str], ...]], ...] = (
    ("friction torques M_m, M_w0", (("M_m", "N*m"), ("M_w0", "N*m"))),
    ("friction smoothing speeds v_eps", (("v_eps_motor", "rad/s"), ("v_eps_drum", "rad/s"),
                                         ("v_eps_piston", "m/s"))),
    ("acceleration feed-forward gain k_a", (("k_a", "1"),)),
)
FACTORS = (0.8, 1.2)
FRICTION_FORMS = ("sign", "karnopp")
DISCRETE = "controller_period=0.5 ms"


def study_cases(diagram: str, folder: str, overrides: Sequence[str] = ()) -> list[Case]:
    """The study runs: a baseline pair, then each study's variants (all without MCAP)."""
    tables = sorted(glob.glob(os.path.join(folder, "table1_*.yaml")), key=nominal_key)
    bounce = os.path.join(folder, "bounce.yaml")
    if not tables or not os.path.isfile(bounce):
        raise ReportError(f"the studies need table1_*.yaml and bounce.yaml in {folder}")
    pair = (("table1", tables[0]), ("bounce", bounce))
    base = _base_values(diagram, overrides)
    cases: list[Case] = []

    def add(study: str, variant: str, extra: Sequence[str], parts=pair) -> None:
        for part, scenario in parts:
            stem = os.path.splitext(os.path.basename(scenario))[0]
            cases.append(Case(name=f"{study}/{variant}/{stem}", part=part, diagram=diagram,
                              scenario=scenario, overrides=tuple(overrides) + tuple(extra),
                              mcap=None, png=None, study=study, variant=variant))

    add("baseline", "as written", ())
    for label, params in SENSITIVITY:
        for factor in FACTORS:
            extra = [f"{name}={_scaled(base, name, unit, factor)}" for name, unit in params]
            add("sensitivity", f"{label} x{factor:g}", extra)
    for form in FRICTION_FORMS:
        add("friction", form, [f"friction={form}"], parts=pair[:1])
    add("controller", "discrete 2 kHz", [DISCRETE])
    return cases


def _base_values(diagram: str, overrides: Sequence[str]) -> dict[str, tuple[float, str]]:
    """Every diagram parameter's SI value (as the runs see it, overrides applied)."""
    from rastflow.api import load
    from rastflow.errors import RastflowError
    from rastflow.units import to_si

    model = load(diagram, overrides)
    out: dict[str, tuple[float, str]] = {}
    units = {n: u for _label, ps in SENSITIVITY for n, u in ps}
    for p in model.spec.parameters:
        if p.name in units:
            try:
                out[p.name] = (to_si(p.value.raw, units[p.name], what=p.name), units[p.name])
            except RastflowError:
                pass
    return out


def _scaled(base: dict[str, tuple[float, str]], name: str, unit: str, factor: float) -> str:
    value = base.get(name, (float("nan"), unit))[0]
    if value != value:  # not declared: let the override fail with the loader's message
        return "nan"
    text = repr(value * factor)
    return text if unit == "1" else f"{text} {unit}"


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Study rows -> ``{"baseline", "sensitivity", "friction", "controller"}``."""
    if not rows:
        return {}
    base = {r["case"].rsplit("/", 1)[1]: r for r in rows if r["study"] == "baseline"}

    def metric(r: dict[str, Any]) -> float | None:
        return r.get("deviation_lbf", r.get("peak_lbf"))

    def entry(r: dict[str, Any]) -> dict[str, Any]:
        stem = r["case"].rsplit("/", 1)[1]
        ref = base.get(stem)
        value, ref_value = metric(r), metric(ref) if ref else None
        out = {"variant": r["variant"], "case": stem, "overrides": r.get("overrides", []),
               "kind": "deviation" if "deviation_lbf" in r else "bounce peak",
               "value_lbf": value, "limit_lbf": r.get("limit_lbf"), "pass": r.get("pass"),
               "baseline_lbf": ref_value,
               "change_pct": (100.0 * (value / ref_value - 1.0)
                              if value is not None and ref_value else None),
               "deviation_no_reversal_lbf": r.get("deviation_no_reversal_lbf"),
               "tension_set_lbf": r.get("tension_set_lbf"),
               "controller": r.get("controller"), "wall_s": r.get("wall_s")}
        if "error" in r:
            out["error"] = r["error"]
        out["load_notes"] = list(r.get("load_notes", []))
        return out

    out: dict[str, Any] = {"baseline": [entry(r) for r in base.values()]}
    for study in ("sensitivity", "friction", "controller"):
        out[study] = [entry(r) for r in rows if r["study"] == study]
    tanh = base.get(next((k for k in base if k.startswith("table1")), ""), None)
    if tanh is not None:
        out["friction"].insert(0, {**entry(tanh), "variant": "tanh (as written)"})
    return out
