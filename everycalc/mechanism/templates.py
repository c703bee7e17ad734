"""Mechanism file (TOML with unit strings) -> a connected system of components.

The file is checked whole before anything is built (template_keys.py: an unknown key gets a
did-you-mean, a wrong unit names the dimension it needs, a bad value names the range it
needs); here the checked values become components, connected.  Every problem is one
EveryCalcError sentence.
"""
from __future__ import annotations

import math

from .. import components as c
from ..components.electrical import lower_limited
from ..errors import EveryCalcError
from ..motors import FIGURES, motor_figures
from ..names import ARM, name_tables
from ..system import System
from ..components import modes
from . import back_drive, brownout
from .traction import required as _required, traction as _traction
from .roles import Target
# The file's keys and their reading (graph_file.py reads _value, SCHEMA, SI and TARGET through here too).
from .template_keys import G, SCHEMA, SI, TARGET, _read, _value  # noqa: F401


def _drive_train(spec: dict, s: System):
    """Battery, controller, motors and gearbox: common to every mechanism."""
    m = spec["motor"]
    figures = motor_figures(m["name"]) if "name" in m else {}
    figures.update({k: m[k] for k in FIGURES if k in m})
    missing = [k for k in FIGURES if k not in figures and k != "nominal_voltage"]
    if missing:
        raise EveryCalcError(f"[motor] needs name (a library motor) or {', '.join(missing)}.")
    if not figures["free_current"] < figures["stall_current"]:
        raise EveryCalcError(f"motor.free_current must be less than motor.stall_current, got "
                             f"{figures['free_current']:g} A and {figures['stall_current']:g} A.")
    count = spec["motor"].get("count", 1.0)
    g = spec["gearbox"]
    if "ratio" in g and "stages" in g:
        raise EveryCalcError("[gearbox] has both ratio and stages; keep one.")
    ratio = _required(spec, "gearbox", "ratio" if "stages" not in g else "stages")
    eff = g.get("efficiency", 1.0)
    b = spec["battery"]
    duty = spec["controller"].get("duty", 1.0)

    # With [brownout] the controller has a mode, enabled or disabled (components/modes.py).
    neutral = spec["brownout"].get("neutral", "coast") if spec["brownout"] else None
    battery = (modes.brownout_timed(c.Battery, spec["brownout"].get("off_time", brownout.OFF_TIME))
               if spec["brownout"] else c.Battery)   # its off_time a parameter (brownout.py)
    bat = s.add(battery("battery", **{k: b[k] for k in ("voltage", "resistance") if k in b}))
    gnd = s.add(c.Ground("ground"))
    rotor = m.get("rotor_inertia", figures.pop("rotor_inertia", 0.0))  # the file's, else a library figure
    mot = s.add(c.DCMotor("motor", count=count, rotor_inertia=rotor, **figures))
    ctl_c = s.add(_controller(spec["controller"], duty, mot, figures, neutral))
    gb = s.add(back_drive.gearbox(spec, ratio, eff, mot))
    s.connect(bat.p, ctl_c.bus_p)
    s.connect(bat.n, ctl_c.bus_n, gnd.g)
    s.connect(ctl_c.out_p, mot.p)
    s.connect(ctl_c.out_n, mot.n)
    s.connect(mot.flange, gb.flange_a)
    return mot, gb


def _friction(spec: dict, s: System, body, kind: str):
    """[load] coulomb_friction and viscous_friction as a friction component on the body."""
    ld = spec["load"]
    given = {k: ld[k] for k in ("coulomb_friction", "viscous_friction") if k in ld}
    if not given:
        return []
    if kind == "linear":
        fr = c.Friction("friction", hold_scale=body.mass, **given)
    else:
        fr = c.RotaryFriction("friction", hold_scale=body.inertia, **given)
    return [s.add(fr).flange]


