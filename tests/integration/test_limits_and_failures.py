"""Current limits braking, a collapsing bus, reversing motion: results with reasons, checked
against closed forms, and never an exception."""
import itertools
import json
import math

import numpy as np
import pytest

import everycalc
from everycalc.components.base import SOFTNESS
from everycalc.simulate.evaluate import Evaluator
from everycalc.simulate.idas import integrators
from everycalc.simulate.transient import Simulator
from tests.cli_process import run_cli
from tests.conftest import MODELS

# Every test here through both paths, the compiled loop and IDAS (tests/conftest.py),
# but those marked engine_free: they run no transient, or compare the two engines themselves.
pytestmark = pytest.mark.usefixtures("both_paths")

KRAKEN = dict(free_speed=6000 * 2 * math.pi / 60, stall_torque=7.09, stall_current=366.0, free_current=2.0)


def drive(count=4, ratio=6.75, resistance=0.03, limit=80.0, target=None, **load):
    return {"name": "drive", "kind": "linear", "motor": dict(KRAKEN, count=count), "gearbox": {"ratio": ratio},
            "battery": {"resistance": resistance}, "controller": {"stator_current_limit": limit},
            "drive": {"diameter": 0.1016}, "load": {"mass": 56.7} | load, "target": target or {"distance": 5.0}}


@pytest.mark.engine_free
def test_limited_start_picks_the_bus_voltage_near_the_battery_not_the_collapsed_one():
    # At rest each motor holds 80 A at v_lim = 80 A * 12 V / 366 A.  The bus then solves
    # v^2 - E v + R N I v_lim = 0: the high root is the operating point; the low root (and a
    # full-duty state near 2.6 V) are the brownout the continuation from R = 0 avoids.
    mech = everycalc.Mechanism.from_dict(drive(), si=True)
    ev, p = Evaluator(mech), mech.dae.parameters()
    v_lim = 80 * 12 / 366
    high = (12 + math.sqrt(144 - 4 * 0.03 * 4 * 80 * v_lim)) / 2
    assert ev.at(ev.state(), p, ev.z_at_rest(p))["bus_voltage"] == pytest.approx(high, rel=1e-9)


def test_past_the_fold_the_bus_drops_to_the_full_duty_branch():
    # Under the limit the motors draw N*I*v_lim(w), rising with speed; past E^2/(4R) the
    # battery cannot deliver it: the fold is at v_lim = E^2/(4 R N I), so
    # w/w_free = (v_lim*I_s/V_nom - I) / (I_s - I_f).  There the only consistent state is
    # full duty below the limit with the bus low (seed eq 21 for N motors): a brownout.
    res = everycalc.solve(everycalc.Mechanism.from_dict(drive(), si=True)).transient
    assert res.reached and "brownout" in res.notes[0]
    free = KRAKEN["free_speed"] / 6.75 * 0.0508
    w_rel_fold = (144 / (4 * 0.03 * 4 * 80) * 366 / 12 - 80) / (366 - 2)
    bus, speed = res.traces["bus_voltage"], res.traces["speed"]
    j = int(np.argmax(-np.diff(bus)))           # the jump: two samples at one time
    assert res.traces["time"][j] == res.traces["time"][j + 1]
    # Located to 1e-9 of its time: the speed there is the fold's, and the bus just
    # before is at the battery's maximum-power point E/2 (it falls as sqrt(t_fold - t)).
    assert speed[j + 1] == pytest.approx(w_rel_fold * free, rel=1e-6)
    assert bus[j] == pytest.approx(12 / 2, rel=1e-4)
    w_rel = speed[j + 1] / free
    full_duty = (12 + 0.03 * 4 * (366 - 2) * w_rel) / (1 + 0.03 * 4 * 366 / 12)
    assert bus[j + 1] == pytest.approx(full_duty, rel=1e-9)
    assert res.min_bus_voltage == pytest.approx(full_duty, rel=1e-9)
    assert f"bus drops from {6:.4g} V to {full_duty:.4g} V" in res.notes[0]


