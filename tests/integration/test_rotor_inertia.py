"""Rotor inertia: the motors' rotors as a body joined to the load through the gearbox, reduced
to one body by flattening, against closed forms and a scipy model written out here.

Case B has no battery resistance, no limit and a constant load, so with the rotors lumped in
(each reflected through the gearbox and the drum: torque passes the gearbox at efficiency eta)
m_eff*dv/dt = A - B*v with m_eff = m + eta*N*J*G^2/r^2 and A, B from the seed's eqs 3, 11-15
(tests/integration/test_closed_form.py).  The arm has battery sag and a current limit, so its
reference is integrated by scipy from the equations written out below, not from everycalc's.
"""
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import everycalc
from everycalc import System
from everycalc import components as c
from everycalc.errors import EveryCalcError
from everycalc.mechanism.roles import Target
from tests.conftest import INCH, LBF, MODELS, POUND, RPM
from tests.integration.test_closed_form import MOTOR, coefficients, newton

pytestmark = pytest.mark.usefixtures("both_paths")

CASE_B = (MODELS / "case_b_elevator.toml").read_text()
NEO = dict(free_speed=5676 * RPM, stall_torque=2.6, stall_current=105.0, free_current=1.8)


def with_rotor(text: str, inertia: float, count: int | None = None) -> str:
    """A model file's text with [motor] rotor_inertia (and count) set."""
    motor = f'[motor]\nrotor_inertia = "{inertia!r} kg*m^2"\n'
    text = text.replace("[motor]\n", motor)
    return text.replace("count = 1\n", f"count = {count}\n") if count else text


@pytest.mark.parametrize("inertia", [1e-4, 1e-3])
@pytest.mark.parametrize("count", [1, 2])
def test_case_b_with_rotors_is_case_b_with_the_lumped_mass(write_toml, inertia, count):
    res = everycalc.solve(everycalc.load(write_toml(with_rotor(CASE_B, inertia, count))))
    ratio, eff, r, mass, force, target = 100.0, 0.8, 1 * INCH, 154 * POUND, 154 * LBF, 12 * INCH
    a, b = coefficients(ratio, eff, r, count, 1.0, force)
    lumped = mass + eff * count * inertia * ratio**2 / r**2
    v_ss, tau = a / b, lumped / b
    t_star = newton(lambda t: v_ss * (t - tau * (1 - math.exp(-t / tau))) - target,
                    lambda t: v_ss * (1 - math.exp(-t / tau)), target / v_ss + tau)
    assert lumped > 1.5 * mass     # the rotors are no small correction here
    # Case B's file with the lumped mass and no rotor: the same ODE, so the same integration error.
    plain = CASE_B.replace("count = 1\n", f"count = {count}\n").replace('"154 lb"', f'"{lumped!r} kg"')
    t_plain = everycalc.solve(everycalc.load(write_toml(plain, "plain.toml"))).transient.time_to_target
    assert res.transient.time_to_target == pytest.approx(t_plain, rel=1e-12)
    # Within 1e-8 of the closed form, except where the engine's own error on that plain mass is
    # larger: IDAS (rtol 1e-8) is off by 1.7e-8 on 25 t (1e-3 kg*m^2, two motors), with or without rotors.
    # Why (measured): IDAS's own global error, not the closed form (the compiled loop is 3e-12 off)
    # nor a clamp (there is none): tau 3.2 s against 3.19 s to the target, so nothing damps the
    # steps' errors and they add; erratic in rtol (1.2e-8: 4e-10 off; 1e-8: 1.7e-8; 5e-9: 8.9e-9;
    # 1e-9: 5e-10).  A default of 1e-9 met 1e-8 here but stalled a run rounding limits
    # (test_extreme_physics' 1000:1 traction case, not reached at 1e-9), so it is not the fix.
    engine_error = abs(t_plain - t_star) + 1e-12 * t_star
    assert abs(res.transient.time_to_target - t_star) <= max(1e-8 * t_star, engine_error)
    # Speeds to IDAS's 5e-8 of the running speed, as test_closed_form.py holds them.
    assert res.transient.final_speed == pytest.approx(v_ss * (1 - math.exp(-t_star / tau)), abs=5e-8 * v_ss)
    # The rotors store energy but change no steady state.
    assert res.steady_state.loaded_speed == pytest.approx(v_ss, rel=1e-10)


