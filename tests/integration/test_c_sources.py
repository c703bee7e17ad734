"""Every C file the package compiles, compiled on its own: each .c and .h of the FMU's generic
sources (fmu/src) and of the compiled loop (simulate/compiled), with only the per-model files
they are documented to read beside them (the FMU's config.h and model_functions.h, written
for a bundled model by everycalc/fmu/codegen.py; the FMI headers fmpy ships), and the compiled
loop's generated unit of that model, with warnings as errors.  A file that needs to be cut or
pasted into another to compile fails here."""
import re
import shutil
import subprocess
from pathlib import Path

import pytest

import everycalc
from everycalc.fmu import codegen
from everycalc.fmu.interface import describe
from everycalc.simulate import Evaluator
from everycalc.simulate.compiled import loop
from everycalc.simulate.extremes import search
from tests.conftest import MODELS

ROOT = Path(__file__).resolve().parents[2]
FMU_SRC = ROOT / "fmu" / "src"
LOOP_SRC = ROOT / "everycalc" / "simulate" / "compiled"
FLAGS = ["-fsyntax-only", "-std=c11", "-Wall", "-Wextra", "-Werror", "-pedantic-errors"]
GCC = shutil.which("gcc")
pytestmark = pytest.mark.skipif(GCC is None, reason="no gcc on PATH: the C sources cannot be compiled here")


@pytest.fixture(scope="module")
def per_model(tmp_path_factory) -> Path:
    """config.h and model_functions.{c,h} of the Kraken elevator (a current limit, a battery
    resistance), as an FMU export writes them."""
    folder = tmp_path_factory.mktemp("per_model")
    iface = describe(everycalc.load(MODELS / "elevator_kraken.toml"))
    (folder / "config.h").write_text(codegen.config_header(iface, "kraken", "{token}"))
    codegen.write_generated(iface, folder)
    return folder


def fmi_headers() -> Path:
    fmpy = pytest.importorskip("fmpy")
    return Path(fmpy.__file__).parent / "c-code"


def syntax(path: Path, *include: Path, language: str = "c") -> subprocess.CompletedProcess:
    cmd = [GCC, *FLAGS, *(f"-I{d}" for d in include), "-x", language, str(path)]
    return subprocess.run(cmd, capture_output=True, text=True)


def test_the_sources_are_all_here():
    # The lists below are the folders' files: a new one is compiled too, or this says so.
    assert {p.name for p in FMU_SRC.glob("*.[ch]")} >= {"dopri5.h", "solver.c", "model.c"}
    assert {p.name for p in LOOP_SRC.glob("*.[ch]")} == {"loop.c", "loop.h", "loop_work.h", "peaks.c", "sweep.c",
                                                         "hybrid_loop.c", "hybrid_switch.h", "hybrid_guess.h",
                                                         "hybrid_locate.h"}


@pytest.mark.parametrize("name", sorted(p.name for p in FMU_SRC.glob("*.[ch]")))
def test_each_fmu_source_compiles_on_its_own(name, per_model):
    done = syntax(FMU_SRC / name, per_model, fmi_headers(), FMU_SRC)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("name", sorted(p.name for p in LOOP_SRC.glob("*.[ch]")))
def test_each_compiled_loop_source_compiles_on_its_own(name):
    # loop.c reads the shared Dormand-Prince header from the FMU's sources, nothing per model;
    # sweep.c includes loop.c, and so do hybrid_loop.c (with the FMU's automata.h), hybrid_switch.h,
    # hybrid_guess.h and hybrid_locate.h; peaks.c, the search for the peaks, its work header (loop_work.h) only.
    done = syntax(LOOP_SRC / name, LOOP_SRC, FMU_SRC)
    assert done.returncode == 0, done.stderr


