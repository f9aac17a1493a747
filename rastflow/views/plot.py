"""Stacked time plots of logged signals: :func:`plot_runs`.

One axis per signal, all sharing the time axis; several runs are overlaid, one colour per
run, with a legend naming each run by its file stem. Values stay SI unless a display unit is
asked for (``units={"N": "lbf"}`` or ``{"cable.tension": "kN"}``); the axis always names its
unit. Limit bands shade the allowed range of a signal.

matplotlib is imported inside :func:`plot_runs` only, and drawn through a bare
``matplotlib.figure.Figure`` (Agg canvas): no pyplot, no global backend switch, no window.
"""

from __future__ import annotations

import difflib
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from rastflow.recording.result import Result

Bound = float | str | None
"""One side of a limit band: SI float, quantity string (``"800 lbf"``) or None (open)."""

#: height of one signal axis and of the figure's margins, inches.
AXIS_HEIGHT_IN, MARGIN_IN, WIDTH_IN = 1.9, 1.1, 9.0
PNG_DPI = 150
BAND_COLOUR = "#2e7d32"


@dataclass(frozen=True)
class Limit:
    """A band ``lo <= signal <= hi`` to shade; either side may be open (None)."""

    signal: str
    lo: Bound
    hi: Bound


def save_figure(fig: Any, path: str | os.PathLike[str]) -> str:
    """Save ``fig`` whole or not at all: to a temporary name, then renamed (the format from
    the file's extension, .png when it has none)."""
    from rastflow.files import atomic_write

    path = os.fspath(path)
    fmt = os.path.splitext(path)[1].lstrip(".").lower() or "png"
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=PNG_DPI, format=fmt))
    return path


def envelope(t: np.ndarray, *series: np.ndarray, bins: int = 3000) -> tuple[np.ndarray, ...]:
    """``(t, *series)`` thinned for drawing: in each of ``bins`` equal runs of samples keep
    the first sample and the samples of each series' minimum and maximum, in time order, so
    a millisecond spike stays on a 38 s plot (a figure is ~1400 pixels wide; 76 000 points a
    line only cost drawing time). Short series come back unchanged."""
    n = t.shape[0]
    if n <= 4 * bins:
        return (t, *series)
    edges = np.linspace(0, n, bins + 1).astype(np.int64)
    keep = [edges[:-1], [n - 1]]
    for y in series:
        for fn in (np.minimum, np.maximum):
            # index of each bin's extreme: reduceat on the values, then locate it
            ext = fn.reduceat(y, edges[:-1])
            hit = y == np.repeat(ext, np.diff(edges))
            first = np.flatnonzero(hit)
            bin_of = np.searchsorted(edges, first, side="right") - 1
            keep.append(first[np.unique(bin_of, return_index=True)[1]])
    idx = np.unique(np.concatenate(keep))
    return (t[idx], *(y[idx] for y in series))


def parse_limit(spec: str) -> Limit:
    """``"cable.tension=3558:4448"`` or ``"tension=800 lbf:1000 lbf"`` -> :class:`Limit`.

    Bare numbers are in the signal's logged (SI) unit; a quantity string names its own unit.
    One side may be left empty (``"cable.tension=:4448"``). Raises ``ValueError``.
    """
    name, sep, band = spec.partition("=")
    if not sep or not name.strip() or band.count(":") != 1:
        raise ValueError(f"limit `{spec}` must look like SIGNAL=LO:HI, e.g. "
                         f"`cable.tension=800 lbf:1000 lbf`")
    lo, hi = (side.strip() or None for side in band.split(":"))
    if lo is None and hi is None:
        raise ValueError(f"limit `{spec}` gives neither a lower nor an upper bound")
    return Limit(name.strip(), lo, hi)


def parse_unit(spec: str) -> tuple[str, str]:
    """``"N:lbf"`` (every signal in N shown in lbf) or ``"cable.tension:kN"`` -> pair."""
    what, sep, unit = spec.partition(":")
    if not sep or not what.strip() or not unit.strip():
        raise ValueError(f"display unit `{spec}` must look like FROM:TO (`N:lbf`, "
                         f"`m^3/s:L/min`) or SIGNAL:TO (`cable.tension:kN`)")
    return what.strip(), unit.strip()


