"""The FMU under the names ``everycalc inspect`` prints, its default experiment, the
mechanism ``fmu check`` compares it with, and co-simulation traces without NaN."""
import functools
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu

from everycalc.fmu.cosim import cosimulate
from everycalc.fmu.idas_loop import IdasLoop

from .fmu_helpers import BUNDLED, OUTPUTS, exported, idas_on, mechanism, mechanism_file, worst

ROOT = Path(__file__).resolve().parents[2]
ME = {"fmi_type": "ModelExchange", "relative_tolerance": 1e-10}


@functools.cache   # a subprocess: asked once a file, for the FMUs of both FMI versions
def printed_parameters(path) -> tuple[dict[str, float], set[str]]:
    """The parameters ``everycalc inspect --json`` prints for a file: (free ones with their
    SI values, bound ones), as a user reads them, not from the FMU's own interface."""
    run = subprocess.run([sys.executable, "-m", "everycalc.cli", "inspect", str(path), "--json"],
                         capture_output=True, text=True, check=True)
    free, bound = {}, set()
    for comp in json.loads(run.stdout)["components"]:
        for name, p in comp["parameters"].items():
            if "bound" in p:
                bound.add(name)
            else:
                free[name] = p["value"]
    return free, bound


def cli(*argv, cwd=None):
    return subprocess.run([sys.executable, "-m", "everycalc.cli", *map(str, argv)], capture_output=True,
                          text=True, cwd=cwd)


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("name", BUNDLED)
def test_the_fmu_takes_every_parameter_name_inspect_prints(name, version, tmp_path):
    """Each free parameter set by its printed name as an fmpy start value is accepted (fmpy
    raises on a name the FMU lacks), and at the printed values the run is the default one;
    each bound one is the FMU's calculated parameter of that name."""
    free, bound = printed_parameters(mechanism_file(name))
    path = str(exported(name, version))
    # unzipped and its description read once: fmpy's simulate_fmu would do both each run
    folder, md = extract(path, unzipdir=str(tmp_path / "fmu")), read_model_description(path)
    opts = dict(stop_time=0.05, output_interval=0.01, output=OUTPUTS, model_description=md, **ME)
    plain = simulate_fmu(folder, **opts)
    for pname, value in free.items():
        run = simulate_fmu(folder, start_values={pname: value}, **opts)
        assert all(np.array_equal(run[k], plain[k]) for k in OUTPUTS), pname
    causality = {v.name: v.causality for v in md.modelVariables}
    assert {b: causality.get(b) for b in bound} == {b: "calculatedParameter" for b in bound}


def _mass_name(path) -> str:
    """The printed name of the parameter the file's ``[load] mass`` sets (unit kg)."""
    free, _ = printed_parameters(path)
    masses = [n for n in free if n.endswith(".mass")]
    assert len(masses) == 1, masses
    return masses[0]


@pytest.mark.parametrize("version", [3, 2])
@pytest.mark.parametrize("name, edit, printed, value", [
    ("arm_neo", {'mass = "5 kg"': 'mass = "7 kg"'}, None, 7.0),
    ("arm_neo", {"ratio = 60": "ratio = 45"}, "gearbox.ratio", 45.0),
    ("case_a_drivetrain", {'mass = "154 lb"': 'mass = "120 lb"'}, None, 120 * 0.45359237),
])
def test_a_start_value_by_its_printed_name_is_the_file_edited(name, edit, printed, value, version):
    """The FMU of the unedited file, given the printed name as a start value, against IDAS
    on the edited file: within the FMU's tolerance, and far from the unedited run."""
    edited = mechanism_file(name, **edit)
    printed = printed or _mass_name(edited)
    stop = 0.3
    opts = dict(stop_time=stop, output_interval=0.01, output=OUTPUTS, **ME)
    run = simulate_fmu(str(exported(name, version)), start_values={printed: value}, **opts)
    ref = idas_on(mechanism(name, **edit), run["time"])
    assert max(worst(run, ref).values()) < 1e-6, worst(run, ref)
    unedited = idas_on(mechanism(name), run["time"])
    assert max(worst(run, unedited).values()) > 1e-2  # the value took effect


def test_the_duty_by_its_printed_name_is_the_input():
    """``controller.duty`` (inspect's name) is an alias of the input ``duty_cycle``."""
    path = str(exported("arm_neo"))
    opts = dict(stop_time=0.3, output_interval=0.01, output=OUTPUTS, **ME)
    by_inspect = simulate_fmu(path, start_values={"controller.duty": 0.6}, **opts)
    by_input = simulate_fmu(path, start_values={"duty_cycle": 0.6}, **opts)
    assert all(np.array_equal(by_inspect[k], by_input[k]) for k in OUTPUTS)
    ref = idas_on(mechanism("arm_neo"), by_inspect["time"], duty=0.6)
    assert max(worst(by_inspect, ref).values()) < 1e-6


def test_the_readmes_fmu_example_sets_names_its_mechanism_has():
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## FMU export and co-simulation"):]
    section = section[:section.index("\n## ", 1)]
    model = re.search(r'everycalc\.load\("([^"]+)"\)', section).group(1)
    starts = re.findall(r"start_values=\{([^}]*)\}", section)
    names = {n for block in starts for n in re.findall(r'"([^"]+)":', block)}
    assert names, "the README's FMU example sets no start value"
    free, _ = printed_parameters(ROOT / model)
    stem = Path(model).stem
    variables = {v.name for v in read_model_description(str(exported(stem))).modelVariables}
    states = set(mechanism(stem).dae.x_names)
    assert names <= variables and names <= set(free) | states, names - variables


