"""Several targets with modes switched at events (issue 17 items 1, 3, 4 on several targets)
against what is independent of it: the robot of models/robot.toml written out by hand for scipy
with its modes (robot_hybrid_scipy.py), and brownout_scipy.py's drivetrain for two identical
drivetrains on R, which run as one on 2R.  Each run with modes is checked on both engines
(both_paths): the compiled loop's (simulate/several_compiled.py), which takes them, and IDAS's
interpreter (several_hybrid.py), which takes what the loop cannot finish; ``solved`` checks
which one ran.  The references are computed once for both."""
from __future__ import annotations

import copy
import math
import json
import time

import numpy as np
import pytest

import everycalc
from everycalc.mechanism import Mechanism
from everycalc.report import table, to_json
from everycalc.simulate.several import SeveralSimulator
from everycalc.simulate.transient import Simulator
from everycalc.toml_file import read_toml
from tests.conftest import MODELS
from tests.robot_builder import ROBOT

from .robot_hybrid_scipy import RobotModes
from .test_brownout import GRAPH, SCIPY

BROWNOUT_R = 0.024   # ohm: driving and lifting at once, the bus falls under 6.75 V; either alone, not
LOWER = (25.0, 15.0, 0.003)   # A, A, s per controller: the elevator's upper and lower supply limits, the time
LATCH = (1.1, 0.9)            # the drivetrain's static and kinetic friction coefficients


def robot_file(resistance=None, brownout=False, latch=None, lower=None, supply=None, **duties) -> Mechanism:
    """models/robot.toml with a battery resistance, [brownout], a slip latch on the drivetrain,
    CTRE's lower supply limit on the elevator's controller (or its supply limit alone), and duties."""
    d = read_toml(MODELS / "robot.toml")
    parts = d["components"]
    if resistance is not None:
        parts["battery"]["resistance"] = f"{resistance} ohm"
    if brownout:   # True: the section's defaults; a dict: its keys
        d["brownout"] = brownout if isinstance(brownout, dict) else {}
    if latch:
        del parts["traction"]["friction_coefficient"]
        parts["traction"] |= {"type": "SlipLatchClamp", "static_friction_coefficient": latch[0],
                              "kinetic_friction_coefficient": latch[1]}
    if lower:
        parts["elevator_controller"] |= {
            "type": "StatorSupplyLimitedController", "supply_current_limit": f"{lower[0]} A",
            "supply_current_lower_limit": f"{lower[1]} A", "supply_current_lower_time": f"{lower[2]} s"}
    if supply:
        parts["elevator_controller"] |= {"type": "StatorSupplyLimitedController", "supply_current_limit": f"{supply} A"}
    for name, duty in duties.items():
        parts[name]["duty"] = duty
    return Mechanism.from_dict(d)


def solved(mech: Mechanism, path: str | None):
    """everycalc.solve(mech), its several-target run by the engine ``path`` names (both_paths):
    the compiled loop's, or IDAS's where EVERYCALC_NATIVE=0."""
    from everycalc.simulate import several
    took, run = [], several.SeveralSimulator.run

    def watched(sim, *args, **kw):
        out = run(sim, *args, **kw)
        took.append(sim.compiled_last)
        return out
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(several.SeveralSimulator, "run", watched)
        res = everycalc.solve(mech)
    assert took == [path == "compiled"], f"the run was {'not ' if path == 'compiled' else ''}the compiled loop's"
    return res


def engine_took(sim: SeveralSimulator, path: str | None):
    assert sim.compiled_last == (path == "compiled")


def off_intervals(switches) -> list[list]:
    """The hand model's brownout switches as intervals off, an off-on-off at one time one interval."""
    out = []
    for t, what, _, to in switches:
        if what != "brownout":
            continue
        if to == "off":
            if out and out[-1][1] == t:
                out[-1][1] = None
            else:
                out.append([t, None])
        else:
            out[-1][1] = t
    return out


