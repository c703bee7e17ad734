"""Co-simulation (closed loop, communication steps), the model structure, and the
FMU on its own: in a fresh virtual environment with only fmpy, from its sources."""
import ctypes
import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi3 import FMU3Model, FMU3Slave

from everycalc.fmu.cosim import cosimulate
from everycalc.fmu.idas_loop import IdasLoop

from .fmu_helpers import OUTPUTS, exported, idas_on, mechanism, mechanism_file, worst

ROOT = Path(__file__).resolve().parents[2]
ELECTRICAL = {"motor_current", "supply_current", "bus_voltage"}


class Pid:
    """A robot's position loop: PID on position, the integral near the set point only."""

    def __init__(self, setpoint, rate, kp=8.0, ki=30.0, kd=0.5):
        self.setpoint, self.dt, self.kp, self.ki, self.kd, self.integral = setpoint, 1 / rate, kp, ki, kd, 0.0

    def __call__(self, t, y):
        e = self.setpoint - y["position"]
        u = self.kp * e + self.ki * self.integral - self.kd * y["speed"]
        if abs(e) < 0.05 and -1 < u < 1:
            self.integral += e * self.dt
        return min(1.0, max(-1.0, u))


@pytest.mark.parametrize("version", [3, 2])
def test_closed_loop_settles_and_agrees_with_the_same_loop_on_idas(version):
    fmu = cosimulate(exported("elevator_kraken", version), Pid(0.5, 50), rate=50, stop_time=4.0)
    ref = IdasLoop(mechanism("elevator_kraken")).run(Pid(0.5, 50), rate=50, stop_time=4.0)
    assert abs(fmu["position"][-1] - 0.5) < 1e-4 and abs(fmu["speed"][-1]) < 1e-3
    assert np.max(fmu["motor_current"]) == pytest.approx(80.0, rel=1e-5)  # the climb starts at the limit
    diffs = worst(fmu, ref)
    assert max(diffs.values()) < 1e-5, diffs
    duty = np.isfinite(ref["duty_cycle"])
    assert np.max(np.abs(fmu["duty_cycle"][duty] - ref["duty_cycle"][duty])) < 1e-5


@pytest.mark.parametrize("step", [0.001, 0.1])
@pytest.mark.parametrize("name", ["arm_neo", "elevator_kraken"])
def test_co_simulation_meets_its_accuracy_from_1_to_100_ms(name, step):
    mech = mechanism(name)
    cs = simulate_fmu(str(exported(name)), fmi_type="CoSimulation", stop_time=0.3, output_interval=step,
                      output=OUTPUTS)
    assert max(worst(cs, idas_on(mech, cs["time"])).values()) < 1e-5


def _me_instance(path):
    md, folder = read_model_description(str(path)), extract(str(path))
    fmu = FMU3Model(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.modelExchange.modelIdentifier,
                    instanceName="structure")
    fmu.instantiate()
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.enterContinuousTimeMode()
    return md, fmu, folder


@pytest.mark.parametrize("name, point", [("elevator_kraken", [0.3, 1.2]), ("arm_neo", [0.5, 5.0]),
                                         ("spring_lift", [0.1, 0.4])])
