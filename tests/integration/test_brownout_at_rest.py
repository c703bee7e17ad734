"""A pair of 4-CIM drivetrains on one battery with [brownout], from rest (issue 17 item 3):
the operating point at rest is found wherever it exists, so a run says what the bus does
there, not that it collapses.  With a [brownout] each controller's terminal voltage stays
among the algebraic unknowns (components/modes.py); the z solve at rest crawled from 0 V
in damped Newton steps past its 100 (12.5 V, 0.005 ohm), or, from the zero-resistance
state, was drawn to the bus's zero (12 V, 0.03 ohm), and said "the bus voltage collapses"
of a linear circuit whose bus sits at 8.9 V or 3.3 V (now a last resort solves it straight
from evaluate.direct_start: Evaluator.z_continued, start.Prober).  Against what is independent of the engine: the
bus at rest in closed form, and brownout_scipy's drivetrain (two identical drives on R
run as one on 2R)."""
from __future__ import annotations

import time

import pytest

from everycalc.mechanism import Mechanism
from everycalc.simulate.several import SeveralSimulator

from .brownout_scipy import Drivetrain
from .drive_pairs import drives

def pair(voltage: float, resistance: float) -> Mechanism:
    """Two drivetrains, each a plain controller on four CIMs through 10.71:1 to 3 in wheels and
    60 kg, on one battery, with [brownout] at its defaults."""
    return drives("a pair of 4-CIM drives", {"voltage": f"{voltage} V", "resistance": f"{resistance} ohm"},
                  {k: {"type": "MotorController", "count": 4} for k in ("left", "right")}, 0.5)


def bus_at_rest(voltage, resistance, motors=8, stall_current=131.0, nominal=12.0):
    """Every motor stalled at full duty: i = I_s*V/V_n each, so V = E - R*n*I_s*V/V_n."""
    return voltage / (1 + resistance * motors * stall_current / nominal)


@pytest.fixture(scope="module")
def sim():
    return SeveralSimulator(pair(12.0, 0.03))   # the parameters of each case set on one build


def test_a_pair_that_stays_above_the_level_runs_as_one_drive_on_twice_the_resistance(sim):
    """12.5 V, 0.005 ohm: at rest the bus is 8.9 V, over 6.75 V, and it only rises with speed."""
    run = sim.run(sim.dae.parameters(**{"battery.voltage": 12.5, "battery.resistance": 0.005}))
    t_ref, ref = Drivetrain(5330, 2.41, 131, 2.7, 4, 10.71, 0.95, 0.0762, 60, 12.5, 0.01, None).run(0.5)
    assert ref == [] and run.supplies["battery"].brownouts == []
    for tr in run.transients.values():
        assert tr.reached and tr.time_to_target == pytest.approx(t_ref, abs=1e-6)
        assert tr.min_bus_voltage == pytest.approx(bus_at_rest(12.5, 0.005), rel=1e-9)


@pytest.mark.parametrize("voltage, resistance", [(12.0, 0.03), (12.5, 0.01)])
def test_a_pair_whose_bus_at_rest_is_under_the_level_browns_out_at_every_re_enable(sim, voltage, resistance):
    """At rest the bus is 3.3 V (12 V, 0.03 ohm) or 6.6 V (12.5 V, 0.01 ohm), under 6.75 V: the
    outputs go off at t = 0 and every re-enable from rest browns out again; not reached, with that
    reason, quickly, the lowest bus the closed form's."""
    began = time.process_time()
    run = sim.run(sim.dae.parameters(**{"battery.voltage": voltage, "battery.resistance": resistance}))
    spent = time.process_time() - began
    for tr in run.transients.values():
        assert not tr.reached and "at every re-enable" in tr.reason and "collapses" not in tr.reason
    (b,) = run.supplies["battery"].brownouts
    assert b.start == 0.0 and b.end is None
    assert b.min_bus_voltage == pytest.approx(bus_at_rest(voltage, resistance), rel=1e-9)
    assert spent < 1.0
