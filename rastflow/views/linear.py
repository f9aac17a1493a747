"""What ``rastflow linearize`` shows: the linear model's poles, margins, Bode plot and root
locus as one JSON document, a markdown summary and PNG figures.

:func:`analyse` turns a ``StateSpace`` from :func:`rastflow.analysis.linear.linearize` into
a plain dict (JSON-ready); :func:`root_locus` adds the poles against one parameter;
:func:`write_outputs` writes ``linear.json``, ``summary.md``, ``bode.png`` and
``root_locus.png`` into a folder, each file replaced atomically.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from rastflow.analysis.linear import (
    frequency_grid,
    frequency_response,
    loop_gain,
    margins,
    modes,
)
from rastflow.files import atomic_write, check_writable, lay_out_tight

#: poles slower than this (rad/s) are structural: pinned angles, free pressure levels,
#: an opened loop's integrator; they do not move with parameters and are left out of the
#: root locus's rightmost-pole search
STRUCTURAL = 1e-6


def analyse(sys, *, opened: bool, name: str) -> dict[str, Any]:
    """Poles with damping, frequency and participating states; margins of an opened loop
    (with the discrete hold's delay at crossover); the operating point and how each
    column was differentiated."""
    info: dict[str, Any] = {
        "diagram": name,
        "t": sys.t,
        "operating_point": [{"state": s, "value": float(v), "unit": u} for s, v, u in
                            zip(sys.state_labels, sys.operating_point, sys.state_units,
                                strict=True)],
        "inputs": [{"port": n, "unit": u} for n, u in zip(sys.input_labels, sys.input_units,
                                                           strict=True)],
        "outputs": [{"signal": n, "unit": u} for n, u in zip(sys.output_labels,
                                                              sys.output_units, strict=True)],
        "central_difference_columns": sorted(k for k, v in sys.derivative_method.items()
                                             if v == "central"),
        "complex_step_columns": sum(v == "complex-step"
                                    for v in sys.derivative_method.values()),
        "modes": modes(sys),
        "sample_periods_s": list(sys.sample_periods),
        "kinks": list(getattr(sys, "kinks", [])),
    }
    if opened and sys.ninputs == 1 and sys.noutputs == 1:
        m = margins(loop_gain(sys))
        if sys.sample_periods and math.isfinite(m["gain_crossover_hz"]):
            # the hold's delay of T/2 at the fastest rate, which the continuous equivalent
            # leaves out: the phase it would take from the margin
            m["hold_phase_lag_deg"] = float(np.degrees(
                np.pi * m["gain_crossover_hz"] * min(sys.sample_periods)))
        info["margins"] = m
    return info


def parse_sweep(text: str) -> tuple[str, list[str]]:
    """``PARAM=A:B:N`` -> (``PARAM``, the N values as ``--set`` texts); A and B may carry a
    unit (``k_f=1e5 N/m:4e5 N/m:7``; a unit on one of them applies to both)."""
    import re

    name, sep, spec = text.partition("=")
    parts = spec.split(":")
    if not sep or not name.strip() or len(parts) != 3:
        raise ValueError(f"--sweep {text!r}: use PARAM=A:B:N (e.g. k_a=0:1.5:16)")
    pattern = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
    ends = []
    for part in parts[:2]:
        match = pattern.match(part)
        if not match:
            raise ValueError(f"--sweep {text!r}: {part.strip()!r} is not a number")
        ends.append((float(match.group(1)), match.group(2)))
    units = {u for _v, u in ends if u}
    if len(units) > 1:
        raise ValueError(f"--sweep {text!r}: A and B in one unit, please")
    try:
        n = int(parts[2])
    except ValueError:
        raise ValueError(f"--sweep {text!r}: N must be an integer") from None
    if n < 2:
        raise ValueError(f"--sweep {text!r}: N must be at least 2")
    unit = units.pop() if units else ""
    values = np.linspace(ends[0][0], ends[1][0], n)
    return name.strip(), [f"{float(f'{v:.15g}'):g} {unit}".strip() for v in values]


def root_locus(param: str, values: Sequence[str], linear: Callable[[str], Any]
               ) -> dict[str, Any]:
    """Poles of ``linear(value)`` (a StateSpace per ``--set`` value) for each value, the
    rightmost non-structural pole at each, and where it crosses into the right half plane
    (linear interpolation between the two values that bracket the crossing)."""
    rows = []
    for value in values:
        sys = linear(value)
        eig = np.linalg.eigvals(np.asarray(sys.A)) if sys.nstates else np.zeros(0)
        moving = [lam for lam in eig if abs(lam) > STRUCTURAL]
        top = max(moving, key=lambda lam: lam.real) if moving else complex("nan")
        part = [m for m in modes(sys) if complex(*m["pole"]) == top or
                (abs(m["pole"][0] - top.real) < 1e-9 * max(abs(top), 1) and
                 abs(m["pole"][1] - abs(top.imag)) < 1e-9 * max(abs(top), 1))]
        rows.append({"value": value, "number": _number(value),
                     "poles": [[float(lam.real), float(lam.imag)] for lam in eig],
                     "rightmost": [float(top.real), float(top.imag)],
                     "rightmost_hz": float(abs(top) / (2 * np.pi)),
                     "rightmost_states": part[0]["states"] if part else []})
    crossing = None
    for a, b in zip(rows, rows[1:], strict=False):
        ra, rb = a["rightmost"][0], b["rightmost"][0]
        if ra < 0 <= rb or rb < 0 <= ra:
            x = a["number"] + (b["number"] - a["number"]) * (-ra) / (rb - ra)
            crossing = {"between": [a["value"], b["value"]], "interpolated": float(x),
                        "states": b["rightmost_states"] if rb >= 0 else a["rightmost_states"],
                        "frequency_hz": b["rightmost_hz"] if rb >= 0 else a["rightmost_hz"]}
            break
    return {"parameter": param, "rows": rows, "crossing": crossing}


def _number(value: str) -> float:
    return float(value.split()[0])


def summary_lines(info: dict[str, Any]) -> list[str]:
    """The markdown summary (also what the CLI prints)."""
    lines = [f"# Linear model of `{info['diagram']}`", ""]
    lines.append(f"Operating point at t = {info['t']:g} s; inputs: "
                 + (", ".join(f"`{i['port']}` [{i['unit']}]" for i in info["inputs"]) or "none")
                 + "; outputs: "
                 + (", ".join(f"`{o['signal']}` [{o['unit']}]" for o in info["outputs"])
                    or "none") + ".")
    central = info["central_difference_columns"]
    lines.append(f"Derivatives: {info['complex_step_columns']} columns by complex step, "
                 f"{len(central)} by central differences"
                 + (f" ({', '.join(f'`{c}`' for c in central[:8])}"
                    + (" ..." if len(central) > 8 else "") + ")" if central else "") + ".")
    if info.get("kinks"):
        lines.append("Not differentiable here (one-sided slopes differ; the matrices hold "
                     "their mean, and a small-signal run follows neither side exactly): "
                     + "; ".join(f"d`{k['row']}`/d`{k['column']}` {k['forward']:.4g} "
                                 f"above, {k['backward']:.4g} below" for k in info["kinks"][:6])
                     + (" ..." if len(info["kinks"]) > 6 else "") + ".")
    if info["sample_periods_s"]:
        lines.append("Discrete blocks (every " + ", ".join(f"{p:g} s" for p in
                                                           info["sample_periods_s"])
                     + ") enter as continuous equivalents; the hold's delay of T/2 is "
                       "left out.")
    lines += ["", "## Modes", "",
              "| pole [1/s] | damping | frequency [Hz] | states taking part |",
              "|---|---|---|---|"]
    for m in info["modes"]:
        re_, im = m["pole"]
        pole = f"{re_:.4g}" + (f" ± {im:.4g}j" if im else "")
        states = ", ".join(f"`{s['state']}` {s['participation']:.2f}" for s in m["states"])
        lines.append(f"| {pole} | {m['damping']:.3f} | {m['frequency_hz']:.4g} | {states} |")
    if "margins" in info:
        m = info["margins"]
        lines += ["", "## Loop margins (L = -G, closed loop 1/(1+L))", "",
                  f"- gain margin {m['gain_margin_db']:.3g} dB at "
                  f"{m['phase_crossover_hz']:.4g} Hz",
                  f"- phase margin {m['phase_margin_deg']:.3g} deg at "
                  f"{m['gain_crossover_hz']:.4g} Hz (gain crossover: the loop's bandwidth)"]
        if "hold_phase_lag_deg" in m:
            lines.append(f"- the discrete hold would take about {m['hold_phase_lag_deg']:.2g} "
                         f"deg more at the gain crossover (T/2 delay)")
    if "root_locus" in info:
        rl = info["root_locus"]
        lines += ["", f"## Root locus over `{rl['parameter']}`", "",
                  "| value | rightmost pole [1/s] | frequency [Hz] | states |", "|---|---|---|---|"]
        for row in rl["rows"]:
            re_, im = row["rightmost"]
            states = ", ".join(f"`{s['state']}`" for s in row["rightmost_states"][:3])
            lines.append(f"| {row['value']} | {re_:.4g} ± {abs(im):.4g}j | "
                         f"{row['rightmost_hz']:.4g} | {states} |")
        c = rl["crossing"]
        lines.append("")
        lines.append(f"Crosses into the right half plane at `{rl['parameter']}` ≈ "
                     f"{c['interpolated']:.4g} (between {c['between'][0]} and "
                     f"{c['between'][1]}, interpolated), a {c['frequency_hz']:.3g} Hz mode of "
                     + ", ".join(f"`{s['state']}`" for s in c["states"][:3]) + "."
                     if c else "No crossing into the right half plane over this range.")
    return lines


def bode_figure(sys, path: str, *, opened: bool) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = loop_gain(sys) if opened else sys
    f = frequency_grid(shown, 800)
    h = frequency_response(shown, f)
    fig, (ax_m, ax_p) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for i in range(h.shape[1]):
        for j in range(h.shape[2]):
            tag = ("L" if opened else
                   f"{shown.output_labels[i]} / {shown.input_labels[j]}")
            ax_m.semilogx(f, 20 * np.log10(np.maximum(np.abs(h[:, i, j]), 1e-300)), label=tag)
            ax_p.semilogx(f, np.degrees(np.unwrap(np.angle(h[:, i, j]))), label=tag)
    ax_m.set_ylabel("magnitude [dB]")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("frequency [Hz]")
    if opened:
        m = margins(shown)
        ax_m.axhline(0.0, color="0.6", lw=0.8)
        ax_p.axhline(-180.0, color="0.6", lw=0.8)
        if math.isfinite(m["gain_crossover_hz"]):
            ax_m.axvline(m["gain_crossover_hz"], color="C3", lw=0.8, ls="--")
        ax_m.set_title(f"loop gain: GM {m['gain_margin_db']:.3g} dB, "
                       f"PM {m['phase_margin_deg']:.3g} deg")
    ax_m.legend(fontsize=7)
    ax_m.grid(True, which="both", alpha=0.3)
    ax_p.grid(True, which="both", alpha=0.3)
    lay_out_tight(fig)
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def locus_figure(rl: dict[str, Any], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    values = [r["number"] for r in rl["rows"]]
    cmap = plt.get_cmap("viridis")
    lo, hi = min(values), max(values)
    for r in rl["rows"]:
        poles = np.array([p for p in r["poles"] if math.hypot(*p) > STRUCTURAL])
        if poles.size:
            shade = cmap((r["number"] - lo) / (hi - lo) if hi > lo else 0.5)
            ax.plot(poles[:, 0], poles[:, 1], "x", color=shade, ms=5)
    ax.axvline(0.0, color="0.5", lw=0.8)
    ax.set_xlabel("real [1/s]")
    ax.set_ylabel("imaginary [1/s]")
    ax.set_title(f"poles against {rl['parameter']} ({rl['rows'][0]['value']} to "
                 f"{rl['rows'][-1]['value']}, dark to light)")
    ax.set_xscale("symlog", linthresh=10.0)
    ax.grid(True, alpha=0.3)
    lay_out_tight(fig)
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def write_outputs(out: str, info: dict[str, Any], sys, *, opened: bool) -> list[str]:
    """Write the JSON, the summary and the figures into ``out``; returns the paths."""
    names = ["linear.json", "summary.md"]
    if sys.ninputs and sys.noutputs:
        names.append("bode.png")
    if "root_locus" in info:
        names.append("root_locus.png")
    check_writable(out, names)
    written = []
    for name in names:
        path = os.path.join(out, name)
        if name == "linear.json":
            text = json.dumps(info, indent=2, allow_nan=True)
            atomic_write(path, lambda tmp, text=text: _text(tmp, text + "\n"))
        elif name == "summary.md":
            text = "\n".join(summary_lines(info)) + "\n"
            atomic_write(path, lambda tmp, text=text: _text(tmp, text))
        elif name == "bode.png":
            atomic_write(path, lambda tmp: bode_figure(sys, tmp, opened=opened))
        else:
            atomic_write(path, lambda tmp: locus_figure(info["root_locus"], tmp))
        written.append(path)
    return written


def _text(path: str, text: str) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)


__all__ = ["analyse", "parse_sweep", "root_locus", "summary_lines", "write_outputs"]
