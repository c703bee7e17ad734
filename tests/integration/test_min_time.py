"""Minimum-time motion against a switching-time search with an independent integrator,
and its trajectory replayed through the model with another one.

A horizontal slide with efficiency 1 and no load is linear in the duty and the
speed, so its time-optimal rest-to-rest motion is bang-bang with one switch:
full duty, then full reverse.  The test finds the switch with scipy (solve_ivp,
brentq) on the seed's motor equations written out here.  On a lift with gravity,
a current limit and battery sag, the best one-switch profile found by the same
search (on a hand-written model of that physics) bounds the minimum time from above.

Faithfulness: the optimal duty profile, constant on each collocation interval as the
collocation defines it, is replayed through the model's own equations (mech.dae, the
algebraic loop solved by Newton at every right-hand side) with scipy's DOP853 at
rtol 1e-12; the replay must pass through the trajectory's points and end at rest on
the target, and every point must be physical.
"""
import functools

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import everycalc
from everycalc.studies.collocation import DEGREE
from everycalc.simulate.evaluate import Evaluator
from everycalc.studies.min_time import min_time
from tests.conftest import MODELS, RPM

# One worker runs the module (pyproject: --dist loadgroup), so each bundled model's study is solved
# once for the tests that read it (bundled_min_time).
pytestmark = pytest.mark.xdist_group("min_time")


@functools.cache
def bundled_min_time(name: str):
    """A bundled model and its min_time study, once a process: the Kraken lift's is read by three
    tests, Case A's and Case B's by two (the study is deterministic; the tests only read it)."""
    mech = everycalc.load(MODELS / name)
    return mech, min_time(mech)


NEO = dict(free_speed=5676 * RPM, stall_torque=2.6, stall_current=105.0, free_current=1.8)
SLIDE = {"name": "slide", "kind": "linear", "motor": dict(NEO, count=1), "gearbox": {"ratio": 10.0},
         "drive": {"radius": 0.03}, "load": {"mass": 15.0}, "target": {"distance": 1.5}}


def switching_search(accel, target, t_guess):
    """Full duty to t_s, full reverse until the speed is zero; t_s such that it stops at the target."""
    def stop(t_s):
        a = solve_ivp(lambda t, y: [y[1], accel(y[1], 1.0)], (0, t_s), [0, 0], rtol=1e-11, atol=1e-13)
        halt = lambda t, y: y[1]  # noqa: E731
        halt.terminal, halt.direction = True, -1
        b = solve_ivp(lambda t, y: [y[1], accel(y[1], -1.0)], (t_s, t_s + 10 * t_guess), a.y[:, -1], rtol=1e-11,
                      atol=1e-13, events=halt)
        return b.y_events[0][0][0], b.t_events[0][0]
    t_s = brentq(lambda t: stop(t)[0] - target, 1e-3 * t_guess, 3 * t_guess, xtol=1e-14)
    return stop(t_s)[1]


def slide_accel(v, duty, c=SLIDE):
    """Seed eqs 15-16 at terminal voltage duty * 12 V, through the gearing, no loss."""
    G, r, m = c["gearbox"]["ratio"], c["drive"]["radius"], c["load"]["mass"]
    torque = NEO["stall_torque"] * (duty * 12.0 / 12.0 - G * v / r / NEO["free_speed"])
    return G * torque / r / m


def test_slide_is_bang_bang_with_one_switch():
    mech = everycalc.Mechanism.from_dict(SLIDE, si=True)
    r = min_time(mech)
    expected = switching_search(slide_accel, 1.5, r.time_to_target_full_duty)
    # 1e-7: the study refines its mesh until the defects are under 1e-7 of the target and the
    # free speed (1.1e-9 measured against this search).
    assert r.min_time == pytest.approx(expected, rel=1e-7)
    tr = r.trajectory
    # Every constraint at its points: duty bounds, rest to rest, the algebraic loop.
    assert np.all(np.abs(tr["duty_cycle"]) <= 1 + 1e-9)
    assert tr["position"][0] == pytest.approx(0, abs=1e-12) and tr["speed"][0] == pytest.approx(0, abs=1e-12)
    assert tr["position"][-1] == pytest.approx(1.5, rel=1e-9) and tr["speed"][-1] == pytest.approx(0, abs=1e-9)
    assert np.all(np.diff(tr["time"]) > 0) and tr["time"][-1] == pytest.approx(r.min_time, rel=1e-12)
    # Bang-bang: full duty, then full reverse, one switch.
    changes = np.flatnonzero(np.diff(np.sign(tr["duty_cycle"])))
    assert len(changes) == 1 and tr["duty_cycle"][1] == pytest.approx(1) and tr["duty_cycle"][-1] == pytest.approx(-1)
    # The motor current at each point is the seed's for the speed and the duty there.
    v, d = tr["speed"], tr["duty_cycle"]
    w_rel = 10.0 * v / 0.03 / NEO["free_speed"]
    current = (105.0 - 1.8) * (d - w_rel) + 1.8 * d
    assert np.allclose(tr["motor_current"], current, rtol=1e-7, atol=1e-6)


