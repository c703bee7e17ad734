"""The FMU of mechanisms built as graphs, in a file and in code (tests/integration/graphs_in_code.py):
a push from outside as an input, and several controllers on one battery.

- Case B with an ExternalForce on its load, the input held at 100 N, reaches its target
  at the closed-form time of Case B against 154 lbf + 100 N (no battery resistance, no
  limit: m dv/dt = A - B v, seed eqs 3 and 11-15 written out here), through Model
  Exchange and Co-Simulation, FMI 3 and 2.
- Two current-limited elevators on one battery with resistance: the FMU validates (FMI 3
  and 2), its inputs are <controller>.duty_cycle, and ME and CS reproduce IDAS within 1e-6
  and 1e-5 of each output's range, at the file's duties and under other duties.
"""
import math

import numpy as np
import pytest

import everycalc
from everycalc.fmu import export_fmu
from everycalc.fmu.check import TOLERANCES, check_fmu, differences
from everycalc.fmu.cosim import cosimulate
from everycalc.fmu.idas_loop import IdasLoop
from tests.conftest import MODELS
from tests.integration.graphs_in_code import INCH, LB, LBF, RESISTANCE, case_b_pushed, two_elevators

fmpy = pytest.importorskip("fmpy")

# Case B: BAG (13180 rpm, 0.43 N*m, 53 A, 1.8 A at 12 V), 100:1 at 0.8, 1 in drum, 154 lb, 12 in.
RPM = math.pi / 30
N, G, ETA, TS, WF, R, M, TARGET = 1, 100.0, 0.8, 0.43, 13180 * RPM, 1 * INCH, 154 * LB, 12 * INCH
PUSH = 100.0


def closed_form_time(force: float) -> float:
    """Time to TARGET from rest of m dv/dt = a - b v: x = v_ss (t - tau (1 - exp(-t/tau)))."""
    a = N * G * ETA * TS / R - force
    b = N * G**2 * ETA * TS / (R**2 * WF)
    v_ss, tau = a / b, M / b
    t = TARGET / v_ss + tau
    for _ in range(100):
        f = v_ss * (t - tau * (1 - math.exp(-t / tau))) - TARGET
        step = f / (v_ss * (1 - math.exp(-t / tau)))
        t -= step
        if abs(step) < 1e-15 * t:
            return t
    raise AssertionError("closed-form Newton did not converge")


def crossing(time, position, speed, value) -> float:
    """When ``position`` first reaches ``value``: the cubic Hermite of (position, speed) over
    the sample interval it is crossed in, solved by bisection."""
    k = int(np.flatnonzero(np.asarray(position) >= value)[0])
    t0, t1 = time[k - 1], time[k]
    h = t1 - t0
    x0, x1, v0, v1 = position[k - 1], position[k], speed[k - 1], speed[k]

    def x(s):   # s in [0, 1]
        return ((2 * s**3 - 3 * s**2 + 1) * x0 + (s**3 - 2 * s**2 + s) * h * v0
                + (-2 * s**3 + 3 * s**2) * x1 + (s**3 - s**2) * h * v1)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if x(mid) < value else (lo, mid)
    return t0 + h * (lo + hi) / 2


def case_b_graph_file_pushed(folder):
    """models/case_b_graph.toml, the issue's graph file, with an ExternalForce on the load's node."""
    text = (MODELS / "case_b_graph.toml").read_text()
    node = '["drive.flange_b", "load.flange", "resist.flange"]'
    assert node in text
    text = text.replace(node, node[:-1] + ', "push.flange"]') + '\n[components.push]\ntype = "ExternalForce"\n'
    path = folder / "case_b_pushed.toml"
    path.write_text(text)
    return everycalc.load(path)


