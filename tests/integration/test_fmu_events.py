"""One FMU with all three of issue 17's automata (its "FMU" item): CTRE's supply limit with its
lower limit and timer, [brownout] and the slip latch, in Model Exchange (the automata's event
indicators, fmpy's CVode finding their crossings) and Co-Simulation (the FMU's own events in
its steps), FMI 3 and 2, against IDAS: the FMU's IDAS reference with the same automata
(fmu/idas_loop.py, idas_modes.py) for the traces, and the transient study's IDAS run
(simulate/idas/events.py, which shares no code with the FMU's C) for the switches' times.

The mechanism is Case A's drivetrain (two CIMs, 13.97:1, 4 in wheels, 154 lb) with a 0.05 ohm
battery, a 30 A supply limit per controller falling to 15 A after 0.205 s, [brownout] at 8 V
(recovery 8.5 V) and a wheel with mu_s = 0.6, mu_k = 0.5.  What happens, each automaton's
events in turn (figures from the IDAS run; the test reads them from it, not from here):
  - at rest the duty would draw more than 30 A a controller: the supply limit holds from
    t = 0, the bus at 9 V; the drive's force at rest exceeds mu_s*N: the wheel slips from 0
    until its force at the ground speed falls under mu_k*N (0.124 s, a state event);
  - at 0.205 s the lower limit takes over (a time event, off the 10 ms output grid), and
    gives way when the current the duty would draw falls under 15 A (0.502 s, a state event).
On 0.08 ohm instead (a start value, the same FMU) the bus at rest is 7.2 V at the upper limit,
under 8 V: the outputs go off at t = 0 and each re-enable browns out again at once.  Off, the
controller draws no supply current: its supply limit does not hold, its timer does not run,
and the lower limit, whose 15 A would keep the bus at 9.6 V, never takes over (before, the
timer ran on through the brownouts and the lower limit ended them at 0.205 s); the transient
study says the run makes no progress.  Within one mechanism on one battery the brownout
cannot come mid-run as a state event with the supply limit also holding: the limit caps the
current the bus sag needs, so the upper limit either browns out as soon as it holds or never
(the brownout's own crossings are tested by test_fmu_brownout.py, the supply limit's timer in
a brownout beside another drive by test_supply_limit_in_brownout.py)."""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

import everycalc
import everycalc.report
from everycalc.fmu import export_fmu
from everycalc.fmu.idas_loop import IdasLoop
from everycalc.mechanism import Mechanism
from everycalc.simulate.transient import Simulator

from .fmu_helpers import OUTPUTS, worst

DRIVETRAIN = {
    "name": "drivetrain at its limits", "kind": "linear",
    "motor": {"free_speed": "5330 rpm", "stall_torque": "2.41 N*m", "stall_current": "131 A",
              "free_current": "2.7 A", "count": 2},
    "gearbox": {"ratio": 13.97, "efficiency": 0.9}, "drive": {"diameter": "4 in"}, "load": {"mass": "154 lb"},
    "battery": {"resistance": "0.05 ohm"},
    "controller": {"supply_current_limit": "30 A", "supply_current_lower_limit": "15 A",
                   "supply_current_lower_time": "0.205 s"},
    "traction": {"static_friction_coefficient": 0.6, "kinetic_friction_coefficient": 0.5},
    "brownout": {"voltage": "8 V", "recovery": "8.5 V"},
    "target": {"distance": "10 ft"},
}
MODES = ["controller.enabled", "controller.lower_limit_in_force", "traction.slipping"]
SWITCHING = MODES[1:]           # the file's run: the outputs stay on
BROWNING = {"battery.resistance": 0.08}   # ohm: browns out at rest, at every re-enable
INTERVAL, STOP = 0.01, 0.6      # past the last event (0.502 s)
AT_A_SWITCH = 1e-9              # s: a sample this close to a switch may show either side of it


@pytest.fixture(scope="module")
def mech() -> Mechanism:
    return Mechanism.from_dict(DRIVETRAIN)


