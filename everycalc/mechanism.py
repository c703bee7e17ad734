"""Mechanism file (TOML with unit strings) -> a connected system of components.

The file is checked whole before anything is built: an unknown key gets a
did-you-mean, a wrong unit names the dimension it needs, a bad value names the
range it needs.  Every problem is one EveryCalcError sentence.
"""
from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from . import components as c
from .dae import Dae
from .errors import EveryCalcError
from .motors import FIGURES, motor_figures
from .system import System
from .units import to_si

# section -> key -> dimension ("bool", "str", "stages" are not quantities)
SCHEMA = {
    "": {"name": "str", "kind": "str"},
    "motor": {"name": "str", "count": "dimensionless", **FIGURES},
    "gearbox": {"ratio": "dimensionless", "stages": "stages", "efficiency": "dimensionless"},
    "battery": {"voltage": "voltage", "resistance": "resistance"},
    "controller": {"stator_current_limit": "current", "duty": "dimensionless"},
    "drive": {"diameter": "length", "radius": "length"},
    "load": {"mass": "mass", "inertia": "inertia", "force": "force", "torque": "torque",
             "gravity": "bool", "cg_distance": "length", "start_angle": "angle",
             "spring_rate": "stiffness", "spring_preload": "force"},
    "traction": {"friction_coefficient": "dimensionless", "normal_force": "force", "radius": "length"},
    "target": {"distance": "length", "angle": "angle", "speed": "speed"},
    "analysis": {"speed_loss_constant": "dimensionless"},
}
G = c.rotational.STANDARD_GRAVITY


@dataclass
class Target:
    kind: str       # "position" or "speed"
    value: float    # SI: m, rad, m/s or rad/s
    key: str        # as written: "distance", "angle" or "speed"


@dataclass
class Mechanism:
    """A connected system plus what the studies need to know about it.

    ``position`` and ``speed`` name the output body's states; the other names
    are observed variables of the flat DAE.
    """
    name: str
    kind: str
    system: System
    target: Target
    position: str
    speed: str
    effort: str                 # cut force/torque at the drive's output flange; its negative
                                # is what the drive delivers to the load
    free_speed_expr: object     # seed eq 23, in the DAE's parameters
    traction: bool = False
    speed_loss_constant: float = 0.81
    display_units: dict = field(default_factory=dict)
    motor_current: str = "motor.i_each"
    supply_current: str = "controller.i_bus"
    bus_voltage: str = "controller.v_bus"
    _dae: Dae | None = None

    @property
    def dae(self) -> Dae:
        if self._dae is None:
            self._dae = self.system.flatten()
        return self._dae

    def _repr_latex_(self) -> str:
        """A notebook cell shows the model: components' equations, connections, the flat system."""
        from .inspection.latex import mechanism_latex

        return "$$" + mechanism_latex(self) + "$$"

    def _repr_html_(self) -> str:
        import html

        from .inspection.model import lines

        return f"<pre>{html.escape(chr(10).join(lines(self)))}</pre>"

    @classmethod
    def from_file(cls, path: str | Path) -> "Mechanism":
        path = Path(path)
        try:
            with open(path, "rb") as f:
                data = tomllib.load(f)
        except FileNotFoundError:
            raise EveryCalcError(f"{path}: no such file; give the path of a mechanism .toml file.") from None
        except IsADirectoryError:
            raise EveryCalcError(f"{path} is a folder; give the path of a mechanism .toml file.") from None
        except tomllib.TOMLDecodeError as e:
            raise EveryCalcError(f"{path}: TOML syntax error: {e}.") from None
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: dict) -> "Mechanism":
        spec, written = _read(data)
        return (_build_linear if spec[""]["kind"] == "linear" else _build_rotary)(spec, written)


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" Did you mean {close[0]!r}?" if close else ""


def _read(data: dict) -> tuple[dict, dict]:
    """Validate keys and units; return SI values by section and the units written."""
    spec: dict[str, dict] = {s: {} for s in SCHEMA}
    written: dict[str, str] = {}
    for section, body in data.items():
        if isinstance(body, dict):
            if section not in SCHEMA or section == "":
                raise EveryCalcError(f"unknown section [{section}].{_suggest(section, SCHEMA)} "
                                     f"Sections: {', '.join(s for s in SCHEMA if s)}.")
            items = body.items()
        else:
            section, items = "", [(section, body)]
        for key, value in items:
            full = f"{section}.{key}" if section else key
            if key not in SCHEMA[section]:
                known = SCHEMA[section]
                raise EveryCalcError(f"unknown key {full!r}.{_suggest(key, known)} "
                                     f"Known keys{' in [' + section + ']' if section else ''}: {', '.join(known)}.")
            dim = SCHEMA[section][key]
            if full == "target.speed" and data.get("kind") == "rotary":
                dim = "angular_speed"
            spec[section][key] = _value(full, value, dim, written)
    top = spec[""]
    top.setdefault("name", "mechanism")
    if top.get("kind") not in ("linear", "rotary"):
        raise EveryCalcError(f"kind = {top.get('kind')!r}: give kind = \"linear\" or kind = \"rotary\".")
    return spec, written


