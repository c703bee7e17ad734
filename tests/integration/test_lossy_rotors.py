"""The direction-aware gearbox between rotors and a [traction] clamp (two bodies:
FrictionClampBetweenBodies): test_lossy_traction's drivetrain pushed past its free speed by an
assisting force F, with 1e-4 kg*m^2 rotors, against a scipy model written out here with the
rotors lumped into the body (the clamp grips throughout, so rotors and body turn as one).

n motors, each torque tau_m = T_s*(1 - G*v/(r*w_f)) at full duty, rotors J each turning at
G*v/r; the gearbox's input torque (all motors) tau_in = n*(tau_m - J*G*dv/dt/r), and the body
takes the gearbox's output over the wheel, M*dv/dt = (output torque)/r + F:
  forward (tau_in > 0), output G*eta*tau_in:
      (M + eta*n*J*G^2/r^2)*dv/dt = n*G*eta*tau_m/r + F;
  back-driven (tau_in < 0), output G*tau_in/eta_back:
      (M + n*J*G^2/(eta_back*r^2))*dv/dt = n*G*tau_m/(eta_back*r) + F.
The switch is where tau_in = 0: there the gearbox passes nothing, dv/dt = F/M in both phases,
and the motors still push a little (tau_m = J*G*F/(M*r)): the rotors' own inertia back-drives
the gearbox before the free speed.  Gripping from rest, the clamp's slip stays zero, so its
grip law's O(T^2) departure from Coulomb's switch never enters.
"""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import everycalc
from everycalc.simulate.two_bodies import HELD_ROTOR
from tests.integration.test_friction import times
from tests.integration.test_lossy_traction import ETA, F, G, GRAV, M, N, R, T_S, V_F, W_F, drivetrain

ROTOR = 1e-4


def pushed(back: float | None, rotor: float = ROTOR, mu: float = 5.0, between: float = 0.5) -> dict:
    """The drivetrain with ``back`` its gearbox's back_efficiency (None: the default, eta), its
    target ``between`` the free speed (0) and the back-driven settling speed (1)."""
    eta_back = back or ETA
    settle = V_F * (1 + F * eta_back * R / (N * G * T_S))   # n*G*tau_m/(eta_back*r) + F = 0
    spec = drivetrain(V_F + between * (settle - V_F), mu, rotor)
    if back is not None:
        spec["gearbox"]["back_efficiency"] = back
    return spec


def lumped_time(target: float, back: float, rotor: float = ROTOR) -> float:
    """The time to ``target`` by the two phases above (scipy, rtol 1e-12)."""
    tau_m = lambda v: T_S * (1 - G * v / (R * W_F))  # noqa: E731
    forward = lambda t, y: [(N * G * ETA * tau_m(y[0]) / R + F) / (M + ETA * N * rotor * G**2 / R**2)]  # noqa: E731
    backward = lambda t, y: [(N * G * tau_m(y[0]) / (back * R) + F) / (M + N * rotor * G**2 / (back * R**2))]  # noqa: E731
    switch = lambda t, y: N * (tau_m(y[0]) - rotor * G * forward(t, y)[0] / R)  # noqa: E731   tau_in
    switch.terminal, switch.direction = True, -1
    one = solve_ivp(forward, (0, 100), [0.0], method="DOP853", rtol=1e-12, atol=1e-14, events=switch)
    assert one.y_events[0][0][0] < V_F   # back-driven before the free speed (above)
    hit = lambda t, y: y[0] - target  # noqa: E731
    hit.terminal = True
    two = solve_ivp(backward, (one.t_events[0][0], 100), one.y_events[0][0], method="DOP853", rtol=1e-12,
                    atol=1e-14, events=hit)
    return two.t_events[0][0]


@pytest.mark.parametrize("back", [0.7, None], ids=["back_efficiency 0.7", "default"])
def test_rotors_pushed_past_the_free_speed_take_the_lumped_two_phase_time(back):
    spec = pushed(back)
    mech = everycalc.Mechanism.from_dict(spec, si=True)
    assert type(mech.system.components["gearbox"]) is everycalc.components.LossyGearbox
    assert type(mech.system.components["traction"]).__name__ == "FrictionClampBetweenBodies"
    assert 5.0 * M * GRAV > N * G * ETA * T_S / R   # the cap is never reached: it grips throughout
    expected = lumped_time(spec["target"]["speed"], back or ETA)
    assert times(spec) == pytest.approx([expected] * 2, rel=1e-8)   # the compiled loop, IDAS


