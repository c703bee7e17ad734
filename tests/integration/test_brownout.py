"""roboRIO brownout (issue 17 item 3) against an independent hybrid model in scipy
(brownout_scipy.py): the intervals a bus was under 6.75 V without [brownout], and with
it the outputs going off and on at exact events."""
from __future__ import annotations

import copy
import math
import subprocess
import sys
import time

import pytest

from everycalc.mechanism import Mechanism
from everycalc.simulate.transient import Simulator

from .brownout_scipy import Drivetrain

DRIVETRAIN = {
    "name": "drivetrain that browns out", "kind": "linear",
    "motor": {"free_speed": "5330 rpm", "stall_torque": "2.41 N*m", "stall_current": "131 A",
              "free_current": "2.7 A", "count": 4},
    "gearbox": {"ratio": 10.71, "efficiency": 0.95},
    "drive": {"diameter": "6 in"}, "load": {"mass": "60 kg"},
    "battery": {"resistance": "0.04 ohm"},
    "controller": {"stator_current_limit": "40 A"},
    "target": {"distance": "0.5 m"},
}
# The same in the scipy model's terms: its limited branch's bus falls with speed and
# passes 6.75 V at 0.097 s, before it would fold at E/2 = 6 V.
SCIPY = Drivetrain(5330, 2.41, 131, 2.7, 4, 10.71, 0.95, 0.0762, 60, 12, 0.04, 40)


def with_(base, **sections) -> dict:
    d = copy.deepcopy(base)
    d.update(sections)
    return d


@pytest.mark.parametrize("neutral", ["coast", "brake"])
def test_brownouts_with_the_section_match_the_hybrid_scipy_model(neutral, both_paths):
    """Through the compiled loop (its events, compiled/hybrid_loop.c) and IDAS's interpreter
    (idas/events.py) alike."""
    mech = Mechanism.from_dict(with_(DRIVETRAIN, brownout={"neutral": neutral}))
    result = Simulator(mech).run()
    t_ref, ref = SCIPY.run(0.5, neutral=neutral)
    assert result.reached and result.time_to_target == pytest.approx(t_ref, abs=1e-6)
    assert len(result.brownouts) == len(ref) > 10  # it chatters: each re-enable browns out again
    for got, (start, end) in zip(result.brownouts, ref):
        assert got.start == pytest.approx(start, abs=1e-6)
        assert (got.end is None) == (end is None)
        if end is not None:
            assert got.end == pytest.approx(end, abs=1e-6)
        assert got.min_bus_voltage == pytest.approx(6.75, abs=1e-6)  # the bus goes off at the level


def test_coast_and_brake_give_their_own_answers():
    times = {n: Simulator(Mechanism.from_dict(with_(DRIVETRAIN, brownout={"neutral": n}))).run().time_to_target
             for n in ("coast", "brake")}
    assert times["brake"] - times["coast"] > 0.03  # braked, each off phase loses speed
    reference = {n: SCIPY.run(0.5, neutral=n)[0] for n in ("coast", "brake")}
    assert times == pytest.approx(reference, abs=1e-6)


def test_without_the_section_the_run_notes_where_the_bus_was_under_675(both_paths):
    """No limit, so the bus is lowest at stall: under 6.75 V from the start until the
    speed at which the bus crosses it (the scipy model's event)."""
    d = with_(DRIVETRAIN, controller={}, battery={"resistance": "0.03 ohm"}, target={"distance": "5 m"})
    result = Simulator(Mechanism.from_dict(d)).run()
    ref = Drivetrain(5330, 2.41, 131, 2.7, 4, 10.71, 0.95, 0.0762, 60, 12, 0.03, None)
    from scipy.integrate import solve_ivp

    def under(_t, s):
        return ref.enabled(s[1])[1] - 6.75
    under.terminal, under.direction = True, 1
    sol = solve_ivp(lambda _t, s: [s[1], ref.force(s[1], True, "coast") / ref.m], (0, 5), [0, 0],
                    events=[under], rtol=1e-12, atol=1e-14, method="DOP853")
    end = sol.t_events[0][0]
    assert result.reached and len(result.brownouts) == 1
    b = result.brownouts[0]
    assert b.start == 0.0 and b.end == pytest.approx(end, abs=1e-8)
    assert b.min_bus_voltage == pytest.approx(ref.enabled(0.0)[1], rel=1e-9)
    assert any("roboRIO 2 browns out" in n for n in result.notes)