@pytest.fixture(scope="module")
def browning_reference():
    times, switches = RobotModes(ROBOT | {"resistance": BROWNOUT_R, "brownout": (6.75, 7.5, 0.02)}).run()
    return times, off_intervals(switches)


@pytest.fixture(scope="module")
def browning_robot(both_paths, browning_reference):
    return solved(robot_file(BROWNOUT_R, brownout=True), both_paths), *browning_reference


def test_driving_and_lifting_at_once_brown_out_where_the_hand_model_says(browning_robot):
    """"Do we brown out when we drive and lift at once": the drivetrain's slip current and the
    elevator's supply current together pull the bus under 6.75 V 1.6 ms in, and every
    re-enable browns out again while the elevator is still at its current limit."""
    res, times, ref = browning_robot
    battery = res.supplies["battery"]
    assert len(battery.brownouts) == len(ref) > 10
    np.testing.assert_allclose([[b.start, b.end] for b in battery.brownouts], ref, rtol=0, atol=1e-6)
    for b in battery.brownouts:
        assert b.min_bus_voltage == pytest.approx(6.75, abs=1e-6)   # off at the level, every time
    for name, t_ref in zip(("drive", "elevator"), times):
        tr = res.targets[name].transient
        assert tr.reached and tr.time_to_target == pytest.approx(t_ref, abs=1e-6)
        # Each target's brownouts are its supply's up to its time.
        assert [(b.start, b.end) for b in tr.brownouts] == [(b.start, b.end) for b in battery.brownouts
                                                             if b.start <= tr.time_to_target]
    out = json.loads(json.dumps(to_json(res)))
    assert len(out["supplies"]["battery"]["brownouts"]) == len(ref)
    assert out["targets"]["drive"]["transient"]["brownouts"][0]["start"] == pytest.approx(ref[0][0], abs=1e-6)
    text = table(res)
    assert f"brownouts (outputs off)  {len(ref)}: the first {ref[0][0]:.4g} s" in text
    from everycalc.report_several import figure
    bus = figure(res).axes[-1]   # each interval off shaded, the bus's axis saying what
    assert [h.get_label() for h in bus.get_legend().legend_handles] == ["battery: outputs off (brownout)"]
    assert len(bus.patches) == len(ref)


class BrakingRobot(RobotModes):
    """The hand model with [brownout] neutral = "brake": a disabled output's terminals shorted, so
    its motors' terminal voltage is 0 (tau = Ts*(0 - w/wf)) and nothing is drawn from the bus;
    the drive's clamp grips or slips on that torque as on any other (robot_scipy's _drive at 0 V),
    the elevator's stator limit is the controller's and acts no more."""

    def _drive_in(self, V, v1, on, slipping):
        if on:
            return super()._drive_in(V, v1, on, slipping)
        return self._drive(0.0, v1)[0], 0.0

    def _elevator_in(self, V, v2, on, limit):
        if on:
            return super()._elevator_in(V, v2, on, limit)
        e = self.f["elevator"]
        return self._motor(0.0, e["ratio"] * v2 / e["radius"])[0], 0.0, 0.0