@pytest.fixture(scope="module", params=["graph file", "code"])
def pushed(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp("pushed")
    # the push's default, 0 N: the input sets it
    mech = case_b_graph_file_pushed(folder) if request.param == "graph file" else case_b_pushed()
    return {v: export_fmu(mech, folder / f"pushed{v}.fmu", fmi_version=v) for v in (3, 2)} | {"from": request.param}


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_case_b_pushed_from_outside_reaches_the_closed_form_time(pushed, version, kind):
    fmu = pushed[version]
    md = fmpy.read_model_description(str(fmu))
    inputs = [v.name for v in md.modelVariables if v.causality == "input" and v.name != "controller.duty"]
    assert inputs == ["duty_cycle", "push.force"]   # one controller: today's name; the push by its own
    t_star = closed_form_time(154 * LBF + PUSH)
    assert t_star > closed_form_time(154 * LBF) * 1.05   # the push matters: over 5 % later
    signal = np.array([(0.0, 1.0, PUSH), (3.0, 1.0, PUSH)],
                      dtype=[("time", float), ("duty_cycle", float), ("push.force", float)])
    opts = {"relative_tolerance": 1e-10} if kind == "ModelExchange" else {}
    out = fmpy.simulate_fmu(str(fmu), fmi_type=kind, stop_time=3.0, output_interval=1e-3, input=signal,
                            output=["position", "speed", "push.force"], **opts)
    assert np.allclose(out["push.force"], PUSH, rtol=1e-14, atol=0)   # fmpy's interpolation rounds
    t = crossing(out["time"], out["position"], out["speed"], TARGET)
    assert t == pytest.approx(t_star, rel=1e-9)   # achieved: 4e-13 (ME), 1.3e-11 (CS)


def test_a_push_from_outside_that_drives_the_load_back_drives_the_gearbox_by_its_law(pushed):
    # A push up beyond the carriage's weight (the input at -(154 lbf + 200 N)) drives it past
    # the motors' free speed, where the load drives them through the gearbox.  The graph file's
    # gearbox knows which way power flows (a push from outside can do that: back_drive.py), so
    # back-driven it passes the motors eta_back = 0.8 of the power, and the carriage settles
    # where N*G*T_s*(1 - G*v/(R*w_f))/(eta_back*R) = -200 N:
    # v = (R*w_f/G)*(1 + 200*eta_back*R/(N*G*T_s)).  The System built in code keeps the seed's
    # Gearbox it is given, eta both ways: 200*R/(eta*N*G*T_s) in its place.
    law = ETA if pushed["from"] == "graph file" else 1 / ETA
    settled = (R * WF / G) * (1 + 200.0 * law * R / (N * G * TS))
    push = -(154 * LBF + 200.0)
    signal = np.array([(0.0, 1.0, push), (1.0, 1.0, push)],
                      dtype=[("time", float), ("duty_cycle", float), ("push.force", float)])
    out = fmpy.simulate_fmu(str(pushed[3]), fmi_type="ModelExchange", stop_time=0.6, output_interval=1e-2,
                            input=signal, output=["speed"], relative_tolerance=1e-10)
    assert out["speed"][-1] > R * WF / G * 1.05   # past the free speed
    assert out["speed"][-1] == pytest.approx(settled, rel=1e-8)


@pytest.fixture(scope="module")
def two(tmp_path_factory):
    folder = tmp_path_factory.mktemp("two")
    mech = two_elevators()
    return mech, {v: export_fmu(mech, folder / f"two{v}.fmu", fmi_version=v) for v in (3, 2)}


@pytest.mark.parametrize("version", [3, 2])
def test_two_controllers_validate_and_reproduce_idas(two, version):
    mech, fmus = two
    md = fmpy.read_model_description(str(fmus[version]))
    names = [v.name for v in md.modelVariables]
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    assert inputs[:2] == ["left_controller.duty_cycle", "right_controller.duty_cycle"]
    assert set(inputs[2:]) <= {"left_controller.duty", "right_controller.duty"}   # their aliases
    assert "duty_cycle" not in names
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert outputs == [f"{t}.{o}" for t in ("left", "right")
                       for o in ("position", "speed", "motor_current", "supply_current", "bus_voltage")]
    for state in ("left_load.s", "left_load.v", "right_load.s", "right_load.v"):   # inspect names
        assert state in names
    report = check_fmu(fmus[version], mech)
    assert report.problems == []   # fmpy's validate_fmu, and both runs completed
    assert set(report.differences) == {"ModelExchange", "CoSimulation"}
    for kind, diffs in report.differences.items():
        assert set(diffs) == set(outputs)
        assert max(diffs.values()) <= TOLERANCES[kind], (kind, diffs)
    assert report.ok
    # Both limits hold at the start and the shared bus sags: the run is of what the C generalizes.
    run = IdasLoop(mech).run_at(lambda t, y: {}, np.linspace(0, report.stop_time, 201))
    assert run["left.motor_current"][0] == pytest.approx(40.0, rel=1e-4)
    assert run["right.motor_current"][0] == pytest.approx(60.0, rel=1e-4)
    total = run["left.supply_current"] + run["right.supply_current"]
    assert np.allclose(run["left.bus_voltage"], 12.0 - RESISTANCE * total, rtol=0, atol=1e-9)
    assert np.array_equal(run["left.bus_voltage"], run["right.bus_voltage"])
    assert run["left.position"][-1] >= 0.9 and run["right.position"][-1] >= 0.7   # both targets inside the run


def test_two_controllers_under_other_duties_through_cosimulation(two):
    mech, fmus = two

    def controller(t, y):   # each elevator its own command; right held down to hover, then lifted
        return {"left_controller.duty_cycle": 0.8 if t < 0.5 else 0.4,
                "right_controller.duty_cycle": 0.2 if t < 0.3 else 0.9}

    got = cosimulate(fmus[3], controller, rate=100, stop_time=1.0)
    ref = IdasLoop(mech).run(controller, 100, 1.0)
    assert np.array_equal(got["left_controller.duty_cycle"], ref["left_controller.duty_cycle"])
    names = [k for k in ref if k.startswith(("left.", "right."))]
    worst = differences(got, ref, names)
    assert max(worst.values()) <= TOLERANCES["CoSimulation"], worst
    # the commands moved each elevator differently: the right one slower while nearly idle
    assert got["right.speed"][25] < 0.5 * got["left.speed"][25]


def test_two_batteries_each_resistance_and_limit_in_the_continuation():
    # Each elevator on its own battery: model.c's continuation zeroes both resistances and
    # lifts both limits, their indices written from the roles into config.h.  (The FMU of it
    # is run in test_own_batteries.py: each bus voltage is an unknown of the loop there, started
    # at its EMF, config.h's I_BUS_Z.)
    import re

    from everycalc.fmu.codegen import config_header
    from everycalc.fmu.interface import describe

    mech = two_elevators(resistance=0.05, separate=True)
    header = config_header(describe(mech), "m", "t")
    names = mech.dae.p_names

    def indices(table):
        return [int(i) for i in re.search(rf"{table}\[[^]]*\] = {{([^}}]*)}}", header).group(1).split(",")]
    assert "#define N_RESISTANCES 2 " in header and "#define N_LIMITS 2 " in header
    assert [names[i] for i in indices("I_RESISTANCES")] == ["left_battery.resistance", "right_battery.resistance"]
    assert [names[i] for i in indices("I_LIMITS")] == ["left_controller.current_limit",
                                                       "right_controller.current_limit"]
    assert [names[i] for i in indices("I_INPUT")] == ["left_controller.duty", "right_controller.duty"]
    assert sorted(indices("P_INDEX") + indices("I_INPUT")) == list(range(len(names)))


def test_a_push_from_outside_is_a_parameter_of_the_other_studies():
    # Through everycalc.solve (the transient study, not the FMU): the push as a value of the
    # mechanism and as an override by its inspect name, against the same closed forms.
    import everycalc

    t_star = closed_form_time(154 * LBF + PUSH)
    assert everycalc.solve(case_b_pushed(PUSH)).transient.time_to_target == pytest.approx(t_star, rel=1e-8)
    mech = case_b_pushed()
    sim = everycalc.Simulator(mech)
    assert sim.run(mech.dae.parameters(**{"push.force": PUSH})).time_to_target == pytest.approx(t_star, rel=1e-8)


def test_an_external_torque_is_the_fmu_input_component_torque(tmp_path):
    # A BAG turning 0.05 kg*m^2 through 50:1 at 0.9 against 0.5 N*m from outside:
    # J dw/dt = a - b w, a = G eta Ts - T, b = G^2 eta Ts / wf; the target 3 rad.
    import everycalc
    from tests.integration.graphs_in_code import turntable_pushed

    g, eta, j, torque, target = 50.0, 0.9, 0.05, 0.5, 3.0
    a, b = g * eta * TS - torque, g**2 * eta * TS / WF
    v_ss, tau = a / b, j / b
    t = target / v_ss + tau
    for _ in range(50):
        t -= (v_ss * (t - tau * (1 - math.exp(-t / tau))) - target) / (v_ss * (1 - math.exp(-t / tau)))
    assert everycalc.solve(turntable_pushed(torque)).transient.time_to_target == pytest.approx(t, rel=1e-8)
    fmu = export_fmu(turntable_pushed(), tmp_path / "turntable.fmu")
    md = fmpy.read_model_description(str(fmu))
    assert [v.name for v in md.modelVariables if v.causality == "input"][:2] == ["duty_cycle", "push.torque"]
    out = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=2 * t, output_interval=1e-3,
                            start_values={"push.torque": torque}, output=["position", "speed"])
    assert crossing(out["time"], out["position"], out["speed"], target) == pytest.approx(t, rel=1e-9)
