"""``everycalc linearize``: A, B, C, D against the seed's equations differentiated by hand and
against finite differences of the full model; the feedforward constants against their closed
forms (seed eqs 3, 11-16 solved for the voltage)."""
import json
import math

import numpy as np
import pytest

import everycalc
from everycalc.cli import main
from everycalc.simulate.evaluate import Evaluator
from everycalc.studies.linearize import feedforward, linearize
from tests.conftest import INCH, LBF, MODELS, POUND, RPM

G0 = 9.80665

# Case B: BAG (13180 rpm, 0.43 N*m, 53 A, 1.8 A at 12 V), 100:1 at 0.8, 2 in pulley, 154 lb, 154 lbf.
B_CASE = dict(N=1, G=100, eta=0.8, Ts=0.43, wf=13180 * RPM, Is=53, If=1.8, Vn=12, E=12, r=INCH, m=154 * POUND,
              F=154 * LBF)


def close(a, b, rel):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    assert np.all(np.abs(a - b) <= rel * np.abs(b)), (a, b)  # an exact zero must come out exactly zero


def hand_case_b(speed, duty=1.0):
    """The seed's equations at R = 0, differentiated by hand: F = N G eta T_m / r,
    T_m = Ts (V/Vn - G v/(r wf)), V = duty E, m dv/dt = F - F_resist; I_m = (Is - If) T_m/Ts + If V/Vn."""
    c = B_CASE
    k_drive = c["N"] * c["G"] * c["eta"] * c["Ts"] / c["r"]
    a_v = -k_drive * c["G"] / (c["r"] * c["wf"]) / c["m"]
    a_d = k_drive * c["E"] / c["Vn"] / c["m"]
    A = [[0, 1], [0, a_v]]
    B = [[0], [a_d]]
    V = duty * c["E"]
    T_m = c["Ts"] * (V / c["Vn"] - c["G"] * speed / (c["r"] * c["wf"]))
    i_m = (c["Is"] - c["If"]) * T_m / c["Ts"] + c["If"] * V / c["Vn"]
    di_dv = -(c["Is"] - c["If"]) * c["G"] / (c["r"] * c["wf"])
    di_dd = c["Is"] * c["E"] / c["Vn"]
    # supply current = V * N i_m / E = duty N i_m; bus = E
    C = [[1, 0], [0, 1], [0, di_dv], [0, duty * c["N"] * di_dv], [0, 0]]
    D = [[0], [0], [di_dd], [c["N"] * i_m + duty * c["N"] * di_dd], [0]]
    return A, B, C, D


def test_case_b_matches_the_seeds_equations_differentiated_by_hand():
    mech = everycalc.load(MODELS / "case_b_elevator.toml")
    models = linearize(mech)
    assert [m.label for m in models] == ["at rest at the start", "at the loaded speed"]
    loaded = everycalc.steady_state(mech).loaded_speed
    for m, speed in zip(models, (0.0, loaded)):
        assert m.at == {"position": 0.0, "speed": speed}
        A, B, C, D = hand_case_b(speed)
        close(m.A, A, 1e-12)
        close(m.B, B, 1e-12)
        close(m.C, C, 1e-12)
        close(m.D, D, 1e-12)
        close(m.B_volts, np.array(B) / 12.0, 1e-12)
        assert m.bus_voltage == pytest.approx(12.0, rel=1e-15)
        assert sorted(m.eigenvalues.real) == pytest.approx(sorted([A[1][1], 0.0]), rel=1e-12, abs=1e-300)
        assert m.time_constants[1] == pytest.approx(-1 / A[1][1], rel=1e-12) and m.time_constants[0] is None
        assert not m.input_has_no_effect
    assert not any("accelerates" in n for n in models[1].notes)      # the loaded speed is a steady motion
    assert any("accelerates" in n for n in models[0].notes)


def test_case_b_feedforward_matches_the_closed_forms():
    c = B_CASE
    ff = feedforward(everycalc.load(MODELS / "case_b_elevator.toml"))
    per_volt_force = c["r"] * c["Vn"] / (c["N"] * c["G"] * c["eta"] * c["Ts"])
    assert ff.kind == "elevator" and ff.kS == 0.0
    assert ff.kV == pytest.approx(c["Vn"] * c["G"] / (c["r"] * c["wf"]), rel=1e-12)
    assert ff.kA == pytest.approx(c["m"] * per_volt_force, rel=1e-12)
    # The resisting 154 lbf is the 154 lb's weight: kG = m g r V_nom / (N G eta T_stall).
    assert ff.kG == pytest.approx(c["m"] * G0 * per_volt_force, rel=1e-12)
    assert ff.kG == pytest.approx(c["F"] * per_volt_force, rel=1e-12)