def _value(key: str, value, dim: str, written: dict):
    if dim == "str":
        if not isinstance(value, str):
            raise EveryCalcError(f"{key} must be a string, got {value!r}.")
        return value
    if dim == "bool":
        if not isinstance(value, bool):
            raise EveryCalcError(f"{key} must be true or false, got {value!r}.")
        return value
    if dim == "stages":
        ok = isinstance(value, list) and value and all(
            isinstance(s, list) and len(s) == 2 and all(isinstance(t, (int, float)) and t > 0 for t in s)
            for s in value)
        if not ok:
            raise EveryCalcError(f"{key} must be a list of [driving, driven] tooth counts, "
                                 f"such as [[12, 40], [14, 40]], got {value!r}.")
        return math.prod(driven / driving for driving, driven in value)
    si, unit = to_si(value, dim, key)
    if unit:
        written.setdefault(dim, unit)
        written[key] = unit
    return si


def _positive(spec, section, key, required=True, default=None):
    value = spec[section].get(key, default)
    if value is None:
        if required:
            raise EveryCalcError(f"[{section}] needs {key}.")
        return None
    if not value > 0:
        raise EveryCalcError(f"{section}.{key} must be greater than 0, got {value:g}.")
    return value


def _drive_train(spec: dict, s: System):
    """Battery, controller, motors and gearbox: common to every mechanism."""
    m = spec["motor"]
    figures = motor_figures(m["name"]) if "name" in m else {}
    figures.update({k: m[k] for k in FIGURES if k in m})
    missing = [k for k in FIGURES if k not in figures and k != "nominal_voltage"]
    if missing:
        raise EveryCalcError(f"[motor] needs name (a library motor) or {', '.join(missing)}.")
    # Ranges (a whole motor count, efficiency in (0, 1], duty in [-1, 1], resistance >= 0)
    # are the components' Param checks, which name the file's keys: the sections are
    # the components' names.
    count = spec["motor"].get("count", 1.0)
    g = spec["gearbox"]
    if "ratio" in g and "stages" in g:
        raise EveryCalcError("[gearbox] has both ratio and stages; keep one.")
    ratio = _positive(spec, "gearbox", "ratio" if "stages" not in g else "stages")
    eff = g.get("efficiency", 1.0)
    b = spec["battery"]
    duty = spec["controller"].get("duty", 1.0)

    bat = s.add(c.Battery("battery", **{k: b[k] for k in ("voltage", "resistance") if k in b}))
    gnd = s.add(c.Ground("ground"))
    mot = s.add(c.DCMotor("motor", count=count, **figures))
    limit = _positive(spec, "controller", "stator_current_limit", required=False)
    # One controller per motor: the controllers' count is the motors' count symbol.
    ctl_c = (s.add(c.CurrentLimitedController(
        "controller", duty=duty, count=mot.count, current_limit=limit,
        resistance_scale=mot.nominal_voltage / (mot.count * mot.stall_current)))
        if limit else s.add(c.MotorController("controller", duty=duty, count=mot.count)))
    gb = s.add(c.Gearbox("gearbox", ratio=ratio, efficiency=eff))
    s.connect(bat.p, ctl_c.bus_p)
    s.connect(bat.n, ctl_c.bus_n, gnd.g)
    s.connect(ctl_c.out_p, mot.p)
    s.connect(ctl_c.out_n, mot.n)
    s.connect(mot.flange, gb.flange_a)
    return mot, gb


def _traction(spec: dict, s: System, mot, gb, radius: float, weight=None):
    """Insert the friction clamp after the gearbox when [traction] is given.

    The normal force defaults to ``weight``, an expression of the body's
    parameters, so a sweep over the mass moves the traction limit with it."""
    t = spec["traction"]
    flange = gb.flange_b
    if not t:
        return flange, False
    mu = _positive(spec, "traction", "friction_coefficient")
    normal = _positive(spec, "traction", "normal_force", required=weight is None)
    normal = weight if normal is None else normal
    slope = mot.count * gb.ratio**2 * gb.efficiency * mot.stall_torque / mot.free_speed
    clamp = s.add(c.FrictionClamp("traction", friction_coefficient=mu, normal_force=normal, radius=radius,
                                  slope_scale=slope))
    s.connect(flange, clamp.flange_a)
    return clamp.flange_b, True