@pytest.mark.parametrize("resistance", [0.01, 0.03, 0.038, 0.04, 0.05, 0.08, 0.09, 0.1, 0.15])
def test_lowest_bus_and_peak_battery_current_over_battery_resistance(resistance):
    # models/elevator_kraken.toml (2 Kraken X60, 80 A limit, E = 12.5 V) on worse
    # batteries.  Under the limit the motors need v_lim(w) = (I + (I_s - I_f) w_rel) V_nom/I_s
    # and the bus is the high root of v^2 - E v + R N I v_lim = 0.  The limit lets go
    # where v_lim reaches the bus, at E - R N I, if that is above E/2 (R N I < E/2);
    # otherwise the root folds first, at v_lim = E^2/(4 R N I): a brownout to full duty,
    # bus (E + R N (I_s - I_f) w_rel)/(1 + R N I_s/V_nom) (eq 21 for N motors).  Past
    # R = E^2/(4 N I v_lim(0)) = 0.093 ohm the limit cannot be fed even at rest.
    # (At 0.05 and 0.08 ohm the figures printed were the limited branch's, 7.4 V and
    # 102 A, 7.7 V and 60 A, with no word of a brownout.)
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    res = everycalc.solve(mech, **{"battery.resistance": resistance}).transient
    i_s, i_f, v_nom, n, lim, e = 366.0, 2.0, 12.0, 2, 80.0, 12.5   # Kraken X60 (WPILib), the file
    full_duty = lambda w_rel: (e + resistance * n * (i_s - i_f) * w_rel) / (1 + resistance * n * i_s / v_nom)  # noqa: E731
    if resistance * n * lim < e / 2:
        bus = e - resistance * n * lim
        # No fold; a bus under the roboRIO 2's 6.75 V (0.038 ohm: 6.42 V) is noted (issue 17).
        assert [n for n in res.notes if "roboRIO" not in n] == []
        assert any("roboRIO 2 browns out" in n for n in res.notes) == (bus < 6.75)
    elif e**2 >= 4 * resistance * n * lim * lim * v_nom / i_s:
        w_rel = (e**2 / (4 * resistance * n * lim) * i_s / v_nom - lim) / (i_s - i_f)
        bus = full_duty(w_rel)
        assert "brownout" in res.notes[0] and f"from {e / 2:.4g} V to {bus:.4g} V" in res.notes[0]
    else:
        bus = full_duty(0.0)
        assert "starts in brownout" in res.notes[0]
    assert res.reached
    assert res.min_bus_voltage == pytest.approx(bus, rel=2 * SOFTNESS)
    assert res.peak_supply_current == pytest.approx((e - bus) / resistance, rel=2 * SOFTNESS)


def test_a_battery_that_cannot_feed_the_limit_at_rest_starts_in_brownout():
    # 0.2 ohm: E^2/(4R) = 195 W is less than the 420 W the limit asks at rest, so the
    # start is on the full-duty branch, bus at E / (1 + R*N*I_s/V_nom).
    mech = everycalc.Mechanism.from_dict(drive(count=2, resistance=0.2), si=True)
    ev, p = Evaluator(mech), mech.dae.parameters()
    bus = ev.at(ev.state(), p, ev.z_at_rest(p))["bus_voltage"]
    assert bus == pytest.approx(12 / (1 + 0.2 * 2 * 366 / 12), rel=1e-9)
    assert everycalc.solve(mech).transient.reached


@pytest.mark.engine_free
def test_a_limit_cannot_hold_braking_current_beyond_the_bus_voltage():
    # Back-driven faster than free speed, the motor's back-EMF exceeds the bus: holding -limit
    # would need a terminal voltage above the bus, which an H-bridge cannot apply.  It stops
    # at the bus voltage, and the current is what the motor draws there (seed eq 17).
    mech = everycalc.Mechanism.from_dict(drive(count=1, resistance=0.0, limit=20.0), si=True)
    ev, p = Evaluator(mech), mech.dae.parameters()
    v = 1.5 * KRAKEN["free_speed"] / 6.75 * 0.0508
    out = ev.at(ev.state(speed=v), p, guess=ev.z_at_rest(p))
    expected = 366 * 12 / 12 - (366 - 2) * 1.5
    # The bound is rounded outward by SOFTNESS of the bus voltage: at most 1e-6 * 12 V more,
    # which is 366 A / 12 V of current per volt.
    assert out["motor_current"] == pytest.approx(expected, abs=366 / 12 * SOFTNESS * 12 * 1.01)
    assert out["motor_current"] < -20