def test_model_structure_is_what_perturbing_the_fmu_shows(name, point):
    """At a point where no limit is engaged, an output or derivative moves with a
    state or the input exactly when <ModelStructure> lists it (finite differences
    through the FMU's own Model Exchange interface)."""
    md, fmu, folder = _me_instance(exported(name))
    try:
        by_vr = {v.valueReference: v for v in md.modelVariables}
        states = [v for v in md.modelVariables if v.initial == "exact" and v.causality == "local"]
        duty = next(v for v in md.modelVariables if v.name == "duty_cycle")
        unknowns = {u.variable.valueReference: {d.valueReference for d in u.dependencies}
                    for u in md.outputs + md.derivatives}

        def values(x, u):
            fmu.setFloat64([duty.valueReference], [u])
            fmu.setContinuousStates((ctypes.c_double * len(x))(*x), len(x))
            return np.array(fmu.getFloat64(list(unknowns)))

        base = values(point, 0.9)
        moved = {}
        for i, s in enumerate(states):
            x = list(point)
            x[i] += 1e-6 * float(s.nominal)
            moved[s.valueReference] = values(x, 0.9)
        moved[duty.valueReference] = values(point, 0.9 - 1e-6)
        for j, (vr, listed) in enumerate(unknowns.items()):
            seen = {k for k, y in moved.items() if abs(y[j] - base[j]) > 1e-12 * max(1.0, abs(base[j]))}
            assert seen == listed, (by_vr[vr].name, sorted(by_vr[k].name for k in seen),
                                    sorted(by_vr[k].name for k in listed))
    finally:
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.parametrize("name, start", [("elevator_kraken", {"load.v": 1.2}), ("arm_neo", {"load.w": 5.0})])
def test_initial_unknowns_depend_on_what_perturbing_the_start_shows(name, start):
    """Each parameter, state start and the input, nudged before initialization: every
    initial unknown that moves is listed as depending on it.  Listed and not seen,
    at this point past the current limit: the limit (the clamp is flat there), the
    stall torque in the electrical outputs (it cancels from the motor current), and the
    gearbox's hold time (its holding law is flat where the load moves)."""
    path = exported(name)
    md, folder = read_model_description(str(path)), extract(str(path))
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="initial")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    base = {vr[k]: v for k, v in start.items()} | {vr["duty_cycle"]: 0.9}
    unknowns = {u.variable.valueReference: {d.valueReference for d in u.dependencies} for u in md.initialUnknowns}
    # Each value reference by its own name (an alias, the file's key for a parameter, shares it).
    names = {v.valueReference: v.name for v in md.modelVariables if v.alias is None}

    def initial(values):
        fmu.instantiate()
        fmu.setFloat64(list(values), list(values.values()))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        out = np.array(fmu.getFloat64(list(unknowns)))
        fmu.terminate()
        fmu.fmi3FreeInstance(fmu.component)
        return out

    try:
        knowns = [v for v in md.modelVariables if v.alias is None and
                  (v.causality in ("parameter", "input") or (v.causality == "local" and v.initial == "exact"))]
        y0 = initial(base)
        moved = {}
        for v in knowns:
            value = base.get(v.valueReference, float(v.start))
            nudged = value + 1 if v.name.endswith(".count") else value * (1 + 1e-6) + (1e-6 if value == 0 else 0)
            moved[v.valueReference] = initial(base | {v.valueReference: nudged})
    finally:
        fmu.freeLibrary()
        shutil.rmtree(folder, ignore_errors=True)
    for j, (u, listed) in enumerate(unknowns.items()):
        seen = {k for k, y in moved.items() if abs(y[j] - y0[j]) > 1e-12 * max(1.0, abs(y0[j]))}
        assert seen <= listed, (names[u], sorted(names[k] for k in seen - listed))
        unseen = {names[k] for k in listed - seen}
        assert unseen <= {"controller.current_limit", "motor.stall_torque", "gearbox.hold_time"}, (names[u], unseen)
        # The currents are (I_stall - I_free) tau/T_stall + ...: T_stall is in the
        # equations and cancels; listing it is conservative, as structure is.  The gearbox's
        # hold time (an FMU's gearbox knows which way power flows: interface.with_varying_inputs)
        # sets its holding law, which at a moving start sits at its band's end (flat there).
        assert "motor.stall_torque" not in unseen or names[u] in ELECTRICAL, names[u]


def test_fmi_2_and_fmi_3_declare_the_same_structure():
    def named(md):
        return {kind: {u.variable.name: sorted(d.name for d in u.dependencies) for u in getattr(md, kind)}
                for kind in ("outputs", "derivatives", "initialUnknowns")}
    for name in ("case_a_drivetrain", "arm_neo"):
        assert named(read_model_description(str(exported(name, 3)))) == \
            named(read_model_description(str(exported(name, 2))))


RUN_WITHOUT_EVERYCALC = """
import json, sys
sys.path.insert(0, sys.argv[2])   # fmpy and what it requires, nothing else: no site-packages (-S)
for absent in ("casadi", "everycalc"):
    try:
        __import__(absent)
    except ImportError:
        pass
    else:
        sys.exit(absent + " is importable here")
from fmpy import simulate_fmu
out = {}
for kind in ("ModelExchange", "CoSimulation"):
    r = simulate_fmu(sys.argv[1], fmi_type=kind, output_interval=0.01, output=["position", "bus_voltage"],
                     start_values={"battery.resistance": 0.05})
    out[kind] = [float(r["position"][-1]), float(r["bus_voltage"][-1])]
print(json.dumps(out))
"""


