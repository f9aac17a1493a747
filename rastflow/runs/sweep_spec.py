"""The data a sweep file becomes, and the two rules every part of its loader shares.

:class:`SweepSpec` and its parts (:class:`Axis`, :class:`MetricSpec` with its
:class:`LimitTable` limits, :class:`SaveSpec`) are plain frozen data: what
:func:`rastflow.runs.sweep_file.load_sweep` returns and what the designs
(:mod:`rastflow.runs.design`), the sweep runner and its outputs read. They live apart from
the parsers so that the loader's parts (:mod:`rastflow.runs.sweep_file`, the entry;
:mod:`rastflow.runs.sweep_axes`; :mod:`rastflow.runs.sweep_limits`) all import them
downwards, with no import cycle, and so that a reader of the data imports no parser.

The shared rules: :func:`check_keys` (an unknown key is an error with a did-you-mean) and
:func:`resolve_path` (a path in a sweep file is relative to the sweep file's folder).
"""

from __future__ import annotations

import difflib
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rastflow.diagram.yamlio import LocDict
from rastflow.errors import DiagramError, Location

#: the sides a metric's limits may have (``limits: {NAME: {min:, max:}}``), as
#: :class:`MetricSpec` holds them (``limit_min``, ``limit_max`` and their ``_table`` forms).
LIMIT_KEYS = ("min", "max")


@dataclass(frozen=True)
class Axis:
    """One swept parameter.

    ``values`` (grid, list) are the ``--set`` values as written; a ``start``/``stop``/``num``
    axis holds its expanded values. ``distribution`` (random, lhs) is ``"uniform"``,
    ``"normal"``, ``"lognormal"`` or ``"choice"`` with ``args`` as floats in the written
    ``unit`` (uniform ``(low, high)``, normal ``(mean, std)``, lognormal ``(median, sigma)``
    with sigma of ln, dimensionless) or, for choice, the options as written strings.
    ``loc`` is where the parameter's name is written.
    """

    name: str
    values: tuple[str, ...] = ()
    distribution: str | None = None
    args: tuple[Any, ...] = ()
    unit: str = ""
    loc: Location | None = None


@dataclass(frozen=True)
class LimitTable:
    """A limit that depends on one swept parameter, read from a CSV table.

    ``xs`` (strictly increasing, at least two) and ``ys`` are the table's first column and
    its limit column in SI; ``x`` names the parameter, ``x_unit``/``y_unit`` are the units
    the header gives (``""`` when it gives none: the numbers are SI). ``path`` is the table
    file as resolved against the sweep file, ``loc`` where the sweep file names it.
    """

    path: str
    x: str
    xs: tuple[float, ...]
    ys: tuple[float, ...]
    x_unit: str = ""
    y_unit: str = ""
    loc: Location | None = None

    def at(self, row_si: dict[str, Any]) -> float:
        """The limit (SI) for a row whose parameters are ``row_si`` (name -> SI value).

        Linear interpolation between the table's rows, and the first or last row's value
        held beyond the ends (:func:`numpy.interp`): this is the documented behaviour, not
        extrapolation.
        """
        return float(np.interp(float(row_si[self.x]), self.xs, self.ys))


@dataclass(frozen=True)
class MetricSpec:
    """One metric column: a generic statistic of ``signal`` or a registered ``metric``.

    ``t_from``/``t_to`` (s) bound the window of a generic metric; ``unit`` is the display
    unit as written (``""``: the metric's own SI unit); ``options`` are a registered
    metric's other keys, sorted, values as written (lists as tuples). ``limit_min`` and
    ``limit_max`` are fixed limits in SI; ``limit_min_table``/``limit_max_table`` limits
    from a table (one side has a fixed or a table limit, not both). ``loc`` is where the
    signal or registered metric is named, ``unit_loc`` where ``unit`` is written.
    """

    name: str
    kind: str
    signal: str | None = None
    metric: str | None = None
    t_from: float | None = None
    t_to: float | None = None
    unit: str = ""
    options: tuple[tuple[str, Any], ...] = ()
    limit_min: float | None = None
    limit_max: float | None = None
    limit_min_table: LimitTable | None = None
    limit_max_table: LimitTable | None = None
    loc: Location | None = None
    unit_loc: Location | None = None

    def __post_init__(self):
        for side in LIMIT_KEYS:
            if getattr(self, f"limit_{side}") is not None and \
                    getattr(self, f"limit_{side}_table") is not None:
                raise ValueError(f"metric `{self.name}` has a fixed and a table `{side}` "
                                 f"limit; give one")


@dataclass(frozen=True)
class SaveSpec:
    """What a sweep keeps of each run: MCAP files (none, failed runs, all) and extra signals."""

    mcap: str = "none"
    signals: tuple[str, ...] = ()


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep file; ``diagram``/``scenario`` are resolved against its folder.

    ``files`` maps every other file the sweep reads (its limit tables), by resolved path,
    to its bytes (what the sweep read, whatever the disk holds later); it takes no part in
    ``hash(spec)``, nor in the resume key (limits mark runs, they do not make them).
    ``set_locs``: where each of ``sets`` is written (an error in one names that line).
    """

    path: str
    text: str
    diagram: str
    scenario: str | None
    sets: tuple[str, ...]
    seed: int
    design: str
    samples: int | None
    axes: tuple[Axis, ...]
    metrics: tuple[MetricSpec, ...]
    save: SaveSpec
    files: dict[str, bytes] = field(default_factory=dict, hash=False)
    set_locs: tuple[Location, ...] = field(default=(), hash=False, compare=False)


# -- the rules the loader's parts share -------------------------------------------------


def check_keys(mapping: LocDict, allowed, what: str) -> None:
    """Raise a located error for the first key of ``mapping`` not in ``allowed``, naming
    the nearest allowed key (or, with none near, all of them); ``what`` names the mapping."""
    for key in mapping:
        if key not in allowed:
            near = difflib.get_close_matches(str(key), [str(k) for k in allowed], n=1)
            hint = f"; did you mean `{near[0]}`?" if near else \
                f"; allowed: {', '.join(sorted(allowed))}"
            raise DiagramError(f"unknown key `{key}` in {what}{hint}",
                               mapping.key_locs.get(key, mapping.loc), key=str(key))


def resolve_path(base_dir: str, ref: str) -> str:
    """``ref`` against the sweep file's folder, normalised; relative when both are."""
    return os.path.normpath(os.path.join(base_dir, ref))
