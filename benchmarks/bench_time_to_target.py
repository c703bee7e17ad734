"""Time-to-target benchmark: EveryCalc against a plain scipy script, and CLI start-up.

Measures, for seed Case B (models/case_b_elevator.toml, a BAG-motor elevator):
  1. the median time per reusable solve, EveryCalc ``Simulator.run`` versus a
     hand-written ``scipy.integrate.solve_ivp`` (RK45) script, each one's error
     against the closed-form time to target, and the ratio scipy / EveryCalc;
  2. the median wall time of ``everycalc solve models/case_b_elevator.toml --json``
     versus ``python -c "import casadi, numpy"``, and their ratio;
  3. the wall time of ``everycalc.solve`` on issue 9's extreme-but-valid mechanisms
     (each once hung or ran for minutes), against the goal of under 5 s each.

Run:  python benchmarks/bench_time_to_target.py   (from any folder)

Machines are shared and noisy: the medians and the ratios are what count, not
any single timing.  The script prints figures only; it asserts nothing.
"""
import math
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parent.parent
CASE_B = ROOT / "models" / "case_b_elevator.toml"
ROUNDS = 7

# Case B in SI, written out independently of everycalc.
W_FREE = 13180 * 2 * math.pi / 60      # rad/s
T_STALL = 0.43                         # N*m
G, ETA, R = 100.0, 0.8, 0.0254         # ratio, efficiency, pulley radius (m)
M = 154 * 0.45359237                   # kg
F = 154 * 0.45359237 * 9.80665         # N, constant resisting force
TARGET = 0.3048                        # m


def closed_form() -> float:
    """x(t) = v_ss (t - tau (1 - exp(-t/tau))) = TARGET, solved by Newton."""
    A = G * ETA * T_STALL / R - F
    B = G**2 * ETA * T_STALL / (R**2 * W_FREE)
    v_ss, tau = A / B, M / B
    t = TARGET / v_ss + tau                # the asymptote: a good start
    for _ in range(100):
        step = (v_ss * (t - tau * (1 - math.exp(-t / tau))) - TARGET) / (v_ss * (1 - math.exp(-t / tau)))
        t -= step
        if abs(step) <= 1e-15 * t:
            break
    return t


def rhs(t, y):
    x, v = y
    return [v, (G * ETA * T_STALL * (1 - G * v / (R * W_FREE)) / R - F) / M]


def at_target(t, y):
    return y[0] - TARGET


at_target.terminal = True


def scipy_time_to_target() -> float:
    sol = solve_ivp(rhs, (0.0, 100.0), [0.0, 0.0], method="RK45", rtol=1e-8, atol=1e-10,
                    events=at_target)
    return float(sol.t_events[0][0])


def calls_per_round(fn) -> int:
    """N calls make a round of about 0.2 s."""
    t0 = time.perf_counter(); fn(); once = time.perf_counter() - t0
    return max(1, round(0.2 / max(once, 1e-6)))


def paired_rounds(fa, fb):
    """Alternate rounds of fa and fb, so both see the same load on a shared machine.

    Returns the median seconds per call of each and the median of the per-round ratios b/a.
    """
    na, nb = calls_per_round(fa), calls_per_round(fb)
    ta, tb = [], []
    for _ in range(ROUNDS):
        for fn, n, out in ((fa, na, ta), (fb, nb, tb)):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            out.append((time.perf_counter() - t0) / n)
    ratios = [b / a for a, b in zip(ta, tb)]
    return statistics.median(ta), na, statistics.median(tb), nb, statistics.median(ratios)


def median_wall(cmd) -> float:
    walls = []
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=ROOT)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


# Issue 9's extreme-but-valid physics: (label, mechanism as Mechanism.from_dict takes it).
NEO = {"name": "NEO"}
EXTREME = [
    ("flywheel 1e-10 under stall", {"kind": "rotary", "motor": NEO, "gearbox": {"ratio": 2},
                                    "load": {"inertia": 5e-5, "torque": 5.2 * (1 - 1e-10)}, "target": {"angle": 1.0}}),
    ("arm of 12 Vortex, ratio 0.01, duty 0", {
        "kind": "rotary", "motor": {"name": "NEO Vortex", "count": 12}, "gearbox": {"ratio": 0.01},
        "battery": {"voltage": 100.0}, "controller": {"duty": 0.0},
        "load": {"mass": 5.0, "cg_distance": 0.4, "gravity": True, "start_angle": math.radians(100.5)},
        "target": {"angle": 200.0}}),
    ("6 x 775pro flywheel, duty 1e-9", {"kind": "rotary", "motor": {"name": "775pro", "count": 6},
                                        "gearbox": {"ratio": 179}, "controller": {"duty": 1e-9},
                                        "load": {"inertia": 0.005}, "target": {"angle": 10.0}}),
    ("NEO linear drive, ratio 0.0027", {"kind": "linear", "motor": NEO, "gearbox": {"ratio": 0.0027},
                                        "drive": {"radius": 0.0254}, "load": {"mass": 20.0},
                                        "target": {"distance": 10000.0}}),
    ("spring and traction lift, 10 km", {"kind": "linear", "motor": NEO, "gearbox": {"ratio": 20},
                                         "drive": {"radius": 0.0254}, "load": {"mass": 10.0, "spring_rate": 200.0},
                                         "traction": {"friction_coefficient": 1.0}, "target": {"distance": 1e4}}),
    ("1 g on a 1000:1 NEO with traction", {"kind": "linear", "motor": NEO, "gearbox": {"ratio": 1000},
                                           "drive": {"radius": 0.05}, "load": {"mass": 0.001},
                                           "traction": {"friction_coefficient": 1.0}, "target": {"distance": 1.0}}),
]


