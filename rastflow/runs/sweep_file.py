"""Sweep files (YAML, ``version: 1``) -> :class:`~rastflow.runs.sweep_spec.SweepSpec`.

A sweep file names a diagram (and optionally a scenario and fixed ``--set`` strings), a
design (``grid``, ``list``, ``random`` or ``lhs``) over ``parameters`` (``--set`` paths), the
``metrics`` computed from every run, optional ``limits`` on them and what to ``save``.
:func:`load_sweep` reads and checks the file: every mistake is a one-line
:class:`~rastflow.errors.DiagramError` at the file, line and column of the offending text.
:func:`rastflow.runs.sweep_schema.sweep_schema` describes the same format for editors. Rows
are made from the spec by :mod:`rastflow.runs.design`.

This module is the loader's entry: it owns the top-level keys, ``diagram``/``scenario``,
``set``, ``seed``, ``design``, ``samples`` and ``save``, and hands the rest to its parts:

* :mod:`rastflow.runs.sweep_spec`: the data (``SweepSpec``, ``Axis``, ``MetricSpec``,
  ``LimitTable``, ``SaveSpec``) and the shared key and path rules;
* :mod:`rastflow.runs.sweep_axes`: ``parameters`` -> axes;
* :mod:`rastflow.runs.sweep_limits`: ``metrics`` and ``limits``, and the limit-table reader.

``load_sweep``, ``SweepSpec`` and ``MetricSpec`` are importable from here.

What the loader converts and what it does not:

* axis values stay as written (``"850 lbf"``): they become ``--set`` strings, converted by
  the diagram loader against the unit of the field they set. Quantities are only checked
  to parse. A ``start``/``stop``/``num`` axis is expanded, written in the unit of
  ``start``; distribution arguments are floats in the unit their first argument is written in;
* metric windows (``from``/``to``) and limits are converted to SI; ``unit`` stays the display
  unit as written. A limit is a quantity or a table over one swept parameter
  (``{max: {table: limits.csv, x: tension_set, column: deviation_limit}}``), read into
  a :class:`~rastflow.runs.sweep_spec.LimitTable` of SI values; the bytes of every table
  read are kept in :attr:`SweepSpec.files <rastflow.runs.sweep_spec.SweepSpec.files>`
  (limits take no part in the resume key: new ones mark the finished runs again).

Paths (``diagram``, ``scenario``, limit tables) are relative to the sweep file's folder:
joined with :func:`os.path.join` and normalised with :func:`os.path.normpath`
(``sweeps/../d.yaml`` -> ``d.yaml``), not made absolute.
"""

from __future__ import annotations

import difflib
import os

from rastflow.diagram.parse import parse_override
from rastflow.diagram.yamlio import LocDict, LocList, load_yaml_file
from rastflow.errors import DiagramError, Location
from rastflow.runs.sweep_axes import DESIGNS, SAMPLED_DESIGNS, parse_axes
from rastflow.runs.sweep_limits import parse_limits, parse_metrics
from rastflow.runs.sweep_spec import MetricSpec as MetricSpec  # public API, re-exported
from rastflow.runs.sweep_spec import SaveSpec, SweepSpec, check_keys, resolve_path

#: the top-level keys of a sweep file (anything else is an error with a did-you-mean).
SWEEP_KEYS = {"version", "diagram", "scenario", "set", "seed", "design", "samples",
              "parameters", "metrics", "limits", "save"}
SAVE_KEYS = ("mcap", "signals")
MCAP_MODES = ("none", "failed", "all")


def load_sweep(path: str | os.PathLike) -> SweepSpec:
    """Read and check the sweep file at ``path``; see the module docstring for the format."""
    path = os.fspath(path)
    doc, text = load_yaml_file(path)
    top = Location(path, 1, 1)
    if not isinstance(doc, LocDict):
        raise DiagramError("a sweep file must be a YAML mapping", top)
    if "version" not in doc:
        raise DiagramError("the sweep file has no `version: 1` key", top, key="version")
    version = doc["version"]
    if isinstance(version, bool) or version != 1:
        raise DiagramError(f"unsupported version {version!r}; this rastflow reads version 1",
                           doc.loc_of("version"), key="version")
    check_keys(doc, SWEEP_KEYS, "the sweep file")
    base_dir = os.path.dirname(path)
    diagram = _file(doc, "diagram", base_dir, top, required=True)
    scenario = _file(doc, "scenario", base_dir, top, required=False)
    sets, set_targets, set_locs = _sets(doc)
    seed = _seed(doc)
    design = _design(doc, top)
    samples = _samples(doc, design)
    axes = parse_axes(doc, design, set_targets, top)
    metrics, files = parse_limits(doc, parse_metrics(doc, axes), axes, base_dir)
    _check_column_names(axes, metrics)
    return SweepSpec(path=path, text=text, diagram=diagram, scenario=scenario, sets=sets,
                     seed=seed, design=design, samples=samples, axes=axes, metrics=metrics,
                     save=_save(doc), files=files, set_locs=set_locs)


