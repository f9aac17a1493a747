"""What a sweep leaves beside its table: ``summary.md`` and one figure per metric.

Values are stored in SI; here they are shown in the units the sweep file writes (a metric's
``unit:``, an axis's unit as its values are written). A figure per metric: against one
numeric axis a line (grid, list) or a scatter (random, lhs); against two a heatmap (grid) or
a coloured scatter, with the limit's contour drawn where the metric has one; otherwise a
histogram. Matplotlib's Agg backend, imported here only.

A figure carries a key of what it shows (the values, limits, axes and units it was drawn
from, with the versions of this module and of matplotlib) in its PNG text; a sweep run
again whose figure would be the same keeps the file instead of drawing it again (a finished
sweep's rerun then imports no matplotlib). Delete a figure to have it drawn anew.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import shlex
from typing import Any

import numpy as np

from rastflow.files import lay_out_tight
from rastflow.runs.table import STATUS_FAILED, STATUS_LIMIT, STATUS_OK, atomic_write, limit_bounds


def _factor(si_unit: str, shown: str) -> float:
    from rastflow.units import conversion_factor

    if not shown or shown == si_unit or si_unit in ("", "1"):
        return 1.0
    try:
        return conversion_factor(si_unit, shown)
    except Exception:  # noqa: BLE001 - an SI unit pint cannot read back: show SI
        return 1.0


def _written_unit(written: str) -> str:
    parts = str(written).strip().split(None, 1)
    if len(parts) == 2:
        try:
            float(parts[0])
        except ValueError:
            return ""
        return parts[1]
    return ""


def axis_display(df, name: str, units: dict[str, str]) -> tuple[np.ndarray | None, str]:
    """An axis's values in its written unit (None if the axis is not numeric)."""
    col = df[name]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in col):
        return None, ""
    written = df[f"{name} [written]"]
    unit = next((_written_unit(w) for w in written if _written_unit(w)), "")
    si = units.get(name, "")
    if not unit:
        return col.to_numpy(dtype=float), si
    return col.to_numpy(dtype=float) * _factor(si, unit), unit


def metric_display(df, m, units: dict[str, str]) -> tuple[np.ndarray, str, float]:
    si = units.get(m.name, "")
    shown = m.unit or si
    f = _factor(si, shown)
    return df[m.name].to_numpy(dtype=float) * f, shown, f