def test_the_compiled_loop_finds_a_brownout_no_step_end_shows():
    """Braking on 0.024 ohm, each re-enable browns out again 1.9 ms later, at the corner where the
    elevator's current limit takes hold: the 73rd switch, the bus 3 mV under 6.75 V for 8 us, all
    inside one step of the compiled loop, whose step ends showed 6.7506 V and 6.7507 V on either
    side.  It took it for a recovery and reached both targets at 2.27 s and 1.82 s; the hand model
    (and IDAS's interpreter) browns out at every re-enable for as long as it runs.  Now the loop
    looks inside the step (automata.h hy_hidden): its switches are the hand model's, and
    it spends its steps without reaching either target, leaving the run to IDAS."""
    from everycalc.simulate import several, several_compiled
    calls, loop = [], several_compiled.SeveralNative.__call__

    def watched(native, *args):
        calls.append(loop(native, *args))
        return calls[-1]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EVERYCALC_NATIVE", "1")   # the compiled loop's test, whichever both_paths runs beside it
        mp.setattr(several_compiled.SeveralNative, "__call__", watched)
        mp.setattr(several, "run_hybrid", lambda *args: "IDAS's")   # (its 300,000 steps: 8 s)
        # Twice the loop's step budget (a work limit, not part of the claim): the gearboxes' direction
        # of power switches at every brownout too, and the usual budget ran out at 0.66 s, before
        # the 73rd switch this test is about.
        mp.setattr(several_compiled.native, "MAX_STEPS", 2 * several_compiled.native.MAX_STEPS)
        assert SeveralSimulator(robot_file(BROWNOUT_R, brownout={"neutral": "brake"})).run() == "IDAS's"
    if not calls:
        pytest.skip("no C compiler: the compiled loop cannot run here")
    (code, *_, switches, _, hits), = calls
    assert code == 1 and np.isnan(hits).all()   # EC_MAX_STEPS, neither target reached
    _, ref = BrakingRobot(ROBOT | {"resistance": BROWNOUT_R, "brownout": (6.75, 7.5, 0.02)}).run(t_max=0.85)
    automata = robot_file(BROWNOUT_R, brownout={"neutral": "brake"}).automata
    # the brownout's switches (the gearboxes' direction of power switches too: not the hand model's list)
    got = [s.t for s in switches if s.t < 0.85 and automata[s.automaton].name == "brownout"]
    assert len(got) == len(ref) > 73
    np.testing.assert_allclose(got, [t for t, *_ in ref], rtol=0, atol=1e-6)


def test_driving_or_lifting_alone_does_not_brown_out(browning_robot, both_paths):
    """On the same battery either mechanism alone keeps the bus above 6.75 V: the
    brownouts are the two together."""
    both = browning_robot[0]
    for duties, moving in (({"elevator_controller": 0.0}, "drive"), ({"drive_controller": 0.0}, "elevator")):
        res = solved(robot_file(BROWNOUT_R, brownout=True, **duties), both_paths)
        battery = res.supplies["battery"]
        assert battery.brownouts == [] and battery.min_bus_voltage > 6.75
        tr = res.targets[moving].transient
        assert tr.reached and tr.time_to_target < both.targets[moving].transient.time_to_target
        # Without the section the same run, through the windows without events.
        plain = everycalc.solve(robot_file(BROWNOUT_R, **duties)).targets[moving].transient
        assert tr.time_to_target == pytest.approx(plain.time_to_target, abs=1e-8)


def test_the_elevator_s_lower_supply_limit_beside_the_drivetrain_switches_where_the_hand_model_says(both_paths):
    res = solved(robot_file(lower=LOWER), both_paths)
    e = dict(ROBOT["elevator"], supply=LOWER)
    times, switches = RobotModes(ROBOT | {"elevator": e}).run()
    ref = {(src, to): t for t, what, src, to in switches if what == "supply"}
    assert set(ref) == {("free", "holding"), ("holding", "lower"), ("lower", "free")}
    out = to_json(res)["targets"]
    held = out["elevator"]["transient"]["supply_limit"]
    assert held["lower_limit_from"] == pytest.approx(ref["holding", "lower"], abs=1e-6)
    assert held["lower_limit_until"] == pytest.approx(ref["lower", "free"], abs=1e-6)
    np.testing.assert_allclose(held["held"], [[ref["free", "holding"], ref["lower", "free"]]], rtol=0, atol=1e-6)
    assert "supply_limit" not in out["drive"]["transient"]   # its controller has none
    # The result itself has them, as a several-target run's transient.supply_limit (it was None,
    # the JSON's read from the switches by report_supply alone).
    assert res.targets["elevator"].transient.supply_limit == held
    assert res.targets["drive"].transient.supply_limit is None
    for name, t_ref in zip(("drive", "elevator"), times):
        assert res.targets[name].transient.time_to_target == pytest.approx(t_ref, abs=1e-6)
    assert "lower supply limit in force" in table(res)


