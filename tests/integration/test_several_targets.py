"""Several mechanisms on one battery, several targets in one run (issue 16 item 5),
against what is independent of the several-target run: the one-target engine on an
equivalent mechanism, and the robot written out by hand for scipy (robot_scipy.py)."""
from __future__ import annotations

import json

import numpy as np
import pytest

import everycalc
from everycalc.report import plot, table, to_json
from everycalc.simulate import Simulator
from everycalc.simulate.compiled.loop import NativeRuns
from everycalc.simulate.several import SeveralSimulator
from tests.conftest import MODELS, compiler_found
from tests.integration.robot_scipy import Robot
from tests.robot_builder import ROBOT, case_b_elevators, kraken_elevators, neo_arms, robot

pytestmark = pytest.mark.engine_free  # IDAS only: the compiled loop declines several targets


@pytest.fixture(scope="module")
def robot_result():
    """models/robot.toml, the file, as a user solves it."""
    return everycalc.solve(everycalc.load(MODELS / "robot.toml"))


@pytest.mark.parametrize("build,r", [(case_b_elevators, 0.02), (kraken_elevators, 0.04), (neo_arms, 0.01)],
                         ids=["case_b", "kraken_brownout", "arm"])
def test_two_identical_mechanisms_on_r_reach_their_targets_as_one_on_2r(build, r):
    """Each of two identical elevators draws what one draws; through R their sum sags the
    bus as one elevator's current does through 2R: the same motion, to rounding.  Seed Case
    B's elevator; the Kraken elevator of models/elevator_kraken.toml, whose limited branch
    folds 0.53 ms in on 0.08 ohm (a brownout, followed onto full duty by both runs); and
    models/arm_neo.toml's arm, its load changing with its angle (the time windows' case)."""
    two = SeveralSimulator(build(2, r)).run()
    assert len(two.transients) == 2
    one = build(1, 2 * r)
    for compiled, rtol in ((None, 1e-8), (False, 1e-10)):   # the compiled loop (where it takes it), and IDAS
        alone = Simulator(one, compiled=compiled, rtol=rtol).run()
        assert alone.reached
        for name, tr in two.transients.items():
            assert tr.reached
            assert tr.time_to_target == pytest.approx(alone.time_to_target, abs=1e-9)
            assert tr.peak_current == pytest.approx(alone.peak_current, rel=1e-9)
            assert tr.min_bus_voltage == pytest.approx(alone.min_bus_voltage, rel=1e-9)
            assert ("brownout" in " ".join(tr.notes)) == ("brownout" in " ".join(alone.notes))
    battery = two.supplies["battery"]
    assert battery.peak_supply_current == pytest.approx(2 * alone.peak_supply_current, rel=1e-9)
    assert battery.min_bus_voltage == pytest.approx(alone.min_bus_voltage, rel=1e-9)
    if build is kraken_elevators:
        assert all("brownout" in tr.notes[0] for tr in two.transients.values())


def test_two_elevators_each_on_its_own_battery_run_as_each_alone():
    two = SeveralSimulator(case_b_elevators(2, 0.02, batteries=2)).run()
    alone = Simulator(case_b_elevators(1, 0.02), compiled=False, rtol=1e-10).run()
    assert set(two.supplies) == {"battery1", "battery2"}
    for name, tr in two.transients.items():
        assert tr.time_to_target == pytest.approx(alone.time_to_target, abs=1e-9)
        assert tr.peak_supply_current == pytest.approx(alone.peak_supply_current, rel=1e-9)
    for figures in two.supplies.values():
        assert figures.peak_supply_current == pytest.approx(alone.peak_supply_current, rel=1e-9)
        assert figures.min_bus_voltage == pytest.approx(alone.min_bus_voltage, rel=1e-9)


def test_each_target_s_steady_state_is_its_mechanism_alone_on_the_battery():
    """The other controllers at zero duty draw nothing: an elevator's figures beside
    another are those of one elevator on the same battery, exactly."""
    mech = case_b_elevators(2, 0.02)
    steady = SeveralSimulator(mech).steady_states(mech.dae.parameters())
    alone = everycalc.steady_state(case_b_elevators(1, 0.02))
    for name in ("lift1", "lift2"):
        for key, value in alone.as_dict().items():
            expected = pytest.approx(value, rel=1e-12) if isinstance(value, float) else value
            assert steady[name].as_dict()[key] == expected, key   # what caps the stall load: a word


def test_the_robot_agrees_with_a_scipy_model_written_out_by_hand(robot_result):
    ref = Robot(ROBOT).run()
    drive, lift = robot_result.targets["drive"].transient, robot_result.targets["elevator"].transient
    assert drive.reached and lift.reached
    assert drive.time_to_target == pytest.approx(ref["times"][0], rel=1e-6)
    assert lift.time_to_target == pytest.approx(ref["times"][1], rel=1e-6)
    assert drive.peak_current == pytest.approx(ref["peak_current"][0], rel=1e-6)
    assert lift.peak_current == pytest.approx(ref["peak_current"][1], rel=1e-6)
    battery = robot_result.supplies["battery"]
    assert battery.peak_supply_current == pytest.approx(ref["peak_supply_current"], rel=1e-6)
    assert battery.min_bus_voltage == pytest.approx(ref["min_bus_voltage"], rel=1e-6)
    # The sag is shared: the elevator, with the drivetrain slipping beside it, is slower than alone.
    alone = everycalc.solve(robot(), **{"drive_controller.duty": 0.0}).targets["elevator"].transient
    assert alone.time_to_target < lift.time_to_target


