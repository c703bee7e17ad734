"""Sweeps: every point is the single solve's, and Case B's the closed form's.

The batch path (simulate/batch/runs.py) computes many points at once by a different
method (a quadrature in the speed gap, peaks by bisection in speed); each point
is checked here against ``Simulator.run`` and the steady state, and Case B's
against the constant-load closed form written out in test_optimize.py.
"""
import numpy as np
import pytest

import everycalc
from everycalc.studies.design import Axis
from everycalc.simulate.steady_state import steady_state
from everycalc.studies.sweep import Sweep, sweep
from tests.conftest import MODELS, compiler_found
from tests.integration.test_optimize import case_b_time


def _columns(mech, name, values):
    P = np.repeat(mech.dae.parameters()[:, None], len(values), axis=1)
    P[mech.dae.p_names.index(name)] = values
    return P


def _agrees_with_single_solves(mech, sweeper, P, cols, rtol_time):
    sim = sweeper.sim
    for j in range(P.shape[1]):
        tr = sim.run(P[:, j])
        ss = steady_state(mech, p=P[:, j], _ev=sim.ev)
        assert cols.reached[j] == tr.reached
        if tr.reached:
            assert cols.time_to_target[j] == pytest.approx(tr.time_to_target, rel=rtol_time)
            assert cols.final_speed[j] == pytest.approx(tr.final_speed, rel=1e-7)
        # The single solve refines an extreme until it stands less than 1e-9 above its
        # neighbours (peaks.REFINE_RTOL); the batch path bisects to ~1e-12 in speed.
        for k in ("peak_current", "peak_supply_current", "min_bus_voltage"):
            assert getattr(cols, k)[j] == pytest.approx(getattr(tr, k), rel=5e-9), k
        if ss.loaded_speed:
            assert cols.loaded_speed[j] == pytest.approx(ss.loaded_speed, rel=1e-12)


def test_case_b_sweep_is_the_closed_form_and_the_single_solve():
    mech = everycalc.load(MODELS / "case_b_elevator.toml")
    sweeper = Sweep(mech)
    ratios = np.linspace(60, 300, 200)
    cols = sweeper.columns(_columns(mech, "gearbox.ratio", ratios))
    assert cols.fast.all()  # the batch path took every point
    exact = np.array([case_b_time(g) for g in ratios])
    assert np.max(np.abs(cols.time_to_target / exact - 1)) < 1e-9
    pick = np.linspace(0, 199, 12).astype(int)
    _agrees_with_single_solves(mech, sweeper, _columns(mech, "gearbox.ratio", ratios[pick]),
                               sweeper.columns(_columns(mech, "gearbox.ratio", ratios[pick])), 1e-9)


def test_limited_sagging_sweep_is_the_single_solve_with_peaks_resolved():
    """The Kraken elevator: the limit holds 80 A from rest and lets go as the bus
    sags to its lowest; the peak battery current and the lowest bus come at that
    kink, which the batch path finds by bisection and the single solve by refinement."""
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    sweeper = Sweep(mech)
    P = _columns(mech, "gearbox.ratio", np.geomspace(3, 40, 40))
    cols = sweeper.columns(P)
    assert cols.fast.sum() >= 36
    _agrees_with_single_solves(mech, sweeper, P, cols, 1e-8)
    # Under the limit the battery gives N*I_lim at the kink and the bus is E - R*N*I_lim (2e-6: corners).
    assert np.allclose(cols.peak_supply_current, 160, rtol=2e-6)
    assert np.allclose(cols.min_bus_voltage, 12.5 - 0.02 * 160, rtol=2e-6)


def test_points_the_batch_path_leaves_get_the_single_solve():
    """Brownouts (a high limit on a weak battery) and stalls go to Simulator.run,
    with its reasons."""
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    sweeper = Sweep(mech)
    P = np.repeat(mech.dae.parameters()[:, None], 4, axis=1)
    names = mech.dae.p_names
    P[names.index("battery.resistance")] = [0.02, 0.08, 0.02, 0.02]
    P[names.index("controller.current_limit")] = [80, 200, 80, 80]
    P[names.index("load.mass")] = [11.3, 11.3, 500.0, 11.3]   # 500 kg: cannot start
    cols = sweeper.columns(P)
    assert list(cols.fast) == [True, False, False, True]
    assert any("brownout" in n for n in cols.notes[1])
    assert not cols.reached[2] and "cannot start" in cols.reasons[2]
    _agrees_with_single_solves(mech, sweeper, P, cols, 1e-8)


def test_two_axes_nest_first_then_second():
    mech = everycalc.load(MODELS / "case_b_elevator.toml")
    r = sweep(mech, [Axis("gearbox.ratio", np.array([80.0, 120.0])), Axis("load.mass", np.array([40.0, 60.0, 80.0]))])
    assert r.figures["time_to_target"].shape == (2, 3)
    sim = everycalc.Simulator(mech)
    for i, g in enumerate((80.0, 120.0)):
        for j, m in enumerate((40.0, 60.0, 80.0)):
            t = sim.run(mech.dae.parameters(**{"gearbox.ratio": g, "load.mass": m})).time_to_target
            assert r.figures["time_to_target"][i, j] == pytest.approx(t, rel=1e-9)
    best = r.best
    assert r.figures["time_to_target"][tuple(best["index"])] == best["time_to_target"]


def test_compiled_and_virtual_machine_agree():
    """Without a C compiler the same Functions run in CasADi's virtual machine."""
    if not compiler_found():  # both halves would run in the virtual machine and agree trivially
        pytest.skip("no C compiler on PATH ($CC or gcc): nothing compiled to compare")
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    P = _columns(mech, "gearbox.ratio", np.linspace(5, 30, 8))
    a, b = Sweep(mech).columns(P), Sweep(mech, compile=False).columns(P)
    for k in ("time_to_target", "peak_supply_current", "min_bus_voltage", "loaded_speed"):
        assert np.allclose(getattr(a, k), getattr(b, k), rtol=1e-12, atol=0)
