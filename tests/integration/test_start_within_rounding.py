"""A drive and a load equal to within the rounding of the forces at rest: the start is not
determined, and the run says so at once instead of integrating a creep that rounding made.

The case (hypothesis 6.177's derandomized examples, the reason hypothesis was pinned below
6.156): a MiniCIM at 399:1 under a 10 A stator limit, through traction mu = 1, N = 1 N,
r = 1 m, so the traction caps the torque the load receives at mu*N*r = 1 N*m exactly; the
load is 1 N*m on 1 kg*m^2, the target 1 rad.  In exact arithmetic the cap equals the load,
the net torque is 0 and the load never moves.  In floating point the two came out 1.5e-14
N*m apart (0.0037 of the forces' own rounding error), which was integrated as a creep of
9e6 s, up to the 300,000-step work budget (9 s of CPU).
"""
import math

import numpy as np
import pytest

import everycalc

pytestmark = pytest.mark.usefixtures("both_paths")

CAPPED = {"kind": "rotary", "motor": {"name": "MiniCIM"}, "gearbox": {"ratio": 399.0},
          "controller": {"stator_current_limit": 10.0},
          "traction": {"friction_coefficient": 1.0, "normal_force": 1.0, "radius": 1.0},
          "load": {"inertia": 1.0, "torque": 1.0}, "target": {"angle": 1.0}}
CAP = 1.0 * 1.0 * 1.0  # N*m: mu * N * r


@pytest.fixture(scope="module")
def mech():
    return everycalc.Mechanism.from_dict(CAPPED, si=True)


# Loads from a few ulps to 1e-12 N*m either side of the cap: the forces' rounding at rest is
# about 4e-12 rad/s^2 here (rounding.py), so within it the sign of the net torque is rounding's.
@pytest.mark.parametrize("below", [0.0, 2.2e-16, 1.5e-14, 1e-13, 1e-12, -1.1e-16, -1e-12])
def test_a_load_equal_to_the_cap_within_rounding_does_not_move(mech, below):
    tr = everycalc.solve(mech, **{"resist.torque": CAP - below}).transient
    assert not tr.reached and tr.time_to_target is None
    # Either the sum came out not positive, or it is under its own rounding: both say why, and
    # neither integrates anything (the one sample at rest).
    assert tr.reason.startswith(("the mechanism cannot start", "whether the mechanism starts is not determined"))
    assert list(tr.traces["time"]) == [0.0] and tr.final_speed == 0.0


def test_the_equal_case_as_written_is_not_determined_or_cannot_start(mech):
    """The file as written (load 1 N*m against the 1 N*m cap): not reached, one sentence."""
    tr = everycalc.solve(mech).transient
    assert not tr.reached and ("cannot start" in tr.reason or "not determined" in tr.reason)


@pytest.mark.parametrize("below", [1e-6, 1e-3])
def test_a_load_clearly_under_the_cap_creeps_at_the_closed_form(mech, below):
    """Further under the cap the start is resolved, and the load slips up to the target at the
    constant acceleration (cap - load) / J (the drive's side spins ahead near its free speed,
    so the traction slips throughout): theta = a t^2 / 2, t = sqrt(2 J theta / (cap - load))."""
    tr = everycalc.solve(mech, **{"resist.torque": CAP - below}).transient
    a = below / 1.0
    assert tr.reached and tr.notes == []
    assert tr.time_to_target == pytest.approx(math.sqrt(2 * 1.0 / a), rel=1e-7)
    assert tr.final_speed == pytest.approx(math.sqrt(2 * a * 1.0), rel=1e-7)
    assert np.all(np.diff(tr.traces["speed"]) >= 0)
