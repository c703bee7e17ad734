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
from scipy.integrate import simpson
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


def interval_energies(t, w, tau_each, count, ratio, load_energy):
    """(E_motor, E_load) over the samples where the load drives the motors (tau_each*w < 0):
    E_motor = -integral of N*tau_each*G*w dt, E_load = the load side's energy given up,
    -(load_energy[last] - load_energy[first]), over the longest such run of samples."""
    back = tau_each * w < 0
    runs, start = [], None
    for k, b in enumerate(back):
        if b and start is None:
            start = k
        if (not b or k == len(back) - 1) and start is not None:
            runs.append((start, k if b else k - 1))
            start = None
    i, j = max(runs, key=lambda r: r[1] - r[0])
    into = -count * tau_each[i:j + 1] * ratio * w[i:j + 1]
    # Simpson's rule on the samples (the trapezoid's error on a swing's 50 samples was 2.4e-3)
    return float(simpson(into, x=t[i:j + 1])), -(load_energy[j] - load_energy[i]), j - i


@pytest.mark.parametrize("back", [0.6, None])
def test_an_arm_swinging_over_the_top_gives_its_motors_back_efficiency_of_what_gravity_gives(back):
    # One NEO spinning a 2 kg arm round at 20:1: past the top gravity drives it above the motors'
    # free speed, and the load drives the motors.  Over those samples the arm gives up kinetic and
    # potential energy, m*g*d*sin(angle) + J*w^2/2, and the motors take eta_back of it.
    fig = motor_figures("NEO")
    gearbox = {"ratio": 20.0, "efficiency": 0.9} | ({"back_efficiency": back} if back else {})
    spec = {"name": "spin", "kind": "rotary", "motor": {"name": "NEO"}, "gearbox": gearbox,
            "load": {"mass": 2.0, "cg_distance": 0.3, "gravity": True}, "target": {"angle": 3 * 2 * np.pi}}
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True)).transient
    assert res.reached, res.reason
    tr = res.traces
    t, w, angle = tr["time"], tr["speed"], tr["position"]
    tau_each = fig["stall_torque"] * (tr["motor_current"] - fig["free_current"] * tr["bus_voltage"]
                                      / fig["nominal_voltage"]) / (fig["stall_current"] - fig["free_current"])
    j = 2.0 * 0.3**2
    energy = 2.0 * 9.80665 * 0.3 * np.sin(angle) + 0.5 * j * w**2
    e_motor, e_load, samples = interval_energies(t, w, tau_each, 1, 20.0, energy)
    assert samples >= 20 and e_load > 0
    assert e_motor == pytest.approx((back or 0.9) * e_load, rel=QUADRATURE)


@pytest.mark.parametrize("neutral", ["coast", "brake"])
def test_a_browned_out_drivetrain_gives_its_motors_back_efficiency_of_what_it_loses(neutral):
    # tests/integration/test_brownout.py's drivetrain (4 CIMs, 10.71:1 at 0.95, 60 kg) browns out
    # mid-run: off, the body drives the motors, through the gearbox backwards.  Coasting a motor
    # draws no current, its torque the free-current term -T_s*(I_f/I_s)*a; braked its terminals
    # are shorted, -T_s*a (brownout_scipy.py): either way k*v, a = G*v/(r*w_f), so the power into
    # the motors is N*k*G*v^2/r and, the motors' pull on the body linear in v, v decays
    # exponentially between any two samples: the integral of v^2 over one is (v0^2 - v1^2)/(2*L),
    # L = ln(v0/v1)/dt, exact.  Over each brownout the body gives up m*v^2/2, and the motors take
    # eta_back of it.
    from tests.integration.test_brownout import DRIVETRAIN, with_
    d = with_(DRIVETRAIN, brownout={"neutral": neutral}, target={"distance": "3 m"})
    res = everycalc.solve(everycalc.Mechanism.from_dict(d)).transient
    assert res.brownouts and res.brownouts[0].end is not None
    t, v = res.traces["time"], res.traces["speed"]
    wf, ts, i_s, i_f, ratio, r, n, m = 5330 * 2 * np.pi / 60, 2.41, 131.0, 2.7, 10.71, 0.0762, 4, 60.0
    k = ts * (i_f / i_s if neutral == "coast" else 1.0) * ratio / (r * wf)   # motor torque per m/s
    checked = 0
    for b in res.brownouts:
        if b.end is None:
            continue
        idx = np.flatnonzero((t >= b.start) & (t <= b.end))
        e_motor = 0.0
        for i0, i1 in zip(idx[:-1], idx[1:]):
            dt, v0, v1 = t[i1] - t[i0], v[i0], v[i1]
            if dt > 0:
                e_motor += n * k * ratio / r * (v0**2 - v1**2) / (2 * np.log(v0 / v1) / dt)
        e_load = 0.5 * m * (v[idx[0]] ** 2 - v[idx[-1]] ** 2)
        assert e_load > 0
        assert e_motor == pytest.approx(0.95 * e_load, rel=1e-6)
        checked += 1
    assert checked >= 10


@pytest.mark.parametrize("back", [0.7, None])
def test_rotors_behind_a_clamp_take_back_efficiency_of_what_the_load_gives_less_their_own_energy(back, both_paths):
    # tests/integration/test_lossy_rotors.py's drivetrain: 2 motors with 1e-4 kg*m^2 rotors behind
    # a gripping clamp, pushed past their free speed by F.  From the first sample past it the
    # gearbox is back-driven: the load gives it E_load = F*(distance) - (the body's kinetic energy
    # gained), the gearbox passes eta_back of it to its input, and there the rotors gain kinetic
    # energy N*J*(G*v/r)^2/2 (a third of it here: the check fails by that much without it) and
    # the motors take the rest, E_motor = -integral of N*tau_each*G*v/r dt, their torque read from
    # their current by the seed's eq 16 as above (12 V nominal, an ideal battery).  Simpson's rule
    # on the samples: IDAS's 24 were 2.6e-7 off, the compiled loop's 186 1e-9.
    from tests.integration.test_closed_form import MOTOR
    from tests.integration.test_lossy_rotors import ROTOR, pushed
    from tests.integration.test_lossy_traction import ETA, F, G, M, N, R, V_F
    res = everycalc.solve(everycalc.Mechanism.from_dict(pushed(back), si=True)).transient
    assert res.reached, res.reason
    tr = res.traces
    i = np.flatnonzero(tr["speed"] >= V_F)[0]
    t, v, s, current, bus = (tr[k][i:] for k in ("time", "speed", "position", "motor_current", "bus_voltage"))
    ts, i_s, i_f = MOTOR["stall_torque"], MOTOR["stall_current"], MOTOR["free_current"]
    tau_each = ts * (current - i_f * bus / 12.0) / (i_s - i_f)
    w = G * v / R   # the rotors' speed, gripping
    e_motor = float(simpson(-N * tau_each * w, x=t))
    e_rotors = 0.5 * N * ROTOR * (w[-1] ** 2 - w[0] ** 2)
    e_load = F * (s[-1] - s[0]) - 0.5 * M * (v[-1] ** 2 - v[0] ** 2)
    assert len(t) >= 20 and e_load > 0 and e_rotors > 0.3 * e_load
    assert e_motor + e_rotors == pytest.approx((back or ETA) * e_load, rel=1e-5)
