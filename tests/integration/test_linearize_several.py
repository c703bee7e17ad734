"""``linearize`` of two controllers on one battery: B and D have a column per controller,
each matching central differences of the flat DAE in that controller's duty, with the
algebraic loop solved by scipy at each side (not by the code under test).  The
feedforward constants ask which target's they are."""
import casadi as ca
import numpy as np
import pytest
from scipy.optimize import fsolve

from everycalc.errors import EveryCalcError
from everycalc.studies.linearize import Linearizer, feedforward, linearize
from tests.integration.graphs_in_code import two_elevators

STEP = 1e-6   # of a duty: central differences' truncation ~1e-12, their rounding ~1e-10


def finite_differences(mech, x, p, columns):
    """d(der(x))/du and d(outputs)/du by central differences in each of ``columns`` (indices
    in p), z from fsolve on 0 = g(x, z, p) started from z at p."""
    dae = mech.dae
    g = ca.Function("g", [dae.xs, dae.zs, dae.ps], [dae.algs])
    outputs = Linearizer(mech).outputs
    f = ca.Function("f", [dae.xs, dae.zs, dae.ps], [dae.odes, ca.vertcat(*[dae.expr(n) for n in outputs])])
    z_base = Linearizer(mech).ev.z_continued(x, p)   # only the starting guess of fsolve

    def solve(q):
        z, info, ok, msg = fsolve(lambda z: np.array(g(x, z, q)).ravel(), z_base, xtol=1e-14, full_output=True)
        # converged, or as far as doubles allow (3: no further improvement): the residual says
        assert ok in (1, 3) and np.max(np.abs(info["fvec"])) <= 1e-10, msg
        return [np.array(v).ravel() for v in f(x, z, q)]

    db, dd = [], []
    for k in columns:
        hi, lo = p.copy(), p.copy()
        hi[k] += STEP
        lo[k] -= STEP
        (fh, yh), (fl, yl) = solve(hi), solve(lo)
        db.append((fh - fl) / (2 * STEP))
        dd.append((yh - yl) / (2 * STEP))
    return np.array(db).T, np.array(dd).T


@pytest.mark.parametrize("speeds", [(0.0, 0.0), (0.25, 0.4)])
def test_two_controllers_give_two_columns_matching_central_differences(speeds):
    # Duties low enough that neither current limit holds, so every entry is the loop's own.
    mech = two_elevators(left=0.35, right=0.2)
    dae = mech.dae
    lin = Linearizer(mech)
    x = np.array(dae.x0, dtype=float)
    x[dae.x_names.index("left_load.v")], x[dae.x_names.index("right_load.v")] = speeds
    p = dae.parameters()
    m = lin.at(x=x, p=p, label="here")
    assert m.inputs == ("left_controller.duty_cycle", "right_controller.duty_cycle")
    assert m.B.shape == (4, 2) and m.D.shape == (10, 2)
    columns = [dae.p_names.index("left_controller.duty"), dae.p_names.index("right_controller.duty")]
    db, dd = finite_differences(mech, x, p, columns)
    scale_b, scale_d = np.max(np.abs(db), axis=0), np.max(np.abs(dd), axis=1, keepdims=True)
    assert np.all(np.abs(m.B - db) <= 1e-7 * scale_b), (m.B, db)
    assert np.all(np.abs(m.D - dd) <= 1e-7 * np.maximum(scale_d, 1e-300)), (m.D, dd)
    # the shared battery: each duty moves the other elevator too (through the bus sag)
    assert m.B[dae.x_names.index("right_load.v"), 0] < 0 and m.B[dae.x_names.index("left_load.v"), 1] < 0
    # per volt: each column over its own controller's bus, here the same battery's terminal
    # (below 12 V drawing, above it where the motors at speed feed the battery back)
    assert len(m.bus_voltages) == 2 and m.bus_voltages[0] == m.bus_voltages[1] != 12.0
    assert np.allclose(m.B_volts, m.B / np.array(m.bus_voltages), rtol=1e-15, atol=0)


def test_the_default_point_of_several_targets_is_at_rest_and_feedforward_needs_a_target_named():
    # (feedforward with several targets: each target's, tests/integration/test_feedforward_several.py)
    mech = two_elevators()
    models = linearize(mech)
    assert [m.label for m in models] == ["at rest at the start"]
    assert models[0].B.shape[1] == 2
    with pytest.raises(EveryCalcError, match="name one of left, right"):
        feedforward(mech)
    with pytest.raises(EveryCalcError, match="needs a mechanism with one target"):
        Linearizer(mech).at(speed=1.0)
