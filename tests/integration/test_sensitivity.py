"""Sensitivities by algorithmic differentiation, against central finite differences
of tight-tolerance solves (rtol 1e-12: at 1e-8 a limited mechanism's differences
are themselves off by up to 1e-2).

Tolerance: 1e-5 relative, plus a floor for derivatives that vanish (a current that
cannot matter with no battery resistance): 1e-9 of the time per unit relative
change of the parameter, the noise of a difference of 1e-12 solves over a 1e-4 step.
"""
import numpy as np
import pytest

import everycalc
from everycalc.studies.sensitivity import sensitivities
from everycalc.simulate.steady_state import steady_state
from tests.conftest import MODELS

STEP = 1e-4


def _step(mech, name, value, p):
    """A relative step; for a parameter at zero, a step relative to its natural size."""
    if value:
        return STEP * abs(value)
    names = mech.dae.p_names
    size = {"resist.force": p[names.index("load.mass")] * 9.80665 if "load.mass" in names else 1.0,
            "battery.resistance": 0.02, "load.gravity": 9.80665, "resist.torque": 1.0}
    return STEP * size.get(name, 1.0)


def _finite_differences(mech, p, of):
    """Central differences; at duty 1, second-order one-sided from below."""
    names, out = mech.dae.p_names, {}
    for i, n in enumerate(names):
        h, e = _step(mech, n, p[i], p), np.eye(len(p))[i]
        if n == "controller.duty" and p[i] == 1:
            out[n] = (3 * of(p) - 4 * of(p - h * e) + of(p - 2 * h * e)) / (2 * h)
        else:
            out[n] = (of(p + h * e) - of(p - h * e)) / (2 * h)
    return out


@pytest.mark.parametrize("model", ["case_b_elevator.toml", "elevator_kraken.toml", "arm_neo.toml"])
def test_time_derivatives_agree_with_finite_differences(model):
    """Case B (the integration in distance); the Kraken elevator, whose current limit
    and battery sag are active; the NEO arm (time windows, the crossing by the
    implicit function theorem)."""
    mech = everycalc.load(MODELS / model)
    p = mech.dae.parameters()
    s = sensitivities(mech, p=p)
    tight = everycalc.Simulator(mech, rtol=1e-12)
    T = tight.run(p).time_to_target
    assert s.time_to_target == pytest.approx(T, rel=1e-9)
    fd = _finite_differences(mech, p, lambda q: tight.run(q, check=False).time_to_target)  # steps past ranges
    for i, n in enumerate(mech.dae.p_names):
        floor = 1e-9 * T / _step(mech, n, p[i], p) * STEP
        assert s.d_time_to_target[n] == pytest.approx(fd[n], rel=1e-5, abs=floor), n
        # The relative figure (%/%) against the finite differences too, not against its own fields.
        assert s.relative[n] == pytest.approx(p[i] * fd[n] / T, rel=1e-5, abs=abs(p[i]) * floor / T), n


def test_duty_derivative_under_a_limit_is_from_below():
    """At duty 1 the terminal voltage sits on the bus: above 1 nothing changes (the
    exact model's derivative from above is 0), below it the time grows.  The
    derivative given is the one from below, and it is said."""
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    p = mech.dae.parameters()
    s = sensitivities(mech, p=p)
    assert any("one-sided, from below" in n for n in s.notes)
    i = mech.dae.p_names.index("controller.duty")
    tight = everycalc.Simulator(mech, rtol=1e-12)
    e = np.eye(len(p))[i]
    below = (tight.run(p).time_to_target - tight.run(p - 1e-4 * e, check=False).time_to_target) / 1e-4
    assert s.d_time_to_target["controller.duty"] == pytest.approx(below, rel=1e-3)
    assert s.d_time_to_target["controller.duty"] < 0


@pytest.mark.parametrize("model", ["case_b_elevator.toml", "elevator_kraken.toml"])
def test_loaded_speed_derivatives_agree_with_finite_differences(model):
    mech = everycalc.load(MODELS / model)
    p = mech.dae.parameters()
    s = sensitivities(mech, p=p)
    fd = _finite_differences(mech, p, lambda q: steady_state(mech, p=q, check=False).loaded_speed)
    for i, n in enumerate(mech.dae.p_names):
        floor = 1e-10 * s.loaded_speed / _step(mech, n, p[i], p) * STEP
        assert s.d_loaded_speed[n] == pytest.approx(fd[n], rel=1e-5, abs=floor), n
