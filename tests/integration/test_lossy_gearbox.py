"""[gearbox] back_efficiency (LossyGearbox): the efficiency by the direction of power, against
closed forms written out here from the issue's law.

A flywheel (inertia J) on a gearbox G, pushed forwards by an assisting torque T (a resisting
torque of -T).  The motor's torque is T_s*(1 - G*w/w_f) at full duty.  Below the motor's free
speed it drives: J*dw/dt = G*eta*T_s*(1 - G*w/w_f) + T.  Above, the motor brakes and the load
drives it back: the output torque is G*tau_in/eta_back, J*dw/dt = (G/eta_back)*T_s*(1 - G*w/w_f) + T,
which settles at (w_f/G)*(1 + T*eta_back/(G*T_s)).  Each phase is first order, so the time to
a speed between the free speed and that one is the sum of two logarithms.
"""
import math
from pathlib import Path

import numpy as np
import tomllib

import pytest

import everycalc
import everycalc.motors
from everycalc.simulate.transient import Simulator
from tests.integration.test_closed_form import MOTOR
from tests.integration.test_friction import rest_window, times

G, ETA, ETA_BACK, J, T = 10.0, 0.9, 0.6, 0.01, 1.5
W_F, T_S = MOTOR["free_speed"], MOTOR["stall_torque"]
W_FREE = W_F / G
W_BACK = W_FREE * (1 + T * ETA_BACK / (G * T_S))


def flywheel(target, back=ETA_BACK, torque=-T, duty=1.0):
    gearbox = {"ratio": G, "efficiency": ETA} | ({"back_efficiency": back} if back else {})
    return {"name": "pushed flywheel", "kind": "rotary", "motor": dict(MOTOR, count=1), "gearbox": gearbox,
            "controller": {"duty": duty}, "load": {"inertia": J, "torque": torque}, "target": target}


def back_speed(eta_back: float = ETA_BACK, g=G, push=T, w_f=W_F, t_s=T_S) -> float:
    return w_f / g * (1 + push * eta_back / (g * t_s))


def two_phase_time(target: float, eta_back: float = ETA_BACK, g=G, eta=ETA, inertia=J, push=T, w_f=W_F,
                   t_s=T_S) -> float:
    """The module's flywheel's time to ``target`` (or another's: its ratio g, efficiency eta,
    inertia, push and its motors' free speed and stall torque t_s, all of them together)."""
    w_free, w_back = w_f / g, back_speed(eta_back, g, push, w_f, t_s)
    w_drive = w_free * (1 + push / (g * eta * t_s))      # where the driving phase would settle
    tau_drive = inertia * w_f / (g * g * eta * t_s)
    tau_back = inertia * w_f * eta_back / (g * g * t_s)
    return (-tau_drive * math.log(1 - w_free / w_drive)
            + tau_back * math.log((w_back - w_free) / (w_back - target)))


# back_efficiency given (0.6), and left out: then it is the efficiency (issue 17's default).
GIVEN_AND_DEFAULT = [pytest.param(ETA_BACK, ETA_BACK, id="given"), pytest.param(None, ETA, id="default")]


@pytest.mark.parametrize("back, eta_back", GIVEN_AND_DEFAULT)
def test_a_pushed_flywheel_settles_at_the_back_driven_speed(back, eta_back):
    w_back = back_speed(eta_back)
    res = everycalc.solve(everycalc.Mechanism.from_dict(flywheel({"speed": 0.5 * (W_FREE + w_back)}, back=back),
                                                        si=True))
    assert res.steady_state.loaded_speed == pytest.approx(w_back, rel=1e-8)


def test_the_seeds_gearbox_settles_faster_than_the_default():
    # The seed's gearbox (one built in code: files give the direction-aware one here) passes the
    # braking torque times eta, not over eta_back = eta: past the free speed it settles 1/eta^2 as
    # far as the default does.
    from tests.integration.graphs_in_code import seed_flywheel
    w_seed = W_FREE * (1 + T / (G * ETA * T_S))
    seed = everycalc.solve(seed_flywheel(motor=dict(MOTOR, count=1), ratio=G, eff=ETA, inertia=J, push=T, target=100.0))
    assert seed.steady_state.loaded_speed == pytest.approx(w_seed, rel=1e-8)
    assert w_seed - W_FREE == pytest.approx((back_speed(ETA) - W_FREE) / ETA**2, rel=1e-12)


