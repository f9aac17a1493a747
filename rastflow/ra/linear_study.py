"""The RA tension loop's linear analysis at each Table 1 row: ``rastflow report linear``.

For every ``table1_*.yaml`` scenario beside the diagram, two operating points:

* **at rest**: the diagram's own start (``initial: steady``), the row's set tension held
  with the cable end still;
* **paying out at the row's peak speed**: the frozen-speed equilibrium, the rest under the
  inputs held at the first time after the ramp-in where the cable-end velocity (the
  ``cable_speed`` alias) peaks outwards (a quarter or three quarters of a heave period).

At each: the loop opened at the tension controller's measured-tension input
(:data:`LOOP_PORT`, ``--open-at``), with its gain and phase margins and crossover, and the
closed loop from the controller's set-point input (:data:`SETPOINT_PORT`) to the cable
tension, with its -3 dB bandwidth. Then the root locus of the closed loop's poles over the
acceleration feedforward gain ``k_a`` at the first row's rest, with the crossing into the
right half plane refined by Brent's method.

The data side only (:func:`linear_rows`, :func:`ka_locus`); :func:`markdown` and
:func:`bode_overlay` turn it into text and a figure.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rastflow.errors import Location
from rastflow.files import lay_out_tight

#: where the tension loop is opened: the PI controller's measured-tension input
LOOP_PORT = "secondary/tension_pi.F_m"
#: the closed loop's input for the bandwidth: the PI controller's set-point input
SETPOINT_PORT = "secondary/tension_pi.F_set"
#: the frozen-speed solve's continuation: times from the cable end's standstill (0) to its
#: peak (1), in quarter periods
PAYOUT_STEPS = (0.25, 0.5, 0.75, 1.0)
LBF = 4.4482216152605
FTPS = 0.3048


@dataclass(frozen=True)
class LinearCase:
    """One Table 1 row to analyse; picklable, so a worker process can load it itself."""

    name: str
    diagram: str
    scenario: str
    overrides: tuple[str, ...] = ()
    open_at: str = LOOP_PORT
    setpoint: str = SETPOINT_PORT
    #: also the frozen-speed point (paying out at the peak speed)
    payout: bool = True


def payout_time(model, frequency: float, ramp_time: float) -> float:
    """The first time at or after ``ramp_time`` where ``cable_speed`` peaks outwards (> 0)
    for a sine heave of ``frequency``: one of the quarter points ``(k + 1/4) / f`` and
    ``(k + 3/4) / f``, whichever the diagram's sign convention makes positive."""
    from rastflow.analysis.equivalent import Equivalent, z_of

    z = z_of(model)
    k = math.floor(ramp_time * frequency)
    candidates = sorted(t for j in (k, k + 1) for t in ((j + 0.25) / frequency,
                                                        (j + 0.75) / frequency)
                        if t >= ramp_time)
    for t in candidates:
        eq = Equivalent(model, t=t, outputs=("cable_speed",))
        eq.at(z)
        _f, y = eq.evaluate(z, np.zeros(0))
        if float(y[0]) > 0.0:
            return t
    raise ValueError("the cable-end velocity never peaks outwards at a quarter point")


def _loop_point(model, case: LinearCase, z, t: float) -> dict[str, Any]:
    from rastflow.analysis.linear import bandwidth, linearize, loop_gain, margins, modes

    opened = linearize(model, open_at=case.open_at, at=z, t=t)
    m = margins(loop_gain(opened))
    closed = linearize(model, inputs=[case.setpoint], outputs=["tension"], at=z, t=t)
    moving = [md for md in modes(closed) if md["frequency_hz"] > 1e-3]
    least = min(moving, key=lambda md: md["damping"]) if moving else None
    return {"t_s": t, **m, "bandwidth_hz": bandwidth(closed),
            "stable": all(md["stable"] for md in moving),
            "least_damped": least,
            "kinks": [f"{k['row']}/{k['column']}" for k in opened.kinks]}


