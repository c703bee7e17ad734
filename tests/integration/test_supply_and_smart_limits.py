"""The supply current limit (CTRE's rule) and REV's smart current limit, against models
written out by hand here and integrated with scipy: per speed, the terminal voltage is
the nearest to duty x bus among the candidates each limit allows (the stator limit's
voltage, the supply limit's root of a*V^2 - k*V - S*V_bus = 0, the smart limit's at its
speed), and the bus is solved from its loop through the battery's resistance."""
import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import everycalc
import everycalc.report
from everycalc.errors import EveryCalcError
from tests.conftest import RPM

pytestmark = pytest.mark.usefixtures("both_paths")

NEO = dict(free_speed=5676 * RPM, stall_torque=2.6, stall_current=105.0, free_current=1.8)
VN = 12.0


def elevator(stator, supply, resistance=0.02, count=2):
    s = {"name": "supply", "kind": "linear", "motor": dict(NEO, count=count),
         "gearbox": {"ratio": 12.0, "efficiency": 0.9}, "battery": {"voltage": 12.5, "resistance": resistance},
         "drive": {"radius": 0.05}, "load": {"mass": 60.0, "force": 50.0}, "target": {"distance": 3.0},
         "controller": {"supply_current_limit": supply}}
    if stator:
        s["controller"]["stator_current_limit"] = stator
    return s


def terminal(w_motor, v_bus, stator=None, supply=None, held=False):
    """The terminal voltage per motor: duty x bus (duty 1), lowered to the smallest of the
    candidates the limits allow, for a motor turning forward at w_motor (rad/s); with
    ``held``, how far the supply limit's candidate is under the others' (> 0: it holds)."""
    i_s, i_f, wf = NEO["stall_current"], NEO["free_current"], NEO["free_speed"]
    a, k = i_s / VN, (i_s - i_f) * w_motor / wf          # i = a*V - k per motor
    candidates = [v_bus]
    if stator is not None:
        candidates.append((stator + k) / a)
    if supply is not None:                                # V*i/V_bus = S: a*V^2 - k*V - S*V_bus = 0
        candidates.append((k + math.sqrt(k * k + 4 * a * supply * v_bus)) / (2 * a))
    vm = min(candidates)
    if held:
        return min(candidates[:-1]) - candidates[-1]
    return vm, a * vm - k


def drive(w_motor, emf, resistance, count, limits):
    """(bus, terminal voltage, current per motor, supply current of all controllers)."""
    def loop(v_bus):
        vm, i = terminal(w_motor, v_bus, **limits)
        return v_bus - (emf - resistance * count * vm * i / v_bus)
    v_bus = brentq(loop, 1e-3, 100 * emf, xtol=1e-15) if resistance else emf
    vm, i = terminal(w_motor, v_bus, **limits)
    return v_bus, vm, i, count * vm * i / v_bus


def torque(vm, w_motor):
    return NEO["stall_torque"] * (vm / VN - w_motor / NEO["free_speed"])


@functools.lru_cache(maxsize=None)
def supply_reference(stator, supply):
    """The hand model's (time to target, intervals the supply limit held, peak supply current):
    independent of the engine, so computed once for both of both_paths' halves."""
    limits = dict(stator=stator, supply=supply)

    def rhs(t, y):
        w = 12.0 * y[1] / 0.05
        _, vm, _, _ = drive(w, 12.5, 0.02, 2, limits)
        return [y[1], (2 * 12.0 * 0.9 * torque(vm, w) / 0.05 - 50.0) / 60.0]
    hit = lambda t, y: y[0] - 3.0  # noqa: E731
    hit.terminal = True

    def holds(t, y):
        w = 12.0 * y[1] / 0.05
        v_bus = drive(w, 12.5, 0.02, 2, limits)[0]
        return terminal(w, v_bus, **limits, held=True)
    sol = solve_ivp(rhs, (0, 20), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, events=(hit, holds),
                    dense_output=True)
    t_ref = sol.t_events[0][0]
    # When the supply limit held: from rest or its first event, to its next (or the target).
    edges = list(sol.t_events[1])
    if holds(0.0, [0.0, 0.0]) > 0:
        edges = [0.0] + edges
    if len(edges) % 2:
        edges.append(t_ref)
    expected = [[a, b] for a, b in zip(edges[::2], edges[1::2])]
    speeds = sol.sol(np.linspace(0, t_ref, 4001))[1]
    peak = max(drive(12.0 * v / 0.05, 12.5, 0.02, 2, limits)[3] for v in speeds)
    return t_ref, expected, peak


