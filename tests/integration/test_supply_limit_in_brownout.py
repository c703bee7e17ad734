"""CTRE's lower supply limit while a [brownout] has the outputs off (issue 17 items 1 and 3
together): a disabled controller draws no supply current, and its command (a neutral output)
would draw none, so the limit does not hold there; the timer "held without a break" breaks
and a lower limit in force gives way (mechanism/supply_limit.py).  Before, the timer ran on
through the brownout and the lower limit stayed, read from the duty times the bus the outputs
were not applying.

Two drivetrains on one battery (pair_hybrid_scipy.py), drive A behind CTRE's 12 A supply
limit per controller with a 6 A lower limit, drive B behind its 40 A stator limit alone: B's
current climbing with its speed takes the bus under 6.75 V while A's limit holds.  Against the
hand-written hybrid model, every switch in order and at its time, and both times to target.
The rule is written once, in the automata's indicators, which IDAS's interpreter (here: the
several-target run), the compiled loop and the FMU all evaluate (hybrid.indicator_function);
the last test reads those indicators with the outputs off."""
from __future__ import annotations

import numpy as np
import pytest

import everycalc
from everycalc.hybrid import indicator_function
from everycalc.mechanism import Mechanism
from everycalc.report import to_json
from everycalc.simulate.several import SeveralSimulator

from .drive_pairs import drives
from .pair_hybrid_scipy import Pair

pytestmark = pytest.mark.engine_free   # one engine: the one a run takes (the compiled loop, IDAS where it cannot finish)
R, UPPER, LOWER = 0.035, 12.0, 6.0


def pair(time: float, target: float) -> Mechanism:
    controllers = {k: {"type": "CurrentLimitedController", "current_limit": "40 A", "count": 4} for k in ("a", "b")}
    controllers["a"] |= {"type": "StatorSupplyLimitedController", "supply_current_limit": f"{UPPER} A",
                         "supply_current_lower_limit": f"{LOWER} A", "supply_current_lower_time": f"{time} s"}
    return drives("a supply-limited drive beside a stator-limited one", {"voltage": "12 V", "resistance": f"{R} ohm"},
                  controllers, target)


def compare(time, target):
    """The engine's switches and times against the hand model's; the hand model's switches."""
    mech = pair(time, target)
    res = everycalc.solve(mech)
    run = res.targets
    t_ref, ref = Pair(12.0, R, UPPER, LOWER, time).run(target=target)
    names = {"brownout": "brownout", "supply_limit": "supply"}
    last = max((r.transient for r in run.values()), key=lambda tr: tr.time_to_target)   # its switches: the whole run's
    # The gearboxes' direction of power switches too (a neutral output's drivetrain drives its
    # motors): the hand model has the law, not its switches, so they are not compared here.
    got = [(s.t, names[mech.automata[s.automaton].name], s.source, s.target) for s in last.switches
           if mech.automata[s.automaton].name in names]
    assert [g[1:] for g in got] == [r[1:] for r in ref]
    np.testing.assert_allclose([g[0] for g in got], [r[0] for r in ref], rtol=0, atol=1e-6)
    for name, t in zip(("a", "b"), t_ref):
        tr = run[name].transient
        assert tr.reached and tr.time_to_target == pytest.approx(t, abs=1e-6)
    return to_json(res)["targets"], ref


def test_a_brownout_breaks_the_timer_and_each_re_enable_starts_it_from_zero():
    """A's limit holds from rest; B browns the bus out at 33 ms, 17 ms short of the 50 ms the
    lower limit waits for: the hold is broken there, and at every re-enable it holds again
    from zero for 73 us until the next brownout; the lower limit never takes over (the timer
    running on through the brownouts had it in force from 50 ms)."""
    run, ref = compare(0.05, 0.02)
    offs = [t for t, what, _, to in ref if what == "brownout" and to == "off"]
    assert len(offs) == 6 and 0.03 < offs[0] < 0.05 < run["b"]["transient"]["time_to_target"]
    assert all(any(t == t_off and src == "holding" and to == "free" for t, _, src, to in ref) for t_off in offs)
    assert not any(to == "lower" for *_, to in ref)
    held = run["a"]["transient"]["supply_limit"]
    assert held["lower_limit_from"] is None and len(held["held"]) == len(offs)


