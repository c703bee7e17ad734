"""The peak search in speed written twice, extremes/search.py (through peaks.extremes_in_speed)
and its port in C (compiled/peaks.c ec_extremes, through NativeRuns.extremes), run on the same
samples of the same compiled run, against the closed form of a current limit letting go.

A limited drive's supply current rises with the speed (the motor current held, the duty
rising) until the limit lets go at full duty, where it equals count x limit, and falls after;
the bus, E - R_b x supply, is lowest there: E - R_b x count x limit.  The kink lies between two
samples, so only the search finds it; the limit's clamp is rounded over 1e-6 of its size, which
bounds how far the model's peak is from the closed form's corner."""
import numpy as np
import pytest

import everycalc
from everycalc.cli.common import native_stderr_quiet
from everycalc.simulate import Evaluator
from everycalc.simulate.extremes.peaks import extremes_in_speed
from everycalc.simulate.extremes.search import FIGURES
from tests.conftest import MODELS

CORNER = 1e-6  # the clamp's rounding, relative to the limit (components' C2 clamp)
CASES = [{}, {"controller.current_limit": 40.0}, {"gearbox.ratio": 20.0, "battery.resistance": 0.03},
         {"battery.resistance": 0.0}, {"motor.count": 1.0, "controller.current_limit": 60.0}]


def compiled_run(overrides):
    """The compiled run of the Kraken elevator with ``overrides``: (Run, t, X, Z, Y, C's extremes)."""
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    sim = everycalc.Simulator(mech, compiled=True)
    seen = {}
    native = sim._native

    def spy(run, x, start, t_char):
        seen["run"] = run
        return native(run, x, start, t_char)

    sim._native = spy
    with native_stderr_quiet():
        sim.run(mech.dae.parameters(**overrides))
    if not (sim._native_runs and sim._native_runs.available):
        pytest.skip("no C compiler here: the compiled loop is not built")
    assert sim.compiled_last, "the compiled loop handed this run to IDAS: no C search to compare"
    loop, run = sim._native_runs, seen["run"]
    n, nz = loop._n.value, len(mech.dae.z)
    t, X, Z, Y = loop._t[:n].copy(), loop._x[:n].T.copy(), loop._z[:n, :nz].T.copy(), loop._y[:n].T.copy()
    in_c = loop.extremes(run.p, run.start_rates[2:5], float(t[-1]))
    return mech, run, t, X, Z, Y, in_c


@pytest.mark.parametrize("overrides", CASES)
def test_both_searches_find_the_limit_letting_go(overrides):
    mech, run, t, X, Z, Y, in_c = compiled_run(overrides)
    in_python = extremes_in_speed(run, X, Z, Y, float(t[-1]))
    assert in_c is not None and in_python is not None
    p = dict(zip(mech.dae.p_names, run.p))
    limit, count = p["controller.current_limit"], p["motor.count"]
    emf, r_b = p["battery.voltage"], p["battery.resistance"]
    supply = count * limit
    closed = {"motor_current": limit, "supply_current": supply, "bus_voltage": emf - r_b * supply}
    rows = [Evaluator.OUTPUTS.index(name) for name in FIGURES]
    # The peak falls between samples: the largest sample alone misses it by more than the search's
    # precision (else this case would not test the search).
    sampled_supply = np.abs(Y[rows[1]]).max()
    assert supply - sampled_supply > 1e-9 * supply
    for k, name in enumerate(FIGURES):
        sign = -1.0 if name == "bus_voltage" else 1.0
        # The two searches: the same method on the same samples, apart by rounding only.
        assert in_c[k] == pytest.approx(in_python[k], rel=1e-12, abs=1e-12), name
        # The closed form, to the clamp's rounding of the corner (1e-6 of the limit; the bus's
        # through the battery's resistance), twice for margin.
        tol = {"motor_current": 2 * CORNER * limit, "supply_current": 2 * CORNER * supply,
               "bus_voltage": 2 * CORNER * r_b * supply + 1e-12 * emf}[name]
        assert abs(sign * in_c[k] - closed[name]) <= tol, name
