"""Transient against closed forms: no battery resistance, no current limit, constant load.

Then m*dv/dt = A - B*v exactly, so v = v_ss*(1 - exp(-t/tau)) and
x = v_ss*(t - tau*(1 - exp(-t/tau))), with A and B written out here from the seed's
eqs 3 and 15 (not from everycalc).  Time to target must agree to 1e-7 relative (the issue); with
IDAS at rtol 1e-8 it agrees to 1e-8, positions to 2e-9 and speeds to 5e-8 (asserted).
"""
import math

import numpy as np
import pytest

import everycalc
from tests.conftest import RPM

# Every test here through both paths: the compiled loop and IDAS (tests/conftest.py).
pytestmark = pytest.mark.usefixtures("both_paths")

MOTOR = dict(free_speed=13180 * RPM, stall_torque=0.43, stall_current=53.0, free_current=1.8)


def linear(ratio=100.0, eff=0.8, radius=0.0254, mass=69.85, force=400.0, count=1, duty=1.0, target=None):
    return {"name": "closed form", "kind": "linear",
            "motor": dict(MOTOR, count=count), "gearbox": {"ratio": ratio, "efficiency": eff},
            "controller": {"duty": duty}, "drive": {"radius": radius},
            "load": {"mass": mass, "force": force}, "target": target or {"distance": 0.3}}


def coefficients(ratio, eff, radius, count, duty, load):
    """Drive force A - B*v at the load (seed eqs 3, 11-15 with V = duty*12 V)."""
    ts, wf = MOTOR["stall_torque"], MOTOR["free_speed"]
    a = count * ratio * eff * ts * duty / radius - load
    b = count * ratio**2 * eff * ts / (radius**2 * wf)
    return a, b


def newton(f, df, t):
    for _ in range(100):
        step = f(t) / df(t)
        t -= step
        if abs(step) < 1e-15 * abs(t):
            return t
    raise AssertionError("closed-form Newton did not converge")


CASES = [
    dict(),
    dict(ratio=40.0, eff=1.0, mass=20.0, force=50.0, count=2),
    dict(ratio=150.0, eff=0.7, radius=0.02, mass=100.0, force=0.0, duty=0.6),
]


@pytest.mark.parametrize("case", CASES)
def test_distance_time_and_traces(case):
    spec = linear(**case)
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    a, b = coefficients(spec["gearbox"]["ratio"], spec["gearbox"]["efficiency"], spec["drive"]["radius"],
                        spec["motor"]["count"], spec["controller"]["duty"], spec["load"]["force"])
    v_ss, tau = a / b, spec["load"]["mass"] / b
    x = lambda t: v_ss * (t - tau * (1 - math.exp(-t / tau)))  # noqa: E731
    v = lambda t: v_ss * (1 - math.exp(-t / tau))               # noqa: E731
    t_star = newton(lambda t: x(t) - 0.3, v, 0.3 / v_ss + tau)
    assert res.transient.time_to_target == pytest.approx(t_star, rel=1e-8)

    tr = res.transient.traces
    t = tr["time"]
    assert len(t) > 50
    x_cf = np.array([x(ti) for ti in t])
    v_cf = np.array([v(ti) for ti in t])
    assert np.max(np.abs(tr["position"] - x_cf)) <= 2e-9 * 0.3
    assert np.max(np.abs(tr["speed"] - v_cf)) <= 5e-8 * v_ss
    # Current per motor follows the motor torque (seed eq 16 at V = duty*12 V).
    ratio, radius, duty = spec["gearbox"]["ratio"], spec["drive"]["radius"], spec["controller"]["duty"]
    torque_frac = duty - ratio * v_cf / (radius * MOTOR["free_speed"])
    i_cf = (MOTOR["stall_current"] - MOTOR["free_current"]) * torque_frac + MOTOR["free_current"] * duty
    assert np.max(np.abs(tr["motor_current"] - i_cf)) <= 1e-6 * MOTOR["stall_current"]
    # Steady state: running speed where A = B*v.
    assert res.steady_state.loaded_speed == pytest.approx(v_ss, rel=1e-10)


def test_speed_target():
    spec = linear(target={"speed": 0.1})
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    a, b = coefficients(100.0, 0.8, 0.0254, 1, 1.0, 400.0)
    v_ss, tau = a / b, spec["load"]["mass"] / b
    assert res.transient.time_to_target == pytest.approx(-tau * math.log(1 - 0.1 / v_ss), rel=1e-8)
    assert res.transient.final_speed == pytest.approx(0.1, rel=1e-9)
    assert res.transient.notes == []


@pytest.mark.parametrize("fraction", [0.99, 0.9999, 0.999999])
def test_speed_target_near_the_settling_speed_is_flagged_as_sensitive(fraction):
    # t = -tau*ln(1 - f): d(ln t)/d(ln v) = f / ((1 - f) * -ln(1 - f)) = kappa, 22 to 7e4
    # here; a speed error e becomes a time error kappa*e, and speeds agree to 5e-8 (above).
    a, b = coefficients(100.0, 0.8, 0.0254, 1, 1.0, 400.0)
    v_ss, tau = a / b, 69.85 / b
    res = everycalc.solve(everycalc.Mechanism.from_dict(linear(target={"speed": fraction * v_ss}), si=True)).transient
    t_exact = -tau * math.log(1 - fraction)
    kappa = fraction / ((1 - fraction) * -math.log(1 - fraction))
    assert res.time_to_target == pytest.approx(t_exact, rel=max(1e-8, 5e-8 * kappa))
    flagged = [n for n in res.notes if "creeps up to the target" in n]
    assert bool(flagged) == (kappa > 100)
    if flagged:
        assert f"d(ln time)/d(ln target) = {kappa:.3g}," in flagged[0]


def test_rotary_angle_with_load_torque():
    spec = {"name": "flywheel", "kind": "rotary", "motor": dict(MOTOR, count=1),
            "gearbox": {"ratio": 10.0, "efficiency": 0.9}, "load": {"inertia": 0.01, "torque": 1.0},
            "target": {"angle": 50.0}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    a = 10 * 0.9 * 0.43 - 1.0
    b = 100 * 0.9 * 0.43 / MOTOR["free_speed"]
    w_ss, tau = a / b, 0.01 / b
    phi = lambda t: w_ss * (t - tau * (1 - math.exp(-t / tau)))  # noqa: E731
    t_star = newton(lambda t: phi(t) - 50.0, lambda t: w_ss * (1 - math.exp(-t / tau)), 50 / w_ss + tau)
    assert res.transient.time_to_target == pytest.approx(t_star, rel=1e-8)
