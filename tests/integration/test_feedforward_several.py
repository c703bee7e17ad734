"""Feedforward with several controllers (issue 16's loose end 3): each target's constants are
those of its own controller's terminal voltage and its own body's motion, every other duty
held.  Against the closed forms of a motor through a gearbox on a mass (models/robot.toml's
two mechanisms), and central differences of the flat DAE with the loop solved by scipy (two
current-limited elevators sagging one bus); where two controllers drive one body, the
constants of one controller are not defined, and that is said."""
import json

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import fsolve

import everycalc
from everycalc import components as c
from everycalc.errors import EveryCalcError
from everycalc.mechanism import Mechanism
from everycalc.mechanism.roles import Target
from everycalc.motors import motor_figures
from everycalc.studies.linearize import feedforward, feedforwards
from everycalc.system import System
from tests.conftest import MODELS
from tests.integration.graphs_in_code import bus, elevator, two_elevators
from tests.integration.test_cli import run
from tests.robot_builder import ROBOT

G0 = 9.80665


def closed_form(mech: dict) -> tuple[float, float, float]:
    """kV, kA, kG of N motors through G at eta on a drum of radius r to a mass m (weight m*g where
    it is lifted): m a = N eta G Ts/r (V/Vn - G v/(r wf)) - m g, so kV = Vn G/(r wf),
    kA = m r Vn/(N eta G Ts), kG = g kA."""
    f = motor_figures(mech["motor"])
    n, g, eta, r, m = mech["count"], mech["ratio"], mech["efficiency"], mech["radius"], mech["mass"]
    k_a = m * r * f["nominal_voltage"] / (n * eta * g * f["stall_torque"])
    return f["nominal_voltage"] * g / (r * f["free_speed"]), k_a, mech.get("gravity", 0.0) * k_a


def test_the_robot_s_constants_are_each_mechanism_s_closed_form():
    """The drivetrain (its wheels' traction lifted with the limits) and the elevator (its
    40 A limit lifted), each at its own controller's terminal voltage, the other at full duty."""
    ff = feedforwards(everycalc.load(MODELS / "robot.toml"))
    assert set(ff) == {"drive", "elevator"}
    for name, kind in (("drive", "simple"), ("elevator", "elevator")):
        k_v, k_a, k_g = closed_form(ROBOT[name])
        assert ff[name].kind == kind
        assert ff[name].kV == pytest.approx(k_v, rel=1e-9), name
        assert ff[name].kA == pytest.approx(k_a, rel=1e-9), name
        assert ff[name].kG == pytest.approx(k_g, rel=1e-9, abs=1e-12), name
        assert ff[name].kS == 0.0
    assert ff["elevator"].kG == pytest.approx(0.335504, rel=1e-5)   # as the CLI prints it


def by_differences(mech: Mechanism, name: str, step: float = 1e-6) -> tuple[float, float, float]:
    """kA, kV, kG of target ``name`` from central differences of the flat DAE: the body's
    acceleration a and its controller's terminal voltage V as functions of its duty u and its
    speed v, z by fsolve at each side; kA = (dV/du)/(da/du), kV = -kA (da/dv - da/du dV/dv / dV/du),
    kG = V - kA a at rest.  Limits lifted by hand (x1000), as the constants are defined."""
    dae = mech.dae
    body = next(b for b in mech.roles.targets if b.target.name == name)
    ctl = next(k for k in mech.roles.controllers if k.motor == body.motor)
    p = dae.parameters()
    for k in mech.roles.controllers:
        p[dae.p_names.index(k.current_limit)] *= 1e3
    g = ca.Function("g", [dae.xs, dae.zs, dae.ps], [dae.algs])
    f = ca.Function("f", [dae.xs, dae.zs, dae.ps], [dae.odes, dae.expr(ctl.terminal)])
    k_speed, k_duty = dae.x_names.index(body.speed), dae.p_names.index(ctl.duty)
    z0 = None

    def a_and_v(du=0.0, dv=0.0):
        nonlocal z0
        x, q = np.array(dae.x0, dtype=float), p.copy()
        x[k_speed] += dv
        q[k_duty] += du
        if z0 is None:
            z0 = fsolve(lambda z: np.array(g(x, z, q)).ravel(), np.full(len(dae.z), 6.0), xtol=1e-14)
        z = fsolve(lambda z: np.array(g(x, z, q)).ravel(), z0, xtol=1e-14)
        ode, volts = f(x, z, q)
        return float(ode[k_speed]), float(volts)

    a0, v0 = a_and_v()
    (a_up, v_up), (a_dn, v_dn) = a_and_v(du=-step), a_and_v(du=-3 * step)   # duty 1: differences below it
    (a_hi, v_hi), (a_lo, v_lo) = a_and_v(dv=step), a_and_v(dv=-step)
    a_u, v_u = (a_up - a_dn) / (2 * step), (v_up - v_dn) / (2 * step)
    a_v, v_v = (a_hi - a_lo) / (2 * step), (v_hi - v_lo) / (2 * step)
    k_a = v_u / a_u
    return k_a, -k_a * (a_v - a_u * v_v / v_u), v0 - k_a * a0


