"""Valid mechanisms and overrides, generated across the accepted ranges: every solve ends
within a time bound, and every result obeys physics that does not depend on the solver.

- every reported figure is finite or None; a reached target has a time > 0;
- a position target is reached moving forward (final speed > 0);
- the bus stays above 0, and at most the EMF plus what regeneration through the battery
  resistance can add;
- where nothing can drive the motors backwards (resisting loads only, no spring, no arm
  gravity, duty > 0): the speed never falls below 0, each motor's current stays within its
  stall current at the highest terminal voltage the battery allows (and within the limit where
  one is set: the clamps round it by 1e-6), the bus within the EMF, and, for a motor whose
  figures conserve energy, the energy drawn from the bus is at least the work done on the load.

The seed's motor law (eqs 15-16) takes its four figures independently, so figures that no
motor has (a torque constant thousands of times its back-EMF constant) make a motor that
delivers more power than it draws.  Per volt squared, draw minus delivery at torque tau is
a*tau^2 + b*tau + c with a = w_f/T_s, b = V*(I_s - I_f)/T_s - w_f, c = I_f*V (any duty and
sag scale it alike), so it is never negative when b >= 0 or b^2 <= 4ac.  Every library motor
passes; the energy check is made where the figures do.

These find numerical bugs in the studies; the cases found are in /work/notes/hypothesis_failures.md.
"""
from __future__ import annotations

import math
import signal
import time

import numpy as np
import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import everycalc
from everycalc.errors import EveryCalcError
from tests.conftest import MODELS
from tests.property.conftest import examples
from tests.property.strategies import valid_mechanism

SOLVE_SECONDS = 5.0   # the bound on any solve: of the process's CPU time, so a machine
                      # busy with other work (pytest-xdist's other worker) cannot fail it
ROUNDING = 1e-5       # relative: the clamps' 1e-6 corner rounding, with room
QUADRATURE = 1e-3     # relative: the trapezoidal rule over the output grid


class Overtime(AssertionError):
    """Raised by the alarm: a failure hypothesis records with its example (a BaseException
    it would let through unreported).  The studies catch only RuntimeError and their own."""


def timed_solve(mech, **overrides):
    fired = []

    def alarm(signum, frame):
        fired.append(True)
        raise Overtime()
    old = signal.signal(signal.SIGPROF, alarm)
    # Again every 0.2 s: CasADi turns an exception raised while its C++ runs into an
    # integrator failure, which the study reports and goes on from.
    signal.setitimer(signal.ITIMER_PROF, SOLVE_SECONDS, 0.2)
    start, result = time.process_time(), None
    try:
        result = everycalc.solve(mech, **overrides)
    except (Overtime, SystemError):   # a C boundary the alarm crossed wraps it in SystemError
        if not fired:
            raise
        # failed below, outside this handler: the same failure wherever the alarm struck
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGPROF, old)
    elapsed = time.process_time() - start
    assert result is not None and elapsed < SOLVE_SECONDS, f"solve still running after {SOLVE_SECONDS} s"
    return result


def values(mech, overrides) -> dict[str, float]:
    dae = mech.dae
    return dict(zip(dae.p_names, dae.parameters(**overrides)))


def nothing_drives_backwards(mech, p) -> bool:
    loads = [p.get(k, 0.0) for k in ("resist.force", "resist.torque")]
    return (min(loads) >= 0 and p["controller.duty"] > 0 and "spring.rate" not in p and "arm.mass" not in p)


def conserves_energy(p) -> bool:
    ts, wf, i_s, i_f, v = (p[f"motor.{k}"] for k in ("stall_torque", "free_speed", "stall_current",
                                                      "free_current", "nominal_voltage"))
    a, b, c = wf / ts, v * (i_s - i_f) / ts - wf, i_f * v
    return b >= 0 or b * b <= 4 * a * c


