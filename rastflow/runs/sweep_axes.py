"""The ``parameters:`` of a sweep file -> :class:`~rastflow.runs.sweep_spec.Axis` tuples.

Owns the design names and the keys an axis takes in each (:data:`AXIS_KEYS`), and turns
each entry of ``parameters`` (a ``--set`` path) into an axis:

* ``values`` (grid, list) stay as written (``"850 lbf"``): they become ``--set`` strings,
  converted by the diagram loader against the unit of the field they set, so here they are
  only checked to parse, to read back as one value and, where they carry units, to share
  one dimension;
* a ``start``/``stop``/``num`` range (grid) is expanded here, written in the unit of ``start``;
* a distribution (random, lhs: ``uniform``, ``normal``, ``lognormal``; random also
  ``choice``) keeps its arguments as floats in the unit its first argument is written in.

Also owns the two quantity-string helpers the sweep code shares, :func:`quantity_parts`
and :func:`format_quantity`. :func:`parse_axes` is called by
:func:`rastflow.runs.sweep_file.load_sweep`; every mistake is a located
:class:`~rastflow.errors.DiagramError`.
"""

from __future__ import annotations

import difflib
import math
import re
from typing import Any

import numpy as np

from rastflow.diagram.yamlio import LocDict, LocList, load_yaml_text
from rastflow.errors import DiagramError, Location, UnitError
from rastflow.runs.sweep_spec import Axis, check_keys
from rastflow.units import WILDCARD, check_unit, to_si

#: the sweep designs (``design:``).
DESIGNS = ("grid", "list", "random", "lhs")
#: designs that draw ``samples`` rows from distributions.
SAMPLED_DESIGNS = ("random", "lhs")
DISTRIBUTIONS = ("uniform", "normal", "lognormal", "choice")
#: the keys an axis (one entry of ``parameters``) may have, per design.
AXIS_KEYS: dict[str, tuple[str, ...]] = {
    "grid": ("values", "start", "stop", "num"),
    "list": ("values",),
    "random": DISTRIBUTIONS,
    "lhs": ("uniform", "normal", "lognormal"),
}
RANGE_KEYS = ("start", "stop", "num")
NORMAL_KEYS = ("mean", "std")
LOGNORMAL_KEYS = ("median", "sigma")

#: a parameter's ``--set`` path.
TARGET_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*(?:[./][A-Za-z_][A-Za-z0-9_]*)*$"
_TARGET = re.compile(TARGET_PATTERN)
_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def quantity_parts(text: str) -> tuple[float, str] | None:
    """``(magnitude, unit as written)`` of a string that starts with a number, else None.

    ``"850 lbf"`` -> ``(850.0, "lbf")``, ``"0.5"`` -> ``(0.5, "")``, ``"karnopp"`` -> None.
    The unit is not checked here.
    """
    match = _QUANTITY.match(text)
    if match is None:
        return None
    return float(match.group(1)), match.group(2)


def format_quantity(value: float, unit: str) -> str:
    """``value`` in ``unit`` as a string that reads back exactly: ``f"{value!r} {unit}"``."""
    text = repr(float(value))
    return f"{text} {unit}" if unit else text


def parse_axes(doc: LocDict, design: str, set_targets: dict[tuple[str, ...], str],
               top: Location) -> tuple[Axis, ...]:
    """The axes of ``doc["parameters"]`` for ``design``; ``set_targets`` are the paths the
    file's ``set`` fixes (a parameter may not be among them), ``top`` the file's location."""
    # a random design without parameters is a Monte Carlo over seeds alone: each run
    # differs from the others only by its own seed (every random source of the diagram)
    if design == "random" and not doc.get("parameters"):
        if "parameters" in doc and doc["parameters"] is not None and \
                not isinstance(doc["parameters"], LocDict):
            raise DiagramError("`parameters` must be a mapping of --set path -> axis",
                               doc.loc_of("parameters"), key="parameters")
        return ()
    if "parameters" not in doc:
        raise DiagramError("the sweep file has no `parameters:`; name the --set paths to "
                           "sweep (or, for a Monte Carlo over seeds alone, use `design: "
                           "random` with `samples: N`)", top, key="parameters")
    params = doc["parameters"]
    loc = doc.loc_of("parameters")
    if params is not None and not isinstance(params, LocDict):
        raise DiagramError("`parameters` must be a mapping of --set path -> axis", loc,
                           key="parameters")
    if not params:
        raise DiagramError("`parameters` is empty; name at least one --set path to sweep "
                           "(or, for a Monte Carlo over seeds alone, use `design: random` "
                           "with `samples: N`)", loc, key="parameters")
    axes: list[Axis] = []
    seen: dict[tuple[str, ...], str] = {}
    for name, raw in params.items():
        key_loc = params.key_locs[name]
        if not isinstance(name, str) or not _TARGET.match(name):
            raise DiagramError(f"parameter `{name}` must be a --set path: NAME, block.param, "
                               f"sub.block.param or simulation.key", key_loc, key=str(name))
        target = tuple(re.split(r"[./]", name))
        if target in seen:
            raise DiagramError(f"parameter `{name}` is the same --set path as `{seen[target]}`",
                               key_loc, key=name)
        seen[target] = name
        if target in set_targets:
            raise DiagramError(f"parameter `{name}` is also fixed by `set` "
                               f"(`{set_targets[target]}`); sweep it or fix it, not both",
                               key_loc, key=name)
        axes.append(_axis(name, raw, design, key_loc, params.loc_of(name)))
    if design == "list":
        first = axes[0]
        for axis, raw in zip(axes[1:], list(params.values())[1:], strict=True):
            if len(axis.values) != len(first.values):
                raise DiagramError(f"parameter `{axis.name}` has {len(axis.values)} values but "
                                   f"`{first.name}` has {len(first.values)}; a list design "
                                   f"zips its parameters, so each needs the same number",
                                   raw.loc_of("values"), key=axis.name)
    return tuple(axes)


