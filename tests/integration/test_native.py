"""The compiled loop (simulate/compiled/loop.py) against IDAS at rtol 1e-12, a second integrator:
the bundled models and variants of them, and where it hands a run to IDAS."""
import numpy as np
import pytest

import everycalc
from everycalc.cli.common import native_stderr_quiet
from everycalc.simulate.compiled import loop as native
from tests.conftest import MODELS

VARIANTS = [
    ("case_a_drivetrain.toml", {}), ("case_a_drivetrain.toml", {"gearbox.ratio": 8.0}),
    ("case_b_elevator.toml", {}), ("case_b_elevator.toml", {"gearbox.ratio": 60.0}),
    ("case_c_sprint.toml", {}), ("case_c_sprint.toml", {"load.mass": 30.0}),
    ("elevator_kraken.toml", {}), ("elevator_kraken.toml", {"gearbox.ratio": 20.0, "battery.resistance": 0.03}),
    ("elevator_kraken.toml", {"controller.current_limit": 40.0}),
    ("arm_neo.toml", {}), ("arm_neo.toml", {"gearbox.ratio": 30.0}), ("arm_neo.toml", {"gearbox.ratio": 100.0}),
]


def used_idas(sim) -> bool:
    """Whether IDAS ran: its integrators are built on first use (the search in speed
    builds only the point solves it shares with them)."""
    return any(k in sim.integrators.__dict__ for k in ("in_distance", "window", "last"))


@pytest.mark.parametrize("path,overrides", VARIANTS)
def test_the_compiled_run_is_idas_at_rtol_1e_12(path, overrides):
    mech = everycalc.load(MODELS / path)
    p = mech.dae.parameters(**overrides)
    sim = everycalc.Simulator(mech, compiled=True)
    with native_stderr_quiet():
        fast = sim.run(p)
        tight = everycalc.Simulator(mech, rtol=1e-12).run(p)
    if not sim._native_runs.available:
        pytest.skip("no C compiler here: every run goes to IDAS")
    assert not used_idas(sim)
    assert fast.reached and fast.notes == tight.notes
    assert fast.time_to_target == pytest.approx(tight.time_to_target, rel=1e-9)   # achieved: under 5e-10
    assert fast.final_speed == pytest.approx(tight.final_speed, rel=1e-8)
    for key in ("peak_current", "peak_supply_current", "min_bus_voltage"):
        assert getattr(fast, key) == pytest.approx(getattr(tight, key), rel=1e-9)
    tr = fast.traces
    assert tr["time"][0] == 0 and tr["time"][-1] == fast.time_to_target and np.all(np.diff(tr["time"]) > 0)
    assert tr["position" if mech.target.kind == "position" else "speed"][-1] == pytest.approx(mech.target.value,
                                                                                              rel=1e-13)


def test_a_run_the_compiled_loop_cannot_vouch_for_goes_to_idas():
    # 0.2 ohm behind Case C's motors with a 20 A limit: the bus folds at speed (a brownout),
    # which only IDAS's windows follow onto the full-duty state (test_limits_and_failures.py).
    mc = dict(free_speed=556.0619, stall_torque=4.86, stall_current=266.0, free_current=5.4, count=2)
    spec = {"name": "sprint", "kind": "linear", "motor": mc, "gearbox": {"ratio": 5.0, "efficiency": 0.9},
            "battery": {"resistance": 0.2}, "controller": {"stator_current_limit": 20.0},
            "drive": {"radius": 0.0635}, "load": {"mass": 150.0}, "target": {"distance": 15.0}}
    mech = everycalc.Mechanism.from_dict(spec, si=True)
    sim = everycalc.Simulator(mech, compiled=True)
    with native_stderr_quiet():
        res = sim.run()
    assert used_idas(sim)
    assert any("brownout" in n for n in res.notes)


def test_a_fold_the_compiled_loop_steps_across_is_noticed():
    # The Kraken elevator at 20:1 on 0.04 ohm: the limited branch folds 1 ms in.  Newton's steps
    # from the stage before carry z across onto the full-duty branch with no complaint (the bus
    # 6.10 V, under E/2 = 6.25 V): that is the sign, and IDAS's windows then follow the brownout.
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    sim = everycalc.Simulator(mech, compiled=True)
    with native_stderr_quiet():
        res = sim.run(mech.dae.parameters(**{"gearbox.ratio": 20.0, "battery.resistance": 0.04}))
    assert used_idas(sim)
    # The bus it drops to, by hand: the fold is where the limited draw N*I*v_lim meets the
    # battery's E^2/(4R), v_lim = E^2/(4 R N I), at w/w_free = (v_lim I_s/V_nom - I)/(I_s - I_f);
    # there the full-duty bus is seed eq 21, (E + R N (I_s - I_f) w/w_free)/(1 + R N I_s/V_nom).
    E, R, N, I, i_s, i_f, v_nom = 12.5, 0.04, 2, 80.0, 366.0, 2.0, 12.0
    v_lim = E**2 / (4 * R * N * I)
    w_rel = (v_lim * i_s / v_nom - I) / (i_s - i_f)
    bus = (E + R * N * (i_s - i_f) * w_rel) / (1 + R * N * i_s / v_nom)
    assert res.reached and "brownout" in res.notes[0] and f"to {bus:.4g} V" in res.notes[0]


def test_it_can_be_turned_off(monkeypatch):
    monkeypatch.setenv("EVERYCALC_NATIVE", "0")
    assert not native.enabled()
    sim = everycalc.Simulator(everycalc.load(MODELS / "case_b_elevator.toml"))
    with native_stderr_quiet():
        sim.run()
    assert used_idas(sim) and sim._native_runs is None


def test_without_a_c_compiler_every_run_goes_to_idas(monkeypatch, tmp_path):
    # A machine with no gcc (and an empty cache): the same answer, from IDAS, and no error.
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("EVERYCALC_CACHE", str(tmp_path / "cache"))
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    sim = everycalc.Simulator(mech, compiled=True)
    with native_stderr_quiet():
        res = sim.run()
        idas = everycalc.Simulator(mech, compiled=False).run()
    assert not sim._native_runs.available and used_idas(sim) and not sim.compiled_last
    assert res.time_to_target == idas.time_to_target and res.peak_supply_current == idas.peak_supply_current


def test_a_damaged_library_in_the_cache_is_built_again(tmp_path):
    # Each step in a process of its own: a library a process has loaded must not change under it.
    import subprocess
    import sys
    run = ("import everycalc; from everycalc.cli.common import native_stderr_quiet\n"
           f"m = everycalc.load({str(MODELS / 'case_c_sprint.toml')!r}); s = everycalc.Simulator(m, compiled=True)\n"
           "with native_stderr_quiet(): r = s.run()\n"
           "print(s._native_runs.available, s.compiled_last, repr(r.time_to_target))")
    env = {**__import__("os").environ, "EVERYCALC_CACHE": str(tmp_path)}
    first = subprocess.run([sys.executable, "-c", run], env=env, capture_output=True, text=True, check=True).stdout
    if not first.startswith("True"):
        pytest.skip("no C compiler here")
    (library,) = tmp_path.glob("everycalc_native_*.so")
    data = library.read_bytes()
    library.unlink()
    library.write_bytes(data[:1000])  # cut short, as a full disk would leave it
    again = subprocess.run([sys.executable, "-c", run], env=env, capture_output=True, text=True, check=True).stdout
    assert again == first  # built again, loaded, and the same answer
