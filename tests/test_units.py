"""rastflow.units.to_si: quantities in the literature's units, converted once to SI.

Reference values are computed by hand from exact definitions (1 lbf = 4.4482216152605 N,
1 ft = 0.3048 m, 1 psi = 6894.757293168 Pa, 1 rev = 2 pi rad, 1 cc = 1e-6 m^3); they are
compared with rel=1e-12, i.e. only floating-point round-off of a few operations is allowed.
"""

from __future__ import annotations

import math
import os

import pytest

from rastflow.errors import RastflowError, UnitError
from rastflow.units import to_si

ROUNDOFF = 1e-12  # relative: a handful of float multiplications


@pytest.mark.parametrize(("text", "unit", "expected"), [
    ("850 lbf", "N", 850 * 4.4482216152605),
    ("18 ft/s", "m/s", 18 * 0.3048),
    ("3000 psi", "Pa", 3000 * 6894.757293168),
    ("9.5 1/min", "Hz", 9.5 / 60.0),
    ("9.5 cycle/min", "Hz", 9.5 / 60.0),
    ("250 cc/rev", "m^3/rad", 250e-6 / (2 * math.pi)),
    ("1780 rpm", "rad/s", 1780 * 2 * math.pi / 60.0),
    ("1780 rev/min", "rad/s", 1780 * 2 * math.pi / 60.0),
    ("90 deg", "rad", math.pi / 2),
    ("1 ms", "s", 1e-3),
    ("2 N*s/m", "N*s/m", 2.0),
    ("5 %", "1", 0.05),
    ("850lbf", "N", 850 * 4.4482216152605),
])
def test_quantity_converts_to_si(text, unit, expected):
    assert to_si(text, unit) == pytest.approx(expected, rel=ROUNDOFF)


def test_pump_flow_from_displacement_and_speed():
    # 250 cc/rev * 1780 rev/min = 445 L/min = 7.4167e-3 m^3/s; the 2*pi of rev cancels.
    displacement = to_si("250 cc/rev", "m^3/rad")
    speed = to_si("1780 rpm", "rad/s")
    assert displacement * speed == pytest.approx(7.4167e-3, rel=1e-4)  # 5 significant digits
    assert displacement * speed == pytest.approx(250e-6 * 1780 / 60, rel=ROUNDOFF)


@pytest.mark.parametrize("value", [0, 3, -2.5, 1e-3, 1e300])
def test_plain_numbers_are_si(value):
    assert to_si(value, "N") == float(value)
    assert to_si(value, "rad/s") == float(value)


@pytest.mark.parametrize("text", ["1e3", " -2.5 ", "+.5", "7"])
def test_number_strings_are_si(text):
    assert to_si(text, "Pa") == float(text)


def test_wildcard_unit_takes_base_si():
    assert to_si("2 mm", "?") == pytest.approx(2e-3, rel=ROUNDOFF)
    assert to_si("3 N", "?") == 3.0


def test_pound_mass_for_a_force_is_an_error_naming_lbf():
    with pytest.raises(UnitError) as info:
        to_si("850 lbs", "N", what="block `winch` parameter `f`")
    text = str(info.value)
    assert "850 lbs" in text and "lbf" in text and "`f`" in text


def test_displacement_without_per_rev_is_an_error():
    with pytest.raises(UnitError) as info:
        to_si("250 cc", "m^3/rad")
    assert "250 cc" in str(info.value) and "cc/rev" in str(info.value)


def test_frequency_for_an_angular_speed_is_an_error():
    with pytest.raises(UnitError) as info:
        to_si("1780 1/min", "rad/s")
    assert "1780 1/min" in str(info.value) and "rpm" in str(info.value)


def test_rpm_for_a_frequency_is_an_error():
    with pytest.raises(UnitError, match="angular speed"):
        to_si("60 rpm", "Hz")


@pytest.mark.parametrize("text", ["banana", "12 furlongs zz", "", "3 N N N +", "1..2 m"])
def test_garbage_strings_are_errors(text):
    with pytest.raises(UnitError) as info:
        to_si(text, "N", what="thing")
    assert str(info.value).startswith("thing")


