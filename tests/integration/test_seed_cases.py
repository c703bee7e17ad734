"""The seed document's validation cases A, B and C, against its published tables.

Tolerances are the tables' own rounding (half a unit in the last digit printed).
"""
import pytest

import everycalc
from tests.conftest import FOOT, LBF, MODELS

# Every test here through both paths: the compiled loop and IDAS (tests/conftest.py).
pytestmark = pytest.mark.usefixtures("both_paths")


# The fixtures take both_paths (module-scoped): each path builds and solves its own.
@pytest.fixture(scope="module")
def case_a(both_paths):
    return everycalc.solve(everycalc.load(MODELS / "case_a_drivetrain.toml"))


@pytest.fixture(scope="module")
def case_b(both_paths):
    return everycalc.solve(everycalc.load(MODELS / "case_b_elevator.toml"))


def test_case_a_free_and_adjusted_speed(case_a):
    ss = case_a.steady_state
    assert ss.free_speed / FOOT == pytest.approx(6.66, abs=0.005)      # JVN 6.66 ft/s
    assert ss.adjusted_speed / FOOT == pytest.approx(5.39, abs=0.005)  # JVN 5.39 ft/s


def test_case_a_current_at_traction_limit(case_a):
    # JVN "pushing current draw per motor" 83.75 A; 167.5 A for the two motors.
    assert case_a.steady_state.traction_limited_current == pytest.approx(83.75, abs=0.005)


def test_case_b_steady_state(case_b):
    ss = case_b.steady_state
    assert ss.free_speed / FOOT == pytest.approx(1.150, abs=0.0005)
    assert ss.loaded_speed / FOOT == pytest.approx(0.568, abs=0.0005)
    # 27.70 A: the seed counts the gearbox efficiency in the current (JVN's 22.52 A does not).
    assert ss.loaded_current == pytest.approx(27.70, abs=0.005)


def test_case_b_stall_load(case_b):
    stall = case_b.steady_state.stall_load
    # The seed prints 304.481 lbf; that figure divides by 4.448 N/lbf.  With the exact
    # 4.4482216 N/lbf the same force is 304.466 lbf (JVN prints 304.45).
    assert stall / 4.448 == pytest.approx(304.481, abs=0.0005)
    assert stall / LBF == pytest.approx(304.466, abs=0.0005)


def test_case_b_time_to_target(case_b):
    assert case_b.transient.reached
    assert case_b.transient.time_to_target == pytest.approx(1.777, abs=0.0005)


def test_case_c_time_to_target():
    result = everycalc.solve(everycalc.load(MODELS / "case_c_sprint.toml"))
    assert result.transient.time_to_target == pytest.approx(1.611, abs=0.0005)
