"""Unit parsing: quantities written in the literature's units, converted once to SI.

rastflow uses pint's definitions with two changes that turn silent 2*pi errors into
errors at load time:

* **angle is a dimension** (``radian = [angle]``), so ``"250 cc/rev"`` converts to m^3/rad
  and ``"1780 rpm"`` to rad/s, while ``"250 cc"`` for a displacement per radian, or
  ``"1780 1/min"`` for an angular speed, is a dimension error instead of a value 2*pi off;
* ``cycle`` is a count (``"9.5 cycle/min"`` is a frequency in Hz), and ``rev`` is an alias of
  ``revolution``.

Inside the engine every number is SI, angles in radians; kernels never divide by 2*pi.
pint is imported on first use only (it costs a few hundred milliseconds).
"""

from __future__ import annotations

import functools
import math
import os
import re

from rastflow.errors import UnitError

#: the unit of a port or parameter that takes whatever it is connected to / given.
WILDCARD = "?"

_NUMBER = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*$")

#: hints for the commonest slips, keyed by the unit the user wrote.
_HINTS = {
    "pound": "`lbs`/`lb` is pound-mass; write `lbf` for a force",
    "revolutions_per_minute": "an rpm is an angular speed; use it for speeds, `Hz` or `1/min` "
                              "for frequencies",
    "1 / minute": "`1/min` is a frequency; write `rpm` (or `rev/min`) for an angular speed",
    "cubic_centimeter": "displacements are per revolution: write `cc/rev`",
}


@functools.lru_cache(maxsize=1)
def registry():
    """The process-wide pint registry (immutable after construction, safe to share)."""
    import pint

    here = os.path.dirname(pint.__file__)
    with open(os.path.join(here, "default_en.txt"), encoding="utf-8") as fh:
        text = fh.read()
    with open(os.path.join(here, "constants_en.txt"), encoding="utf-8") as fh:
        constants = fh.read()
    text = text.replace("@import constants_en.txt", constants)
    replaced = {
        "radian = [] = rad": "radian = [angle] = rad",
        "turn = 2 * π * radian = _ = revolution = cycle = circle":
            "turn = 2 * π * radian = rev = revolution = circle\ncycle = []",
    }
    for old, new in replaced.items():
        if old not in text:  # pragma: no cover - guards against a changed pint release
            raise RuntimeError(f"pint's definitions changed; cannot find {old!r}")
        text = text.replace(old, new)
    ureg = pint.UnitRegistry(None, autoconvert_offset_to_baseunit=True)
    ureg.load_definitions(text.splitlines())
    ureg.default_system = "mks"
    ureg._build_cache()
    return ureg


def is_plain_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def to_si(value: object, unit: str, *, what: str = "value") -> float:
    """Convert ``value`` (a number, already SI, or a string like ``"850 lbf"``) to ``unit``.

    ``unit`` is the SI unit the receiving field declares (``"N"``, ``"m^3/rad"``, ``"1"``
    for dimensionless). Raises :class:`UnitError` naming ``what`` on a bad string or a
    dimension mismatch.
    """
    if is_plain_number(value):
        if not math.isfinite(value):
            raise UnitError(f"{what}: {value!r} is not finite")
        return float(value)
    if not isinstance(value, str):
        raise UnitError(f"{what} must be a number or a quantity string like \"850 lbf\", "
                        f"not {type(value).__name__}")
    if _NUMBER.match(value):
        return to_si(float(value), unit, what=what)
    ureg = registry()
    try:
        quantity = ureg.Quantity(value)
    except Exception as exc:  # pint raises several unrelated types here
        raise UnitError(f"{what}: cannot read quantity {value!r} ({_short(exc)})") from None
    if unit == WILDCARD:
        return float(quantity.to_base_units().magnitude)
    target = ureg.Unit(unit) if unit not in ("", "1") else ureg.dimensionless
    try:
        magnitude = quantity.to(target).magnitude
    except Exception:
        got = _dimension(quantity.dimensionality)
        want = _dimension(target.dimensionality)
        hint = _hint(quantity)
        raise UnitError(f"{what}: {value!r} has dimension {got}, expected {want} "
                        f"(unit {unit or '1'}){'; ' + hint if hint else ''}") from None
    magnitude = float(magnitude)
    if not math.isfinite(magnitude):
        raise UnitError(f"{what}: {value!r} is not finite")
    return magnitude


def check_unit(unit: str) -> None:
    """Raise :class:`UnitError` if ``unit`` is not a unit pint knows."""
    if unit in ("", "1", WILDCARD):
        return
    try:
        registry().Unit(unit)
    except Exception as exc:
        raise UnitError(f"unknown unit {unit!r} ({_short(exc)})") from None


def same_dimension(unit_a: str, unit_b: str) -> bool:
    """True when two unit strings measure the same physical dimension."""
    if unit_a == unit_b:
        return True
    ureg = registry()
    a = ureg.dimensionless if unit_a in ("", "1") else ureg.Unit(unit_a)
    b = ureg.dimensionless if unit_b in ("", "1") else ureg.Unit(unit_b)
    return a.dimensionality == b.dimensionality


def conversion_factor(unit_a: str, unit_b: str) -> float:
    """Factor f with value_in_b = f * value_in_a (same dimension required)."""
    ureg = registry()
    return float(ureg.Quantity(1.0, unit_a).to(unit_b).magnitude)


def _dimension(dims) -> str:
    text = str(dims)
    return "dimensionless" if text == "dimensionless" else text


def _hint(quantity) -> str:
    units = str(quantity.units)
    for key, hint in _HINTS.items():
        if re.search(rf"(?<![\w]){re.escape(key)}(?![\w])", units):
            return hint
    return ""


def _short(exc: Exception) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
