"""A guard that passes zero and back between two output samples (issue 17: events with exact
locations on every engine).  A drivetrain behind a 40 A stator limit, whose bus is lowest at
the corner where the limit lets go, on a battery whose resistance puts that corner 14 mV under
6.75 V: the bus is under the level for a moment no sample of IDAS's windows showed (their
lowest 6.835 V), and the one-target interpreter of the automata (idas/events.py) ran through
it, no brownout at all, to 0.5 m in 0.405 s where the written rule gives 20 brownouts and
0.562 s.  It now looks between samples as the several-target runner does (one implementation,
idas/stretch.hidden).  Against brownout_scipy's hybrid model, whose re-enables each brown out
again at that corner: the same brownouts and time.  (The compiled loop found them already.)

At 0.03285 ohm and to 2 m the dip is mV deep: the compiled loop, which looked inside a step only
where the chord of the step before ran past zero, stepped over it after 16 brownouts and reached
2 m in 1.1436 s where the rule gives 91 brownouts and 2.0048 s.  It now tests each step's ends'
tangents as IDAS does (automata.h hy_hidden: stretch.may_cross's ahead and behind).

The robot of models/robot.toml (several targets, several_hybrid.py) with a slip latch on its drive:
IDAS's windows looked between samples only where no sample showed a guard positive, and the
latch's grip showed positive 0.17-0.2 s into the window, so a guard crossing and coming back
before it was stepped over though the tangent test ("ahead") flagged it: on 0.028 ohm the bus
dipping under 6.75 V 2.6 ms after each re-enable (1 brownout, where the compiled loop had 53),
and with the elevator's lower supply limit, the limit reaching its hold 0.7 ms in (no switch:
the elevator's time 5.5e-4 s off the hand model's).  Now it looks before the first positive sample
too.  Against scipy: the hand model's equations replayed from the engine's own state at a
re-enable (robot_hybrid_scipy.py; its whole run is no reference at 0.028 ohm, where it lets
the latch slip at t = 0 before the brownout that EveryCalc's chain puts first), and the hand
model's whole run with the lower limit."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from everycalc.mechanism import Mechanism
from everycalc.report import to_json
from everycalc.simulate.transient import Simulator
from tests.conftest import compiler_found
from tests.robot_builder import ROBOT

from .brownout_scipy import Drivetrain
from .robot_hybrid_scipy import TOL, RobotModes
from .test_brownout import DRIVETRAIN, with_
from .test_several_hybrid import LATCH, LOWER, robot_file, solved

DIP_R = 0.0329    # ohm: the limited branch's bus meets the free branch's at 6.736 V
SHALLOW_R = 0.03285   # ohm: a shallower dip, missed by the compiled loop's chord test
LATCH_R = 0.028   # ohm: the robot with its slip latch browns out again at each re-enable, 2.6 ms on
LEVEL, OFF_TIME = 6.75, 0.02   # [brownout]'s defaults: V, s


def _matches_the_hybrid_scipy_model(result, t_ref, ref):
    assert len(result.brownouts) == len(ref)
    for got, (start, end) in zip(result.brownouts, ref):
        assert got.start == pytest.approx(start, abs=1e-6)
        assert (got.end is None) == (end is None)
        if end is not None:
            assert got.end == pytest.approx(end, abs=1e-6)
    assert result.reached and result.time_to_target == pytest.approx(t_ref, abs=1e-6)


def test_the_corner_s_brief_dip_under_the_level_is_found_between_samples(both_paths):
    sim = Simulator(Mechanism.from_dict(with_(DRIVETRAIN, brownout={"neutral": "coast"})))   # test_brownout's build
    result = sim.run(sim.mech.dae.parameters(**{"battery.resistance": DIP_R}))
    ref_model = Drivetrain(5330, 2.41, 131, 2.7, 4, 10.71, 0.95, 0.0762, 60, 12, DIP_R, 40)   # test_brownout's SCIPY
    t_ref, ref = ref_model.run(0.5)
    lowest = min(ref_model.enabled(v / 1000)[1] for v in range(0, 1500))
    assert 6.73 < lowest < 6.74   # the dip: under the level by 10-20 mV, at the corner only
    assert len(ref) > 10
    _matches_the_hybrid_scipy_model(result, t_ref, ref)


def test_a_dip_too_shallow_for_the_chord_is_found_by_the_tangents(both_paths):
    d = copy.deepcopy(with_(DRIVETRAIN, brownout={"neutral": "coast"}))   # the same library as above
    d["target"] = {"distance": "2 m"}
    sim = Simulator(Mechanism.from_dict(d))
    result = sim.run(sim.mech.dae.parameters(**{"battery.resistance": SHALLOW_R}))
    assert sim.compiled_last == (both_paths == "compiled")
    t_ref, ref = Drivetrain(5330, 2.41, 131, 2.7, 4, 10.71, 0.95, 0.0762, 60, 12, SHALLOW_R, 40).run(2.0)
    assert len(ref) == 91
    _matches_the_hybrid_scipy_model(result, t_ref, ref)


def _latched_robot() -> Mechanism:
    """tools/sanitize.py's robot_modes on 0.028 ohm, less the elevator's supply limits (out of
    reach there): the build test_several_hybrid's latch with [brownout] has (the same library)."""
    return robot_file(LATCH_R, brownout=True, latch=LATCH)


