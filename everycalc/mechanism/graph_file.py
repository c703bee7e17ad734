"""Graph files: components by name, wired by ``connections`` -> a connected system.

    name = "Case B as a graph"
    connections = [["battery.p", "controller.bus_p"], ...]   # the ports each connect joins
    [components.battery]
    type = "Battery"            # a component class: the library's, or the user's own (parts.py)
    voltage = "12 V"            # its parameters: unit strings (SI numbers in code, si=True)
    [target]                    # or several: [targets.NAME], each with variable and value
    variable = "load.s"
    value = "12 in"

The file is checked whole before it is used, and every problem is one sentence naming
the component and port: an unknown type or port (with did-you-mean), a connection of
a pin to a flange, a port left unconnected or listed twice, a piece of the graph that is no
mechanism of its own (graph_checks.py: a body no drive pushes, a component with no path to the
rest), a target that is not a body's state, a system the equations do not determine.
What the templates bind (templates.py), a graph binds the same way where the file leaves
it out, finding the parts through the connections: a controller's count is its motor
group's, a current limit's numerical scale its motor's figures, a friction clamp's slip
scale the drive's slope (its radius the wheel's and its normal force the body's weight
beside it), an Inertia beside an arm the arm's point mass.
"""
from __future__ import annotations

import difflib

from .. import components as c
from ..components.base import within
from ..components.electrical import lower_limited
from ..components.subsystem import Subsystem
from ..errors import EveryCalcError, name, shown
from ..motors import motor_figures
from ..system import System
from ..units import DIMENSIONS, MAX_LENGTH, READINGS, describe, no_unit, parse, to_si
from ..components import modes
from . import back_drive, brownout, templates
from .graph_checks import check_whole
from .parts import library_types, user_types
from .roles import Target

TOP = ("name", "connections", "components", "target", "targets", "analysis", "brownout")
# A body's states: its class -> state -> (target kind, the value's dimension, what a
# template's [target] calls it: the key messages and the report name the target by)
STATES = {c.Mass: {"s": ("position", "length", "distance"), "v": ("speed", "speed", "speed")},
          c.Inertia: {"phi": ("position", "angle", "angle"), "w": ("speed", "angular_speed", "speed")}}
PORT_KIND = {"pin": "an electrical pin", "rotational": "a rotational flange",
             "translational": "a translational flange"}
G = c.rotational.STANDARD_GRAVITY


def is_graph(data) -> bool:
    return isinstance(data, dict) and ("components" in data or "connections" in data)


def _suggest(word, options) -> str:
    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6) \
        if len(str(word)) < 100 else []
    return f" Did you mean {close[0]!r}?" if close else ""