@pytest.mark.parametrize("value", [None, True, [1, 2], {"a": 1}])
def test_non_numbers_are_errors(value):
    with pytest.raises(UnitError, match="number or a quantity string"):
        to_si(value, "N")


@pytest.mark.parametrize("text", ["nan N", "inf N"])
def test_non_finite_quantity_strings_are_errors(text):
    with pytest.raises(UnitError, match="not finite"):
        to_si(text, "N")


@pytest.mark.parametrize("value", [math.inf, math.nan])
def test_non_finite_plain_numbers_are_errors(value):
    with pytest.raises(UnitError):
        to_si(value, "N")


def test_lbf_with_wrong_dimension_does_not_blame_pound_mass():
    with pytest.raises(UnitError) as info:
        to_si("3 lbf", "m")
    assert "pound-mass" not in str(info.value)


def test_unit_error_is_a_rastflow_error():
    assert issubclass(UnitError, RastflowError)


# ---- pint's answers kept between processes ------------------------------------------------

def _fresh(code: str, cache) -> str:
    """Run ``code`` in a new interpreter with ``RASTFLOW_CACHE`` at ``cache``."""
    import subprocess
    import sys

    env = dict(os.environ, RASTFLOW_CACHE=str(cache))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True)
    return done.stdout.strip()


ASK = ("import sys, rastflow.units as u; "
       "print(repr(u.to_si('850 lbf', 'N')), repr(u.to_si('250 cc/rev', 'm^3/rad')), "
       "u.same_dimension('N*m', 'J/rad'), 'pint' in sys.modules)")


def test_a_conversion_asked_before_needs_no_pint_and_gives_the_same_bits(tmp_path):
    first = _fresh(ASK, tmp_path).split()
    again = _fresh(ASK, tmp_path).split()
    assert first[-1] == "True"      # the first process asked pint
    assert again[-1] == "False"     # the second read its answers: pint never imported
    assert first[:3] == again[:3]   # bit for bit (repr round-trips a float)
    assert float(first[0]) == to_si("850 lbf", "N")


def test_a_damaged_answers_file_only_means_asking_pint(tmp_path):
    _fresh(ASK, tmp_path)
    for path in tmp_path.rglob("answers-*.json"):
        path.write_text("{not json")
    assert _fresh(ASK, tmp_path).split()[-1] == "True"
    # errors are never kept: every one goes to pint for its message
    with pytest.raises(UnitError, match="has dimension"):
        to_si("250 cc", "m^3/rad")
    with pytest.raises(UnitError, match="has dimension"):
        to_si("250 cc", "m^3/rad")


def test_an_unwritable_cache_still_converts(tmp_path):
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    out = _fresh(ASK, blocked).split()
    assert float(out[0]) == to_si("850 lbf", "N")


def test_answers_are_written_once_at_exit_and_merged(tmp_path):
    # two processes with different questions: the file keeps both (merged at exit)
    _fresh("import rastflow.units as u; u.to_si('3 ft', 'm')", tmp_path)
    _fresh("import rastflow.units as u; u.to_si('2 lbf', 'N')", tmp_path)
    both = _fresh("import sys, rastflow.units as u; u.to_si('3 ft', 'm'); "
                  "u.to_si('2 lbf', 'N'); print('pint' in sys.modules)", tmp_path)
    assert both == "False"


@pytest.mark.parametrize("written,unit,near", [
    ("850 lbff", "N", "lbf"), ("2 furlongz", "m", "furlong"), ("3 rpmm", "rad/s", "rpm"),
])
def test_a_misspelt_unit_names_the_nearest_known_one(written, unit, near):
    with pytest.raises(UnitError) as info:
        to_si(written, unit)
    assert f"did you mean `{near}`?" in str(info.value)


def test_a_word_like_no_unit_gets_no_guess():
    with pytest.raises(UnitError) as info:
        to_si("1 zzzqqq", "m")
    assert "not defined" in str(info.value) and "did you mean" not in str(info.value)