@pytest.fixture(scope="module")
def loop_run():
    """The compiled loop's run of the latched robot (IDAS's is checked against it); None without a compiler."""
    if not compiler_found():
        return None
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EVERYCALC_NATIVE", "1")
        return solved(_latched_robot(), "compiled")


@pytest.fixture(scope="module")
def latched_run(both_paths, loop_run):
    return loop_run if both_paths == "compiled" else solved(_latched_robot(), both_paths)


class Replay:
    """The hand model's equations (robot_hybrid_scipy.RobotModes, coast) from an engine's state at
    a re-enable, outputs on: the first time the bus falls under the level, or the targets' times."""

    def __init__(self, res):
        self.res = res
        self.hand = RobotModes(ROBOT | {"resistance": LATCH_R, "brownout": (LEVEL, 7.5, OFF_TIME),
                                        "drive": dict(ROBOT["drive"], latch=LATCH)})

    def state_at(self, t) -> np.ndarray:
        out = []
        for name in ("drive", "elevator"):
            tr = self.res.targets[name].transient.traces
            k = np.flatnonzero(tr["time"] == t)[-1]   # a re-enable is a time event: a sample at it
            out += [tr["position"][k], tr["speed"][k]]
        return np.array(out)

    def slips(self, x) -> bool:
        """The latch's rule at a re-enable: it slips where the drive's torque at the ground speed,
        at the bus with it gripping, exceeds mu_s*N*r."""
        hand, d = self.hand, self.hand.f["drive"]
        torque = d["ratio"] * d["efficiency"] * d["count"] * hand._motor(
            hand.bus(x, (True, False, None)), d["ratio"] * x[1] / d["radius"])[0]
        return torque > LATCH[0] * d["normal_force"] * d["radius"]

    def __call__(self, t, until, targets=False):
        x = self.state_at(t)
        modes = (True, self.slips(x), None)
        under = lambda _t, s: self.hand.bus(s, modes) - LEVEL
        under.terminal, under.direction = True, -1
        events = [under]
        for k, goal in enumerate((ROBOT["drive"]["target"], ROBOT["elevator"]["target"]) if targets else ()):
            events.append(lambda _t, s, k=k, goal=goal: s[2 * k] - goal)
            events[-1].direction = 1
        self.hand.V = self.hand.E
        sol = solve_ivp(self.hand.rhs(modes), (t, until), x, events=events, **TOL)
        return modes[1], [te[0] if te.size else None for te in sol.t_events]


