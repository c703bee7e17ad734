"""Several mechanisms on one battery whose run back-drives a gearbox (issue 17 item 5): the run
is the direction-aware gearbox's, so the gearbox generates no power there either.

models/robot.toml with a carriage too heavy for its lift, whose controller has no current limit:
its two NEOs lift 414 lbf at rest alone on the battery, less beside the drivetrain's 200 A at the
start.  A 700 lb carriage falls while the drivetrain runs, the load driving its motors through
the gearbox backwards (each file's gearboxes are the seed's: alone, neither mechanism can be
back-driven; mechanism/back_drive.py).  Over the samples where its motors are driven, the
carriage gives up m*g*(its fall) - (kinetic energy gained), and the motors take eta_back of it
(the efficiency, 0.85, by default); the seed's law passes them 1/eta of it, 1.38 times more.
The elevator's controller has no current limit, so its motors see duty*bus and their torque is
the seed's eq 16 read from their current (test_back_driven_energy.py does the same).
"""
from __future__ import annotations

import tomllib

import numpy as np
import pytest

import everycalc
from everycalc.motors import motor_figures
from tests.conftest import MODELS
from tests.property.test_back_driven_energy import QUADRATURE, interval_energies

LB, IN, G0 = 0.45359237, 0.0254, 9.80665
RATIO, ETA, SPOOL, COUNT = 12.0, 0.85, 0.875 * IN, 2


def robot(carriage_lb: float) -> everycalc.Mechanism:
    text = (MODELS / "robot.toml").read_text()
    text = text.replace('mass = "15 lb"', f'mass = "{carriage_lb} lb"')
    limited = ('type = "CurrentLimitedController"\ncount = 2\ncurrent_limit = "40 A"          # per motor\n'
               'resistance_scale = "0.05 ohm"   # the limit law\'s numerical scale (any value > 0)\n')
    assert limited in text
    text = text.replace(limited, 'type = "MotorController"\ncount = 2\n')
    return everycalc.Mechanism.from_dict(tomllib.loads(text))


@pytest.mark.parametrize("native", ["1", "0"])
def test_a_lift_falling_beside_a_drivetrain_gives_its_motors_the_gearboxs_back_efficiency(native, monkeypatch):
    monkeypatch.setenv("EVERYCALC_NATIVE", native)
    res = everycalc.solve(robot(700))
    lift, drive = res.targets["elevator"].transient, res.targets["drive"].transient
    assert drive.reached and not lift.reached
    assert any("elevator_gearbox back-driven" in n for n in lift.notes)
    tr = lift.traces
    t, v, s = tr["time"], tr["speed"], tr["position"]
    assert s[-1] < -0.3   # it fell
    fig = motor_figures("NEO")
    tau_each = fig["stall_torque"] * (tr["motor_current"] - fig["free_current"] * tr["bus_voltage"]
                                      / fig["nominal_voltage"]) / (fig["stall_current"] - fig["free_current"])
    m = 700 * LB
    energy = m * G0 * s + 0.5 * m * v**2
    e_motor, e_load, samples = interval_energies(t, v / SPOOL, tau_each, COUNT, RATIO, energy)
    assert samples >= 20 and e_load > 0
    assert e_motor == pytest.approx(ETA * e_load, rel=QUADRATURE)


def test_a_lift_its_gearbox_can_hold_stays_at_rest_beside_a_drivetrain_until_it_can_lift():
    # 400 lb: more than its motors lift at rest beside the drivetrain (the bus sags to 6.9 V),
    # less than they hold there through a gearbox whose friction opposes the load's pull
    # (G*tau/eta_back, LossyGear's band at rest), so it stays at rest until the bus has come
    # back enough to lift it (the seed's law let it fall 4.9 cm first).
    res = everycalc.solve(robot(400))
    lift = res.targets["elevator"].transient
    assert not lift.reached and "cannot start" in lift.reason
    assert any("elevator_gearbox back-driven" in n for n in lift.notes)
    s, v = lift.traces["position"], lift.traces["speed"]
    assert np.min(s) == 0.0 and np.min(v) == 0.0   # held exactly: never a step down
    assert s[-1] > 0.02 and lift.final_speed > 0   # then it lifts


def test_robot_toml_back_drives_nothing_so_its_run_is_the_seeds():
    res = everycalc.solve(everycalc.Mechanism.from_file(MODELS / "robot.toml"))
    assert not any("back-driven" in n for r in res.targets.values() for n in r.transient.notes)


def test_the_falling_lifts_run_notes_its_bus_under_the_roborio_level_alike_in_both_engines(monkeypatch):
    # The twin's run has modes (each gearbox's direction of power): its dips under 6.75 V are
    # noted as a run without modes notes them (they were left out), the compiled loop's and
    # IDAS's at the same times.
    dips = {}
    for native in ("1", "0"):
        monkeypatch.setenv("EVERYCALC_NATIVE", native)
        res = everycalc.solve(robot(700))
        dips[native] = [res.targets[n].transient.brownouts for n in ("drive", "elevator")]
        assert any("under 6.75 V" in note for note in res.targets["drive"].transient.notes)
    for compiled, idas in zip(*dips.values()):
        assert len(compiled) == len(idas) == 1
        assert compiled[0].start == pytest.approx(idas[0].start, abs=1e-8)
        assert compiled[0].end == pytest.approx(idas[0].end, abs=1e-8)
        assert compiled[0].min_bus_voltage < 6.75 and idas[0].min_bus_voltage < 6.75
