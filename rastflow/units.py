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
import hashlib
import json
import math
import os
import re
import threading
from collections.abc import Mapping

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
    """The process-wide pint registry (immutable after construction, safe to share).

    Parsing pint's definitions costs about 0.5 s; pint caches the parsed file (its
    ``cache_folder``), so rastflow writes its changed definitions once to its cache folder
    (named by their hash) and loads them from there: about 0.07 s after the first time. If
    the cache folder cannot be written, the definitions are parsed as text each time."""
    import pint

    text = _definitions(os.path.dirname(pint.__file__))
    ureg = None
    try:
        path = _cached_definitions(text, pint.__version__)
    except OSError:
        path = None
    if path is not None:
        try:
            ureg = pint.UnitRegistry(path, cache_folder=os.path.dirname(path),
                                     autoconvert_offset_to_baseunit=True)
        except Exception:  # a damaged cache entry: parse the text instead
            ureg = None
    if ureg is None:
        ureg = pint.UnitRegistry(None, autoconvert_offset_to_baseunit=True)
        ureg.load_definitions(text.splitlines())
        ureg._build_cache()
    ureg.default_system = "mks"
    return ureg


def _cached_definitions(text: str, version: str) -> str:
    """The definitions ``text`` as a file in the cache folder (written once, atomically)."""
    from rastflow.cache import cache_root, write_atomic

    digest = hashlib.sha256(f"{version}\n{text}".encode()).hexdigest()[:16]
    path = os.path.join(cache_root(), "pint", digest, "rastflow_units.txt")
    if not os.path.isfile(path):
        write_atomic(path, text)
    return path


@functools.lru_cache(maxsize=1)
def _definitions(here: str) -> str:
    """pint's default definitions (in its package folder ``here``) with rastflow's two
    changes (angle a dimension, cycle a count)."""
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
    return text


class _Answers:
    """pint's answers kept between processes: the conversions, unit checks and dimension
    comparisons that succeeded before, in one JSON file in the cache folder named by a hash
    of rastflow's and pint's versions and rastflow's definitions, so a diagram loaded before
    needs no pint at all (its import and registry cost about 0.4 s). Only successes are kept
    (every error goes to pint for its message); floats round-trip exactly through JSON. New
    answers are written once, when the process exits, merged with what other processes
    wrote meanwhile; the file keeps at most MAX_ANSWERS. A missing, unreadable or unwritable
    file only means asking pint."""

    #: the file's size bound (a sweep over random quantity strings would grow it forever)
    MAX_ANSWERS = 4096
    FORMAT = 1

    def __init__(self):
        self._data: dict[str, object] | None = None
        self._new: dict[str, object] = {}
        self._path: str | None = None
        self._lock = threading.Lock()

    def _load(self) -> dict[str, object]:
        if self._data is not None:
            return self._data
        self._data = {}
        try:
            import importlib.metadata
            import importlib.util

            from rastflow import __version__
            from rastflow.cache import cache_root

            spec = importlib.util.find_spec("pint")
            folder = list(spec.submodule_search_locations)[0]
            key = hashlib.sha256(
                f"{self.FORMAT}\n{__version__}\n{importlib.metadata.version('pint')}\n"
                f"{_definitions(folder)}".encode()).hexdigest()[:16]
            self._path = os.path.join(cache_root(), "pint", f"answers-{key}.json")
            self._data = self._read()
        except (OSError, ValueError, TypeError, AttributeError, ImportError):
            pass
        return self._data

    def _read(self) -> dict[str, object]:
        try:
            with open(self._path, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, ValueError, TypeError):
            return {}
        return data if isinstance(data, dict) else {}

    def get(self, key: str):
        return self._load().get(key)

    def put(self, key: str, value) -> None:
        with self._lock:
            self._load()[key] = value
            if self._path is not None and not self._new:
                import atexit

                atexit.register(self.flush)
            self._new[key] = value

    def flush(self) -> None:
        """Write the answers learnt here, merged with the file as it is now (atomically)."""
        with self._lock:
            if not self._new or self._path is None:
                return
            try:
                from rastflow.cache import write_atomic

                merged = self._read()
                for key, value in self._new.items():
                    if len(merged) >= self.MAX_ANSWERS:
                        break
                    merged[key] = value
                self._new = {}
                write_atomic(self._path, json.dumps(merged))
            except OSError:
                self._path = None  # not writable: answers stay in memory only


_ANSWERS = _Answers()


def is_plain_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


_WRITTEN = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*(?P<unit>[^\d\s$].*?)\s*$")


def non_si_unit(value: object) -> str | None:
    """The unit of a quantity written as a number and a unit other than a coherent SI one
    (``"850 lbf"`` -> ``"lbf"``, ``"3 mm"`` -> ``"mm"``); None for a number, an SI-coherent
    quantity (``"100 N/m"``) or anything else. pint is imported only for a quantity."""
    if not isinstance(value, str):
        return None
    match = _WRITTEN.match(value)
    if match is None:
        return None
    unit = match.group("unit")
    key = f"nonsi\x1f{unit}"
    known = _ANSWERS.get(key)
    if not isinstance(known, bool):
        try:
            known = not si_coherent(unit)
        except UnitError:
            return None
        _ANSWERS.put(key, known)
    return unit if known else None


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
    check_quantity_text(value, what)        # before the cache of earlier answers
    key = f"si\x1f{value}\x1f{unit}"
    known = _ANSWERS.get(key)
    if isinstance(known, float):
        return known
    magnitude = _to_si(value, unit, what)
    _ANSWERS.put(key, magnitude)
    return magnitude