def check(mech, p: dict, result):
    ss, tr = result.steady_state, result.transient
    figures = {**ss.as_dict(), **tr.as_dict()}
    # transient.brownouts (issue 17) is a list of intervals: their figures are finite too (an end may be None).
    figures |= {f"brownouts[{k}].{key}": v for k, b in enumerate(figures.pop("brownouts")) for key, v in b.items()}
    for name, v in figures.items():
        assert v is None or isinstance(v, (bool, str)) or math.isfinite(v), (name, v)
    if tr.reached:
        assert tr.time_to_target is not None and tr.time_to_target > 0, tr.time_to_target
        if mech.target.kind == "position":
            assert tr.final_speed > 0, f"reached moving at {tr.final_speed:g}"
    traces = tr.traces
    e, r = p["battery.voltage"], p["battery.resistance"]
    bus, supply = traces["bus_voltage"], traces["supply_current"]
    # Stopped short by the work budget, a run gives no extremes of a motion cut off: the checks
    # below then hold for the samples it has.
    cut_short = tr.min_bus_voltage is None
    if cut_short:
        assert not tr.reached and "the work budget" in tr.reason and tr.peak_current is None, tr.reason
    lowest = float(np.min(bus)) if cut_short else tr.min_bus_voltage
    peak = float(np.max(np.abs(traces["motor_current"]))) if cut_short else tr.peak_current
    peak_supply = float(np.max(np.abs(supply))) if cut_short else tr.peak_supply_current
    assert lowest > 0, f"minimum bus voltage {lowest:g} V"
    # What the integrator may leave in a current settling at 0 (the clamps' 1e-6 rounding).
    noise = 1e-6 * p["motor.count"] * p["motor.stall_current"]
    regeneration = r * (max(0.0, -float(np.min(supply))) + noise)
    assert np.max(bus) <= (e + regeneration) * (1 + 1e-9), (np.max(bus), e, regeneration)
    if not nothing_drives_backwards(mech, p):
        return
    free = ss.free_speed_nominal
    top = free * e * p["controller.duty"] / p["motor.nominal_voltage"]   # free speed at the EMF x duty
    assert ss.free_speed == pytest.approx(free * e / p["motor.nominal_voltage"], rel=1e-14)
    if ss.loaded_speed is not None:
        assert ss.loaded_speed <= top * (1 + ROUNDING), f"loaded speed {ss.loaded_speed:g} above {top:g}"
    assert np.min(traces["speed"]) >= -1e-6 * free, f"moved backwards: {np.min(traces['speed']):g}"
    stall = p["motor.stall_current"] * e * p["controller.duty"] / p["motor.nominal_voltage"]
    allowed = min(stall, p.get("controller.current_limit", math.inf))
    assert peak <= allowed * (1 + ROUNDING) + 1e-9 * p["motor.stall_current"], \
        f"peak current {peak:g} A per motor, allowed {allowed:g} A"
    assert np.max(bus) <= e * (1 + 1e-9) + r * noise, f"bus {np.max(bus):g} V above the EMF {e:g} V"
    if not conserves_energy(p) or peak_supply < noise:  # below it: the tolerance's noise
        return
    t = traces["time"]
    drawn = float(np.sum(np.diff(t) * (bus[1:] * supply[1:] + bus[:-1] * supply[:-1]) / 2))
    s, v = traces["position"][-1], traces["speed"][-1]
    if mech.kind == "linear":
        work = 0.5 * p["load.mass"] * v**2 + (p["resist.force"] + p["load.mass"] * p["load.gravity"]) * s
    else:
        work = 0.5 * p["load.inertia"] * v**2 + p["resist.torque"] * s
    assert drawn >= work * (1 - QUADRATURE) - 1e-12 * abs(work), f"drew {drawn:g} J, did {work:g} J of work"


def solvable(mech_dict, si=False):
    try:
        return everycalc.Mechanism.from_dict(mech_dict, si=si)
    except EveryCalcError as e:
        raise AssertionError(f"a valid mechanism was refused: {e}") from None


