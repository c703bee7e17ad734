"""The compiled sweep (compiled/sweep.c through simulate/batch/runs.py): every point it
vouches for is the single compiled solve of that point, on every bundled model and the
models whose runs are in time (the arm), and it checks the capacities it is given."""
import ctypes

import numpy as np
import pytest

import everycalc
from everycalc.simulate import Simulator, steady_state
from everycalc.simulate.batch.runs import FIGURES, BatchRuns
from everycalc.simulate.compiled import loop
from tests.conftest import MODELS, compiler_found

pytestmark = pytest.mark.skipif(not compiler_found(), reason="no C compiler on PATH ($CC or gcc): no compiled sweep")

# (model, ratios, the tolerance against the single compiled solve).  The loop, its settings and
# its peak search are the single solve's; the start's z is solved by the loop's Newton steps
# rather than CasADi's rootfinder, both to rounding, and the runs in distance then agree to
# ~1e-14.  The arm's run is in time at the loop's 1e-10 a step, and an ulp in its start moves
# its step sequence: its times agree to the loop's own error there (2e-9 measured), not to 1e-12.
CASES = [("case_b_elevator", (20, 300), 1e-12), ("elevator_kraken", (3, 40), 1e-12),
         ("case_a_drivetrain", (2, 40), 1e-12), ("case_c_sprint", (2, 40), 1e-12), ("arm_neo", (3, 300), 1e-8)]


def _columns(mech, lo, hi, n):
    P = np.repeat(mech.dae.parameters()[:, None], n, axis=1)
    P[mech.dae.p_names.index("gearbox.ratio")] = np.geomspace(lo, hi, n)
    return P


@pytest.mark.parametrize("name,ratios,rel", CASES)
def test_every_vouched_point_is_the_single_compiled_solve(name, ratios, rel):
    mech = everycalc.load(MODELS / f"{name}.toml")
    sim = Simulator(mech)
    P = _columns(mech, *ratios, 24)
    batch = BatchRuns(sim)(P)
    assert batch.fast.sum() >= 6, "the compiled sweep vouched for too few points to test it"
    for j in range(P.shape[1]):
        tr = sim.run(P[:, j])
        if not batch.fast[j]:
            assert all(np.isnan(getattr(batch, k)[j]) for k in FIGURES)
            continue
        assert tr.reached and sim.compiled_last and not tr.notes
        single = {"time_to_target": tr.time_to_target, "final_speed": tr.final_speed,
                  "peak_current": tr.peak_current, "peak_supply_current": tr.peak_supply_current,
                  "min_bus_voltage": tr.min_bus_voltage,
                  "loaded_speed": steady_state(mech, p=P[:, j], _ev=sim.ev).loaded_speed}
        tol = {"time_to_target": rel, "final_speed": rel}
        for k in FIGURES:
            assert getattr(batch, k)[j] == pytest.approx(single[k], rel=tol.get(k, 1e-12), abs=0), (k, j)


def test_the_sweep_checks_the_capacity_of_its_outputs():
    mech = everycalc.load(MODELS / "case_b_elevator.toml")
    runs = BatchRuns(Simulator(mech))
    P = np.ascontiguousarray(_columns(mech, 60, 150, 3).T)
    real = ctypes.POINTER(ctypes.c_double)
    out, vouched = np.full((3, len(FIGURES)), -1.0), np.full(3, -1, dtype=np.intc)

    def call(cap_out, cap_vouched, settings=runs.settings):
        return runs._sweep(ctypes.byref(settings), P.ctypes.data_as(real), 3, out.ctypes.data_as(real), cap_out,
                           vouched.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), cap_vouched, *runs.runs._buffers[1])
    assert call(out.size - 1, 3) == 7 and call(out.size, 2) == 7   # EC_BAD_CALL: nothing written
    assert np.all(out == -1.0) and np.all(vouched == -1)
    bad = type(runs.settings).from_buffer_copy(runs.settings)
    bad.i_target = 5                                           # a state the model does not have
    assert call(out.size, 3, bad) == 7 and np.all(vouched == -1)
    assert call(out.size, 3) == 0 and np.all(vouched == 1)


@pytest.mark.parametrize("name,ratios", [("case_b_elevator", (20, 300)), ("elevator_kraken", (3, 40))])
def test_points_side_by_side_are_the_points_one_at_a_time(name, ratios):
    # sweep.c runs up to four points side by side where a stage is small, their runs' operations
    # interleaved: each point's figures must be those of its run alone, to the bit, whatever the
    # lanes (one lane is the sweep one point after another).
    mech = everycalc.load(MODELS / f"{name}.toml")
    runs = BatchRuns(Simulator(mech))
    runs._buffers = loop._buffers(runs.runs.nx, runs.runs.nz, runs.runs.ny, runs=4)  # each lane a full run's
    P = _columns(mech, *ratios, 13)   # not a multiple of the lanes: some run alone at the end
    figures = {}
    for lanes in (1, 2, 3, 4):
        runs.settings.lanes = lanes
        figures[lanes] = runs(P)
    assert figures[1].fast.sum() >= 6
    for lanes in (2, 3, 4):
        for k in ("fast",) + FIGURES:
            assert np.array_equal(getattr(figures[lanes], k), getattr(figures[1], k), equal_nan=True), (lanes, k)
    runs.settings.lanes = 5   # more than sweep.c's EC_LANES_MAX: refused, nothing run
    with pytest.raises(RuntimeError, match="refused"):
        runs(P)
