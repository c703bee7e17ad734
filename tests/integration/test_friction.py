"""Coulomb and viscous friction on the load ([load] coulomb_friction, viscous_friction; the
Friction and RotaryFriction components) against closed forms written out here.

Case B with friction: m*dv/dt = A - B*v with the force F + F_c in A and the slope B + c
(the seed's eqs 3, 11-15 as tests/integration/test_closed_form.py writes them), so the
closed forms of that file hold with those two changes.
"""
import math

import numpy as np
import pytest

import everycalc
from everycalc.simulate.transient import Simulator
from everycalc.studies.linearize import feedforward
from tests.integration.test_closed_form import MOTOR, coefficients, linear, newton


def times(spec) -> list[float]:
    """The time to target by the compiled loop (vouched for by it), and by IDAS at an rtol of
    1e-10: at its default 1e-8, IDAS gives a rotary speed target to 2e-8, friction or none."""
    mech = everycalc.Mechanism.from_dict(spec, si=True)
    compiled = Simulator(mech, compiled=True)
    out = [compiled.run().time_to_target]
    assert compiled.compiled_last
    return out + [Simulator(mech, rtol=1e-10, compiled=False).run().time_to_target]

F_C, C = 50.0, 300.0   # N and N*s/m on Case B's 69.85 kg at 400 N


def rest_window(spec, span: float = 1.0, times: bool = False):
    """The body's speed over ``span`` s from rest, by IDAS (the transient study stops at rest
    where the drive cannot start the load, so this runs the window itself); with ``times``,
    (the sample times, the speeds)."""
    mech = everycalc.Mechanism.from_dict(spec, si=True)
    sim = Simulator(mech, compiled=False)
    p = mech.dae.parameters()
    ones = np.ones(len(mech.dae.x) + len(mech.dae.z))
    t, X, _ = sim.window(p, sim.ev.state(), sim.at_rest(p).z, span, ones)
    return (t, X[sim.ev.i_speed]) if times else X[sim.ev.i_speed]


def with_friction(spec, **load):
    spec["load"].update(load)
    return spec


@pytest.mark.usefixtures("both_paths")
def test_case_b_with_coulomb_and_viscous_friction_is_the_closed_form_with_f_plus_fc_and_b_plus_c():
    spec = with_friction(linear(), coulomb_friction=F_C, viscous_friction=C)
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    a, b = coefficients(100.0, 0.8, 0.0254, 1, 1.0, 400.0 + F_C)
    b += C
    v_ss, tau = a / b, 69.85 / b
    x = lambda t: v_ss * (t - tau * (1 - math.exp(-t / tau)))  # noqa: E731
    v = lambda t: v_ss * (1 - math.exp(-t / tau))               # noqa: E731
    t_star = newton(lambda t: x(t) - 0.3, v, 0.3 / v_ss + tau)
    assert res.transient.time_to_target == pytest.approx(t_star, rel=1e-8)
    assert res.steady_state.loaded_speed == pytest.approx(v_ss, rel=1e-10)
    tr = res.transient.traces
    assert np.max(np.abs(tr["position"] - [x(t) for t in tr["time"]])) <= 2e-9 * 0.3
    # IDAS at its rtol of 1e-8 follows the speed to 7e-8 of it here (4.5e-8 without the friction,
    # test_closed_form's bound of 5e-8); the compiled loop to 1e-10.
    assert np.max(np.abs(tr["speed"] - [v(t) for t in tr["time"]])) <= 1e-7 * v_ss
    # The friction matters: without it the same motion takes over 10 % less.
    plain = everycalc.solve(everycalc.Mechanism.from_dict(linear(), si=True)).transient.time_to_target
    assert t_star > 1.1 * plain


def test_a_rotary_load_with_friction_is_the_closed_form():
    spec = {"name": "flywheel", "kind": "rotary", "motor": dict(MOTOR, count=1),
            "gearbox": {"ratio": 10.0, "efficiency": 0.9},
            "load": {"inertia": 0.01, "torque": 1.0, "coulomb_friction": 0.5, "viscous_friction": 0.002},
            "target": {"speed": 50.0}}
    a = 10 * 0.9 * 0.43 - 1.5
    b = 100 * 0.9 * 0.43 / MOTOR["free_speed"] + 0.002
    assert times(spec) == pytest.approx([-0.01 / b * math.log(1 - 50.0 * b / a)] * 2, rel=1e-8)


