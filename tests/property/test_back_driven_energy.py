"""The energy test for back-driven runs (test_invariants.py checks forward runs, where nothing
drives the motors backwards): a gearbox with a back_efficiency generates no power.

A flywheel pushed past its free speed by an assisting torque T back-drives the gearbox.  From
the first sample past the free speed to the target, the load gives the gearbox
E_load = T*(angle turned) - (kinetic energy gained), and the motors take
E_motor = -integral of N*tau_each*G*w dt, their torque read from their current by the seed's
eq 16 (tau = T_s*(i - I_f*V/V_nom)/(I_s - I_f), at V = duty*bus: no limit is set).  The
gearbox passes eta_back of what it is given: E_motor = eta_back*E_load, so E_motor <= E_load.
Without back_efficiency, eta_back is the efficiency (issue 17's default).  The seed's gearbox (a
Gearbox in a System built in code: files give the direction-aware one wherever it can be
back-driven) passes 1/eta of it, more than it is given; the test checks that it fails there, so
the check can tell the two apart.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import everycalc
from everycalc.motors import motor_figures
from tests.integration.graphs_in_code import seed_flywheel
from tests.property.conftest import examples

QUADRATURE = 2e-3   # relative: the trapezoidal rule over the output grid
MOTORS = ["NEO", "Falcon 500", "Kraken X60", "CIM", "775pro", "NEO 550"]


def back_driven_energies(motor: str, count: int, ratio: float, eff: float, back: float | None, inertia: float,
                         push: float, between: float, seed: bool = False) -> tuple[float, float]:
    """(E_motor, E_load) over the back-driven part of a run to a speed ``between`` the free speed
    (0) and the back-driven settling speed (1)."""
    fig = motor_figures(motor)
    ts, wf, i_s, i_f, v_nom = (fig[k] for k in ("stall_torque", "free_speed", "stall_current", "free_current",
                                               "nominal_voltage"))
    w_free = wf / ratio
    w_back = w_free * (1 + push * (back or eff) / (count * ratio * ts))
    target = w_free + between * (w_back - w_free)
    if seed:   # a Gearbox built in code: the seed's law, eta whichever way
        mech = seed_flywheel(motor=dict(fig, count=count), ratio=ratio, eff=eff, inertia=inertia, push=push,
                             target=target)
    else:      # back None: the default, the efficiency
        gearbox = {"ratio": ratio, "efficiency": eff} | ({"back_efficiency": back} if back else {})
        spec = {"name": "pushed", "kind": "rotary", "motor": {"name": motor, "count": count}, "gearbox": gearbox,
                "load": {"inertia": inertia, "torque": -push}, "target": {"speed": target}}
        mech = everycalc.Mechanism.from_dict(spec, si=True)
    res = everycalc.solve(mech).transient
    assert res.reached, res.reason
    tr = res.traces
    i = np.flatnonzero(tr["speed"] >= w_free)[0]
    t, w, angle = tr["time"][i:], tr["speed"][i:], tr["position"][i:]
    v = tr["bus_voltage"][i:]
    tau_each = ts * (tr["motor_current"][i:] - i_f * v / v_nom) / (i_s - i_f)
    into_motors = -count * tau_each * ratio * w
    e_motor = float(np.sum(np.diff(t) * (into_motors[1:] + into_motors[:-1]) / 2))
    e_load = push * (angle[-1] - angle[0]) - 0.5 * inertia * (w[-1] ** 2 - w[0] ** 2)
    return e_motor, e_load


@st.composite
def pushed_flywheel(draw):
    return dict(motor=draw(st.sampled_from(MOTORS)), count=draw(st.integers(1, 4)),
                ratio=draw(st.floats(2, 50)), eff=draw(st.floats(0.5, 1)),
                back=draw(st.one_of(st.none(), st.floats(0.3, 1))),   # None: the default, the efficiency
                inertia=draw(st.floats(1e-3, 0.1)), between=draw(st.floats(0.2, 0.9)),
                push_share=draw(st.floats(0.1, 2)))


@settings(max_examples=examples("solve") // 6)
@given(pushed_flywheel())
def test_a_back_driven_gearbox_generates_no_power(case):
    fig = motor_figures(case["motor"])
    share = case.pop("push_share")   # the push as a share of the drive's stall torque at the output
    push = share * case["count"] * case["ratio"] * fig["stall_torque"]
    e_motor, e_load = back_driven_energies(push=push, **case)
    assert e_load > 0
    assert e_motor <= e_load * (1 + QUADRATURE), (e_motor, e_load)


@pytest.mark.parametrize("back", [0.4, 0.8, 1.0, None])
def test_a_back_driven_gearbox_passes_back_efficiency_of_the_power_it_is_given(back):
    e_motor, e_load = back_driven_energies("NEO", 1, 10.0, 0.8, back, 0.01, 3.0, 0.8)
    assert e_motor == pytest.approx((back or 0.8) * e_load, rel=QUADRATURE)   # None: the default, eta


def test_the_seeds_gearbox_generates_power_back_driven():
    e_motor, e_load = back_driven_energies("NEO", 1, 10.0, 0.8, None, 0.01, 3.0, 0.8, seed=True)
    assert e_motor == pytest.approx(e_load / 0.8, rel=QUADRATURE)
    assert e_motor > 1.2 * e_load