@pytest.mark.engine_free
def test_a_rotor_adds_no_state_and_a_zero_rotor_is_no_rotor(write_toml):
    plain = everycalc.load(MODELS / "case_b_elevator.toml").dae
    rotor = everycalc.load(write_toml(with_rotor(CASE_B, 1e-4))).dae
    zero = everycalc.load(write_toml(with_rotor(CASE_B, 0.0))).dae
    assert rotor.x_names == plain.x_names == ["load.s", "load.v"]
    assert rotor.z_names == plain.z_names == ["battery.i"]
    assert sorted(rotor.p_names) == sorted(plain.p_names + ["motor.rotor_inertia"])
    assert zero.p_names == plain.p_names and zero.x_names == plain.x_names
    assert [str(e) for e in zero.ode + zero.alg] == [str(e) for e in plain.ode + plain.alg]


@pytest.mark.engine_free
def test_rotor_inertia_is_a_parameter_only_where_there_is_a_rotor(write_toml):
    with pytest.raises(EveryCalcError, match=r"no rotor inertia; add `\[motor\] rotor_inertia`"):
        everycalc.load(MODELS / "case_b_elevator.toml").dae.parameters(**{"motor.rotor_inertia": 1e-4})
    dae = everycalc.load(write_toml(with_rotor(CASE_B, 1e-4))).dae
    assert dae.parameters(**{"motor.rotor_inertia": 2e-4})[dae.p_names.index("motor.rotor_inertia")] == 2e-4
    with pytest.raises(EveryCalcError, match="motor.rotor_inertia must be in"):
        dae.parameters(**{"motor.rotor_inertia": 0.0})
    with pytest.raises(EveryCalcError, match="motor.rotor_inertia"):
        everycalc.load(write_toml(CASE_B.replace("[motor]\n", '[motor]\nrotor_inertia = "-1 kg*m^2"\n')))


def arm_model(inertia, count=2, ratio=60.0, eff=0.9, emf=12.0, resistance=0.02, limit=40.0, vn=12.0,
              mass=5.0, d=0.4, start=-30 * math.pi / 180):
    """d(phi, w)/dt of models/arm_neo.toml with rotors, from the seed's motor law (eqs 15-16), a
    lossless controller holding each motor's current at the limit where duty 1 would pass it,
    the bus E - R*i_bus, and the arm's m*d^2 with the rotors reflected: eta*N*J*G^2."""
    ts, wf, i_s, i_f = NEO["stall_torque"], NEO["free_speed"], NEO["stall_current"], NEO["free_current"]
    lumped = mass * d**2 + eff * count * inertia * ratio**2

    def electrical(w):
        w_rel = ratio * w / wf                                  # motor speed / free speed
        limited = (limit + (i_s - i_f) * w_rel) * vn / i_s      # terminal voltage at the limit
        current = lambda vm: i_s * vm / vn - (i_s - i_f) * w_rel  # noqa: E731  per motor

        def residual(v_bus):
            vm = min(v_bus, limited)
            return v_bus - (emf - resistance * count * current(vm) * vm / v_bus)

        v_bus = brentq(residual, 1e-3, 2 * emf, xtol=1e-15, rtol=1e-15)
        vm = min(v_bus, limited)
        return v_bus, current(vm), ts * (vm / vn - w_rel)

    def rhs(t, y):
        torque = electrical(y[1])[2]
        gravity = mass * 9.80665 * d * math.cos(start + y[0])
        return [y[1], (count * ratio * eff * torque - gravity) / lumped]
    return rhs, electrical


