"""Events in the compiled loop (issue 17, performance): the [brownout] runs of test_brownout.py's
drivetrain through compiled/hybrid_loop.c (fmu/src/automata.h's rule), against the independent
hybrid scipy model there (brownout_scipy.py: solve_ivp with event functions, restarted at each
event), and a rule that is not a brownout's through the same C."""
from __future__ import annotations

import time

import numpy as np
import pytest

from everycalc.hybrid import Automaton, Transition
from everycalc.mechanism import Mechanism
from everycalc.simulate.transient import Simulator

from .brownout_scipy import Drivetrain
from .test_brownout import DRIVETRAIN, GRAPH, SCIPY, with_


def compiled_run(d: dict):
    sim = Simulator(Mechanism.from_dict(d), compiled=True)
    result = sim.run()
    assert sim.compiled_last, "the run went to IDAS, not the compiled loop"
    return result


@pytest.mark.parametrize("neutral", ["coast", "brake"])
def test_the_compiled_loops_brownouts_match_the_hybrid_scipy_model(neutral):
    result = compiled_run(with_(DRIVETRAIN, brownout={"neutral": neutral}))
    t_ref, ref = SCIPY.run(0.5, neutral=neutral)
    assert result.reached and result.time_to_target == pytest.approx(t_ref, abs=1e-6)
    assert len(result.brownouts) == len(ref) > 10
    assert [b.start for b in result.brownouts] == pytest.approx([s for s, _ in ref], abs=1e-6)
    assert [b.end for b in result.brownouts] == pytest.approx([e for _, e in ref], abs=1e-6)
    # off the moment the bus reaches the level: the lowest bus of each is the level
    assert [b.min_bus_voltage for b in result.brownouts] == pytest.approx([6.75] * len(ref), abs=1e-6)
    assert any("brownout" in n for n in result.notes)


def test_coast_and_brake_give_their_own_answers_in_the_compiled_loop():
    times = {n: compiled_run(with_(DRIVETRAIN, brownout={"neutral": n})).time_to_target for n in ("coast", "brake")}
    assert times["brake"] - times["coast"] > 0.03
    assert times == pytest.approx({n: SCIPY.run(0.5, neutral=n)[0] for n in ("coast", "brake")}, abs=1e-6)


def test_the_compiled_loop_and_idas_agree_on_the_brownouts():
    mech = Mechanism.from_dict(with_(DRIVETRAIN, brownout={"neutral": "brake"}))
    compiled, idas = Simulator(mech, compiled=True).run(), Simulator(mech, compiled=False).run()
    assert len(compiled.brownouts) == len(idas.brownouts)
    assert [b.start for b in compiled.brownouts] == pytest.approx([b.start for b in idas.brownouts], abs=1e-6)
    assert compiled.time_to_target == pytest.approx(idas.time_to_target, abs=1e-6)


def test_a_graph_files_brownout_runs_in_the_compiled_loop():
    result = compiled_run(with_(GRAPH, brownout={"neutral": "brake"}))
    t_ref, ref = SCIPY.run(0.5, neutral="brake")
    assert result.time_to_target == pytest.approx(t_ref, abs=1e-6) and len(result.brownouts) == len(ref)


def test_browning_out_at_every_re_enable_from_rest_is_not_reached_in_the_compiled_loop():
    d = with_(DRIVETRAIN, controller={}, battery={"resistance": "0.03 ohm"}, brownout={})
    sim = Simulator(Mechanism.from_dict(d), compiled=True)
    sim.run()  # the library built
    began = time.process_time()
    result = sim.run()
    assert time.process_time() - began < 1.0 and sim.compiled_last
    assert not result.reached and result.time_to_target is None
    assert "at every re-enable" in result.reason and "no progress" in result.reason
    assert len(result.brownouts) == 1 and result.brownouts[0].start == 0.0 and result.brownouts[0].end is None
    # re-enabled at rest, the bus is the stall's: E / (1 + R n Is / Vn), under the level
    stall_bus = 12 / (1 + 0.03 * 4 * 131 / 12)
    assert result.brownouts[0].min_bus_voltage == pytest.approx(stall_bus, rel=1e-9)


def test_a_rule_of_dwells_alone_runs_through_the_same_c():
    """Not a brownout's rule: an automaton of the controllers' ``enabled`` with no guard, on for
    0.1 s and off for 0.05 s in turn (time events only), and a second automaton that never
    fires beside it.  The scipy model runs the same phases: on at full duty, off coasting."""
    # [brownout] gives the controllers their ``enabled`` mode; its automaton is replaced by these
    mech = Mechanism.from_dict(with_(DRIVETRAIN, battery={"resistance": "0 ohm"}, controller={}, brownout={}))
    names = tuple(f"{c.component}.enabled" for c in mech.roles.controllers)
    pulse = Automaton("pulse", names, {"on": (1.0,) * len(names), "off": (0.0,) * len(names)}, "on",
                      (Transition("on", "off", None, 0.1), Transition("off", "on", None, 0.05)), report=("off",))
    bus = mech.roles.supplies[0].bus
    idle = Automaton("idle", (), {"only": (), "never": ()}, "only",
                     (Transition("only", "never", "negative_bus"),),
                     {"negative_bus": lambda dae: -dae.expr(bus)})
    mech.automata = (pulse, idle)
    sim = Simulator(mech, compiled=True)
    result = sim.run()
    assert sim.compiled_last and result.reached
    ref = Drivetrain(5330, 2.41, 131, 2.7, 4, 10.71, 0.95, 0.0762, 60, 12, 0.0, None)
    from scipy.integrate import solve_ivp
    t, y, on, offs = 0.0, np.zeros(2), True, []

    def reached(_t, s):
        return s[0] - 0.5
    reached.terminal, reached.direction = True, 1
    while True:
        span = 0.1 if on else 0.05
        sol = solve_ivp(lambda _t, s, on_=on: [s[1], ref.force(s[1], on_, "coast") / ref.m], (t, t + span), y,
                        events=[reached], rtol=1e-12, atol=1e-14, method="DOP853")
        if sol.t_events[0].size:
            t_ref = sol.t_events[0][0]
            break
        t, y, on = t + span, sol.y[:, -1], not on
        if not on:
            offs.append(t)
    assert result.time_to_target == pytest.approx(t_ref, abs=1e-8)
    assert len(offs) >= 2  # the target comes after two pulses at least
