"""The motor library: every entry loads, has a source, and BAG is WPILib's."""
import pytest

import everycalc
from everycalc.inspection.equations import describe
from everycalc.errors import EveryCalcError
from everycalc.motors import FIGURES, library, motor_figures
from tests.conftest import RPM

PROMISED = ["CIM", "MiniCIM", "BAG", "775pro", "NEO", "NEO 550", "NEO Vortex", "Falcon 500",
            "Falcon 500 FOC", "Kraken X60", "Kraken X60 FOC", "Kraken X44", "Kraken X44 FOC",
            "Minion"]


def test_library_has_the_promised_motors_with_sources():
    lib = library()
    missing = [n for n in PROMISED if n not in lib]
    assert not missing
    for name, entry in lib.items():
        assert isinstance(entry.get("source"), str) and entry["source"].strip(), name


@pytest.mark.parametrize("name", sorted(library()))
def test_each_motor_loads_with_positive_si_figures(name):
    f = motor_figures(name)
    assert set(f) == set(FIGURES)
    for k, v in f.items():
        assert isinstance(v, float) and v > 0, (name, k, v)
    assert f["stall_current"] > f["free_current"], name
    assert f["nominal_voltage"] == pytest.approx(12.0)
    # plausible FRC motor: 1000..30000 rpm free, 0.1..20 N*m stall
    assert 1000 * RPM < f["free_speed"] < 30000 * RPM, name
    assert 0.1 < f["stall_torque"] < 20, name


def test_bag_matches_wpilib():
    # WPILib DCMotor.getBag: 12 V, 0.43 N*m, 53 A, 1.8 A, 13180 rpm.
    f = motor_figures("BAG")
    assert f["free_speed"] == pytest.approx(13180 * RPM, rel=1e-12)
    assert f["stall_torque"] == pytest.approx(0.43, rel=1e-12)
    assert f["stall_current"] == pytest.approx(53.0, rel=1e-12)
    assert f["free_current"] == pytest.approx(1.8, rel=1e-12)
    assert f["nominal_voltage"] == pytest.approx(12.0, rel=1e-12)


@pytest.mark.parametrize("typo", ["NEO55O", "neo 550", "Neo 550"])
def test_unknown_motor_gets_did_you_mean(typo):
    with pytest.raises(EveryCalcError) as e:
        motor_figures(typo)
    msg = str(e.value)
    assert "motor.name" in msg and repr(typo) in msg and "'NEO 550'" in msg
    assert "\n" not in msg


def test_file_key_overrides_library_figure(write_toml):
    path = write_toml("""
name = "override"
kind = "linear"
[motor]
name = "CIM"
free_speed = "5330 rpm"
[gearbox]
ratio = 10
[drive]
diameter = "4 in"
[load]
mass = "50 kg"
[target]
distance = "1 m"
""")
    mech = everycalc.load(path)
    p = describe(mech.dae)["parameters"]
    cim = motor_figures("CIM")
    assert p["motor.free_speed"] == pytest.approx(5330 * RPM, rel=1e-12)
    assert cim["free_speed"] == pytest.approx(5310 * RPM, rel=1e-12)   # the library is untouched
    # The rest are WPILib's CIM figures, kept from the library.
    for k, wpilib in (("stall_torque", 2.42), ("stall_current", 133.0), ("free_current", 2.7),
                      ("nominal_voltage", 12.0)):
        assert p[f"motor.{k}"] == pytest.approx(wpilib, rel=1e-12), k
    ss = everycalc.steady_state(mech)
    assert ss.free_speed == pytest.approx(5330 * RPM / 10 * 0.0508, rel=1e-9)