def graph_flywheel(target) -> dict:
    """The pushed flywheel as a graph file: its Gearbox can be back-driven (an assisting torque),
    so it is the direction-aware one, back_efficiency by default its efficiency, as a template's."""
    comps = {"battery": {"type": "Battery"}, "ground": {"type": "Ground"}, "controller": {"type": "MotorController"},
             "motor": {"type": "DCMotor", **MOTOR, "count": 1},
             "gearbox": {"type": "Gearbox", "ratio": G, "efficiency": ETA},
             "load": {"type": "Inertia", "inertia": J}, "resist": {"type": "ConstantTorque", "torque": -T}}
    links = [["battery.p", "controller.bus_p"], ["battery.n", "controller.bus_n", "ground.g"],
             ["controller.out_p", "motor.p"], ["controller.out_n", "motor.n"], ["motor.flange", "gearbox.flange_a"],
             ["gearbox.flange_b", "load.flange", "resist.flange"]]
    kind, value = next(iter(target.items()))
    return {"name": "graph flywheel", "components": comps, "connections": links,
            "target": {"variable": "load.w" if kind == "speed" else "load.phi", "value": value}}


def test_a_graph_files_gearbox_is_direction_aware_where_it_can_be_back_driven():
    target = W_FREE + 0.5 * (back_speed(ETA) - W_FREE)
    mech = everycalc.Mechanism.from_dict(graph_flywheel({"speed": target}), si=True)
    assert type(mech.system.components["gearbox"]) is everycalc.components.LossyGearbox
    assert times(graph_flywheel({"speed": target})) == pytest.approx([two_phase_time(target, ETA)] * 2, rel=1e-8)
    # Case B as a graph (a load that only resists) keeps the seed's, the same law there.
    case_b = everycalc.load(Path(__file__).parents[2] / "models" / "case_b_graph.toml")
    assert type(case_b.system.components["gearbox"]) is everycalc.components.Gearbox


@pytest.mark.parametrize("back, eta_back", GIVEN_AND_DEFAULT)
@pytest.mark.parametrize("between", [0.01, 0.5, 0.9])
def test_a_speed_target_past_the_free_speed_takes_the_two_phases_closed_form_time(between, back, eta_back):
    target = W_FREE + between * (back_speed(eta_back) - W_FREE)
    assert times(flywheel({"speed": target}, back=back)) == pytest.approx([two_phase_time(target, eta_back)] * 2,
                                                                         rel=1e-8)


def test_the_compiled_loop_takes_a_flywheel_whose_holding_law_stalls_newton_at_rounding():
    # Three 775pros on 5.03:1 (eta 0.9, eta_back its default, eta) pushed by 1.44 times their
    # stall torque at the output, to 0.45 of the way from the free speed to the back-driven one
    # (near one of test_back_driven_energy's draws): there the holding law's trial,
    # M*(w/T + der(w)), is thousands of times the torque the gearbox passes, Newton's step stalls
    # at rounding over 1e-12, and the compiled loop's step vanished (IDAS ran it) until it took z
    # there (loop.c newton_stalled).  The two phases' closed form.
    fig = everycalc.motors.motor_figures("775pro")
    g, eta, inertia, t_s, w_f = 5.03, 0.9, 0.076, 3 * fig["stall_torque"], fig["free_speed"]
    push = 1.44 * g * t_s
    target = w_f / g + 0.45 * (back_speed(eta, g, push, w_f, t_s) - w_f / g)
    spec = {"name": "pushed", "kind": "rotary", "motor": {"name": "775pro", "count": 3},
            "gearbox": {"ratio": g, "efficiency": eta}, "load": {"inertia": inertia, "torque": -push},
            "target": {"speed": target}}
    sim = Simulator(everycalc.Mechanism.from_dict(spec, si=True), compiled=True)
    run = sim.run()
    assert sim.compiled_last
    assert run.time_to_target == pytest.approx(two_phase_time(target, eta, g, eta, inertia, push, w_f, t_s), rel=1e-8)


def test_at_rest_the_gearbox_holds_a_load_within_its_band():
    # At duty 0.2 the motor's stall torque through the gearbox is G*0.2*T_s: forwards it lifts
    # eta of that (0.774 N*m), and a load back-drives it only past 1/eta_back of it (1.433 N*m).
    # 1.1 N*m between the two: it holds, as LossyGear sticks; the seed's gearbox lets it fall.
    held = flywheel({"angle": 1.0}, torque=1.1, duty=0.2)
    assert np.max(np.abs(rest_window(held))) == 0.0
    assert rest_window(flywheel({"angle": 1.0}, back=None, torque=1.1, duty=0.2))[-1] < -1.0