#: the bounds on a quantity string, checked before pint sees it: pint evaluates exact
#: integer powers, so "9**9**9 kg" would run for hours and "2**2**2**2**2 kg" overflow
MAX_QUANTITY_CHARS = 200
MAX_EXPONENT = 64
_POWER = re.compile(r"(\*\*|\^)\s*(\(?\s*[-+]?\s*[0-9.eE+_-]*\s*\)?)")
#: superscript exponents, as pint's preprocessor reads them ("m²" is m**2)
_SUPERSCRIPTS = re.compile("[⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁺]+")
_SUPER_DIGITS = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁺", "0123456789-+")


def check_quantity_text(value: str, what: str = "value") -> None:
    """Refuse a quantity string beyond what a unit needs: longer than
    :data:`MAX_QUANTITY_CHARS`, a power whose exponent is not a plain number of magnitude
    at most :data:`MAX_EXPONENT`, or a power of a power (``a**b**c``)."""
    if len(value) > MAX_QUANTITY_CHARS:
        raise UnitError(f"{what}: the quantity is {len(value)} characters long; at most "
                        f"{MAX_QUANTITY_CHARS} are read")
    value = _SUPERSCRIPTS.sub(lambda m: "**" + m.group(0).translate(_SUPER_DIGITS), value)
    for match in _POWER.finditer(value):
        text = match.group(2).strip().strip("()").replace(" ", "")
        try:
            exponent = float(text)
        except ValueError:
            raise UnitError(f"{what}: {value!r}: a power's exponent must be a plain number "
                            f"(as in m^2 or s**-1)") from None
        if not abs(exponent) <= MAX_EXPONENT:
            raise UnitError(f"{what}: {value!r}: the exponent {text} is beyond +-"
                            f"{MAX_EXPONENT}; write the number itself (1e30, not 10**30)")
        rest = value[match.end():].lstrip()
        if rest.startswith(("**", "^")):
            raise UnitError(f"{what}: {value!r}: a power of a power is not read; write the "
                            f"number itself")


def _to_si(value: str, unit: str, what: str) -> float:
    check_quantity_text(value, what)
    if unit != WILDCARD:
        check_quantity_text(unit, what)
    ureg = registry()
    try:
        quantity = ureg.Quantity(value)
    except Exception as exc:  # pint raises several unrelated types here
        raise UnitError(f"{what}: cannot read quantity {value!r} ({_short(exc)})"
                        f"{_did_you_mean(exc)}") from None
    if unit == WILDCARD:
        try:
            magnitude = float(quantity.to_base_units().magnitude)
        except OverflowError:
            raise UnitError(f"{what}: {value!r} is too large for a float") from None
        if not math.isfinite(magnitude):
            raise UnitError(f"{what}: {value!r} is not finite")
        return magnitude
    try:
        target = ureg.Unit(unit) if unit not in ("", "1") else ureg.dimensionless
    except Exception as exc:  # noqa: BLE001 - pint raises several unrelated types here
        raise UnitError(f"{what}: the unit {unit!r} it is written against is not a unit "
                        f"({_short(exc)})") from None
    try:
        magnitude = quantity.to(target).magnitude
    except Exception:
        got = _dimension(quantity.dimensionality)
        want = _dimension(target.dimensionality)
        hint = _hint(quantity)
        raise UnitError(f"{what}: {value!r} has dimension {got}, expected {want} "
                        f"(unit {unit or '1'}){'; ' + hint if hint else ''}") from None
    try:
        magnitude = float(magnitude)
    except OverflowError:
        raise UnitError(f"{what}: {value!r} is too large for a float") from None
    if not math.isfinite(magnitude):
        raise UnitError(f"{what}: {value!r} is not finite")
    return magnitude


def si_quantity(value: object, *, what: str = "value") -> tuple[float, str]:
    """(SI magnitude, SI base unit text) of a number (dimensionless, ``"1"``) or a quantity
    string: ``"1000 1/s"`` -> (1000.0, ``"1/s"``), ``"20 ms"`` -> (0.02, ``"s"``)."""
    if is_plain_number(value) or (isinstance(value, str) and _NUMBER.match(value)):
        return to_si(value, "1", what=what), "1"
    if not isinstance(value, str):
        raise UnitError(f"{what} must be a number or a quantity string like \"850 lbf\", "
                        f"not {type(value).__name__}")
    check_quantity_text(value, what)
    try:
        quantity = registry().Quantity(value)
    except Exception as exc:  # noqa: BLE001 - pint raises several unrelated types here
        raise UnitError(f"{what}: cannot read quantity {value!r} ({_short(exc)})"
                        f"{_did_you_mean(exc)}") from None
    base = quantity.to_base_units()
    text = f"{base.units:~C}"
    written = f"{quantity.units:~C}"
    if written and written != "dimensionless" and math.isclose(
            float((1.0 * quantity.units).to_base_units().magnitude), 1.0, rel_tol=1e-12):
        text = written      # already SI-coherent (N/m): kept as the user wrote it
    unit = text if text and text != "dimensionless" else "1"
    return to_si(value, unit, what=what), unit


