"""Friction and the lossy gearbox in files: the template keys with their units, the same
mechanism as a graph file (Friction, RotaryFriction and LossyGearbox components) and as
``inspect --graph`` writes it back, and every bad value one line, exit 2."""
import json

import pytest

import everycalc
from everycalc.report import to_json
from tests.integration.test_cli import BASE, assert_one_line_error, edit, run
from tests.integration.test_graph_files import assert_same_figures

WITH_FRICTION = edit('force = "154 lbf"', 'force = "154 lbf"\ncoulomb_friction = "11.24 lbf"\n'
                     'viscous_friction = "300 N*s/m"')
LOSSY = edit("efficiency = 0.8", "efficiency = 0.8\nback_efficiency = 0.5", WITH_FRICTION)

GRAPH = """\
name = "Case B with friction, as a graph"
connections = [
  ["battery.p", "controller.bus_p"], ["battery.n", "controller.bus_n", "ground.g"],
  ["controller.out_p", "motor.p"], ["controller.out_n", "motor.n"],
  ["motor.flange", "gearbox.flange_a"], ["gearbox.flange_b", "drive.flange_a"],
  ["drive.flange_b", "load.flange", "resist.flange", "friction.flange"],
]
[components.battery]
type = "Battery"
[components.ground]
type = "Ground"
[components.controller]
type = "MotorController"
[components.motor]
type = "DCMotor"
motor = "BAG"
[components.gearbox]
type = "LossyGearbox"
ratio = 100
efficiency = 0.8
back_efficiency = 0.5
[components.drive]
type = "Wheel"
radius = "1 in"
[components.load]
type = "Mass"
mass = "154 lb"
[components.resist]
type = "ConstantForce"
force = "154 lbf"
[components.friction]
type = "Friction"
coulomb_friction = "11.24 lbf"
viscous_friction = "300 N*s/m"
[target]
variable = "load.s"
value = "12 in"
"""


def test_friction_and_back_efficiency_in_a_template_file_with_units(write_toml):
    plain = json.loads(run("solve", write_toml(BASE), "--json").stdout)
    rubbed = run("solve", write_toml(WITH_FRICTION), "--json")
    assert rubbed.returncode == 0, rubbed.stderr
    rubbed = json.loads(rubbed.stdout)
    assert rubbed["transient"]["time_to_target"] > 1.1 * plain["transient"]["time_to_target"]
    lossy = json.loads(run("solve", write_toml(LOSSY), "--json").stdout)
    # Forwards all the way: the back efficiency changes nothing (the same law to the rounding).
    assert lossy["transient"]["time_to_target"] == pytest.approx(rubbed["transient"]["time_to_target"], rel=1e-9)


def test_the_graph_file_is_the_template_and_inspect_graph_writes_it_back(write_toml, tmp_path):
    template = everycalc.solve(everycalc.load(write_toml(LOSSY)))
    graph = everycalc.solve(everycalc.load(write_toml(GRAPH)))
    # The template binds the stick laws' numerical scales (hold_scale, torque_scale) to
    # the body and the motors; the graph leaves them at 1: any value > 0 gives the same solution.
    assert_same_figures(to_json(template), to_json(graph), rel=1e-8)
    printed = run("inspect", write_toml(LOSSY), "--graph")
    assert printed.returncode == 0, printed.stderr
    back = tmp_path / "back.toml"
    back.write_text(printed.stdout)
    assert_same_figures(to_json(template), to_json(everycalc.solve(everycalc.load(back))), rel=1e-12)


ROTARY = """\
name = "flywheel"
kind = "rotary"
[motor]
name = "NEO"
[gearbox]
ratio = 10
[load]
inertia = "0.01 kg*m^2"
[target]
speed = "300 rpm"
"""

BAD = {
    "back efficiency zero": (edit("efficiency = 0.8", "efficiency = 0.8\nback_efficiency = 0"),
                             ["gearbox.back_efficiency", "(0, 1]"]),
    "back efficiency above 1": (edit("efficiency = 0.8", "efficiency = 0.8\nback_efficiency = 1.5"),
                                ["gearbox.back_efficiency", "1.5"]),
    "negative coulomb": (edit('force = "154 lbf"', 'force = "154 lbf"\ncoulomb_friction = "-1 N"'),
                         ["load.coulomb_friction"]),
    "viscous without its unit": (edit('force = "154 lbf"', 'force = "154 lbf"\nviscous_friction = 20'),
                                 ["load.viscous_friction", "N*s/m"]),
    "viscous as a force": (edit('force = "154 lbf"', 'force = "154 lbf"\nviscous_friction = "20 N"'),
                           ["load.viscous_friction"]),
    "rotary coulomb as a force": (edit('inertia = "0.01 kg*m^2"', 'inertia = "0.01 kg*m^2"\n'
                                       'coulomb_friction = "2 N"', ROTARY), ["load.coulomb_friction", "torque"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_friction_and_gearbox_values_one_line_exit_2(write_toml, case):
    text, needles = BAD[case]
    assert_one_line_error(run("solve", write_toml(text)), *needles)


def test_a_rotary_file_takes_a_torque_and_an_angular_viscous_friction(write_toml):
    text = edit('inertia = "0.01 kg*m^2"', 'inertia = "0.01 kg*m^2"\ncoulomb_friction = "0.2 N*m"\n'
                'viscous_friction = "0.001 N*m*s/rad"', ROTARY)
    done = run("solve", write_toml(text), "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["transient"]["reached"]