def test_the_robot_s_dip_after_each_re_enable_is_found_before_the_latch_s_grip(latched_run, loop_run):
    """Each re-enable, the bus dips under 6.75 V again 2.6 ms later (the elevator at its stator
    limit, its supply current rising with its speed), all inside the first interval of IDAS's
    window (12.8 ms), whose first positive sample is the latch's grip; through IDAS it had 1
    brownout and the targets at 1.571 s and 1.093 s.  The first dip where the hand model's
    equations put it from the engine's own state at the re-enable, every brownout off for whole
    off_times (the bus with the outputs off is the EMF, above recovery), and from the last re-enable,
    gripping, no dip and the targets where the replay reaches them; IDAS's run is the compiled
    loop's (which the replays check on its own path) within 1e-6."""
    res, replay = latched_run, Replay(latched_run)
    brownouts = res.supplies["battery"].brownouts
    slip_starts = [s for s, _ in res.targets["drive"].transient.slip]
    assert len(brownouts) > 40 and brownouts[0].start == 0.0
    # Off for whole off_times: the bus with the outputs off is the EMF, above recovery (a re-enable
    # straight under the level stays off: one interval).
    spans = [(b.end - b.start) / OFF_TIME for b in brownouts]
    np.testing.assert_allclose(spans, np.round(spans), rtol=0, atol=1e-9)
    slipping, (dip,) = replay(brownouts[0].end, brownouts[0].end + 0.01)
    assert slipping and brownouts[0].end in slip_starts   # the latch slips again as the outputs come on
    assert dip - brownouts[0].end == pytest.approx(2.64e-3, abs=1e-5)
    assert brownouts[1].start == pytest.approx(dip, abs=1e-9)
    slipping, (dip, *times) = replay(brownouts[-1].end, 4.0, targets=True)
    assert not slipping and brownouts[-1].end not in slip_starts and dip is None
    for name, t_ref in zip(("drive", "elevator"), times):
        tr = res.targets[name].transient
        assert tr.reached and tr.time_to_target == pytest.approx(t_ref, abs=1e-6)
    if loop_run is None:
        return
    loop = loop_run.supplies["battery"].brownouts
    assert len(brownouts) == len(loop)
    np.testing.assert_allclose([[b.start, b.end] for b in brownouts], [[b.start, b.end] for b in loop],
                               rtol=0, atol=1e-6)
    for name in ("drive", "elevator"):
        assert res.targets[name].transient.time_to_target == pytest.approx(
            loop_run.targets[name].transient.time_to_target, abs=1e-6)


@pytest.fixture(scope="module")
def lower_behind_latch_reference():
    """The hand model of robot_modes at the file's values: (each target's time, the switches)."""
    return RobotModes(ROBOT | {"brownout": (LEVEL, 7.5, OFF_TIME), "drive": dict(ROBOT["drive"], latch=LATCH),
                               "elevator": dict(ROBOT["elevator"], supply=LOWER)}).run()


def test_the_lower_limit_behind_the_slipping_latch_switches_where_the_hand_model_says(both_paths,
                                                                                     lower_behind_latch_reference):
    """tools/sanitize.py's robot_modes at the file's values: the elevator's supply limit holds
    0.72 ms in, inside the first interval of IDAS's window, whose first positive sample is the
    latch's grip 0.2 s in; through IDAS it had no supply-limit switch, the elevator's time
    5.5e-4 s off the hand model's (which the compiled loop had within 4e-11 s)."""
    res = solved(robot_file(brownout=True, latch=LATCH, lower=LOWER), both_paths)
    times, switches = lower_behind_latch_reference
    ref = {(src, to): t for t, what, src, to in switches if what == "supply"}
    assert set(ref) == {("free", "holding"), ("holding", "lower"), ("lower", "free")}
    assert ref["free", "holding"] < 1e-3
    held = to_json(res)["targets"]["elevator"]["transient"]["supply_limit"]
    assert held["lower_limit_from"] == pytest.approx(ref["holding", "lower"], abs=1e-6)
    assert held["lower_limit_until"] == pytest.approx(ref["lower", "free"], abs=1e-6)
    np.testing.assert_allclose(held["held"], [[ref["free", "holding"], ref["lower", "free"]]], rtol=0, atol=1e-6)
    grips = [t for t, what, _, to in switches if what == "slip" and to == "grip"]
    assert res.targets["drive"].transient.slip == [[0.0, pytest.approx(grips[0], abs=1e-6)]] and len(grips) == 1
    assert res.supplies["battery"].brownouts == [] and not any(what == "brownout" for _, what, *_ in switches)
    for name, t_ref in zip(("drive", "elevator"), times):
        assert res.targets[name].transient.time_to_target == pytest.approx(t_ref, abs=1e-6)
