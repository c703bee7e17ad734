"""An FMU with [brownout] (issue 17 item 3): its automaton's event indicators in Model Exchange
(fmpy's CVode finds their crossings, the FMU switches the modes in its event mode, dwell ends
are time events) and its own events inside Co-Simulation's steps, against IDAS: the FMU's IDAS
reference with the same automaton (fmu/idas_loop.py, idas_modes.py) for the traces, and the
transient study's IDAS run (simulate/idas/events.py) for the brownouts' times."""
from __future__ import annotations

import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from everycalc.fmu import export_fmu
from everycalc.fmu.check import check_fmu
from everycalc.fmu.idas_loop import IdasLoop
from everycalc.mechanism import Mechanism
from everycalc.simulate.transient import Simulator

from .fmu_helpers import OUTPUTS, worst
from .test_brownout import DRIVETRAIN, SCIPY, with_

INTERVAL = 0.01
STOP = 1.0
_DIR = Path(tempfile.mkdtemp(prefix="everycalc-fmu-brownout-"))


@lru_cache(maxsize=None)
def mechanism(neutral: str) -> Mechanism:
    return Mechanism.from_dict(with_(DRIVETRAIN, brownout={"neutral": neutral}))


@lru_cache(maxsize=None)
def fmu(neutral: str, version: int) -> Path:
    return export_fmu(mechanism(neutral), _DIR / f"brownout_{neutral}_{version}.fmu", fmi_version=version)


def simulated(neutral: str, version: int, kind: str):
    opts = {"relative_tolerance": 1e-10} if kind == "ModelExchange" else {}
    return simulate_fmu(str(fmu(neutral, version)), fmi_type=kind, stop_time=STOP, output_interval=INTERVAL,
                        output=OUTPUTS + ["controller.enabled"], **opts)


@lru_cache(maxsize=None)
def idas_brownouts(neutral: str):
    """The transient study's IDAS run to the target: its brownouts (start, end)."""
    result = Simulator(mechanism(neutral), compiled=False).run()
    assert result.reached
    return result.time_to_target, [(b.start, b.end) for b in result.brownouts]


def off_at(t: float, brownouts) -> bool:
    return any(start <= t and (end is None or t < end) for start, end in brownouts)


@pytest.mark.parametrize("version", [3, 2])
def test_the_brownout_fmu_validates_and_declares_its_indicators(version):
    path = fmu("coast", version)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    # the brownout automaton's "under" and "recovered", and the gearbox's direction of power
    # (a [brownout] can back-drive it: the direction-aware gearbox, mechanism/back_drive.py)
    assert md.numberOfEventIndicators == 4
    enabled = next(v for v in md.modelVariables if v.name == "controller.enabled")
    assert enabled.causality == "local" and enabled.variability == "discrete"


@pytest.mark.parametrize("neutral, version", [("coast", 3), ("coast", 2), ("brake", 3)])
@pytest.mark.parametrize("kind, tolerance", [("ModelExchange", 1e-6), ("CoSimulation", 1e-5)])
def test_the_brownout_fmu_reproduces_idas_and_its_events(neutral, version, kind, tolerance):
    run = simulated(neutral, version, kind)
    t = run["time"]
    ref = IdasLoop(mechanism(neutral)).run_at(lambda _t, _y: 1.0, t)
    diffs = worst(run, ref)
    assert max(diffs.values()) <= tolerance, diffs
    t_hit, brownouts = idas_brownouts(neutral)
    assert len(brownouts) > 10
    enabled = run["controller.enabled"]
    if kind == "ModelExchange":
        # fmpy samples each event before and after it: the switches' own times
        changes = t[1:][np.diff(enabled) != 0]
        events = sorted([s for s, _ in brownouts] + [e for _, e in brownouts if e is not None])
        assert changes[:len(events)] == pytest.approx(events, abs=1e-6)
    else:
        # at each communication point the FMU is in the mode IDAS is in there
        grid = t <= t_hit
        assert np.array_equal(enabled[grid] == 0.0, [off_at(x, brownouts) for x in t[grid]])


def test_the_brownout_fmu_and_the_scipy_model_agree_on_the_first_brownouts():
    run = simulated("brake", 3, "ModelExchange")
    _, ref = SCIPY.run(0.5, neutral="brake")
    changes = run["time"][1:][np.diff(run["controller.enabled"]) != 0]
    events = sorted([s for s, _ in ref] + [e for _, e in ref if e is not None])
    assert changes[:len(events)] == pytest.approx(events, abs=1e-6)


def test_fmu_check_compares_a_brownout_fmu_with_its_reference():
    report = check_fmu(fmu("coast", 3), mechanism("coast"))
    assert report.ok, (report.problems, report.differences)


def test_co_simulation_finds_the_shallow_dip_inside_its_steps():
    # test_hidden_guard's shallow dip (0.03285 ohm): the bus is mV under 6.75 V for microseconds at
    # the corner where the stator limit lets go.  Co-Simulation's steps looked inside a step only
    # where a step's end showed a guard positive, and missed every brownout (the first at 0.161 s);
    # they now test the ends' tangents (automata.h hy_hidden).  At each communication point the
    # FMU is in the mode brownout_scipy's hybrid model is in there.
    from .brownout_scipy import Drivetrain
    from .test_hidden_guard import SHALLOW_R
    _, ref = Drivetrain(5330, 2.41, 131, 2.7, 4, 10.71, 0.95, 0.0762, 60, 12, SHALLOW_R, 40).run(2.0)
    run = simulate_fmu(str(fmu("coast", 3)), fmi_type="CoSimulation", stop_time=STOP, output_interval=INTERVAL,
                       start_values={"battery.resistance": SHALLOW_R}, output=["controller.enabled"])
    t, enabled = run["time"], run["controller.enabled"]
    assert sum(start < STOP for start, _ in ref) > 40
    edges = np.array([e for b in ref for e in b if e is not None])
    away = np.array([np.min(np.abs(edges - x)) > 1e-6 for x in t])   # no sample on an event's time
    assert away.sum() > 0.9 * len(t)
    assert np.array_equal(enabled[away] == 0.0, [off_at(x, ref) for x in t[away]])