def test_past_the_band_a_load_back_drives_the_gearbox_to_the_closed_form_speed():
    # 2 N*m against 1.433 N*m: turning backwards the motor drives forwards and the load drives
    # the gearbox, J*dw/dt = (G/eta_back)*T_s*(0.2 - G*w/w_f) - 2, from rest.
    a, b = G / ETA_BACK * T_S * 0.2 - 2.0, G * G / ETA_BACK * T_S / W_F
    time, speed = rest_window(flywheel({"angle": 1.0}, torque=2.0, duty=0.2), span=0.5, times=True)
    w = a / b * (1 - np.exp(-b * time / J))
    assert w[-1] < 0.5 * a / b      # past half the settling speed, backwards
    assert np.max(np.abs(speed - w)) <= 1e-7 * abs(a / b)


def test_without_back_efficiency_the_gearbox_is_lossy_by_its_efficiency_where_it_can_be_back_driven():
    mech = everycalc.Mechanism.from_dict(flywheel({"speed": 100.0}, back=None), si=True)
    assert type(mech.system.components["gearbox"]) is everycalc.components.LossyGearbox
    # one parameter: the back efficiency is the efficiency's own symbol, so a sweep of one moves both
    assert "gearbox.back_efficiency" not in mech.dae.p_names and "gearbox.efficiency" in mech.dae.p_names
    # A load that only resists never back-drives it: there the seed's Gearbox is that law.
    lift = everycalc.Mechanism.from_dict(flywheel({"speed": 100.0}, back=None, torque=0.5), si=True)
    assert type(lift.system.components["gearbox"]) is everycalc.components.Gearbox


def first_order_time(mass: float, a: float, b: float, w0: float, w1: float) -> float:
    """The time mass*dw/dt = a - b*w takes from w0 to w1."""
    return mass / b * math.log((a - b * w0) / (a - b * w1))


def test_with_a_rotor_inertia_the_gearbox_passes_its_inertial_torque_by_the_same_law():
    # The rotors (J_r) turn G times as fast: tau_in = T_s*(1 - G*w/w_f) - J_r*G*dw/dt, and the
    # power changes direction where tau_in = 0, at T_s*(1 - G*w/w_f) = J_r*G*T/J (before the free
    # speed).  Driving: (J + G^2*eta*J_r)*dw/dt = G*eta*T_s*(1 - G*w/w_f) + T; back-driven:
    # (J + G^2*J_r/eta_back)*dw/dt = (G/eta_back)*T_s*(1 - G*w/w_f) + T.
    j_r = 1e-4
    target = 0.5 * (W_FREE + W_BACK)
    w_s = W_FREE * (1 - j_r * G * T / (J * T_S))
    t_star = (first_order_time(J + G * G * ETA * j_r, G * ETA * T_S + T, G * G * ETA * T_S / W_F, 0, w_s)
              + first_order_time(J + G * G * j_r / ETA_BACK, G / ETA_BACK * T_S + T, G * G / ETA_BACK * T_S / W_F,
                                 w_s, target))
    spec = flywheel({"speed": target})
    spec["motor"]["rotor_inertia"] = j_r
    assert times(spec) == pytest.approx([t_star] * 2, rel=1e-8)


def model(name: str, **sections) -> dict:
    """A bundled model's data, sections replaced or added (``None`` removes one)."""
    from everycalc.toml_file import read_toml
    data = read_toml(Path(__file__).parents[2] / "models" / f"{name}.toml")
    for section, body in sections.items():
        if body is None:
            data.pop(section, None)
        else:
            data[section] = body
    return data


