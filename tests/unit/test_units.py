"""everycalc.units: the table against pint, the parser (nothing is evaluated), angular
speeds with their 2*pi, and the errors (one line, naming the key, grammatical)."""
import math
import subprocess
import sys

import pint
import pytest

from everycalc.errors import EveryCalcError
from everycalc.units import DIMENSIONS, SI, UNITS, from_si, to_si
from tests.conftest import FOOT, INCH, LBF, POUND, ROOT, RPM

TURN = 2 * math.pi


@pytest.fixture(scope="module")
def ureg():
    return pint.UnitRegistry()


def dimension_of(exponents):
    return next(name for name, d in DIMENSIONS.items() if d == exponents)


@pytest.mark.parametrize("unit", list(UNITS))
def test_table_entry_equals_pint(ureg, unit):
    exponents, factor = UNITS[unit]
    dim = dimension_of(exponents)
    # pint counts the radian as dimensionless but keeps it among the root units: the
    # table's angle exponent must be pint's radian exponent (hertz: turns per second,
    # the one convention the table adds, so one turn more).
    radians = dict(ureg.get_root_units(unit)[1]._units).get("radian", 0)
    assert exponents[4] == radians + (1 if unit == "Hz" else 0)
    expected = ureg.Quantity(1.0, unit).to(SI[dim] or "dimensionless").magnitude * (TURN if unit == "Hz" else 1)
    assert factor == pytest.approx(expected, rel=1e-12)
    assert to_si(f"2.5 {unit}", dim, "k") == (pytest.approx(2.5 * expected, rel=1e-12), unit)
    assert from_si(2.5 * factor, unit) == pytest.approx(2.5, rel=1e-12)


def test_table_against_constants_written_out():
    # Independent of pint: the conftest constants.
    assert UNITS["in"][1] == pytest.approx(INCH, rel=1e-15)
    assert UNITS["ft"][1] == pytest.approx(FOOT, rel=1e-15)
    assert UNITS["lb"][1] == pytest.approx(POUND, rel=1e-15)
    assert UNITS["lbf"][1] == pytest.approx(LBF, rel=1e-15)
    assert UNITS["rpm"][1] == pytest.approx(RPM, rel=1e-15)


def test_seed_spellings():
    assert to_si("12 in", "length", "k") == (pytest.approx(12 * INCH), "in")
    assert to_si("154 lbf", "force", "k") == (pytest.approx(154 * LBF), "lbf")
    assert to_si("13180 rpm", "angular_speed", "k") == (pytest.approx(13180 * RPM), "rpm")
    assert to_si("0.02 ohm", "resistance", "k") == (pytest.approx(0.02), "ohm")
    assert to_si("12in", "length", "k")[0] == pytest.approx(12 * INCH)
    assert to_si("  1.5e2 lb ", "mass", "k")[0] == pytest.approx(150 * POUND)


@pytest.mark.parametrize("text, dim, si, unit", [
    ("2.6 N m", "torque", 2.6, "N*m"),
    ("2.6 N·m", "torque", 2.6, "N*m"),
    ("3 ft * lbf", "torque", 3 * FOOT * LBF, "ft*lbf"),
    ("10 lbf*in", "torque", 10 * LBF * INCH, "lbf*in"),
    ("5 lb*in^2", "inertia", 5 * POUND * INCH**2, "lb*in^2"),
    ("5 lb in**2", "inertia", 5 * POUND * INCH**2, "lb*in^2"),
    ("0.5 kg m ^ 2", "inertia", 0.5, "kg*m^2"),
    ("2000 N/m", "stiffness", 2000.0, "N/m"),
    ("20 lbf/in", "stiffness", 20 * LBF / INCH, "lbf/in"),
    ("3 kg*m/s^2", "force", 3.0, "kg*m/s^2"),
    ("3 kg*m*s^-2", "force", 3.0, "kg*m*s^-2"),
    ("80 %", "dimensionless", 0.8, "%"),
    ("-40 N", "force", -40.0, "N"),
])
def test_unit_expressions(text, dim, si, unit):
    assert to_si(text, dim, "k") == (pytest.approx(si, rel=1e-14), unit)


@pytest.mark.parametrize("text, dim, si, word", [
    ("3 mile", "length", 3 * 1609.344, "mile"),
    ("2.5 kilonewton", "force", 2500.0, "kilonewton"),
    ("40 oz", "mass", 40 * POUND / 16, "oz"),
    ("1 revolution / second", "angular_speed", TURN, "second"),
    ("3 kHz", "angular_speed", 3000 * TURN, "kHz"),
    ("1 rev/minute", "angular_speed", None, None),   # pint has no "rev": refused below
])
def test_names_outside_the_table_go_through_pint_one_at_a_time(ureg, text, dim, si, word):
    if si is None:
        with pytest.raises(EveryCalcError, match="'rev' is not a unit"):
            to_si(text, dim, "k")
        return
    assert all(u not in UNITS for u in [word])
    value, written = to_si(text, dim, "k")
    assert value == pytest.approx(si, rel=1e-12)
    assert word in written


# The case: pint counts the radian as dimensionless, so "219.667 Hz" used to be
# read as 219.667 rad/s.  Every per-time angular unit carries its angle now.
@pytest.mark.parametrize("text, rad_per_s", [
    ("219.667 Hz", 219.667 * TURN),
    ("219.667 rps", 219.667 * TURN),
    ("13180 rpm", 13180 * TURN / 60),
    ("360 deg/s", TURN),
    ("1 turn/s", TURN),
    ("1 revolution/min", TURN / 60),
    ("60 rad/s", 60.0),
    ("2 kilohertz", 2000 * TURN),
])
def test_angular_speeds_convert_with_their_two_pi(text, rad_per_s):
    assert to_si(text, "angular_speed", "motor.free_speed")[0] == pytest.approx(rad_per_s, rel=1e-13)