def test_the_elevator_s_supply_limit_beside_the_drivetrain_holds_where_the_hand_model_says():
    """Without a lower limit, transient.supply_limit from the whole run's state (several_supply.py):
    the view's own position and speed, the other body at rest, put it 1.6e-5 s and 3e-5 s off."""
    res = everycalc.solve(robot_file(supply=30.0))
    e = dict(ROBOT["elevator"], supply=(30.0, 30.0, math.inf))
    times, switches = RobotModes(ROBOT | {"elevator": e}).run()
    ref = [t for t, what, _, _ in switches if what == "supply"]
    assert len(ref) == 2
    held = to_json(res)["targets"]["elevator"]["transient"]["supply_limit"]
    np.testing.assert_allclose(held["held"], [ref], rtol=0, atol=1e-6)
    assert held["lower_limit_from"] is None and held["lower_limit_until"] is None
    for name, t_ref in zip(("drive", "elevator"), times):
        assert res.targets[name].transient.time_to_target == pytest.approx(t_ref, abs=1e-6)


def test_the_drivetrain_s_slip_latch_beside_the_elevator_grips_where_the_hand_model_says(both_paths):
    res = solved(robot_file(latch=LATCH), both_paths)
    d = dict(ROBOT["drive"], latch=LATCH)
    times, switches = RobotModes(ROBOT | {"drive": d}).run()
    grips = [t for t, what, src, to in switches if what == "slip" and to == "grip"]
    assert len(grips) == 1
    drive, lift = res.targets["drive"].transient, res.targets["elevator"].transient
    assert drive.slip == [[0.0, pytest.approx(grips[0], abs=1e-6)]]
    assert lift.slip is None and "slip" not in to_json(res)["targets"]["elevator"]["transient"]
    for tr, t_ref in zip((drive, lift), times):
        assert tr.time_to_target == pytest.approx(t_ref, abs=1e-6)
    assert "wheel slipped" in table(res)


def drivetrains(n: int, resistance: float, brownout: dict, controller: dict | None = None,
                motors: int | None = None) -> Mechanism:
    """``n`` copies of test_brownout.GRAPH's drivetrain, each its own controller (``controller``:
    another) and ``motors`` motors if given, on one battery."""
    comps = {"battery": dict(GRAPH["components"]["battery"], resistance=f"{resistance} ohm"), "ground": {"type": "Ground"}}
    bus_p, bus_n, connections, targets = ["battery.p"], ["battery.n", "ground.g"], [], {}
    for k in range(1, n + 1):
        for name in ("controller", "motor", "gearbox", "drive", "load"):
            comps[f"{name}{k}"] = copy.deepcopy(GRAPH["components"][name])
        if controller is not None:
            comps[f"controller{k}"] = controller
        if motors is not None:
            comps[f"motor{k}"]["count"] = motors
        bus_p.append(f"controller{k}.bus_p"), bus_n.append(f"controller{k}.bus_n")
        connections += [[f"controller{k}.out_p", f"motor{k}.p"], [f"controller{k}.out_n", f"motor{k}.n"],
                        [f"motor{k}.flange", f"gearbox{k}.flange_a"], [f"gearbox{k}.flange_b", f"drive{k}.flange_a"],
                        [f"drive{k}.flange_b", f"load{k}.flange"]]
        targets[f"drive{k}"] = {"variable": f"load{k}.s", "value": "0.5 m"}
    return Mechanism.from_dict({"name": f"{n} drivetrains", "connections": [bus_p, bus_n] + connections,
                                "components": comps, "targets": targets, "brownout": brownout})