def build(data: dict, si: bool = False, components=None, varying: bool = False):
    """A graph file's data -> (system, targets, the Mechanism's other fields), as templates.build."""
    if "kind" in data:
        raise EveryCalcError("kind belongs to a template file; a graph file ([components.NAME]) has none: "
                             "remove kind.")
    for key in data:
        if key not in TOP:
            raise EveryCalcError(f"unknown key {shown(key)} in a graph file.{_suggest(key, TOP)} "
                                 f"Keys: {', '.join(TOP)}.")
    label = templates._value("name", data.get("name", "mechanism"), "str", None, {})
    types = library_types() | user_types(components)
    tables = _tables(data, types)
    joins = _joins(data, tables)
    written: dict[str, str] = {}
    # CTRE's lower supply limit: the controller gets its mode, upper or lower limit in force.
    tables = {n: (_lower_limited(n, cls, body), body) for n, (cls, body) in tables.items()}
    # [brownout]: every controller gets a mode, enabled or disabled (components/modes.py).
    rule = brownout.read(data.get("brownout"), lambda key, v, kind, bounds: templates._value(
        key, v, kind, bounds, written, si))
    if rule is not None:
        tables = {n: (modes.switchable(cls, rule.neutral) if issubclass(cls, c.MotorController)
                      else modes.brownout_timed(cls, rule.off_time) if issubclass(cls, c.Battery) else cls, body)
                  for n, (cls, body) in tables.items()}
    # The gearbox's law by direction of power where it can be back-driven (back_drive.py).
    given, angle = back_drive.graph_values(tables, data.get("target"), si, quantity)
    why = back_drive.graph_reason(tables, rule, given, angle) or (back_drive.VARYING if varying else None)
    tables = {n: (back_drive.graph_gearbox(n, cls, body, why, given), body) for n, (cls, body) in tables.items()}
    built = _construct(tables, joins, si, written)
    back_drive.scale_graph_gearboxes(built, joins, tables)
    guards = back_drive.graph_guards(tables, built, given, angle, why)
    system = System(label)
    for comp in built.values():
        system.add(comp)
    exposed = {k: v for comp in built.values() if isinstance(comp, Subsystem) for k, v in comp.exposed().items()}
    _connect(system, built, joins)
    check_whole(system, exposed)
    targets = _targets(data, system, si, written)
    analysis = data.get("analysis", {})
    if not isinstance(analysis, dict) or set(analysis) - {"speed_loss_constant"}:
        raise EveryCalcError("[analysis] takes speed_loss_constant only.")
    slc = (templates._value("analysis.speed_loss_constant", analysis["speed_loss_constant"], "dimensionless",
                            templates.SCHEMA["analysis"]["speed_loss_constant"][1], {})
           if "speed_loss_constant" in analysis else 0.81)
    return system, targets, dict(
        name=label, speed_loss_constant=slc, brownout=rule, display_units=_display_units(system, targets, written),
        guards=guards,
        name_tables=lambda dae: ({}, {}),
        keys_given=tuple(f"{n}.{k}" for n, (_, body) in tables.items() for k in body if k not in ("type", "motor")))


def _lower_limited(cname: str, cls: type, body: dict) -> type:
    """A CTRE supply-limited controller's class with the lower supply limit, if its table
    gives one (both keys or neither: templates.lower_limit's rule)."""
    keys = [k for k in ("supply_current_lower_limit", "supply_current_lower_time") if k in body]
    if not keys or not issubclass(cls, c.SupplyLimitedController):
        return cls
    if len(keys) == 1:
        other = ({"supply_current_lower_limit", "supply_current_lower_time"} - set(keys)).pop()
        raise EveryCalcError(f"{cname}.{keys[0]} needs {cname}.{other}: a lower supply limit takes over after "
                             "its time (0 s: no lower limit); give both or neither.")
    return lower_limited(cls)


def _display_units(system: System, targets: list[Target], written: dict) -> dict:
    """The table's units, as a template's: the file's own where it used them.  With several
    targets, each target's by its name, its position in the unit its value was written in."""
    def units(target: Target, own: dict) -> dict:
        body = system.components[target.variable.rpartition(".")[0]]
        return templates._display_units("linear" if isinstance(body, c.Mass) else "rotary", own)
    if len(targets) == 1:
        return units(targets[0], written)
    out = {}
    for t in targets:
        own = {k: v for k, v in written.items() if not k.startswith("target.")}
        unit = written.get(f"targets.{t.name}.value")
        if unit and t.kind == "position":
            own["target.distance" if t.key == "distance" else "target.angle"] = unit
        out[t.name] = units(t, own)
    return out


def _tables(data: dict, types: dict) -> dict[str, tuple[type, dict]]:
    """Component name -> (class, its table without type)."""
    comps = data.get("components")
    if not isinstance(comps, dict) or not comps:
        raise EveryCalcError("a graph file needs [components.NAME] tables, each with a type, such as "
                             "[components.battery] type = \"Battery\".")
    out = {}
    for cname, body in comps.items():
        if not isinstance(body, dict):
            raise EveryCalcError(f"components.{name(cname)} must be a table, [components.{name(cname)}] with "
                                 f"its type and parameters, got {shown(body)}.")
        if not cname or not all(ch.isalnum() or ch == "_" for ch in cname) or len(cname) > 100:
            raise EveryCalcError(f"components.{shown(cname)}: a component's name is letters, digits and _, "
                                 f"such as motor or arm_2.")
        kind = body.get("type")
        if not isinstance(kind, str):
            raise EveryCalcError(f"{cname} has no type; give type = the component's class, such as "
                                 f"type = \"DCMotor\".")
        if kind not in types:
            raise EveryCalcError(f"{cname}: type {shown(kind)} is not a component.{_suggest(kind, types)} "
                                 f"Types: {', '.join(types)} (your own with --components parts.py).")
        out[cname] = (types[kind], {k: v for k, v in body.items() if k != "type"})
    return out


