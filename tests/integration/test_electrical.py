"""Battery sag and the current limit, against the seed's eq 21 and a second method.

The second method is the seed's equations written out by hand here and integrated
with scipy's DOP853, independent of everycalc's components, flattening and IDAS.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

import everycalc
from everycalc.simulate.evaluate import Evaluator
from tests.conftest import RPM

# Every test here through both paths, the compiled loop and IDAS (tests/conftest.py),
# but those marked engine_free: they run no transient, or compare the two engines themselves.
pytestmark = pytest.mark.usefixtures("both_paths")

NEO = dict(free_speed=5676 * RPM, stall_torque=2.6, stall_current=105.0, free_current=1.8)


def spec(resistance=0.0, limit=None, count=2, target=None):
    s = {"name": "sag", "kind": "linear", "motor": dict(NEO, count=count),
         "gearbox": {"ratio": 12.0, "efficiency": 0.9}, "battery": {"voltage": 12.5, "resistance": resistance},
         "drive": {"radius": 0.05}, "load": {"mass": 60.0, "force": 50.0},
         "target": target or {"distance": 3.0}}
    if limit:
        s["controller"] = {"stator_current_limit": limit}
    return s


def hand_model(resistance, limit, count, vb=12.5, vn=12.0, ratio=12.0, eff=0.9, r=0.05, mass=60.0, load=50.0):
    ts, wf, i_s, i_f = NEO["stall_torque"], NEO["free_speed"], NEO["stall_current"], NEO["free_current"]

    def electrical(v):
        w_rel = ratio * v / r / wf

        def motor_voltage(v_bus):
            if limit is None:
                return v_bus
            hi = (limit + (i_s - i_f) * w_rel) * vn / i_s   # per-motor current = +limit
            lo = (-limit + (i_s - i_f) * w_rel) * vn / i_s
            return min(max(v_bus, lo), hi)

        def current(vm):
            return i_s * vm / vn - (i_s - i_f) * w_rel       # seed eq 17, per motor

        def residual(v_bus):
            vm = motor_voltage(v_bus)
            return v_bus - (vb - resistance * count * current(vm) * vm / v_bus)

        v_bus = brentq(residual, 1e-3, 2 * vb, xtol=1e-14) if resistance else vb
        vm = motor_voltage(v_bus)
        return v_bus, vm, current(vm), ts * (vm / vn - w_rel)

    def rhs(t, y):
        torque = electrical(y[1])[3]
        return [y[1], (count * ratio * eff * torque / r - load) / mass]
    return rhs, electrical


@pytest.mark.engine_free
def test_bus_voltage_is_seed_eq_21():
    """No limit, duty 1: V_m = (V_b + R*N*(I_s - I_f)*w/w_free) / (1 + R*N*I_s/V_nom)."""
    mech = everycalc.Mechanism.from_dict(spec(resistance=0.015), si=True)
    ev = Evaluator(mech)
    p = mech.dae.parameters()
    for v in (0.0, 1.0, 2.5):
        w_rel = 12.0 * v / 0.05 / NEO["free_speed"]
        expected = (12.5 + 0.015 * 2 * (105.0 - 1.8) * w_rel) / (1 + 0.015 * 2 * 105.0 / 12.0)
        assert ev.at(ev.state(speed=v), p)["bus_voltage"] == pytest.approx(expected, rel=1e-12)


@pytest.mark.engine_free
def test_current_limit_holds_each_motor_at_the_limit_at_stall():
    mech = everycalc.Mechanism.from_dict(spec(resistance=0.02, limit=40.0), si=True)
    ev = Evaluator(mech)
    out = ev.at(ev.state(), mech.dae.parameters())
    assert out["motor_current"] == pytest.approx(40.0, rel=1e-10)
    # Lossless controller: the battery supplies the motors' power at the bus voltage.
    _, electrical = hand_model(0.02, 40.0, 2)
    v_bus, vm, i_m, _ = electrical(0.0)
    assert out["bus_voltage"] == pytest.approx(v_bus, rel=1e-10)
    assert out["supply_current"] == pytest.approx(2 * i_m * vm / v_bus, rel=1e-10)


@pytest.mark.parametrize("resistance,limit", [(0.02, None), (0.02, 40.0), (0.0, 30.0)])
def test_time_to_target_matches_hand_written_model(resistance, limit):
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec(resistance, limit), si=True))
    rhs, electrical = hand_model(resistance, limit, 2)
    hit = lambda t, y: y[0] - 3.0  # noqa: E731
    hit.terminal = True
    sol = solve_ivp(rhs, (0, 20), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12, events=hit)
    t_ref = sol.t_events[0][0]
    assert res.transient.time_to_target == pytest.approx(t_ref, rel=1e-7)
    # Peak current per motor is at the start (stall), limited where a limit is set.
    expected_peak = electrical(0.0)[2]
    assert res.transient.peak_current == pytest.approx(expected_peak, rel=1e-9)
    if limit:
        assert np.max(res.transient.traces["motor_current"]) <= limit * (1 + 1e-9)
    # The speed only rises, so the lowest bus voltage on the way is the lowest over the
    # speeds passed; under a limit it comes where the limit lets go, not at stall.
    # everycalc reports it over its output grid, refined around an interior extreme.
    speeds = np.linspace(0.0, res.transient.final_speed, 401)
    k = int(np.argmin([electrical(v)[0] for v in speeds]))
    lo, hi = speeds[max(k - 1, 0)], speeds[min(k + 1, len(speeds) - 1)]
    true_min = minimize_scalar(lambda v: electrical(v)[0], bounds=(lo, hi), method="bounded",
                               options={"xatol": 1e-12}).fun if hi > lo else electrical(lo)[0]
    # The model's limit is a clamp whose corner is rounded over SOFTNESS (1e-6) of the limit:
    # there each motor draws up to that much less than the hand model's sharp kink, which
    # lifts the bus by at most R*N*1e-6*limit (1.6e-6 V here; 3.6e-7 V measured), never lowers it.
    corner = resistance * 2 * 1e-6 * (limit or 0.0)
    assert true_min - 1e-9 <= res.transient.min_bus_voltage <= true_min + corner + 1e-9


def test_sag_and_limit_slow_the_mechanism():
    times = [everycalc.solve(everycalc.Mechanism.from_dict(spec(*args), si=True)).transient.time_to_target
             for args in [(0.0, None), (0.02, None), (0.02, 40.0)]]
    assert times[0] < times[1] < times[2]