@pytest.mark.parametrize("neutral", ["coast", "brake"])
def test_two_identical_drivetrains_on_r_brown_out_as_one_on_2r(neutral, both_paths):
    """Each draws what one draws, so the bus through R is one's through 2R: the brownouts of
    brownout_scipy's drivetrain on 0.04 ohm (more than ten: each re-enable browns out again),
    and its time, for both."""
    sim = SeveralSimulator(drivetrains(2, 0.02, {"neutral": neutral}))
    run = sim.run()
    engine_took(sim, both_paths)
    t_ref, ref = SCIPY.run(0.5, neutral=neutral)
    assert SCIPY.R == 0.04 and len(ref) > 10
    nan = float("nan")
    got = [[b.start, nan if b.end is None else b.end] for b in run.supplies["battery"].brownouts]
    np.testing.assert_allclose(got, [[s, nan if e is None else e] for s, e in ref], rtol=0, atol=1e-6)
    for tr in run.transients.values():
        assert tr.reached and tr.time_to_target == pytest.approx(t_ref, abs=1e-6)
        assert len(tr.brownouts) == len(ref)


def test_a_run_browning_out_at_every_re_enable_is_not_reached_with_its_reason_quickly(both_paths):
    """Two plain drivetrains of two motors each at stall on 0.02 ohm, as one on 0.04 (which
    browns out so too): re-enabled from rest each time, they brown out at once, and nothing
    moves while they are off.  (Four motors each: test_brownout_at_rest.py.)"""
    plain = {"type": "MotorController", "count": 2}
    sim = SeveralSimulator(drivetrains(2, 0.02, {}, plain, motors=2))
    began = time.process_time()
    run = sim.run()
    spent = time.process_time() - began
    engine_took(sim, both_paths)
    for tr in run.transients.values():
        assert not tr.reached and tr.time_to_target is None
        assert "at every re-enable" in tr.reason and "no progress" in tr.reason
    (b,) = run.supplies["battery"].brownouts
    assert b.start == 0.0 and b.end is None
    assert spent < 1.0
    one = Simulator(drivetrains(1, 0.04, {}, plain, motors=2)).run()
    assert not one.reached and "at every re-enable" in one.reason
    assert b.min_bus_voltage == pytest.approx(one.brownouts[0].min_bus_voltage, rel=1e-9)


def capped_pair() -> Mechanism:
    """test_start_within_rounding's MiniCIM whose traction cap equals its load (1 N*m), beside
    a copy whose load is half that, on one battery: two targets."""
    comps = {"battery": {"type": "Battery"}, "ground": {"type": "Ground"}}
    connections, targets = [["battery.p"], ["battery.n", "ground.g"]], {}
    for k, load in (("capped", "1.0 N*m"), ("free", "0.5 N*m")):
        comps |= {f"{k}_controller": {"type": "CurrentLimitedController", "current_limit": "10.0 A"},
                  f"{k}_motor": {"type": "DCMotor", "motor": "MiniCIM"}, f"{k}_gearbox": {"type": "Gearbox", "ratio": 399},
                  f"{k}_traction": {"type": "FrictionClamp", "friction_coefficient": 1, "normal_force": "1.0 N",
                                    "radius": "1.0 m"},
                  f"{k}_load": {"type": "Inertia", "inertia": "1.0 kg*m^2"},
                  f"{k}_resist": {"type": "ConstantTorque", "torque": load}}
        connections[0].append(f"{k}_controller.bus_p"), connections[1].append(f"{k}_controller.bus_n")
        connections += [[f"{k}_controller.out_p", f"{k}_motor.p"], [f"{k}_controller.out_n", f"{k}_motor.n"],
                        [f"{k}_motor.flange", f"{k}_gearbox.flange_a"], [f"{k}_gearbox.flange_b", f"{k}_traction.flange_a"],
                        [f"{k}_traction.flange_b", f"{k}_load.flange", f"{k}_resist.flange"]]
        targets[k] = {"variable": f"{k}_load.phi", "value": "1.0 rad"}
    return Mechanism.from_dict({"name": "capped pair", "connections": connections, "components": comps,
                                "targets": targets})