def _joins(data: dict, tables: dict) -> list[list[tuple[str, str]]]:
    """The connections as (component, port) lists, each component a known one."""
    conns = data.get("connections")
    if not isinstance(conns, list) or not conns:
        raise EveryCalcError("a graph file needs connections = [[\"battery.p\", \"controller.bus_p\"], ...] at "
                             "the top of the file, before the first table.")
    out = []
    for i, conn in enumerate(conns, 1):
        if not isinstance(conn, list) or len(conn) < 2 or not all(isinstance(p, str) for p in conn):
            raise EveryCalcError(f"connection {i} must list two or more ports as \"component.port\", "
                                 f"got {shown(conn)}.")
        join = []
        for p in conn:
            owner, dot, port = p.rpartition(".")
            if not dot or owner not in tables:
                what = owner if dot else p
                raise EveryCalcError(f"connection {i}: {shown(p)} names no component {shown(what)}."
                                     f"{_suggest(what, tables)} Ports are \"component.port\", such as "
                                     f"\"motor.flange\".")
            join.append((owner, port))
        out.append(join)
    return out


def _construct(tables: dict, joins: list, si: bool, written: dict) -> dict:
    """The components, in the file's order; those whose defaults bind to others' parameters
    (controllers, clamps, an arm's inertia) made after the ones they bind to."""
    made: dict = {}
    later = (c.MotorController, c.FrictionClamp, c.Inertia)
    for rank in (0, 1):
        for cname, (cls, body) in tables.items():
            if (rank == 1) == issubclass(cls, later):
                values = _values(cname, cls, body, si, written)
                values = _bindings(cname, cls, values, made, tables, joins) | values
                try:
                    made[cname] = cls(cname, **values)
                except TypeError as e:   # a user's class whose __init__ takes other arguments
                    raise EveryCalcError(f"{cname}: {cls.__name__}({cname!r}, ...) could not be made: {e}.") from None
    return {n: made[n] for n in tables}


def _values(cname: str, cls: type, body: dict, si: bool, written: dict) -> dict:
    params = cls.params()
    values = {}
    if "motor" in body and issubclass(cls, c.DCMotor):
        if not isinstance(body["motor"], str):
            raise EveryCalcError(f"{cname}.motor must be a library motor's name, such as \"NEO\", got "
                                 f"{shown(body['motor'])}.")
        values = motor_figures(body["motor"])
    for key, value in body.items():
        if key == "motor" and issubclass(cls, c.DCMotor):
            continue
        if key not in params:
            extra = ", motor (a library motor's name)" if issubclass(cls, c.DCMotor) else ""
            raise EveryCalcError(f"{cname}: {cls.__name__} has no parameter {shown(key)}.{_suggest(key, params)} "
                                 f"Its parameters: {', '.join(params) or 'none'}{extra}.")
        values[key] = quantity(f"{cname}.{key}", value, params[key], si, written)
    for key, value in values.items():
        other = params[key].bounds.below
        if other and other in values and not value < values[other]:
            raise EveryCalcError(f"{cname}.{key} must be less than {cname}.{other}, got {value:g} and "
                                 f"{values[other]:g} {params[key].unit}.")
    return values