def _compile_generated_unit(tmp_path, edit=lambda src: src, studies=False):
    """gcc -fsyntax-only on the Kraken elevator's generated unit, the run's or the studies'
    (after ``edit``).  CasADi's own code is not pedantic C (unused parameters): the unit
    without -Werror's extras."""
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    sim = everycalc.Simulator(mech)
    runs = loop.NativeRuns(mech, sim.ev, sim.integrators.figure_parts, build=False)
    unit = tmp_path / "model.c"
    unit.write_text(edit(runs._source(studies)))
    cmd = [GCC, "-fsyntax-only", "-std=c11", "-Werror=implicit-function-declaration", f"-I{LOOP_SRC}", f"-I{FMU_SRC}",
           str(unit)]
    return subprocess.run(cmd, capture_output=True, text=True)


@pytest.mark.parametrize("studies", [False, True], ids=["run", "studies"])
def test_the_loops_generated_unit_compiles_on_its_own(tmp_path, studies):
    done = _compile_generated_unit(tmp_path, studies=studies)
    assert done.returncode == 0, done.stderr


def test_a_wrong_figure_count_is_refused_by_the_compiler(tmp_path):
    # The figure rows are asserted statically: a unit whose slopes have another count fails to build.
    done = _compile_generated_unit(tmp_path, lambda src: src.replace("_Static_assert(3 == EC_FIGURES",
                                                                     "_Static_assert(4 == EC_FIGURES"))
    assert done.returncode != 0 and "the figures searched" in done.stderr


def test_the_constants_the_c_shares_with_python_are_defined_once(per_model):
    # The peak search's and the continuation's constants live in Python; the C gets them written
    # (the loop's EcSettings, the FMU's config.h), never #defined again in a source.
    shared = ("SEARCH", "RETRIES", "SAME_ROOT", "HIDDEN", "CONVERGED", "JUMP", "ROUNDS", "ABSTOL_FRACTION",
              "NO_LIMIT_FACTOR")
    for path in [*FMU_SRC.glob("*.[ch]"), *LOOP_SRC.glob("*.[ch]")]:
        defined = re.findall(r"^\s*#\s*define\s+(\w+)", path.read_text(), flags=re.M)
        assert not set(defined) & set(shared), path.name
    # ... and assigned in one Python module each (ABSTOL_FRACTION was in two, idas/ and compiled/);
    # ROUNDS aside, a name three modules give their own counts (loop.py's is the C's)
    assigned = {name: [p.relative_to(ROOT).as_posix() for p in sorted((ROOT / "everycalc").rglob("*.py"))
                       if re.search(rf"^{name}\s*=", p.read_text(), flags=re.M)] for name in shared if name != "ROUNDS"}
    assert all(len(where) == 1 for where in assigned.values()), assigned
    mech = everycalc.load(MODELS / "elevator_kraken.toml")
    factor = float(Evaluator(mech).continuations[1][mech.dae.p_names.index("controller.current_limit")])
    assert factor == 1e3   # the "the limit x1000"
    assert f"#define NO_LIMIT_FACTOR {factor!r}" in (per_model / "config.h").read_text()
    sim = everycalc.Simulator(mech)
    runs = loop.NativeRuns(mech, sim.ev, sim.integrators.figure_parts, build=False)
    unit, run_unit = runs._source(studies=True), runs._source()
    settings = (f"{{{loop.ROUNDS}, {search.CONVERGED!r}, {loop.JUMP!r}, {loop.ABSTOL_FRACTION!r}, {search.SEARCH}, "
                f"{search.RETRIES}, {search.SAME_ROOT!r}, {search.HIDDEN!r}}}")
    assert unit.count(settings) == 2   # the run's EcModel and the sensitivities'
    assert run_unit.count(settings) == 1   # the run's library: the run's alone
    rows = ", ".join(str(Evaluator.OUTPUTS.index(name)) for name in search.FIGURES)
    assert unit.count(f"{{{rows}}}") == 2 and run_unit.count(f"{{{rows}}}") == 1