@pytest.mark.parametrize("limit,rate", [(5, 200), (10, 2000), (40, 20000)])
def test_spring_against_a_limited_drive_rests_at_the_limited_stall_force(limit, rate):
    spec = {"name": "spring", "kind": "linear", "motor": dict(KRAKEN), "gearbox": {"ratio": 50},
            "controller": {"stator_current_limit": limit}, "drive": {"diameter": 0.0508},
            "load": {"mass": 5.0, "spring_rate": rate, "spring_preload": 10.0}, "target": {"distance": 1.0}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    # At stall under the limit: V = I*V_nom/I_s, torque = T_s*(I - I_f*V/V_nom)/(I_s - I_f).
    v = limit * 12 / 366
    stall = 50 * 7.09 * (limit - 2 * v / 12) / (366 - 2) / 0.0254
    assert not res.transient.reached and "comes to rest" in res.transient.reason
    assert res.transient.traces["position"][-1] == pytest.approx((stall - 10) / rate, rel=1e-5)


# Each case once, through the compiled loop's attempt and, where it declines, IDAS: a declined run
# goes on in IDAS exactly as under EVERYCALC_NATIVE=0 (transient.Simulator.run), so its result is
# IDAS's; only where the loop takes a case does IDAS run it again on its own.  (Through both_paths
# every declined case was integrated twice, 14 s of the suite.)
REVERSING = list(itertools.product([0.3, 1.1], [500, 5000], [None, 40], ["distance", "speed"]))


@pytest.mark.engine_free  # it runs both engines itself
@pytest.mark.parametrize("mu, rate, limit, target", REVERSING,
                         ids=[f"mu{mu}-k{rate}-limit{limit}-{target}" for mu, rate, limit, target in REVERSING])
def test_reversing_motion_with_traction_springs_and_limits_obeys_force_and_energy_bounds(mu, rate, limit, target,
                                                                                     monkeypatch):
    # Case A's drive against a spring: 19 of 24 of these crashed IDAS before the corners
    # were rounded and the Newton scales matched.  The drive force never exceeds
    # F = min(stall force under the limit, mu*m*g); at stall under a limit the terminal
    # voltage is I*V_nom/I_s, so the stall force is N*ratio*eff*tau_s*min(1, I/I_s)/r
    # (seed eq 15 at w = 0).  From rest against a spring k: by energy s <= 2F/k and
    # v <= F/sqrt(k*m) on the way.  At rest the gearbox holds (issue 17 item 5): the spring's
    # force at least F (else the drive moves it on) and at most what holds it, the stall force
    # through the gearbox backwards (over eta*eta_back, eta_back = eta) or the traction cap.
    ratio, r, m = (40 / 12) * (40 / 14) * (22 / 15), 0.0508, 154 * 0.45359237
    target = {"distance": 3.0} if target == "distance" else {"speed": 1.0}
    spec = {"name": "a", "kind": "linear", "motor": {"free_speed": "5330 rpm", "stall_torque": 2.41,
            "stall_current": 131, "free_current": 2.7, "count": 2},
            "gearbox": {"stages": [[12, 40], [14, 40], [15, 22]], "efficiency": 0.9},
            "drive": {"diameter": "4 in"}, "load": {"mass": "154 lb", "spring_rate": rate},
            "traction": {"friction_coefficient": mu}, "target": target}
    if limit:
        spec["controller"] = {"stator_current_limit": limit}
    mech = everycalc.Mechanism.from_dict(spec, si=True)
    # mu 0.3 against k 5000 swings on until IDAS's work budget ends the run (1,203 swings in 893 s
    # with the budget's 300,000 steps, 2-2.7 s a case): a fifth of it samples ~240 swings, the
    # same bounds and the same reason, in a fifth of the time.
    monkeypatch.setattr(integrators, "MAX_STEPS", integrators.MAX_STEPS // 5)
    sim = Simulator(mech, compiled=True)
    runs = [sim.run()]
    if sim.compiled_last:
        runs.append(Simulator(mech, compiled=False).run())
    force = min(2 * ratio * 0.9 * 2.41 * min(1.0, (limit or 131) / 131) / r, mu * m * 9.80665)
    holds = min(2 * ratio * 2.41 * min(1.0, (limit or 131) / 131) / (0.9 * r), mu * m * 9.80665)
    for res in runs:
        s, v = res.traces["position"], res.traces["speed"]
        assert np.all(np.isfinite(v)), spec
        assert s.max() <= 2 * force / rate * (1 + 1e-6) and v.max() <= force / math.sqrt(rate * m) * (1 + 1e-6)
        if res.reached:
            assert "speed" in target and res.final_speed == pytest.approx(1.0, rel=1e-9)
        elif "comes to rest" in res.reason or "settles" in res.reason:
            assert force * (1 - 1e-6) <= rate * s[-1] <= holds * (1 + 1e-6), spec
        else:
            assert "oscillating" in res.reason, (spec, res.reason)


def test_a_periodic_motion_that_never_reaches_its_speed_ends_with_a_reason():
    spec = {"name": "spin", "kind": "rotary", "motor": {"name": "NEO"}, "gearbox": {"ratio": 20},
            "load": {"mass": 2.0, "cg_distance": 0.3, "gravity": True}, "target": {"speed": "300 rpm"}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    assert not res.reached and "not reached within" in res.reason


def test_rotary_traction_caps_the_torque():
    spec = {"name": "roller", "kind": "rotary", "motor": {"name": "NEO"}, "gearbox": {"ratio": 5},
            "load": {"inertia": 0.01}, "traction": {"friction_coefficient": 0.5, "normal_force": 20.0,
                                                     "radius": 0.05}, "target": {"speed": "1000 rpm"}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    assert res.steady_state.stall_load == pytest.approx(0.5 * 20 * 0.05, rel=1e-9)
    # Slipping from rest at the cap: constant acceleration cap/J until the drive can follow.
    t = res.transient.traces["time"]
    early = t < 0.5 * res.transient.time_to_target
    w = res.transient.traces["speed"][early]
    assert w[-1] / t[early][-1] <= 0.5 / 0.01 * (1 + 1e-6)


def test_the_command_line_reports_a_brownout_quietly(write_toml):
    text = """name = "brownout"\nkind = "linear"\n[motor]\nname = "Kraken X60"\ncount = 4\n[gearbox]\nratio = 6.75
[battery]\nresistance = "0.03 ohm"\n[controller]\nstator_current_limit = "80 A"\n[drive]\ndiameter = "4 in"
[load]\nmass = "125 lb"\n[target]\ndistance = "5 m"\n"""
    proc = run_cli(["solve", write_toml(text)], timeout=60)   # a real process (tests/cli_process.py)
    # The solver's failed Newton iterations on the folding branch are not the user's to read.
    assert proc.returncode == 0 and proc.stderr == ""
    assert "(brownout)" in proc.stdout
    as_json = run_cli(["solve", "--json", write_toml(text)], timeout=60)
    assert any("(brownout)" in n for n in json.loads(as_json.stdout)["notes"])


@pytest.mark.parametrize("ratio", [10.0, 100.0, 1e5])
def test_the_peak_when_a_limit_lets_go_is_found_even_between_the_first_grid_points(ratio):
    # Under the limit the supply current N*I*v_out/v_bus rises with speed until v_out
    # reaches v_bus: there it is N*I exactly, and the bus is at its lowest, E - R*N*I.
    # A fast, light mechanism lets go long before the first output point; at 1e5:1
    # it lets go 1e-10 s into a run of hours.
    spec = drive(count=2, ratio=ratio, resistance=0.02, limit=80.0, target={"distance": 1.0})
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    # A kink, met on grids refined ~50x a level, rounded by SOFTNESS (1e-6) in the model.
    assert res.peak_supply_current == pytest.approx(2 * 80, rel=2 * SOFTNESS)
    assert res.min_bus_voltage == pytest.approx(12 - 0.02 * 2 * 80, rel=2 * SOFTNESS)
    assert res.peak_supply_current <= 2 * 80 * (1 + 1e-9)


def test_the_peak_of_a_slow_limited_arm_is_the_limit_letting_go():
    # models/arm_neo.toml at 60000:1: the limit lets go 4e-8 s into a 213 s swing
    # (the peak printed was 63.1 A, where the true one is N*I = 80 A).
    mech = everycalc.load(MODELS / "arm_neo.toml")
    res = everycalc.solve(mech, **{"gearbox.ratio": 6e4}).transient
    assert res.reached
    assert res.peak_supply_current == pytest.approx(2 * 40, rel=2 * SOFTNESS)
    assert res.min_bus_voltage == pytest.approx(12 - 0.02 * 2 * 40, rel=2 * SOFTNESS)


@pytest.mark.parametrize("ratio", [30.0, 60.0, 100.0])
def test_an_arms_peaks_searched_in_speed_are_the_refinements_in_time_or_beyond(ratio):
    # Gravity acts on an arm's acceleration alone: its currents and bus are functions of the
    # speed, which rises all the way to the target, so their peaks are searched in speed, with
    # no re-integration.  The refinement in time, a second method, closes in on the same kink
    # (the limit letting go) to REFINE_RTOL, from inside: the search's is the more extreme.
    # (From 150:1 the arm slows as it nears the top, and its peaks are refined in time.)  IDAS's
    # time windows both times (the compiled run searches its own samples in speed the same way).
    mech = everycalc.load(MODELS / "arm_neo.toml")
    sim = everycalc.Simulator(mech, compiled=False)
    p = mech.dae.parameters(**{"gearbox.ratio": ratio})
    searched = sim.run(p)
    sim.currents_of_speed = False
    refined = sim.run(p)
    assert searched.reached and searched.time_to_target == refined.time_to_target
    assert len(searched.traces["time"]) < len(refined.traces["time"])  # no samples added in time
    assert searched.peak_supply_current == pytest.approx(refined.peak_supply_current, rel=3e-9)
    assert searched.peak_supply_current >= refined.peak_supply_current * (1 - 1e-15)
    assert searched.min_bus_voltage == pytest.approx(refined.min_bus_voltage, rel=3e-9)
    assert searched.min_bus_voltage <= refined.min_bus_voltage * (1 + 1e-15)
    assert searched.peak_supply_current == pytest.approx(2 * 40, rel=2 * SOFTNESS)  # N*I where it lets go
    assert searched.min_bus_voltage == pytest.approx(12 - 0.02 * 2 * 40, rel=2 * SOFTNESS)


def test_a_battery_current_spiking_inside_the_first_refined_interval_is_found():
    # An independent review's case: four NEOs at 2356:1 on an arm, a 2.6 A limit.  The arm is at
    # speed 0.7 ms in, the limit lets go on the way, and the battery current spikes to N*I_lim
    # and falls back to 6.8 A inside the first interval of the first refinement: the run read
    # 6.8 A (its speed then sags as the arm rises, so the peaks are refined in time).
    neo = dict(free_speed=594.3893300591889, stall_torque=2.6, stall_current=105.0, free_current=1.8, count=4)
    spec = {"name": "arm", "kind": "rotary", "motor": neo, "gearbox": {"ratio": 2356.0415654566477, "efficiency": 1.0},
            "battery": {"resistance": 0.000150922179329676, "voltage": 11.26837001581944},
            "controller": {"stator_current_limit": 2.604628747057934},
            "load": {"mass": 0.8524279104746324, "cg_distance": 0.23180647877101496, "gravity": True,
                     "start_angle": -0.6649189622158502}, "target": {"angle": 2.2654311428517704}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    assert res.reached
    assert res.peak_supply_current == pytest.approx(4 * 2.604628747057934, rel=2 * SOFTNESS)


def test_a_limit_letting_go_just_before_the_target_has_its_peak():
    # An independent review's case: five NEOs at 205:1 on an arm at duty 0.57, a 2 A limit
    # that lets go in the last interval before the target.  There the battery current peaks at
    # N*I_lim*duty (the terminal voltage duty*v_bus where the limit lets go); neither sample of
    # that interval showed it, and the run read 0.64% low.
    neo = dict(free_speed=594.3893300591889, stall_torque=2.6, stall_current=105.0, free_current=1.8, count=5)
    limit, duty = 1.9955497851496422, 0.5706808451189871
    spec = {"name": "arm", "kind": "rotary", "motor": neo, "gearbox": {"ratio": 205.51981393200714, "efficiency": 1.0},
            "battery": {"resistance": 0.0007742581808134106, "voltage": 12.362207428676859},
            "controller": {"stator_current_limit": limit, "duty": duty},
            "load": {"mass": 1.2479777560309404, "cg_distance": 0.4978243457273504, "gravity": True,
                     "start_angle": -2.724333364358496}, "target": {"angle": 0.011487871890069749}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    assert res.reached
    assert res.peak_supply_current == pytest.approx(5 * limit * duty, rel=2 * SOFTNESS)


# Cases from the third review's sweep against its own reference (a branch state machine in
# scipy), each a figure that used to be wrong with no warning.

def test_a_speed_target_under_the_limit_is_the_closed_form_even_with_a_fold_ahead():
    # Under the limit I each motor gives tau = (tau_s/I_s)*(I - I_f*w/w_free) (seed eqs 15-17
    # at I): with a lift's weight, m dv/dt = a0*m - b*m*v, so t = -ln(1 - b v*/a0)/b.  The
    # battery (0.2 ohm) folds just after the target; marching up to the fold once ran past
    # the target and the time came out 7% early.
    n, g, eta, r, m, lim = 2, 10.0, 0.85, 0.022225, 30.0, 40.0
    ts, i_s, i_f, wf = KRAKEN["stall_torque"], KRAKEN["stall_current"], KRAKEN["free_current"], KRAKEN["free_speed"]
    spec = {"name": "lift", "kind": "linear", "motor": dict(KRAKEN, count=n), "gearbox": {"ratio": g, "efficiency": eta},
            "battery": {"voltage": 12.5, "resistance": 0.2}, "controller": {"stator_current_limit": lim},
            "drive": {"radius": r}, "load": {"mass": m, "gravity": True}, "target": {"speed": 0.12787296}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    a0 = n * g * eta * ts * lim / (i_s * r * m) - 9.80665
    b = n * g * eta * ts * i_f * g / (i_s * r**2 * wf * m)
    assert res.reached and res.notes == []
    assert np.all(np.abs(res.traces["motor_current"] - lim) <= 1e-6 * lim)   # limited all the way
    assert res.time_to_target == pytest.approx(-math.log(1 - b * 0.12787296 / a0) / b, rel=1e-8)
    assert np.all(np.diff(res.traces["time"]) >= 0) and res.traces["time"][-1] == res.time_to_target


@pytest.mark.parametrize("ratio,distance", [(3.0, 40.0), (5.0, 15.0), (7.5, 3.0)])
def test_a_brownout_at_speed_finds_the_full_duty_state(ratio, distance):
    # Seed Case C's combined CIMs on a 0.2 ohm battery with a 20 A limit: the limited
    # branch folds at speed, where Newton from z = 0 on the full battery resistance
    # diverged, and the run stopped as "the bus voltage collapses".
    mc = dict(free_speed=556.0619, stall_torque=4.86, stall_current=266.0, free_current=5.4)
    spec = {"name": "sprint", "kind": "linear", "motor": dict(mc, count=2), "gearbox": {"ratio": ratio, "efficiency": 0.9},
            "battery": {"resistance": 0.2}, "controller": {"stator_current_limit": 20.0},
            "drive": {"radius": 0.0635}, "load": {"mass": 150.0}, "target": {"distance": distance}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    n, e, rr, lim, i_s, i_f = 2, 12.0, 0.2, 20.0, 266.0, 5.4
    w_rel = (e**2 / (4 * rr * n * lim) * i_s / 12 - lim) / (i_s - i_f)
    bus = (e + rr * n * (i_s - i_f) * w_rel) / (1 + rr * n * i_s / 12)
    assert res.reached, res.reason
    assert "brownout" in res.notes[0] and f"from {e / 2:.4g} V to {bus:.4g} V" in res.notes[0]
    assert res.min_bus_voltage == pytest.approx(bus, rel=2 * SOFTNESS)


def test_a_limit_letting_go_inside_the_first_interval_is_found_though_a_later_sample_is_higher():
    # 200:1 lift on a spring, no battery resistance: the limit lets go 6.5e-5 s in (supply
    # N*I = 80 A there), and the spring makes the current rise again later, above the start.
    spec = {"name": "lift", "kind": "linear", "motor": dict(KRAKEN, count=2), "gearbox": {"ratio": 200.0, "efficiency": 0.85},
            "battery": {"voltage": 12.5}, "controller": {"stator_current_limit": 40.0}, "drive": {"radius": 0.022225},
            "load": {"mass": 11.34, "gravity": True, "spring_rate": 5000.0}, "target": {"distance": 0.2}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    assert res.peak_supply_current == pytest.approx(2 * 40.0, rel=2 * SOFTNESS)


def case_a_drive(ratio, resistance, mass):
    """Seed Case A's CIMs behind a 60 A limit, 0.5 m to go."""
    return {"name": "a", "kind": "linear", "motor": {"free_speed": "5330 rpm", "stall_torque": 2.41,
            "stall_current": 131, "free_current": 2.7, "count": 2}, "gearbox": {"ratio": ratio, "efficiency": 0.9},
            "battery": {"resistance": resistance}, "controller": {"stator_current_limit": 60.0},
            "drive": {"diameter": "4 in"}, "load": {"mass": mass}, "target": {"distance": 0.5}}


def test_a_limit_letting_go_just_as_the_bus_reaches_half_the_emf():
    # R*N*I = E/2 exactly: release and fold coincide, a cusp IDAS cannot cross in one go.
    res = everycalc.solve(everycalc.Mechanism.from_dict(case_a_drive(1396.8, 0.05, 69.85), si=True)).transient
    assert res.peak_supply_current == pytest.approx(120.0, rel=2 * SOFTNESS)
    assert res.min_bus_voltage == pytest.approx(6.0, rel=2 * SOFTNESS)


def test_a_brownout_at_rest_is_noted_though_newton_lands_on_full_duty_directly():
    # E^2 = 144 < 4 R N I v_lim = 4*0.12*2*60*(60*12/131): no limited state at rest.
    res = everycalc.solve(everycalc.Mechanism.from_dict(case_a_drive(69.84, 0.12, 30.0), si=True)).transient
    assert any("starts in brownout" in n for n in res.notes)
    assert res.min_bus_voltage == pytest.approx(12 / (1 + 0.12 * 2 * 131 / 12), rel=1e-9)


def test_a_limit_out_of_reach_through_plain_sag_is_not_a_brownout():
    # models/arm_neo.toml with a 100 A limit: stalled at full duty the two NEOs would draw
    # 105 A each at 12 V, but the sag (bus E/(1 + R N I_s/V_nom) = 8.89 V, above E/2) keeps
    # them at 78 A, under the limit: ordinary sag, no brownout note.
    mech = everycalc.load(MODELS / "arm_neo.toml")
    res = everycalc.solve(mech, **{"controller.current_limit": 100.0}).transient
    assert res.reached and res.notes == []
    assert res.min_bus_voltage == pytest.approx(12 / (1 + 0.02 * 2 * 105 / 12), rel=1e-9)
