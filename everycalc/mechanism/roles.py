"""What each part of a connected system is for: its roles, found from the graph.

The engine, the studies and the FMU never name a component; they ask the mechanism
for its supply's resistance, its controller's duty, its motors' current or its target
body's speed, and get the variable's or parameter's name in the flat DAE.  The roles
are read off the graph by component class and connection, so a template file
(``kind = "linear"``) and a graph file that wires the same parts get the same roles:
  - a supply is a Battery: its EMF, its resistance, its terminal voltage (the bus);
  - a controller is a MotorController: its duty, its stator current limit per motor
    (None without one; REV's smart limit's stall limit for a smart one), its supply
    current limit (None without one), the supply current it draws; it feeds the motor group on its
    output pins from the supply on its bus pins;
  - a motor group is a DCMotor (``count`` identical motors): its count and per-motor current;
  - a target is a body's state with a value, and the path of transmissions (two-flange
    parts: gearboxes, wheels, clamps) from the motors that drive it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from .. import components as c
from ..errors import EveryCalcError
from ..system import System

MECHANICAL = ("rotational", "translational")


@dataclass
class Target:
    kind: str       # "position" or "speed"
    value: float    # SI: m, rad, m/s or rad/s
    key: str        # as written: "distance", "angle" or "speed" (a graph file: "value")
    variable: str = ""  # the body's state it is of, by its inspect name ("load.s")
    name: str = ""      # the target's name in a file with several ([targets.NAME]); "" for one


@dataclass(frozen=True)
class Supply:
    component: str
    emf: str                    # parameter, V
    resistance: str             # parameter, ohm
    bus: str                    # variable: the terminal voltage, V


@dataclass(frozen=True)
class Controller:
    component: str
    duty: str                   # parameter, -1 to 1
    current_limit: str | None   # parameter, A per motor; None: no limit
    supply_current: str         # variable, A: what it draws from the bus
    terminal: str               # variable, V: what it applies to its motors
    bus: str                    # variable, V: the bus at its input
    supply: str                 # the Supply it draws from (component)
    motor: str                  # the MotorGroup it drives (component)
    supply_current_limit: str | None = None  # parameter, A per controller; None: no supply limit
    smart_limits: tuple[str, str, str] | None = None  # REV's: stall and free limits (A), taper speed


@dataclass(frozen=True)
class MotorGroup:
    component: str
    count: str                  # parameter: identical motors on one shaft
    current: str                # variable, A per motor
    free_speed: str             # parameters: the motor's figures
    stall_torque: str
    stall_current: str
    nominal_voltage: str


@dataclass
class Body:
    """A target: the body whose state it is, and what drives that body."""
    target: Target
    component: str
    kind: str                   # "linear" (a Mass) or "rotary" (an Inertia)
    position: str               # its states
    speed: str
    effort: str                 # the flow at the drive's port on the body's node: its negative
                                # is what the drive delivers to the body (N or N*m)
    motor: str                  # the MotorGroup driving it
    free_speed: ca.SX           # the motors' free speed carried to the body, in the DAE's parameters
    clamp: str | None = None    # a friction clamp on the path from the motors (traction)
    clamp_speed: ca.SX | None = None   # the motors' free speed at the clamp's input: slip's scale
    start_angle: str | None = None     # parameter: an arm's angle at the start (an ArmGravity on the body)


@dataclass
class Roles:
    supplies: list[Supply] = field(default_factory=list)
    controllers: list[Controller] = field(default_factory=list)
    motors: list[MotorGroup] = field(default_factory=list)
    targets: list[Body] = field(default_factory=list)

    def drive_of(self, body: Body) -> tuple[MotorGroup, Controller | None]:
        """The motor group driving a target's body and the controller driving that group
        (None without one): whose current, supply current and bus are the body's figures."""
        motor = next(m for m in self.motors if m.component == body.motor)
        return motor, next((c for c in self.controllers if c.motor == body.motor), None)

    def one(self, what: str):
        """The only supply/controller/motor/target: what a one-mechanism study needs."""
        items = getattr(self, what)
        if len(items) != 1:
            raise EveryCalcError(f"this needs a mechanism with one {what[:-1]}; this one has {len(items)}.")
        return items[0]


def _nodes(system: System) -> dict[tuple[str, str], int]:
    """(component, port) -> the index of the connection set it is in."""
    return {(p.owner, p.name): i for i, ports in enumerate(system.connections) for p in ports}


def _neighbour(system, nodes, comp: str, port: str, kind):
    """The components on the node of comp.port, other than comp itself."""
    i = nodes.get((comp, port))
    if i is None:
        return []
    return [p for p in system.connections[i] if p.owner != comp and isinstance(system.components[p.owner], kind)]