def resolve_signal(result: Result, name: str) -> str:
    """The logged signal ``name`` means in ``result``: itself, or the diagram alias it names.

    Accepts ``cable.tension``, ``/cable.tension`` (a Foxglove path), ``primary.pump.q`` and
    aliases recorded in the run's ``aliases`` metadata (``tension`` -> ``cable.tension``).
    Raises ``KeyError`` with a did-you-mean.
    """
    from rastflow.recording.result import normalize_signal_name

    aliases = _aliases(result)
    if name in result and name not in aliases:
        return normalize_signal_name(name)
    target = aliases.get(name)
    if target is not None and target in result:
        return normalize_signal_name(target)
    known = list(result.names) + list(aliases)
    near = difflib.get_close_matches(normalize_signal_name(name), known, n=1)
    hint = f"; did you mean `{near[0]}`?" if near else ""
    where = f" in {result.path}" if result.path else ""
    raise KeyError(f"no logged signal or alias `{name}`{where}{hint}")


def _aliases(result: Result) -> dict[str, str]:
    try:
        aliases = json.loads(result.metadata.get("aliases") or "{}")
    except ValueError:
        return {}
    return {str(k): str(v) for k, v in aliases.items()} if isinstance(aliases, dict) else {}


def _load(run: str | os.PathLike[str] | Result) -> Result:
    from rastflow.recording import read_mcap
    from rastflow.recording.result import Result

    return run if isinstance(run, Result) else read_mcap(run)


def run_labels(results: Sequence[Result]) -> list[str]:
    """One legend label per run: the file stem, with parent folders where stems repeat."""
    paths = [os.path.abspath(r.path) if r.path else None for r in results]
    labels = []
    for i, path in enumerate(paths):
        if path is None:
            labels.append(f"run {i + 1}")
            continue
        stem = os.path.splitext(os.path.basename(path))[0]
        if sum(1 for p in paths if p and os.path.splitext(os.path.basename(p))[0] == stem) > 1:
            stem = os.path.join(os.path.basename(os.path.dirname(path)), stem)
        labels.append(stem)
    return labels


def _convert(values: np.ndarray, unit: str, target: str, what: str) -> np.ndarray:
    if target == unit:
        return values
    from rastflow.errors import UnitError
    from rastflow.units import registry

    ureg = registry()
    try:
        src = ureg.Quantity(values, ureg.dimensionless if unit in ("", "1") else unit)
        return np.asarray(src.to(ureg.dimensionless if target in ("", "1") else target)
                          .magnitude, dtype=float)
    except Exception as exc:
        from rastflow.units import unit_hint

        hint = unit_hint(target)
        raise UnitError(f"cannot show {what} (in {unit or '1'}) in {target}: "
                        f"{str(exc).splitlines()[0]}{'; ' + hint if hint else ''}") from None


def _bound_si(bound: Bound, unit: str, what: str) -> float | None:
    if bound is None:
        return None
    from rastflow.units import to_si

    return to_si(bound, unit or "1", what=what)


def plot_runs(runs: Sequence[str | os.PathLike[str] | Result], signals: Sequence[str],
              out: str | os.PathLike[str], limits: Mapping[str, tuple[Bound, Bound]] |
              Sequence[Limit] | None = None, units: Mapping[str, str] | None = None,
              title: str | None = None) -> str:
    """Draw ``signals`` of ``runs`` as stacked time plots into ``out``; return its path.

    Parameters
    ----------
    runs
        MCAP files (or :class:`~rastflow.recording.result.Result` objects); overlaid, one
        colour each.
    signals
        One axis each, top to bottom: ``block.port`` names or the run's aliases.
    out
        Image file; the format follows the suffix (``.png``, ``.svg``, ``.pdf``).
    limits
        ``{signal: (lo, hi)}`` or :class:`Limit` objects: shade ``lo..hi`` on that axis.
        Floats are SI (the signal's logged unit); strings carry a unit (``"800 lbf"``);
        ``None`` leaves that side open.
    units
        Display units: ``{"N": "lbf"}`` shows every signal logged in N in lbf;
        ``{"cable.tension": "kN"}`` only that signal (a signal entry wins).
    title
        Figure title (default: the diagram name, and the run for a single run).

    Raises ``KeyError`` for an unknown signal (with a did-you-mean), ``UnitError`` for a bad
    unit or limit, ``ValueError`` for an unsupported file type or empty selections.
    """
    if not runs:
        raise ValueError("plot_runs needs at least one run")
    if not signals:
        raise ValueError("plot_runs needs at least one signal")
    results = [_load(r) for r in runs]
    labels = run_labels(results)
    names = [resolve_signal(results[0], s) for s in signals]
    for result in results[1:]:
        for s in signals:
            resolve_signal(result, s)
    units = dict(units or {})
    bands = _bands(results[0], limits, names, signals)

    from matplotlib.figure import Figure

    out = os.fspath(out)
    fig = Figure(figsize=(WIDTH_IN, AXIS_HEIGHT_IN * len(names) + MARGIN_IN),
                 layout="constrained")
    suffix = os.path.splitext(out)[1].lstrip(".").lower()
    if suffix not in fig.canvas.get_supported_filetypes():
        raise ValueError(f"cannot write a plot as `.{suffix}`; use .png, .svg or .pdf")
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    colours = [f"C{i % 10}" for i in range(len(results))]
    t_lo, t_hi = np.inf, -np.inf
    for ax, asked, name in zip(axes, signals, names, strict=True):
        unit = results[0].unit(name)
        shown = units.get(asked, units.get(name, units.get(unit, unit)))
        for result, label, colour in zip(results, labels, colours, strict=True):
            key = resolve_signal(result, asked)
            values = _convert(result[key], result.unit(key), shown, f"`{key}`")
            t = result.t_of(key)
            if t.size:
                t_lo, t_hi = min(t_lo, t[0]), max(t_hi, t[-1])
            ax.plot(*envelope(t, values), color=colour, linewidth=1.1, label=label)
        heading = name if _normalize(asked) == name else f"{asked} ({name})"
        ax.set_title(heading, loc="left", fontsize=10)
        ax.set_ylabel(f"[{shown or '1'}]")
        ax.grid(True, linewidth=0.4, alpha=0.5)
        if name in bands:
            _draw_band(ax, bands[name], unit, shown)
    axes[-1].set_xlabel("t [s]")
    if np.isfinite(t_lo) and t_hi > t_lo:
        axes[-1].set_xlim(t_lo, t_hi)
    if len(results) > 1:
        handles, texts = axes[0].get_legend_handles_labels()
        runs_only = [(h, s) for h, s in zip(handles, texts, strict=True) if s in labels]
        fig.legend([h for h, _ in runs_only], [s for _, s in runs_only],
                   loc="outside lower center", ncols=min(len(results), 4), frameon=False)
    fig.suptitle(title if title is not None else _default_title(results, labels),
                 fontsize=11)
    save_figure(fig, out)
    return out


