"""everycalc.units: the fast table against pint, the pint fallback, and the errors."""
import subprocess
import sys

import pint
import pytest

from everycalc.errors import EveryCalcError
from everycalc.units import FAST_UNITS, SI, from_si, to_si
from tests.conftest import FOOT, INCH, LBF, POUND, ROOT, RPM


@pytest.fixture(scope="module")
def ureg():
    return pint.UnitRegistry()


@pytest.mark.parametrize("unit", list(FAST_UNITS))
def test_fast_table_entry_equals_pint(ureg, unit):
    dim, factor = FAST_UNITS[unit]
    assert dim in SI
    expected = ureg.Quantity(f"1 {unit}").to(SI[dim]).magnitude
    assert factor == pytest.approx(expected, rel=1e-12)
    # The fast path gives the same number and reports the spelling used.
    assert to_si(f"2.5 {unit}", dim, "k") == (pytest.approx(2.5 * expected, rel=1e-12), unit)
    assert from_si(2.5 * factor, unit) == pytest.approx(2.5, rel=1e-12)


def test_fast_table_against_constants_written_out():
    # Independent of pint: the conftest constants.
    assert FAST_UNITS["in"][1] == pytest.approx(INCH, rel=1e-15)
    assert FAST_UNITS["ft"][1] == pytest.approx(FOOT, rel=1e-15)
    assert FAST_UNITS["lb"][1] == pytest.approx(POUND, rel=1e-15)
    assert FAST_UNITS["lbf"][1] == pytest.approx(LBF, rel=1e-15)
    assert FAST_UNITS["rpm"][1] == pytest.approx(RPM, rel=1e-15)


def test_seed_spellings():
    assert to_si("12 in", "length", "k") == (pytest.approx(12 * INCH), "in")
    assert to_si("154 lbf", "force", "k") == (pytest.approx(154 * LBF), "lbf")
    assert to_si("13180 rpm", "angular_speed", "k") == (pytest.approx(13180 * RPM), "rpm")
    assert to_si("0.02 ohm", "resistance", "k") == (pytest.approx(0.02), "ohm")
    assert to_si("12in", "length", "k")[0] == pytest.approx(12 * INCH)
    assert to_si("  1.5e2 lb ", "mass", "k")[0] == pytest.approx(150 * POUND)


def test_plain_numbers_are_si():
    assert to_si(3, "mass", "load.mass") == (3.0, None)
    assert to_si(2.5, "length", "drive.diameter") == (2.5, None)
    assert to_si("3", "mass", "load.mass") == (3.0, None)
    assert to_si("0.9", "dimensionless", "gearbox.efficiency") == (pytest.approx(0.9), None)
    assert from_si(None, "ft") is None


@pytest.mark.parametrize("text, dim, si, unit_word", [
    ("3 mile", "length", 3 * 1609.344, "mile"),
    ("2.5 kilonewton", "force", 2500.0, "kilonewton"),
    ("40 oz", "mass", 40 * POUND / 16, "ounce"),
    ("3 ft * lbf", "torque", 3 * FOOT * LBF, "foot"),
    ("1 revolution / second", "angular_speed", 6.283185307179586, "second"),
])
def test_units_outside_table_go_through_pint(ureg, text, dim, si, unit_word):
    unit = text.split(" ", 1)[1]
    assert unit not in FAST_UNITS
    value, written = to_si(text, dim, "k")
    assert value == pytest.approx(si, rel=1e-12)
    assert value == pytest.approx(ureg.Quantity(text).to(SI[dim]).magnitude, rel=1e-12)
    assert unit_word in written


@pytest.mark.parametrize("text, key", [
    ("3 m", "load.mass"),               # fast path
    ("154 lbf", "load.mass"),           # fast path
    ("13180 rpm", "motor.stall_torque"),
    ("3 mile", "load.mass"),            # pint path
    ("2.5 kilonewton", "drive.diameter"),
    ("5 V/s", "battery.voltage"),
])
def test_wrong_dimension_names_the_key(text, key):
    dim = {"load.mass": "mass", "motor.stall_torque": "torque", "drive.diameter": "length",
           "battery.voltage": "voltage"}[key]
    with pytest.raises(EveryCalcError) as e:
        to_si(text, dim, key)
    msg = str(e.value)
    assert key in msg and dim.replace("_", " ") in msg
    assert "\n" not in msg


@pytest.mark.parametrize("value", [True, [1, 2], {"a": 1}, None])
def test_non_quantity_types_name_the_key(value):
    with pytest.raises(EveryCalcError, match="load.mass"):
        to_si(value, "mass", "load.mass")


@pytest.mark.parametrize("text", ["", "furlongs of cheese", "3 blorp"])
def test_unknown_units_name_the_key(text):
    with pytest.raises(EveryCalcError, match="load.mass"):
        to_si(text, "mass", "load.mass")


# pint's parser raises TokenError or AssertionError on these; the user must see one sentence.
@pytest.mark.parametrize("text", ["(154 lb", "154 lb)", "154 lb +", "kg kg ^", "kg", "1e400 kg"])
def test_malformed_unit_strings_give_everycalc_error(text):
    with pytest.raises(EveryCalcError, match="load.mass"):
        to_si(text, "mass", "load.mass")


def test_pint_not_imported_for_table_units():
    # Loading and solving Case B (table spellings only) must not import pint.
    code = ("import sys, everycalc, everycalc.cli; "
            "everycalc.solve(everycalc.load('models/case_b_elevator.toml')); "
            "print('pint' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
