"""idas/events.py as a general interpreter of hybrid.py's automata: two automata side by
side on a drivetrain, one switching the duty on a dwell (a time event) and back on a
speed guard (a state event, or at once where the guard is positive already: a chain),
the other the battery's EMF on a position guard; against the same rule written out by
hand in scipy (solve_ivp with event functions, restarted at each event) on
brownout_scipy.py's independent drivetrain physics."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from everycalc.hybrid import Automaton, Transition
from everycalc.mechanism import Mechanism
from everycalc.simulate.transient import Simulator

from .brownout_scipy import Drivetrain

DRIVETRAIN = {
    "name": "drivetrain with modes", "kind": "linear",
    "motor": {"free_speed": "5330 rpm", "stall_torque": "2.41 N*m", "stall_current": "131 A",
              "free_current": "2.7 A", "count": 4},
    "gearbox": {"ratio": 10.71, "efficiency": 0.95},
    "drive": {"diameter": "6 in"}, "load": {"mass": "60 kg"},
    "battery": {"resistance": "0.04 ohm"},
    "target": {"distance": "4 m"},
}
FULL, EASED, DWELL, FAST = 1.0, 0.8, 0.15, 2.5     # duty modes, s in "full", m/s
FRESH, SAGGED, FAR = 12.0, 11.5, 0.4               # V, the EMF's modes, m


def automata():
    duty = Automaton("duty", ("controller.duty",), {"full": (FULL,), "eased": (EASED,)}, "full",
                     (Transition("full", "eased", None, DWELL), Transition("eased", "full", "fast")),
                     {"fast": lambda dae: dae.expr("load.v") - FAST}, report=("eased",))
    emf = Automaton("emf", ("battery.voltage",), {"fresh": (FRESH,), "sagged": (SAGGED,)}, "fresh",
                    (Transition("fresh", "sagged", "far"),), {"far": lambda dae: dae.expr("load.s") - FAR})
    return duty, emf


def scipy_run(target=4.0):
    """The same automata by hand: (time to target, [(t, automaton, source, target), ...])."""
    tol = dict(rtol=1e-12, atol=1e-14, method="DOP853")
    t, y, duty, since, emf, switches = 0.0, np.zeros(2), "full", 0.0, "fresh", []
    located = None   # the transition whose crossing was just located: it fires (its sign is rounding's)
    while True:
        while True:   # the chain at t: the first automaton with a transition that may fire, in order
            if duty == "full" and t >= since + DWELL:
                switches.append((t, 0, "full", "eased")); duty, since = "eased", t
            elif duty == "eased" and (located == "fast" or y[1] - FAST > 0):
                switches.append((t, 0, "eased", "full")); duty, since = "full", t
            elif emf == "fresh" and (located == "far" or y[0] - FAR > 0):
                switches.append((t, 1, "fresh", "sagged")); emf = "sagged"
            else:
                break
            located = None
        model = Drivetrain(5330, 2.41, 131, 2.7, 4, 10.71, 0.95, 0.0762, 60, FRESH if emf == "fresh" else SAGGED,
                           0.04, None, duty=FULL if duty == "full" else EASED)
        events, names = [lambda _t, s: s[0] - target], [None]
        if duty == "eased":
            events.append(lambda _t, s: s[1] - FAST), names.append("fast")
        if emf == "fresh":
            events.append(lambda _t, s: s[0] - FAR), names.append("far")
        for e in events:
            e.terminal, e.direction = True, 1
        end = since + DWELL if duty == "full" else 30.0
        sol = solve_ivp(lambda _t, s: [s[1], model.force(s[1], True, "coast") / model.m], (t, end), y,
                        events=events, **tol)
        if sol.t_events[0].size:
            return float(sol.t_events[0][0]), switches
        hits = [(te[0], ye[0], n) for te, ye, n in zip(sol.t_events[1:], sol.y_events[1:], names[1:]) if te.size]
        if hits:
            t, y, located = min(hits, key=lambda h: h[0])
            t = float(t)
        else:
            t, y = end, sol.y[:, -1]


@pytest.fixture(scope="module")
def runs():
    mech = Mechanism.from_dict(copy.deepcopy(DRIVETRAIN))
    mech.automata = automata()
    return Simulator(mech).run(), scipy_run()


def test_two_automata_switch_where_the_hand_written_model_does(runs):
    result, (t_ref, ref) = runs
    assert result.reached and result.time_to_target == pytest.approx(t_ref, abs=1e-6)
    got = [(s.t, s.automaton, s.source, s.target) for s in result.switches]
    assert [g[1:] for g in got] == [r[1:] for r in ref]
    assert [g[0] for g in got] == pytest.approx([r[0] for r in ref], abs=1e-6)
    # Every kind of event is in the run: time events, state events, a chain at one instant
    # (eased with the speed already past FAST: back to full at once) and the other automaton.
    assert {g[1] for g in got} == {0, 1} and any(a[0] == b[0] for a, b in zip(got, got[1:]))


def test_the_samples_carry_their_modes_outputs(runs):
    """At a switch the sample is repeated at its time, before and after: a jump in the
    motor current where the duty changes, none in the speed."""
    result, _ = runs
    t, i, v = (result.traces[k] for k in ("time", "motor_current", "speed"))
    first = next(s for s in result.switches if s.automaton == 0)
    at = np.flatnonzero(t == first.t)
    assert len(at) == 2 and v[at[0]] == v[at[1]] and i[at[1]] < i[at[0]] - 1.0