@pytest.mark.parametrize("kind", ["linear", "rotary"])
def test_a_load_below_the_coulomb_level_at_rest_stays_at_rest(kind):
    # The drive's stall force at duty 0.2 is 0.2 * 1354 N = 271 N, under the 400 N the friction holds
    # (a rotary: 0.2 * 3.87 N*m = 0.774 N*m under 1 N*m); without the friction the load moves.
    if kind == "linear":
        spec = linear(force=0.0, duty=0.2)
        spec["load"]["coulomb_friction"] = 400.0
    else:
        spec = {"name": "flywheel", "kind": "rotary", "motor": dict(MOTOR, count=1),
                "gearbox": {"ratio": 10.0, "efficiency": 0.9}, "controller": {"duty": 0.2},
                "load": {"inertia": 0.01, "coulomb_friction": 1.0}, "target": {"angle": 1.0}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    assert not res.reached and "cannot start" in res.reason
    assert np.max(np.abs(rest_window(spec))) == 0.0
    del spec["load"]["coulomb_friction"]
    assert np.max(np.abs(rest_window(spec))) > 0.01
    assert everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient.reached


def test_ks_is_the_coulomb_part_in_volts_and_kv_carries_the_viscous_part():
    count, ratio, eff, r, ts, v_nom = 2, 100.0, 0.8, 0.0254, 0.43, 12.0
    spec = with_friction(linear(count=count), coulomb_friction=F_C, viscous_friction=C)
    spec["battery"] = {"resistance": 0.02}
    ff = feedforward(everycalc.Mechanism.from_dict(spec, si=True))
    plain = feedforward(everycalc.Mechanism.from_dict(linear(count=count), si=True))
    assert ff.kS == pytest.approx(F_C * r * v_nom / (count * ratio * eff * ts), rel=1e-12)
    assert plain.kS == 0.0
    assert ff.kG == pytest.approx(plain.kG, rel=1e-12)          # the 400 N, F_C not in it
    assert ff.kA == pytest.approx(plain.kA, rel=1e-12)
    assert ff.kV - plain.kV == pytest.approx(C * r * v_nom / (count * ratio * eff * ts), rel=1e-9)


def test_ks_of_a_rotary_load():
    spec = {"name": "flywheel", "kind": "rotary", "motor": dict(MOTOR, count=1),
            "gearbox": {"ratio": 10.0, "efficiency": 0.9},
            "load": {"inertia": 0.01, "coulomb_friction": 0.5}, "target": {"speed": 50.0}}
    ff = feedforward(everycalc.Mechanism.from_dict(spec, si=True))
    assert ff.kind == "simple"
    assert ff.kS == pytest.approx(0.5 * 12.0 / (10.0 * 0.9 * 0.43), rel=1e-12)


def test_friction_on_a_load_with_a_rotor_inertia():
    # The rotor lumps into the load through the gearbox (J + G^2*eta*J_r), the friction on the load.
    # The target, 80 rad/s, comes before the power turns round (at 93 rad/s, where the rotors'
    # inertial torque meets the motors': test_lossy_gearbox.py has the phase past it), so the
    # gearbox passes eta all the way, whichever law it has.
    j_r, g, eta, j, push, level = 1e-4, 10.0, 0.9, 0.01, 1.5, 0.1
    spec = {"name": "flywheel", "kind": "rotary", "motor": dict(MOTOR, count=1, rotor_inertia=j_r),
            "gearbox": {"ratio": g, "efficiency": eta},
            "load": {"inertia": j, "torque": -push, "coulomb_friction": level}, "target": {"speed": 80.0}}
    a, b = g * eta * 0.43 + push - level, g * g * eta * 0.43 / MOTOR["free_speed"]
    t_star = -(j + g * g * eta * j_r) / b * math.log(1 - 80.0 * b / a)
    assert times(spec) == pytest.approx([t_star] * 2, rel=1e-8)