def test_a_drive_that_browns_out_at_every_re_enable_from_rest_is_not_reached_quickly():
    d = with_(DRIVETRAIN, controller={}, battery={"resistance": "0.03 ohm"}, brownout={})
    sim = Simulator(Mechanism.from_dict(d))
    began = time.process_time()
    result = sim.run()
    spent = time.process_time() - began
    assert not result.reached and result.time_to_target is None
    assert "at every re-enable" in result.reason and "no progress" in result.reason
    assert len(result.brownouts) == 1 and result.brownouts[0].start == 0.0 and result.brownouts[0].end is None
    assert spent < 1.0


def test_a_battery_under_the_recovery_level_never_recovers_and_says_so(both_paths):
    """On a 7.2 V battery (0.01 ohm) the drive at rest browns out at once, and off, the bus is the
    EMF, under the 7.5 V recovery: the run ends there with that reason.  The lowest bus is the one
    at rest, each of the four controllers at its 40 A limit applying I*R_m (R_m = 12 V / 131 A) and
    drawing I*V_out/V_bus: V^2 - 7.2*V + 0.01*4*40*40*R_m = 0, its upper root."""
    d = with_(DRIVETRAIN, battery={"voltage": "7.2 V", "resistance": "0.01 ohm"}, brownout={})
    res = Simulator(Mechanism.from_dict(d)).run()
    assert not res.reached and res.reason == ("the outputs went off in a brownout at t = 0 s and the bus, 7.2 V with "
                                              "them off, never recovers above 7.5 V (brownout.recovery)")
    c = 0.01 * 4 * 40 * 40 * 12 / 131
    (b,) = res.brownouts
    assert (b.start, b.end) == (0.0, None)
    assert b.min_bus_voltage == pytest.approx((7.2 + math.sqrt(7.2 ** 2 - 4 * c)) / 2, rel=1e-9)


FILE = """name = "bad"
kind = "linear"
[motor]
name = "CIM"
[gearbox]
ratio = 10
[drive]
diameter = "6 in"
[load]
mass = "60 kg"
[target]
distance = "1 m"
[brownout]
"""


@pytest.mark.parametrize("section, words", [
    ('voltage = "7 V"\nrecovery = "6.5 V"', "brownout.recovery"),
    ('neutral = "float"', "brownout.neutral"),
])
def test_bad_brownout_values_are_one_line_and_exit_2(tmp_path, section, words):
    path = tmp_path / "bad.toml"
    path.write_text(FILE + section + "\n")
    done = subprocess.run([sys.executable, "-m", "everycalc.cli", "solve", str(path)], capture_output=True, text=True)
    assert done.returncode == 2 and words in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert "Traceback" not in done.stderr


def test_the_compiled_loop_and_idas_give_the_same_interval():
    d = with_(DRIVETRAIN, controller={}, battery={"resistance": "0.03 ohm"}, target={"distance": "5 m"})
    mech = Mechanism.from_dict(d)
    compiled, idas = Simulator(mech, compiled=True).run(), Simulator(mech, compiled=False).run()
    assert len(compiled.brownouts) == len(idas.brownouts) == 1
    assert compiled.brownouts[0].end == pytest.approx(idas.brownouts[0].end, abs=1e-9)


