"""Drivetrains side by side on one battery as a graph file's data: each a controller on four CIMs
through 10.71:1 to 3 in wheels and 60 kg, its own target, [brownout] at its defaults (the pairs
of test_brownout_at_rest.py and test_supply_limit_in_brownout.py)."""
from __future__ import annotations

from everycalc.mechanism import Mechanism

CIM = {"free_speed": "5330 rpm", "stall_torque": "2.41 N*m", "stall_current": "131 A", "free_current": "2.7 A"}


def drives(name: str, battery: dict, controllers: dict[str, dict], target: float) -> Mechanism:
    """``controllers``: each drive's name -> its controller's table (type and keys); ``target`` m."""
    comps = {"battery": {"type": "Battery", **battery}, "ground": {"type": "Ground"}}
    connections, targets = [["battery.p"], ["battery.n", "ground.g"]], {}
    for k, ctl in controllers.items():
        comps |= {f"{k}_controller": ctl, f"{k}_motors": {"type": "DCMotor", "count": 4, **CIM},
                  f"{k}_gearbox": {"type": "Gearbox", "ratio": 10.71, "efficiency": 0.95},
                  f"{k}_wheels": {"type": "Wheel", "radius": "3 in"}, f"{k}_chassis": {"type": "Mass", "mass": "60 kg"}}
        connections[0].append(f"{k}_controller.bus_p"), connections[1].append(f"{k}_controller.bus_n")
        connections += [[f"{k}_controller.out_p", f"{k}_motors.p"], [f"{k}_controller.out_n", f"{k}_motors.n"],
                        [f"{k}_motors.flange", f"{k}_gearbox.flange_a"], [f"{k}_gearbox.flange_b", f"{k}_wheels.flange_a"],
                        [f"{k}_wheels.flange_b", f"{k}_chassis.flange"]]
        targets[k] = {"variable": f"{k}_chassis.s", "value": f"{target} m"}
    return Mechanism.from_dict({"name": name, "connections": connections, "components": comps, "targets": targets,
                                "brownout": {}})
