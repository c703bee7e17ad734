"""Minimum-time motion against a switching-time search with an independent integrator.

A horizontal slide with efficiency 1 and no load is linear in the duty and the
speed, so its time-optimal rest-to-rest motion is bang-bang with one switch:
full duty, then full reverse.  The test finds the switch with scipy (solve_ivp,
brentq) on the seed's motor equations written out here.  On a lift with gravity,
a current limit and battery sag, the best one-switch profile found by the same
search (on a hand-written model of that physics) bounds the minimum time from above.
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import everycalc
from everycalc.studies.evaluate import Evaluator
from everycalc.studies.min_time import min_time
from tests.conftest import MODELS, RPM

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
    mech = everycalc.Mechanism.from_dict(SLIDE)
    r = min_time(mech)
    expected = switching_search(slide_accel, 1.5, r.time_to_target_full_duty)
    assert r.min_time == pytest.approx(expected, rel=1e-3)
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


def kraken_accel(v, duty):
    """The Kraken elevator written out: seed eqs 15-16 per motor, the bus through the
    battery resistance, the limit holding each motor's current to +-80 A."""
    E, Rb, N, Vn, wf, Ts, Is, If, lim = 12.5, 0.02, 2, 12.0, 6000 * RPM, 7.09, 366.0, 2.0, 80.0
    G, eta, r, m = 10.0, 0.85, 0.875 * 0.0254, 25 * 0.45359237
    w_rel = G * v / r / wf
    v_bus = (E + Rb * N * (Is - If) * w_rel * duty) / (1 + Rb * N * Is * duty**2 / Vn)
    vm = duty * v_bus
    i = Is * vm / Vn - (Is - If) * w_rel
    if abs(i) > lim:
        vm = (np.sign(i) * lim + (Is - If) * w_rel) * Vn / Is
        v_bus = (E + np.sqrt(E * E - 4 * Rb * N * np.sign(i) * lim * vm)) / 2
    return (N * G * eta * Ts * (vm / Vn - w_rel) / r - m * 9.80665) / m


def test_lift_with_limit_is_no_slower_than_the_best_one_switch_profile():
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    r = min_time(mech)
    bang_bang = switching_search(kraken_accel, 40 * 0.0254, r.time_to_target_full_duty)
    # 1e-6: the model rounds the limit's corners over 1e-6 of it; the hand model has sharp ones.
    assert r.min_time <= bang_bang * (1 + 1e-6)
    assert abs(r.min_time - r.coarse_min_time) < 1e-6 * r.min_time  # the mesh no longer matters
    tr = r.trajectory
    assert np.all(np.abs(tr["duty_cycle"]) <= 1 + 1e-9)
    assert np.all(np.abs(tr["motor_current"]) <= 80 * (1 + 1e-6))
    assert tr["position"][-1] == pytest.approx(40 * 0.0254, rel=1e-9) and abs(tr["speed"][-1]) < 1e-9
    # The algebraic loop holds at every point: z re-solved from the trajectory's own gives the same bus.
    ev, names, p = Evaluator(mech), mech.dae.p_names, mech.dae.parameters()
    for j in range(1, len(tr["time"]), 7):
        q = p.copy()
        q[names.index("controller.duty")] = tr["duty_cycle"][j]
        out = ev.at(ev.state(tr["position"][j], tr["speed"][j]), q, guess=ev.z_at_rest(p))
        assert out["bus_voltage"] == pytest.approx(tr["bus_voltage"][j], rel=1e-6)
        assert out["motor_current"] == pytest.approx(tr["motor_current"][j], rel=1e-6, abs=1e-6)