@pytest.mark.parametrize("stator,supply", [(40.0, 30.0), (None, 25.0)])
def test_supply_limit_time_and_peak_supply_current_match_hand_model(stator, supply):
    res = everycalc.solve(everycalc.Mechanism.from_dict(elevator(stator, supply), si=True))
    limits = dict(stator=stator, supply=supply)
    t_ref, expected, peak = supply_reference(stator, supply)
    held = everycalc.report.to_json(res)["transient"]["supply_limit"]
    assert held["lower_limit_from"] is None and held["lower_limit_until"] is None
    assert len(held["held"]) == len(expected) >= 1
    np.testing.assert_allclose(held["held"], expected, rtol=0, atol=1e-6 * t_ref)
    assert res.transient.time_to_target == pytest.approx(t_ref, rel=1e-6)
    # The supply limit holds on the way: the peak supply current is both controllers' limit.
    assert peak == pytest.approx(2 * supply, rel=1e-9)          # the hand model's own check
    assert res.transient.peak_supply_current == pytest.approx(peak, rel=1e-6)
    if stator:   # and the stator limit at the start, where the supply limit does not hold
        assert res.transient.peak_current == pytest.approx(stator, rel=1e-6)
        assert drive(0.0, 12.5, 0.02, 2, limits)[3] < 2 * supply


def flywheel(controller, resistance=0.02, target_rpm=5000.0):
    return {"name": "flywheel", "kind": "rotary", "motor": dict(NEO), "gearbox": {"ratio": 1.0},
            "battery": {"voltage": 12.0, "resistance": resistance}, "controller": controller,
            "load": {"inertia": 0.002}, "target": {"speed": target_rpm * RPM}}


def smart_limit(w, stall, free, w_r):
    """REV's smart limit as EveryCalc reads it: stall below w_r, linear to free at the
    motor's free speed, free above."""
    wf = NEO["free_speed"]
    if w <= w_r:
        return stall
    return free if w >= wf else stall + (free - stall) * (w - w_r) / (wf - w_r)


@functools.lru_cache(maxsize=None)
def flywheel_reference(stall, free, w_r, supply=None):
    """The hand model's time of the NEO flywheel to 5000 rpm under the tapered limit (and a
    supply limit): independent of the engine, so computed once for both of both_paths' halves."""
    limits = dict(supply=supply) if supply else {}

    def rhs(t, y):
        w = y[0]
        _, vm, _, _ = drive(w, 12.0, 0.02, 1, dict(stator=smart_limit(w, stall, free, w_r), **limits))
        return [torque(vm, w) / 0.002]
    hit = lambda t, y: y[0] - 5000.0 * RPM  # noqa: E731
    hit.terminal = True
    return solve_ivp(rhs, (0, 20), [0.0], method="DOP853", rtol=1e-12, atol=1e-12, events=hit).t_events[0][0]


@pytest.mark.parametrize("stall,free,rpm", [(40.0, 10.0, 2000.0), (30.0, 20.0, 4000.0), (40.0, None, None)])
def test_smart_limit_flywheel_time_matches_hand_model(stall, free, rpm):
    ctl = {"smart_stall_limit": stall} | ({"smart_free_limit": free} if free else {}) | (
        {"smart_limit_rpm": rpm * RPM} if rpm else {})
    res = everycalc.solve(everycalc.Mechanism.from_dict(flywheel(ctl), si=True))
    # Defaults: the free limit is the stall limit, the taper starts at REVLib's 20000 rpm.
    free, w_r = free or stall, (rpm or 20000.0) * RPM
    assert res.transient.time_to_target == pytest.approx(flywheel_reference(stall, free, w_r), rel=1e-6)
    assert res.transient.peak_current == pytest.approx(stall, rel=1e-6)


def test_smart_limit_with_supply_limit_matches_hand_model():
    ctl = {"smart_stall_limit": 60.0, "smart_free_limit": 20.0, "smart_limit_rpm": 1000 * RPM,
           "supply_current_limit": 25.0}
    res = everycalc.solve(everycalc.Mechanism.from_dict(flywheel(ctl), si=True))
    t_ref = flywheel_reference(60.0, 20.0, 1000 * RPM, supply=25.0)
    assert res.transient.time_to_target == pytest.approx(t_ref, rel=1e-6)
    assert res.transient.peak_supply_current == pytest.approx(25.0, rel=1e-6)


