"""Exported FMUs validate and reproduce the IDAS solution of the same file.

The reference is IDAS on the flat DAE (``IdasLoop``) at the FMU's output points,
itself checked here against the transient study's own traces.  Tolerances are
the issue's: 1e-6 of each output's range in Model Exchange (fmpy's CVode at rtol
1e-10), 1e-5 in Co-Simulation (the FMU's solver, 10 ms steps).
"""
import json
import subprocess
import sys

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

import everycalc
from everycalc.errors import EveryCalcError

from .fmu_helpers import (BUNDLED, OUTPUTS, WRITTEN, exported, idas_on, mechanism, mechanism_file, run_time,
                          worst)

ALL = BUNDLED + list(WRITTEN)
ME = {"fmi_type": "ModelExchange", "relative_tolerance": 1e-10, "output_interval": 0.01}
CS = {"fmi_type": "CoSimulation", "output_interval": 0.01}


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("name", ALL)
def test_validation_reports_nothing(name, version):
    assert validate_fmu(str(exported(name, version))) == []


@pytest.mark.parametrize("name", ALL)
def test_idas_reference_matches_the_transient_study(name):
    mech = mechanism(name)
    run = everycalc.Simulator(mech).run()
    ref = idas_on(mech, run.traces["time"])
    diffs = worst(ref, run.traces)
    assert max(diffs.values()) < 2e-7, diffs


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("name", ALL)
def test_model_exchange_and_co_simulation_reproduce_idas(name, version):
    mech, path = mechanism(name), str(exported(name, version))
    stop = run_time(mech)
    me = simulate_fmu(path, stop_time=stop, output=OUTPUTS, **ME)
    ref = idas_on(mech, me["time"])
    assert max(worst(me, ref).values()) < 1e-6, worst(me, ref)
    cs = simulate_fmu(path, stop_time=stop, output=OUTPUTS, **CS)
    np.testing.assert_allclose(cs["time"], me["time"], rtol=0, atol=1e-12)
    assert max(worst(cs, ref).values()) < 1e-5, worst(cs, ref)


def test_battery_resistance_set_through_start_values_is_the_file_edited():
    """0.05 ohm with the 80 A limit: the bus sags to where the battery can no longer
    feed the limit (a brownout 2.8 ms in); a dropped loop would hold the bus at 12.5 V."""
    edited = mechanism("elevator_kraken", **{'resistance = "0.02 ohm"': 'resistance = "0.05 ohm"'})
    stop = run_time(edited)
    ref = idas_on(edited, np.arange(round(stop / 0.01) + 1) * 0.01)
    assert ref["bus_voltage"][1] < 8.5  # 10 ms in, past the brownout: far from the EMF
    for version in (3, 2):
        path = str(exported("elevator_kraken", version))
        for opts, tol in ((ME, 1e-6), (CS, 1e-5)):
            run = simulate_fmu(path, stop_time=stop, output=OUTPUTS, start_values={"battery.resistance": 0.05},
                               **opts)
            assert max(worst(run, ref).values()) < tol, (version, opts["fmi_type"], worst(run, ref))
    # The edited file's own FMU computes the same numbers, bit for bit.
    own = everycalc.export_fmu(edited, mechanism_file("elevator_kraken").parent / "edited_005.fmu")
    a = simulate_fmu(str(own), stop_time=stop, output=OUTPUTS, **CS)
    b = simulate_fmu(str(exported("elevator_kraken")), stop_time=stop, output=OUTPUTS,
                     start_values={"battery.resistance": 0.05}, **CS)
    assert all(np.array_equal(a[k], b[k]) for k in OUTPUTS)