# The cases (issue 9), kept as explicit examples: each failed on main (2b7e758).
# A flywheel 1e-10 below its stall torque: "reached" 1 rad in 0.74 s at -350 rad/s, 226 A.
FLYWHEEL_NEAR_STALL = {"kind": "rotary", "motor": {"name": "NEO"}, "gearbox": {"ratio": 2},
                       "load": {"inertia": 5e-5, "torque": 5.19999999948}, "target": {"angle": 1.0}}
# An arm of 12 NEO Vortex overdriven 100:1 at duty 0 (the efficiency 1e-6 is now refused,
# 0.01 is the least accepted): still running after 40 s.
ARM_12_VORTEX = {"kind": "rotary", "motor": {"name": "NEO Vortex", "count": 12},
                 "gearbox": {"ratio": 0.01, "efficiency": 0.01}, "battery": {"voltage": 100.0},
                 "controller": {"duty": 0.0}, "target": {"angle": 200.0},
                 "load": {"gravity": True, "mass": 5.0, "cg_distance": 0.5, "start_angle": "100.5 deg"}}
FLYWHEEL_6_775PRO = {"kind": "rotary", "motor": {"name": "775pro", "count": 6}, "gearbox": {"ratio": 179},
                     "controller": {"duty": 1e-9}, "load": {"inertia": 0.01}, "target": {"angle": 10.0}}
NEO_OVERDRIVE = {"kind": "linear", "motor": {"name": "NEO"}, "gearbox": {"ratio": 0.0027},
                 "drive": {"radius": 0.05}, "load": {"mass": 50.0}, "target": {"distance": 1.0}}
CASE_B = tomllib.loads((MODELS / "case_b_elevator.toml").read_text())
# Found by hypothesis (thorough profile), shrunk by hand: NaN stall load, peaks and bus.
TINY_TRACTION_CAP = {"kind": "rotary", "motor": {"stall_current": 91.88270513068751, "free_speed": 604.8626368814762,
                                                 "stall_torque": 3.5130172187793223, "free_current": 0.0,
                                                 "nominal_voltage": 7.799195890229419, "count": 4},
                     "gearbox": {"ratio": 132.3}, "controller": {"stator_current_limit": 1.0},
                     "load": {"inertia": 1.0}, "target": {"angle": 1.0},
                     "traction": {"friction_coefficient": 1.0, "normal_force": 1.0, "radius": 0.0015}}
# Found by hypothesis: the loaded speed 1.5x the free speed at a steady regenerating -5.7 A.
WRONG_STEADY_BRANCH = {"kind": "rotary", "motor": {"name": "Falcon 500"}, "gearbox": {"ratio": 1.0},
                       "battery": {"resistance": 1.0}, "controller": {"stator_current_limit": 20.085536923187668},
                       "load": {"inertia": 1.0}, "target": {"angle": 1.0},
                       "traction": {"friction_coefficient": 1.2840254166877414, "normal_force": 148.4131591025766,
                                    "radius": 0.01831563888873418}}
# Found by hypothesis: springs under a current limit, 29.5 s and more than 90 s to "comes to rest".
LIMITED_SPRING = {"kind": "linear", "motor": {"stall_current": 484.1450574939369, "free_speed": 886.0127616311349,
                                              "stall_torque": 1.0, "free_current": 0.0,
                                              "nominal_voltage": 16.29134313560742},
                  "gearbox": {"ratio": 1.0, "efficiency": 0.961858261543928},
                  "controller": {"stator_current_limit": 16.29134313560742, "duty": 0.36788311998424805},
                  "drive": {"diameter": 0.19212391112135438},
                  "load": {"mass": 1.2416590616399055, "spring_rate": 448.617926255531}, "target": {"distance": 1.0}}
