"""Hypothesis strategies: mechanisms across the whole schema, valid and broken.

Valid values are drawn from the ranges the schema accepts (``everycalc.mechanism.SCHEMA``,
whose bounds are the components' Param declarations), mostly from a typical sub-range so
most examples solve, sometimes from anywhere in the accepted range, and written as a file
must write them: a quantity with a dimension as a unit string (a bare number there is one
of the broken values), a dimensionless one as a plain number.  Conversion factors come from
tests/conftest.py, not from everycalc.units.
"""
from __future__ import annotations

import json
import math
import re

from hypothesis import strategies as st

from everycalc.mechanism import SCHEMA
from everycalc.motors import library
from tests.conftest import FOOT, INCH, LBF, POUND, RPM

TURN = 2 * math.pi
SPELLINGS = {  # dimension -> (unit, factor to SI): what a person writes
    "length": [("m", 1.0), ("cm", 0.01), ("mm", 0.001), ("in", INCH), ("ft", FOOT)],
    "mass": [("kg", 1.0), ("g", 0.001), ("lb", POUND)],
    "force": [("N", 1.0), ("lbf", LBF)],
    "torque": [("N*m", 1.0), ("N m", 1.0), ("lbf*in", LBF * INCH), ("ft*lbf", FOOT * LBF)],
    "speed": [("m/s", 1.0), ("ft/s", FOOT), ("in/s", INCH)],
    "angular_speed": [("rad/s", 1.0), ("rpm", RPM), ("rps", TURN), ("Hz", TURN), ("deg/s", math.pi / 180)],
    "angle": [("rad", 1.0), ("deg", math.pi / 180), ("revolution", TURN)],
    "voltage": [("V", 1.0)], "current": [("A", 1.0)], "resistance": [("ohm", 1.0), ("mohm", 0.001)],
    "inertia": [("kg*m^2", 1.0), ("lb*in^2", POUND * INCH**2)],
    "stiffness": [("N/m", 1.0), ("lbf/in", LBF / INCH)],
    "dimensionless": [("", 1.0)],
}
# file key -> (lo, hi) SI: where ordinary mechanisms live, inside the accepted range
TYPICAL = {
    "motor.free_speed": (100, 2000), "motor.stall_torque": (0.1, 10), "motor.stall_current": (10, 500),
    "motor.nominal_voltage": (6, 24), "gearbox.ratio": (1, 300), "gearbox.efficiency": (0.5, 1),
    "battery.voltage": (6, 24), "battery.resistance": (0, 0.1), "controller.stator_current_limit": (10, 200),
    "controller.duty": (0.2, 1), "drive.radius": (0.01, 0.1), "drive.diameter": (0.02, 0.2),
    "load.mass": (0.5, 100), "load.inertia": (1e-4, 1), "load.force": (0, 500), "load.torque": (0, 20),
    "load.cg_distance": (0.05, 1), "load.start_angle": (-1.5, 1.5), "load.spring_rate": (0, 2000),
    "arm.mass": (0.5, 100), "arm.cg_distance": (0.05, 1), "arm.start_angle": (-1.5, 1.5),
    "load.spring_preload": (0, 100), "traction.friction_coefficient": (0.3, 1.5),
    "traction.normal_force": (50, 1000), "traction.radius": (0.02, 0.1), "target.distance": (0.05, 5),
    "target.angle": (0.1, 10), "target.speed": (0.1, 50), "analysis.speed_loss_constant": (0.5, 1),
}
SHRINK = 1 - 1e-9  # stay inside the accepted range after a unit's rounding


def bounds(section: str, key: str):
    return SCHEMA[section][key][1]


def dimension(section: str, key: str, kind: str) -> str:
    dim = SCHEMA[section][key][0]
    return "angular_speed" if (section, key, kind) == ("target", "speed", "rotary") else dim


@st.composite
def number_in(draw, lo: float, hi: float):
    """A float in [lo, hi]: log-uniform over the magnitudes where the range allows it."""
    if lo > 0:
        return math.exp(draw(st.floats(math.log(lo), math.log(hi))))
    if draw(st.integers(0, 9)) == 0:
        return 0.0
    top = max(abs(lo), abs(hi))
    mag = math.exp(draw(st.floats(math.log(top * 1e-8), math.log(top))))
    neg = lo < 0 and (hi <= 0 or draw(st.booleans()))
    return min(max(-mag if neg else mag, lo), hi)


@st.composite
def si_value(draw, section: str, key: str):
    """A valid SI value of a key: typical most of the time, anywhere in its range otherwise."""
    b = bounds(section, key)
    if b.whole:
        return float(draw(st.integers(1, min(8, int(b.hi)))) if draw(st.integers(0, 4))
                     else draw(st.integers(int(b.lo), int(b.hi))))
    lo, hi = (b.hi * 1e-9 if b.lo_open and b.lo == 0 else b.lo), b.hi
    lo = lo * (2 - SHRINK) if lo > 0 else lo * SHRINK
    hi = hi * SHRINK if hi > 0 else hi * (2 - SHRINK)
    if draw(st.integers(0, 3)) and f"{section}.{key}" in TYPICAL:
        t_lo, t_hi = TYPICAL[f"{section}.{key}"]
        lo, hi = max(lo, t_lo), min(hi, t_hi)
    return draw(number_in(lo, hi))