def _normalize(name: str) -> str:
    from rastflow.recording.result import normalize_signal_name

    return normalize_signal_name(name)


def _default_title(results: Sequence[Result], labels: Sequence[str]) -> str:
    names = sorted({r.metadata.get("diagram_name", "") for r in results} - {""})
    head = ", ".join(names) or "rastflow run"
    if len(results) == 1:
        r = results[0]
        state = r.status.state if r.status else "unknown"
        tail = f" ({state} at t = {r.status.t_stop:g} s)" if r.status and state != \
            "completed" else ""
        label = labels[0]
        return f"{head}{tail}" if label in (head, "") else f"{head}: {label}{tail}"
    return head


def _bands(result: Result, limits, names: Sequence[str], asked: Sequence[str]
           ) -> dict[str, tuple[float | None, float | None]]:
    """Limit bands by resolved signal name, bounds converted to the signal's SI unit."""
    if not limits:
        return {}
    items: list[Limit] = (list(limits) if not isinstance(limits, Mapping) else
                          [Limit(k, *v) for k, v in limits.items()])
    bands = {}
    for lim in items:
        name = resolve_signal(result, lim.signal)
        if name not in names:
            raise ValueError(f"limit for `{lim.signal}`, which is not plotted (plotted: "
                             f"{', '.join(asked)})")
        unit = result.unit(name)
        what = f"limit of `{lim.signal}`"
        lo, hi = _bound_si(lim.lo, unit, what), _bound_si(lim.hi, unit, what)
        if lo is not None and hi is not None and lo > hi:
            raise ValueError(f"{what}: lower bound {lim.lo} is above upper bound {lim.hi}")
        bands[name] = (lo, hi)
    return bands


def _draw_band(ax: Any, band: tuple[float | None, float | None], unit: str, shown: str) -> None:
    lo, hi = (None if b is None else float(_convert(np.array([b]), unit, shown, "limit")[0])
              for b in band)
    if lo is not None and hi is not None:
        text = f"limits {lo:.4g} to {hi:.4g} {shown}"
        ax.axhspan(lo, hi, color=BAND_COLOUR, alpha=0.12, linewidth=0, label=text)
    else:
        text = (f"limit \u2265 {lo:.4g} {shown}" if lo is not None else
                f"limit \u2264 {hi:.4g} {shown}")
    for edge in (lo, hi):
        if edge is not None:
            ax.axhline(edge, color=BAND_COLOUR, linewidth=0.9, linestyle="--",
                       label=text if lo is None or hi is None else None)
    handles = [h for h, s in zip(*ax.get_legend_handles_labels(), strict=True)
               if s.startswith("limit")]
    ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.8)
