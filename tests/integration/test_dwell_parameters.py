"""A dwell that is a parameter (hybrid.Transition.dwell_parameter) moves with the run's value:
CTRE's supply_current_lower_time and [brownout] off_time, set by an override, a sweep's axis
or an FMU's start value, against the hand-written hybrid scipy models of their own tests
(test_supply_lower_limit.hand_run, brownout_scipy.Drivetrain) run with the new value, on
both engines; a study's value the file's rule reads otherwise is refused in one line."""
from __future__ import annotations

import copy
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

import everycalc
import everycalc.report
from everycalc.errors import EveryCalcError
from everycalc.mechanism import Mechanism

from .test_brownout import DRIVETRAIN, SCIPY, with_
from .test_supply_lower_limit import GRAPH, hand_run, lower_elevator

LOWER_TIME = "controller.supply_current_lower_time"
OTHER = 0.05        # s: the file's is 0.1; the lower limit takes over 0.05 s sooner
OFF = 0.035         # s: the file's (the default) is 0.02


@pytest.fixture(scope="module")
def elevator():
    return Mechanism.from_dict(lower_elevator(), si=True)


@pytest.fixture(scope="module")
def reference():
    """hand_run at the overridden lower time: (time to target, held, lower from, lower until)."""
    return hand_run(time=OTHER)


def test_an_override_of_the_lower_time_moves_its_switches(elevator, reference, both_paths):
    t_ref, held_ref, from_ref, until_ref = reference
    res = everycalc.solve(elevator, **{LOWER_TIME: OTHER})
    got = everycalc.report.to_json(res)["transient"]["supply_limit"]
    assert from_ref == pytest.approx(held_ref[0][0] + OTHER, abs=1e-12)   # the dwell is the new time
    assert got["lower_limit_from"] == pytest.approx(from_ref, abs=1e-6)
    assert got["lower_limit_until"] == pytest.approx(until_ref, abs=1e-6)
    np.testing.assert_allclose(got["held"], held_ref, rtol=0, atol=1e-6)
    assert res.transient.time_to_target == pytest.approx(t_ref, abs=1e-6)


def test_an_override_of_off_time_moves_the_re_enables(both_paths):
    mech = Mechanism.from_dict(with_(DRIVETRAIN, brownout={"neutral": "coast"}))
    t_ref, ref = SCIPY.run(0.5, neutral="coast", off_time=OFF)
    res = everycalc.solve(mech, **{"brownout.off_time": OFF})
    got = res.transient
    assert got.reached and got.time_to_target == pytest.approx(t_ref, abs=1e-6)
    assert len(got.brownouts) == len(ref) > 10
    for b, (start, end) in zip(got.brownouts, ref):
        assert b.start == pytest.approx(start, abs=1e-6)
        if end is None:   # the last: the drivetrain coasts onto its target with its outputs off
            assert b.end is None and b is got.brownouts[-1]
            continue
        assert b.end == pytest.approx(end, abs=1e-6)
        assert b.end - b.start == pytest.approx(OFF, abs=1e-6)  # the bus recovers at once: the dwell decides
    assert f"{OFF:g} s have passed" in got.notes[-1]


def test_a_sweep_over_the_lower_time_gives_each_points_single_solve(elevator, reference):
    times = np.array([OTHER, 0.2])
    out = everycalc.sweep(elevator, [everycalc.Axis(LOWER_TIME, times)], jobs=1)
    expected = [reference[0], hand_run(time=0.2)[0]]
    np.testing.assert_allclose(out.figures["time_to_target"], expected, rtol=0, atol=1e-6)
    assert expected[1] < expected[0]   # 0.2 s: the lower limit never takes over, the lift is quicker


