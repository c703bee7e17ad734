"""The direction-aware gearbox behind a [traction] clamp: a drivetrain pushed past its free speed
by an assisting force F, against closed forms written out here from issue 17's law (forward the
gearbox passes G*eta*tau_in, back-driven G*tau_in/eta_back) and the seed's clamp.

n motors, torque T_s*(1 - a) at full duty (a = G*v/(r*w_f)); a body of mass m on wheels of
radius r.  Gripping, below the free speed v_f = r*w_f/G the drive pushes the body,
m*dv/dt = (n*G*eta*T_s/r)*(1 - a) + F; past it the motors brake and the body drives them back,
m*dv/dt = (n*G*T_s/(eta_back*r))*(1 - a) + F: each phase first order.  Slipping (the drive's
force at rest past mu*N), the clamp passes mu*N, the drive side (no inertia) turning ahead of
the ground where the motors' torque meets it, forwards; it grips where the drive's force at the
ground speed falls to mu*N.  (With rotors behind the clamp: test_lossy_rotors.py.)
"""
import pytest

from tests.integration.test_closed_form import MOTOR
from tests.integration.test_friction import times
from tests.integration.test_lossy_gearbox import first_order_time

N, G, ETA, R, M, F = 2, 10.0, 0.9, 0.05, 20.0, 40.0
W_F, T_S, GRAV = MOTOR["free_speed"], MOTOR["stall_torque"], 9.80665
V_F = R * W_F / G


def drivetrain(target: float, mu: float, rotor: float | None = None) -> dict:
    motor = dict(MOTOR, count=N) | ({"rotor_inertia": rotor} if rotor else {})
    return {"name": "pushed drivetrain", "kind": "linear", "motor": motor, "gearbox": {"ratio": G, "efficiency": ETA},
            "drive": {"radius": R}, "load": {"mass": M, "force": -F}, "traction": {"friction_coefficient": mu},
            "target": {"speed": target}}


def pushed(eff: float) -> tuple[float, float]:
    """(a, b) of m*dv/dt = a - b*v with the gearbox passing eff of the motors' torque."""
    return N * G * eff * T_S / R + F, N * G * G * eff * T_S / (R * R * W_F)


def back_speed() -> float:
    a, b = pushed(1 / ETA)
    return a / b


def two_phase_time(target: float, start: float = 0.0) -> float:
    return first_order_time(M, *pushed(ETA), start, V_F) + first_order_time(M, *pushed(1 / ETA), V_F, target)


@pytest.mark.parametrize("between", [0.2, 0.5])
def test_gripping_a_pushed_drivetrain_takes_the_two_phases_closed_form_time(between):
    target = V_F + between * (back_speed() - V_F)
    assert 5.0 * M * GRAV > N * G * ETA * T_S / R   # the cap is never reached: it grips throughout
    assert times(drivetrain(target, 5.0)) == pytest.approx([two_phase_time(target)] * 2, rel=1e-8)


def test_slipping_from_rest_then_pushed_past_the_free_speed_takes_the_three_phases_closed_form_time():
    mu = 0.5
    cap = mu * M * GRAV
    assert N * G * ETA * T_S / R > cap > F   # it slips from rest, and grips when pushed back
    v_grip = V_F * (1 - cap * R / (N * G * ETA * T_S))
    target = V_F + 0.5 * (back_speed() - V_F)
    expected = M * v_grip / (cap + F) + two_phase_time(target, start=v_grip)
    assert times(drivetrain(target, mu)) == pytest.approx([expected] * 2, rel=1e-8)