@pytest.mark.engine_free
@pytest.mark.parametrize("rotor", [1e-5, ROTOR])
def test_the_stall_figures_with_rotors_are_the_massless_drives(rotor):
    """Held at rest nothing accelerates, and the drive pushes: the stall load is the motors'
    stall force n*G*eta*T_s/r, or the clamp's cap mu*M*g where that is less, with the current at
    the traction limit the motors' where their torque is the cap (the seed's eq 16); the loaded
    speed is where the back-driven drive balances F: n*G*tau_m/(eta_back*r) = -F.  Newton found
    no operating point of the direction-aware gearbox held at under 1e-6 of 1e-5 kg*m^2 rotors
    (steady_state.held_evaluator)."""
    assert HELD_ROTOR[-1] < 1e-6
    gripping = everycalc.steady_state(everycalc.Mechanism.from_dict(pushed(0.7, rotor), si=True))
    assert gripping.stall_load == pytest.approx(N * G * ETA * T_S / R, rel=1e-12)
    assert gripping.loaded_speed == pytest.approx(V_F * (1 + F * 0.7 * R / (N * G * T_S)), rel=1e-9)
    mu = 0.5
    slipping = everycalc.steady_state(everycalc.Mechanism.from_dict(pushed(0.7, rotor, mu), si=True))
    cap = mu * M * GRAV
    assert slipping.stall_load == pytest.approx(cap, rel=1e-12) and slipping.stall_load_by == "traction"
    from tests.integration.test_closed_form import MOTOR
    torque = cap * R / (G * ETA * N)
    current = (MOTOR["stall_current"] - MOTOR["free_current"]) * torque / T_S + MOTOR["free_current"]
    assert slipping.traction_limited_current == pytest.approx(current, rel=1e-12)


def test_a_graph_file_takes_back_efficiency_with_rotors_behind_a_clamp(write_toml, capsys):
    """The template's graph (inspect --graph) with its gearbox a Gearbox given back_efficiency, as
    a person writes it: the same rule makes it the LossyGearbox, and it runs as the template.  The
    printed graph, a LossyGearbox by name, holds at rest as its seed's twin too: held on its own
    law at 1e-15 of the rotors the wheel "slipped" by rounding (2e-4), under a cap 6 times the
    motors' stall force."""
    from everycalc.cli import main
    spec = pushed(0.7)
    template = everycalc.Mechanism.from_dict(spec, si=True)
    assert main(["inspect", str(write_toml(_toml(spec), "pushed.toml")), "--graph"]) == 0
    printed = capsys.readouterr().out
    text = printed.replace('type = "LossyGearbox"', 'type = "Gearbox"')
    text = "\n".join(line for line in text.splitlines() if not line.startswith(("hold_scale", "torque_scale")))
    assert 'back_efficiency = 0.7' in text and 'type = "FrictionClampBetweenBodies"' in text
    graph = everycalc.load(write_toml(text, "graph.toml"))
    assert type(graph.system.components["gearbox"]) is everycalc.components.LossyGearbox
    a, b = everycalc.solve(template), everycalc.solve(graph)
    assert b.transient.time_to_target == pytest.approx(a.transient.time_to_target, rel=1e-12)
    for held in (b.steady_state, everycalc.steady_state(everycalc.load(write_toml(printed, "printed.toml")))):
        assert held.stall_load == pytest.approx(N * G * ETA * T_S / R, rel=1e-12) and held.stall_load_by == "motors"


def _toml(spec: dict) -> str:
    """``spec`` (SI numbers) as a file's text, each quantity with its SI unit."""
    units = {"free_speed": "rad/s", "stall_torque": "N*m", "stall_current": "A", "free_current": "A",
             "rotor_inertia": "kg*m^2", "radius": "m", "mass": "kg", "force": "N", "speed": "m/s"}
    out = [f'name = "{spec["name"]}"', f'kind = "{spec["kind"]}"']
    for section, body in spec.items():
        if isinstance(body, dict):
            out.append(f"[{section}]")
            out += [f'{k} = "{v!r} {units[k]}"' if k in units else f"{k} = {v!r}" for k, v in body.items()]
    return "\n".join(out) + "\n"


def test_the_seeds_twin_is_built_once_and_only_behind_a_clamp():
    """Not a number: which mechanisms take their held figures from the seed's twin."""
    from everycalc.simulate.evaluate import Evaluator
    from everycalc.simulate.steady_state import held_evaluator
    ev = Evaluator(everycalc.Mechanism.from_dict(pushed(0.7), si=True))
    p = ev.dae.parameters()
    twin, q = held_evaluator(ev, p)
    assert twin is not ev and type(twin.mech.system.components["gearbox"]) is everycalc.components.Gearbox
    assert held_evaluator(ev, p)[0] is twin
    assert dict(zip(twin.dae.p_names, q)).items() <= dict(zip(ev.dae.p_names, p)).items()
    plain = Evaluator(everycalc.Mechanism.from_dict(pushed(0.7, rotor=None), si=True))   # no rotors: one body
    assert held_evaluator(plain, plain.dae.parameters())[0] is plain
    assert np.all(np.isfinite(q))