def test_limited_and_arm_feedforward_match_the_closed_forms():
    """With battery sag and a current limit (lifted x1000 for the constants; the sag cancels)."""
    ff = feedforward(everycalc.load(MODELS / "elevator_kraken.toml"))
    N, G, eta, Ts, wf, Vn, r, m = 2, 10, 0.85, 7.09, 6000 * RPM, 12, 1.75 / 2 * INCH, 25 * POUND
    assert ff.kind == "elevator"
    assert ff.kV == pytest.approx(Vn * G / (r * wf), rel=1e-12)
    assert ff.kA == pytest.approx(m * r * Vn / (N * G * eta * Ts), rel=1e-12)
    assert ff.kG == pytest.approx(m * G0 * r * Vn / (N * G * eta * Ts), rel=1e-12)
    arm = feedforward(everycalc.load(MODELS / "arm_neo.toml"))
    N, G, eta, Ts, wf, mass, d = 2, 60, 0.9, 2.6, 5676 * RPM, 5.0, 0.4
    assert arm.kind == "arm" and arm.units["kV"] == "V*s/rad"
    assert arm.kV == pytest.approx(Vn * G / wf, rel=1e-12)
    assert arm.kA == pytest.approx(mass * d**2 * Vn / (N * G * eta * Ts), rel=1e-12)
    assert arm.kG == pytest.approx(mass * G0 * d * Vn / (N * G * eta * Ts), rel=1e-12)
    drive = feedforward(everycalc.load(MODELS / "case_a_drivetrain.toml"))
    assert drive.kind == "simple" and drive.kG == 0.0


def test_current_limit_at_rest_says_the_duty_has_no_effect(capsys):
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    rest, loaded = linearize(mech)
    assert rest.input_has_no_effect and not np.any(rest.B) and not np.any(rest.D)
    assert any("current limit holds" in n for n in rest.notes)
    assert not loaded.input_has_no_effect and not any("holds" in n for n in loaded.notes)
    assert main(["linearize", str(MODELS / "elevator_kraken.toml")]) == 0
    out = capsys.readouterr().out
    assert "B = 0: the duty cycle has no effect on the motion here" in out
    assert max(len(s) for s in out.splitlines()) < 160


@pytest.mark.parametrize("name", ["elevator_kraken", "arm_neo", "case_a_drivetrain"])
def test_linearization_matches_finite_differences_of_the_full_model(name):
    """A second method: the acceleration and outputs re-solved (Newton) at perturbed speed
    and duty, central differences; battery sag, limits and traction all in."""
    mech = everycalc.load(MODELS / f"{name}.toml")
    ev, dae = Evaluator(mech), mech.dae
    p = dae.parameters()
    k = dae.p_names.index("controller.duty")
    for m in linearize(mech):
        x = ev.state(m.at["position"], m.at["speed"])
        z = ev.z_continued(x, p)
        keys = ("accel", "motor_current", "supply_current", "bus_voltage")

        def out(x_, p_):
            r = ev.at(x_, p_, guess=z, same_branch=True)
            return np.array([r[q] for q in keys])

        # At full duty the terminal voltage cannot rise past the bus: the derivative is the
        # one for a decrease, so a one-sided (second-order, backwards) difference.
        h = 1e-6
        d1, d2 = p.copy(), p.copy()
        d1[k] -= h
        d2[k] -= 2 * h
        by_duty = (3 * out(x, p) - 4 * out(x, d1) + out(x, d2)) / (2 * h)
        hv = 1e-6 * max(1.0, abs(m.at["speed"]))
        xp, xm = x.copy(), x.copy()
        iv = dae.x_names.index(mech.speed)
        xp[iv] += hv
        xm[iv] -= hv
        by_speed = (out(xp, p) - out(xm, p)) / (2 * hv)
        ours_duty = np.array([m.B[iv, 0], *m.D[2:, 0]])
        ours_speed = np.array([m.A[iv, iv], *m.C[2:, iv]])
        noise = 1e-13 * (np.abs(out(x, p)) + 1) / min(h, hv)     # rounding in a difference quotient
        for ours, fd in ((ours_duty, by_duty), (ours_speed, by_speed)):
            scale = np.abs(fd).max() + np.abs(ours).max()
            assert np.all(np.abs(ours - fd) <= 1e-6 * scale + noise), (m.label, ours, fd)


def test_json_and_operating_points_in_units(capsys):
    assert main(["linearize", str(MODELS / "case_b_elevator.toml"), "--json",
                 "--at", "speed=0.5 ft/s", "--at", "position=3 in, speed=0.1 m/s"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) == {"points", "feedforward"}
    first, second = d["points"]
    assert first["at"] == {"position": 0.0, "speed": pytest.approx(0.5 * 0.3048)}
    assert second["at"] == {"position": pytest.approx(3 * INCH), "speed": pytest.approx(0.1)}
    assert first["states"] == ["load.s", "load.v"] and first["inputs"] == ["duty_cycle"]
    assert first["outputs"] == ["load.s", "load.v", "motor.i_each", "controller.i_bus", "controller.v_bus"]
    A, B, C, D = hand_case_b(0.5 * 0.3048)
    close(first["A"], A, 1e-12)
    close(first["B"], B, 1e-12)
    close(first["D"], D, 1e-12)
    assert all(isinstance(e, float) for e in first["eigenvalues"])
    ff = d["feedforward"]
    assert ff["kind"] == "elevator" and set(ff) >= {"kS", "kV", "kA", "kG"}
    assert math.isclose(ff["kV"], B_CASE["Vn"] * B_CASE["G"] / (B_CASE["r"] * B_CASE["wf"]), rel_tol=1e-12)


@pytest.mark.parametrize("at", ["speed 1 m/s", "velocity=1 m/s", "speed=1 m", "position=3 kg"])
def test_bad_operating_point_is_one_line(at, capsys):
    assert main(["linearize", str(MODELS / "case_b_elevator.toml"), "--at", at]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--at" in err[0]