def _target(spec: dict, allowed: tuple[str, ...], kind: str) -> Target:
    given = [k for k in spec["target"]]
    bad = [k for k in given if k not in allowed]
    if bad:
        raise EveryCalcError(f"target.{bad[0]} does not apply to a {kind} mechanism; "
                             f"give one of {', '.join('target.' + a for a in allowed)}.")
    if len(given) != 1:
        raise EveryCalcError(f"[target] needs exactly one of {', '.join(allowed)}.")
    key = given[0]
    value = _positive(spec, "target", key)
    return Target("speed" if key == "speed" else "position", value, key)


def _common(spec, written, system, *, kind, target, position, speed, effort, free_speed, traction):
    return Mechanism(
        name=spec[""]["name"], kind=kind, system=system, target=target,
        position=position, speed=speed, effort=effort, free_speed_expr=free_speed,
        traction=traction, speed_loss_constant=_speed_loss_constant(spec),
        display_units=_display_units(kind, written))


def _speed_loss_constant(spec: dict) -> float:
    slc = spec["analysis"].get("speed_loss_constant", 0.81)
    if not 0 < slc <= 1:
        raise EveryCalcError(f"analysis.speed_loss_constant must be in (0, 1], got {slc:g}.")
    return slc


def _build_linear(spec: dict, written: dict) -> Mechanism:
    for key in ("inertia", "torque", "cg_distance", "start_angle"):
        if key in spec["load"]:
            raise EveryCalcError(f"load.{key} applies to a rotary mechanism; this one is linear.")
    d = spec["drive"]
    if "diameter" in d and "radius" in d:
        raise EveryCalcError("[drive] has both diameter and radius; keep one.")
    radius = (_positive(spec, "drive", "diameter") / 2 if "diameter" in d
              else _positive(spec, "drive", "radius"))
    mass = _positive(spec, "load", "mass")
    ld = spec["load"]
    s = System(spec[""]["name"])
    mot, gb = _drive_train(spec, s)
    body = s.add(c.Mass("load", mass=mass, gravity=G if ld.get("gravity") else 0.0))
    out, traction = _traction(spec, s, mot, gb, radius, body.mass * G)
    wheel = s.add(c.Wheel("drive", radius=radius))
    resist = s.add(c.ConstantForce("resist", force=ld.get("force", 0.0)))
    s.connect(out, wheel.flange_a)
    node = [wheel.flange_b, body.flange, resist.flange]
    if "spring_rate" in ld or "spring_preload" in ld:
        if ld.get("spring_rate", 0.0) < 0:
            raise EveryCalcError(f"load.spring_rate must be 0 or more, got {ld['spring_rate']:g}.")
        spring = s.add(c.Spring("spring", rate=ld.get("spring_rate", 0.0), preload=ld.get("spring_preload", 0.0)))
        node.append(spring.flange)
    s.connect(*node)
    free = mot.free_speed / gb.ratio * wheel.radius
    return _common(spec, written, s, kind="linear", target=_target(spec, ("distance", "speed"), "linear"),
                   position="load.s", speed="load.v", effort="drive.flange_b.f", free_speed=free,
                   traction=traction)


def _build_rotary(spec: dict, written: dict) -> Mechanism:
    ld = spec["load"]
    for key in ("force", "spring_rate", "spring_preload"):
        if key in ld:
            raise EveryCalcError(f"load.{key} applies to a linear mechanism; this one is rotary (use load.torque).")
    if spec["drive"]:
        raise EveryCalcError("[drive] applies to a linear mechanism; a rotary one turns its load directly.")
    gravity = ld.get("gravity", False)
    if gravity:
        mass = _positive(spec, "load", "mass")
        cg = _positive(spec, "load", "cg_distance")
    if "inertia" not in ld and not gravity:
        raise EveryCalcError("[load] needs inertia (kg*m^2 about the output axis).")
    s = System(spec[""]["name"])
    mot, gb = _drive_train(spec, s)
    radius = _positive(spec, "traction", "radius") if spec["traction"] else None
    out, traction = _traction(spec, s, mot, gb, radius)
    arm = c.ArmGravity("arm", mass=mass, cg_distance=cg, start_angle=ld.get("start_angle", 0.0)) if gravity else None
    # By default a point mass at the centre of gravity, bound to the arm's parameters
    # so that a sweep over the mass or the distance moves the inertia with them.
    inertia = _positive(spec, "load", "inertia") if "inertia" in ld else arm.mass * arm.cg_distance**2
    body = s.add(c.Inertia("load", inertia=inertia))  # first: its angle names the merged state
    resist = s.add(c.ConstantTorque("resist", torque=ld.get("torque", 0.0)))
    node = [out, body.flange, resist.flange] + ([s.add(arm).flange] if arm else [])
    s.connect(*node)
    effort = "traction.flange_b.tau" if traction else "gearbox.flange_b.tau"
    return _common(spec, written, s, kind="rotary", target=_target(spec, ("angle", "speed"), "rotary"),
                   position="load.phi", speed="load.w", effort=effort, free_speed=mot.free_speed / gb.ratio,
                   traction=traction)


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