def _axis(name: str, raw: Any, design: str, key_loc: Location, loc: Location) -> Axis:
    what = f"parameter `{name}`"
    allowed = AXIS_KEYS[design]
    if not isinstance(raw, LocDict) or not raw:
        example = "{values: [...]}" if design in ("grid", "list") else \
            "{uniform: [low, high]}"
        raise DiagramError(f"{what} must be a mapping such as {example}", loc, key=name)
    for key in raw:
        if key in allowed:
            continue
        where = raw.key_locs[key]
        users = [d for d in DESIGNS if key in AXIS_KEYS[d]]
        if key == "choice" and design == "lhs":
            raise DiagramError(f"{what}: `choice` cannot be used in an lhs design (its strata "
                               f"need a continuous distribution); use `design: random`",
                               where, key=name)
        if users:
            raise DiagramError(f"{what}: `{key}` is for {' and '.join(users)} designs; "
                               f"{_takes(design)}", where, key=name)
        every = [k for d in DESIGNS for k in AXIS_KEYS[d]]
        near = difflib.get_close_matches(str(key), allowed, n=1) or \
            difflib.get_close_matches(str(key), every, n=1)
        hint = f"; did you mean `{near[0]}`?" if near else f"; {_takes(design)}"
        raise DiagramError(f"unknown key `{key}` in {what}{hint}", where, key=name)
    if design in ("grid", "list"):
        if "values" in raw:
            extra = [k for k in raw if k != "values"]
            if extra:
                raise DiagramError(f"{what}: give either `values` or `start`/`stop`/`num`, "
                                   f"not both", raw.key_locs[extra[0]], key=name)
            return Axis(name, values=_values(raw, what), loc=key_loc)
        missing = [k for k in RANGE_KEYS if k not in raw]
        if missing:
            raise DiagramError(f"{what} needs `values: [...]` or all of `start`, `stop` and "
                               f"`num` (missing `{missing[0]}`)", raw.loc, key=name)
        return Axis(name, values=_linspace(raw, what), loc=key_loc)
    if len(raw) > 1:
        second = list(raw)[1]
        raise DiagramError(f"{what}: give one distribution, not both `{list(raw)[0]}` and "
                           f"`{second}`", raw.key_locs[second], key=name)
    distribution = next(iter(raw))
    args, unit = _distribution(distribution, raw[distribution], raw.loc_of(distribution),
                               f"{what}: `{distribution}`")
    return Axis(name, distribution=distribution, args=args, unit=unit, loc=key_loc)


def _takes(design: str) -> str:
    return {
        "grid": "a grid parameter takes `values: [...]` or `start`, `stop` and `num`",
        "list": "a list parameter takes `values: [...]`",
        "random": "a random parameter takes one of uniform, normal, lognormal or choice",
        "lhs": "an lhs parameter takes one of uniform, normal or lognormal",
    }[design]


def _values(raw: LocDict, what: str) -> tuple[str, ...]:
    values = raw["values"]
    if not isinstance(values, LocList) or not values:
        raise DiagramError(f"{what}: `values` must be a non-empty list", raw.loc_of("values"))
    return _one_dimension(values, what)


def _one_dimension(items: LocList, what: str) -> tuple[str, ...]:
    """The items as written; those with a unit must share one dimension (one field takes
    them all). Plain numbers (SI) and names may sit among them."""
    out = []
    unit = first = None
    for i, item in enumerate(items):
        text = _written(item, items.loc_of(i), what)
        parts = quantity_parts(text)
        if parts is not None and parts[1]:
            if unit is None:
                unit, first = parts[1], text
            else:
                try:
                    to_si(text, unit, what=f"{what}: {text!r} does not fit {first!r}")
                except UnitError as exc:
                    raise DiagramError(exc.message, items.loc_of(i)) from None
        out.append(text)
    return tuple(out)