@pytest.mark.parametrize("below, words", [(0.0, "the mechanism cannot start"),
                                          (1.5e-14, "whether the mechanism starts is not determined"),
                                          (1e-12, "whether the mechanism starts is not determined")])
def test_a_target_whose_start_is_within_rounding_says_so_and_the_other_runs_on(below, words):
    """As a one-target run says it (transient.UNDETERMINED: 1.5e-14 N*m under the cap, 0.0037
    of the forces' rounding, was integrated as a creep of 9e6 s there): not integrated, one
    sentence; the other target slips at the cap, at (1 - 0.5) N*m / 1 kg*m^2, to 1 rad in 2 s."""
    sim = SeveralSimulator(capped_pair())
    run = sim.run(sim.dae.parameters(**{"capped_resist.torque": 1.0 - below}))
    capped, free = run.transients["capped"], run.transients["free"]
    assert not capped.reached and capped.reason.startswith(words)
    assert free.reached and free.time_to_target == pytest.approx(math.sqrt(2 * 1.0 / 0.5), rel=1e-7)


def test_a_reason_is_shown_in_si_where_a_mechanism_built_in_code_has_no_display_units():
    """integrators.show read display_units["speed"] and raised KeyError for such a mechanism
    (a collapse's reason, "once the speed passes about ...")."""
    import dataclasses
    from everycalc.simulate.idas.integrators import show
    from tests.robot_builder import case_b_elevators, neo_arms
    assert show(dataclasses.replace(case_b_elevators(1, 0.0), display_units={}), 2.5, "speed") == "2.5 m/s"
    assert show(dataclasses.replace(neo_arms(1, 0.0), display_units={}), 3.0, "force") == "3 N*m"


def test_a_latch_behind_a_direction_aware_gearbox_in_a_graph_file():
    """[brownout] gives the robot's gearboxes the direction-aware law, and its drive side before
    the slip latch has no inertia: the gearbox's holding law reads the speed beyond the latch
    (back_drive.scale_graph_gearboxes; it had looked for a FrictionClamp only, and the file said
    its law needed a rate no state has).  On a battery that never browns out the section changes
    nothing and the gearboxes are never back-driven, so the run is the one without [brownout], on
    the seed's gearboxes."""
    with_section = everycalc.solve(robot_file(0.005, brownout=True, latch=LATCH))
    without = everycalc.solve(robot_file(0.005, latch=LATCH))
    assert with_section.supplies["battery"].brownouts == []
    for name, target in without.targets.items():
        got = with_section.targets[name].transient
        assert got.reached and got.time_to_target == pytest.approx(target.transient.time_to_target, abs=1e-8)


@pytest.mark.engine_free   # both engines, each set here
def test_a_peak_just_after_a_switch_is_refined_in_its_stretch(monkeypatch):
    """The latched robot's wheel breaks loose at t = 0; 2.8 ms later the supply current peaks at
    212.3 A, inside IDAS's first sample interval of the slipping stretch (12.8 ms), which read
    204.2 A (the sample before the switch) until the stretch's first look took the rates there.
    The true peak is at least every sample of a run at rtol 1e-10 (the compiled loop's, a step
    apart, within 1e-9 of the motion); the refined one at most 1e-4 above their highest."""
    figures = {}
    for native in ("1", "0"):
        monkeypatch.setenv("EVERYCALC_NATIVE", native)
        run = SeveralSimulator(robot_file(latch=LATCH)).run()
        battery = run.supplies[next(iter(run.supplies))]
        figures[native] = (battery.peak_supply_current, battery.min_bus_voltage)
    (sampled_peak, sampled_low), (peak, low) = figures["1"], figures["0"]
    assert sampled_peak * (1 - 1e-9) <= peak <= sampled_peak * (1 + 1e-4)
    assert sampled_low * (1 - 1e-4) <= low <= sampled_low * (1 + 1e-9)