def _fmt(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def summary_markdown(spec, df, *, why: str, executor: str, figures: dict[str, str],
                     wall_s: float | None = None, backend: str | None = None) -> str:
    units = df.attrs.get("units", {})
    counts = df["status"].value_counts().to_dict() if len(df) else {}
    lines = [f"# Sweep `{os.path.basename(spec.path)}`", "",
             f"- diagram: `{spec.diagram}`" + (f", scenario `{spec.scenario}`"
                                               if spec.scenario else ""),
             f"- design: {spec.design}, {len(df)} runs"
             + (f" (of {spec.samples} samples)" if spec.samples else "")
             + f", sweep seed {spec.seed}",
             "- parameters: " + ", ".join(f"`{a.name}`" for a in spec.axes),
             f"- runs: {counts.get(STATUS_OK, 0)} ok, {counts.get(STATUS_LIMIT, 0)} outside "
             f"limits, {counts.get(STATUS_FAILED, 0)} failed",
             f"- how: {why}; executor: {executor}"
             + (f"; backend `{backend}` (`--backend`)" if backend else "")]
    if wall_s is not None:
        lines.append(f"- wall time: {wall_s:.1f} s until the table was written (the figures "
                     f"and this file come after; the command's own summary counts them)")
    lines += ["", "## Metrics", "",
              "| metric | unit | runs | mean | std | min | 5 % | median | 95 % | max | limit |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for m in spec.metrics:
        values, shown, f = metric_display(df, m, units)
        ok = values[np.isfinite(values)]
        if ok.size:
            q = np.quantile(ok, [0.05, 0.5, 0.95])
            stats = [ok.size, ok.mean(), ok.std(ddof=1) if ok.size > 1 else 0.0, ok.min(),
                     q[0], q[1], q[2], ok.max()]
        else:
            stats = [0] + [None] * 7
        lines.append(f"| {m.name} | {shown or '-'} | " + " | ".join(_fmt(v) for v in stats)
                     + f" | {_limit_text(m, f)} |")
    failed = df[df["status"] == STATUS_FAILED]
    if len(failed):
        lines += ["", f"## Failed runs ({len(failed)})", "", "| run | seed | values | error |",
                  "|---|---|---|---|"]
        for _, r in failed.head(50).iterrows():
            lines.append(f"| {r['run']} | {r['seed']} | {_written(spec, r)} | "
                         f"{str(r['error']).replace('|', '/')} |")
    outside = df[df["status"] == STATUS_LIMIT]
    if len(outside):
        lines += ["", f"## Runs outside limits ({len(outside)})", "",
                  "| run | values | outside |", "|---|---|---|"]
        for _, r in outside.head(50).iterrows():
            lines.append(f"| {r['run']} | {_written(spec, r)} | {r['outside']} |")
    if len(df):
        # the run a reader most wants to look at: a failed one, else one outside its limits
        r = (failed if len(failed) else outside if len(outside) else df).iloc[0]
        # absolute paths, each word quoted for the shell: the line works from any folder
        words = [_rastflow_command(), "run", os.path.abspath(spec.diagram)]
        if spec.scenario:
            words += ["--scenario", os.path.abspath(spec.scenario)]
        words += ["--seed", str(r["seed"])]
        if backend:
            words += ["--backend", backend]
        for text in [*spec.sets, *(f"{a.name}={r[a.name + ' [written]']}" for a in spec.axes)]:
            words += ["--set", text]
        lines += ["", "## Reproduce a run", "",
                  f"Run {r['run']} alone (the same signals, bit for bit):", "", "```",
                  " ".join(shlex.quote(w) for w in words), "```"]
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"![{name}]({os.path.basename(path)})" for name, path in figures.items()]
    return "\n".join(lines) + "\n"


def _rastflow_command() -> str:
    """``rastflow`` where that name finds this installation's command, else the command's
    absolute path (a venv that is not activated: the README's setup runs
    ``.venv/bin/rastflow``)."""
    import shutil
    import sys

    here = os.path.join(os.path.dirname(sys.executable), "rastflow")
    found = shutil.which("rastflow")
    if not os.path.isfile(here) or (found is not None and os.path.realpath(found) ==
                                    os.path.realpath(here)):
        return "rastflow"
    return here


def _limit_text(m, f: float) -> str:
    parts = []
    for which, sign in (("min", ">="), ("max", "<=")):
        table = getattr(m, f"limit_{which}_table", None)
        value = getattr(m, f"limit_{which}")
        if table is not None:
            parts.append(f"{sign} table {os.path.basename(table.path)}")
        elif value is not None:
            parts.append(f"{sign} {value * f:.4g}")
    return ", ".join(parts) or "-"


def _written(spec, r) -> str:
    return ", ".join(f"{a.name}={r[a.name + ' [written]']}" for a in spec.axes)


def _limit_grid(spec, m, df) -> np.ndarray | None:
    """The max limit per row (SI), or None without one."""
    out = []
    for _, r in df.iterrows():
        lo, hi = limit_bounds(m, {a.name: r[a.name] for a in spec.axes})
        # the max limit where there is one, else the min (drawn the same way: a line)
        bound = hi if hi is not None else lo
        out.append(np.nan if bound is None else bound)
    arr = np.array(out, dtype=float)
    return None if np.all(np.isnan(arr)) else arr


#: the PNG text entry that holds a figure's key (see the module docstring)
FIGURE_KEY = "rastflow-figure"


@functools.cache
def _code_key() -> bytes:
    """The source of this module and of :mod:`rastflow.files` (its ``lay_out_tight``), and
    matplotlib's version: what draws a figure."""
    from importlib.metadata import PackageNotFoundError, version

    import rastflow.files as files

    try:
        mpl = version("matplotlib")
    except PackageNotFoundError:
        mpl = "-"
    h = hashlib.sha256(mpl.encode())
    for source in (__file__, files.__file__):
        with open(source, "rb") as fh:
            h.update(fh.read())
    return h.digest()


def _figure_key(spec, m, numeric, values: np.ndarray, shown: str, f: float,
                limit: np.ndarray | None) -> str:
    """What one metric's figure is drawn from, hashed."""
    h = hashlib.sha256(_code_key())
    upper = m.limit_max is not None or m.limit_max_table is not None
    h.update(repr((m.name, shown, f, spec.design, len(spec.axes), upper,
                   [(name, unit) for name, _, unit in numeric],
                   None if limit is None else limit.shape)).encode())
    for arr in (values, limit, *(vals for _, vals, _ in numeric)):
        if arr is not None:
            h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    return h.hexdigest()


def _drawn(path: str, key: str) -> bool:
    """Whether ``path`` is a whole PNG of this module's whose key is ``key``."""
    if os.path.islink(path) or not os.path.isfile(path):
        return False
    try:
        import warnings

        from PIL import Image

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")       # a huge header: not ours, drawn again
            with Image.open(path) as im:
                if im.format != "PNG" or im.info.get(FIGURE_KEY) != key \
                        or im.size[0] * im.size[1] > _MAX_FIGURE_PIXELS:
                    return False
                im.verify()             # every chunk whole (checksums), without decoding
    except Exception:  # noqa: BLE001 - unreadable, truncated, no Pillow: drawn again
        return False
    return True


#: more pixels than any figure of this module has (704 x 484): a file that is not ours
_MAX_FIGURE_PIXELS = 4000 * 4000


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_metrics(spec, df, out: str) -> dict[str, str]:
    """One PNG per metric in ``out``; returns metric name -> file. A figure already there
    with the same key is kept (see the module docstring)."""
    if not len(df):
        return {}
    units = df.attrs.get("units", {})
    numeric = []
    for a in spec.axes:
        vals, unit = axis_display(df, a.name, units)
        if vals is not None and len(np.unique(vals)) > 1:
            numeric.append((a.name, vals, unit))
    files = {}
    plt = None
    for m in spec.metrics:
        values, shown, f = metric_display(df, m, units)
        if not np.any(np.isfinite(values)):
            continue
        limit = _limit_grid(spec, m, df)
        path = os.path.join(out, f"{_safe_name(m.name)}.png")
        key = _figure_key(spec, m, numeric, values, shown, f, limit)
        if _drawn(path, key):
            files[m.name] = path
            continue
        if plt is None:
            plt = _pyplot()
        fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
        label = _label(m.name, shown)
        if len(numeric) == 1 or (len(numeric) >= 1 and len(spec.axes) == 1):
            name, x, xu = numeric[0]
            order = np.argsort(x, kind="stable")
            if spec.design in ("grid", "list"):
                ax.plot(x[order], values[order], "o-")
            else:
                ax.plot(x, values, ".", alpha=0.7)
            if limit is not None:
                ax.plot(x[order], (limit * f)[order], "r--", label="limit")
                ax.legend()
            ax.set_xlabel(_label(name, xu))
            ax.set_ylabel(label)
            _log_if_geometric(ax, x, "x")
        elif len(numeric) == 2:
            (nx_, x, xu), (ny_, y, yu) = numeric
            if spec.design == "grid":
                upper = m.limit_max is not None or m.limit_max_table is not None
                _heatmap(fig, ax, m, x, y, values, limit, f, label, upper)
            else:
                sc = ax.scatter(x, y, c=values, cmap="viridis", s=18)
                fig.colorbar(sc, ax=ax, label=label)
            ax.set_xlabel(_label(nx_, xu))
            ax.set_ylabel(_label(ny_, yu))
            _log_if_geometric(ax, x, "x")
            _log_if_geometric(ax, y, "y")
        else:
            ok = values[np.isfinite(values)]
            ax.hist(ok, bins=max(5, min(40, int(np.sqrt(ok.size)) * 2)))
            if limit is not None and np.all(limit == limit[0]):
                ax.axvline(limit[0] * f, color="red", ls="--", label="limit")
                ax.legend()
            ax.set_xlabel(label)
            ax.set_ylabel("runs")
        lay_out_tight(fig)
        atomic_write(path, lambda tmp, fig=fig, key=key: fig.savefig(
            tmp, format="png", metadata={FIGURE_KEY: key}))
        plt.close(fig)
        files[m.name] = path
    return files


def _heatmap(fig, ax, m, x, y, values, limit, f: float, label: str, upper: bool) -> None:
    """A grid heatmap. With a max limit, the colour is the metric over its limit (green
    well inside, red beyond; a diverging scale centred on the limit and capped at twice it,
    so one far-out cell does not wash out the rest) and the limit is the contour at 1;
    without, the colour is the value between its 2nd and 98th percentiles. Each cell
    carries its value; a failed run's cell is blank and says so."""
    from matplotlib.colors import TwoSlopeNorm

    xs, ys = np.unique(x), np.unique(y)
    grid = np.full((ys.size, xs.size), np.nan)
    lim = np.full_like(grid, np.nan)
    for k in range(len(values)):
        i, j = np.searchsorted(ys, y[k]), np.searchsorted(xs, x[k])
        grid[i, j] = values[k]
        if limit is not None:
            lim[i, j] = limit[k] * f
    if limit is not None and np.any(np.isfinite(lim)) and not upper:
        # a min limit: the value's colours, the limit as the contour where value = limit
        finite = grid[np.isfinite(grid)]
        mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=label)
        margin = grid - lim
        fin = margin[np.isfinite(margin)]
        if fin.size and fin.min() < 0.0 < fin.max():
            ax.contour(xs, ys, margin, levels=[0.0], colors="black", linewidths=1.5)
        ax.set_title(f"{label}: {int(np.sum(fin < 0))} of {fin.size} runs below the min "
                     f"limit (black line)", fontsize=9)
    elif limit is not None and np.any(np.isfinite(lim)):
        ratio = grid / lim
        mesh = ax.pcolormesh(xs, ys, ratio, shading="nearest", cmap="RdYlGn_r",
                             norm=TwoSlopeNorm(vmin=0.0, vcenter=1.0, vmax=2.0))
        fig.colorbar(mesh, ax=ax, label=f"{m.name} / limit", extend="max")
        finite = ratio[np.isfinite(ratio)]
        if finite.size and finite.min() < 1.0 < finite.max():
            ax.contour(xs, ys, ratio, levels=[1.0], colors="black", linewidths=1.5)
        above = int(np.sum(finite > 1.0))
        ax.set_title(f"{label}: {above} of {finite.size} runs beyond the limit (black line)",
                     fontsize=9)
    else:
        finite = grid[np.isfinite(grid)]
        lo, hi = (np.percentile(finite, [2, 98]) if finite.size else (0.0, 1.0))
        mesh = ax.pcolormesh(xs, ys, grid, shading="nearest", cmap="viridis",
                             vmin=lo, vmax=hi if hi > lo else lo + 1.0)
        fig.colorbar(mesh, ax=ax, label=label, extend="both")
    if grid.size <= 144:
        shade = mesh.to_rgba(mesh.get_array().reshape(grid.shape))
        for i, yv in enumerate(ys):
            for j, xv in enumerate(xs):
                text = "failed" if not np.isfinite(grid[i, j]) else _cell_text(grid[i, j])
                # white on a dark cell (its luminance, ITU-R BT.601 weights), else black
                # (a cell without a colour, a ratio to a zero limit, has alpha 0: black)
                r, g, b, a = shade[i, j]
                dark = a > 0 and 0.299 * r + 0.587 * g + 0.114 * b < 0.45
                ax.text(xv, yv, text, ha="center", va="center", fontsize=6.5,
                        color="white" if dark else "black")