def find_roles(system: System, targets: list[Target]) -> Roles:
    """The roles of ``system``, with ``targets`` each naming a body's state (``load.s``)."""
    comps, nodes = system.components, _nodes(system)
    roles = Roles()
    for comp in comps.values():
        n = comp.name
        if isinstance(comp, c.Battery):
            roles.supplies.append(Supply(n, f"{n}.voltage", f"{n}.resistance", f"{n}.v"))
        elif isinstance(comp, c.DCMotor):
            roles.motors.append(MotorGroup(n, f"{n}.count", f"{n}.i_each", f"{n}.free_speed",
                                           f"{n}.stall_torque", f"{n}.stall_current", f"{n}.nominal_voltage"))
    for comp in comps.values():
        if isinstance(comp, c.MotorController):
            n = comp.name
            supply = _neighbour(system, nodes, n, "bus_p", c.Battery)
            motor = _neighbour(system, nodes, n, "out_p", c.DCMotor)
            if len(supply) != 1 or len(motor) != 1:
                raise EveryCalcError(f"{n}: a controller needs one battery on {n}.bus_p and one motor on "
                                     f"{n}.out_p; found {len(supply)} and {len(motor)}.")
            limit = (f"{n}.current_limit" if isinstance(comp, (c.CurrentLimitedController,
                                                                c.StatorSupplyLimitedController))
                     else f"{n}.smart_stall_limit" if isinstance(comp, c.SmartLimitedController) else None)
            supply_limit = f"{n}.supply_current_limit" if hasattr(type(comp), "supply_current_limit") else None
            smart = (tuple(f"{n}.{k}" for k in ("smart_stall_limit", "smart_free_limit", "smart_limit_rpm"))
                     if isinstance(comp, c.SmartLimitedController) else None)
            roles.controllers.append(Controller(n, f"{n}.duty", limit, f"{n}.i_bus", f"{n}.v_out", f"{n}.v_bus",
                                                supply[0].owner, motor[0].owner, supply_limit, smart))
    roles.targets = [_body(system, nodes, t) for t in targets]
    return roles


def _body(system: System, nodes, target: Target) -> Body:
    comps = system.components
    owner, _, state = target_variable(target, system)
    body = comps[owner]
    linear = isinstance(body, c.Mass)
    position, speed = (f"{owner}.s", f"{owner}.v") if linear else (f"{owner}.phi", f"{owner}.w")
    path = _drive_path(system, nodes, owner)
    if path is None:
        raise EveryCalcError(f"{owner}: no motor drives this body; connect {owner}.flange through the "
                             f"transmission to a motor's flange.")
    motor, steps, port = path
    mot = comps[motor]
    speed_at = mot.free_speed
    clamp = clamp_speed = None
    for comp, forward in steps:
        if isinstance(comp, (c.FrictionClamp, c.SlipLatchClamp, c.SlipLatchClampBetweenBodies)) and clamp is None:
            clamp, clamp_speed = comp.name, speed_at
        ratio = comp.speed_ratio()
        speed_at = speed_at * ratio if forward else speed_at / ratio
    start_angle = next((f"{p.owner}.start_angle" for p in system.connections[nodes[(owner, "flange")]]
                        if isinstance(comps[p.owner], c.ArmGravity)), None)
    return Body(target, owner, "linear" if linear else "rotary", position, speed,
                f"{port[0]}.{port[1]}.{'f' if linear else 'tau'}", motor, speed_at, clamp, clamp_speed,
                start_angle)


def target_variable(target: Target, system: System) -> tuple[str, str, str]:
    """(component, '.', state) of the body a target names: a Mass's s or v, an Inertia's phi
    or w, and the one its kind asks for (a position target of a position)."""
    owner, dot, state = target.variable.rpartition(".")
    body = system.components.get(owner)
    states = {c.Mass: ("s", "v"), c.Inertia: ("phi", "w")}
    kind = next((k for k in states if isinstance(body, k)), None)
    if kind is None or state not in states[kind]:
        raise EveryCalcError(f"target variable = {target.variable!r} is not a body's state; give a Mass's "
                             f"s or v, or an Inertia's phi or w (such as \"load.s\").")
    if (state in ("s", "phi")) != (target.kind == "position"):
        raise EveryCalcError(f"target variable = {target.variable!r} is a "
                             f"{'position' if state in ('s', 'phi') else 'speed'}, not a {target.kind}.")
    return owner, dot, state


def _drive_path(system: System, nodes, owner: str):
    """(motor, [(transmission, forward)...] from the motor to the body, (component, port) on
    the body's node that the drive reaches it through), or None.  A transmission is a part
    with flange_a and flange_b; forward when the path enters at flange_a."""
    start = nodes.get((owner, "flange"))
    if start is None:
        return None
    for first in system.connections[start]:
        if first.owner == owner or first.kind not in MECHANICAL:
            continue
        found = _towards_motor(system, nodes, first, {start})
        if found is not None:
            motor, steps = found
            return motor, steps, (first.owner, first.name)
    return None


def _towards_motor(system, nodes, port, seen):
    """Walk from ``port`` through its component away from the body to a motor's flange."""
    comp = system.components[port.owner]
    if isinstance(comp, c.DCMotor):
        return comp.name, []
    if port.name not in ("flange_a", "flange_b") or not hasattr(comp, "speed_ratio"):
        return None
    other = "flange_a" if port.name == "flange_b" else "flange_b"
    i = nodes.get((comp.name, other))
    if i is None or i in seen:
        return None
    for nxt in system.connections[i]:
        if nxt.owner == comp.name:
            continue
        found = _towards_motor(system, nodes, nxt, seen | {i})
        if found is not None:
            motor, steps = found
            # walking back from the body, we entered at flange_b: the motor side is flange_a
            return motor, steps + [(comp, port.name == "flange_b")]
    return None