def test_a_slide_with_losses_brakes_through_its_gearbox_backwards():
    # The slide with efficiency 0.8 and back_efficiency 0.5: bang-bang still (the acceleration
    # rises with the duty at every speed), full duty through the gearbox forwards (0.8 of the
    # motor's torque), then full reverse with the load driving the motors through it (the output
    # torque 1/0.5 of the motor's: its friction brakes too); the seed's law gave 0.8 both ways.
    gearbox = {"ratio": 10.0, "efficiency": 0.8, "back_efficiency": 0.5}
    for given in (gearbox, {"ratio": 10.0, "efficiency": 0.8}):   # and by default, back 0.8
        r = min_time(everycalc.Mechanism.from_dict(SLIDE | {"gearbox": given}, si=True))
        back = given.get("back_efficiency", 0.8)

        def accel(v, duty):
            torque = slide_accel(v, duty)
            return torque * (0.8 if torque >= 0 else 1 / back)
        assert r.min_time == pytest.approx(switching_search(accel, 1.5, r.time_to_target_full_duty), rel=1e-7)
        assert not r.notes
    # The lossless slide with its efficiency set by a study is that file's (it kept the seed's law)
    lossless = min_time(everycalc.Mechanism.from_dict(SLIDE, si=True), **{"gearbox.efficiency": 0.8})
    assert lossless.min_time == pytest.approx(r.min_time, rel=1e-12)


def kraken_accel(v, duty):
    """The Kraken elevator written out: seed eqs 15-16 per motor, the bus through the
    battery resistance, the limit holding each motor's current to +-80 A, and the gearbox by
    direction of power (issue 17 item 5): eta of the motors' torque while they drive, 1/eta of
    it while they brake the rising load (which then drives them through the gearbox)."""
    E, Rb, N, Vn, wf, Ts, Is, If, lim = 12.5, 0.02, 2, 12.0, 6000 * RPM, 7.09, 366.0, 2.0, 80.0
    G, eta, r, m = 10.0, 0.85, 0.875 * 0.0254, 25 * 0.45359237
    w_rel = G * v / r / wf
    v_bus = (E + Rb * N * (Is - If) * w_rel * duty) / (1 + Rb * N * Is * duty**2 / Vn)
    vm = duty * v_bus
    i = Is * vm / Vn - (Is - If) * w_rel
    if abs(i) > lim:
        vm = (np.sign(i) * lim + (Is - If) * w_rel) * Vn / Is
        v_bus = (E + np.sqrt(E * E - 4 * Rb * N * np.sign(i) * lim * vm)) / 2
    torque = N * Ts * (vm / Vn - w_rel)
    return (G * (eta if torque >= 0 else 1 / eta) * torque / r - m * 9.80665) / m


def test_lift_with_limit_is_no_slower_than_the_best_one_switch_profile():
    mech, r = bundled_min_time("elevator_kraken.toml")
    bang_bang = switching_search(kraken_accel, 40 * 0.0254, r.time_to_target_full_duty)
    # Where the limit holds the duty has no effect, and elsewhere the motion is linear in the duty:
    # full duty, then full reverse, is the optimum of the hand model, so the bound holds both ways.
    # Above, 1e-6: the model rounds the limit's corners over 1e-6 of it (the hand model has sharp
    # ones), which can only slow it; below, 1e-7: the mesh's defects.  Measured: 1.0e-9 above.
    assert bang_bang * (1 - 1e-7) <= r.min_time <= bang_bang * (1 + 1e-6)
    assert abs(r.min_time - r.coarse_min_time) < 1e-6 * r.min_time  # the mesh no longer matters
    tr = r.trajectory
    assert np.all(np.abs(tr["duty_cycle"]) <= 1 + 1e-9)
    assert np.all(np.abs(tr["motor_current"]) <= 80 * (1 + 1e-6))
    assert tr["position"][-1] == pytest.approx(40 * 0.0254, rel=1e-9) and abs(tr["speed"][-1]) < 1e-9
    # The algebraic loop holds at every point: z re-solved from the trajectory's own gives the same bus.
    ev, names, p = Evaluator(r.model), r.model.dae.p_names, r.model.dae.parameters()
    for j in range(1, len(tr["time"]), 7):
        q = p.copy()
        q[names.index("controller.duty")] = tr["duty_cycle"][j]
        out = ev.at(ev.state(tr["position"][j], tr["speed"][j]), q, guess=ev.z_at_rest(p))
        assert out["bus_voltage"] == pytest.approx(tr["bus_voltage"][j], rel=1e-6)
        assert out["motor_current"] == pytest.approx(tr["motor_current"][j], rel=1e-6, abs=1e-6)