def _requirements(name: str, found: dict) -> dict:
    """The distribution ``name`` and every one it requires (not its extras'), by name."""
    dist = importlib.metadata.distribution(name)
    key = dist.metadata["Name"].lower()
    if key not in found:
        found[key] = dist
        for requirement in dist.requires or []:
            if "extra ==" not in requirement:
                try:
                    _requirements(re.match(r"[A-Za-z0-9_.-]+", requirement).group(0), found)
                except importlib.metadata.PackageNotFoundError:
                    pass   # a requirement for another platform or Python
    return found


def test_the_fmu_runs_with_only_fmpy_and_what_it_requires(tmp_path):
    """A Python without site-packages (-I -S) whose path holds fmpy and the distributions it
    requires, linked from this environment, and nothing else: no CasADi, no EveryCalc (the
    script checks that neither imports).  Its results are those of this environment's fmpy.
    (A fresh venv with `pip install fmpy` showed the same, in ~16 s of the suite's time, most
    of it pip copying numpy.)"""
    lib = tmp_path / "only_fmpy"
    lib.mkdir()
    for dist in _requirements("fmpy", {}).values():
        for top in {Path(f).parts[0] for f in dist.files or [] if Path(f).parts[0] not in ("..", "__pycache__")}:
            if not (lib / top).exists():
                (lib / top).symlink_to(Path(dist.locate_file(top)))
    script = tmp_path / "run.py"
    script.write_text(RUN_WITHOUT_EVERYCALC)
    fmu = shutil.copy(exported("elevator_kraken", 3), tmp_path / "elevator.fmu")
    run = subprocess.run([sys.executable, "-I", "-S", str(script), str(fmu), str(lib)], capture_output=True,
                         text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    there = json.loads(run.stdout)
    for kind, (position, bus) in there.items():
        here = simulate_fmu(str(fmu), fmi_type=kind, output_interval=0.01, output=["position", "bus_voltage"],
                            start_values={"battery.resistance": 0.05})
        assert (position, bus) == (float(here["position"][-1]), float(here["bus_voltage"][-1]))


def test_an_importer_builds_a_working_binary_from_the_sources_alone(tmp_path, monkeypatch):
    """fmpy's own source build (CMake, from buildDescription.xml) with the exported
    binary removed: the library it makes loads (fmpy looks up every FMI 3 function)
    and runs as the exported one does."""
    from fmpy.build import build_platform_binary

    original = exported("arm_neo", 3)
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(original) as zf:
        zf.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    monkeypatch.setenv("PATH", sysconfig.get_path("scripts") + os.pathsep + os.environ["PATH"])  # fmpy's cmake
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "build")
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as zf:
        for f in unzipped.rglob("*"):
            zf.write(f, f.relative_to(unzipped).as_posix())
    for kind in ("ModelExchange", "CoSimulation"):
        a, b = (simulate_fmu(str(p), fmi_type=kind, output=OUTPUTS) for p in (original, rebuilt))
        assert max(worst(b, a).values()) < 1e-9  # other compiler flags, the same model


def test_command_line_export_and_check(tmp_path):
    model = mechanism_file("elevator_kraken")
    run = subprocess.run([sys.executable, "-m", "everycalc.cli", "fmu", "export", str(model)],
                         capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "elevator_kraken.fmu" and (tmp_path / "elevator_kraken.fmu").is_file()
    check = subprocess.run([sys.executable, "-m", "everycalc.cli", "fmu", "check", "elevator_kraken.fmu", str(model)],
                           capture_output=True, text=True, cwd=tmp_path)
    assert check.returncode == 0 and check.stdout.splitlines()[-1] == "ok", check.stdout + check.stderr
    other = mechanism_file("elevator_kraken", **{'mass = "25 lb"': 'mass = "30 lb"'})
    wrong = subprocess.run([sys.executable, "-m", "everycalc.cli", "fmu", "check", "elevator_kraken.fmu", str(other)],
                           capture_output=True, text=True, cwd=tmp_path)
    assert wrong.returncode == 1 and wrong.stdout.splitlines()[-1] == "FAILED"
    bad = subprocess.run([sys.executable, "-m", "everycalc.cli", "fmu", "export", str(model), "-o", "x.zip"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "ending in .fmu" in bad.stderr


def test_the_examples_run(tmp_path):
    for script, expect in (("elevator_hold.py", "final position                0.500"), ("two_fmus.py", "carriage 0.8")):
        png = tmp_path / (script + ".png")
        run = subprocess.run([sys.executable, str(ROOT / "examples" / script), "--plot", str(png)],
                             capture_output=True, text=True, cwd=tmp_path)
        assert run.returncode == 0, run.stderr[-2000:]
        assert expect in run.stdout and png.stat().st_size > 10_000
