"""The compiled loop's stage in one call (loop.py _stage, loop.c rates): two rounds of Newton's
steps and dx/dt after them from one generated function, what depends on x and p alone
computed once for the three, in place of three calls.  It must change no number: the runs
with it and without it (the same EcModel with its `stage` taken out: the three calls) are
the same, bit for bit, sample for sample."""
import ctypes

import numpy as np
import pytest

import everycalc
from everycalc.cli.common import native_stderr_quiet
from everycalc.simulate.compiled import loop as native
from tests.conftest import MODELS


class _Settings(ctypes.Structure):   # loop.h EcSettings
    _fields_ = [("rounds", ctypes.c_int), ("converged", ctypes.c_double), ("jump", ctypes.c_double),
                ("abstol_fraction", ctypes.c_double), ("search", ctypes.c_int), ("retries", ctypes.c_int),
                ("same_root", ctypes.c_double), ("hidden", ctypes.c_double)]


class _Model(ctypes.Structure):      # loop.h EcModel
    _fields_ = ([("nx", ctypes.c_int), ("nz", ctypes.c_int), ("ny", ctypes.c_int), ("figure_row", ctypes.c_int * 3)]
                + [(k, ctypes.c_void_p) for k in ("newton", "ode", "outputs", "slopes", "newton_work", "ode_work",
                                                  "outputs_work", "slopes_work")]
                + [("settings", _Settings), ("stage", ctypes.c_void_p), ("stage_work", ctypes.c_void_p)])


@pytest.mark.parametrize("name", ["case_b_elevator", "elevator_kraken", "arm_neo", "case_c_sprint"])
def test_the_stage_in_one_call_changes_no_number(name):
    mech = everycalc.load(MODELS / f"{name}.toml")
    sim = everycalc.Simulator(mech, compiled=True)
    with native_stderr_quiet():
        sim.run()
    runs = sim._native_runs
    if not (runs and runs.available):
        pytest.skip("no C compiler here: the compiled loop is not built")
    model = _Model.from_address(runs._run_model)
    assert (model.nx, model.nz, model.ny) == (runs.nx, runs.nz, runs.ny) and model.stage   # the layout read right
    assert model.settings.rounds == native.ROUNDS
    three = _Model()
    ctypes.memmove(ctypes.addressof(three), runs._run_model, ctypes.sizeof(_Model))
    three.stage = three.stage_work = None
    ev, start = sim.ev, sim.at_rest(mech.dae.parameters())
    scale, _, t_char, _ = sim.scales(start)
    p = mech.dae.parameters()
    samples = []
    for m in (runs._run_model, ctypes.addressof(three)):
        n, buffers = ctypes.c_int(), native._buffers(runs.nx, runs.nz, runs.ny)
        code = runs._step(lambda *args: runs._lib.ec_solve(m, *args), buffers, n, p, ev.state(), start.z,
                          native.FLOOR * np.asarray(scale[:runs.nx]), sim.integrators.target_index,
                          mech.target.value, t_char)
        assert code == 0 and n.value > 10
        samples.append([a[:n.value].copy() for a in buffers[0]])
    for a, b in zip(*samples):
        assert a.shape == b.shape and np.array_equal(a, b)
