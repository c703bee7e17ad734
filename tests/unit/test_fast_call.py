"""Buffered (simulate/fast_call.py) against CasADi's ordinary call: the same numbers, the
same failures, no argument silently read in the wrong order."""
import casadi as ca
import numpy as np
import pytest

from everycalc.simulate.fast_call import Buffered


def test_matrices_vectors_and_scalars_match_the_ordinary_call():
    X, v, s = ca.SX.sym("X", 2, 3), ca.SX.sym("v", 3), ca.SX.sym("s")
    f = ca.Function("f", [X, v, s], [ca.mtimes(X, v) * s, X.T + s, ca.sum1(v)])
    args = (np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 7.0]]), np.array([0.5, -1.0, 2.0]), 3.0)
    fast = Buffered(f)(*args)
    for got, want in zip(fast, f(*args)):
        assert got.shape == want.shape and np.array_equal(got, np.array(want))
    # results are copies: a later call does not change what an earlier one returned
    first = Buffered(f)
    out = first(*args)[1].copy()
    held = first(*args)[1]
    first(np.zeros((2, 3)), np.zeros(3), 0.0)
    assert np.array_equal(held, out)


@pytest.mark.parametrize("bad", [np.arange(6.0), np.zeros((3, 2)), np.zeros(5)])
def test_an_argument_that_would_be_read_in_another_order_is_refused(bad):
    X = ca.SX.sym("X", 2, 3)
    with pytest.raises(ValueError, match="shape"):
        Buffered(ca.Function("f", [X], [X]))(bad)


def test_an_integrator_failure_is_the_same_runtime_error_and_steps_are_counted():
    x = ca.SX.sym("x")
    blowup = ca.integrator("blowup", "idas", {"x": x, "ode": x**2}, 0, [1.0, 2.0], {"max_num_steps": 10})
    with pytest.raises(RuntimeError, match="IDA_TOO_MUCH_WORK"):
        Buffered(blowup, 3, 2)(np.array([1.0]), np.zeros(0), np.zeros(0))
    decay = ca.integrator("decay", "idas", {"x": x, "ode": -x}, 0, [1.0, 2.0], {"reltol": 1e-11, "abstol": 1e-13})
    call = Buffered(decay, 3, 2)
    xf = call(np.array([1.0]), np.zeros(0), np.zeros(0))[0]
    assert xf == pytest.approx(np.exp([[-1.0, -2.0]]), rel=1e-8)
    assert call.stats()["nsteps"] > 0
