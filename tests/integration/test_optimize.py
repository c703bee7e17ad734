"""Best design for time to target, against independent answers.

Case B's motion under a constant load is first order in speed, so its time to a
distance has a closed form (written out here, as in the seed); its minimum over
the ratio comes from scipy's bounded scalar search on that closed form, no code of
everycalc's involved.  The limited, sagging Kraken elevator has no closed form: its
optimum is checked against a dense sweep refined around its best point.
"""
import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import everycalc
from everycalc.studies.design import Axis
from everycalc.studies.optimize import optimize
from everycalc.studies.sweep import Sweep, sweep
from tests.conftest import LBF, MODELS, POUND, RPM

# One worker runs the module (pyproject: --dist loadgroup): its module-scoped fixtures
# (Case B optimisation) are computed once, not once a worker.
pytestmark = pytest.mark.xdist_group("optimize")

W_FREE, T_STALL, ETA, R = 13180 * RPM, 0.43, 0.8, 0.0254
M, F, TARGET = 154 * POUND, 154 * LBF, 12 * 0.0254


def case_b_time(G: float) -> float:
    """x(t) = v_ss (t - tau (1 - exp(-t/tau))) = TARGET, by Newton."""
    A = G * ETA * T_STALL / R - F
    B = G**2 * ETA * T_STALL / (R**2 * W_FREE)
    v_ss, tau = A / B, M / B
    t = TARGET / v_ss + tau
    for _ in range(200):
        step = (v_ss * (t - tau * (1 - math.exp(-t / tau))) - TARGET) / (v_ss * (1 - math.exp(-t / tau)))
        t -= step
        if abs(step) <= 1e-15 * t:
            break
    return t


@pytest.fixture(scope="module")
def case_b():
    return everycalc.load(MODELS / "case_b_elevator.toml")


@pytest.fixture(scope="module")
def case_b_best(case_b):
    return optimize(case_b, ["gearbox.ratio"])


def test_case_b_best_ratio_is_the_closed_forms(case_b_best):
    exact = minimize_scalar(case_b_time, bounds=(60, 300), method="bounded", options={"xatol": 1e-9})
    o = case_b_best
    assert o.reached and o.on_bound == [] and o.ridge is None
    assert o.optimal["gearbox.ratio"] == pytest.approx(exact.x, rel=1e-4)
    assert o.time_to_target == pytest.approx(exact.fun, rel=1e-7)
    assert o.baseline == {"gearbox.ratio": 100.0, "time_to_target": pytest.approx(case_b_time(100), rel=1e-8)}
    assert o.bounds == {"gearbox.ratio": (10.0, 1000.0)}  # a decade either side of the file's 100


def test_case_b_optimum_agrees_with_the_sweeps_best_point(case_b, case_b_best):
    g = case_b_best.optimal["gearbox.ratio"]
    axis = np.linspace(95, 110, 301)  # spacing 0.05
    r = sweep(case_b, [Axis("gearbox.ratio", axis)])
    assert abs(r.best["gearbox.ratio"] - g) <= 0.05
    assert case_b_best.time_to_target <= r.best["time_to_target"] * (1 + 1e-12)
    assert r.best["time_to_target"] == pytest.approx(case_b_best.time_to_target, rel=1e-6)


def test_limited_sagging_optimum_agrees_with_a_refined_dense_sweep():
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    o = optimize(mech, ["gearbox.ratio"], {"gearbox.ratio": (2.0, 20.0)})
    sweeper = Sweep(mech)
    lo, hi = 2.0, 20.0
    for _ in range(3):  # 201 points, then 201 between the best point's neighbours, twice
        axis = np.linspace(lo, hi, 201)
        r = sweep(mech, [Axis("gearbox.ratio", axis)], sweeper=sweeper)
        j = r.best["index"][0]
        lo, hi = axis[max(j - 1, 0)], axis[min(j + 1, 200)]
    assert hi - lo < 1e-4 * o.optimal["gearbox.ratio"]
    assert o.optimal["gearbox.ratio"] == pytest.approx(r.best["gearbox.ratio"], rel=1e-4)
    # Two integrations (IDAS at rtol 1e-10; the sweep's quadrature at 1e-9) agree to ~1e-9.
    assert o.time_to_target == pytest.approx(r.best["time_to_target"], rel=1e-8)
    # The optimum is under the limit and sag: the run there holds 80 A and sags the bus.
    assert o.transient.peak_current == pytest.approx(80, rel=1e-6)
    assert o.transient.min_bus_voltage < 12.5 - 0.02 * 150


def test_ratio_and_drum_radius_are_a_ridge(case_b, case_b_best):
    o = optimize(case_b, ["gearbox.ratio", "drive.radius"], {"drive.radius": (0.5 * 0.0254, 2 * 0.0254)})
    assert o.ridge is not None and "gearbox.ratio / drive.radius" in o.ridge["note"]
    d = o.ridge["direction"]
    assert abs(d["gearbox.ratio"]) == pytest.approx(math.sqrt(0.5), abs=1e-6)
    assert d["gearbox.ratio"] == pytest.approx(d["drive.radius"], abs=1e-6)  # scaling both together
    ratio_per_radius = o.optimal["gearbox.ratio"] / o.optimal["drive.radius"]
    assert ratio_per_radius == pytest.approx(case_b_best.optimal["gearbox.ratio"] / 0.0254, rel=1e-4)
    assert o.time_to_target == pytest.approx(case_b_best.time_to_target, rel=1e-8)


def test_optimum_on_a_bound_is_said(case_b):
    o = optimize(case_b, ["gearbox.ratio"], {"gearbox.ratio": (150.0, 300.0)})
    assert o.on_bound == ["gearbox.ratio"] and o.optimal["gearbox.ratio"] == pytest.approx(150.0, rel=1e-9)
    assert o.time_to_target == pytest.approx(case_b_time(150.0), rel=1e-8)
    assert any("bound" in n for n in o.notes)


def test_no_value_in_the_bounds_reaches(case_b):
    o = optimize(case_b, ["gearbox.ratio"], {"gearbox.ratio": (10.0, 40.0)})  # stall below G = 50.6
    assert not o.reached and o.time_to_target is None
    assert "no value in the bounds reaches the target" in o.reason and "cannot start" in o.reason