@pytest.mark.parametrize("text", ["100 1/s", "100 s^-1", "6000 1/min", "1 m/m/s"])
def test_a_rate_without_its_angle_is_refused(text):
    with pytest.raises(EveryCalcError) as e:
        to_si(text, "angular_speed", "motor.free_speed")
    msg = str(e.value)
    assert msg.startswith("motor.free_speed = ") and "rad/s, rpm, rps or Hz" in msg


def test_plain_numbers_are_si():
    assert to_si(3, "mass", "load.mass") == (3.0, None)
    assert to_si(2.5, "length", "drive.diameter") == (2.5, None)
    assert to_si("3", "mass", "load.mass") == (3.0, None)
    assert to_si("0.9", "dimensionless", "gearbox.efficiency") == (pytest.approx(0.9), None)
    assert from_si(None, "ft") is None


@pytest.mark.parametrize("text, key, says", [
    ("3 m", "load.mass", "is a length; give a mass, such as"),
    ("154 lbf", "load.mass", "is a force; give a mass"),
    ("13180 rpm", "motor.stall_torque", "is an angular speed; give a torque"),
    ("3 mile", "load.mass", "is a length; give a mass"),
    ("2.5 kilonewton", "drive.diameter", "is a force; give a length"),
    ("5 V/s", "battery.voltage", "is a quantity in m^2*kg/(s^4*A); give a voltage"),
    ("3 m", "gearbox.efficiency", "is a length; give a plain number with no unit"),
    ("90 deg", "gearbox.ratio", "is an angle; give a plain number"),
    ("5", "motor.free_speed", None),     # a bare number is SI: accepted
    ("2 N*m", "motor.free_speed", "is a torque; give an angular speed, such as"),
])
def test_wrong_dimension_names_the_key_and_reads_well(text, key, says):
    dim = {"load.mass": "mass", "motor.stall_torque": "torque", "drive.diameter": "length",
           "battery.voltage": "voltage", "gearbox.efficiency": "dimensionless", "gearbox.ratio": "dimensionless",
           "motor.free_speed": "angular_speed"}[key]
    if says is None:
        assert to_si(text, dim, key) == (5.0, None)
        return
    with pytest.raises(EveryCalcError) as e:
        to_si(text, dim, key)
    msg = str(e.value)
    assert msg.startswith(f"{key} = {text!r} ") and says in msg, msg
    assert "\n" not in msg and "in )" not in msg and " a angular" not in msg and " a inertia" not in msg


@pytest.mark.parametrize("value", [True, [1, 2], {"a": 1}, None])
def test_non_quantity_types_name_the_key(value):
    with pytest.raises(EveryCalcError, match="load.mass"):
        to_si(value, "mass", "load.mass")


@pytest.mark.parametrize("text", ["", "furlongs of cheese", "3 blorp", "3 degC", "3 mol", "kg"])
def test_unknown_units_name_the_key(text):
    with pytest.raises(EveryCalcError, match="load.mass"):
        to_si(text, "mass", "load.mass")


@pytest.mark.parametrize("text", [
    "(154 lb", "154 lb)", "154 lb +", "kg kg ^", "1e400 kg", "154 lb / ", "154 * lb", "154 lb^", "3 kg^0",
    "3 kg^5", "3 kg^-99999999999999999999", "2 * 3 kg", "3 kg # lb", "3 lb;", "1 lb\nm", "3 kg 1/s",
    "9**9**9 m", "10**400 kg", "2**-1 kg", "1e3**2 kg", "nan kg", "inf kg", "0x10 kg", "1_000 kg",
])
def test_malformed_or_arithmetic_strings_are_refused_in_one_line(text):
    with pytest.raises(EveryCalcError) as e:
        to_si(text, "mass", "load.mass")
    assert str(e.value).startswith("load.mass") and len(str(e.value).splitlines()) == 1


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), 10**400, -10**400, "1e400 m",
                                   "-1e400 m", "1e306 km"])
def test_nan_infinity_and_overflow_name_the_key(value):
    with pytest.raises(EveryCalcError, match=r"^drive\.diameter = .* is not a finite number"):
        to_si(value, "length", "drive.diameter")


def test_a_long_string_is_refused_without_being_repeated():
    text = "1 a" + " " * 20000 + "b"
    with pytest.raises(EveryCalcError) as e:
        to_si(text, "dimensionless", "motor.count")
    msg = str(e.value)
    assert "20004 characters" in msg and len(msg) < 300 and "..." in msg


def test_hostile_strings_return_at_once():
    # Each was a hang or a long wait when strings went to pint or a backtracking regex:
    # a child process, so a regression fails here instead of holding the suite forever.
    code = ("from everycalc.units import to_si\n"
            "from everycalc.errors import EveryCalcError\n"
            "for t in ['9**9**9 m', '10**400 m', '1 a' + ' ' * 20000 + 'b', '1 a' + ' ' * 90 + 'b',\n"
            "          '1' * 99, '1 ' + 'm*' * 49, '1 ' + '*' * 98, '(' * 99, '1' + 'e' * 99]:\n"
            "    try:\n"
            "        to_si(t, 'length', 'k')\n"
            "    except EveryCalcError:\n"
            "        pass\n"
            "print('done')\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=20)
    assert out.stdout.strip() == "done", out.stderr


def test_pint_not_imported_for_table_units():
    # Loading and solving Case B (table spellings only) must not import pint.
    code = ("import sys, everycalc, everycalc.cli; "
            "everycalc.solve(everycalc.load('models/case_b_elevator.toml')); "
            "print('pint' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
