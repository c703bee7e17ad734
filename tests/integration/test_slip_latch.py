"""Wheel slip with static and kinetic friction (issue 17 item 4): the slip latch
(components/slip.py, mechanism/slip.py), an automaton run by the compiled loop and by IDAS
(both_paths), against closed forms and a scipy model written out here.

Case A's drive (two of the seed's CIMs, 13.97:1, 4 in wheels, 154 lb) with mu_s = 1.1 and
mu_k = 0.9, no battery resistance and no limit, so the drive's force at the ground speed v is
the seed's straight line F(v) = A - B*v (eqs 3, 11-15): A = N*G*eta*T_s/r = 1193 N, above
mu_s*m*g = 754 N, so the wheel breaks loose at once.  Massless drive side: slipping, the load
takes mu_k*m*g, v = mu_k*g*t, until F(v) = mu_k*m*g at v1 = (A - mu_k*m*g)/B; gripping from
there, m*dv/dt = A - B*v, a first-order approach to A/B: two phases in closed form.  With rotors
(1e-4 kg*m^2 each) the drive side is a body: slipping, the rotors (eta*N*J*G^2 at the wheel)
take the drive's torque less mu_k*m*g*r; the wheel grips when its rim comes down to the ground
speed, and the two are one body from there (scipy, with the exact switch).
"""
import json
import math

import pytest
from scipy.integrate import solve_ivp

import everycalc
from everycalc.errors import EveryCalcError
from tests.conftest import INCH, MODELS, POUND, RPM

CIM = dict(free_speed=5330 * RPM, stall_torque=2.41, stall_current=131.0, free_current=2.7)
COUNT, RATIO, EFF, WHEEL, MASS = 2, (40 / 12) * (40 / 14) * (22 / 15), 0.9, 2 * INCH, 154 * POUND
MU_S, MU_K, ROTOR, TARGET, G0 = 1.1, 0.9, 1e-4, 20 * 12 * INCH, 9.80665
A = COUNT * RATIO * EFF * CIM["stall_torque"] / WHEEL           # N: the drive's force at rest
B = A * RATIO / (WHEEL * CIM["free_speed"])                       # N*s/m: its fall with speed


def latched(write_toml, rotor: float | None = None, mu_s=MU_S, mu_k=MU_K, name="latch.toml"):
    text = (MODELS / "case_a_drivetrain.toml").read_text().replace(
        "friction_coefficient = 1.1", f"static_friction_coefficient = {mu_s!r}\nkinetic_friction_coefficient = {mu_k!r}")
    if rotor is not None:
        text = text.replace("[motor]\n", f'[motor]\nrotor_inertia = "{rotor!r} kg*m^2"\n')
    return write_toml(text, name)


def two_phases():
    """(end of the slip, time to target, speed there), closed form."""
    v1 = (A - MU_K * MASS * G0) / B
    t1, s1 = v1 / (MU_K * G0), v1**2 / (2 * MU_K * G0)
    v_ss, tau = A / B, MASS / B
    s = lambda t: s1 + v_ss * (t - t1) + (v1 - v_ss) * tau * (1 - math.exp(-(t - t1) / tau))  # noqa: E731
    v = lambda t: v_ss + (v1 - v_ss) * math.exp(-(t - t1) / tau)  # noqa: E731
    t = t1 + (TARGET - s1) / v_ss + tau
    for _ in range(60):
        t -= (s(t) - TARGET) / v(t)
    return t1, t, v(t)


def two_bodies():
    """(grip, time to target, speed there, the slip phase's solution) by scipy, exact switch."""
    rotors, cap = EFF * RATIO**2 * COUNT * ROTOR, MU_K * MASS * G0 * WHEEL
    drive = lambda w: RATIO * EFF * COUNT * CIM["stall_torque"] * (1 - RATIO * w / CIM["free_speed"])  # noqa: E731
    grip = lambda t, y: y[0] * WHEEL - y[2]  # noqa: E731
    grip.terminal, grip.direction = True, -1
    slip = solve_ivp(lambda t, y: [(drive(y[0]) - cap) / rotors, y[2], cap / WHEEL / MASS], (0, 10), [0, 0, 0],
                     method="DOP853", rtol=1e-13, atol=1e-14, events=grip, dense_output=True)
    t_grip, w1 = slip.t_events[0][0], slip.y_events[0][0][0]
    one_body = MASS + rotors / WHEEL**2
    # Gripping from there it stays gripped: the load's share of the torque stays under mu_s*m*g*r
    # (the acceleration falls from here on).
    assert drive(w1) / WHEEL / one_body < MU_S * G0
    hit = lambda t, y: y[0] - TARGET  # noqa: E731
    hit.terminal = True
    one = solve_ivp(lambda t, y: [y[1], drive(y[1] / WHEEL) / WHEEL / one_body], (t_grip, 20),
                    slip.y_events[0][0][1:], method="DOP853", rtol=1e-13, atol=1e-14, events=hit)
    return t_grip, one.t_events[0][0], one.y_events[0][0][1], slip.sol