@pytest.fixture(scope="module")
def fmus(mech):
    """The FMU, compiled once per FMI version."""
    folder = Path(tempfile.mkdtemp(prefix="everycalc-fmu-events-"))
    yield {v: export_fmu(mech, folder / f"limits_{v}.fmu", fmi_version=v) for v in (3, 2)}
    shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="module")
def idas(mech):
    """The transient study's IDAS run to the target, at rtol 1e-10: its events are located to
    about rtol of the time (at the default 1e-8 the lower limit's release is 1.3e-8 s early, the
    compiled loop and IDAS at 1e-10 agree to 2.4e-10 s), and the samples compared with the FMU's
    sit within AT_A_SWITCH of them."""
    sim = Simulator(mech, rtol=1e-10, compiled=False)
    run = sim.run()
    assert run.reached and not sim.compiled_last
    return run


@pytest.fixture(scope="module")
def runs(fmus):
    out = {}
    for version, path in fmus.items():
        for kind in ("ModelExchange", "CoSimulation"):
            opts = {"relative_tolerance": 1e-10} if kind == "ModelExchange" else {}
            out[version, kind] = simulate_fmu(str(path), fmi_type=kind, stop_time=STOP, output_interval=INTERVAL,
                                              output=OUTPUTS + MODES, **opts)
    return out


def mode_steps(mech, switches, name):
    """The value of mode parameter ``name`` as IDAS's switches set it: [(t, value after every
    switch at t)], only where it changes (a chain that goes off and on at one instant is none)."""
    a = next(i for i, automaton in enumerate(mech.automata) if name in automaton.parameters)
    automaton = mech.automata[a]
    column = automaton.parameters.index(name)
    value = automaton.modes[automaton.initial][column]
    steps, times = [(0.0, value)], sorted({s.t for s in switches if s.automaton == a})
    for t in times:
        last = [s for s in switches if s.automaton == a and s.t == t][-1]
        after = automaton.modes[last.target][column]
        if after != steps[-1][1]:
            steps.append((t, after))
    return steps


def value_at(steps, t):
    return [v for ts, v in steps if ts <= t][-1]


def test_every_event_happens_in_the_run(mech):
    got = everycalc.report.to_json(everycalc.solve(mech))["transient"]
    assert got["reached"]
    held = got["supply_limit"]
    assert held["held"] and held["lower_limit_from"] is not None and held["lower_limit_until"] is not None
    assert got["brownouts"] == [] and got["slip"]
    assert 0 < got["slip"][0][1] < held["lower_limit_from"] < held["lower_limit_until"] < STOP


@pytest.mark.parametrize("version", [3, 2])
def test_the_fmu_validates_and_exposes_its_modes(fmus, mech, version):
    path = fmus[version]
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    # every guard of every automaton: brownout 2, supply limit 4 (lower_applies among them), slip 4,
    # the gearbox's direction of power 2 (a [brownout] can back-drive it: mechanism/back_drive.py)
    assert md.numberOfEventIndicators == sum(len(a.indicators) for a in mech.automata) == 12
    variables = {v.name: v for v in md.modelVariables}
    for name in MODES:
        assert variables[name].causality == "local" and variables[name].variability == "discrete"


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("kind, tolerance", [("ModelExchange", 1e-6), ("CoSimulation", 1e-5)])
def test_the_fmu_reproduces_idas(runs, mech, version, kind, tolerance):
    run = runs[version, kind]
    ref = IdasLoop(mech).run_at(lambda _t, _y: 1.0, run["time"])
    diffs = worst(run, ref)
    assert max(diffs.values()) <= tolerance, diffs


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_the_fmu_is_in_idas_modes_at_every_sample(runs, mech, idas, version, kind):
    """At each output point each mode is IDAS's there (a point on a switch may show either side);
    the FMU starts slipping with its supply limit holding, as IDAS does, its outputs on throughout."""
    run = runs[version, kind]
    t = run["time"]
    assert np.all(run["controller.enabled"] == 1.0) and run["traction.slipping"][0] == 1.0
    for name in SWITCHING:
        steps = mode_steps(mech, idas.switches, name)
        assert len(steps) >= 2, name   # each mode really switches inside the run
        on_switch = np.array([any(abs(x - ts) <= AT_A_SWITCH for ts, _ in steps[1:]) for x in t])
        expected = np.array([value_at(steps, x) for x in t])
        assert np.array_equal(run[name][~on_switch], expected[~on_switch]), name