def test_several_targets_on_one_battery_note_the_intervals_of_one_on_twice_the_resistance():
    """Two Case B elevators on 0.09 ohm sag the bus as one does on 0.18 ohm: under 6.75 V at
    stall, above it 4.8 ms in; the several-target run's interval is the one-target run's."""
    from everycalc.simulate.several import SeveralSimulator
    from tests.robot_builder import case_b_elevators
    two = SeveralSimulator(case_b_elevators(2, 0.09)).run()
    alone = Simulator(case_b_elevators(1, 0.18), compiled=False, rtol=1e-10).run()
    assert len(alone.brownouts) == 1 and alone.brownouts[0].start == 0.0 and alone.brownouts[0].end > 0
    for tr in two.transients.values():
        assert len(tr.brownouts) == 1
        assert tr.brownouts[0].end == pytest.approx(alone.brownouts[0].end, abs=1e-9)
        assert tr.brownouts[0].min_bus_voltage == pytest.approx(alone.brownouts[0].min_bus_voltage, rel=1e-9)


GRAPH = {
    "name": "the drivetrain as a graph",
    "connections": [["battery.p", "controller.bus_p"], ["battery.n", "controller.bus_n", "ground.g"],
                    ["controller.out_p", "motor.p"], ["controller.out_n", "motor.n"],
                    ["motor.flange", "gearbox.flange_a"], ["gearbox.flange_b", "drive.flange_a"],
                    ["drive.flange_b", "load.flange"]],
    "components": {
        "battery": {"type": "Battery", "voltage": "12 V", "resistance": "0.04 ohm"},
        "ground": {"type": "Ground"},
        "controller": {"type": "CurrentLimitedController", "current_limit": "40 A", "count": 4},
        "motor": {"type": "DCMotor", "free_speed": "5330 rpm", "stall_torque": "2.41 N*m",
                  "stall_current": "131 A", "free_current": "2.7 A", "count": 4},
        "gearbox": {"type": "Gearbox", "ratio": 10.71, "efficiency": 0.95},
        "drive": {"type": "Wheel", "radius": "3 in"},
        "load": {"type": "Mass", "mass": "60 kg"},
    },
    "target": {"variable": "load.s", "value": "0.5 m"},
}


def test_a_graph_file_takes_the_brownout_table_as_a_template_does():
    graph = Simulator(Mechanism.from_dict(with_(GRAPH, brownout={"neutral": "brake"}))).run()
    t_ref, ref = SCIPY.run(0.5, neutral="brake")
    assert graph.reached and graph.time_to_target == pytest.approx(t_ref, abs=1e-6)
    nan = float("nan")
    assert len(graph.brownouts) == len(ref)
    assert [b.start for b in graph.brownouts] == pytest.approx([s for s, _ in ref], abs=1e-6)
    assert [nan if b.end is None else b.end for b in graph.brownouts] == pytest.approx(
        [nan if e is None else e for _, e in ref], abs=1e-6, nan_ok=True)
    with pytest.raises(Exception, match="brownout.recovery"):
        Mechanism.from_dict(with_(GRAPH, brownout={"voltage": "7 V", "recovery": "6 V"}))


def test_a_several_target_run_takes_brownout_as_a_one_target_run_does():
    """The several-target engine (simulate/several_hybrid.py) on this one-target file: the same
    events as the hybrid scipy model.  (It refused [brownout] before; several targets on one
    battery: tests/integration/test_several_hybrid.py.)"""
    from everycalc.simulate.several import SeveralSimulator
    run = SeveralSimulator(Mechanism.from_dict(with_(GRAPH, brownout={"neutral": "brake"}))).run()
    t_ref, ref = SCIPY.run(0.5, neutral="brake")
    (tr,) = run.transients.values()
    assert tr.reached and tr.time_to_target == pytest.approx(t_ref, abs=1e-6)
    assert len(tr.brownouts) == len(ref) == len(run.supplies["battery"].brownouts)
    assert [b.start for b in tr.brownouts] == pytest.approx([s for s, _ in ref], abs=1e-6)