def _controller(ctl: dict, duty, mot, figures: dict, neutral: str | None = None):
    """The controller [controller] asks for: plain, with a stator limit, a supply limit, REV's
    smart limit, or a supply limit with either stator limit.  One controller per motor: the
    controllers' count is the motors' count symbol.  With [brownout] (``neutral``) the class
    has a mode, enabled or disabled (components/modes.py)."""
    mode = (lambda k: modes.switchable(k, neutral)) if neutral in modes.NEUTRALS else (lambda k: k)
    stator, supply, smart = (ctl.get(k) for k in ("stator_current_limit", "supply_current_limit",
                                                   "smart_stall_limit"))
    if stator is not None and smart is not None:
        raise EveryCalcError("[controller] has both stator_current_limit (CTRE's) and smart_stall_limit "
                             "(REV's); keep one.")
    if smart is None and ("smart_free_limit" in ctl or "smart_limit_rpm" in ctl):
        key = "smart_free_limit" if "smart_free_limit" in ctl else "smart_limit_rpm"
        raise EveryCalcError(f"controller.{key} needs controller.smart_stall_limit, the smart limit's "
                             f"low-speed value.")
    common = dict(duty=duty, count=mot.count)
    scale = dict(resistance_scale=mot.nominal_voltage / (mot.count * mot.stall_current))
    if smart is not None and ("supply_current_lower_limit" in ctl or "supply_current_lower_time" in ctl):
        raise EveryCalcError("controller.supply_current_lower_limit is CTRE's and smart_stall_limit REV's; "
                             "a lower supply limit goes with stator_current_limit or a supply limit alone: keep one.")
    if supply is None and ("supply_current_lower_limit" in ctl or "supply_current_lower_time" in ctl):
        key = "supply_current_lower_limit" if "supply_current_lower_limit" in ctl else "supply_current_lower_time"
        raise EveryCalcError(f"controller.{key} needs controller.supply_current_limit, the upper supply limit "
                             "it takes over from.")
    if smart is not None:
        rpm = ctl.get("smart_limit_rpm")
        if rpm is not None and rpm > figures["free_speed"]:
            raise EveryCalcError(f"controller.smart_limit_rpm = {rpm * 30 / math.pi:g} rpm is above the motor's "
                                 f"free speed ({figures['free_speed'] * 30 / math.pi:g} rpm), where the smart "
                                 f"limit's taper ends; give a speed below it.")
        cls = mode(c.SmartSupplyLimitedController if supply is not None else c.SmartLimitedController)
        extra = ({"smart_limit_rpm": rpm} if rpm else {}) | ({"supply_current_limit": supply} if supply else {})
        if "smart_free_limit" in ctl:   # else the stall limit's own symbol (SmartLimitedController)
            extra["smart_free_limit"] = ctl["smart_free_limit"]
        return cls("controller", **common, **scale, **extra, smart_stall_limit=smart,
                   motor_free_speed=mot.free_speed, motor_stall_current=mot.stall_current,
                   motor_free_current=mot.free_current, motor_nominal_voltage=mot.nominal_voltage)
    if supply is not None:
        lower = lower_limit(ctl, "controller")
        wrap = (lambda k: mode(lower_limited(k))) if lower else mode
        if stator is not None:
            return wrap(c.StatorSupplyLimitedController)("controller", **common, **scale, current_limit=stator,
                                                         supply_current_limit=supply, **lower)
        return wrap(c.SupplyLimitedController)("controller", **common, **scale, supply_current_limit=supply, **lower)
    if stator is not None:
        return mode(c.CurrentLimitedController)("controller", **common, **scale, current_limit=stator)
    return mode(c.MotorController)("controller", **common)


def lower_limit(ctl: dict, where: str) -> dict:
    """CTRE's lower supply limit of a controller's keys (SI): both keys, or none; a time of
    0 is no lower limit (the keys then make no difference), as CTRE's."""
    lower, time = ctl.get("supply_current_lower_limit"), ctl.get("supply_current_lower_time")
    if (lower is None) != (time is None):
        given, needed = (("supply_current_lower_limit", "supply_current_lower_time") if time is None
                         else ("supply_current_lower_time", "supply_current_lower_limit"))
        raise EveryCalcError(f"{where}.{given} needs {where}.{needed}: a lower supply limit takes over after "
                             "its time (0 s: no lower limit); give both or neither.")
    if lower is None or time == 0:
        return {}
    return {"supply_current_lower_limit": lower, "supply_current_lower_time": time}