def _written(raw: Any, loc: Location, what: str) -> str:
    """A value or choice option as the ``--set`` string that reproduces it."""
    if isinstance(raw, bool):
        return "true" if raw else "false"
    if isinstance(raw, int):
        return str(raw)
    if isinstance(raw, float):
        if not math.isfinite(raw):
            raise DiagramError(f"{what}: {raw!r} is not finite", loc)
        return repr(raw)
    if not isinstance(raw, str) or not raw.strip():
        raise DiagramError(f"{what}: {raw!r} must be a number, a quantity like \"850 lbf\" or "
                           f"a name", loc)
    if quantity_parts(raw) is not None:
        try:
            to_si(raw, WILDCARD, what=what)
        except UnitError as exc:
            raise DiagramError(exc.message, loc) from None
    try:
        reread = load_yaml_text(raw, str(loc))
    except DiagramError:
        reread = None
    if not isinstance(reread, (str, int, float)):  # a mapping, list or nothing
        raise DiagramError(f"{what}: {raw!r} does not read back as one value in `--set "
                           f"NAME=value`", loc)
    return raw


def _first(raw: Any, loc: Location, what: str) -> tuple[float, str]:
    """The first quantity of an axis: its magnitude and its unit as written (the axis unit)."""
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        return to_si(raw, "1", what=what), ""
    parts = quantity_parts(raw) if isinstance(raw, str) else None
    if parts is None:
        raise DiagramError(f"{what}: {raw!r} must be a number or a quantity like \"850 lbf\"",
                           loc)
    try:
        check_unit(parts[1])
        to_si(raw, WILDCARD, what=what)
    except UnitError as exc:
        raise DiagramError(exc.message if exc.message.startswith(what) else
                           f"{what}: {exc.message}", loc) from None
    return parts[0], parts[1]


def _in_unit(raw: Any, unit: str, first: Any, loc: Location, what: str) -> float:
    """A later quantity of an axis converted to the unit of its first (``first``)."""
    plain = isinstance(raw, (int, float)) and not isinstance(raw, bool) or (
        isinstance(raw, str) and quantity_parts(raw) is not None and
        not quantity_parts(raw)[1])
    if unit and plain:
        raise DiagramError(f"{what}: {raw!r} has no unit; write it in a unit like "
                           f"{first!r} ({unit})", loc)
    if not unit and not plain and isinstance(raw, str) and quantity_parts(raw) is not None:
        raise DiagramError(f"{what}: {raw!r} has a unit but {first!r} has none; write both "
                           f"with units", loc)
    try:
        return to_si(raw, unit or "1", what=what)
    except UnitError as exc:
        raise DiagramError(exc.message, loc) from None


def _linspace(raw: LocDict, what: str) -> tuple[str, ...]:
    start, unit = _first(raw["start"], raw.loc_of("start"), f"{what}: `start`")
    stop = _in_unit(raw["stop"], unit, raw["start"], raw.loc_of("stop"), f"{what}: `stop`")
    num = raw["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise DiagramError(f"{what}: `num` must be a positive integer, not {num!r}",
                           raw.loc_of("num"))
    # 15 significant digits: 0.0025, not linspace's 0.0025000000000000005 (the written
    # value is the run's value, so nothing is lost but float noise)
    return tuple(format_quantity(float(f"{x:.15g}"), unit) for x in np.linspace(start, stop, num))


def _distribution(kind: str, raw: Any, loc: Location, what: str
                  ) -> tuple[tuple[Any, ...], str]:
    if kind == "choice":
        if not isinstance(raw, LocList) or not raw:
            raise DiagramError(f"{what} must be a non-empty list of options", loc)
        return _one_dimension(raw, what), ""
    if kind == "uniform":
        if not isinstance(raw, LocList) or len(raw) != 2:
            raise DiagramError(f"{what} must be a list [low, high]", loc)
        low, unit = _first(raw[0], raw.loc_of(0), what)
        high = _in_unit(raw[1], unit, raw[0], raw.loc_of(1), what)
        if not low < high:
            raise DiagramError(f"{what}: low {raw[0]!r} must be below high {raw[1]!r}",
                               raw.loc_of(1))
        return (low, high), unit
    keys = NORMAL_KEYS if kind == "normal" else LOGNORMAL_KEYS
    if not isinstance(raw, LocDict):
        raise DiagramError(f"{what} must be a mapping {{{keys[0]}: .., {keys[1]}: ..}}", loc)
    check_keys(raw, keys, what)
    for key in keys:
        if key not in raw:
            raise DiagramError(f"{what} has no `{key}`", raw.loc)
    center, unit = _first(raw[keys[0]], raw.loc_of(keys[0]), f"{what}: `{keys[0]}`")
    if kind == "normal":
        spread = _in_unit(raw["std"], unit, raw["mean"], raw.loc_of("std"), f"{what}: `std`")
    else:
        if not center > 0:
            raise DiagramError(f"{what}: `median` must be positive, not {raw['median']!r}",
                               raw.loc_of("median"))
        try:
            spread = to_si(raw["sigma"], "1", what=f"{what}: `sigma` (of ln, dimensionless)")
        except UnitError as exc:
            raise DiagramError(exc.message, raw.loc_of("sigma")) from None
    if not spread > 0:
        raise DiagramError(f"{what}: `{keys[1]}` must be positive, not {raw[keys[1]]!r}",
                           raw.loc_of(keys[1]))
    return (center, spread), unit