def test_a_massless_drive_slips_from_the_start_and_grips_at_mu_k(write_toml, both_paths):
    t1, t_ref, v_ref = two_phases()
    assert A > MU_S * MASS * G0 and 0.1 < t1 < 0.12
    res = everycalc.solve(everycalc.load(latched(write_toml)))
    tr = res.transient
    assert tr.reached
    assert tr.time_to_target == pytest.approx(t_ref, rel=1e-8)
    assert tr.final_speed == pytest.approx(v_ref, rel=1e-8)
    assert len(tr.slip) == 1 and tr.slip[0][0] == 0.0
    assert tr.slip[0][1] == pytest.approx(t1, rel=1e-8)
    # The steady state grips: the stall load is the static level, the loaded speed the free speed.
    assert res.steady_state.stall_load == pytest.approx(MU_S * MASS * G0, rel=1e-12)
    assert res.steady_state.stall_load_by == "traction"


def test_rotors_slip_at_mu_k_until_the_speeds_meet(write_toml, both_paths):
    t_grip, t_ref, v_ref, slip = two_bodies()
    res = everycalc.solve(everycalc.load(latched(write_toml, ROTOR)))
    tr = res.transient
    assert tr.reached
    assert tr.time_to_target == pytest.approx(t_ref, rel=1e-6)
    assert tr.final_speed == pytest.approx(v_ref, rel=1e-6)
    assert len(tr.slip) == 1 and tr.slip[0][0] == 0.0
    assert tr.slip[0][1] == pytest.approx(t_grip, rel=1e-6)
    t, ground, rim = (tr.traces[k] for k in ("time", "speed", "wheel_speed"))
    slipping = (t > 0) & (t < t_grip * (1 - 1e-6))
    assert slipping.sum() >= 3 and (rim[slipping] > ground[slipping]).all()   # the wheel ahead of the ground
    for ti, g, w in zip(t[slipping], ground[slipping], rim[slipping]):
        ref = slip(ti)
        assert w == pytest.approx(ref[0] * WHEEL, abs=1e-6 * v_ref) and g == pytest.approx(ref[2], abs=1e-6 * v_ref)
    later = t > t_grip
    assert abs(rim[later] - ground[later]).max() <= 1e-9 * v_ref     # gripping: exactly, from a slip of zero
    if both_paths == "compiled":
        # Gripping, the law holds the accelerations together, with no 1/T to hold the explicit
        # steps to a few ms (slip + T*der(slip) = 0 took 1022 samples here; this law 229).
        assert len(t) < 400


def test_the_slip_is_in_the_json_and_the_table(write_toml):
    from everycalc import report
    res = everycalc.solve(everycalc.load(latched(write_toml)))
    out = report.to_json(res)
    assert out["transient"]["slip"] == [[0.0, res.transient.slip[0][1]]]
    assert "wheel slipped" in report.table(res)
    plain = report.to_json(everycalc.solve(everycalc.load(MODELS / "case_a_drivetrain.toml")))
    assert "slip" not in plain["transient"]


@pytest.mark.engine_free
def test_friction_coefficient_sets_both_as_today(write_toml):
    mech = everycalc.load(MODELS / "case_a_drivetrain.toml")
    assert type(mech.system.components["traction"]).__name__ == "FrictionClamp" and mech.automata == ()
    latch = everycalc.load(latched(write_toml))
    assert type(latch.system.components["traction"]).__name__ == "SlipLatchClamp"
    assert [a.name for a in latch.automata] == ["slip"]
    rotors = everycalc.load(latched(write_toml, ROTOR, name="rotors.toml"))
    assert type(rotors.system.components["traction"]).__name__ == "SlipLatchClampBetweenBodies"