def test_a_brownout_ends_the_lower_limit_in_force():
    """With a 20 ms timer the lower limit takes over at 20 ms, and B browns the bus out at 86 ms
    with it in force: the upper limit is in force again from there (a disabled controller's
    current is below any limit), so each re-enable, drawing A's upper limit, browns out at once,
    and both coast to their targets."""
    run, ref = compare(0.02, 0.05)
    (into,) = [t for t, _, _, to in ref if to == "lower"]
    (out_of,) = [t for t, _, src, _ in ref if src == "lower"]
    first_off = next(t for t, what, _, to in ref if what == "brownout" and to == "off")
    assert into == pytest.approx(0.02, abs=1e-12) and out_of == first_off
    held = run["a"]["transient"]["supply_limit"]
    assert held["lower_limit_from"] == pytest.approx(into, abs=1e-6)
    assert held["lower_limit_until"] == pytest.approx(out_of, abs=1e-6)


def test_the_indicators_every_engine_reads_see_no_supply_current_with_the_outputs_off():
    """hybrid.indicator_function (generated as C for the compiled loop and the FMU, evaluated by
    IDAS's interpreter): at speed, with A's command over its limit, the supply limit holds with
    the outputs on; with them off its "holds" is negative and "lets_go" and "under_lower" are
    the limits themselves, so the chain at the brownout goes back to "free"."""
    mech = pair(0.05, 0.02)
    dae = mech.dae
    fn, rows = indicator_function(dae, mech.automata)
    a = next(i for i, automaton in enumerate(mech.automata) if automaton.name == "supply_limit")
    ev = SeveralSimulator(mech).evs[0]   # z of the whole DAE
    x = np.array(dae.x0, dtype=float)
    x[dae.x_names.index("a_chassis.v")] = x[dae.x_names.index("b_chassis.v")] = 0.5
    values = {}
    for enabled in (1.0, 0.0):
        p = dae.parameters()
        for c in ("a", "b"):
            p[dae.p_names.index(f"{c}_controller.enabled")] = enabled
        g = np.array(fn(x, ev.z_continued(x, p), p)).ravel()
        values[enabled] = {name: g[r] for r, (i, name) in enumerate(rows) if i == a}
    assert values[1.0]["holds"] > 0
    assert values[0.0]["holds"] == pytest.approx(-4 * UPPER, abs=1e-9)
    assert values[0.0]["lets_go"] == pytest.approx(4 * UPPER, abs=1e-9)
    assert values[0.0]["under_lower"] == pytest.approx(4 * LOWER, abs=1e-9)


def test_a_plain_supply_limit_is_not_held_while_the_outputs_are_off(monkeypatch):
    """Without a lower limit the held intervals are read on the samples with the outputs on
    (report_supply.py); where a [brownout] had them off, the controller drew nothing and the
    limit did not hold.  test_fmu_events.py's drivetrain with its 30 A limit alone on 0.08 ohm:
    off from t = 0 to the end (each re-enable browns out at once), no supply current, nothing
    held (the reading with the outputs on had it held from 0 to the first re-enable)."""
    from .test_fmu_events import DRIVETRAIN
    monkeypatch.setenv("EVERYCALC_NATIVE", "0")   # IDAS: no compiled loop built for this one
    spec = dict(DRIVETRAIN, controller={"supply_current_limit": "30 A"}, battery={"resistance": "0.08 ohm"})
    res = everycalc.solve(Mechanism.from_dict(spec))
    (b,) = res.transient.brownouts
    assert not res.transient.reached and b.start == 0.0 and b.end is None
    assert np.max(np.abs(np.asarray(res.transient.traces["supply_current"])[1:])) < 1e-12
    assert to_json(res)["transient"]["supply_limit"]["held"] == []
