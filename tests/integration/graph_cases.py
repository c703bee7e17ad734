"""Graph files for the tests: Case B as the issue writes it (models/case_b_graph.toml), and
ways to get it wrong, each a small change to that file's data."""
from __future__ import annotations

import copy
import json
import tomllib

from tests.conftest import MODELS

with open(MODELS / "case_b_graph.toml", "rb") as f:
    CASE_B = tomllib.load(f)


def case_b(**changes) -> dict:
    data = copy.deepcopy(CASE_B)
    data.update(changes)
    return data


def with_components(extra: dict, connections: list | None = None, **changes) -> dict:
    data = case_b(**changes)
    data["components"].update(extra)
    if connections is not None:
        data["connections"] = data["connections"] + connections
    return data


def replace_connection(index: int, ports: list) -> dict:
    data = case_b()
    data["connections"][index] = ports
    return data


def _typo_type():
    data = case_b()
    data["components"]["motor"]["type"] = "DCMoter"
    return data


def _no_resist():
    data = replace_connection(6, ["drive.flange_b", "load.flange"])
    return data


def _second_circuit(ground: bool) -> dict:
    """Case B and a second Case B on its own battery, joined to the first by no connection;
    the second's negative pins grounded or not."""
    data = case_b()
    for join in CASE_B["connections"]:
        ports = [f"{p.split('.')[0]}2.{p.split('.')[1]}" for p in join]
        if not ground:
            ports = [p for p in ports if p != "ground2.g"]
        data["connections"].append(ports)
    data["components"] |= {f"{n}2": dict(t) for n, t in CASE_B["components"].items() if ground or n != "ground"}
    data["targets"] = {"one": data.pop("target"), "two": {"variable": "load2.s", "value": "12 in"}}
    return data


# case -> (data, words the one line must hold: the component and port, and the fix)
BAD = {
    "unknown type": (_typo_type(), ["motor", "DCMoter", "Did you mean 'DCMotor'"]),
    "unknown component": (replace_connection(2, ["controller.out_p", "moter.p"]),
                          ["moter.p", "Did you mean 'motor'"]),
    "unknown port": (replace_connection(4, ["motor.flang", "gearbox.flange_a"]),
                     ["motor", "flang", "Did you mean 'flange'"]),
    "pin to a flange": (replace_connection(2, ["controller.out_p", "motor.p", "gearbox.flange_a"]),
                        ["controller.out_p", "gearbox.flange_a", "pin", "flange"]),
    "port listed twice": (replace_connection(3, ["controller.out_n", "motor.p"]), ["motor.p", "connections 3 and 4"]),
    "a component shorted": (replace_connection(0, ["battery.p", "controller.bus_p", "battery.n"]),
                            ["connection 1", "battery.p and battery.n", "short"]),
    "port left unconnected": (_no_resist(), ["resist.flange", "not connected"]),
    # a piece with no body: a wheel between a torque and a force, joined to nothing else
    "no path to the rest": (with_components({"roller": {"type": "Wheel", "radius": "1 in"},
                                             "brake": {"type": "ConstantTorque", "torque": "1 N*m"},
                                             "push": {"type": "ConstantForce", "force": "5 N"}},
                                            [["roller.flange_a", "brake.flange"], ["roller.flange_b", "push.flange"]]),
                            ["roller, brake, push have no path to the rest", "roller.flange_a", "no mechanism of"]),
    # structurally singular (issue 16 item 7): nothing the drive does reaches the body
    "a mass with no force from the drive": (
        with_components({"cart": {"type": "Mass", "mass": "10 kg"}, "push": {"type": "ConstantForce"}},
                        [["cart.flange", "push.flange"]], target={"variable": "cart.s", "value": "1 m"}),
        ["cart.flange: cart has no force on it from the drive", "joins only push.flange", "connect cart.flange"]),
    "two masses on one node with no drive": (
        with_components({"cart": {"type": "Mass", "mass": "10 kg"}, "cart2": {"type": "Mass", "mass": "5 kg"}},
                        [["cart.flange", "cart2.flange"]]),
        ["cart.flange: cart has no force on it from the drive", "joins only cart2.flange", "remove them"]),
    "the load cut off from its drive": (
        case_b(connections=CASE_B["connections"][:6] + [["drive.flange_b", "resist.flange"],
                                                         ["load.flange", "load2.flange"]],
               components=CASE_B["components"] | {"load2": {"type": "Mass", "mass": "10 kg"}}),
        ["load.flange: load has no force on it from the drive", "joins only load2.flange"]),
    "a second circuit with no ground": (_second_circuit(ground=False), ["battery2.n", "has no Ground",
                                                                        "add a Ground's g"]),
    "target not a state": (case_b(target={"variable": "load.x", "value": "12 in"}),
                           ["target.variable", "load.x", "not a body's state", "load.s"]),
    "target a parameter": (case_b(target={"variable": "drive.radius", "value": "12 in"}),
                           ["drive.radius", "not a body's state"]),
    "two ideal batteries in parallel": (
        with_components({"battery2": {"type": "Battery", "voltage": "12 V"}}, None),
        ["battery2.p", "battery.p", "in parallel"]),
}
# the second battery across the first one's nodes
BAD["two ideal batteries in parallel"][0]["connections"][0] = ["battery.p", "controller.bus_p", "battery2.p"]
BAD["two ideal batteries in parallel"][0]["connections"][1] = ["battery.n", "controller.bus_n", "ground.g", "battery2.n"]


def _toml_value(v) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(v)


def to_toml(data: dict) -> str:
    """A graph file's text: top-level keys first, then [components.NAME], [target] or
    [targets.NAME] tables (what these tests write; no TOML writer is a dependency)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for section, body in data.items():
        if not isinstance(body, dict):
            continue
        if all(isinstance(v, dict) for v in body.values()) and body:
            for name, table in body.items():
                lines += [f"[{section}.{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
        else:
            lines += [f"[{section}]"] + [f"{k} = {_toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"
