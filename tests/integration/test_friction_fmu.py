"""The FMU of a mechanism with friction on its load and a lossy gearbox back-driven past its free
speed (the default one: no back_efficiency, so eta_back is the efficiency, with its direction of
power as an event indicator): ``everycalc fmu check`` validates it and finds Model Exchange and
Co-Simulation within 1e-6 and 1e-5 of each output's range of IDAS."""
from tests.integration.test_cli import run

PUSHED_FLYWHEEL = """\
name = "pushed flywheel"
kind = "rotary"
[motor]
name = "NEO"
[gearbox]
ratio = 10
efficiency = 0.9
[load]
inertia = "0.01 kg*m^2"
torque = "-1.5 N*m"
coulomb_friction = "0.1 N*m"
viscous_friction = "0.0005 N*m*s/rad"
[target]
speed = "60 rad/s"
"""


def test_the_fmu_of_a_pushed_flywheel_with_friction_reproduces_idas(write_toml, tmp_path):
    path = write_toml(PUSHED_FLYWHEEL)
    fmu = tmp_path / "pushed.fmu"
    exported = run("fmu", "export", path, "-o", fmu)
    assert exported.returncode == 0, exported.stderr
    checked = run("fmu", "check", fmu, path)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert "no problems" in checked.stdout and checked.stdout.strip().endswith("ok")
