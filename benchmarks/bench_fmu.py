"""FMU benchmark: export time, and Co-Simulation steps through fmpy.

Measures, for the Kraken elevator (models/elevator_kraken.toml: current limit and
battery sag, so every step solves the algebraic loop):
  1. the median time of ``everycalc.export_fmu`` (code generation, compilation,
     zip, fmpy validation), against the compiler's own floor in the same run
     (gcc building an empty shared library); the goal is under 5 s;
  2. the median time of 10,000 Co-Simulation steps of 1 ms with the five outputs
     read after each one, through fmpy's FMU3Slave (the duty set before each step,
     as a controller would), against the fmpy floor (the same 10,000 output reads
     alone) and against the same loop on the Python side (IDAS between samples,
     timed over 1,000 steps and scaled); the goal is under 1 s.

Run:  python benchmarks/bench_fmu.py   (from any folder)

Machines are shared and noisy: the medians and the ratios are what count.  The
script prints figures only; it asserts nothing.
"""
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import everycalc  # noqa: E402
from everycalc.fmu.idas_loop import IdasLoop  # noqa: E402

MODEL = ROOT / "models" / "elevator_kraken.toml"
ROUNDS = 5
STEPS = 10_000


def median_time(fn, rounds=ROUNDS) -> float:
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_export(mech, folder: Path) -> None:
    fmu = median_time(lambda: everycalc.export_fmu(mech, folder / "elevator.fmu"))
    empty = folder / "empty.c"
    empty.write_text("int everycalc_nothing(void) { return 0; }\n")
    cc = shutil.which("cc") or "gcc"
    floor = median_time(lambda: subprocess.run([cc, "-shared", "-fPIC", "-O2", str(empty), "-o",
                                                str(folder / "empty.so")], check=True))
    print(f"export (generate, compile, zip, validate)  {fmu:8.3f} s   goal < 5 s")
    print(f"  compiler floor (empty library)          {floor:8.3f} s   export / floor {fmu / floor:.1f}x")


def bench_steps(path: Path, mech) -> None:
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    md, folder = read_model_description(str(path)), extract(str(path))
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    duty = next(v.valueReference for v in md.modelVariables if v.name == "duty_cycle")
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()

    def run():
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t = 0.0
        for k in range(STEPS):
            fmu.setFloat64([duty], [1.0 if k < STEPS // 2 else 0.5])
            fmu.doStep(t, 1e-3)
            t = (k + 1) * 1e-3
            fmu.getFloat64(outputs)
        fmu.reset()

    def reads_only():
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for _ in range(STEPS):
            fmu.getFloat64(outputs)
        fmu.reset()

    try:
        steps, floor = median_time(run), median_time(reads_only)
    finally:
        fmu.fmi3FreeInstance(fmu.component)
        fmu.freeLibrary()
        shutil.rmtree(folder, ignore_errors=True)
    loop = IdasLoop(mech)
    idas = median_time(lambda: loop.run(lambda t, y: 1.0, 1000.0, 1.0), rounds=3) * STEPS / 1000
    print(f"{STEPS} CS steps of 1 ms, outputs read each  {steps:8.3f} s   goal < 1 s")
    print(f"  fmpy floor (the output reads alone)     {floor:8.3f} s   steps / floor {steps / floor:.1f}x")
    print(f"  same loop, IDAS on the Python side      {idas:8.3f} s   IDAS / FMU {idas / steps:.1f}x")


def main() -> None:
    mech = everycalc.load(MODEL)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        bench_export(mech, folder)
        bench_steps(folder / "elevator.fmu", mech)


if __name__ == "__main__":
    main()