def linear_row(case: LinearCase, progress: Callable[[float], None] | None = None
               ) -> dict[str, Any]:
    """The row's two operating points; an error comes back in ``row["error"]``."""
    from rastflow.analysis.equivalent import state_names, z_of
    from rastflow.analysis.steady import steady_state
    from rastflow.api import load
    from rastflow.errors import RastflowError
    from rastflow.ra.cases import read_param

    row: dict[str, Any] = {"case": case.name, "scenario": case.scenario}
    try:
        model = load(case.diagram, case.overrides, case.scenario)
        row["load_notes"] = list(model.spec.notes)      # printed by the CLI, as `run` does
        where = Location(case.diagram)
        tension = read_param(model, "tension_set", "N", where)
        speed = read_param(model, "v_peak", "m/s", where)
        frequency = read_param(model, "heave_rate", "Hz", where)
        ramp = read_param(model, "ramp_time", "s", where, required=False) or 0.0
        row.update(tension_lbf=tension / LBF, peak_speed_ftps=speed / FTPS)
        row["rest"] = _loop_point(model, case, z_of(model), 0.0)
        if progress:
            progress(0.5)
        if not case.payout:
            return row
        t_out = payout_time(model, frequency, ramp)
        pins = tuple(model.simulation.get("pin") or ())
        # continuation from the cable end's last standstill (a quarter period before) to
        # the peak: each rest is the next one's first guess, so Newton never starts from
        # a still drum against a cable paying out at full speed
        z = z_of(model)
        for fraction in PAYOUT_STEPS:
            point = steady_state(model, pin=pins, x_guess=z,
                                 t0=t_out - (1.0 - fraction) / (4.0 * frequency))
            z = point.z
        row["payout"] = _loop_point(model, case, point.z, t_out)
        names = state_names(model)
        drum = next((i for i, n in enumerate(names) if n.endswith("drum.theta_dot")), None)
        if drum is not None:
            row["payout"]["drum_speed_rad_s"] = float(point.z[drum])
    except (RastflowError, ValueError) as exc:
        row["error"] = {"kind": "analysis", "where": case.scenario,
                        "message": getattr(exc, "message", str(exc))}
    if progress:
        progress(1.0)
    return row


def linear_rows(cases: Sequence[LinearCase], jobs: int | None = None,
                on_progress: Callable[[float], None] | None = None, payout: bool = True
                ) -> list[dict[str, Any]]:
    """:func:`linear_row` of every case, in a process pool (``payout=False``: the rest
    only)."""
    import dataclasses

    from rastflow.runs.pool import default_workers, run_jobs

    cases = [dataclasses.replace(c, payout=payout and c.payout) for c in cases]
    workers = default_workers(len(cases)) if jobs is None else max(1, min(jobs, len(cases)))
    done = [0.0] * len(cases)

    def progress(index: int, fraction: float) -> None:
        done[index] = fraction
        if on_progress is not None:
            on_progress(0.7 * sum(done) / len(done))

    return run_jobs(linear_row, list(cases), max_workers=workers, on_progress=progress)


def _rightmost(model) -> tuple[complex, list[dict[str, Any]]]:
    from rastflow.analysis.equivalent import z_of
    from rastflow.analysis.linear import linearize, modes
    from rastflow.views.linear import STRUCTURAL

    sys = linearize(model, at=z_of(model))
    moving = [m for m in modes(sys) if math.hypot(*m["pole"]) > STRUCTURAL]
    top = max(moving, key=lambda m: m["pole"][0])
    return complex(*top["pole"]), top["states"]


def ka_locus(case: LinearCase, values: Sequence[float]) -> dict[str, Any]:
    """The closed loop's rightmost pole over ``k_a`` at ``case``'s rest (each value a model
    loaded with ``--set k_a=...``, so its steady start moves with it) and the crossing into
    the right half plane, refined to 1e-4 by Brent's method."""
    from scipy.optimize import brentq

    from rastflow.api import load

    def at(value: float) -> tuple[complex, list[dict[str, Any]]]:
        return _rightmost(load(case.diagram, case.overrides + (f"k_a={value!r}",),
                               case.scenario))

    rows = []
    for value in values:
        pole, states = at(float(value))
        rows.append({"k_a": float(value), "pole": [pole.real, pole.imag],
                     "frequency_hz": abs(pole) / (2 * math.pi), "states": states})
    crossing = None
    for a, b in zip(rows, rows[1:], strict=False):
        if a["pole"][0] < 0.0 <= b["pole"][0]:
            x = brentq(lambda v: at(v)[0].real, a["k_a"], b["k_a"], xtol=1e-4)
            pole, states = at(x)
            crossing = {"k_a": float(x), "frequency_hz": abs(pole) / (2 * math.pi),
                        "states": states}
            break
    return {"rows": rows, "crossing": crossing}


# -- text and figures ---------------------------------------------------------------------

def _fmt(value: float, spec: str) -> str:
    return "inf" if value is None or not math.isfinite(value) else format(value, spec)