def quantity(key: str, value, param, si: bool, written: dict) -> float:
    """A parameter's value in SI from a unit string or, in SI code (si=True) or without a
    dimension, a number; range-checked by the parameter's bounds."""
    unit = param.unit
    if unit in ("1", ""):
        number = to_si(value, "dimensionless", key)[0]
        return within(key, number, param.bounds, "1", value)
    dims = parse(f"1 {unit}", key)[2]
    dimension = next((k for k, d in DIMENSIONS.items() if d == dims), None)
    if isinstance(value, str):
        if len(value) > MAX_LENGTH:
            raise EveryCalcError(f"{key} = {shown(value)} is {len(value)} characters long; a quantity is a "
                                 f"number and a unit, under {MAX_LENGTH} characters.")
        number, spelled, got, factor = parse(value, key)
        if spelled is None:
            raise EveryCalcError(no_unit(key, value, dimension) if dimension in READINGS
                                 else f"{key} = {shown(value)} has no unit: write \"{value.strip()} {unit}\".")
        if got != dims:
            raise EveryCalcError(f"{key} = {shown(value)} is {describe(got)}; give {describe(dims)}, such as "
                                 f"\"1 {unit}\".")
        number = float(number) * factor
        if dimension:
            written.setdefault(dimension, spelled)
        written[key] = spelled
    elif si:
        number = to_si(value, "dimensionless", key)[0]
    else:
        raise EveryCalcError(no_unit(key, value, dimension) if dimension in READINGS
                             else f"{key} = {shown(value)} has no unit: write \"{value} {unit}\".")
    return within(key, number, param.bounds, unit, value)


def _others(joins, cname: str, port: str):
    """The (component, port)s joined to cname.port."""
    return [q for j in joins if (cname, port) in j for q in j if q != (cname, port)]


def _bindings(cname: str, cls: type, values: dict, made: dict, tables: dict, joins: list) -> dict:
    """Defaults bound to other components' parameters, found through the connections."""
    out = {}
    if issubclass(cls, c.MotorController):
        motors = [made[o] for o, p in _others(joins, cname, "out_p") if isinstance(made.get(o), c.DCMotor)]
        if len(motors) == 1:
            mot = motors[0]
            out["count"] = mot.count
            if issubclass(cls, (c.CurrentLimitedController, c.LimitedController)):
                out["resistance_scale"] = mot.nominal_voltage / (mot.count * mot.stall_current)
            if issubclass(cls, c.SmartLimitedController):   # the speed it tapers by, its motor's
                out |= {f"motor_{k}": getattr(mot, k) for k in ("free_speed", "stall_current", "free_current",
                                                                "nominal_voltage")}
    elif issubclass(cls, c.FrictionClamp):
        found = _drive_slope(cname, made, tables, joins)
        if found is not None:   # as templates._traction writes it for one gearbox
            mot, factor = found
            out["slope_scale"] = mot.count * factor * mot.stall_torque / mot.free_speed
        wheels = [made[o] for o, p in _others(joins, cname, "flange_b") if isinstance(made.get(o), c.Wheel)
                  and p == "flange_a"]
        if len(wheels) == 1:
            out["radius"] = wheels[0].radius
            bodies = [made[o] for o, p in _others(joins, wheels[0].name, "flange_b")
                      if isinstance(made.get(o), c.Mass)]
            if len(bodies) == 1:
                out["normal_force"] = bodies[0].mass * G
    elif issubclass(cls, c.Inertia):
        arms = [made[o] for o, p in _others(joins, cname, "flange") if isinstance(made.get(o), c.ArmGravity)]
        if len(arms) == 1:
            out["inertia"] = arms[0].mass * arms[0].cg_distance ** 2
    return out


def _drive_slope(cname: str, made: dict, tables: dict, joins: list, seen=()):
    """The motors' torque-speed slope carried to cname.flange_a through the gearboxes and
    clamps between them (ratio^2 * efficiency through a gearbox), or None without a motor."""
    for o, p in _others(joins, cname, "flange_a"):
        comp, cls = made.get(o), tables[o][0]
        if isinstance(comp, c.DCMotor):
            return comp, 1
        if p == "flange_b" and o not in seen and issubclass(cls, (c.Gearbox, c.FrictionClamp)):
            found = _drive_slope(o, made, tables, joins, seen + (cname,))
            if found is not None:
                mot, factor = found
                return mot, factor * comp.ratio**2 * comp.efficiency if isinstance(comp, c.Gearbox) else factor
    return None