@pytest.mark.parametrize("name", BUNDLED)
def test_the_default_experiment_covers_the_motion_with_a_margin(name):
    """The FMU's own run at full duty over its default experiment passes the target,
    and goes on for at least a fifth of the time it took (found on a 1 ms grid)."""
    path = str(exported(name))
    stop = float(read_model_description(path).defaultExperiment.stopTime)
    run = simulate_fmu(path, stop_time=stop, output_interval=stop / 2000, output=["position", "speed"], **ME)
    target = mechanism(name).target
    trace = run["position" if target.kind == "position" else "speed"]
    assert trace[-1] >= target.value, (name, stop, trace[-1], target.value)
    reached = run["time"][np.argmax(trace >= target.value)]
    assert stop >= 1.2 * reached, (name, stop, reached)


def test_a_default_experiment_shows_a_speed_that_settles_short_of_its_target():
    """A speed target above the free speed: the run shows the speed settled (its last
    tenth gains under 0.1 % of it)."""
    edited = mechanism("clutch_roller", **{'speed = "1500 rpm"': 'speed = "7000 rpm"'})
    from everycalc.fmu import export_fmu
    path = str(export_fmu(edited, mechanism_file("clutch_roller").parent / "roller_7000.fmu"))
    stop = float(read_model_description(path).defaultExperiment.stopTime)
    run = simulate_fmu(path, stop_time=stop, output_interval=stop / 100, output=["speed"], **ME)
    speed = run["speed"]
    assert speed[-1] < edited.target.value and speed[-1] - speed[-11] < 1e-3 * speed[-1]


def test_fmu_check_refuses_an_fmu_of_another_mechanism(tmp_path):
    tank = exported("case_a_drivetrain")
    run = cli("fmu", "check", tank, ROOT / "models" / "arm_neo.toml")
    assert (run.returncode, run.stdout) == (2, "")
    assert run.stderr.count("\n") == 1 and "another mechanism" in run.stderr, run.stderr
    assert "NEO arm, rotary" in run.stderr and "linear" in run.stderr
    # The same arm without its current limit is another set of equations.
    unlimited = mechanism_file("arm_neo", **{'[controller]\nstator_current_limit = "40 A"\n': ""})
    run = cli("fmu", "check", exported("arm_neo"), unlimited)
    assert run.returncode == 2 and "another mechanism" in run.stderr


def test_fmu_check_refuses_an_fmu_that_does_not_say_its_mechanism(tmp_path):
    """An FMU without the annotation (another tool's, an older export's): one line, exit 2."""
    import zipfile
    bare = tmp_path / "bare.fmu"
    with zipfile.ZipFile(exported("arm_neo")) as src, zipfile.ZipFile(bare, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                data = re.sub(r"\s*<Annotations>.*?</Annotations>", "", text, flags=re.S).encode()
                assert "org.everycalc" not in data.decode()
            dst.writestr(item, data)
    run = cli("fmu", "check", bare, ROOT / "models" / "arm_neo.toml")
    assert (run.returncode, run.stdout, run.stderr.count("\n")) == (2, "", 1), run.stderr
    assert "does not say which mechanism" in run.stderr


def test_fmu_check_runs_the_same_mechanism_with_other_values_and_names_them():
    """Another battery resistance is a start value of the same FMU: checked, not refused;
    the comparison fails (the FMU runs its own values) and the report says which differ."""
    other = mechanism_file("arm_neo", **{'resistance = "0.02 ohm"': 'resistance = "0.05 ohm"'})
    run = cli("fmu", "check", exported("arm_neo"), other)
    assert run.returncode == 1 and run.stdout.splitlines()[-1] == "FAILED", run.stdout + run.stderr
    named = next(line for line in run.stdout.splitlines() if line.startswith("exported with other values"))
    assert named.endswith("(SI): battery.resistance 0.02 (file 0.05)"), named


@pytest.mark.parametrize("version", [3, 2])
def test_cosimulate_traces_hold_no_nan_and_the_last_duty_is_the_controllers(version):
    def pd(t, y):
        return max(-1.0, min(1.0, 8.0 * (0.5 - y["position"]) - 0.5 * y["speed"]))

    traces = cosimulate(exported("elevator_kraken", version), pd, rate=50, stop_time=1.0)
    ref = IdasLoop(mechanism("elevator_kraken")).run(pd, rate=50, stop_time=1.0)
    for run in (traces, ref):
        assert all(np.all(np.isfinite(v)) for v in run.values())
        y = {k: run[k][-1] for k in ("position", "speed")}
        assert run["duty_cycle"][-1] == max(-1.0, min(1.0, 8.0 * (0.5 - y["position"]) - 0.5 * y["speed"]))
    assert np.max(np.abs(traces["duty_cycle"] - ref["duty_cycle"])) < 1e-5


@pytest.mark.parametrize("version", [3, 2])
def test_a_file_key_is_a_start_value_of_the_parameter_it_sets(version):
    # The Kraken elevator's file writes [controller] stator_current_limit = "80 A": set under that
    # key, 40 A is the limit set under its parameter's name, and the run draws 40 A, not 80.
    path = str(exported("elevator_kraken", version))
    opts = dict(stop_time=0.2, output_interval=0.01, output=OUTPUTS, **ME)
    by_key = simulate_fmu(path, start_values={"controller.stator_current_limit": 40.0}, **opts)
    by_name = simulate_fmu(path, start_values={"controller.current_limit": 40.0}, **opts)
    assert all(np.array_equal(by_key[k], by_name[k]) for k in OUTPUTS)
    assert np.max(by_key["motor_current"]) == pytest.approx(40.0, rel=1e-6)
