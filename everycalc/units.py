"""Unit strings ("12 in", "154 lbf", "13180 rpm") to SI numbers, and back.

pint is the authority.  Importing it and building its registry costs about
0.5 s, more than the whole solve of a mechanism, so the units that mechanism
files use every day come from a small table whose every factor a test checks
against pint; any other unit string goes to pint, loaded on first use.
"""
from __future__ import annotations

import math
import re

from .errors import EveryCalcError

INCH = 0.0254
POUND = 0.45359237
LBF = POUND * 9.80665
RPM = 2 * math.pi / 60

# dimension -> the SI unit a quantity of it is stored in
SI = {
    "length": "m", "mass": "kg", "force": "N", "torque": "N*m", "speed": "m/s",
    "angular_speed": "rad/s", "angle": "rad", "voltage": "V", "current": "A",
    "resistance": "ohm", "inertia": "kg*m^2", "stiffness": "N/m", "time": "s",
    "dimensionless": "",
}

# unit spelling -> (dimension, factor to SI)
FAST_UNITS = {
    "m": ("length", 1.0), "cm": ("length", 0.01), "mm": ("length", 0.001),
    "in": ("length", INCH), "inch": ("length", INCH), "ft": ("length", 12 * INCH),
    "kg": ("mass", 1.0), "g": ("mass", 0.001), "lb": ("mass", POUND),
    "N": ("force", 1.0), "lbf": ("force", LBF),
    "N*m": ("torque", 1.0), "N m": ("torque", 1.0), "lbf*in": ("torque", LBF * INCH),
    "in*lbf": ("torque", LBF * INCH), "lbf*ft": ("torque", LBF * 12 * INCH),
    "ft*lbf": ("torque", LBF * 12 * INCH),
    "m/s": ("speed", 1.0), "ft/s": ("speed", 12 * INCH), "in/s": ("speed", INCH),
    "rad/s": ("angular_speed", 1.0), "rpm": ("angular_speed", RPM),
    "deg/s": ("angular_speed", math.pi / 180),
    "rad": ("angle", 1.0), "deg": ("angle", math.pi / 180), "revolution": ("angle", 2 * math.pi),
    "V": ("voltage", 1.0), "A": ("current", 1.0), "ohm": ("resistance", 1.0),
    "mohm": ("resistance", 0.001),
    "kg*m^2": ("inertia", 1.0), "lb*in^2": ("inertia", POUND * INCH**2),
    "N/m": ("stiffness", 1.0), "lbf/in": ("stiffness", LBF / INCH),
    "s": ("time", 1.0),
}

_NUMBER_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
_pint_registry = None


def _pint():
    global _pint_registry
    if _pint_registry is None:
        import pint  # deferred: see the module docstring
        _pint_registry = pint.UnitRegistry()
    return _pint_registry


def to_si(value, dimension: str, key: str) -> tuple[float, str | None]:
    """The SI number of ``value`` and the unit it was written in (None for a bare number).

    ``key`` names the file key in error messages.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise EveryCalcError(f"{key} must be a number or a string such as \"12 in\", got {value!r}.")
    if not isinstance(value, str):
        return _finite(float(value), key, value), None
    m = _NUMBER_UNIT.match(value)
    if not m:
        raise EveryCalcError(f"{key} = {value!r} does not start with a number; "
                             f"write a number and a unit, such as \"2 in\".")
    if m.group(2) in FAST_UNITS:
        dim, factor = FAST_UNITS[m.group(2)]
        if dim != dimension:
            raise EveryCalcError(f"{key} = {value!r} is a {dim.replace('_', ' ')}; "
                                 f"give a {dimension.replace('_', ' ')} (for example in {SI[dimension]}).")
        return _finite(float(m.group(1)) * factor, key, value), m.group(2)
    if not m.group(2):
        return _finite(float(m.group(1)), key, value), None
    si, unit = _pint_to_si(value, dimension, key)
    return _finite(si, key, value), unit


def _finite(si: float, key: str, value) -> float:
    if not math.isfinite(si):
        raise EveryCalcError(f"{key} = {value!r} is not a finite number; give a finite value.")
    return si


def _pint_to_si(value: str, dimension: str, key: str) -> tuple[float, str]:
    import pint

    ureg = _pint()
    try:
        q = ureg.Quantity(value)
    except Exception:  # pint's parser raises many kinds (TokenError, AssertionError, ...) on garbage
        raise EveryCalcError(f"{key} = {value!r} is not a quantity pint understands; "
                             f"write a number and a unit, such as \"2 in\".") from None
    target = SI[dimension] or "dimensionless"
    try:
        return float(q.to(target).magnitude), str(q.units)
    except pint.errors.DimensionalityError:
        raise EveryCalcError(f"{key} = {value!r} has units of {q.dimensionality}; "
                             f"give a {dimension.replace('_', ' ')} (for example in {SI[dimension]}).") from None


def from_si(value: float | None, unit: str) -> float | None:
    """SI number -> the same quantity in ``unit`` (one of the table's spellings)."""
    if value is None:
        return None
    return value / FAST_UNITS[unit][1] if unit in FAST_UNITS else value
