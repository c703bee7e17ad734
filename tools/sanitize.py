"""The C that EveryCalc compiles, run under AddressSanitizer and UndefinedBehaviorSanitizer.

Builds, with ``-fsanitize=address,undefined -fno-sanitize-recover=all``, the compiled loop
(simulate/compiled/loop.py: the run, its sensitivities and the peak search) and an FMU (FMI 2 and 3,
Model Exchange and Co-Simulation) of every bundled model and of a few variants, runs each,
and says "clean" only if no sanitizer fired and each check below held:

- every bundled model's solve through the compiled loop (``Simulator.compiled_last``; a model
  the loop declines says so, and is still run through its sensitivities where they apply);
- ``everycalc.sensitivities`` of each (the sensitivity loop);
- a sweep of each over 24 gear ratios through the compiled sweep (compiled/sweep.c), some
  points of which it vouches for;
- each FMU simulated by fmpy through both interfaces to its default stop time;
- a drivetrain that browns out mid-run, with [brownout] (coasting and braking, and one that
  browns out at every re-enable from rest): its runs through the compiled hybrid loop
  (compiled/hybrid_loop.c, fmu/src/automata.h), and its FMU through both interfaces, whose
  events come from the same C.

The libraries are built into a cache of their own (the flags are part of the cache key
anyway), and the Python process runs with the sanitizers' runtime preloaded, as a
sanitized shared library loaded into an unsanitized interpreter needs.  CasADi opens its
plugins with RTLD_DEEPBIND, which AddressSanitizer refuses (google/sanitizers#611), so a
four-line shim preloaded before it drops that flag from dlopen.  Leak detection is off:
CPython's own allocations at exit are not ours.

Run:  python tools/sanitize.py      (needs gcc with libasan and libubsan; about a minute)
Exit status 0 when clean, 1 when a sanitizer or a check failed, 2 when it cannot run here.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLAGS = "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g"
# Variants the bundled files do not show: the limit letting go late, a steep arm, sag with a fold.
VARIANTS = [("elevator_kraken", {"gearbox.ratio": 20.0, "battery.resistance": 0.03}),
            ("elevator_kraken", {"controller.current_limit": 40.0}),
            ("arm_neo", {"gearbox.ratio": 100.0}), ("case_b_elevator", {"gearbox.ratio": 60.0})]
# A drivetrain that browns out 97 ms in (tests/integration/test_brownout.py's), for the events.
BROWNOUT = {
    "name": "drivetrain that browns out", "kind": "linear",
    "motor": {"free_speed": "5330 rpm", "stall_torque": "2.41 N*m", "stall_current": "131 A",
              "free_current": "2.7 A", "count": 4},
    "gearbox": {"ratio": 10.71, "efficiency": 0.95}, "drive": {"diameter": "6 in"}, "load": {"mass": "60 kg"},
    "battery": {"resistance": "0.04 ohm"}, "controller": {"stator_current_limit": "40 A"},
    "target": {"distance": "0.5 m"}, "brownout": {"neutral": "coast"},
}



def _one_target_models():
    """The bundled files with one target (models/robot.toml has several: IDAS runs it, and
    its FMU is issue 16's own step)."""
    import tomllib
    return sorted(p for p in (ROOT / "models").glob("*.toml") if "targets" not in tomllib.loads(p.read_text()))

def runtime() -> str | None:
    """The path of gcc's libasan, to preload; None if gcc has none."""
    try:
        out = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True,
                             check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return out if os.path.isabs(out) and os.path.exists(out) else None


SHIM = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
void* dlopen(const char* file, int flags) {
    static void* (*real)(const char*, int) = 0;
    if (!real) real = (void* (*)(const char*, int))dlsym(RTLD_NEXT, "dlopen");
    return real(file, flags & ~RTLD_DEEPBIND);
}
"""


def shim(folder: Path) -> Path:
    """dlopen without RTLD_DEEPBIND, built in ``folder``."""
    (folder / "shim.c").write_text(SHIM)
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", str(folder / "shim.c"), "-o", str(folder / "shim.so"), "-ldl"],
                   check=True)
    return folder / "shim.so"


def child() -> int:
    """Inside the sanitized process: every run and export, with a line for each."""
    sys.path.insert(0, str(ROOT))
    import fmpy
    import numpy as np

    import everycalc
    from everycalc.cli.common import native_stderr_quiet

    failures = 0
    runs = [(p.stem, {}) for p in _one_target_models()] + VARIANTS
    for name, overrides in runs:
        mech = everycalc.load(ROOT / "models" / f"{name}.toml")
        sim = everycalc.Simulator(mech, compiled=True)
        with native_stderr_quiet():
            result = sim.run(mech.dae.parameters(**overrides))
            sens = everycalc.sensitivities(mech, **overrides)
        label = f"{name} {overrides or ''}".strip()
        engine = "compiled loop" if sim.compiled_last else "IDAS (the loop declined)"
        ok = result.reached and sens.time_to_target is not None
        failures += not ok
        print(f"  {'ok ' if ok else 'BAD'} {label}: {engine}, time {result.time_to_target}, "
              f"{len(sens.d_time_to_target or {})} sensitivities", flush=True)
    from everycalc.simulate.batch.runs import BatchRuns
    for path in _one_target_models():  # a sweep follows one target (robot.toml has several)
        mech = everycalc.load(path)
        P = np.repeat(mech.dae.parameters()[:, None], 24, axis=1)
        i = mech.dae.p_names.index("gearbox.ratio")
        P[i] = P[i] * np.geomspace(0.3, 3.0, 24)
        with native_stderr_quiet():
            batch = BatchRuns(everycalc.Simulator(mech, compiled=True))(P)
        ok = batch.fast.any() and np.all(np.isfinite(batch.time_to_target[batch.fast]))
        failures += not ok
        print(f"  {'ok ' if ok else 'BAD'} {path.stem}: compiled sweep, {int(batch.fast.sum())} of 24 vouched", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for path in _one_target_models():
            mech = everycalc.load(path)
            for version in (2, 3):
                fmu = everycalc.export_fmu(mech, Path(tmp) / f"{path.stem}_{version}.fmu", fmi_version=version)
                for kind in ("ModelExchange", "CoSimulation"):
                    out = fmpy.simulate_fmu(str(fmu), fmi_type=kind, output_interval=1e-3)
                    ok = len(out) > 1 and all(np.all(np.isfinite(out[n])) for n in out.dtype.names)
                    failures += not ok
                    print(f"  {'ok ' if ok else 'BAD'} {path.stem}: FMI {version} {kind}, {len(out)} samples",
                          flush=True)
    failures += _brownouts()
    return 1 if failures else 0


def _brownouts() -> int:
    """The brownout drivetrain's runs through the compiled hybrid loop and its FMU: failures."""
    import fmpy
    import numpy as np

    import everycalc
    from everycalc.mechanism import Mechanism
    failures = 0
    stuck = BROWNOUT | {"controller": {}, "battery": {"resistance": "0.03 ohm"}}
    for label, spec in (("coast", BROWNOUT), ("brake", BROWNOUT | {"brownout": {"neutral": "brake"}}),
                        ("stuck at rest", stuck)):
        sim = everycalc.Simulator(Mechanism.from_dict(spec), compiled=True)
        result = sim.run()
        ok = sim.compiled_last and (result.reached if label != "stuck at rest" else "no progress" in result.reason)
        failures += not ok
        print(f"  {'ok ' if ok else 'BAD'} brownout {label}: {'compiled loop' if sim.compiled_last else 'IDAS'}, "
              f"time {result.time_to_target}, {len(result.brownouts)} brownouts", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        mech = Mechanism.from_dict(BROWNOUT)
        for version in (2, 3):
            fmu = everycalc.export_fmu(mech, Path(tmp) / f"brownout_{version}.fmu", fmi_version=version)
            for kind in ("ModelExchange", "CoSimulation"):
                out = fmpy.simulate_fmu(str(fmu), fmi_type=kind, output_interval=1e-3,
                                        output=["position", "bus_voltage", "controller.enabled"])
                switches = int(np.count_nonzero(np.diff(out["controller.enabled"])))
                ok = len(out) > 1 and switches > 0 and all(np.all(np.isfinite(out[n])) for n in out.dtype.names)
                failures += not ok
                print(f"  {'ok ' if ok else 'BAD'} brownout: FMI {version} {kind}, {len(out)} samples, "
                      f"{switches} switches seen", flush=True)
    return failures


def main() -> int:
    if os.environ.get("EVERYCALC_SANITIZE_CHILD"):
        return child()
    lib = runtime()
    if lib is None:
        print("sanitize: gcc with libasan is needed (apt-get install gcc); nothing was run", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as cache:
        preload = f"{shim(Path(cache))} {lib}"  # the shim first: its dlopen calls the sanitizer's
        env = {**os.environ, "EVERYCALC_SANITIZE_CHILD": "1", "EVERYCALC_CFLAGS": FLAGS, "EVERYCALC_CACHE": cache,
               "CC": "gcc", "LD_PRELOAD": preload,
               "ASAN_OPTIONS": "detect_leaks=0:verify_asan_link_order=0:exitcode=1",
               "UBSAN_OPTIONS": "print_stacktrace=1:exitcode=1"}
        print(f"building with {FLAGS}, runtime {lib}", flush=True)
        run = subprocess.run([sys.executable, __file__], env=env, stderr=subprocess.PIPE, text=True)
    fired = [line for line in run.stderr.splitlines() if "Sanitizer" in line or "runtime error:" in line]
    if run.returncode or fired:
        sys.stderr.write(run.stderr[-20000:])
        print(f"NOT clean: exit {run.returncode}, {len(fired)} sanitizer lines")
        return 1
    print("clean: no sanitizer report, every check held")
    return 0


if __name__ == "__main__":
    sys.exit(main())
