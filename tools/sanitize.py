"""The C that EveryCalc compiles, run under AddressSanitizer and UndefinedBehaviorSanitizer.

Builds, with ``-fsanitize=address,undefined -fno-sanitize-recover=all``, every library the
package compiles and runs it, one *item* at a time, each in a process of its own (a finding
ends its process, and the items after it still run), and prints a line per item as it
finishes: "clean" only if no sanitizer fired and each check below held.  The items, in order:

- each bundled single-target model (models/*.toml): its solve through the compiled loop
  (simulate/compiled/loop.c, ``Simulator.compiled_last``; a model the loop declines says so)
  and ``everycalc.sensitivities`` (the sensitivity loop), then its FMU (FMI 3 and 2, each
  simulated by fmpy through Model Exchange and Co-Simulation to its default stop time), then a
  sweep over 24 gear ratios through the compiled sweep (compiled/sweep.c), some points of which
  it vouches for;
- models/robot.toml (two targets on one battery): its solve, which is IDAS's (the compiled loop
  and the sweep follow one target; no C of ours runs), and its FMU, FMI 3 and 2, both interfaces;
- mechanisms with each kind of automaton (everycalc/hybrid.py), through the compiled hybrid
  loop (compiled/hybrid_loop.c over fmu/src/automata.h) and through their FMU (fmu/src/events.c,
  the same automata.h; FMI 3 and 2, both interfaces), whose mode variables must switch:
  a drivetrain with [brownout] (coasting, braking, and one that browns out at every re-enable
  from rest: no progress), test_fmu_events.py's drivetrain with all three (a CTRE lower supply
  limit, [brownout], a slip latch with a massless drive), test_supply_lower_limit.py's elevator
  (the lower limit alone), and test_slip_latch.py's drive with and without rotor inertia
  (the latch between two bodies, and against a massless drive side);
- models/robot.toml with all three automata (robot_modes: [brownout], CTRE's lower supply limit on
  the elevator, a slip latch on the drive), its two targets through the compiled hybrid loop's run
  of several targets (simulate/several_compiled.py): at the file's values (the lower limit and the
  latch switch), and on 0.028 ohm with the supply limits out of reach (it browns out);
- a few variants of the bundled files through the compiled loop (the limit letting go late, a
  steep arm, sag with a fold).

The libraries are built into a cache of their own (empty unless ``--cache`` names one: the flags
are part of the cache key anyway), and each process runs with the sanitizers' runtime preloaded,
as a sanitized shared library loaded into an unsanitized interpreter needs.  CasADi opens its
plugins with RTLD_DEEPBIND, which AddressSanitizer refuses (google/sanitizers#611), so a
four-line shim preloaded before it drops that flag from dlopen.  AddressSanitizer's reports
go to a file an item (``log_path``), UBSan's to the item's stderr; both are read, and an item
whose process a sanitizer ended is not clean even without its report (nothing here silences
file descriptor 2, as the command line does).  Leak detection is off: CPython's own
allocations at exit are not ours.  A sanitized
build is slow (a hybrid unit takes minutes on a loaded machine), so the engine's compile limit
(machine_time.COMPILER_SECONDS) is raised to COMPILE_SECONDS in these processes only.

Run:  python tools/sanitize.py [--jobs N] [--cache DIR] [--only WORD ...] [--list]
      (needs gcc with libasan and libubsan.  Slow: on a loaded 2-core machine, from an empty
      cache, the 46 items took 59 minutes between them and 31 with --jobs 2 (110 and 35 under
      heavier load); an item that builds a sanitized unit with automata takes 2-14 minutes, and
      a library built once serves every later item)
Exit status 0 when clean, 1 when a sanitizer or a check failed, 2 when it cannot run here.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FLAGS = "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g"
COMPILE_SECONDS = 3600.0    # s for gcc to build one sanitized library (the engine's own limit is 300)
ITEM_SECONDS = 3 * 3600.0   # s for one item's process, its builds included
# Variants the bundled files do not show: the limit letting go late, a steep arm, sag with a fold.
VARIANTS = [("elevator_kraken", {"gearbox.ratio": 20.0, "battery.resistance": 0.03}),
            ("elevator_kraken", {"controller.current_limit": 40.0}),
            ("arm_neo", {"gearbox.ratio": 100.0}), ("case_b_elevator", {"gearbox.ratio": 60.0})]
CIM = {"free_speed": "5330 rpm", "stall_torque": "2.41 N*m", "stall_current": "131 A", "free_current": "2.7 A"}
# A drivetrain that browns out 97 ms in (tests/integration/test_brownout.py's).
BROWNOUT = {
    "name": "drivetrain that browns out", "kind": "linear", "motor": CIM | {"count": 4},
    "gearbox": {"ratio": 10.71, "efficiency": 0.95}, "drive": {"diameter": "6 in"}, "load": {"mass": "60 kg"},
    "battery": {"resistance": "0.04 ohm"}, "controller": {"stator_current_limit": "40 A"},
    "target": {"distance": "0.5 m"}, "brownout": {"neutral": "coast"},
}
# Case A's drive with wheels that slip (tests/integration/test_slip_latch.py's): mu_s 1.1, mu_k 0.9.
SLIP = {
    "name": "drivetrain whose wheels slip", "kind": "linear", "motor": CIM | {"count": 2},
    "gearbox": {"ratio": 13.97, "efficiency": 0.9}, "drive": {"diameter": "4 in"}, "load": {"mass": "154 lb"},
    "traction": {"static_friction_coefficient": 1.1, "kinetic_friction_coefficient": 0.9},
    "target": {"distance": "20 ft"},
}
ROTORS = SLIP | {"name": "rotors behind a slip latch", "motor": CIM | {"count": 2, "rotor_inertia": "1e-4 kg*m^2"}}
# tests/integration/test_fmu_events.py's drivetrain: a lower supply limit, [brownout] and a slip latch.
LIMITS = SLIP | {
    "name": "drivetrain at its limits", "battery": {"resistance": "0.05 ohm"},
    "controller": {"supply_current_limit": "30 A", "supply_current_lower_limit": "15 A",
                   "supply_current_lower_time": "0.205 s"},
    "traction": {"static_friction_coefficient": 0.6, "kinetic_friction_coefficient": 0.5},
    "brownout": {"voltage": "8 V", "recovery": "8.5 V"}, "target": {"distance": "10 ft"},
}
# tests/integration/test_supply_lower_limit.py's elevator: the upper limit holds, then the lower.
LOWER = {
    "name": "elevator with a lower supply limit", "kind": "linear",
    "motor": {"free_speed": "5676 rpm", "stall_torque": "2.6 N*m", "stall_current": "105 A",
              "free_current": "1.8 A", "count": 2},
    "gearbox": {"ratio": 12.0, "efficiency": 0.9}, "battery": {"voltage": "12.5 V", "resistance": "0.02 ohm"},
    "drive": {"radius": "0.05 m"}, "load": {"mass": "60 kg", "force": "50 N"}, "target": {"distance": "3 m"},
    "controller": {"supply_current_limit": "30 A", "stator_current_limit": "40 A",
                   "supply_current_lower_limit": "20 A", "supply_current_lower_time": "0.1 s"},
}
# Each automaton mechanism: its runs through the hybrid loop (label, spec, what ends it), its
# mode variables the FMU must switch.
STUCK = BROWNOUT | {"controller": {}, "battery": {"resistance": "0.03 ohm"}}
HYBRID = {
    "brownout": ([("coast", BROWNOUT, "reached"), ("brake", BROWNOUT | {"brownout": {"neutral": "brake"}}, "reached"),
                  ("stuck at rest", STUCK, "no progress")], ["controller.enabled"]),
    # (the file's run no longer browns out: a brownout breaks the lower limit's timer, and the old
    # values made no progress; the enabled mode's switches are the brownout items')
    "limits": ([("", LIMITS, "reached")], ["controller.lower_limit_in_force", "traction.slipping"]),
    "lower_limit": ([("", LOWER, "reached")], ["controller.lower_limit_in_force"]),
    "slip": ([("", SLIP, "reached")], ["traction.slipping"]),
    "slip_rotors": ([("", ROTORS, "reached")], ["traction.slipping"]),
}


def _models() -> tuple[list[Path], list[Path]]:
    """The bundled files with one target, and those with several."""
    import tomllib
    files = sorted((ROOT / "models").glob("*.toml"))
    several = [p for p in files if "targets" in tomllib.loads(p.read_text())]
    return [p for p in files if p not in several], several


def items() -> list[str]:
    """Every item's name, in the order they run: "<model> <what>"."""
    one, several = _models()
    out = [f"{p.stem} {what}" for p in one for what in ("loop", "fmu3", "fmu2", "sweep")]
    out += [f"{p.stem} {what}" for p in several for what in ("solve", "fmu3", "fmu2")]
    out += [f"{name} {what}" for name in HYBRID for what in ("hybrid", "fmu3", "fmu2")] + ["robot_modes several"]
    return out + [f"variant{i} loop" for i in range(len(VARIANTS))]


