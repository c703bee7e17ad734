"""``everycalc fmu check`` says what it held the inputs at, read from the FMU (its start
values, which the runs keep: fmpy gives no input), not "full duty" whatever the file says."""
from __future__ import annotations

import math

import pytest

from tests.conftest import compiler_found
from tests.integration.graph_cases import case_b, to_toml
from tests.integration.test_cli import run

pytestmark = pytest.mark.skipif(not compiler_found(), reason="no C compiler")

# Seed Case B: a BAG through 100:1 at 0.8 to a 1 in drum, 154 lb against 154 lbf.
WF, TS, G, ETA, R, F = 13180 * 2 * math.pi / 60, 0.43, 100.0, 0.8, 0.0254, 154 * 4.4482216152605


def steady_speed(duty: float) -> float:
    """m dv/dt = a - b v with the motor at duty*V: v_ss = a/b (the run settles in ~20 ms)."""
    a = G * ETA * TS * duty / R - F
    b = G**2 * ETA * TS / (R**2 * WF)
    return a / b


@pytest.mark.parametrize("duty, said", [(0.8, "duty_cycle 0.8 from the start"), (1.0, "full duty from the start")])
def test_the_check_says_the_duty_it_ran_at(duty, said, tmp_path):
    data = case_b()
    data["components"]["controller"]["duty"] = duty
    path, fmu = tmp_path / "case_b.toml", tmp_path / "case_b.fmu"
    path.write_text(to_toml(data))
    assert run("fmu", "export", path, "-o", fmu).returncode == 0
    check = run("fmu", "check", fmu)
    assert check.returncode == 0, check.stderr
    lines = check.stdout.splitlines()
    assert lines[1].startswith(said), lines[1]
    assert ("full duty" in check.stdout) == (duty == 1.0)
    # and the run is at that duty: both interfaces' final speed is the closed form's at it
    speed = next(line.split() for line in lines if line.split()[:1] == ["speed"])
    for value in speed[1:]:
        assert float(value) == pytest.approx(steady_speed(duty), rel=1e-7)