@pytest.mark.parametrize("data, lossy", [
    # loads that only resist: the seed's gearbox, which is the same law there
    (model("case_b_elevator"), False), (model("case_c_sprint"), False), (model("elevator_kraken"), False),
    (model("case_a_drivetrain"), False),
    # a load that assists: the lossy gearbox
    (model("case_b_elevator", load={"mass": "154 lb", "force": "-10 lbf"}), True),
    (model("elevator_kraken", load={"mass": "25 lb", "force": "-100 N"}), True),
    # an arm whose travel stays within 90 degrees of horizontal: never back-driven on its way up
    # (one that comes to rest short is run again by the lossy twin: simulate/back_driven.py)
    (model("arm_neo"), False),
    # back-drivable: the lossy gearbox
    (model("arm_neo", target={"angle": "150 deg"}), True), (model("arm_neo", target={"speed": "5 rad/s"}), True),
    (model("case_b_elevator", load={"mass": "154 lb", "spring_rate": "100 N/m"}), True),
    (model("case_b_elevator", brownout={}), True),
    (model("elevator_kraken", controller={"supply_current_limit": "60 A", "supply_current_lower_limit": "40 A",
                                          "supply_current_lower_time": "1 s"}), True),
    (model("case_a_drivetrain", load={"mass": "154 lb", "force": "-10 lbf"}), True),   # [traction], massless drive
    # behind [traction] with rotors: the same rule (the stall figures by its seed's twin: steady_state.held_evaluator)
    (model("case_a_drivetrain", load={"mass": "154 lb", "force": "-10 lbf"},
           motor={"name": "CIM", "count": 2, "rotor_inertia": "1e-4 kg*m^2"}), True),
    # lossless both ways: the two laws are one
    (model("case_b_elevator", load={"mass": "154 lb", "force": "-10 lbf"}, gearbox={"ratio": 100}), False),
], ids=["case B", "case C", "kraken", "case A", "assisting force", "assisting force, limited", "arm", "arm past vertical",
        "arm to a speed", "spring", "brownout", "lower supply limit", "traction", "traction with rotors", "lossless"])
def test_a_template_gets_the_lossy_gearbox_where_it_can_be_back_driven(data, lossy):
    mech = everycalc.Mechanism.from_dict(data)
    assert isinstance(mech.system.components["gearbox"], everycalc.components.LossyGearbox) == lossy
    assert any(a.name == "gearbox" for a in mech.automata) == lossy   # its direction of power's events


def test_a_study_value_that_would_back_drive_the_seeds_gearbox_is_refused_in_one_line():
    from tests.integration.test_cli import assert_one_line_error, run
    assert_one_line_error(run("sweep", "models/case_b_elevator.toml", "--vary", "load.force=-100 N:100 N:3"),
                          "load.force = -100 N", "back_efficiency")
    lossless = everycalc.Mechanism.from_dict(model("case_b_elevator", load={"mass": "154 lb", "force": "-10 lbf"},
                                                   gearbox={"ratio": 100}))
    with pytest.raises(everycalc.errors.EveryCalcError, match="gearbox.efficiency = 0.8 .*back_efficiency"):
        lossless.dae.parameters(**{"gearbox.efficiency": 0.8})
    # A graph file's likewise: case_b_graph.toml lossless with a [brownout] (it can be back-driven),
    # its Gearbox the seed's for being lossless: an efficiency under 1 is refused, as a template's
    # (it was taken, and a back-driven run passed 1/eta).
    text = (Path(__file__).parents[2] / "models" / "case_b_graph.toml").read_text()
    assert "efficiency = 0.8\n" in text
    graph = everycalc.Mechanism.from_dict(tomllib.loads(text.replace("efficiency = 0.8\n", "") + "\n[brownout]\n"))
    assert type(graph.system.components["gearbox"]).__name__ == "Gearbox"
    with pytest.raises(everycalc.errors.EveryCalcError, match="gearbox.efficiency = 0.8 .*back_efficiency"):
        graph.dae.parameters(**{"gearbox.efficiency": 0.8})


@pytest.mark.parametrize("version", [3])
def test_an_fmu_takes_a_value_that_back_drives_the_gearbox_where_python_refuses_it(version):
    # Case B keeps the seed's gearbox for a solve (its load only resists), so Python refuses an
    # assisting force with the fix; its FMU's gearbox knows which way power flows (a duty, an
    # input, can back-drive it: fmu/interface.with_varying_inputs), so the FMU takes one, as it
    # takes any value in the force's own range.  (It refused one as out of the guard's range.)
    from everycalc.fmu.cosim import CoSimFMU
    from tests.integration.fmu_helpers import exported
    fmu = CoSimFMU(exported("case_b_elevator", version), initialize=False)
    try:
        fmu.fmu.setFloat64([fmu.vr["resist.force"]], [-100.0])
        assert fmu.fmu.getFloat64([fmu.vr["resist.force"]]) == [-100.0]
    finally:
        fmu.close()


@pytest.mark.parametrize("value", ["0", "1.5"])
def test_a_graph_files_bad_back_efficiency_is_one_line_and_exit_2(value, tmp_path):
    from tests.integration.test_cli import assert_one_line_error, run
    text = (Path(__file__).parents[2] / "models" / "case_b_graph.toml").read_text()
    path = tmp_path / "graph.toml"
    path.write_text(text.replace("efficiency = 0.8", f"efficiency = 0.8\nback_efficiency = {value}"))
    assert_one_line_error(run("solve", str(path)), "gearbox.back_efficiency", "(0, 1]")