@pytest.mark.engine_free
@pytest.mark.parametrize("controller,words", [
    ({"smart_stall_limit": 40.0, "smart_limit_rpm": 6000 * RPM}, "smart_limit_rpm = 6000 rpm is above the motor's"),
    ({"smart_stall_limit": 40.0, "stator_current_limit": 40.0}, "keep one"),
    ({"smart_free_limit": 10.0}, "controller.smart_free_limit needs controller.smart_stall_limit"),
])
def test_bad_smart_limits_are_one_sentence(controller, words):
    with pytest.raises(EveryCalcError, match=words):
        everycalc.Mechanism.from_dict(flywheel(controller), si=True)


GRAPH = """
name = "NEO flywheel graph"
connections = [
  ["battery.p", "controller.bus_p"], ["battery.n", "controller.bus_n", "ground.g"],
  ["controller.out_p", "motor.p"], ["controller.out_n", "motor.n"],
  ["motor.flange", "gearbox.flange_a"], ["gearbox.flange_b", "load.flange"],
]
components.battery = {type = "Battery", voltage = "12 V", resistance = "0.02 ohm"}
components.ground = {type = "Ground"}
components.motor = {type = "DCMotor", motor = "NEO"}
components.gearbox = {type = "Gearbox", ratio = 1}
components.load = {type = "Inertia", inertia = "0.002 kg*m^2"}
target = {variable = "load.w", value = "5000 rpm"}

[components.controller]
type = "SmartSupplyLimitedController"
smart_stall_limit = "60 A"
smart_free_limit = "20 A"
smart_limit_rpm = "1000 rpm"
supply_current_limit = "25 A"
"""
TEMPLATE = """
name = "NEO flywheel graph"
kind = "rotary"
motor = {name = "NEO"}
gearbox = {ratio = 1}
battery = {voltage = "12 V", resistance = "0.02 ohm"}
load = {inertia = "0.002 kg*m^2"}
target = {speed = "5000 rpm"}

[controller]
smart_stall_limit = "60 A"
smart_free_limit = "20 A"
smart_limit_rpm = "1000 rpm"
supply_current_limit = "25 A"
"""


def test_graph_file_limits_are_the_template_files(tmp_path):
    """The same limits as component parameters in a graph file: the motor's figures the smart
    limit tapers by are bound to the motor it drives, and every figure is the template's."""
    (tmp_path / "g.toml").write_text(GRAPH)
    (tmp_path / "t.toml").write_text(TEMPLATE)
    graph, template = (everycalc.report.to_json(everycalc.solve(everycalc.load(tmp_path / f)))
                       for f in ("g.toml", "t.toml"))
    assert graph["transient"] == template["transient"]
    assert graph["transient"]["supply_limit"]["held"][0][0] == 0.0


@pytest.mark.engine_free
@pytest.mark.parametrize("limits", ['supply_current_limit = "30 A"',
                                    'smart_stall_limit = "60 A"\nsmart_free_limit = "30 A"\n'
                                    'smart_limit_rpm = "2000 rpm"\nsupply_current_limit = "40 A"'])
def test_fmu_takes_the_limits_and_reproduces_idas(limits):
    """The limits are parameters like the stator limit: the Kraken elevator with them
    exported, its Model Exchange and Co-Simulation within 1e-6 and 1e-5 of range of IDAS."""
    from fmpy import simulate_fmu

    from everycalc.fmu import export_fmu

    from .fmu_helpers import OUTPUTS, _DIR, idas_on, mechanism, run_time, worst
    keep = 'stator_current_limit = "80 A"' if limits.startswith("supply") else ""
    mech = mechanism("elevator_kraken", **{'stator_current_limit = "80 A"': keep + "\n" + limits})
    path = str(export_fmu(mech, _DIR / f"limits_{abs(hash(limits))}.fmu"))
    stop = run_time(mech)
    me = simulate_fmu(path, stop_time=stop, output=OUTPUTS, fmi_type="ModelExchange", relative_tolerance=1e-10,
                      output_interval=0.01)
    ref = idas_on(mech, me["time"])
    assert max(worst(me, ref).values()) < 1e-6, worst(me, ref)
    cs = simulate_fmu(path, stop_time=stop, output=OUTPUTS, fmi_type="CoSimulation", output_interval=0.01)
    assert max(worst(cs, ref).values()) < 1e-5, worst(cs, ref)
    assert max(me["supply_current"]) <= 2 * (30.0 if keep else 40.0) * (1 + 1e-6)
    if keep:   # held over many samples
        assert max(me["supply_current"]) == pytest.approx(2 * 30.0, rel=1e-6)