def markdown(report: dict[str, Any]) -> str:
    lines = ["# The RA tension loop, linearized at each Table 1 row", "",
             f"Diagram `{report['diagram']}`; the loop opened at `{report['open_at']}` "
             f"(L = -G, closed loop 1/(1+L)); the bandwidth is the -3 dB point of the "
             f"closed loop from `{report['setpoint']}` to the cable tension.", "",
             "At rest: the row's set tension, the cable end still. Paying out: the "
             "frozen-speed equilibrium at the row's peak cable speed (inputs held at the "
             "time given).", "",
             "| row | tension [lbf] | peak speed [ft/s] | rest: GM [dB] @ [Hz] | PM [deg] @ "
             "[Hz] | bandwidth [Hz] | paying out: t [s] | GM [dB] @ [Hz] | PM [deg] @ [Hz] "
             "| bandwidth [Hz] |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in report["rows"]:
        if "error" in row:
            lines.append(f"| {row['case']} | error: {row['error']['message']} |"
                         + " |" * 8)
            continue
        r, p = row["rest"], row["payout"]
        lines.append(
            f"| {row['case']} | {row['tension_lbf']:.0f} | {row['peak_speed_ftps']:.1f} | "
            f"{_fmt(r['gain_margin_db'], '.1f')} @ {_fmt(r['phase_crossover_hz'], '.1f')} | "
            f"{_fmt(r['phase_margin_deg'], '.1f')} @ {_fmt(r['gain_crossover_hz'], '.2f')} | "
            f"{_fmt(r['bandwidth_hz'], '.2f')} | {p['t_s']:.3f} | "
            f"{_fmt(p['gain_margin_db'], '.1f')} @ {_fmt(p['phase_crossover_hz'], '.1f')} | "
            f"{_fmt(p['phase_margin_deg'], '.1f')} @ {_fmt(p['gain_crossover_hz'], '.2f')} | "
            f"{_fmt(p['bandwidth_hz'], '.2f')} |")
    good = [row for row in report["rows"] if "error" not in row]
    if len(good) > 1:
        gm = [row["rest"]["gain_margin_db"] for row in good]
        pm = [row["rest"]["phase_margin_deg"] for row in good]
        if all(map(math.isfinite, gm + pm)) and max(gm) - min(gm) < 0.5 and \
                max(pm) - min(pm) < 0.5:
            times = {round(row["payout"]["t_s"], 6) for row in good}
            lines += ["", f"The rows agree closely (at rest: GM {min(gm):.3f} to "
                          f"{max(gm):.3f} dB, PM {min(pm):.3f} to {max(pm):.3f} deg) although "
                          f"the tension changes {good[0]['tension_lbf']:.0f} to "
                          f"{good[-1]['tension_lbf']:.0f} lbf: the supply holds p_s, so the "
                          f"motor's torque per unit stroke, V_phi (p_s - p0), is the same at "
                          f"every tension; the tension moves the stroke the motor holds, not "
                          f"the loop's gain (the point of secondary control)."
                          + (" The pay-out point is at the same time in every row: the heave "
                             "profiles share their period; only their amplitude follows the "
                             "row's peak speed." if len(times) == 1 else "")]
    kinks = sorted({k for row in report["rows"] if "error" not in row
                    for part in ("rest", "payout") for k in row[part]["kinks"]})
    if kinks:
        lines += ["", "Not differentiable at these points (the matrices hold the mean of "
                      "the one-sided slopes): " + ", ".join(f"`{k}`" for k in kinks) + "."]
    locus = report.get("k_a_locus")
    if locus:
        lines += ["", f"## Root locus over `k_a` ({report['rows'][0]['case']}, at rest)", "",
                  "| k_a | rightmost pole [1/s] | frequency [Hz] | states |",
                  "|---|---|---|---|"]
        for r in locus["rows"]:
            states = ", ".join(f"`{s['state']}`" for s in r["states"][:3])
            lines.append(f"| {r['k_a']:g} | {r['pole'][0]:.4g} ± {abs(r['pole'][1]):.4g}j | "
                         f"{r['frequency_hz']:.3g} | {states} |")
        c = locus["crossing"]
        lines.append("")
        if c:
            lines.append(f"The cable-drum loop crosses into the right half plane at k_a = "
                         f"{c['k_a']:.3f}, a {c['frequency_hz']:.1f} Hz mode of "
                         + ", ".join(f"`{s['state']}`" for s in c["states"][:4]) + ".")
        else:
            lines.append("No crossing into the right half plane over this range of k_a.")
    from rastflow.ra.report_md import override_notes

    notes = override_notes(report["rows"])
    lines += ([""] + notes if notes else []) + [
        "", f"Wall time {report['wall_s']:.1f} s on {report['jobs']} process(es).", ""]
    return "\n".join(lines)


def bode_overlay(report: dict[str, Any], path: str, cases: Sequence[LinearCase]) -> None:
    """|L| and its phase at every row's rest, one figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rastflow.analysis.equivalent import z_of
    from rastflow.analysis.linear import frequency_response, linearize, loop_gain
    from rastflow.api import load

    f = np.logspace(-2, 3, 600)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for case, row in zip(cases, report["rows"], strict=True):
        if "error" in row:
            continue
        model = load(case.diagram, case.overrides, case.scenario)
        loop = loop_gain(linearize(model, open_at=case.open_at, at=z_of(model)))
        h = frequency_response(loop, f)[:, 0, 0]
        tag = f"{row['tension_lbf']:.0f} lbf"
        ax_m.semilogx(f, 20 * np.log10(np.maximum(np.abs(h), 1e-300)), label=tag)
        ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(h))), label=tag)
    ax_m.axhline(0.0, color="0.6", lw=0.8)
    ax_p.axhline(-180.0, color="0.6", lw=0.8)
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("phase of L [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    ax_m.set_title("tension loop gain at rest, each Table 1 row")
    ax_m.legend(fontsize=7)
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    lay_out_tight(fig)
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def run_linear_report(diagram: str, out_dir: str, overrides: Sequence[str] = (),
                      jobs: int | None = None, open_at: str = LOOP_PORT,
                      on_progress: Callable[[float], None] | None = None,
                      ka_values: Sequence[float] = tuple(np.round(np.arange(0.0, 1.51, 0.1),
                                                                  10))) -> dict[str, Any]:
    """Linearize every Table 1 row (both operating points), the k_a locus; write
    ``linear.json``, ``linear.md``, ``linear_bode.png`` and ``linear_ka_locus.png``."""
    import glob
    import time

    from rastflow.files import atomic_write, check_writable
    from rastflow.ra.cases import ReportError, nominal_key, scenario_folder

    wall0 = time.perf_counter()
    folder = scenario_folder(diagram)
    tables = sorted(glob.glob(os.path.join(folder, "table1_*.yaml")), key=nominal_key)
    if not tables:
        raise ReportError(f"no Table 1 scenarios (table1_*.yaml) in {folder}")
    names = ["linear.json", "linear.md", "linear_bode.png", "linear_ka_locus.png"]
    check_writable(out_dir, names)
    cases = [LinearCase(os.path.splitext(os.path.basename(p))[0], diagram, p,
                        tuple(overrides), open_at) for p in tables]
    rows = linear_rows(cases, jobs, on_progress)
    from rastflow.runs.pool import default_workers

    report: dict[str, Any] = {"diagram": diagram, "open_at": open_at,
                              "setpoint": SETPOINT_PORT, "overrides": list(overrides),
                              "rows": rows}
    if "error" not in rows[0]:
        report["k_a_locus"] = ka_locus(cases[0], ka_values)
    if on_progress:
        on_progress(0.95)
    report["jobs"] = default_workers(len(cases)) if jobs is None else jobs
    report["wall_s"] = time.perf_counter() - wall0
    import json

    text = json.dumps(report, indent=2, default=float) + "\n"
    md = markdown(report)
    atomic_write(os.path.join(out_dir, "linear.json"), lambda tmp: _write(tmp, text))
    atomic_write(os.path.join(out_dir, "linear.md"), lambda tmp: _write(tmp, md))
    atomic_write(os.path.join(out_dir, "linear_bode.png"),
                 lambda tmp: bode_overlay(report, tmp, cases))
    if "k_a_locus" in report:
        atomic_write(os.path.join(out_dir, "linear_ka_locus.png"),
                     lambda tmp: _locus_png(report["k_a_locus"], tmp))
    return report


def _locus_png(locus: dict[str, Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ka = [r["k_a"] for r in locus["rows"]]
    fig, (ax_r, ax_f) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    ax_r.plot(ka, [r["pole"][0] for r in locus["rows"]], "o-")
    ax_r.axhline(0.0, color="0.5", lw=0.8)
    ax_r.set_ylabel("rightmost pole, real part [1/s]")
    ax_f.plot(ka, [r["frequency_hz"] for r in locus["rows"]], "o-")
    ax_f.set_ylabel("its frequency [Hz]")
    ax_f.set_xlabel("k_a")
    if locus["crossing"]:
        for ax in (ax_r, ax_f):
            ax.axvline(locus["crossing"]["k_a"], color="C3", ls="--", lw=0.8)
        ax_r.set_title(f"closed loop crosses into the right half plane at k_a = "
                       f"{locus['crossing']['k_a']:.3f}")
    for ax in (ax_r, ax_f):
        ax.grid(True, alpha=0.3)
    lay_out_tight(fig)
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def _write(path: str, text: str) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
