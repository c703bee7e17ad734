import math
import os
import shutil
import sys
import tempfile
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"

# Conversion constants written out here, independent of everycalc.units.
INCH, FOOT, POUND = 0.0254, 0.3048, 0.45359237
LBF = POUND * 9.80665
RPM = 2 * math.pi / 60


def bundled_models() -> list[Path]:
    """Every bundled mechanism file, models/robot.toml's several targets included."""
    return sorted(MODELS.glob("*.toml"))


def one_target_models() -> list[Path]:
    """The bundled mechanism files with one target, which every study and the FMU checks run
    over; models/robot.toml has several ([targets.NAME]): tests/integration/test_several_targets.py."""
    return sorted(p for p in MODELS.glob("*.toml") if "targets" not in tomllib.loads(p.read_text()))

# Issue 14's arm, a user's correct file: 2 NEOs, 60:1, 4 kg at 0.4 m, from -90 deg (hanging)
# through 90 deg of travel (to horizontal), 40 A, 12.5 V through 0.015 ohm.
ISSUE_ARM = """name = "issue 14 arm"
kind = "rotary"
[motor]
name = "NEO"
count = 2
[gearbox]
ratio = 60
[battery]
voltage = "12.5 V"
resistance = "0.015 ohm"
[controller]
stator_current_limit = "40 A"
[arm]
mass = "4 kg"
cg_distance = "0.4 m"
start_angle = "-90 deg"
[target]
angle = "90 deg"
"""


@pytest.fixture
def write_toml(tmp_path):
    """Write a mechanism file from text and return its path."""
    def write(text: str, name: str = "mech.toml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path
    return write


PATHS = ("compiled", "idas")


def compiler_found() -> bool:
    """Whether the compiled loop can be built here (simulate/compiled/build.py looks for $CC or gcc)."""
    return shutil.which(os.environ.get("CC", "gcc")) is not None


# The suite's C at -O0, set in pytest_configure (before the workers start: they inherit the
# environment, as do the command lines the tests run), not on import: the benchmarks import
# the tests' hand models, and time the C as shipped.  The suite builds the compiled loop ~95
# times and ~50 FMUs, each a new mechanism: at the shipped levels (compiled/build.py RUN_LEVEL
# -O1, STUDIES_LEVEL -O2, the FMU's -O2) gcc was ~200 s of its ~530 s of CPU, at -O0 ~85 s.  No
# level changes a number (IEEE operations in the written order at every level: no fast-math, no
# FMA on baseline x86-64; every bundled model's solve, sweep and sensitivity --json checked
# byte-identical at -O0), and test_machine_independence's quiet references are built at the
# shipped levels, so the suite holds them to the -O0 builds' figures.  EVERYCALC_CFLAGS follows
# the shipped level (build.flags), so the last -O wins; a caller's own (tools/sanitize.py) stands.
SUITE_CFLAGS = "-O0"


def _suite_environment() -> None:
    os.environ.setdefault("EVERYCALC_CFLAGS", SUITE_CFLAGS)
    # Where the environment says PYTHONDONTWRITEBYTECODE (this machine's does), each of the
    # suite's ~300 Python processes (workers, command lines, examples) compiles the package from
    # source again (~0.15 s each) and each worker rewrites every test module's asserts (~6 s):
    # the suite keeps its bytecode in one folder outside the checkout instead, shared by its
    # processes and later runs.
    if sys.dont_write_bytecode or os.environ.get("PYTHONDONTWRITEBYTECODE"):
        folder = str(Path(tempfile.gettempdir()) / f"everycalc-suite-pycache-{getattr(os, 'getuid', lambda: 0)()}")
        os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
        os.environ["PYTHONPYCACHEPREFIX"] = folder
        sys.dont_write_bytecode, sys.pycache_prefix = False, folder


def pytest_configure(config):
    _suite_environment()
    config.addinivalue_line("markers", "engine_free: the test runs no transient, so both_paths runs it once")


def pytest_generate_tests(metafunc):
    """A test that uses both_paths runs twice, once a path, unless it is marked engine_free
    (a steady state, or a test that compares the two engines itself): its figures do not
    depend on EVERYCALC_NATIVE, and running it twice would only claim a coverage it lacks."""
    if "both_paths" in metafunc.fixturenames and not metafunc.definition.get_closest_marker("engine_free"):
        metafunc.parametrize("both_paths", PATHS, indirect=True, scope="module")


@pytest.fixture(scope="module")
def both_paths(request):
    """Run the test through the compiled loop (simulate/compiled/loop.py, the default for ordinary
    runs) and through IDAS alone (EVERYCALC_NATIVE=0), each against the same closed forms
    and references.  Module-scoped, so module-scoped fixtures (the seed cases' solves) are
    built under each path too, not once before it is set.  Where no C compiler is found
    the compiled half is skipped, and says so: run there, it would only repeat IDAS."""
    path = getattr(request, "param", None)
    if path is None:  # engine_free: nothing to set
        yield None
        return
    if path == "compiled" and not compiler_found():
        pytest.skip("no C compiler on PATH ($CC or gcc): the compiled loop's half cannot run here")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EVERYCALC_NATIVE", "1" if path == "compiled" else "0")
        yield path


# The modules that take longest (measured: each test's duration on 2 cores, summed a module; the
# "fmu" group of SHARED_FMUS, led by test_fmu_cosim, the longest of all), started first so that no
# long one starts last while the other worker idles; every module keeps its own order.
LONGEST_FIRST = ["test_fmu_cosim.py", "test_machine_independence.py", "test_supply_and_smart_limits.py",
                 "test_limits_and_failures.py", "test_invariants.py", "test_several_hybrid.py", "test_several_targets.py",
                 "test_friction_files.py", "test_plots.py", "test_supply_lower_limit.py", "test_graph_files.py",
                 "test_two_bodies.py", "test_fmu_brownout.py", "test_inspect_views.py", "test_extreme_physics.py",
                 "test_fmu_several_inputs.py", "test_brownout.py", "test_fmu_events.py"]


SHARED_FMUS = {"test_fmu_cosim", "test_fmu_export", "test_fmu_names_and_checks", "test_fmu_state"}


def pytest_itemcollected(item):
    """Each module on one worker (pyproject: --dist loadgroup), so that its module-scoped
    fixtures (the seed cases' solves, the scipy references, the exported FMUs) are computed
    once, not once on each worker that runs one of its tests; the modules that export the
    bundled FMUs together (SHARED_FMUS), since fmu_helpers.exported keeps one export of each
    FMU per process.  A module's own xdist_group mark stands."""
    if item.get_closest_marker("xdist_group") is None:
        name = item.path.stem
        item.add_marker(pytest.mark.xdist_group("fmu" if name in SHARED_FMUS else name))


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(items):
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each module's order kept
