"""The expression printer: precedence, named functions, solving for one unknown, wrapping."""
import casadi as ca
import numpy as np
import pytest

from everycalc.components.base import smooth_clamp, soft_bound
from everycalc.inspection.expr import from_sx, name, solve, split, text, wrap_line
from tests.readback import evaluate

a, b, c, d = (ca.SX.sym(n) for n in ("m.a", "m.b", "m.p.c", "d"))
VALUES = {"m.a": 1.7, "m.b": -0.35, "m.p.c": 2.9, "d": 0.61}

CASES = [a - (b - c), (a - b) - c, a / (b * c), a * b / c, a / (b / c), -(a + b), a * (-b), -a * b,
         (a + b) ** 2, (-a) ** 2, -(a ** 2), a ** 3, a ** d, ca.cos(a + b) * c, ca.sqrt(c) / (a - b),
         ca.tanh(a / d) + 1e-6 * c, a - (-3.5) * b, 2 * a, 1 / a, a + (-b), a - (-b), (a * b) * (c * d),
         a / (b + c) / d, -(a - b) / c, ca.exp(-a) - ca.log(c)]


@pytest.mark.parametrize("k", range(len(CASES)))
def test_printed_text_evaluates_as_casadi_does(k):
    e = CASES[k]
    printed = text(from_sx(e))
    want = float(ca.Function("f", [a, b, c, d], [e])(*VALUES.values()))
    assert evaluate(printed, VALUES) == pytest.approx(want, rel=1e-15, abs=0), printed
    assert "@" not in printed


def test_smooth_limits_print_by_name_and_only_by_identity():
    x, lo, hi, size = (ca.SX.sym(n) for n in ("x", "lo", "hi", "size"))
    assert text(from_sx(smooth_clamp(x, -hi, hi, hi) - 1)) == "clamp(x, -hi, hi) - 1"
    assert text(from_sx(smooth_clamp(x, lo, hi, size))) == "clamp(x, lo, hi, size)"
    assert text(from_sx(soft_bound(x, -hi, hi, hi))) == "bound(x, -hi, hi)"
    # The same C2 expansion built by hand (components/base.py's clamp, written out from its
    # docstring) is another node: it prints expanded, not by name, though it is the same function.
    w = 1e-6 * hi

    def phi(u):
        return ca.if_else(u <= -1, 0, ca.if_else(u >= 1, u, (u + 1) ** 3 * (3 - u) / 16))
    below_hi = x - w * phi((x - hi) / w)
    by_hand = below_hi + w * phi((-hi - below_hi) / w)
    named = smooth_clamp(x, -hi, hi, hi)
    f = ca.Function("f", [x, hi], [by_hand - named])
    for xv in (-3.0, -2.0 - 5e-7, -2.0, 0.3, 2.0 - 3e-7, 2.0 + 1e-7, 5.0):  # corners and beyond
        assert float(f(xv, 2.0)) == 0.0
    printed = text(from_sx(by_hand))
    assert "clamp" not in printed and "bound" not in printed


def test_bound_parameters_print_by_name():
    scale = a / (b * c)
    assert text(from_sx(d / scale, {scale.element_hash(): "m.scale"})) == "d/m.scale"


SOLVE = [  # residual, unknown
    (c * (a - b / d) - VALUES["m.p.c"], "m.b"),     # t = k*(a - v/w): v = (a - t/k)*w
    (a + b + c, "m.b"),                              # flow balance
    (a * b * c - d, "m.b"),
    (d - b / (a * c), "m.b"),
    (-(b - a) * c - d, "m.b"),
    (a - c * (d + 2 * b), "m.b"),
]


@pytest.mark.parametrize("k", range(len(SOLVE)))
def test_solved_for_one_unknown_satisfies_the_equation(k):
    res, v = SOLVE[k]
    lhs, rhs = split(from_sx(res))
    sol = solve(lhs, rhs, v)
    assert sol is not None and v not in sol.names()
    env = {n: val for n, val in VALUES.items() if n != v}
    env[v] = evaluate(text(sol), env)
    assert evaluate(text(from_sx(res)), env) == pytest.approx(0.0, abs=1e-14)


def test_unknowns_that_cannot_be_made_explicit_are_refused():
    for res in (a * b - b * c, ca.sin(b) - a, a / b - c):     # b twice, inside a function, in a denominator
        lhs, rhs = split(from_sx(res))
        assert solve(lhs, rhs, "m.b") is None


def test_wrapping_keeps_the_text_and_the_width():
    body = " + ".join(f"motor.term_{k}*(gearbox.ratio - clamp(x_{k}, -lo, hi))" for k in range(12))
    lines = wrap_line("    motor.v := ", body, width=100, tail="    # motor")
    assert len(lines) > 1 and all(len(s) <= 100 for s in lines)
    assert " ".join(s.strip() for s in lines) == f"motor.v := {body}    # motor"
    assert all(s.startswith(" " * len("    motor.v := ")) for s in lines[1:])
    assert wrap_line("  x = ", "short", 100) == ["  x = short"]


def test_names_and_numbers_read_back_exactly():
    e = from_sx(9.80665 * a * ca.cos(b + 1e-6) - 0.1 * c)
    assert text(e) == "9.80665*m.a*cos(m.b + 1e-06) - 0.1*m.p.c"
    assert text(name("der(load.v)")) == "der(load.v)"
    values = np.array([VALUES["m.a"], VALUES["m.b"], VALUES["m.p.c"]])
    want = 9.80665 * values[0] * np.cos(values[1] + 1e-6) - 0.1 * values[2]
    assert evaluate(text(e), VALUES) == pytest.approx(want, rel=1e-15)
