"""The public API reads as one (docs/architecture.md, "The public API"): every study takes
overrides by name after what it asks, checked as a mechanism file's values are (the same
sentence on a value out of range as the file with that value gets), no Evaluator in a public
signature, and a study that cannot answer returns its result with ``reached`` False and a
reason, where only bad input raises."""
from __future__ import annotations

import copy
import inspect
import tomllib
from pathlib import Path

import numpy as np
import pytest

import everycalc
from everycalc.errors import EveryCalcError
from everycalc.simulate import Evaluator

ROOT = Path(__file__).resolve().parents[2]
CASE_B = ROOT / "models" / "case_b_elevator.toml"
STUDIES = ["solve", "steady_state", "time_to_target", "sweep", "optimize", "min_time", "sensitivities", "linearize",
           "feedforward"]


def _file_sentence(section: str, key: str, value: float) -> str:
    """What loading Case B's file with ``section.key = value`` (SI, as code-built files
    write it) says."""
    data = tomllib.loads(CASE_B.read_text())
    data = copy.deepcopy(data)
    data.setdefault(section, {})[key] = value
    with pytest.raises(EveryCalcError) as e:
        everycalc.Mechanism.from_dict(data, si=True).dae.parameters()
    return str(e.value)


def _calls(mech):
    """Each study called with nothing but its overrides beyond what it must be told."""
    axis = [everycalc.Axis("gearbox.ratio", np.array([80.0, 100.0]))]
    return {"solve": lambda **o: everycalc.solve(mech, **o),
            "steady_state": lambda **o: everycalc.steady_state(mech, **o),
            "time_to_target": lambda **o: everycalc.time_to_target(mech, **o),
            "sweep": lambda **o: everycalc.sweep(mech, axis, **o),
            "optimize": lambda **o: everycalc.optimize(mech, ["gearbox.ratio"], **o),
            "min_time": lambda **o: everycalc.min_time(mech, **o),
            "sensitivities": lambda **o: everycalc.sensitivities(mech, **o),
            "linearize": lambda **o: everycalc.linearize(mech, **o),
            "feedforward": lambda **o: everycalc.feedforward(mech, **o)}


def test_every_study_takes_overrides_and_no_evaluator():
    for name in STUDIES:
        sig = inspect.signature(getattr(everycalc, name))
        params = list(sig.parameters.values())
        assert params[0].name == "mech", name
        assert params[-1].kind is inspect.Parameter.VAR_KEYWORD, f"{name} takes no **overrides"
        for p in params:
            assert p.annotation not in (Evaluator, "Evaluator", "Evaluator | None") or p.name.startswith("_"), (
                f"{name} has an Evaluator in its public signature ({p.name})")


@pytest.mark.parametrize("section, key, value", [("load", "mass", 0.0), ("gearbox", "efficiency", 1.5),
                                                 ("drive", "diameter", -0.0508), ("motor", "count", 2.5),
                                                 ("battery", "voltage", 1e6)])
def test_an_override_out_of_range_is_refused_with_the_files_sentence(section, key, value):
    """min_time and the sensitivity study skipped these checks; now every study refuses, in
    the words of the file, before any work."""
    sentence = _file_sentence(section, key, value)
    mech = everycalc.load(CASE_B)
    for name, call in _calls(mech).items():
        with pytest.raises(EveryCalcError) as e:
            call(**{f"{section}.{key}": value})
        assert str(e.value) == sentence, name


def test_a_vector_given_whole_is_checked_too():
    mech = everycalc.load(CASE_B)
    p = mech.dae.parameters()
    p[mech.dae.p_names.index("load.mass")] = 0.0
    for study in (everycalc.min_time, everycalc.sensitivities, everycalc.steady_state, everycalc.feedforward):
        with pytest.raises(EveryCalcError, match="load.mass must be in"):
            study(mech, p=p)
    with pytest.raises(EveryCalcError, match="not both"):
        everycalc.sensitivities(mech, p=mech.dae.parameters(), **{"load.mass": 70.0})


def test_a_sweeps_values_and_an_optimisers_bounds_are_checked_as_in_a_file():
    mech = everycalc.load(CASE_B)
    with pytest.raises(EveryCalcError) as e:
        everycalc.sweep(mech, [everycalc.Axis("gearbox.efficiency", np.array([0.5, 1.5]))])
    assert str(e.value) == _file_sentence("gearbox", "efficiency", 1.5)
    with pytest.raises(EveryCalcError) as e:
        everycalc.optimize(mech, ["gearbox.efficiency"], {"gearbox.efficiency": (0.5, 1.5)})
    assert str(e.value) == _file_sentence("gearbox", "efficiency", 1.5)