LIMITED_SPRING_TRACTION = {"kind": "linear", "motor": {"stall_current": 110.32455705170139, "stall_torque": 1.0,
                                                       "free_speed": 80713.56702779832, "free_current": 0.0},
                           "gearbox": {"ratio": 1.0}, "controller": {"stator_current_limit": 1.0},
                           "drive": {"diameter": 1.0}, "load": {"mass": 1.0, "spring_rate": 1.0},
                           "traction": {"friction_coefficient": 1.0}, "target": {"distance": 1.0}}
# Found by hypothesis: 73 s.
SPRING_OVERDRIVE = {"kind": "linear", "motor": {"name": "NEO", "count": 2},
                    "gearbox": {"ratio": 0.07029480746037431, "efficiency": 0.01}, "drive": {"diameter": 1.0},
                    "load": {"mass": 1.0, "spring_rate": 1.0}, "traction": {"friction_coefficient": 1.0},
                    "target": {"distance": 1.0}}


@pytest.mark.parametrize("mech_dict, overrides", [
    (FLYWHEEL_NEAR_STALL, {}), (ARM_12_VORTEX, {}), (FLYWHEEL_6_775PRO, {}), (NEO_OVERDRIVE, {}),
    (CASE_B, {"resist.force": 1354.330708660063}),   # 1e-12 under stall: "reached" at -17 m/s, 2515 A
    (TINY_TRACTION_CAP, {}), (SPRING_OVERDRIVE, {}), (WRONG_STEADY_BRANCH, {"motor.free_current": 0.0}),
    (LIMITED_SPRING, {}), (LIMITED_SPRING_TRACTION, {}),
], ids=["flywheel near stall", "arm of 12 Vortex", "flywheel 6x775pro duty 1e-9", "NEO overdrive",
        "Case B near stall", "tiny traction cap", "spring overdrive", "wrong steady branch",
        "limited spring", "limited spring with traction"])
def test_known_cases_obey_physics(mech_dict, overrides):
    mech = solvable(mech_dict, si=True)  # written in SI numbers, as code builds them
    check(mech, values(mech, overrides), timed_solve(mech, **overrides))


@settings(max_examples=examples("solve"))
@given(valid_mechanism())
def test_every_result_obeys_physics(mech_dict):
    mech = solvable(mech_dict)
    check(mech, values(mech, {}), timed_solve(mech))


@st.composite
def with_overrides(draw):
    from tests.property.strategies import number_in
    mech_dict = draw(valid_mechanism())
    dae = solvable(mech_dict).dae
    # A parameter's name, or the file's key for it (drive.diameter: twice the radius).
    names = draw(st.lists(st.sampled_from(dae.p_names + sorted(dae.aliases)), max_size=3,
                          unique_by=lambda n: dae.resolve(n)[0]))
    overrides = {}
    for name in names:
        param, scale = dae.resolve(name)
        # within the parameter's range, or the narrower one a guard holds this mechanism to (back_drive.py)
        b = dae.guards.get(param, (dae.p_checks[param].bounds,))[0].scaled(1 / scale)
        if b.whole:
            overrides[name] = draw(st.integers(int(b.lo), int(min(b.hi, 8))))
        else:
            lo = b.hi * 1e-9 if b.lo_open and b.lo == 0 else b.lo
            overrides[name] = draw(number_in(lo * (1 + 1e-9) if lo > 0 else lo, b.hi * (1 - 1e-9)))
    p = dict(zip(dae.p_names, dae.p_values)) | {dae.resolve(n)[0]: v * dae.resolve(n)[1] for n, v in overrides.items()}
    if "motor.free_current" in p and not p["motor.free_current"] < p["motor.stall_current"]:
        overrides["motor.free_current"] = 0.1 * p["motor.stall_current"]
    return mech_dict, overrides


@settings(max_examples=examples("solve") // 3)
@given(with_overrides())
def test_every_result_obeys_physics_after_overrides(case):
    mech_dict, overrides = case
    mech = solvable(mech_dict)
    check(mech, values(mech, overrides), timed_solve(mech, **overrides))