def _line(ok: bool, text: str) -> int:
    print(f"  {'ok ' if ok else 'BAD'} {text}", flush=True)
    return int(not ok)


def _mechanism(name: str):
    import everycalc
    from everycalc.mechanism import Mechanism
    if name in HYBRID:
        return Mechanism.from_dict(HYBRID[name][0][0][1])
    return everycalc.load(ROOT / "models" / f"{name}.toml")


def _loop(name: str, overrides: dict) -> int:
    import everycalc
    mech = everycalc.load(ROOT / "models" / f"{name}.toml")
    sim = everycalc.Simulator(mech, compiled=True)
    result = sim.run(mech.dae.parameters(**overrides))
    sens = everycalc.sensitivities(mech, **overrides)
    engine = "compiled loop" if sim.compiled_last else "IDAS (the loop declined)"
    return _line(result.reached and sens.time_to_target is not None,
                 f"{name}{' ' + str(overrides) if overrides else ''}: {engine}, time {result.time_to_target}, "
                 f"{len(sens.d_time_to_target or {})} sensitivities")


def _sweep(name: str) -> int:
    import numpy as np

    import everycalc
    from everycalc.simulate.batch.runs import BatchRuns
    mech = _mechanism(name)
    P = np.repeat(mech.dae.parameters()[:, None], 24, axis=1)
    i = mech.dae.p_names.index("gearbox.ratio")
    P[i] = P[i] * np.geomspace(0.3, 3.0, 24)
    batch = BatchRuns(everycalc.Simulator(mech, compiled=True))(P)
    ok = batch.fast.any() and np.all(np.isfinite(batch.time_to_target[batch.fast]))
    return _line(ok, f"{name}: compiled sweep, {int(batch.fast.sum())} of 24 vouched")