@pytest.mark.parametrize("inertia", [2e-5, 1e-4])
def test_an_arm_with_rotors_matches_a_hand_written_scipy_model(write_toml, inertia):
    text = (MODELS / "arm_neo.toml").read_text()
    res = everycalc.solve(everycalc.load(write_toml(with_rotor(text, inertia))))
    rhs, electrical = arm_model(inertia)
    hit = lambda t, y: y[0] - 120 * math.pi / 180  # noqa: E731
    hit.terminal = True
    sol = solve_ivp(rhs, (0, 20), [0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-13, events=hit)
    t_ref, w_ref = sol.t_events[0][0], sol.y_events[0][0][1]
    plain = everycalc.solve(everycalc.load(MODELS / "arm_neo.toml")).transient.time_to_target
    assert res.transient.time_to_target > plain * (1 + 1e-3)   # the rotors slow it measurably
    assert res.transient.time_to_target == pytest.approx(t_ref, rel=1e-7)
    assert res.transient.final_speed == pytest.approx(w_ref, rel=1e-6)
    assert res.transient.peak_current == pytest.approx(40.0, rel=1e-9)   # at the limit from stall


def gear_pair(inertia_in, inertia_out, ratio, eff, input_first=True, gearboxes=1):
    """Battery, controller and a motor turning an inertia, a gearbox (or several side by side),
    and another inertia: two bodies on both sides of an ideal gearbox, built in code."""
    s = System("two inertias")
    bat, gnd = s.add(c.Battery("battery")), s.add(c.Ground("ground"))
    ctl = s.add(c.MotorController("controller"))
    mot = s.add(c.DCMotor("motor", **MOTOR))
    bodies = [c.Inertia("input", inertia=inertia_in), c.Inertia("output", inertia=inertia_out)]
    first, second = bodies if input_first else bodies[::-1]
    s.add(first), s.add(second)
    gbs = [s.add(c.Gearbox("gearbox" + "_twin" * k, ratio=ratio, efficiency=eff)) for k in range(gearboxes)]
    s.connect(bat.p, ctl.bus_p)
    s.connect(bat.n, ctl.bus_n, gnd.g)
    s.connect(ctl.out_p, mot.p)
    s.connect(ctl.out_n, mot.n)
    s.connect(mot.flange, bodies[0].flange, *[gb.flange_a for gb in gbs])
    s.connect(bodies[1].flange, *[gb.flange_b for gb in gbs])
    return s


@pytest.mark.parametrize("input_first", [True, False])
def test_inertias_on_both_sides_of_a_gearbox_are_one_body_with_the_lumped_inertia(input_first):
    ratio, eff, j_in, j_out, target = 10.0, 0.9, 2e-4, 0.01, 30.0
    s = gear_pair(j_in, j_out, ratio, eff, input_first)
    later = "output" if input_first else "input"           # the later-declared body keeps its states
    assert s.flatten().x_names == [f"{later}.phi", f"{later}.w"]
    mech = everycalc.Mechanism.of_system(s, [Target("position", target, "angle", variable="output.phi")])
    assert mech.dae.x_names == ["output.phi", "output.w"]   # unless it is a target's, as here
    assert mech.dae.z_names == ["battery.i"]
    assert str(mech.dae.observed["input.w"]) == "(gearbox.ratio*output.w)"
    res = everycalc.solve(mech)
    # At the output: (J_out + eta*G^2*J_in)*dw/dt = G*eta*T_s*(1 - G*w/w_f), from rest.
    lumped = j_out + eff * ratio**2 * j_in
    a, b = ratio * eff * MOTOR["stall_torque"], ratio**2 * eff * MOTOR["stall_torque"] / MOTOR["free_speed"]
    w_ss, tau = a / b, lumped / b
    t_star = newton(lambda t: w_ss * (t - tau * (1 - math.exp(-t / tau))) - target,
                    lambda t: w_ss * (1 - math.exp(-t / tau)), target / w_ss + tau)
    assert res.transient.time_to_target == pytest.approx(t_star, rel=1e-8)


# Case A's drive (seed figures, two CIMs, 13.97:1, 4 in wheels, 154 lb, mu 1.1) with rotors of
# 1e-4 kg*m^2 each behind a friction clamp: it slips from rest, since the drive's stall force is
# above the cap, and the rotors spin the wheel ahead of the ground until the ground catches up.
CIM = dict(free_speed=5330 * RPM, stall_torque=2.41, stall_current=131.0, free_current=2.7, count=2)
RATIO, EFF, WHEEL, MASS, MU, ROTOR = (40 / 12) * (40 / 14) * (22 / 15), 0.9, 2 * INCH, 154 * POUND, 1.1, 1e-4


def clamped(grip_time):
    s = System("rotors behind a clamp")
    bat, gnd = s.add(c.Battery("battery")), s.add(c.Ground("ground"))
    ctl = s.add(c.MotorController("controller"))
    mot = s.add(c.DCMotor("motor", rotor_inertia=ROTOR, **CIM))
    gb = s.add(c.Gearbox("gearbox", ratio=RATIO, efficiency=EFF))
    rotors, load = EFF * RATIO**2 * 2 * ROTOR, MASS * WHEEL**2     # at the clamp
    clamp = s.add(c.FrictionClampBetweenBodies(
        "traction", friction_coefficient=MU, normal_force=MASS * 9.80665, radius=WHEEL, grip_time=grip_time,
        slope_scale=rotors * load / (rotors + load) / grip_time))
    wheel, body = s.add(c.Wheel("drive", radius=WHEEL)), s.add(c.Mass("load", mass=MASS))
    s.connect(bat.p, ctl.bus_p)
    s.connect(bat.n, ctl.bus_n, gnd.g)
    s.connect(ctl.out_p, mot.p)
    s.connect(ctl.out_n, mot.n)
    s.connect(mot.flange, gb.flange_a)
    s.connect(gb.flange_b, clamp.flange_a)
    s.connect(clamp.flange_b, wheel.flange_a)
    s.connect(wheel.flange_b, body.flange)
    return s.flatten()


def idas(dae, grid):
    """The flat DAE integrated by IDAS as it stands (x, z, p, ode, alg), from a consistent start."""
    p = dae.parameters()
    z0 = ca.rootfinder("z0", "newton", {"x": dae.zs, "p": ca.vertcat(dae.xs, dae.ps), "g": dae.algs})(
        [0.0] * len(dae.z), list(dae.x0) + list(p))
    run = ca.integrator("run", "idas", {"x": dae.xs, "z": dae.zs, "p": dae.ps, "ode": dae.odes, "alg": dae.algs},
                        0, grid, {"abstol": 1e-12, "reltol": 1e-10, "max_num_steps": 100000})
    return np.array(run(x0=dae.x0, z0=z0, p=p)["xf"])


def coulomb(grid):
    """(motor speed, position, speed) at each time, by scipy, from Coulomb's law with an exact
    switch: slipping, the clamp passes its cap mu*m*g*r; from the instant the wheel's rim
    comes down to the ground speed, rotors and load are one body, m + eta*N*J*G^2/r^2."""
    rotors, cap = EFF * RATIO**2 * 2 * ROTOR, MU * MASS * 9.80665 * WHEEL
    drive = lambda w: RATIO * EFF * 2 * CIM["stall_torque"] * (1 - RATIO * w / CIM["free_speed"])  # noqa: E731
    grip = lambda t, y: y[0] * WHEEL - y[2]  # noqa: E731   rim speed minus ground speed
    grip.terminal, grip.direction = True, -1
    slip = solve_ivp(lambda t, y: [(drive(y[0]) - cap) / rotors, y[2], cap / WHEEL / MASS], (0, 1), [0, 0, 0],
                     method="DOP853", rtol=1e-13, atol=1e-14, events=grip, dense_output=True)
    t_grip = slip.t_events[0][0]
    one = solve_ivp(lambda t, y: [y[1], drive(y[1] / WHEEL) / WHEEL / (MASS + rotors / WHEEL**2)],
                    (t_grip, 1), slip.y_events[0][0][1:], method="DOP853", rtol=1e-13, atol=1e-14, dense_output=True)
    ref = np.array([slip.sol(t) if t < t_grip else np.r_[one.sol(t)[1] / WHEEL, one.sol(t)] for t in grid]).T
    return ref * np.array([[RATIO], [1], [1]]), t_grip


@pytest.mark.engine_free
def test_a_clamp_keeps_rotors_and_load_two_bodies_and_the_wheel_spins_ahead():
    dae = clamped(1e-3)
    assert dae.x_names == ["motor.w", "load.s", "load.v"]    # two bodies: no reduction through a clamp
    grid = list(np.linspace(0.005, 0.3, 60))
    ref, t_grip = coulomb(grid)
    assert 0.05 < t_grip < 0.1
    slipping = [i for i, t in enumerate(grid) if t < t_grip]
    rim = lambda X: X[0] / RATIO * WHEEL  # noqa: E731
    errors = {}
    for grip_time in (1e-3, 1e-4):
        X = idas(clamped(grip_time), grid)
        assert np.all(rim(X)[slipping] > X[2, slipping])     # the wheel spins ahead of the ground,
        assert rim(X)[0] > 2 * X[2, 0]                        # at first more than twice as fast
        # Slipping, the law is Coulomb's exactly, until the last T of the slip.
        exact = [i for i in slipping if grid[i] < t_grip - grip_time]
        assert np.max(np.abs(X[:, exact] / ref[:, exact] - 1)) < 1e-8
        after = [i for i, t in enumerate(grid) if t > t_grip + 0.02]
        assert np.max(np.abs(rim(X)[after] - X[2, after])) < 1e-9 * X[2, after].max()   # gripping again
        errors[grip_time] = np.max(np.abs(X[:, after] / ref[:, after] - 1))
    # Past the grip the slip's last T decayed instead of stopping: an error of order T^2,
    # a hundredth for a tenth of the grip time (3.0e-5 and 3.0e-7 measured).
    assert errors[1e-3] < 1e-4 and errors[1e-4] < errors[1e-3] / 50


@pytest.mark.engine_free
def test_a_rate_of_a_variable_the_loop_determines_is_refused():
    # FrictionClampBetweenBodies with no rotor: its drive side's speed is algebraic.
    s = System("no rotor")
    bat, gnd = s.add(c.Battery("battery")), s.add(c.Ground("ground"))
    ctl = s.add(c.MotorController("controller"))
    mot = s.add(c.DCMotor("motor", **CIM))
    clamp = s.add(c.FrictionClampBetweenBodies("traction", friction_coefficient=MU, normal_force=600.0,
                                               radius=WHEEL))
    body = s.add(c.Inertia("load", inertia=0.1))
    s.connect(bat.p, ctl.bus_p)
    s.connect(bat.n, ctl.bus_n, gnd.g)
    s.connect(ctl.out_p, mot.p)
    s.connect(ctl.out_n, mot.n)
    s.connect(mot.flange, clamp.flange_a)
    s.connect(clamp.flange_b, body.flange)
    with pytest.raises(EveryCalcError, match=r"needs the rate of traction.flange_a.w, but that is no function"):
        s.flatten()


@pytest.mark.engine_free
def test_motors_says_every_library_rotor_inertia_is_unknown(capsys):
    from everycalc.cli import main
    assert main(["motors"]) == 0
    out = capsys.readouterr().out
    head, _, rest = out.partition("\nsources:\n")
    assert head.splitlines()[0].endswith("rotor inertia")
    assert all(line.endswith(" unknown") for line in head.splitlines()[1:] if line.strip())
    assert "WPILib's DCMotor table) gives none" in rest


@pytest.mark.engine_free
def test_a_library_rotor_inertia_with_its_source_is_shown_and_used(monkeypatch, capsys, write_toml):
    import everycalc.motors as motors
    lib = {name: dict(entry) for name, entry in motors.library().items()}
    lib["BAG"] |= {"rotor_inertia": "1e-4 kg*m^2", "rotor_inertia_source": "a test's own figure"}
    monkeypatch.setattr(motors, "library", lambda: lib)
    from everycalc.cli import main
    assert main(["motors"]) == 0
    out = capsys.readouterr().out
    assert next(line for line in out.splitlines() if line.startswith("BAG ")).endswith("1e-4 kg*m^2")
    assert "    rotor inertia: a test's own figure" in out
    dae = everycalc.load(write_toml(CASE_B)).dae
    assert dae.p_values[dae.p_names.index("motor.rotor_inertia")] == 1e-4
    given = everycalc.load(write_toml(with_rotor(CASE_B, 2e-4), "given.toml")).dae   # the file's wins
    assert given.p_values[given.p_names.index("motor.rotor_inertia")] == 2e-4


@pytest.mark.engine_free
def test_bodies_joined_twice_over_are_one_line():
    s = gear_pair(2e-4, 0.01, 10.0, 0.9, gearboxes=2)   # a second path from input to output
    with pytest.raises(EveryCalcError, match=r"^\w+: an equation constrains output.w .* joined twice over"):
        s.flatten()