def extreme_cases(everycalc) -> None:
    print("\nExtreme-but-valid mechanisms (issue 9): everycalc.solve wall time, median of 3; goal under 5 s each")
    for label, spec in EXTREME:
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            res = everycalc.solve(everycalc.Mechanism.from_dict({"name": label} | spec, si=True))
            walls.append(time.perf_counter() - t0)
        wall, tr = statistics.median(walls), res.transient
        outcome = f"reached in {tr.time_to_target:.6g} s" if tr.reached else f"not reached: {tr.reason[:60]}..."
        print(f"  {label:<38}{wall:7.2f} s  {'MET' if wall < 5 else 'NOT MET'}  {outcome}")


def main() -> None:
    import everycalc

    print(f"Python {sys.version.split()[0]}, {CASE_B.relative_to(ROOT)}, {ROUNDS} rounds, medians\n")
    t_exact = closed_form()
    print(f"closed form time to target      {t_exact:.16g} s\n")

    t0 = time.perf_counter()
    mech = everycalc.load(CASE_B)
    sim = everycalc.Simulator(mech)
    build = time.perf_counter() - t0
    p = mech.dae.parameters()
    t_ec = sim.run(p).time_to_target
    t_sp = scipy_time_to_target()

    ec, n_ec, sp, n_sp, ratio = paired_rounds(lambda: sim.run(p), scipy_time_to_target)
    print(f"EveryCalc load + Simulator build {build * 1e3:9.2f} ms (once)")
    print(f"{'method':<22}{'t (s)':>20}{'abs error':>12}{'rel error':>12}{'ms/call':>10}{'N':>6}")
    for name, t, per, n in (("EveryCalc sim.run", t_ec, ec, n_ec), ("scipy RK45 script", t_sp, sp, n_sp)):
        err = abs(t - t_exact)
        print(f"{name:<22}{t:>20.16g}{err:>12.2e}{err / t_exact:>12.2e}{per * 1e3:>10.3f}{n:>6}")
    acc_ok = abs(t_ec - t_exact) <= abs(t_sp - t_exact)
    print(f"\nratio scipy / EveryCalc per call: {ratio:.2f}x (median of the per-round ratios)")
    print("goal: EveryCalc at least 5x faster than the scipy script at equal or better accuracy")
    print(f"  speed {'MET' if ratio >= 5 else 'NOT MET'} ({ratio:.2f}x), "
          f"accuracy {'MET' if acc_ok else 'NOT MET'}")
    if abs(t_ec - t_exact) > 1e-7 * t_exact:
        print(f"  NOTE: EveryCalc is off the closed form by {abs(t_ec - t_exact) / t_exact:.2e} relative (> 1e-7)")

    # 2. Command-line start-up.
    script = Path(sys.executable).parent / "everycalc"
    script = str(script) if script.exists() else shutil.which("everycalc")
    args = ["solve", str(CASE_B.relative_to(ROOT)), "--json"]
    baseline = median_wall([sys.executable, "-c", "import casadi, numpy"])
    print(f"\nCLI start-up (wall, median of {ROUNDS}; cwd {ROOT})")
    label = "python -c 'import casadi, numpy'"
    print(f"  {label:<66}{baseline * 1e3:8.1f} ms")
    runs = [("python -m everycalc.cli " + " ".join(args), [sys.executable, "-m", "everycalc.cli", *args])]
    if script:
        runs.insert(0, (f"everycalc {' '.join(args)}", [script, *args]))
    else:
        print("  (no everycalc console script found; timing python -m only)")
    for label, cmd in runs:
        wall = median_wall(cmd)
        r = wall / baseline
        print(f"  {label:<66}{wall * 1e3:8.1f} ms  ratio {r:.2f}x  "
              f"goal under 2.5x: {'MET' if r < 2.5 else 'NOT MET'}")
    if script:
        print(f"  (console script: {script})")

    extreme_cases(everycalc)


if __name__ == "__main__":
    main()