@pytest.mark.parametrize("ohm", [0.08, 0.15])
def test_the_fmu_lands_on_the_studys_branch_in_a_brownout(ohm):
    """0.08 ohm: the limited branch folds 0.5 ms in; 0.15 ohm: the battery cannot
    feed the limit even at rest (the study starts at full duty, the bus at 1.2 V).
    Either way the FMU's continuation picks the study's root."""
    edited = mechanism("elevator_kraken", **{'resistance = "0.02 ohm"': f'resistance = "{ohm} ohm"'})
    assert "brownout" in everycalc.Simulator(edited).run().notes[0]
    stop = run_time(edited)
    for opts, tol in ((ME, 1e-6), (CS, 1e-5)):
        run = simulate_fmu(str(exported("elevator_kraken")), stop_time=stop, output=OUTPUTS,
                           start_values={"battery.resistance": ohm}, **opts)
        ref = idas_on(edited, run["time"])
        assert max(worst(run, ref).values()) < tol, (opts["fmi_type"], worst(run, ref))


def test_a_start_angle_set_through_start_values_is_the_file_edited():
    """The arm's angle above horizontal is start_angle + load.phi: starting at
    load.phi = 0.2 rad is the file's start angle 0.2 rad higher, the traces 0.2 rad up."""
    edited = mechanism("arm_neo", **{'start_angle = "-30 deg"': f'start_angle = "{-30 + float(np.degrees(0.2))!r} deg"'})
    stop = run_time(edited)
    ref = idas_on(edited, np.arange(round(stop / 0.01) + 1) * 0.01)
    run = simulate_fmu(str(exported("arm_neo")), stop_time=stop, output=OUTPUTS, start_values={"load.phi": 0.2},
                       **ME)
    run_shifted = {k: run[k] - (0.2 if k == "position" else 0.0) for k in OUTPUTS}
    assert max(worst(run_shifted, ref).values()) < 1e-6, worst(run_shifted, ref)


def test_a_start_speed_set_through_start_values():
    mech = mechanism("spring_lift")
    start = {"load.s": 0.05, "load.v": 0.3}
    for opts, tol in ((ME, 1e-6), (CS, 1e-5)):
        run = simulate_fmu(str(exported("spring_lift")), stop_time=0.4, output=OUTPUTS, start_values=start, **opts)
        assert run["position"][0] == 0.05 and run["speed"][0] == 0.3
        ref = idas_on(mech, run["time"], start)
        assert max(worst(run, ref).values()) < tol, worst(run, ref)


def test_derived_defaults_are_calculated_parameters_bound_to_their_sources():
    """Traction's normal force is load.mass*g, an arm's inertia mass*cg^2, by hand."""
    cases = [("case_a_drivetrain", {"load.mass": 70.0}, "traction.normal_force", 70.0 * 9.80665),
             ("arm_neo", {"arm.mass": 3.0, "arm.cg_distance": 0.5}, "load.inertia", 3.0 * 0.5**2)]
    for name, start, calculated, expected in cases:
        md = read_model_description(str(exported(name)))
        v = next(v for v in md.modelVariables if v.name == calculated)
        assert (v.causality, v.variability, v.initial) == ("calculatedParameter", "fixed", "calculated")
        run = simulate_fmu(str(exported(name)), stop_time=0.01, output=[calculated], start_values=start, **CS)
        assert run[calculated][0] == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize("name", ["elevator_kraken", "arm_neo"])
def test_variables_units_and_names(name):
    mech = mechanism(name)
    inspect = subprocess.run([sys.executable, "-m", "everycalc.cli", "inspect", str(mechanism_file(name)), "--json"],
                             capture_output=True, text=True, check=True)
    described = json.loads(inspect.stdout)
    md = read_model_description(str(exported(name)))
    by_name = {v.name: v for v in md.modelVariables}
    duty = by_name["duty_cycle"]
    assert (duty.causality, duty.start, duty.min, duty.max) == ("input", "1.0", "-1.0", "1.0")
    linear = mech.kind == "linear"
    units = {"position": "m" if linear else "rad", "speed": "m/s" if linear else "rad/s",
             "motor_current": "A", "supply_current": "A", "bus_voltage": "V"}
    for out, unit in units.items():
        assert (by_name[out].causality, by_name[out].unit) == ("output", unit)
    for pname, value in described["parameters"].items():
        if pname == "controller.duty":  # the input duty_cycle, under inspect's name as its alias
            assert (by_name[pname].valueReference, by_name[pname].alias) == (duty.valueReference, duty)
            continue
        v = by_name[pname]
        assert (v.causality, v.variability, float(v.start)) == ("parameter", "fixed", value)
        assert v.unit == (None if mech.dae.units[pname] == "1" else mech.dae.units[pname])
    for state in described["states"]:
        v = by_name[state["name"]]
        assert (v.initial, float(v.start), float(v.nominal) > 0) == ("exact", 0.0, True)
    assert {u.name for u in md.unitDefinitions} >= set(units.values()) | {"ohm", "kg"} - ({"kg"} if not linear else set())
    assert all(v.description for v in md.modelVariables)