def test_the_json_has_each_target_as_a_one_target_file_has_it_beside_the_supply(robot_result):
    out = json.loads(json.dumps(to_json(robot_result)))
    one = to_json(everycalc.solve(everycalc.load(MODELS / "elevator_kraken.toml")))
    assert set(out) == {"name", "targets", "supplies", "notes"}
    assert set(out["targets"]) == {"drive", "elevator"}
    for name, target in out["targets"].items():
        assert set(target) == set(one) - {"name"}
        for part in ("steady_state", "transient"):
            assert set(target[part]) == set(one[part])
        assert target["transient"]["time_to_target"] == robot_result.targets[name].transient.time_to_target
    assert out["targets"]["drive"]["target"] == {"distance": pytest.approx(15 * 0.3048)}
    assert set(out["supplies"]["battery"]) == {"peak_supply_current", "min_bus_voltage"}


def test_the_table_prints_each_target_and_the_shared_bus_and_the_plot_both_motions(robot_result, tmp_path):
    text = table(robot_result)
    assert "target drive: chassis.s" in text and "target elevator: carriage.s" in text
    lowest = robot_result.supplies["battery"].min_bus_voltage
    assert f"lowest bus voltage    {lowest:.5g} V" in text
    path = tmp_path / "robot.png"
    plot(robot_result, path)
    assert path.stat().st_size > 10_000
    from everycalc.report_several import figure
    fig = figure(robot_result)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels[:4] == ["drive: position [ft]", "drive: speed [ft/s]", "elevator: position [in]",
                          "elevator: speed [ft/s]"]
    assert labels[-1] == "bus voltage [V]"
    bus = fig.axes[-1].get_lines()
    assert len(bus) == 1 and min(bus[0].get_ydata()) == pytest.approx(lowest, rel=1e-12)


def test_a_target_that_cannot_start_ends_with_its_reason_and_the_others_run_on():
    mech = robot()
    heavy = mech.dae.parameters(**{"carriage.mass": 500.0})
    run = SeveralSimulator(mech).run(heavy)
    assert not run.transients["elevator"].reached
    assert run.transients["elevator"].reason.startswith("the mechanism cannot start")
    assert run.transients["drive"].reached


def test_the_studies_say_they_need_one_target():
    with pytest.raises(everycalc.EveryCalcError, match="this needs a mechanism with one target; this one has 2"):
        everycalc.sweep(robot(), [everycalc.Axis("battery.resistance", [0.01, 0.02])])


def test_the_compiled_loop_declines_several_targets():
    sim = SeveralSimulator(robot())
    native = NativeRuns(sim.mech, sim.evs[0], sim.integrators[0].figure_parts)
    assert not native.available
    if compiler_found():  # and the same builder's one-target mechanism it takes
        one = Simulator(case_b_elevators(1, 0.0))
        assert NativeRuns(one.mech, one.ev, one.integrators.figure_parts).available


def test_robot_toml_is_the_builder_s_robot(robot_result):
    """The graph file and tests/robot_builder.py's code, from the same numbers: the same figures
    (the same parts, their equations written in another order: to the integrator's own error)."""
    coded = everycalc.solve(robot())
    for name in ("drive", "elevator"):
        a, b = robot_result.targets[name], coded.targets[name]
        for field in ("time_to_target", "peak_current", "peak_supply_current", "min_bus_voltage", "final_speed"):
            assert getattr(a.transient, field) == pytest.approx(getattr(b.transient, field), rel=1e-10), (name, field)
        for field in ("free_speed", "loaded_speed", "stall_load"):
            assert getattr(a.steady_state, field) == pytest.approx(getattr(b.steady_state, field), rel=1e-10), (
                name, field)


@pytest.mark.parametrize("fmi_version", [3, 2])
def test_the_robot_s_fmu_validates_and_reproduces_idas(fmi_version, tmp_path):
    """models/robot.toml as an FMU: fmpy's validation finds nothing, and Model Exchange and
    Co-Simulation follow IDAS (fmu/idas_loop.py, its own integration of the flat DAE) within
    1e-6 and 1e-5 of each output's range, both duty inputs at the file's duty."""
    from everycalc.fmu import export_fmu
    from everycalc.fmu.check import TOLERANCES, check_fmu
    mech = everycalc.load(MODELS / "robot.toml")
    path = export_fmu(mech, tmp_path / "robot.fmu", fmi_version=fmi_version)
    report = check_fmu(path, mech)
    assert not report.problems, report.problems
    assert TOLERANCES == {"ModelExchange": 1e-6, "CoSimulation": 1e-5}
    for kind, diffs in report.differences.items():
        assert set(diffs) >= {"drive.position", "elevator.position", "elevator.bus_voltage"}, kind
        assert max(diffs.values()) <= TOLERANCES[kind], (kind, diffs)
    assert set(report.differences) == {"ModelExchange", "CoSimulation"}