def test_a_sweep_checks_its_grid_with_the_overrides_in_place():
    """The free current must stay below the stall current: a grid's corner with an override
    breaks it here (53 A stall for the BAG, lowered to 10 A)."""
    mech = everycalc.load(CASE_B)
    axis = [everycalc.Axis("motor.free_current", np.array([1.0, 5.0, 20.0]))]
    with pytest.raises(EveryCalcError, match="motor.free_current must be less than motor.stall_current, got 20 and 10"):
        everycalc.sweep(mech, axis, **{"motor.stall_current": 10.0})
    with pytest.raises(EveryCalcError, match="set by an axis"):
        everycalc.sweep(mech, axis, **{"motor.free_current": 2.0})


def test_an_override_moves_each_study_as_the_file_would():
    """An override by name is the same as a file with that value: the studies' figures at
    battery.voltage = 11 V equal those of the file written with 11 V."""
    data = tomllib.loads(CASE_B.read_text())
    data["battery"] = {"voltage": "11 V"}
    written, mech = everycalc.Mechanism.from_dict(data), everycalc.load(CASE_B)
    over = {"battery.voltage": 11.0}
    assert everycalc.steady_state(mech, **over) == everycalc.steady_state(written)
    assert everycalc.solve(mech, **over).transient.time_to_target == everycalc.solve(written).transient.time_to_target
    assert everycalc.sensitivities(mech, **over).d_time_to_target == everycalc.sensitivities(written).d_time_to_target
    assert everycalc.feedforward(mech, **over) == everycalc.feedforward(written)
    a, b = everycalc.linearize(mech, **over), everycalc.linearize(written)
    assert [m.at for m in a] == [m.at for m in b] and all(np.array_equal(x.A, y.A) for x, y in zip(a, b))
    axis = [everycalc.Axis("gearbox.ratio", np.array([80.0, 100.0]))]
    assert np.array_equal(everycalc.sweep(mech, axis, **over).figures["time_to_target"],
                          everycalc.sweep(written, axis).figures["time_to_target"])
    # The hand figure: the loaded speed v = w_free*r/G*(V/12)*(1 - F/F_stall(V)), F_stall = F_stall(12 V)*V/12,
    # with no resistance or limit in Case B; 685 N of load (154 lbf), a stall of 1354.33 N at 12 V.
    ss12, ss11 = everycalc.steady_state(mech), everycalc.steady_state(mech, **over)
    force = 154 * 4.4482216152605
    expected = ss12.free_speed * 11 / 12 * (1 - force / (ss12.stall_load * 11 / 12))
    assert ss11.loaded_speed == pytest.approx(expected, rel=1e-9)


def test_a_study_that_cannot_answer_returns_reached_false_and_why():
    """A load above stall (2000 N against 1354 N): nothing reaches the target, nothing raises."""
    mech = everycalc.load(CASE_B)
    over = {"load.force": 2000.0}
    run = everycalc.solve(mech, **over).transient
    assert not run.reached and run.time_to_target is None and "cannot start" in run.reason
    mt = everycalc.min_time(mech, **over)
    assert not mt.reached and mt.min_time is None and run.reason in mt.reason
    assert mt.as_dict()["reached"] is False and mt.as_dict()["reason"] == mt.reason
    s = everycalc.sensitivities(mech, **over)
    assert not s.reached and s.reason == run.reason and s.d_time_to_target is None
    assert not any(run.reason in n for n in s.notes)  # the failure is the reason, not a note
    o = everycalc.optimize(mech, ["gearbox.ratio"], {"gearbox.ratio": (90.0, 110.0)}, **over)
    assert not o.reached and o.time_to_target is None and "cannot start" in o.reason
    r = everycalc.sweep(mech, [everycalc.Axis("gearbox.ratio", np.array([90.0, 110.0]))], **over)
    assert not r.reached.any() and r.best is None and all("cannot start" in x for x in r.reasons)


def test_bad_input_to_a_study_raises():
    speed_target = tomllib.loads(CASE_B.read_text())
    speed_target["target"] = {"speed": "0.1 m/s"}
    with pytest.raises(EveryCalcError, match="rest to rest at a position"):
        everycalc.min_time(everycalc.Mechanism.from_dict(speed_target))
    with pytest.raises(EveryCalcError, match="not a parameter"):
        everycalc.sensitivities(everycalc.load(CASE_B), **{"gearbox.ration": 100.0})
