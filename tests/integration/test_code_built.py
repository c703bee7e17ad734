"""A mechanism built from components in Python, as the docs show, agrees with the file."""
import math

import pytest

import everycalc
from everycalc import Mechanism, System, Target
from everycalc import components as c
from tests.conftest import LBF, MODELS, POUND, RPM


def build_case_b() -> Mechanism:
    s = System("Case B in code")
    bat, gnd = s.add(c.Battery("battery", voltage=12.0)), s.add(c.Ground("ground"))
    ctl = s.add(c.MotorController("controller"))
    mot = s.add(c.DCMotor("motor", free_speed=13180 * RPM, stall_torque=0.43,
                          stall_current=53.0, free_current=1.8))
    gb = s.add(c.Gearbox("gearbox", ratio=100.0, efficiency=0.8))
    wheel = s.add(c.Wheel("drive", radius=0.0254))
    body = s.add(c.Mass("load", mass=154 * POUND))
    resist = s.add(c.ConstantForce("resist", force=154 * LBF))
    s.connect(bat.p, ctl.bus_p)
    s.connect(bat.n, ctl.bus_n, gnd.g)
    s.connect(ctl.out_p, mot.p)
    s.connect(ctl.out_n, mot.n)
    s.connect(mot.flange, gb.flange_a)
    s.connect(gb.flange_b, wheel.flange_a)
    s.connect(wheel.flange_b, body.flange, resist.flange)
    return Mechanism(name=s.name, kind="linear", system=s, target=Target("position", 12 * 0.0254, "distance"),
                     position="load.s", speed="load.v", effort="drive.flange_b.f",
                     free_speed_expr=mot.free_speed / gb.ratio * wheel.radius)


def test_code_built_case_b_matches_the_file_and_the_seed():
    coded = everycalc.solve(build_case_b())
    filed = everycalc.solve(everycalc.load(MODELS / "case_b_elevator.toml"))
    assert coded.transient.time_to_target == pytest.approx(filed.transient.time_to_target, rel=1e-12)
    assert coded.transient.time_to_target == pytest.approx(1.777, abs=0.0005)
    assert coded.steady_state.stall_load == pytest.approx(100 * 0.8 * 0.43 / 0.0254, rel=1e-12)
    assert math.isclose(coded.steady_state.loaded_speed, filed.steady_state.loaded_speed, rel_tol=1e-12)