def test_two_limited_elevators_on_one_bus_match_central_differences():
    """Each elevator's constants with the other at its duty sagging the shared bus: the sag
    cancels, so the constants are those of the elevator alone (its motors and its load)."""
    mech = two_elevators(left=0.6)
    ff = feedforwards(mech)
    for name in ("left", "right"):
        k_a, k_v, k_g = by_differences(mech, name)
        # the differences at 2e-6 of a duty: truncation ~1e-12 but each side's z to fsolve's 1e-14
        assert ff[name].kA == pytest.approx(k_a, rel=1e-6), name
        assert ff[name].kV == pytest.approx(k_v, rel=1e-6), name
        assert ff[name].kG == pytest.approx(k_g, rel=1e-6), name
    alone = feedforwards(two_elevators(left=0.6, resistance=0.0))   # no sag at all: the same constants
    for name in ("left", "right"):
        for key in ("kA", "kV", "kG"):
            assert getattr(ff[name], key) == pytest.approx(getattr(alone[name], key), rel=1e-9), (name, key)


def test_one_target_is_named_and_the_others_are_asked_for():
    mech = two_elevators()
    assert feedforward(mech, target="right") == feedforwards(mech)["right"]
    with pytest.raises(EveryCalcError, match="name one of left, right"):
        feedforward(mech)
    with pytest.raises(EveryCalcError, match="'middle' is not a target"):
        feedforward(mech, target="middle")


def two_controllers_on_one_body() -> Mechanism:
    """Two controllers, each with its own NEO, both motors on one gearbox to one load."""
    s = System("two controllers, one body")
    bat, gnd = s.add(c.Battery("battery", voltage=12.0, resistance=0.02)), s.add(c.Ground("ground"))
    motors = [s.add(c.DCMotor(f"m{k}", count=1, **motor_figures("NEO"))) for k in (1, 2)]
    ctls = [s.add(c.MotorController(f"k{k}", duty=d)) for k, d in ((1, 1.0), (2, 0.5))]
    for k, m in zip(ctls, motors):
        s.connect(k.out_p, m.p)
        s.connect(k.out_n, m.n)
    gb = s.add(c.Gearbox("gearbox", ratio=20.0, efficiency=0.9))
    s.connect(*[m.flange for m in motors], gb.flange_a)
    bus(s, bat, gnd, ctls)
    elevator(s, "", gb.flange_b, 0.02, 10.0, G0, 0.0)
    return Mechanism.of_system(s, [Target("position", 0.5, "value", variable="load.s")])


def test_two_controllers_driving_one_body_have_no_constants_of_one():
    with pytest.raises(EveryCalcError, match="load is driven by k1 and, at a constant terminal voltage of that "
                                             "controller, moved by k2's duty too"):
        feedforward(two_controllers_on_one_body())


def test_the_cli_gives_each_target_s_constants():
    text = run("linearize", MODELS / "robot.toml")
    assert text.returncode == 0, text.stderr
    assert "feedforward of drive (SimpleMotorFeedforward" in text.stdout
    assert "feedforward of elevator (ElevatorFeedforward" in text.stdout
    data = json.loads(run("linearize", MODELS / "robot.toml", "--json").stdout)
    assert set(data["feedforward"]) == {"drive", "elevator"}
    assert data["feedforward"]["elevator"]["kA"] == pytest.approx(closed_form(ROBOT["elevator"])[1], rel=1e-9)
