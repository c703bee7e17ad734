"""Answers independent of the machine (issue 14, item 1): the work budget counts work,
never time, so neither a slow compiler with an empty cache nor a saturated CPU changes
a single figure; the machine's time limit is an error, never a result; and a run the
budget cut short reports no peaks it did not reach.

The command line runs as real processes: under the slow compiler and the saturated CPU
all models at once (their compiles, and the slow compiler's sleeps, overlap, and the
busy processes compete with each), so a scenario costs about the slowest model's run;
the quiet references, one process a pass, every model in turn.  Before the fix, the 4 s wall-clock budget started when the run
was created and the gcc build ran inside it: the arm below then read "not reached
within 0 s ... the work budget (4 s of computing) ran out", with a peak supply current
of 30.4 A and a lowest bus of 12.04 V that no motion produced.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from everycalc.cli import main
from everycalc import load
from everycalc.simulate.compiled import build as compiled
from everycalc.simulate.idas import integrators
from everycalc.simulate.machine_time import MachineTimeLimit
from everycalc.simulate.transient import Simulator
from tests.conftest import ISSUE_ARM, MODELS, ROOT, SUITE_CFLAGS, one_target_models

# One worker runs the module (pyproject: --dist loadgroup): its module-scoped fixtures
# (the quiet reference runs, 14 processes) are computed once, not once a worker.
pytestmark = pytest.mark.xdist_group("machine_independence")

# The issue's arm: 2 NEOs, 60:1, 4 kg at 0.4 m, from -90 deg through 90 deg of travel,
# a 40 A limit, 12.5 V through 0.015 ohm.  Its compiled answer is declined (its speed dips
# as gravity grows), so IDAS runs after the build: the case the old budget broke.
ARM = ISSUE_ARM  # tests/conftest.py
ARM_TIME = 0.19164  # s: the issue's figure from a quiet machine, printed to 5 digits
COMPILER_DELAY = 5  # s a compile takes: more than the whole of the old 4 s budget
BUSY = 2            # busy processes, one a core of the CI machine: with the six solves, 4x more
                    # runnable processes than cores (each busy one also takes CPU from the other worker)


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> list[Path]:
    arm = tmp_path_factory.mktemp("arm") / "arm.toml"
    arm.write_text(ARM)
    return one_target_models() + [arm]


def _env(cache: Path, compiler: str | None = None, shipped: bool = False) -> dict:
    """The command lines' environment; ``shipped``: the C at the levels a user's builds take
    (compiled/build.py), not the suite's -O0 (tests/conftest.py SUITE_CFLAGS)."""
    env = dict(os.environ, EVERYCALC_CACHE=str(cache), EVERYCALC_NATIVE="1",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    env.pop("CC", None)
    if shipped and env.get("EVERYCALC_CFLAGS") == SUITE_CFLAGS:
        del env["EVERYCALC_CFLAGS"]
    if compiler:
        env["CC"] = compiler
    return env


def _solve_all(files, env) -> dict[str, dict]:
    """``solve --json`` of every file, in parallel processes: name -> the JSON."""
    procs = {f.name: subprocess.Popen([sys.executable, "-m", "everycalc.cli", "solve", str(f), "--json"],
                                      cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for f in files}
    out = {}
    for name, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=240)
        assert proc.returncode == 0, (name, stderr)
        out[name] = json.loads(stdout)
    return out


# One process solving every file in turn, each through the command's own main(), its JSON printed
# between markers: the quiet references need no parallel processes (no sleeps to overlap) and so
# pay the import of CasADi and NumPy once, not once a file.
_ONE_PROCESS = """
import contextlib, io, json, sys
from everycalc.cli import main
for path in sys.argv[1:]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["solve", path, "--json"])
    print(json.dumps([path, code, out.getvalue()]))
"""


def _solve_in_one_process(files, env) -> dict[str, dict]:
    """``solve --json`` of every file, one after the other in one process: name -> the JSON."""
    proc = subprocess.run([sys.executable, "-c", _ONE_PROCESS, *map(str, files)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=480)
    assert proc.returncode == 0, proc.stderr
    out = {}
    for line in proc.stdout.splitlines():
        path, code, stdout = json.loads(line)
        assert code == 0, (path, proc.stderr)
        out[Path(path).name] = json.loads(stdout)
    assert list(out) == [f.name for f in files], proc.stdout
    return out


def _slow_compiler(folder: Path) -> str:
    script = folder / "slow-cc"
    script.write_text(f"#!/bin/sh\nsleep {COMPILER_DELAY}\nexec gcc \"$@\"\n")
    script.chmod(0o755)
    return str(script)


@pytest.fixture(scope="module")
def quiet(files, tmp_path_factory) -> dict[str, dict]:
    """The figures of a quiet machine, with the compiled loops in the cache (built by a first
    process, whose figures, the builds inside it, are the same), each pass one process; built
    at the shipped optimisation levels, where the tests below build at the suite's -O0: the
    level changes no figure either."""
    cache = tmp_path_factory.mktemp("cache_quiet")
    env = _env(cache, shipped=True)
    building, built = _solve_in_one_process(files, env), _solve_in_one_process(files, env)
    assert building == built
    return built


def test_quiet_run_reaches_the_arms_target(quiet):
    """The reference itself: the arm gets there, at the issue's independent figure."""
    arm = quiet["arm.toml"]["transient"]
    assert arm["reached"] and arm["time_to_target"] == pytest.approx(ARM_TIME, abs=5e-6)
    assert arm["peak_current"] == pytest.approx(40, rel=1e-9)  # the 40 A limit holds


def test_slow_compiler_and_empty_cache_change_nothing(files, quiet, tmp_path):
    """gcc taking 5 s in the run that first needs the compiled loop: every figure as quiet."""
    slow = _solve_all(files, _env(tmp_path / "empty_cache", _slow_compiler(tmp_path)))
    assert list((tmp_path / "empty_cache").glob("*.so")), "the slow compiler built nothing: the test tests nothing"
    for name in quiet:
        assert slow[name] == quiet[name], name


def test_saturated_cpu_changes_nothing(files, quiet, tmp_path):
    """BUSY processes spinning all the while, and an empty cache (gcc runs under the load
    too): every figure as quiet."""
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(BUSY)]
    try:
        loaded = _solve_all(files, _env(tmp_path / "empty_cache"))
    finally:
        for proc in busy:
            proc.kill()
        for proc in busy:
            proc.wait()
    for name in quiet:
        assert loaded[name] == quiet[name], name


class _SlowClock:
    """time.monotonic for a machine on which every integrator call seems to take ``tick`` s."""

    def __init__(self, tick: float):
        self.now, self.tick = 0.0, tick

    def monotonic(self) -> float:
        self.now += self.tick / 2  # read twice a call: before and after
        return self.now


def _arm_simulator(tmp_path) -> Simulator:
    path = tmp_path / "arm.toml"
    path.write_text(ARM)
    return Simulator(load(path), compiled=False)  # IDAS, where the budget is spent


def test_wall_time_never_changes_the_answer(tmp_path, monkeypatch):
    """In process: with a clock on which each integrator call takes 2 s (a run of a few
    dozen calls then takes far more than the old 4 s), the result is the quiet one, to
    the last bit."""
    sim = _arm_simulator(tmp_path)
    reference = sim.run().as_dict()
    clock = _SlowClock(2.0)
    monkeypatch.setattr(integrators, "time", clock)
    slow = sim.run().as_dict()
    assert clock.now > 4.0, "the clock never ran: the test tests nothing"
    assert slow == reference and slow["reached"]


def test_machine_time_limit_is_an_error_not_a_result(tmp_path, monkeypatch, capsys):
    """Past the machine's time limit: an exception from the API; from the command line one
    line and exit code 1, nothing on stdout (never reached: false with figures)."""
    sim = _arm_simulator(tmp_path)
    monkeypatch.setattr(integrators, "MACHINE_SECONDS", 1.0)
    monkeypatch.setattr(integrators, "time", _SlowClock(2.0))
    with pytest.raises(MachineTimeLimit, match="machine's time limit"):
        sim.run()
    monkeypatch.setenv("EVERYCALC_NATIVE", "0")
    assert main(["solve", str(tmp_path / "arm.toml"), "--json"]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("everycalc: error: the machine's time limit (1 s")


def test_out_of_work_reports_no_peaks_it_did_not_reach(tmp_path, monkeypatch, capsys):
    """A budget of no integrator calls: the run stops at rest, as the issue's did, with its
    reason and the speed it got to (none), but no peaks or lowest bus (the issue's read
    30.4 A and 12.04 V, the figures at rest); the table prints '-'."""
    sim = _arm_simulator(tmp_path)
    monkeypatch.setattr(integrators, "MAX_CALLS", 0)
    result = sim.run()
    assert not result.reached and result.time_to_target is None
    assert result.reason.startswith("not reached within 0 s of simulated time; the work budget (0 integrator calls)")
    assert result.peak_current is None and result.peak_supply_current is None and result.min_bus_voltage is None
    assert result.final_speed == 0.0
    monkeypatch.setenv("EVERYCALC_NATIVE", "0")
    assert main(["solve", str(tmp_path / "arm.toml")]) == 0
    lines = [line.strip() for line in capsys.readouterr().out.splitlines()]
    for row in ("peak current per motor", "peak supply current (battery)", "minimum bus voltage"):
        shown = [line[len(row):].strip() for line in lines if line.startswith(row)]
        assert shown == ["-"], (row, lines)


def test_step_budget_counts_steps(tmp_path, monkeypatch):
    """The step budget, on the arm sent 100 turns round: 1000 steps stop it short, the same
    twice over, with no peaks; the full budget takes it there."""
    path = tmp_path / "spin.toml"
    path.write_text(ARM.replace('angle = "90 deg"', 'angle = "36000 deg"'))
    sim = Simulator(load(path), compiled=False)
    full = sim.run()
    monkeypatch.setattr(integrators, "MAX_STEPS", 1000)
    short, again = sim.run(), sim.run()
    assert "the work budget (1,000 integrator steps) ran out" in short.reason
    assert short.as_dict() == again.as_dict()
    assert not short.reached and short.peak_current is None and short.min_bus_voltage is None
    assert full.reached and full.traces["time"][-1] > short.traces["time"][-1]


def test_compiler_past_its_limit_is_an_error_not_another_engine(tmp_path, monkeypatch, capsys):
    """A compiler that does not finish within its limit: one line, exit 1 (not a quiet fall
    back to IDAS, whose figures differ from the compiled loop's in the last digits)."""
    script = tmp_path / "stuck-cc"
    script.write_text("#!/bin/sh\nsleep 3\nexec gcc \"$@\"\n")
    script.chmod(0o755)
    monkeypatch.setattr(compiled, "COMPILER_SECONDS", 0.5)
    monkeypatch.setenv("CC", str(script))
    monkeypatch.setenv("EVERYCALC_CACHE", str(tmp_path / "empty_cache"))
    monkeypatch.setenv("EVERYCALC_NATIVE", "1")
    assert main(["solve", str(MODELS / "case_b_elevator.toml"), "--json"]) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("everycalc: error: the machine's time limit (0.5 s of compiling")
