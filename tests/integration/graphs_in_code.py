"""Mechanisms built in code as graphs of components (as mechanism/templates.py's
_drive_train wires them), for the FMU and linearization tests of several controllers
and of a push from outside: Case B with an ExternalForce on its load, and two elevators
on one battery with resistance, each with its own current-limited controller."""
from __future__ import annotations

from everycalc import components as c
from everycalc.mechanism import Mechanism
from everycalc.mechanism.roles import Target
from everycalc.motors import motor_figures
from everycalc.system import System

LB, LBF, INCH, G = 0.45359237, 4.4482216152605, 0.0254, 9.80665


def drive_train(s: System, prefix: str, motor: str, count: int, ratio: float, eff: float,
                limit: float | None = None, duty: float = 1.0):
    """Controller, motors and gearbox of one mechanism: (controller, the gearbox's output flange);
    the controller's bus pins are for the caller to connect (``bus``)."""
    mot = s.add(c.DCMotor(f"{prefix}motor", count=count, **motor_figures(motor)))
    ctl = (s.add(c.CurrentLimitedController(f"{prefix}controller", duty=duty, count=mot.count, current_limit=limit,
                                            resistance_scale=mot.nominal_voltage / (mot.count * mot.stall_current)))
           if limit else s.add(c.MotorController(f"{prefix}controller", duty=duty, count=mot.count)))
    gb = s.add(c.Gearbox(f"{prefix}gearbox", ratio=ratio, efficiency=eff))
    s.connect(ctl.out_p, mot.p)
    s.connect(ctl.out_n, mot.n)
    s.connect(mot.flange, gb.flange_a)
    return ctl, gb.flange_b


def bus(s: System, battery, ground, controllers) -> None:
    """Every controller on the battery: one node of the positive pins, one of the negative
    pins with the ground (a port joins one connection set)."""
    s.connect(battery.p, *[ctl.bus_p for ctl in controllers])
    s.connect(battery.n, *[ctl.bus_n for ctl in controllers], ground.g)


def elevator(s: System, prefix: str, out, radius: float, mass: float, gravity: float, force: float, *more):
    """Wheel, mass and a resisting force on the gearbox output ``out`` (and ``more`` flanges
    on the mass's node); the mass."""
    wheel = s.add(c.Wheel(f"{prefix}drive", radius=radius))
    body = s.add(c.Mass(f"{prefix}load", mass=mass, gravity=gravity))
    resist = s.add(c.ConstantForce(f"{prefix}resist", force=force))
    s.connect(out, wheel.flange_a)
    s.connect(wheel.flange_b, body.flange, resist.flange, *more)
    return body


def case_b_pushed(push: float = 0.0) -> Mechanism:
    """Case B (seed: BAG, 100:1 at 0.8, 1 in drum, 154 lb against 154 lbf, 12 in) with an
    ExternalForce ``push`` (N, against the motion) on its load."""
    s = System("Case B pushed")
    bat, gnd = s.add(c.Battery("battery", voltage=12.0)), s.add(c.Ground("ground"))
    ctl, out = drive_train(s, "", "BAG", 1, 100.0, 0.8)
    bus(s, bat, gnd, [ctl])
    ext = s.add(c.ExternalForce("push", force=push))
    elevator(s, "", out, 1 * INCH, 154 * LB, 0.0, 154 * LBF, ext.flange)
    return Mechanism.of_system(s, [Target("position", 12 * INCH, "value", variable="load.s")])


# Two elevators, each its own controller (both current-limited, at different limits) and
# motors, on one 12 V battery of 0.02 ohm: each one's current sags the other's bus.
TWO = {"left": dict(motor="NEO", count=2, ratio=20.0, eff=0.9, limit=40.0, radius=0.02, mass=12.0, force=0.0,
                    target=0.9),
       "right": dict(motor="Falcon 500", count=1, ratio=15.0, eff=0.85, limit=60.0, radius=0.025, mass=6.0,
                     force=10.0, target=0.7)}
RESISTANCE = 0.02


def two_elevators(resistance: float = RESISTANCE, separate: bool = False, **duties: float) -> Mechanism:
    """The TWO elevators (gravity on both) on one battery, or each on its own (``separate``:
    the same figures twice); ``left=0.7`` sets a duty."""
    s = System("two elevators on " + ("two batteries" if separate else "one battery"))
    targets, controllers = [], []
    for name, e in TWO.items():
        ctl, out = drive_train(s, f"{name}_", e["motor"], e["count"], e["ratio"], e["eff"], e["limit"],
                               duties.get(name, 1.0))
        controllers.append(ctl)
        elevator(s, f"{name}_", out, e["radius"], e["mass"], G, e["force"])
        targets.append(Target("position", e["target"], "value", variable=f"{name}_load.s", name=name))
    if separate:
        for name, ctl in zip(TWO, controllers):
            bus(s, s.add(c.Battery(f"{name}_battery", voltage=12.0, resistance=resistance)),
                s.add(c.Ground(f"{name}_ground")), [ctl])
    else:
        bus(s, s.add(c.Battery("battery", voltage=12.0, resistance=resistance)), s.add(c.Ground("ground")),
            controllers)
    return Mechanism.of_system(s, targets)


def turntable_pushed(push: float = 0.0) -> Mechanism:
    """A BAG turning an inertia of 0.05 kg*m^2 through 50:1 at 0.9 to 3 rad, an ExternalTorque
    ``push`` (N*m, against the motion) on it."""
    s = System("turntable pushed")
    bat, gnd = s.add(c.Battery("battery", voltage=12.0)), s.add(c.Ground("ground"))
    ctl, out = drive_train(s, "", "BAG", 1, 50.0, 0.9)
    bus(s, bat, gnd, [ctl])
    body = s.add(c.Inertia("table", inertia=0.05))
    ext = s.add(c.ExternalTorque("push", torque=push))
    s.connect(out, body.flange, ext.flange)
    return Mechanism.of_system(s, [Target("position", 3.0, "value", variable="table.phi")])


def seed_flywheel(*, motor: dict, ratio: float, eff: float, inertia: float, push: float, target: float) -> Mechanism:
    """A flywheel pushed by an assisting torque ``push`` through the seed's Gearbox (eta whichever
    way power flows), built in code: a template or graph file gives it the direction-aware
    gearbox (mechanism/back_drive.py), so only a System built in code still has the seed's law
    there, for the tests that tell the two laws apart.  ``motor``: DCMotor's values."""
    s = System("seed's flywheel")
    bat, gnd = s.add(c.Battery("battery", voltage=12.0)), s.add(c.Ground("ground"))
    mot = s.add(c.DCMotor("motor", **motor))
    ctl = s.add(c.MotorController("controller", count=mot.count))
    gb = s.add(c.Gearbox("gearbox", ratio=ratio, efficiency=eff))
    load = s.add(c.Inertia("load", inertia=inertia))
    resist = s.add(c.ConstantTorque("resist", torque=-push))
    s.connect(ctl.out_p, mot.p)
    s.connect(ctl.out_n, mot.n)
    s.connect(mot.flange, gb.flange_a)
    s.connect(gb.flange_b, load.flange, resist.flange)
    bus(s, bat, gnd, [ctl])
    return Mechanism.of_system(s, [Target("speed", target, "value", variable="load.w")])