# -- top-level keys ---------------------------------------------------------------------

#: the results table's own columns; an axis or metric may not take one of these names
RESERVED_COLUMNS = ("run", "seed", "status", "outside", "error", "wall_s", "mcap")


def _check_column_names(axes, metrics) -> None:
    for item in (*axes, *metrics):
        if item.name in RESERVED_COLUMNS or item.name.endswith(" [written]"):
            what = "parameter" if item in axes else "metric"
            raise DiagramError(f"{what} `{item.name}` has the name of a column of the results "
                               f"table ({', '.join(RESERVED_COLUMNS)}); rename it", item.loc)



def _file(doc: LocDict, key: str, base_dir: str, top: Location, required: bool) -> str | None:
    if key not in doc:
        if required:
            raise DiagramError(f"the sweep file has no `{key}:` key; name the {key} file to "
                               f"run (relative to the sweep file)", top, key=key)
        return None
    ref = doc[key]
    loc = doc.loc_of(key)
    if not isinstance(ref, str) or not ref.strip():
        raise DiagramError(f"`{key}` must name a {key} file", loc, key=key)
    resolved = resolve_path(base_dir, ref)
    if not os.path.isfile(resolved):
        raise DiagramError(f"{key} file `{ref}` not found (looked for {resolved}, relative "
                           f"to the sweep file)", loc, key=key)
    return resolved


def _sets(doc: LocDict) -> tuple[tuple[str, ...], dict[tuple[str, ...], str], tuple]:
    raw = doc.get("set")
    if raw is None:
        return (), {}, ()
    if not isinstance(raw, LocList):
        raise DiagramError("`set` must be a list of NAME=value strings, as for --set",
                           doc.loc_of("set"), key="set")
    targets: dict[tuple[str, ...], str] = {}
    for i, text in enumerate(raw):
        loc = raw.loc_of(i)
        if not isinstance(text, str):
            raise DiagramError(f"`set` entry {text!r} must be a NAME=value string", loc,
                               key="set")
        try:
            override = parse_override(text)
        except DiagramError as exc:
            raise DiagramError(exc.message, loc, key="set") from None
        targets[override.target] = text
    return tuple(raw), targets, tuple(raw.loc_of(i) for i in range(len(raw)))


def _seed(doc: LocDict) -> int:
    seed = doc.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise DiagramError(f"`seed` must be a non-negative integer, not {seed!r}",
                           doc.loc_of("seed"), key="seed")
    return seed


def _design(doc: LocDict, top: Location) -> str:
    if "design" not in doc:
        raise DiagramError(f"the sweep file has no `design:` key; give one of "
                           f"{', '.join(DESIGNS)}", top, key="design")
    design = doc["design"]
    if design not in DESIGNS:
        near = difflib.get_close_matches(str(design), DESIGNS, n=1)
        hint = f"; did you mean `{near[0]}`?" if near else f"; give one of {', '.join(DESIGNS)}"
        raise DiagramError(f"unknown design `{design}`{hint}", doc.loc_of("design"),
                           key="design")
    return design


def _samples(doc: LocDict, design: str) -> int | None:
    if design not in SAMPLED_DESIGNS:
        if "samples" in doc:
            rows = "every combination of its values" if design == "grid" else \
                "one row per position of its value lists"
            raise DiagramError(f"`samples` is for random and lhs designs; a {design} design "
                               f"runs {rows}", doc.key_locs["samples"], key="samples")
        return None
    if "samples" not in doc:
        raise DiagramError(f"a {design} design needs `samples: N`, the number of runs to draw",
                           doc.loc_of("design"), key="samples")
    samples = doc["samples"]
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise DiagramError(f"`samples` must be a positive integer, not {samples!r}",
                           doc.loc_of("samples"), key="samples")
    return samples


def _save(doc: LocDict) -> SaveSpec:
    raw = doc.get("save")
    if raw is None:
        return SaveSpec()
    if not isinstance(raw, LocDict):
        raise DiagramError("`save` must be a mapping {mcap: none|failed|all, signals: [...]}",
                           doc.loc_of("save"), key="save")
    check_keys(raw, SAVE_KEYS, "`save`")
    mcap = raw.get("mcap", "none")
    if mcap not in MCAP_MODES:
        near = difflib.get_close_matches(str(mcap), MCAP_MODES, n=1)
        hint = f"; did you mean `{near[0]}`?" if near else ""
        raise DiagramError(f"`save.mcap` must be one of {', '.join(MCAP_MODES)}, not "
                           f"{mcap!r}{hint}", raw.loc_of("mcap"), key="mcap")
    signals = raw.get("signals", LocList())
    if not isinstance(signals, LocList) or not all(
            isinstance(s, str) and s.strip() for s in signals):
        raise DiagramError("`save.signals` must be a list of signal names (aliases or "
                           "block.port)", raw.loc_of("signals"), key="signals")
    return SaveSpec(mcap=mcap, signals=tuple(signals))