@pytest.mark.parametrize("version", [3, 2])
def test_model_exchange_switches_where_idas_does(runs, mech, idas, version):
    """fmpy samples an event before and after it: the switches' own times, within 1e-6 s of
    the transient study's."""
    run = runs[version, "ModelExchange"]
    t = run["time"]
    for name in SWITCHING:
        changes = t[1:][np.diff(run[name]) != 0]
        events = [ts for ts, _ in mode_steps(mech, idas.switches, name)[1:] if 0 < ts <= STOP]
        assert len(changes) == len(events) and changes == pytest.approx(events, abs=1e-6), name


@pytest.mark.parametrize("version", [3, 2])
def test_co_simulation_switches_within_the_output_interval(runs, mech, idas, version):
    run = runs[version, "CoSimulation"]
    t = run["time"]
    for name in SWITCHING:
        after = t[1:][np.diff(run[name]) != 0]      # the first sample showing each switch
        events = [ts for ts, _ in mode_steps(mech, idas.switches, name)[1:] if 0 < ts <= STOP]
        assert len(after) == len(events), name
        for shown, ts in zip(after, events):
            assert ts - AT_A_SWITCH <= shown <= ts + INTERVAL + AT_A_SWITCH, (name, shown, ts)



def test_the_compiled_loop_takes_the_run_and_agrees_with_idas(mech, idas):
    """The compiled hybrid loop (not IDAS's fallback): the same switches and time."""
    sim = Simulator(mech)
    run = sim.run()
    assert sim.compiled_last and run.reached
    assert run.time_to_target == pytest.approx(idas.time_to_target, abs=1e-6)
    assert [(s.automaton, s.source, s.target) for s in run.switches] == \
        [(s.automaton, s.source, s.target) for s in idas.switches]
    assert [s.t for s in run.switches] == pytest.approx([s.t for s in idas.switches], abs=1e-6)


@pytest.mark.parametrize("compiled", [False, True])
def test_browning_out_at_rest_the_timer_never_runs_and_the_run_makes_no_progress(mech, compiled):
    """On 0.08 ohm: off at t = 0, and at 0.02 s on and off again at one instant, the supply limit
    not holding in between (the brownout's switch comes first, and off it holds nothing): the
    modes and the state as before, so the run ends, in IDAS's interpreter and in the compiled
    loop (z after the brownout at rest by its damped Newton: plain Newton cycles on the clamp's
    law there), with no switch of the supply limit's at all."""
    sim = Simulator(mech, compiled=compiled)
    run = sim.run(mech.dae.parameters(**BROWNING))
    assert sim.compiled_last == compiled
    assert not run.reached and "at every re-enable" in run.reason
    names = [mech.automata[s.automaton].name for s in run.switches]
    assert names and set(names) == {"brownout"}
    assert run.brownouts[0].start == 0.0 and run.brownouts[0].end is None


@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_the_fmu_browning_out_at_rest_never_takes_the_lower_limit(fmus, kind):
    """The same FMU on 0.08 ohm (a start value), FMI 3: every output point off, the lower limit
    never in force, the drivetrain at rest, to STOP, where the timer running through the
    brownouts had the lower limit in force from 0.205 s and the outputs back on."""
    opts = {"relative_tolerance": 1e-10} if kind == "ModelExchange" else {}
    run = simulate_fmu(str(fmus[3]), fmi_type=kind, stop_time=STOP, output_interval=INTERVAL,
                       output=OUTPUTS + MODES, start_values=BROWNING, **opts)
    assert run["time"][-1] == pytest.approx(STOP)
    assert np.all(run["controller.enabled"] == 0.0) and np.all(run["controller.lower_limit_in_force"] == 0.0)
    assert np.all(run["position"] == 0.0) and np.all(run["bus_voltage"] == pytest.approx(12.0, abs=1e-9))