def check_unit(unit: str) -> None:
    """Raise :class:`UnitError` if ``unit`` is not a unit pint knows (or is beyond the
    bounds of :func:`check_quantity_text`)."""
    if unit in ("", "1", WILDCARD):
        return
    check_quantity_text(unit, what=f"unit {unit!r}")    # before the cache: bounds first
    if _ANSWERS.get(f"unit\x1f{unit}") is True:
        return
    try:
        registry().Unit(unit)
    except Exception as exc:
        raise UnitError(f"unknown unit {unit!r}"
                        + (f" ({_short(exc)})" if str(exc).strip() else "")) from None
    _ANSWERS.put(f"unit\x1f{unit}", True)


def si_coherent(unit: str) -> bool:
    """True if ``unit`` is an SI unit, of scale 1 to its base units (``N/m``, ``Pa``; not
    ``kN``, ``bar``); raises :class:`UnitError` for text that is not a unit."""
    if unit in ("", "1", WILDCARD):
        return True
    check_unit(unit)
    return math.isclose(factor_to_si(unit), 1.0, rel_tol=1e-12)


def si_base_text(unit: str) -> str:
    """The SI base-unit text of ``unit`` (``kg/s**2`` for ``kN/m``), ``1`` if dimensionless."""
    base = (1.0 * registry().Unit(unit)).to_base_units().units
    return f"{base:~C}" or "1"


def factor_to_si(unit: str) -> float:
    """Factor f with value_in_SI = f * value_in_unit (``lbf`` -> 4.448...); remembered with
    the other answers, so pint is imported once per unit."""
    key = f"tosi\x1f{unit}"
    known = _ANSWERS.get(key)
    if isinstance(known, float):
        return known
    factor = conversion_factor(unit, si_base_text(unit))
    _ANSWERS.put(key, factor)
    return factor


def same_dimension(unit_a: str, unit_b: str) -> bool:
    """True when two unit strings measure the same physical dimension."""
    if unit_a == unit_b:
        return True
    key = f"same\x1f{unit_a}\x1f{unit_b}"
    known = _ANSWERS.get(key)
    if isinstance(known, bool):
        return known
    check_quantity_text(unit_a, what=f"unit {unit_a!r}")
    check_quantity_text(unit_b, what=f"unit {unit_b!r}")
    ureg = registry()
    a = ureg.dimensionless if unit_a in ("", "1") else ureg.Unit(unit_a)
    b = ureg.dimensionless if unit_b in ("", "1") else ureg.Unit(unit_b)
    same = bool(a.dimensionality == b.dimensionality)
    _ANSWERS.put(key, same)
    return same


def conversion_factor(unit_a: str, unit_b: str) -> float:
    """Factor f with value_in_b = f * value_in_a (same dimension required)."""
    key = f"factor\x1f{unit_a}\x1f{unit_b}"
    known = _ANSWERS.get(key)
    if isinstance(known, float):
        return known
    check_quantity_text(unit_a, what=f"unit {unit_a!r}")
    check_quantity_text(unit_b, what=f"unit {unit_b!r}")
    ureg = registry()
    factor = float(ureg.Quantity(1.0, unit_a).to(unit_b).magnitude)
    _ANSWERS.put(key, factor)
    return factor


def _dimension(dims) -> str:
    text = str(dims)
    return "dimensionless" if text == "dimensionless" else text


def unit_hint(unit: str) -> str:
    """The hint for a unit string that is often a slip (``lbs`` for a force, ...), or ""."""
    try:
        return _hint(registry().Quantity(1.0, unit))
    except Exception:  # noqa: BLE001 - not a unit: no hint
        return ""


def _hint(quantity) -> str:
    units = str(quantity.units)
    for key, hint in _HINTS.items():
        if re.search(rf"(?<![\w]){re.escape(key)}(?![\w])", units):
            return hint
    return ""


def _short(exc: Exception) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


def _did_you_mean(exc: Exception) -> str:
    """``; did you mean `lbf`?`` for a unit pint does not know (``lbff``), from the
    registry's names and symbols; else ""."""
    import difflib

    names = getattr(exc, "unit_names", None)
    if isinstance(names, str):
        names = (names,)
    if not names or not isinstance(names, tuple | list):
        return ""
    known = getattr(registry(), "_units", None)      # pint's names and symbols
    if not isinstance(known, Mapping):
        return ""
    near = difflib.get_close_matches(str(names[0]), list(known), n=1, cutoff=0.75)
    return f"; did you mean `{near[0]}`?" if near else ""