@pytest.mark.engine_free
@pytest.mark.parametrize("section, message", [
    ("static_friction_coefficient = 0.9\nkinetic_friction_coefficient = 1.1",
     r"^traction.kinetic_friction_coefficient \(1.1\) is above traction.static_friction_coefficient \(0.9\); "),
    ("static_friction_coefficient = 0.9", r"^\[traction\] has static_friction_coefficient but no kinetic_"),
    ("friction_coefficient = 1.1\nkinetic_friction_coefficient = 0.9",
     r"^\[traction\] has friction_coefficient and kinetic_friction_coefficient; "),
])
def test_bad_coefficients_are_one_line_and_exit_2(write_toml, capsys, section, message):
    from everycalc.cli import main
    text = (MODELS / "case_a_drivetrain.toml").read_text().replace("friction_coefficient = 1.1", section)
    path = write_toml(text, "bad.toml")
    with pytest.raises(EveryCalcError, match=message):
        everycalc.load(path)
    assert main(["solve", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err


def test_a_graph_file_with_the_latch_solves_as_the_template(write_toml, capsys):
    from everycalc.cli import main
    path = latched(write_toml, ROTOR)
    assert main(["inspect", str(path), "--graph"]) == 0
    graph = everycalc.load(write_toml(capsys.readouterr().out, "graph.toml"))
    assert type(graph.system.components["traction"]).__name__ == "SlipLatchClampBetweenBodies"
    a, b = everycalc.solve(everycalc.load(path)).transient, everycalc.solve(graph).transient
    assert b.time_to_target == pytest.approx(a.time_to_target, rel=1e-12)
    assert b.slip[0][1] == pytest.approx(a.slip[0][1], rel=1e-12)


@pytest.mark.engine_free
def test_several_targets_take_a_latch_on_the_drivetrain(write_toml, capsys):
    """models/robot.toml with the latch: the drivetrain's JSON has its slip, the elevator's none
    (against the hand model: tests/integration/test_several_hybrid.py)."""
    from everycalc.cli import main
    text = (MODELS / "robot.toml").read_text().replace(
        'type = "FrictionClamp"', 'type = "SlipLatchClamp"').replace(
        "friction_coefficient = 1.1", "static_friction_coefficient = 1.1\nkinetic_friction_coefficient = 0.9")
    path = write_toml(text, "robot_latch.toml")
    assert main(["solve", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)["targets"]
    (slip,) = out["drive"]["transient"]["slip"]
    assert slip[0] == 0.0 and 0 < slip[1] < out["drive"]["transient"]["time_to_target"]
    assert "slip" not in out["elevator"]["transient"]


def test_sensitivities_across_the_latch_say_they_are_not_computed(write_toml):
    """The sensitivity equations have no events: across the grip, where the clamp's law
    changes, the time's derivative is not the one they would give, so the study says so."""
    s = everycalc.sensitivities(everycalc.load(latched(write_toml)))
    assert s.reached and s.d_time_to_target is None
    assert any("switches modes at events (slip)" in n for n in s.notes)


def test_the_peak_supply_current_where_the_stator_limit_lets_go_is_the_closed_form(both_paths):
    """Case A's drive with the latch (mu_s 0.9, over the 60 A limited drive's 546 N at rest: it
    never breaks loose, but its automaton makes this a run with modes), a 60 A stator limit and
    0.02 ohm: the supply current is the limited stator current times the motor's
    voltage over the bus, so its peak is where the limit lets go, the motor's voltage there the
    bus: 2 x 60 A = 120 A, the bus 12 V - 0.02 ohm x 120 A = 9.6 V (both 2.8e-7 short of it: the
    limit's clamp is rounded, components/base.py SOFTNESS).  IDAS's samples read 115.8 A and 9.68 V
    before each stretch of one set of modes had its extremes refined (peaks.refine_stretches), the
    compiled loop's steps 119.968 A and 9.6006 V before its search in speed in each stretch
    (hybrid_run.searched_extremes)."""
    spec = {"name": "latched", "kind": "linear", "motor": dict(CIM, count=COUNT),
            "gearbox": {"ratio": 13.97, "efficiency": 0.9}, "drive": {"radius": WHEEL},
            "load": {"mass": MASS}, "battery": {"resistance": 0.02}, "controller": {"stator_current_limit": 60.0},
            "traction": {"static_friction_coefficient": 0.9, "kinetic_friction_coefficient": 0.7},
            "target": {"distance": 10 * 12 * INCH}}
    mech = everycalc.Mechanism.from_dict(spec, si=True)
    tr = everycalc.solve(mech).transient
    assert [a.name for a in mech.automata] == ["slip"] and tr.reached and tr.slip == []
    assert tr.peak_supply_current == pytest.approx(2 * 60.0, rel=1e-6)
    assert tr.min_bus_voltage == pytest.approx(12.0 - 0.02 * 120.0, rel=1e-6)


def test_a_bus_under_the_roborio_level_across_the_grip_is_noted_at_its_closed_form_times(write_toml, both_paths):
    # Without [brownout] a run with modes notes where the bus was under 6.75 V, as one without
    # (issue 17 item 3; the runs with modes left it out).  Case A's drive on a 0.08 ohm battery,
    # mu_s = 0.5, mu_k = 0.45.  Per motor at duty 1, i = I_s*V/V_nom - (I_s - I_f)*w/w_f and
    # tau = T_s*(V/V_nom - w/w_f) (the seed's eqs 15-16), and the bus V = V_b - R*N*i is linear
    # in the motor speed w: V(w) = (V_b + R*N*(I_s - I_f)*w/w_f)/(1 + R*N*I_s/V_nom).  The wheel
    # breaks loose at once; slipping (a massless drive) the motors run at the w where the drive's
    # force is mu_k*m*g, so the bus stays at V(w) there, under 6.75 V; gripping from v1 (that
    # w's ground speed, at t1 = v1/(mu_k*g)), m*dv/dt = F(v) = a - b*v, and the bus comes back
    # over 6.75 V where w = G*v/r reaches V's root w*: t1 + (m/b)*ln((a - b*v1)/(a - b*v*)).
    mu_s, mu_k, r_b, v_b, level, v_nom = 0.5, 0.45, 0.08, 12.0, 6.75, 12.0
    i_s, i_f, t_s, w_f = CIM["stall_current"], CIM["free_current"], CIM["stall_torque"], CIM["free_speed"]
    den = 1 + r_b * COUNT * i_s / v_nom

    def force(w):   # N at the ground, the motors at speed w
        volts = (v_b + r_b * COUNT * (i_s - i_f) * w / w_f) / den
        return COUNT * RATIO * EFF * t_s * (volts / v_nom - w / w_f) / WHEEL
    a = force(0.0)
    b = (a - force(1.0)) * RATIO / WHEEL   # per m/s of ground speed
    cap = mu_k * MASS * G0
    assert a > mu_s * MASS * G0            # it slips from rest
    w_slip = (a - cap) / b * RATIO / WHEEL
    v1, t1 = w_slip * WHEEL / RATIO, w_slip * WHEEL / RATIO / (mu_k * G0)
    w_star = (level * den - v_b) * w_f / (r_b * COUNT * (i_s - i_f))
    v_star = w_star * WHEEL / RATIO
    assert 0 < v1 < v_star < a / b         # under the level while slipping, back over it gripping
    t_end = t1 + MASS / b * math.log((a - b * v1) / (a - b * v_star))
    text = latched(write_toml, mu_s=mu_s, mu_k=mu_k).read_text().replace(
        "[load]", f'[battery]\nvoltage = "{v_b} V"\nresistance = "{r_b} ohm"\n\n[load]')
    res = everycalc.solve(everycalc.Mechanism.from_dict(__import__("tomllib").loads(text))).transient
    assert res.slip[0][0] == 0.0 and res.slip[0][1] == pytest.approx(t1, rel=1e-8)
    [dip] = res.brownouts
    # (as test_brownout's dip without modes: IDAS's rtol of 1e-8 leaves 3.4e-9 s here, the loop 2.4e-10 s)
    assert dip.start == 0.0 and dip.end == pytest.approx(t_end, abs=1e-8)
    # the lowest bus at t = 0, where the wheel breaks loose transmitting mu_s*m*g
    w_loose = (a - mu_s * MASS * G0) / b * RATIO / WHEEL
    assert dip.min_bus_voltage == pytest.approx((v_b + r_b * COUNT * (i_s - i_f) * w_loose / w_f) / den, rel=1e-9)
    assert any("under 6.75 V" in n for n in res.notes)