@st.composite
def written(draw, si: float, dim: str):
    """``si`` as a file has it: a unit string in one of the spellings (SI among them), or
    a plain number for a dimensionless key."""
    unit, factor = draw(st.sampled_from(SPELLINGS[dim]))
    if not unit:
        return si
    return f"{si / factor!r} {unit}"


@st.composite
def valid_mechanism(draw):
    """A mechanism dict every key of which is accepted: linear or rotary, any sections."""
    kind = draw(st.sampled_from(["linear", "rotary"]))
    m: dict = {"kind": kind}
    if draw(st.booleans()):
        m["name"] = draw(st.text(max_size=40))

    def put(section, key, si=None):
        si = draw(si_value(section, key)) if si is None else si
        m.setdefault(section, {})[key] = draw(written(si, dimension(section, key, kind)))
        return si

    motor_names = sorted(library())
    choice = draw(st.integers(0, 2))
    if choice < 2:
        m["motor"] = {"name": draw(st.sampled_from(motor_names))}
    if choice > 0:
        stall_current = put("motor", "stall_current")
        for key in ("free_speed", "stall_torque"):
            put("motor", key)
        put("motor", "free_current", stall_current * draw(st.floats(0, 0.2)))
        if draw(st.booleans()):
            put("motor", "nominal_voltage")
        if choice == 1:  # a library motor with its figures overridden: keep them consistent
            m["motor"].pop("name")
    if draw(st.booleans()):
        m["motor"]["count"] = int(draw(si_value("motor", "count")))
    if draw(st.integers(0, 3)):
        put("gearbox", "ratio")
    else:
        ratio = draw(si_value("gearbox", "ratio"))
        m.setdefault("gearbox", {})["stages"] = [[1, ratio]] if draw(st.booleans()) else [[12, 12 * ratio**0.5]] * 2
    for section, key in [("gearbox", "efficiency"), ("battery", "voltage"), ("battery", "resistance"),
                         ("controller", "stator_current_limit"), ("controller", "duty"),
                         ("analysis", "speed_loss_constant")]:
        if draw(st.booleans()):
            put(section, key)
    if kind == "linear":
        put("drive", draw(st.sampled_from(["diameter", "radius"])))
        put("load", "mass")
        for key in ("force", "spring_rate", "spring_preload"):
            if draw(st.integers(0, 2)) == 0:
                put("load", key)
        m["load"]["gravity"] = draw(st.booleans())
        if draw(st.integers(0, 3)) == 0:
            put("traction", "friction_coefficient")
            if draw(st.booleans()):
                put("traction", "normal_force")
        put("target", draw(st.sampled_from(["distance", "distance", "speed"])))
    else:
        gravity = draw(st.booleans())
        if gravity:  # an arm: in [arm], or as older files gave it, in [load] with gravity = true
            section = draw(st.sampled_from(["arm", "arm", "load"]))
            if section == "load":
                m["load"] = {"gravity": True}
            put(section, "mass")
            put(section, "cg_distance")
            if draw(st.booleans()):
                put(section, "start_angle")
        if not gravity or draw(st.booleans()):
            put("load", "inertia")
        if draw(st.integers(0, 2)) == 0:
            put("load", "torque")
        if draw(st.integers(0, 3)) == 0:
            for key in ("friction_coefficient", "normal_force", "radius"):
                put("traction", key)
        put("target", draw(st.sampled_from(["angle", "angle", "speed"])))
    return m


def si_of(mech: dict, section: str, key: str, default=None):
    """The SI value of a key as the strategy wrote it (the conftest factors, not everycalc's)."""
    value = mech.get(section, {}).get(key, default)
    if not isinstance(value, str):
        return value
    number, _, unit = value.partition(" ")
    factors = {u: f for spell in SPELLINGS.values() for u, f in spell}
    return float(number) * factors[unit]


# --- writing TOML (tomllib reads only) -------------------------------------------------------

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return str(v)


def _toml_string(v: str) -> str:
    # A JSON string is a TOML basic string but for DEL, which JSON leaves as it is and TOML
    # refuses (the thorough run wrote a name of "\x7f" and read a syntax error back).
    return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_string(k)


def to_toml(mech: dict) -> str:
    top = [f"{_toml_key(k)} = {_toml_value(v)}" for k, v in mech.items() if not isinstance(v, dict)]
    tables = [f"[{_toml_key(s)}]\n" + "".join(f"{_toml_key(k)} = {_toml_value(v)}\n" for k, v in body.items())
              for s, body in mech.items() if isinstance(body, dict)]
    return "\n".join(top) + "\n" + "\n".join(tables)
