"""The compiled loop checks what its caller hands it (compiled/loop.c): the capacity of each
output buffer, the length of the figures' array, the state indices.  A call that does not fit
returns a code (ec_solve's EC_BUFFER_FULL, EC_BAD_CALL; ec_extremes 1) and writes nothing past
the buffers; the Simulator then takes the run to IDAS, whose figures are the same physics."""
import ctypes

import numpy as np
import pytest

import everycalc
from everycalc.cli.common import native_stderr_quiet
from everycalc.simulate.compiled import loop as native
from tests.conftest import MODELS

SENTINEL = 1234.5


def built(name="elevator_kraken"):
    mech = everycalc.load(MODELS / f"{name}.toml")
    sim = everycalc.Simulator(mech, compiled=True)
    with native_stderr_quiet():
        first = sim.run()
    if not (sim._native_runs and sim._native_runs.available):
        pytest.skip("no C compiler here: the compiled loop is not built")
    assert sim.compiled_last
    return mech, sim, first


def shrink(runs, samples: int):
    """The run's buffers replaced by ones of ``samples`` samples, each the head of an array twice
    as long filled with a sentinel: what lies past the capacity must stay untouched."""
    nx, nz, ny = runs.nx, max(runs.nz, 1), runs.ny
    whole = [np.full(2 * samples * k, SENTINEL) for k in (1, nx, nz, ny)]
    arrays = (whole[0][:samples], whole[1][:samples * nx].reshape(samples, nx),
              whole[2][:samples * nz].reshape(samples, nz), whole[3][:samples * ny].reshape(samples, ny))
    runs._buffers = (arrays, [a.ctypes.data_as(native._REAL) for a in arrays] + [ctypes.c_long(a.size) for a in arrays])
    runs._t, runs._x, runs._z, runs._y = arrays
    runs._out = runs._buffers[1]
    return whole, samples


def test_a_run_longer_than_its_buffers_stops_and_goes_to_idas():
    mech, sim, first = built()
    n_run = sim._native_runs._n.value
    whole, samples = shrink(sim._native_runs, n_run // 2)
    with native_stderr_quiet():
        again = sim.run()
    assert not sim.compiled_last                       # handed to IDAS
    assert sim._native_runs._n.value == samples        # it filled them, and no more
    for k, w in zip((1, sim._native_runs.nx, max(sim._native_runs.nz, 1), sim._native_runs.ny), whole):
        assert np.all(w[samples * k:] == SENTINEL)
    idas = everycalc.Simulator(mech, compiled=False).run()
    assert again.time_to_target == idas.time_to_target and again.peak_supply_current == idas.peak_supply_current
    # and IDAS's run is the compiled one's physics (test_native.py holds them to 1e-9 at rtol 1e-12)
    assert again.time_to_target == pytest.approx(first.time_to_target, rel=1e-6)


def test_the_codes_of_a_call_that_does_not_fit():
    mech, sim, _ = built("case_b_elevator")
    runs = sim._native_runs
    p, n_x = mech.dae.parameters(), runs.nx
    x0, z0, floor = np.zeros(n_x), np.zeros(max(runs.nz, 1)), np.full(n_x, 1e-12)
    n = ctypes.c_int(5)
    for i_target in (n_x, -1):  # a target state out of range: EC_BAD_CALL, no sample
        code = runs._step(runs._lib.ec_solve_run, runs._buffers, n, p, x0, z0, floor, i_target, 0.3048, 1.0)
        assert code == 7 and n.value == 0, i_target
    n = runs._n  # the first run's samples, for the search
    # A figures' array of another length than EC_FIGURES is refused before anything is written.
    best = np.full(4, SENTINEL)
    v = np.ascontiguousarray(runs._x[:n.value, sim.ev.i_speed])
    rates = np.zeros(3)
    pp = np.ascontiguousarray(p)
    real = native._REAL
    for length in (2, 4):
        code = runs._lib.ec_extremes(runs._run_model, pp.ctypes.data_as(real), n.value, v.ctypes.data_as(real),
                                     runs._out[3], runs._out[2], rates.ctypes.data_as(real), 1.0,
                                     best.ctypes.data_as(real), length)
        assert code == 1 and np.all(best == SENTINEL)


def test_the_loop_specialised_to_the_model_is_the_generic_one():
    # ec_solve_run is loop.c's loop with the model's EcModel a constant (for speed); ec_solve the
    # same source taking the EcModel as an argument: the same run, bit for bit.
    mech, sim, _ = built()
    runs = sim._native_runs
    seen = {}
    call = runs._step

    def spy(solve, buffers, n, *rest):
        seen["rest"] = rest
        return call(solve, buffers, n, *rest)

    runs._step = spy
    with native_stderr_quiet():
        sim.run()
    specialised = [a[:runs._n.value].copy() for a in runs._buffers[0]]
    model = runs._run_model

    def generic(*args):
        return runs._lib.ec_solve(model, *args)

    n = ctypes.c_int()
    fresh = native._buffers(runs.nx, runs.nz, runs.ny)
    assert call(generic, fresh, n, *seen["rest"]) == 0 and n.value == runs._n.value
    for a, b in zip(specialised, fresh[0]):
        assert np.array_equal(a, b[:n.value])