def _solve(name: str) -> int:
    import everycalc
    targets = everycalc.solve(_mechanism(name)).targets    # a SeveralResult: a Result per target
    times = {k: r.transient.time_to_target for k, r in targets.items()}
    return _line(all(r.transient.reached for r in targets.values()), f"{name}: solve (IDAS), times {times}")


def _fmu(name: str, version: int) -> int:
    import fmpy
    import numpy as np

    import everycalc
    mech, modes = _mechanism(name), HYBRID.get(name, (None, []))[1]
    failures = 0
    with tempfile.TemporaryDirectory() as tmp:
        fmu = everycalc.export_fmu(mech, Path(tmp) / f"{name}_{version}.fmu", fmi_version=version)
        for kind in ("ModelExchange", "CoSimulation"):
            out = fmpy.simulate_fmu(str(fmu), fmi_type=kind, output_interval=1e-3,
                                    **({"output": ["position", "bus_voltage", *modes]} if modes else {}))
            switches = {m: int(np.count_nonzero(np.diff(out[m]))) for m in modes}
            ok = len(out) > 1 and all(switches.values()) and all(np.all(np.isfinite(out[n])) for n in out.dtype.names)
            failures += _line(ok, f"{name}: FMI {version} {kind}, {len(out)} samples"
                                  + "".join(f", {m} switched {k}x" for m, k in switches.items()))
    return failures


def _hybrid(name: str) -> int:
    import everycalc
    from everycalc.mechanism import Mechanism
    failures = 0
    for label, spec, end in HYBRID[name][0]:
        sim = everycalc.Simulator(Mechanism.from_dict(spec), compiled=True)
        result = sim.run()
        kinds = sorted({sim.mech.automata[s.automaton].name for s in result.switches})
        ok = sim.compiled_last and bool(result.switches) and (
            result.reached if end == "reached" else end in (result.reason or ""))
        failures += _line(ok, f"{name}{' ' + label if label else ''}: {'compiled hybrid loop' if sim.compiled_last else 'IDAS'}, "
                              f"time {result.time_to_target}, {len(result.switches)} switches ({', '.join(kinds)})")
    return failures


def _several(name: str) -> int:
    """robot_modes: the robot's two targets through the compiled loop, with the automata switching."""
    from everycalc.mechanism import Mechanism
    from everycalc.simulate.several import SeveralSimulator
    from everycalc.toml_file import read_toml
    d = read_toml(ROOT / "models" / "robot.toml")
    parts = d["components"]
    del parts["traction"]["friction_coefficient"]
    parts["traction"] |= {"type": "SlipLatchClamp", "static_friction_coefficient": 1.1,
                          "kinetic_friction_coefficient": 0.9}
    parts["elevator_controller"] |= {"type": "StatorSupplyLimitedController", "supply_current_limit": "25 A",
                                     "supply_current_lower_limit": "15 A", "supply_current_lower_time": "0.003 s"}
    sim, failures = SeveralSimulator(Mechanism.from_dict(d | {"brownout": {}})), 0
    unlimited = {"elevator_controller.supply_current_limit": 1000.0,
                 "elevator_controller.supply_current_lower_limit": 1000.0, "battery.resistance": 0.028}
    # The second browns out: at 0.0655 s the outputs go off with the wheel slipping and the latch
    # grips at once, z there from the z those modes together had when last left (hybrid_loop.c
    # set_of: Newton from the old modes' went round a cycle between two points).
    for label, p, kinds, compiled in (
            ("the file's values", sim.dae.parameters(), {"slip", "supply_limit"}, True),
            ("0.028 ohm, supply limits out of reach", sim.dae.parameters(**unlimited), {"slip", "brownout"}, True)):
        run = sim.run(p)
        switches = [s for tr in run.transients.values() for s in tr.switches]
        seen = {sim.mech.automata[s.automaton].name for s in switches}
        ok = sim.compiled_last == compiled and all(tr.reached for tr in run.transients.values()) and kinds <= seen
        failures += _line(ok, f"{name} {label}: {'compiled hybrid loop' if sim.compiled_last else 'IDAS'}, times "
                              f"{[tr.time_to_target for tr in run.transients.values()]} ({', '.join(sorted(seen))})")
    return failures