@pytest.mark.engine_free
def test_a_lower_time_of_0_against_the_files_rule_is_one_line(elevator):
    with pytest.raises(EveryCalcError) as e:
        elevator.dae.parameters(**{LOWER_TIME: 0.0})
    assert str(e.value).startswith(f"{LOWER_TIME} = 0 s") and "leave supply_current_lower_limit" in str(e.value)
    with pytest.raises(EveryCalcError, match=LOWER_TIME):
        everycalc.sweep(elevator, [everycalc.Axis(LOWER_TIME, np.array([0.0, 0.1]))], jobs=1)
    # a graph file whose time is 0 has no lower limit (its parameter is there): a study's time is refused
    graph = copy.deepcopy(GRAPH)
    graph["components"]["controller"]["supply_current_lower_time"] = "0 s"
    plain = Mechanism.from_dict(graph)
    assert not plain.automata
    with pytest.raises(EveryCalcError, match="the file's time is 0 s"):
        plain.dae.parameters(**{LOWER_TIME: 0.3})


@pytest.fixture(scope="module")
def fmu(elevator):
    folder = Path(tempfile.mkdtemp(prefix="everycalc-fmu-dwell-"))
    from everycalc.fmu import export_fmu
    yield export_fmu(elevator, folder / "lower.fmu", fmi_version=3)
    shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.engine_free
@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_the_fmu_takes_the_lower_time_as_a_start_value(fmu, elevator, reference, kind):
    """The lower limit in force from and until the hand model's times at the start value (Model
    Exchange: fmpy's rows at the events, within 1e-6 s; Co-Simulation: the first sample after),
    and the FMU's IDAS reference (fmu/idas_modes.py) switching there too."""
    from fmpy import simulate_fmu

    from everycalc.fmu.idas_loop import IdasLoop
    _, _, from_ref, until_ref = reference
    interval, stop = 0.01, 0.6
    opts = {"relative_tolerance": 1e-10} if kind == "ModelExchange" else {}
    run = simulate_fmu(str(fmu), fmi_type=kind, stop_time=stop, output_interval=interval,
                       output=["controller.lower_limit_in_force"], start_values={LOWER_TIME: OTHER}, **opts)
    t, mode = run["time"], run["controller.lower_limit_in_force"]
    changes = t[1:][np.diff(mode) != 0]
    assert len(changes) == 2 and mode[-1] == 0.0
    if kind == "ModelExchange":
        assert changes == pytest.approx([from_ref, until_ref], abs=1e-6)
        loop = IdasLoop(elevator)
        loop.run_at(lambda _t, _y: 1.0, t, {LOWER_TIME: OTHER})
        lower = [s for s in loop.modes.switches if s[3] == "lower" or s[2] == "lower"]
        assert [s[0] for s in lower] == pytest.approx([from_ref, until_ref], abs=1e-6)
    else:
        for shown, ts in zip(changes, (from_ref, until_ref)):
            assert ts - 1e-9 <= shown <= ts + interval + 1e-9


def test_a_studys_lower_limit_above_the_upper_has_no_effect(elevator, both_paths):
    """The rule's "no effect": the lower limit never in force, the run the hand model's with no
    lower limit taking over (its timer longer than the run)."""
    t_ref, held_ref, _, _ = hand_run(time=1e3)
    res = everycalc.solve(elevator, **{"controller.supply_current_lower_limit": 35.0})
    got = everycalc.report.to_json(res)["transient"]["supply_limit"]
    assert got["lower_limit_from"] is None and got["lower_limit_until"] is None
    np.testing.assert_allclose(got["held"], held_ref, rtol=0, atol=1e-6)
    assert res.transient.time_to_target == pytest.approx(t_ref, abs=1e-6)


@pytest.mark.engine_free
def test_a_file_whose_lower_limit_is_above_the_upper_keeps_it_so_in_a_study():
    above = Mechanism.from_dict(lower_elevator(lower=35.0), si=True)
    assert not above.automata
    for key, value in (("controller.supply_current_lower_limit", 25.0), ("controller.supply_current_limit", 36.0)):
        with pytest.raises(EveryCalcError, match=f"{key} = .*in the file to study it"):
            above.dae.parameters(**{key: value})
