"""Arms, springs, unreachable targets and monotone properties, each against something independent."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import everycalc
from tests.conftest import MODELS, RPM
from tests.integration.test_electrical import hand_model

# Every test here through both paths, the compiled loop and IDAS (tests/conftest.py),
# but those marked engine_free: they run no transient, or compare the two engines themselves.
# One worker runs the module (pyproject: --dist loadgroup): its module-scoped scipy references (swing,
# spin) are computed once, not once a worker.
pytestmark = [pytest.mark.usefixtures("both_paths"), pytest.mark.xdist_group("mechanisms")]

G0 = 9.80665
NEO = dict(free_speed=5676 * RPM, stall_torque=2.6, stall_current=105.0, free_current=1.8)


def passed(drive: float, w: float, eta: float = 0.9) -> float:
    """The torque at the gearbox's output by the direction of power (issue 17 item 5, eta_back =
    eta by default), ``drive`` the seed's G*eta*tau_in: that where the motors drive (drive*w >= 0),
    G*tau_in/eta_back where the load drives them back (past the top gravity swings the arm above
    the motors' free speed; their torque brakes)."""
    return drive if drive * w >= 0 else drive / (eta * eta)


def arm(start_deg=-30.0, target_deg=120.0, mass=5.0, cg=0.4, ratio=60.0, count=2, **load):
    return {"name": "arm", "kind": "rotary", "motor": dict(NEO, count=count),
            "gearbox": {"ratio": ratio, "efficiency": 0.9},
            "load": {"mass": mass, "cg_distance": cg, "gravity": True, "start_angle": math.radians(start_deg)}
            | load, "target": {"angle": math.radians(target_deg)}}


@pytest.mark.parametrize("start_deg,target_deg", [(-30.0, 120.0), (-120.0, 400.0)])
def test_arm_time_to_angle_matches_scipy(start_deg, target_deg):
    # The second swings over the top and on round: past the top gravity drives the arm
    # above the motors' free speed, and the current changes sign (the gearbox back-driven).
    res = everycalc.solve(everycalc.Mechanism.from_dict(arm(start_deg, target_deg), si=True))
    j, stall, wf = 5.0 * 0.4**2, 2 * 60 * 0.9 * 2.6, NEO["free_speed"]

    def rhs(t, y):  # y = (angle travelled, speed); default inertia m*d^2
        drive = passed(stall * (1 - 60 * y[1] / wf), y[1])
        return [y[1], (drive - 5.0 * G0 * 0.4 * math.cos(math.radians(start_deg) + y[0])) / j]
    hit = lambda t, y: y[0] - math.radians(target_deg)  # noqa: E731
    hit.terminal = True
    ref = solve_ivp(rhs, (0, 10), [0, 0], method="DOP853", rtol=1e-12, atol=1e-12, events=hit).t_events[0][0]
    assert res.transient.time_to_target == pytest.approx(ref, rel=1e-7)


def test_a_limited_arm_on_a_sagging_battery_swings_on_round_through_regeneration():
    # models/arm_neo.toml (2 NEOs, 0.02 ohm, 40 A limit) started lower and sent 400 deg:
    # IDAS's consistent-initialisation step used to fail where the current crosses zero.
    # Reference: the seed's electrical equations by hand (tests/integration/test_electrical.py,
    # with r = 1 so that its "speed" is the output's angular speed) and DOP853.
    spec = arm(-120.0, 400.0) | {"battery": {"resistance": 0.02}, "controller": {"stator_current_limit": 40.0}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    _, electrical = hand_model(0.02, 40.0, 2, vb=12.0, ratio=60.0, eff=0.9, r=1.0)

    def rhs(t, y):
        drive = passed(2 * 60 * 0.9 * electrical(y[1])[3], y[1])
        return [y[1], (drive - 5.0 * G0 * 0.4 * math.cos(math.radians(-120) + y[0])) / (5.0 * 0.4**2)]
    hit = lambda t, y: y[0] - math.radians(400)  # noqa: E731
    hit.terminal = True
    ref = solve_ivp(rhs, (0, 10), [0, 0], method="DOP853", rtol=1e-12, atol=1e-12, events=hit).t_events[0][0]
    assert res.reached, res.reason
    assert min(res.traces["motor_current"]) < 0 < max(res.traces["motor_current"])
    assert res.time_to_target == pytest.approx(ref, rel=1e-7)


def test_arm_too_weak_comes_to_rest_where_gravity_equals_stall():
    # Stall torque 0.9 * m*g*d: from 60 deg below horizontal the arm rises past where
    # m*g*d*cos(angle) equals the stall torque, short of the horizontal, and comes to rest a few
    # degrees on (a light arm: small inertia).  There the gearbox holds it, as LossyGear sticks:
    # gravity is within the band at rest, under the stall torque through the gearbox backwards
    # (over eta*eta_back: 1.11 m*g*d), where the seed's gearbox let it fall back and swing about
    # the balance.  Reference: the swing up to its first rest by DOP853.
    weight_moment = 5.0 * G0 * 0.4
    ratio = 0.9 * weight_moment / (2 * 0.9 * 2.6)
    spec = arm(start_deg=-60, target_deg=90, ratio=ratio, inertia=0.002)
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    assert not res.transient.reached
    assert "comes to rest" in res.transient.reason
    stall, wf = 0.9 * weight_moment, NEO["free_speed"]

    def rhs(t, y):
        return [y[1], (stall * (1 - ratio * y[1] / wf) - weight_moment * math.cos(math.radians(-60) + y[0])) / 0.002]
    still = lambda t, y: y[1] if t > 0 else 1.0  # noqa: E731
    still.terminal, still.direction = True, -1
    ref = solve_ivp(rhs, (0, 10), [0, 0], method="DOP853", rtol=1e-12, atol=1e-12, events=still)
    rest = ref.y_events[0][0][0]     # angle travelled
    assert math.radians(-60) + rest > -math.acos(0.9)           # past the balance
    assert weight_moment * math.cos(math.radians(-60) + rest) < stall / 0.81   # within the band: held
    # EveryCalc's holding law (components/rotational.py LossyGearbox) holds w + T*der(w) at zero
    # in the band, T = 1 ms: a stop starts to decay where w/T falls to the deceleration, then
    # w = w_s*exp(-t/T) travels w_s*T more, where LossyGear stops at its rate: a*T^2 at most later.
    T = 1e-3
    onset = lambda t, y: y[1] / T + rhs(t, y)[1]  # noqa: E731
    onset.terminal, onset.direction = True, -1
    held = solve_ivp(rhs, (0, 10), [0, 0], method="DOP853", rtol=1e-12, atol=1e-12, events=onset)
    angle_s, w_s = held.y_events[0][0]
    got = res.transient.traces["position"][-1]
    assert got == pytest.approx(angle_s + w_s * T, rel=1e-6)
    assert 0 < got - rest < -rhs(0, [rest, 0.0])[1] * T**2


def test_spring_comes_to_rest_at_force_balance():
    spec = {"name": "spring", "kind": "linear", "motor": {"name": "BAG"}, "gearbox": {"ratio": 50},
            "drive": {"radius": 0.0254}, "load": {"mass": 5, "spring_rate": 2000, "spring_preload": 100},
            "target": {"distance": 0.75}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    stall = 50 * 0.43 / 0.0254                     # N: BAG stall through 50:1 on a 1 in radius
    assert res.steady_state.stall_load == pytest.approx(stall, rel=1e-12)
    assert not res.transient.reached and "comes to rest" in res.transient.reason
    assert res.transient.traces["position"][-1] == pytest.approx((stall - 100) / 2000, rel=1e-6)


def test_load_above_stall_is_not_reached_and_says_why():
    spec = {"name": "heavy", "kind": "linear", "motor": {"name": "BAG"}, "gearbox": {"ratio": 100, "efficiency": 0.8},
            "drive": {"diameter": "2 in"}, "load": {"mass": "154 lb", "force": "310 lbf"},
            "target": {"distance": "12 in"}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    assert not res.transient.reached and res.transient.time_to_target is None
    assert "cannot start" in res.transient.reason and "lbf" in res.transient.reason
    assert res.steady_state.loaded_speed == 0.0


def test_speed_above_the_running_speed_is_not_reached():
    spec = {"name": "fly", "kind": "rotary", "motor": {"name": "Falcon 500"}, "gearbox": {"ratio": 0.5},
            "load": {"inertia": 0.003}, "target": {"speed": "13000 rpm"}}   # free speed 12760 rpm
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    assert not res.transient.reached and "settles at" in res.transient.reason
    # No load: it settles at the free speed, 6380 rpm / 0.5 (free current costs no torque).
    assert res.transient.final_speed == pytest.approx(6380 * RPM / 0.5, rel=1e-6)


def test_time_falls_as_voltage_rises_without_rebuilding():
    mech = everycalc.load(MODELS / "case_b_elevator.toml")
    sim = everycalc.Simulator(mech)
    times = [sim.run(mech.dae.parameters(**{"battery.voltage": v})).time_to_target for v in (10, 11, 12, 13)]
    assert all(a > b for a, b in zip(times, times[1:]))
    assert times[2] == pytest.approx(1.777, abs=0.0005)


@pytest.mark.engine_free
@pytest.mark.parametrize("count,ratio", [(1, 100), (2, 100), (1, 50), (3, 70)])
def test_stall_load_scales_with_count_and_ratio(count, ratio):
    spec = {"name": "b", "kind": "linear", "motor": {"name": "BAG", "count": count},
            "gearbox": {"ratio": ratio, "efficiency": 0.8}, "drive": {"diameter": "2 in"},
            "load": {"mass": "10 lb"}, "target": {"distance": "12 in"}}
    ss = everycalc.steady_state(everycalc.Mechanism.from_dict(spec, si=True))
    assert ss.stall_load == pytest.approx(count * ratio * 0.8 * 0.43 / 0.0254, rel=1e-12)


def test_case_a_starts_at_the_traction_limit():
    res = everycalc.solve(everycalc.load(MODELS / "case_a_drivetrain.toml"))
    # The wheels slip from rest, so the starting current is JVN's "pushing current":
    # seed eq 2 at the torque mu*W*r / (N*G*eta) per motor.
    ratio = 40 / 12 * 40 / 14 * 22 / 15
    torque = 1.1 * 154 * 0.45359237 * G0 * 0.0508 / (2 * ratio * 0.9)
    pushing = (131 - 2.7) * torque / 2.41 + 2.7
    assert res.transient.peak_current == pytest.approx(pushing, rel=1e-6)
    assert res.steady_state.traction_limited_current == pytest.approx(pushing, rel=1e-6)
    # Speed never falls, but for noise at the integrator tolerance (1e-8 of the free speed).
    assert np.all(np.diff(res.transient.traces["speed"]) >= -1e-8 * res.steady_state.free_speed)


def test_a_mass_override_moves_the_traction_limit_with_the_weight():
    # Case A's normal force defaults to the robot's weight, bound to load.mass.  At the
    # traction limit each motor gives tau = mu*m*g*r / (N*ratio*eff) and draws, by seed
    # eq 16, I = (I_s - I_f)*tau/tau_s + I_f.
    mech = everycalc.load(MODELS / "case_a_drivetrain.toml")
    ratio = (40 / 12) * (40 / 14) * (22 / 15)
    for mass in (35.0, 69.85, 90.0):
        tau = 1.1 * mass * G0 * 0.0508 / (2 * ratio * 0.9)
        expected = (131 - 2.7) * tau / 2.41 + 2.7
        ss = everycalc.solve(mech, **{"load.mass": mass}).steady_state
        assert ss.traction_limited_current == pytest.approx(expected, rel=1e-9)


def test_a_mass_override_moves_an_arms_default_inertia_with_it():
    # The arm's inertia defaults to m*d^2, bound to arm.mass and arm.cg_distance.
    mech = everycalc.Mechanism.from_dict(arm(), si=True)
    for mass, cg in ((3.0, 0.4), (5.0, 0.55)):
        res = everycalc.solve(mech, **{"arm.mass": mass, "arm.cg_distance": cg})
        stall, wf = 2 * 60 * 0.9 * 2.6, NEO["free_speed"]

        def rhs(t, y, m=mass, d=cg):
            drive = stall * (1 - 60 * y[1] / wf)
            return [y[1], (drive - m * G0 * d * math.cos(math.radians(-30) + y[0])) / (m * d**2)]
        hit = lambda t, y: y[0] - math.radians(120)  # noqa: E731
        hit.terminal = True
        ref = solve_ivp(rhs, (0, 10), [0, 0], method="DOP853", rtol=1e-12, atol=1e-12, events=hit).t_events[0][0]
        assert res.transient.time_to_target == pytest.approx(ref, rel=1e-7)


@pytest.fixture(scope="module")
def swing():
    """One NEO lifting a 40 kg arm from hanging: it swings past its balance angle, peaks
    and falls back to rest.  The reference peak and crossing come from DOP853's dense
    output at rtol 1e-13 (its own event search misses a crossing so near a peak)."""
    def rhs(t, y):
        drive = 60 * 0.9 * 2.6 * (1 - 60 * y[1] / NEO["free_speed"])
        return [y[1], (drive - 40 * G0 * 0.5 * math.cos(math.radians(-90) + y[0])) / (40 * 0.5**2)]
    top = lambda t, y: y[1]  # noqa: E731
    top.terminal, top.direction = True, -1
    sol = solve_ivp(rhs, (0, 20), [0, 0], method="DOP853", rtol=1e-13, atol=1e-13, events=top, dense_output=True)
    return sol, sol.t_events[0][0], sol.y_events[0][0][0]


@pytest.mark.parametrize("below", [1e-4, 1e-6, 1e-8])
def test_a_target_just_below_a_swings_peak_is_reached_between_samples(swing, below):
    # Passed and left again within one output interval: sampled, the swing never reaches it.
    sol, t_top, peak = swing
    target = peak - below
    spec = arm(-90.0, 0.0, mass=40.0, cg=0.5, count=1) | {"target": {"angle": target}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    t_ref = brentq(lambda t: sol.sol(t)[0] - target, 0, t_top, xtol=1e-15)
    w = sol.sol(t_ref)[1]
    assert res.reached, res.reason
    # Near the peak the angle creeps: an angle error e moves the time by e/w.  IDAS at
    # rtol 1e-8 keeps e near 1.3e-8 of the angle.
    assert abs(res.time_to_target - t_ref) <= 2e-8 * peak / w
    kappa = target / (w * t_ref)
    assert ("creeps up to the target" in " ".join(res.notes)) == (kappa > 100)


def test_a_target_just_above_a_swings_peak_is_not_reached(swing):
    _, _, peak = swing
    spec = arm(-90.0, 0.0, mass=40.0, cg=0.5, count=1) | {"target": {"angle": peak + 1e-6}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    assert not res.reached and "comes to rest" in res.reason


@pytest.fixture(scope="module")
def spin():
    """One NEO spinning a 2 kg arm round from horizontal: its speed swings, the peaks
    rising towards 30.687 rad/s, above the motor's free speed (29.72 rad/s at the output: there the
    gearbox is back-driven).  Reference: DOP853 at rtol 1e-12, dense output, with the peaks
    located as events (the acceleration falling through zero)."""
    j, stall, wf = 2.0 * 0.3**2, 20 * 0.9 * 2.6, NEO["free_speed"]

    def rhs(t, y):
        return [y[1], (passed(stall * (1 - 20 * y[1] / wf), y[1]) - 2.0 * G0 * 0.3 * math.cos(y[0])) / j]
    peak = lambda t, y: rhs(t, y)[1]  # noqa: E731
    peak.direction = -1
    sol = solve_ivp(rhs, (0, 3), [0, 0], method="DOP853", rtol=1e-12, atol=1e-12, events=peak, dense_output=True)
    return sol, sol.t_events[0]


# Just under the third and the fourth peaks (30.637895, 30.681051 rad/s), as the seed's law's
# targets were under its fourth and fifth (30.755022, 30.764059).  (Under the fifth, 1.7e-3 under
# a peak the direction-aware law's peaks approach within 1.3e-3, the time moves 2e-6 for a speed
# 1e-8 off: there the band's rounded corner at the free speed, crossed at each swing, shows.)
@pytest.mark.parametrize("target", [30.635895, 30.678251])
def test_a_speed_passed_between_samples_at_one_swing_of_several_is_found(spin, target):
    # Each window holds several swings; the first peak above the target may be neither
    # the first sampled peak nor before a later sampled hit.
    sol, peaks = spin
    first = next(tp for tp in peaks if sol.sol(tp)[1] >= target)
    t_ref = brentq(lambda t: sol.sol(t)[1] - target, first - 0.1, first, xtol=1e-14)
    spec = {"name": "spin", "kind": "rotary", "motor": dict(NEO, count=1), "gearbox": {"ratio": 20.0, "efficiency": 0.9},
            "load": {"mass": 2.0, "cg_distance": 0.3, "gravity": True}, "target": {"speed": target}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    assert res.reached and res.time_to_target == pytest.approx(t_ref, rel=1e-6)


def test_a_tiny_angle_is_reached_even_when_the_first_window_needs_a_march():
    # A battery just short of the limit's fold at rest: the first window fails and is
    # marched; the target (1e-10 rad) lies inside the first march step.  Under the limit
    # from rest the arm starts at a0 = (N*G*eta*tau(40 A) - m*g*d*cos(-30 deg)) / J, so
    # angle = a0 t^2 / 2.  So near rest the speed (2e-4 rad/s) is far below its scale, the
    # free speed, whose absolute tolerance (1e-10 of it, 5e-6 of the speed there) bounds
    # the accuracy: 2.4e-5 measured.
    r_fold = 12**2 / (4 * 2 * 40 * (40 * 12 / 105))
    spec = arm() | {"battery": {"resistance": 0.99 * r_fold}, "controller": {"stator_current_limit": 40.0},
                    "target": {"angle": 1e-10}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    a0 = (2 * 60 * 0.9 * 2.6 * 40 / 105 - 5.0 * G0 * 0.4 * math.cos(math.radians(-30))) / (5.0 * 0.4**2)
    assert res.reached, res.reason
    assert res.time_to_target == pytest.approx(math.sqrt(2e-10 / a0), rel=5e-5)


@pytest.mark.engine_free
def test_an_arm_passing_its_target_inside_a_long_first_window_is_reached():
    # An independent review's case: two Krakens at 1.69:1 swing an arm hanging near its pivot
    # up past a target 0.044 rad on (0.43 s in) and back.  The straight-line estimate of its
    # running speed (817 rad/s, over the free speed) made IDAS's first window 1632 s long, and
    # the run read "crosses the target while it is not increasing, near t = 1.6318 s".  IDAS
    # and the compiled loop, two integrators, now agree.
    kraken = dict(free_speed=628.3185307179587, stall_torque=7.09, stall_current=366.0, free_current=2.0, count=2)
    spec = {"name": "arm", "kind": "rotary", "motor": kraken, "gearbox": {"ratio": 1.6914429734231664, "efficiency": 1.0},
            "battery": {"resistance": 0.32455913560548166, "voltage": 11.300663272808245},
            "controller": {"stator_current_limit": 3.1396419452797257, "duty": 0.48452618055751584},
            "load": {"mass": 3.4237983767402844, "cg_distance": 1.0192109588164555, "gravity": True,
                     "start_angle": -1.6220564682157208}, "target": {"angle": 0.04385677481477632}}
    mech = everycalc.Mechanism.from_dict(spec, si=True)
    idas, compiled = everycalc.Simulator(mech, compiled=False).run(), everycalc.Simulator(mech, compiled=True).run()
    assert idas.reached and compiled.reached
    assert idas.time_to_target == pytest.approx(compiled.time_to_target, rel=1e-8)
    assert idas.final_speed > 0 and compiled.final_speed > 0  # rising through the target
