"""A template mechanism file's sections and keys (SCHEMA), and the reading of its values:
each key's dimension and range checked, SI values out, the units written kept for display.
Every problem is one EveryCalcError sentence (templates.py builds from what this reads;
graph files read their names, targets and [brownout] with the same _value).
"""
from __future__ import annotations

import difflib
import math

from .. import components as c
from ..components.base import Bounds, within
from ..components.electrical import SUPPLY_LOWER_LIMIT, SUPPLY_LOWER_TIME
from ..errors import EveryCalcError, name, shown
from ..motors import FIGURES
from ..units import SI, finite, no_unit, to_si
from . import brownout

TARGET = Bounds(1e-10, 1e5)
# section -> key -> (kind, bounds).  The kind is a dimension, or "str", "bool", "stages".
# The bounds of a value that becomes a component's parameter are that parameter's own
# (its Param declaration is the one place they live); the target, the analysis and the
# tooth counts are no parameters, so theirs are here.
SCHEMA = {
    "": {"name": ("str", None), "kind": ("str", None)},
    "motor": {"name": ("str", None), "count": ("dimensionless", c.DCMotor.count.bounds),
              **{k: (dim, getattr(c.DCMotor, k).bounds) for k, dim in FIGURES.items()},
              # 0, the default, is no rotor (the seed's motor); the parameter's bounds are above it
              "rotor_inertia": ("inertia", Bounds(0, c.DCMotor.rotor_inertia.bounds.hi))},
    "gearbox": {"ratio": ("dimensionless", c.Gearbox.ratio.bounds), "stages": ("stages", c.Gearbox.ratio.bounds),
                "efficiency": ("dimensionless", c.Gearbox.efficiency.bounds),
                "back_efficiency": ("dimensionless", c.LossyGearbox.back_efficiency.bounds)},
    "battery": {"voltage": ("voltage", c.Battery.voltage.bounds),
                "resistance": ("resistance", c.Battery.resistance.bounds)},
    "controller": {"stator_current_limit": ("current", c.CurrentLimitedController.current_limit.bounds),
                   "duty": ("dimensionless", c.MotorController.duty.bounds),
                   "supply_current_limit": ("current", c.SupplyLimitedController.supply_current_limit.bounds),
                   "supply_current_lower_limit": ("current", SUPPLY_LOWER_LIMIT.bounds),
                   "supply_current_lower_time": ("time", SUPPLY_LOWER_TIME.bounds),
                   "smart_stall_limit": ("current", c.SmartLimitedController.smart_stall_limit.bounds),
                   "smart_free_limit": ("current", c.SmartLimitedController.smart_free_limit.bounds),
                   "smart_limit_rpm": ("angular_speed", c.SmartLimitedController.smart_limit_rpm.bounds)},
    "drive": {"diameter": ("length", c.Wheel.radius.bounds.scaled(2)),
              "radius": ("length", c.Wheel.radius.bounds)},
    "load": {"mass": ("mass", c.Mass.mass.bounds), "inertia": ("inertia", c.Inertia.inertia.bounds),
             "force": ("force", c.ConstantForce.force.bounds),
             "torque": ("torque", c.ConstantTorque.torque.bounds),
             "gravity": ("bool", None),
             # An arm's, as older files gave them (with gravity = true); [arm] now.
             "cg_distance": ("length", c.ArmGravity.cg_distance.bounds),
             "start_angle": ("angle", c.ArmGravity.start_angle.bounds),
             "spring_rate": ("stiffness", c.Spring.rate.bounds),
             "spring_preload": ("force", c.Spring.preload.bounds),
             # A rotary load's are a torque and N*m*s/rad (ROTARY_KIND); 0 is none
             "coulomb_friction": ("force", c.Friction.coulomb_friction.bounds),
             "viscous_friction": ("damping", c.Friction.viscous_friction.bounds)},
    "arm": {"mass": ("mass", c.ArmGravity.mass.bounds), "cg_distance": ("length", c.ArmGravity.cg_distance.bounds),
            "start_angle": ("angle", c.ArmGravity.start_angle.bounds)},
    "traction": {"friction_coefficient": ("dimensionless", c.FrictionClamp.friction_coefficient.bounds),
                 # the slip latch (components/slip.py): static and kinetic, in place of friction_coefficient
                 "static_friction_coefficient": ("dimensionless", c.SlipLatchClamp.static_friction_coefficient.bounds),
                 "kinetic_friction_coefficient": ("dimensionless",
                                                  c.SlipLatchClamp.kinetic_friction_coefficient.bounds),
                 "normal_force": ("force", c.FrictionClamp.normal_force.bounds),
                 "radius": ("length", c.FrictionClamp.radius.bounds),
                 # with motor.rotor_inertia only: how long a slip's end takes (FrictionClampBetweenBodies)
                 "grip_time": ("time", c.FrictionClampBetweenBodies.grip_time.bounds)},
    "target": {"distance": ("length", TARGET), "angle": ("angle", TARGET), "speed": ("speed", TARGET)},
    "analysis": {"speed_loss_constant": ("dimensionless", Bounds(0, 1, lo_open=True))},
    "brownout": brownout.KEYS,
}
# The keys whose dimension is another in a rotary file, with that file's bounds.
ROTARY_KIND = {"target.speed": ("angular_speed", TARGET),
               "load.coulomb_friction": ("torque", c.RotaryFriction.coulomb_friction.bounds),
               "load.viscous_friction": ("angular_damping", c.RotaryFriction.viscous_friction.bounds)}