def test_a_failed_export_names_the_problem_and_leaves_no_file(tmp_path, monkeypatch):
    mech = mechanism("case_b_elevator")
    cc = tmp_path / "cc"
    cc.write_text("#!/bin/sh\necho 'model.c:1:1: error: the compiler says no' >&2\nexit 1\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", str(cc))
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(EveryCalcError, match="^compiling the FMU failed: model.c:1:1: error: the compiler says no$"):
        everycalc.export_fmu(mech, out / "b.fmu")
    assert list(out.iterdir()) == []
    with pytest.raises(EveryCalcError, match="ending in .fmu"):
        everycalc.export_fmu(mech, tmp_path / "b.zip")
    with pytest.raises(EveryCalcError, match="must be 3 or 2"):
        everycalc.export_fmu(mech, tmp_path / "b.fmu", fmi_version=1)


def test_a_falling_duty_back_drives_the_fmus_gearbox_by_its_back_efficiency():
    # Case B's file keeps the seed's gearbox for a solve (its duty constant, its load only resists),
    # but an FMU's duty is an input: dropped from 1 to 0.3 at 0.3 s, at the loaded speed, the
    # motors' torque T_s*(0.3 - G*v/(r*w_f)) turns negative and the rising load drives them through
    # the gearbox, whose output force is then G*tau/(eta_back*r) (fmu/interface.with_varying_inputs).
    # Until the speed falls to 0.3 of r*w_f/G, m*dv/dt = a - b*v with a = G*T_s*0.3/(eta_back*r) - F
    # and b = G^2*T_s/(eta_back*r^2*w_f): an exponential from the speed at 0.3 s.  (The seed's law,
    # eta in place of 1/eta_back, decays 1.56 times slower.)
    G, eta, r, m, F = 100.0, 0.8, 0.0254, 154 * 0.45359237, 154 * 4.4482216152605
    w_f, t_s = 13180 * np.pi / 30, 0.43
    a, b = G * t_s * 0.3 / (eta * r) - F, G**2 * t_s / (eta * r**2 * w_f)
    signal = np.array([(0.0, 1.0), (0.3, 1.0), (0.3, 0.3), (0.4, 0.3)], dtype=[("time", float), ("duty_cycle", float)])
    out = simulate_fmu(str(exported("case_b_elevator", 3)), fmi_type="ModelExchange", relative_tolerance=1e-10,
                       stop_time=0.35, output_interval=2e-4, input=signal, output=["speed"])
    t, v = out["time"], out["speed"]
    k0 = int(np.flatnonzero(t >= 0.3 - 1e-12)[0])
    # loaded at duty 1 (within the law's rounding of its corner, 1e-6 of the stall torque: 6e-8 here)
    assert v[k0] == pytest.approx((r * w_f / G) * (1 - F * r / (G * eta * t_s)), rel=1e-6)
    back = (t > t[k0]) & (v > 0.3 * r * w_f / G * 1.001)
    assert back.sum() >= 10
    expected = a / b + (v[k0] - a / b) * np.exp(-b * (t[back] - t[k0]) / m)
    assert np.max(np.abs(v[back] / expected - 1)) < 1e-7
