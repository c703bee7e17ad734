"""Rotors behind a traction clamp: the drive side and the load as two bodies, through the
whole engine (start, steady state, transient, IDAS and the compiled loop), against a scipy
model of Coulomb's law with its exact switch, written out here.

Case A's drive (the seed's CIMs, 13.97:1, 4 in wheels, 154 lb, mu 1.1) with 1e-4 kg*m^2 per
rotor: the stall force at the wheel is above mu*m*g, so the wheel breaks loose at once; the
rotors spin it ahead of the ground (slipping, the clamp passes its cap mu*m*g*r), and from the
instant its rim comes down to the ground speed rotors and load are one body of mass
m + eta*N*J*G^2/r^2.  The clamp's law (FrictionClampBetweenBodies) ends a slip over its grip
time T instead of at once: past the grip the motion is off by O(T^2) (3e-5 of it at 1 ms,
tests/integration/test_rotor_inertia.py), which is why the tightest comparisons below take T =
1e-5 s (off by about 3e-9) and say where the 1 ms default stands.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import everycalc
from everycalc.errors import EveryCalcError
from everycalc.simulate.transient import Simulator
from tests.conftest import INCH, MODELS, POUND, RPM

CIM = dict(free_speed=5330 * RPM, stall_torque=2.41, stall_current=131.0, free_current=2.7)
COUNT, RATIO, EFF, WHEEL, MASS, MU, ROTOR = 2, (40 / 12) * (40 / 14) * (22 / 15), 0.9, 2 * INCH, 154 * POUND, 1.1, 1e-4
G0 = 9.80665
TARGET = 20 * 12 * INCH


def case_a_with_rotors(write_toml, grip_time: float | None = None, rotor: float = ROTOR, name="rotors.toml"):
    text = (MODELS / "case_a_drivetrain.toml").read_text()
    text = text.replace("[motor]\n", f'[motor]\nrotor_inertia = "{rotor!r} kg*m^2"\n')
    if grip_time is not None:
        text = text.replace("friction_coefficient = 1.1", f'friction_coefficient = 1.1\ngrip_time = "{grip_time!r} s"')
    return everycalc.load(write_toml(text, name))


def coulomb(rotor: float = ROTOR):
    """(grip time, time to target, speed there, the slip phase's dense solution) by scipy:
    slipping, the rotors (reflected to the wheel: eta*N*J*G^2) take the drive's torque less the
    cap and the load takes the cap; gripping, one body."""
    rotors, cap = EFF * RATIO**2 * COUNT * rotor, MU * MASS * G0 * WHEEL
    drive = lambda w: RATIO * EFF * COUNT * CIM["stall_torque"] * (1 - RATIO * w / CIM["free_speed"])  # noqa: E731
    grip = lambda t, y: y[0] * WHEEL - y[2]  # noqa: E731   rim speed minus ground speed
    grip.terminal, grip.direction = True, -1
    slip = solve_ivp(lambda t, y: [(drive(y[0]) - cap) / rotors, y[2], cap / WHEEL / MASS], (0, 10), [0, 0, 0],
                     method="DOP853", rtol=1e-13, atol=1e-14, events=grip, dense_output=True)
    t_grip = slip.t_events[0][0]
    hit = lambda t, y: y[0] - TARGET  # noqa: E731
    hit.terminal = True
    one = solve_ivp(lambda t, y: [y[1], drive(y[1] / WHEEL) / WHEEL / (MASS + rotors / WHEEL**2)],
                    (t_grip, 20), slip.y_events[0][0][1:], method="DOP853", rtol=1e-13, atol=1e-14, events=hit)
    return t_grip, one.t_events[0][0], one.y_events[0][0][1], slip.sol


@pytest.mark.engine_free
def test_the_template_takes_rotors_behind_traction_as_two_bodies(write_toml):
    mech = case_a_with_rotors(write_toml)
    assert mech.dae.x_names == ["motor.w", "load.s", "load.v"]
    assert type(mech.system.components["traction"]).__name__ == "FrictionClampBetweenBodies"
    with pytest.raises(EveryCalcError, match=r"^traction.grip_time applies where the motors have a rotor inertia"):
        everycalc.load(write_toml((MODELS / "case_a_drivetrain.toml").read_text().replace(
            "friction_coefficient = 1.1", 'friction_coefficient = 1.1\ngrip_time = "1 ms"'), "plain.toml"))


def test_steady_state_of_two_bodies_is_that_of_the_massless_drive(write_toml):
    """Held at rest or running steadily nothing accelerates, so the rotors change no figure:
    the stall load is the cap, the current at the traction limit the motors' where their
    torque is the cap, the loaded speed the free speed; the wheel grips at the loaded speed."""
    plain = everycalc.steady_state(everycalc.load(MODELS / "case_a_drivetrain.toml"))
    ss = everycalc.steady_state(case_a_with_rotors(write_toml))
    cap = MU * MASS * G0
    assert ss.stall_load == pytest.approx(cap, rel=1e-12) and ss.stall_load_by == "traction"
    # torque per motor at the cap, N*m: the current from the seed's eq 16
    torque = cap * WHEEL / (RATIO * EFF * COUNT)
    current = (CIM["stall_current"] - CIM["free_current"]) * torque / CIM["stall_torque"] + CIM["free_current"]
    assert ss.traction_limited_current == pytest.approx(current, rel=1e-12)
    assert ss.traction_limited_current == pytest.approx(plain.traction_limited_current, rel=1e-12)
    assert ss.loaded_speed == pytest.approx(plain.loaded_speed, rel=1e-12)
    assert ss.loaded_current == pytest.approx(plain.loaded_current, rel=1e-9)


def test_a_lumped_rotor_leaves_the_stall_load_the_motors_stall(write_toml):
    """Case B with rotors (one body through the gearbox): the stall load is the force that holds
    the load at rest, the seed's N*G*eta*T_s/r, not the drive's effort as the rotors take their
    share of the first acceleration."""
    text = (MODELS / "case_b_elevator.toml").read_text().replace("[motor]\n", '[motor]\nrotor_inertia = "1e-3 kg*m^2"\n')
    ss = everycalc.steady_state(everycalc.load(write_toml(text)))
    bag_stall = everycalc.steady_state(everycalc.load(MODELS / "case_b_elevator.toml")).stall_load
    assert ss.stall_load == pytest.approx(bag_stall, rel=1e-12)


@pytest.mark.parametrize("compiled", [False, True])
def test_the_wheel_spins_ahead_then_grips_as_the_coulomb_model_does(write_toml, compiled):
    t_grip, t_ref, v_ref, slip = coulomb()
    assert 0.05 < t_grip < 0.1
    mech = case_a_with_rotors(write_toml, 1e-5)
    sim = Simulator(mech, compiled=compiled)
    tr = sim.run()
    assert tr.reached
    # T = 1e-5 s: the grip's O(T^2) leaves the time about 1e-10 off; the engines' own tolerance more.
    assert tr.time_to_target == pytest.approx(t_ref, rel=1e-6)
    assert tr.final_speed == pytest.approx(v_ref, rel=1e-6)
    assert tr.final_wheel_speed == pytest.approx(v_ref, rel=1e-6)   # gripping at the target
    t, ground, rim = (tr.traces[k] for k in ("time", "speed", "wheel_speed"))
    slipping = (t > 0) & (t < t_grip - 1e-3)
    assert slipping.sum() >= 3 and np.all(rim[slipping] > ground[slipping])    # spinning ahead
    ref = np.array([slip(s) for s in t[slipping]]).T
    assert np.max(np.abs(rim[slipping] - ref[0] * WHEEL)) <= 1e-6 * v_ref          # the wheel's speed
    assert np.max(np.abs(ground[slipping] - ref[2])) <= 1e-6 * v_ref
    later = t > t_grip + 0.01
    assert np.max(np.abs(rim[later] - ground[later])) <= 1e-6 * v_ref              # gripping again
    # The most the wheel runs ahead: at the slip phase's largest rim - ground (scipy's, sampled finely).
    fine = np.linspace(0, t_grip, 20001)
    lead = np.array([slip(s)[0] * WHEEL - slip(s)[2] for s in fine])
    assert tr.peak_slip_speed <= lead.max() * (1 + 1e-6) and tr.peak_slip_speed > 0.9 * lead.max()
    # At T = 1e-5 s the explicit loop's steps are held to ~T while it grips: it runs out of steps
    # and IDAS takes the run (the default 1 ms is the compiled loop's: the test below).
    assert not sim.compiled_last


def test_the_default_grip_time_and_the_compiled_loop(write_toml):
    """At the clamp's default T = 1 ms the time is off the exact switch's by 6.9e-7 (the T law's
    O(T^2)); the compiled loop takes that run and agrees with IDAS to 1e-9."""
    t_ref = coulomb()[1]
    mech = case_a_with_rotors(write_toml)
    fast, idas = Simulator(mech), Simulator(mech, compiled=False)
    a, b = fast.run(), idas.run()
    assert fast.compiled_last
    assert a.time_to_target == pytest.approx(b.time_to_target, rel=1e-9)
    assert abs(b.time_to_target / t_ref - 1) < 1e-6
    assert a.final_wheel_speed == pytest.approx(b.final_wheel_speed, rel=1e-9)


def test_json_and_table_show_the_wheel(write_toml):
    import json
    from everycalc import report
    res = everycalc.solve(case_a_with_rotors(write_toml))
    out = report.to_json(res)
    assert out["units"]["final_wheel_speed"] == "m/s" and out["units"]["peak_slip_speed"] == "m/s"
    assert out["transient"]["final_wheel_speed"] == res.transient.final_wheel_speed
    assert out["transient"]["peak_slip_speed"] > 0.2     # m/s: the rim ahead of the ground
    assert "wheel ahead of the ground by, at most" in report.table(res)
    json.dumps(out)
    plain = report.to_json(everycalc.solve(everycalc.load(MODELS / "case_a_drivetrain.toml")))
    assert "final_wheel_speed" not in plain["transient"] and "final_wheel_speed" not in plain["units"]


def test_the_graph_file_inspect_prints_solves_to_the_same(write_toml, capsys):
    from everycalc.cli import main
    path = write_toml((MODELS / "case_a_drivetrain.toml").read_text().replace(
        "[motor]\n", '[motor]\nrotor_inertia = "1e-4 kg*m^2"\n'), "template.toml")
    assert main(["inspect", str(path), "--graph"]) == 0
    graph = everycalc.load(write_toml(capsys.readouterr().out, "graph.toml"))
    assert type(graph.system.components["traction"]).__name__ == "FrictionClampBetweenBodies"
    a, b = everycalc.solve(everycalc.load(path)), everycalc.solve(graph)
    assert b.transient.time_to_target == pytest.approx(a.transient.time_to_target, rel=1e-12)
    assert b.transient.final_wheel_speed == pytest.approx(a.transient.final_wheel_speed, rel=1e-12)
    assert b.steady_state.stall_load == pytest.approx(a.steady_state.stall_load, rel=1e-12)