def _target(spec: dict, allowed: tuple[str, ...], kind: str) -> Target:
    given = [k for k in spec["target"]]
    bad = [k for k in given if k not in allowed]
    if bad:
        raise EveryCalcError(f"target.{bad[0]} does not apply to a {kind} mechanism; "
                             f"give one of {', '.join('target.' + a for a in allowed)}.")
    if len(given) != 1:
        raise EveryCalcError(f"[target] needs exactly one of {', '.join(allowed)}.")
    key = given[0]
    value = spec["target"][key]
    return Target("speed" if key == "speed" else "position", value, key)


def _common(spec, written, system, *, kind, target, body):
    state = {("linear", "position"): "s", ("linear", "speed"): "v",
             ("rotary", "position"): "phi", ("rotary", "speed"): "w"}[kind, target.kind]
    target.variable = f"{body}.{state}"
    return system, [target], dict(
        name=spec[""]["name"], speed_loss_constant=spec["analysis"].get("speed_loss_constant", 0.81),
        display_units=_display_units(kind, written), name_tables=lambda dae: name_tables(kind, dae, SCHEMA))


def build(data: dict, si: bool = False, varying: bool = False) -> tuple[System, list[Target], dict]:
    """A template file's data -> its system, its target and the Mechanism's other fields
    (see ``Mechanism.from_dict``; ``varying``: its duty may change in time)."""
    spec, written = _read(data, si)
    keys_given = tuple(f"{section}.{key}" for section, body in spec.items() if section for key in body)
    spec[""]["varying"] = varying   # back_drive.reason
    if "brownout" in data:  # an empty [brownout] acts with its defaults
        spec["brownout"].setdefault("neutral", "coast")
    system, targets, fields = (_build_linear if spec[""]["kind"] == "linear" else _build_rotary)(spec, written)
    fields["brownout"] = brownout.settings(spec["brownout"])
    fields["keys_given"] = keys_given
    fields["guards"] = back_drive.guards(spec, system)
    return system, targets, fields


def _build_linear(spec: dict, written: dict):
    for key in ("inertia", "torque", "cg_distance", "start_angle"):
        if key in spec["load"]:
            raise EveryCalcError(f"load.{key} applies to a rotary mechanism; this one is linear.")
    if spec["arm"]:
        raise EveryCalcError("[arm] applies to a rotary mechanism; this one is linear.")
    d = spec["drive"]
    if "diameter" in d and "radius" in d:
        raise EveryCalcError("[drive] has both diameter and radius; keep one.")
    radius = d["diameter"] / 2 if "diameter" in d else _required(spec, "drive", "radius")
    mass = _required(spec, "load", "mass")
    ld = spec["load"]
    s = System(spec[""]["name"])
    mot, gb = _drive_train(spec, s)
    body = s.add(c.Mass("load", mass=mass, gravity=G if ld.get("gravity") else 0.0))
    # The wheel is the friction interface: the clamp's radius is the wheel's symbol, so an
    # override of drive.radius moves the traction limit with it.
    wheel = c.Wheel("drive", radius=radius)
    out, traction = _traction(spec, s, mot, gb, wheel.radius, body.mass * G)
    s.add(wheel)
    resist = s.add(c.ConstantForce("resist", force=ld.get("force", 0.0)))
    s.connect(out, wheel.flange_a)
    if isinstance(gb, c.LossyGearbox):
        gb.scaled_by(body.mass * wheel.radius**2)
    node = [wheel.flange_b, body.flange, resist.flange] + _friction(spec, s, body, "linear")
    if "spring_rate" in ld or "spring_preload" in ld:
        spring = s.add(c.Spring("spring", rate=ld.get("spring_rate", 0.0), preload=ld.get("spring_preload", 0.0)))
        node.append(spring.flange)
    s.connect(*node)
    return _common(spec, written, s, kind="linear", target=_target(spec, ("distance", "speed"), "linear"),
                   body=body.name)


