"""The robot's solve (models/robot.toml: a drivetrain and an elevator on one battery,
two targets in one run) against a scipy script of the same physics.

Measures, over ROUNDS paired rounds (medians):
  1. EveryCalc: one run of ``SeveralSimulator.run`` (integrators reused, as a study
     would), and the whole ``everycalc.solve`` (both steady states and the run, built
     anew each time: what one `everycalc solve` does after reading the file), with the
     share of that spent building the system and flattening it (system.py);
  2. scipy: tests/integration/robot_scipy.py's model (the same equations written out by
     hand, the algebraic loop solved by Brent's method at each right-hand side) through
     ``solve_ivp`` (DOP853, events for both targets), its peaks and lowest bus read at the
     solver's steps: a plain script, not refined between steps;
and each one's error against the reference (robot_scipy at rtol 1e-12, its extremes
refined), and the ratio scipy / EveryCalc.  The goal (issue 16): at least 5x.

Run:  python benchmarks/bench_robot.py   (from any folder)

Machines are shared and noisy: the medians and the ratio are what count, and each
timing's CPU time is printed beside its wall time (what waiting for a core leaves out).
The script prints figures only; it asserts nothing.  Several targets without modes run through
IDAS (the plain compiled loop follows one target), so the compiled loop's speed does not enter;
with modes the compiled loop runs them all (benchmarks/bench_robot_modes.py).
"""
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import everycalc  # noqa: E402
from everycalc.simulate.several import SeveralSimulator  # noqa: E402
from tests.integration.robot_scipy import Robot  # noqa: E402
from tests.robot_builder import ROBOT, robot  # noqa: E402

ROUNDS = 5


def scipy_script(rtol: float = 1e-10) -> dict:
    """The plain script: integrate to both targets, figures at the solver's steps."""
    model = Robot(ROBOT)
    goals = [ROBOT["drive"]["target"], ROBOT["elevator"]["target"]]
    events = [lambda t, x, k=k, g=g: x[k] - g for k, g in ((0, goals[0]), (2, goals[1]))]
    sol = solve_ivp(model.rhs, (0, 10.0), [0, 0, 0, 0], method="DOP853", rtol=rtol, atol=1e-14, events=events)
    times = [float(te[0]) for te in sol.t_events]
    model.V = model.E
    figures = [model.solve(v1, v2) for v1, v2 in zip(sol.y[1], sol.y[3])]
    upto = [sol.t <= t for t in times]
    i1 = np.array([f["i1"] for f in figures])
    i2 = np.array([f["i2"] for f in figures])
    supply = np.array([f["supply"] for f in figures])
    bus = np.array([f["bus"] for f in figures])
    last = sol.t <= max(times)
    return {"times": times, "peak_current": [float(np.max(np.abs(i1[upto[0]]))), float(np.max(np.abs(i2[upto[1]])))],
            "peak_supply_current": float(np.max(supply[last])), "min_bus_voltage": float(np.min(bus[last]))}


def everycalc_figures(run) -> dict:
    d, e = run.transients["drive"], run.transients["elevator"]
    b = run.supplies["battery"]
    return {"times": [d.time_to_target, e.time_to_target], "peak_current": [d.peak_current, e.peak_current],
            "peak_supply_current": b.peak_supply_current, "min_bus_voltage": b.min_bus_voltage}


def worst_error(got: dict, ref: dict) -> float:
    pairs = list(zip(got["times"] + got["peak_current"], ref["times"] + ref["peak_current"]))
    pairs += [(got[k], ref[k]) for k in ("peak_supply_current", "min_bus_voltage")]
    return max(abs(a - b) / abs(b) for a, b in pairs)


def timed(f, cpu: list):
    """f's wall time and result; its CPU time appended to ``cpu``."""
    began, began_cpu = time.perf_counter(), time.process_time()
    out = f()
    cpu.append(time.process_time() - began_cpu)
    return time.perf_counter() - began, out


def main():
    ref = Robot(ROBOT).run(rtol=1e-12)
    mech = robot()
    sim = SeveralSimulator(mech)
    p = mech.dae.parameters()
    sim.run(p)  # the integrators built: a reused Simulator's runs
    runs, solves, flats, scipys = [], [], [], []
    cpu = {"run": [], "solve": [], "flat": [], "scipy": []}
    for _ in range(ROUNDS):
        t_run, run = timed(lambda: sim.run(p), cpu["run"])
        t_solve, _ = timed(lambda: everycalc.solve(robot()), cpu["solve"])
        t_flat, _ = timed(lambda: robot().dae, cpu["flat"])
        flats.append(t_flat)
        t_scipy, plain = timed(scipy_script, cpu["scipy"])
        runs.append(t_run), solves.append(t_solve), scipys.append(t_scipy)
    ours, theirs = everycalc_figures(run), plain
    m_run, m_solve, m_scipy = (statistics.median(x) for x in (runs, solves, scipys))
    c_run, c_solve, c_flat, c_scipy = (statistics.median(cpu[k]) for k in ("run", "solve", "flat", "scipy"))
    print(f"robot (2 targets, one battery), {ROUNDS} rounds, medians (wall, CPU):")
    print(f"  EveryCalc SeveralSimulator.run  {m_run * 1e3:8.1f} ms {c_run * 1e3:8.1f} ms CPU   worst relative error "
          f"{worst_error(ours, ref):.1e}")
    print(f"  EveryCalc solve (built anew)    {m_solve * 1e3:8.1f} ms {c_solve * 1e3:8.1f} ms CPU   of which building "
          f"and flattening the system {statistics.median(flats) * 1e3:.1f} ms ({c_flat * 1e3:.1f} ms CPU)")
    print(f"  scipy script (DOP853 1e-10)     {m_scipy * 1e3:8.1f} ms {c_scipy * 1e3:8.1f} ms CPU   worst relative error "
          f"{worst_error(theirs, ref):.1e}")
    print(f"  ratio scipy / run: {m_scipy / m_run:.1f}x   scipy / solve: {m_scipy / m_solve:.1f}x   (goal >= 5x)")
    print(f"  in CPU time:       {c_scipy / c_run:.1f}x                {c_scipy / c_solve:.1f}x")


if __name__ == "__main__":
    main()