def replay(mech, tr):
    """Position and speed at the trajectory's times, from its duty profile integrated
    through the model's equations: the duty is the trajectory's on each interval (rest,
    then DEGREE points an interval, the last at its end), z solved by Newton on the
    algebraic equations from its last value at every evaluation of the right-hand side."""
    dae, p = mech.dae, mech.dae.parameters()
    f = ca.Function("f", [dae.xs, dae.zs, dae.ps], [dae.odes, dae.algs, ca.jacobian(dae.algs, dae.zs)])
    i_duty = dae.p_names.index("controller.duty")
    i_pos, i_speed = dae.x_names.index(mech.position), dae.x_names.index(mech.speed)
    t, duty = tr["time"], tr["duty_cycle"]
    z = [Evaluator(mech).z_at_rest(p)]  # a start for Newton on the branch a run starts on

    def rhs(_, x, q):
        zk = z[0]
        for _ in range(30):
            _, g, jac = f(x, zk, q)
            step = np.linalg.solve(np.array(jac), np.array(g).ravel()) if len(zk) else zk
            zk = zk - step
            if np.all(np.abs(step) <= 1e-13 * (1 + np.abs(zk))):
                break
        z[0] = zk
        return np.array(f(x, zk, q)[0]).ravel()

    x = np.array(dae.x0, dtype=float)
    x[i_pos], x[i_speed] = tr["position"][0], tr["speed"][0]
    out = np.zeros((len(x), len(t)))
    out[:, 0] = x
    for k in range((len(t) - 1) // DEGREE):
        points = slice(DEGREE * k + 1, DEGREE * (k + 1) + 1)
        assert np.ptp(duty[points]) == 0  # one duty an interval
        q = p.copy()
        q[i_duty] = duty[DEGREE * k + 1]
        run = solve_ivp(rhs, (t[DEGREE * k], t[DEGREE * (k + 1)]), x, method="DOP853", t_eval=t[points],
                        args=(q,), rtol=1e-12, atol=1e-14)
        out[:, points], x = run.y, run.y[:, -1]
    return out[i_pos], out[i_speed]


def free_speed_at(mech, bus_voltage):
    """The output's no-load speed with the motors on the bus voltage (seed eq 23 scaled)."""
    v = dict(zip(mech.dae.p_names, mech.dae.p_values))
    w = v["motor.free_speed"] * bus_voltage / v["motor.nominal_voltage"] / v["gearbox.ratio"]
    return w * v["drive.radius"] if "drive.radius" in v else w


# Seed Case B (no limit, no sag), the Kraken lift (current limit, sag, gravity), the NEO arm
# (current limit, sag, gravity that changes with the angle) and Case A (traction: the wheels
# slip at the start and when braking).
FAITHFUL = ["case_b_elevator.toml", "elevator_kraken.toml", "arm_neo.toml", "case_a_drivetrain.toml"]


@pytest.mark.parametrize("name", FAITHFUL)
def test_trajectory_is_the_model_s_motion_under_its_duty_profile(name):
    mech, r = bundled_min_time(name)
    assert r.min_time is not None and not r.notes, r.notes
    tr = r.trajectory
    s, v = replay(r.model, tr)   # the equations it is of: the file's, its gearbox by direction of power
    # 1e-6 of each range: the study refines its mesh until the defect between collocation points is
    # under 1e-7 of the target and of the free speed on every interval, and these motions damp an
    # error rather than grow it; 1e-6 leaves ten times that for the ~100 intervals adding up
    # (measured: at most 4e-8 of the speed's range, 7e-9 of the position's).
    s_range, v_range = np.ptp(tr["position"]), np.ptp(tr["speed"])
    assert np.max(np.abs(s - tr["position"])) < 1e-6 * s_range
    assert np.max(np.abs(v - tr["speed"])) < 1e-6 * v_range
    # The replay itself ends at rest on the target.
    assert abs(s[-1] - mech.target.value) < 1e-6 * s_range and abs(v[-1]) < 1e-6 * v_range
    # Physical at every point: the duty within its bounds, the speed within the no-load speed on the
    # bus voltage there, the current within the limit (and the clamp's 1e-6 rounding).
    assert np.all(np.abs(tr["duty_cycle"]) <= 1)
    assert np.all(np.abs(tr["speed"]) <= free_speed_at(mech, tr["bus_voltage"]))
    limit = dict(zip(mech.dae.p_names, mech.dae.p_values)).get("controller.current_limit")
    if limit is not None:
        assert np.all(np.abs(tr["motor_current"]) <= limit * (1 + 1e-6))


@pytest.mark.parametrize("name", ["case_b_elevator.toml", "elevator_kraken.toml", "case_a_drivetrain.toml"])
def test_speed_never_exceeds_the_running_speed_at_full_duty(name):
    """Where the dynamics do not depend on the position, the acceleration at full duty
    falls with the speed to zero at the running speed (the steady state's root): no duty in
    [-1, 1] from rest gets past it.  (Before the mesh was refined, the Kraken lift's
    trajectory went 6 % over it at its third point, 47 ms in.)"""
    mech, r = bundled_min_time(name)
    running = everycalc.steady_state(mech).loaded_speed
    assert np.max(r.trajectory["speed"]) <= running * (1 + 1e-6)