def _build_rotary(spec: dict, written: dict):
    ld = spec["load"]
    for key in ("force", "spring_rate", "spring_preload"):
        if key in ld:
            raise EveryCalcError(f"load.{key} applies to a linear mechanism; this one is rotary (use load.torque).")
    if spec["drive"]:
        raise EveryCalcError("[drive] applies to a linear mechanism; a rotary one turns its load directly.")
    arm_spec = _arm(spec)
    if "inertia" not in ld and not arm_spec:
        raise EveryCalcError("[load] needs inertia (kg*m^2 about the output axis), or give [arm] mass and "
                             "cg_distance (an arm under gravity).")
    s = System(spec[""]["name"])
    mot, gb = _drive_train(spec, s)
    radius = _required(spec, "traction", "radius") if spec["traction"] else None
    out, traction = _traction(spec, s, mot, gb, radius)
    arm = c.ArmGravity("arm", **({"start_angle": 0.0} | arm_spec)) if arm_spec else None
    # By default a point mass at the centre of gravity, bound to the arm's parameters
    # so that a sweep over the mass or the distance moves the inertia with them.
    inertia = ld["inertia"] if "inertia" in ld else arm.mass * arm.cg_distance**2
    body = s.add(c.Inertia("load", inertia=inertia))  # first: its angle names the merged state
    if isinstance(gb, c.LossyGearbox):
        gb.scaled_by(body.inertia)
    resist = s.add(c.ConstantTorque("resist", torque=ld.get("torque", 0.0)))
    node = [out, body.flange, resist.flange] + ([s.add(arm).flange] if arm else []) + _friction(spec, s, body,
                                                                                                  "rotary")
    s.connect(*node)
    return _common(spec, written, s, kind="rotary", target=_target(spec, ("angle", "speed"), "rotary"),
                   body=body.name)


def _arm(spec: dict) -> dict:
    """An arm under gravity's mass, cg_distance and start_angle: from [arm], or from
    [load] with gravity = true as older files gave them (the same parameters, arm.*)."""
    arm, ld = spec["arm"], spec["load"]
    if arm:
        old = [k for k in ARM + ("gravity",) if k in ld]
        if old:
            raise EveryCalcError(f"load.{old[0]} and [arm] both describe the arm; give the arm in [arm] only "
                                 f"(gravity is the arm's).")
        section = "arm"
    elif ld.get("gravity"):
        section = "load"
    else:
        old = [k for k in ARM if k in ld]
        if old:
            raise EveryCalcError(f"load.{old[0]} is an arm's; a rotary load without gravity has none: give "
                                 f"[arm] mass and cg_distance for an arm, or leave it out.")
        return {}
    given = spec[section]
    return {"mass": _required(spec, section, "mass"), "cg_distance": _required(spec, section, "cg_distance"),
            **({"start_angle": given["start_angle"]} if "start_angle" in given else {})}


def _display_units(kind: str, written: dict) -> dict:
    """Units for the table: the file's own where it used them, else SI.

    ``written`` maps each dimension, and each key, to the unit first written.
    A file in inches, feet, pounds or lbf reports speeds in ft/s, as JVN does.
    """
    if kind == "linear":
        length = written.get("target.distance", written.get("length", "m"))
        length = "in" if length == "inch" else length
        imperial = length in ("in", "ft") or written.get("force") == "lbf" or written.get("mass") == "lb"
        return {"position": length if length in ("in", "ft", "m", "mm", "cm") else "m",
                "speed": "ft/s" if imperial else "m/s",
                "force": "lbf" if imperial else "N", "current": "A", "voltage": "V", "time": "s"}
    angle = written.get("target.angle", written.get("angle", "rad"))
    return {"position": angle if angle in ("deg", "rad", "revolution") else "rad",
            "speed": "rpm" if written.get("angular_speed") == "rpm" else "rad/s",
            "force": written.get("torque", "N*m") if written.get("torque") in ("N*m", "lbf*in", "lbf*ft",
                                                                              "in*lbf", "ft*lbf") else "N*m",
            "current": "A", "voltage": "V", "time": "s"}