def child(item: str) -> int:
    """Inside a sanitized process: the one item's runs, a line for each."""
    sys.path.insert(0, str(ROOT))
    from everycalc.simulate.compiled import build
    build.COMPILER_SECONDS = COMPILE_SECONDS   # read at each compile; the engine's default untouched
    name, what = item.split()
    if what == "loop":
        return _loop(*VARIANTS[int(name[7:])]) if name.startswith("variant") else _loop(name, {})
    if what.startswith("fmu"):
        return _fmu(name, int(what[3:]))
    return {"sweep": _sweep, "solve": _solve, "hybrid": _hybrid, "several": _several}[what](name)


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


def run_item(item: str, env: dict, logs: Path) -> tuple[str, str, str]:
    """(item, verdict, its output) of one item's sanitized process."""
    prefix = logs / item.replace(" ", "_")
    env = env | {"ASAN_OPTIONS": f"detect_leaks=0:verify_asan_link_order=0:exitcode=1:log_path={prefix}.asan",
                 "UBSAN_OPTIONS": f"print_stacktrace=1:exitcode=1:log_path={prefix}.ubsan"}
    start = time.monotonic()
    try:
        run = subprocess.run([sys.executable, __file__, "--child", item], env=env, capture_output=True, text=True,
                             timeout=ITEM_SECONDS)
        code, out, err = run.returncode, run.stdout, run.stderr
    except subprocess.TimeoutExpired as e:
        code, out, err = None, e.stdout or "", f"timed out after {ITEM_SECONDS:g} s"
    reports = "".join(p.read_text(errors="replace") for p in sorted(logs.glob(prefix.name + ".*san*")))
    text = reports + err
    fired = [line for line in text.splitlines() if "Sanitizer" in line or "runtime error:" in line]
    seconds = f"{time.monotonic() - start:.0f} s"
    if fired:
        return item, f"FINDING ({seconds}): {fired[0].strip()}", out + reports + err[-4000:]
    if code != 0 or "BAD" in out:
        why = "a check failed" if "BAD" in out else f"exit {code}: {(err.strip().splitlines() or ['?'])[-1]}"
        return item, f"NOT clean ({seconds}): {why}", out + err[-4000:]
    return item, f"clean ({seconds})", out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--jobs", type=int, default=1, help="items run at once (default 1)")
    parser.add_argument("--cache", type=Path, help="build into and keep this folder (default: a new empty one)")
    parser.add_argument("--only", nargs="+", metavar="WORD", help="only the items whose name contains a WORD")
    parser.add_argument("--list", action="store_true", help="print the items' names and stop")
    args = parser.parse_args()
    if args.child:
        return child(args.child)
    chosen = [i for i in items() if not args.only or any(w in i for w in args.only)]
    if args.list:
        print("\n".join(chosen))
        return 0
    lib = runtime()
    if lib is None:
        print("sanitize: gcc with libasan is needed (apt-get install gcc); nothing was run", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        cache = (args.cache or Path(tmp)).resolve()
        logs = cache / "sanitizer-logs"
        logs.mkdir(parents=True, exist_ok=True)
        preload = f"{shim(Path(tmp))} {lib}"  # the shim first: its dlopen calls the sanitizer's
        env = {**os.environ, "EVERYCALC_CFLAGS": FLAGS, "EVERYCALC_CACHE": str(cache), "CC": "gcc",
               "LD_PRELOAD": preload}
        print(f"building with {FLAGS} into {cache}, runtime {lib}; {len(chosen)} items, {args.jobs} at once",
              flush=True)
        verdicts = {}
        with ThreadPoolExecutor(max(1, args.jobs)) as pool:
            for item, verdict, out in pool.map(lambda i: run_item(i, env, logs), chosen):
                verdicts[item] = verdict
                print(f"{item}: {verdict}\n{out.rstrip()}", flush=True)
    bad = [i for i, v in verdicts.items() if not v.startswith("clean")]
    print(f"{len(verdicts) - len(bad)} of {len(verdicts)} items clean" + (f"; not clean: {', '.join(bad)}" if bad else
                                                                         ": no sanitizer report, every check held"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
