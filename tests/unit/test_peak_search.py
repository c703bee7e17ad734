"""The search in speed for a peak between two samples (simulate/extremes/search.py), on
figures written out here with their maxima known in closed form: a kink between
two curved branches, the same kink with its corner rounded as the model's clamps
round it, a smooth peak, and a loop whose Newton solutions part between the ends."""
import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from everycalc.simulate.extremes import search as peak_search
from everycalc.simulate.extremes.search import Bracket, search

W = 1e-6  # the corner's half-width, as the clamps' SOFTNESS rounds a limit letting go


def rising(v):
    return 3 * v - v * v, 3 - 2 * v


def falling(v):
    return 2 - 0.5 * v, -0.5


def hard_kink(v):
    (f1, d1), (f2, d2) = rising(v), falling(v)
    return (f1, d1) if f1 <= f2 else (f2, d2)


def phi(u):  # written out again: 0 below -1, u above 1, (u + 1)^3 (3 - u) / 16 between
    if u <= -1:
        return 0.0, 0.0
    if u >= 1:
        return u, 1.0
    return (u + 1) ** 3 * (3 - u) / 16, ((u + 1) ** 2 * (3 * (3 - u) - (u + 1))) / 16


def rounded_kink(v):
    """min(rising, falling) as f1 - W phi((f1 - f2) / W), the model's clamp."""
    (f1, d1), (f2, d2) = rising(v), falling(v)
    p, dp = phi((f1 - f2) / W)
    return f1 - W * p, d1 - dp * (d1 - d2)


def smooth(v):
    return 1 - 5 * (v - 0.37) ** 2, -10 * (v - 0.37)


def kink_at():
    # 3v - v^2 = 2 - v/2: v^2 - 3.5 v + 2 = 0, the smaller root
    return (3.5 - math.sqrt(3.5**2 - 8)) / 2


def run_search(monkeypatch, figure, a, b, z_of=lambda guess: guess):
    """The search on one bracket of ``figure`` (row 0; z is a dummy the loop 'solves'
    to z_of(guess)); (found, top, number of calls)."""
    calls = []

    def slopes(run, v, z):
        calls.append(len(v))
        vals = [figure(x) for x in v]
        y = np.zeros((3, len(v)))
        dy = np.zeros((3, len(v)))
        y[0], dy[0] = [f for f, _ in vals], [d for _, d in vals]
        return y, dy, np.vectorize(z_of)(z), np.zeros(len(v))

    monkeypatch.setattr(peak_search, "slopes", slopes)
    (ya, da), (yb, db) = figure(a), figure(b)
    br = Bracket(0, a, b, ya, yb, da, db, np.array([1.0]), np.array([1.0]))
    found = search(None, [br], b)
    return found, br.top, len(calls)


def test_a_kink_between_curved_branches_is_found_to_rounding_in_a_few_steps(monkeypatch):
    found, top, calls = run_search(monkeypatch, hard_kink, 0.3, 1.5)
    assert found
    assert top == pytest.approx(falling(kink_at())[0], rel=1e-13)
    assert calls <= 10  # bisection: 43 halvings of the bracket to 1e-13 of it


def test_a_rounded_corner_is_found_to_1e_12(monkeypatch):
    v0 = kink_at()
    best = minimize_scalar(lambda v: -rounded_kink(v)[0], bounds=(v0 - 3 * W, v0 + 3 * W), method="bounded",
                           options={"xatol": 1e-15})
    found, top, calls = run_search(monkeypatch, rounded_kink, 0.3, 1.5)
    assert found
    assert top == pytest.approx(-best.fun, rel=1e-12)
    assert top < falling(v0)[0]  # the rounding lowers the peak (by about W / 3 of the slopes)
    assert calls <= 16


def test_a_smooth_peak_is_found_at_once(monkeypatch):
    found, top, calls = run_search(monkeypatch, smooth, 0.1, 0.9)
    assert found
    assert top == pytest.approx(1.0, rel=1e-13)
    assert calls <= 6


def test_a_bracket_whose_ends_reach_two_roots_is_said_to(monkeypatch):
    # z solved from each end lands on a root of its own (next to a fold): no function of v.
    calls = []

    def slopes(run, v, z):
        calls.append(len(v))
        vals = [hard_kink(x) for x in v]
        y, dy = np.zeros((3, len(v))), np.zeros((3, len(v)))
        y[0], dy[0] = [f for f, _ in vals], [d for _, d in vals]
        return y, dy, z.copy(), np.zeros(len(v))

    monkeypatch.setattr(peak_search, "slopes", slopes)
    (ya, da), (yb, db) = hard_kink(0.3), hard_kink(1.5)
    br = Bracket(0, 0.3, 1.5, ya, yb, da, db, np.array([1.0]), np.array([-1.0]))
    assert search(None, [br], 1.5) is False


def test_brackets_that_do_not_rise_then_fall_are_not_searched(monkeypatch):
    found, top, calls = run_search(monkeypatch, rising, 0.1, 0.5)  # rises at both ends: its top is an end
    assert found and top == -math.inf and calls == 0


def test_the_cubic_peak_is_the_cubics():
    # y(t) = -(t - 0.3)^2 (t + 1) on [0, 1]: its slope, -(t - 0.3)(3t + 1.7), is zero at 0.3 alone.
    y = lambda t: -(t - 0.3) ** 2 * (t + 1)  # noqa: E731
    dy = lambda t: -2 * (t - 0.3) * (t + 1) - (t - 0.3) ** 2  # noqa: E731
    t = peak_search._cubic_peak(dy(0.0), dy(1.0), y(1.0) - y(0.0), secant=0.5)
    assert t == pytest.approx(0.3, abs=1e-14)