def _cell_text(value: float) -> str:
    """A heatmap cell's value: three significant digits, whole numbers from 1000 to 1e6
    (958 beside 1410, not 1.41e+03)."""
    if 1e3 <= abs(float(f"{value:.3g}")) < 1e6:       # 999.7 rounds to 1000: 1000
        return f"{value:.0f}"
    return f"{value:.3g}"


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit and unit != "1" else name


def _log_if_geometric(ax, values: np.ndarray, which: str) -> None:
    """A log scale for an axis whose values are evenly spaced in log over a decade or more."""
    finite = np.unique(values[np.isfinite(values)])
    if finite.size < 3 or finite.min() <= 0 or finite.max() / finite.min() < 10:
        return
    steps = np.diff(np.log(finite))
    if np.allclose(steps, steps[0], rtol=0.05):       # evenly spaced in log: 1e-4, 2e-4, ...
        (ax.set_xscale if which == "x" else ax.set_yscale)("log")


def figure_files(spec) -> tuple[str, ...]:
    """The names of the figures a sweep writes (one per metric)."""
    return tuple(f"{_safe_name(m.name)}.png" for m in spec.metrics)


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def write_outputs(spec, df, out: str, *, why: str, executor: str,
                  wall_s: float | None = None, backend: str | None = None) -> dict[str, str]:
    """``summary.md`` and the figures in ``out``; returns what was written."""
    figures = plot_metrics(spec, df, out)
    text = summary_markdown(spec, df, why=why, executor=executor, figures=figures,
                            wall_s=wall_s, backend=backend)
    path = os.path.join(out, "summary.md")

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    atomic_write(path, write)
    return {"summary": path, **{f"figure:{k}": v for k, v in figures.items()}}