TOOTH_COUNT = Bounds(0, 1e6, lo_open=True)  # a tooth count, or a pulley's diameter
MAX_STAGES = 20
MAX_NAME = 200          # characters in a name
G = c.rotational.STANDARD_GRAVITY


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6) if len(word) < 100 else []
    return f" Did you mean {close[0]!r}?" if close else ""


def _read(data: dict, si: bool = False) -> tuple[dict, dict]:
    """Validate keys, units and ranges; return SI values by section and the units written."""
    if not isinstance(data, dict):
        raise EveryCalcError(f"a mechanism is a dict of sections and keys, got {shown(data)}.")
    spec: dict[str, dict] = {s: {} for s in SCHEMA}
    written: dict[str, str] = {}
    for section, body in data.items():
        if section in SCHEMA and section and not isinstance(body, dict):
            raise EveryCalcError(f"{section} must be a section, [{section}] with its keys, got {shown(body)}.")
        if isinstance(body, dict):
            if section not in SCHEMA or section == "":
                raise EveryCalcError(f"unknown section [{name(section)}].{_suggest(str(section), SCHEMA)} "
                                     f"Sections: {', '.join(s for s in SCHEMA if s)}.")
            items = body.items()
        else:
            section, items = "", [(section, body)]
        for key, value in items:
            full = f"{section}.{key}" if section else str(key)
            if key not in SCHEMA[section]:
                known = SCHEMA[section]
                raise EveryCalcError(f"unknown key {shown(full)}.{_suggest(str(key), known)} "
                                     f"Known keys{' in [' + section + ']' if section else ''}: {', '.join(known)}.")
            kind, bounds = SCHEMA[section][key]
            if full in ROTARY_KIND and data.get("kind") == "rotary":
                kind, bounds = ROTARY_KIND[full]
            spec[section][key] = _value(full, value, kind, bounds, written, si)
    top = spec[""]
    top.setdefault("name", "mechanism")
    if top.get("kind") not in ("linear", "rotary"):
        given = f"kind = {shown(top['kind'])}" if "kind" in top else "the mechanism has no kind"
        raise EveryCalcError(f"{given}: give kind = \"linear\" or kind = \"rotary\" at the top of the file.")
    return spec, written


def _value(key: str, value, kind: str, bounds: Bounds | None, written: dict, si: bool = False):
    if kind == "str":
        if not isinstance(value, str):
            raise EveryCalcError(f"{key} must be a string, got {shown(value)}.")
        if len(value) > MAX_NAME:
            raise EveryCalcError(f"{key} is {len(value)} characters long; keep it under {MAX_NAME}.")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise EveryCalcError(f"{key} must be true or false, got {shown(value)}.")
        return value
    if kind == "stages":
        ratio = _stages(key, value)
        if not bounds.holds(ratio):  # inf included: 1e300 teeth, twice over
            raise EveryCalcError(f"{key} = {shown(value)} gives a ratio of {ratio:g}; the ratio must be "
                                 f"{bounds.text()}.")
        return ratio
    number, unit = to_si(value, kind, key)
    if unit:
        written.setdefault(kind, unit)
        written[key] = unit
    elif kind != "dimensionless" and (isinstance(value, str) or not si):  # 6 in or 6 m? never guessed
        raise EveryCalcError(no_unit(key, value, kind))
    return within(key, number, bounds, SI[kind] or "1", value)


def _stages(key: str, value) -> float:
    """The overall ratio of [[driving, driven], ...] tooth counts."""
    ok = isinstance(value, list) and 0 < len(value) <= MAX_STAGES and all(
        isinstance(s, list) and len(s) == 2 and all(isinstance(t, (int, float)) and not isinstance(t, bool)
                                                    for t in s) for s in value)
    if not ok:
        raise EveryCalcError(f"{key} must be a list of at most {MAX_STAGES} [driving, driven] tooth counts, "
                             f"such as [[12, 40], [14, 40]], got {shown(value)}.")
    teeth = [within(f"{key}: a tooth count", finite(t, key), TOOTH_COUNT, "1") for s in value for t in s]
    return math.prod(driven / driving for driving, driven in zip(teeth[::2], teeth[1::2]))
