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
tangents as IDAS does (automata.h hy_hidden: stretch.may_cross's ahead and behind)."""
from __future__ import annotations

import copy

import pytest

from everycalc.mechanism import Mechanism
from everycalc.simulate.transient import Simulator

from .brownout_scipy import Drivetrain
from .test_brownout import DRIVETRAIN, with_

DIP_R = 0.0329    # ohm: the limited branch's bus meets the free branch's at 6.736 V
SHALLOW_R = 0.03285   # ohm: a shallower dip, missed by the compiled loop's chord test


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