def _connect(system: System, built: dict, joins: list) -> None:
    seen: dict[tuple[str, str], int] = {}
    for i, join in enumerate(joins, 1):
        ports = []
        for owner, port in join:
            comp = built[owner]
            if port not in comp.ports:
                raise EveryCalcError(f"connection {i}: {owner} ({type(comp).__name__}) has no port {shown(port)}."
                                     f"{_suggest(port, comp.ports)} Its ports: {', '.join(comp.ports)}.")
            if (owner, port) in seen:
                raise EveryCalcError(f"{owner}.{port} is in connections {seen[owner, port]} and {i}; list all "
                                     f"that it joins in one connection.")
            seen[owner, port] = i
            ports.append(comp.ports[port])
        owners = [p.owner for p in ports]
        twice = next((o for o in owners if owners.count(o) > 1), None)
        if twice is not None:
            a, b = [f"{o}.{n}" for o, n in join if built[o].ports[n].owner == twice][:2]
            raise EveryCalcError(f"connection {i} joins {a} and {b}: two ports of one component joined to each "
                                 f"other short it (its equations already relate them); connect each to the "
                                 f"other side.")
        first = ports[0]
        for (owner, port), p in zip(join[1:], ports[1:]):
            if p.kind != first.kind:
                raise EveryCalcError(f"connection {i} joins {join[0][0]}.{join[0][1]} ({PORT_KIND[first.kind]}) "
                                     f"to {owner}.{port} ({PORT_KIND[p.kind]}); a connection joins ports of "
                                     f"one kind.")
        system.connect(*ports)


def _targets(data: dict, system: System, si: bool, written: dict) -> list[Target]:
    if "target" in data and "targets" in data:
        raise EveryCalcError("give [target] (one) or [targets.NAME] tables (several), not both.")
    if "targets" in data:
        many = data["targets"]
        if not isinstance(many, dict) or not many or not all(isinstance(t, dict) for t in many.values()):
            raise EveryCalcError("targets must be [targets.NAME] tables, each with variable and value.")
        return [_target(f"targets.{n}", t, system, si, written, n) for n, t in many.items()]
    if not isinstance(data.get("target"), dict):
        raise EveryCalcError("a graph file needs [target] with variable (a body's state, such as \"load.s\") "
                             "and value (such as \"12 in\").")
    return [_target("target", data["target"], system, si, written, "")]


def _target(where: str, table: dict, system: System, si: bool, written: dict, tname: str) -> Target:
    extra = set(table) - {"variable", "value"}
    if extra or "variable" not in table or "value" not in table:
        bad = f"{where}.{sorted(map(str, extra))[0]} is not a target's key; " if extra else ""
        raise EveryCalcError(f"{bad}[{where}] needs variable (a body's state, such as \"load.s\") and value.")
    variable = table["variable"]
    bodies = {f"{n}.{s}": (cls_states, s) for n, comp in system.components.items()
              for cls, cls_states in STATES.items() if isinstance(comp, cls) for s in cls_states}
    if variable not in bodies:
        hint = _suggest(variable, bodies) if isinstance(variable, str) else ""
        raise EveryCalcError(f"{where}.variable = {shown(variable)} is not a body's state.{hint} Give a Mass's s "
                             f"or v, or an Inertia's phi or w: {', '.join(bodies) or 'this mechanism has no body'}.")
    states, state = bodies[variable]
    kind, dimension, said = states[state]
    key = f"{where}.value"
    value, unit = to_si(table["value"], dimension, key)
    if unit is None and (isinstance(table["value"], str) or not si):
        raise EveryCalcError(no_unit(key, table["value"], dimension))
    if unit:
        written.setdefault(dimension, unit)
        written[key] = unit
        if kind == "position":
            written.setdefault("target.distance" if dimension == "length" else "target.angle", unit)
    value = within(key, value, templates.TARGET, templates.SI[dimension], table["value"])
    return Target(kind, value, said, variable, tname)
