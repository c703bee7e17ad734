"""Sweep benchmark: a 1,000-ratio sweep of Case B and of the Kraken elevator on one
core and on two (``jobs=2``: this process and one worker), against a loop of scipy
scripts of the same physics, and beside the compiled floor.

Measures, in one run, medians of ROUNDS rounds, the sides of a round run one after
the other so they see the same load on a shared machine:
  - one core: ``Sweep(mech, jobs=1).columns(P)``;
  - two, warm: ``Sweep(mech, jobs=2)`` with its worker started and ready beforehand
    (``Sweep.start``), the way a program sweeping many times, or optimize's coarse
    grid inside one session, sees it; the ratio to one core is the issue's figure;
  - two, cold: a fresh ``Sweep(mech, jobs=2)`` a round, its worker's start-up
    (~0.4 s: Python, numpy, CasADi, the mechanism) inside the time, as one
    ``everycalc sweep --jobs 2`` pays it; and the same cold on 5x the points, where
    the start-up is repaid;
  - the scipy loop: benchmarks/bench_studies.py's scripts (RK45, event, rtol 1e-8);
  - the compiled floor, per point: the generated right-hand side's cost times the
    steps a run takes.  The cost: one call of the batch path's compiled
    Dormand-Prince step (batch/functions.py ``_step``: seven stages of the
    right-hand side, each with its Newton steps on z, compiled C) over 256 columns at
    once, divided by 256 (so the Python call's overhead is shared out as in a sweep);
    the steps: every step the sweep's integration takes, counted column by column
    (the accepted, the rejected and the secant steps onto the target), divided by
    the points.  Timed in CPU time, as is "one core's CPU", to compare work with
    work on a shared machine.  The floor leaves out the start, the running speed and the peaks.
Run:  python benchmarks/bench_sweep.py   (from any folder; two to three minutes)
The script prints figures only; it asserts nothing.
"""
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from benchmarks.bench_studies import case_b_scipy, kraken_scipy  # noqa: E402

ROUNDS, SCIPY_ROUNDS, N, BIG = 5, 3, 1000, 5


def cpu_of(pid: int) -> float:
    """CPU seconds (user + system) a process has used so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def timed(fn, clock=time.perf_counter):
    t0 = clock()
    fn()
    return clock() - t0


def columns(mech, ratios):
    P = np.repeat(mech.dae.parameters()[:, None], len(ratios), axis=1)
    P[mech.dae.p_names.index("gearbox.ratio")] = ratios
    return P


def floor_per_point(sweeper, P) -> tuple[float, float]:
    """(seconds of compiled right-hand side a point, steps a point), see the docstring."""
    batch, counted = sweeper.batch, [0]
    plain = batch.step

    def counting(idx, *rest):
        counted[0] += len(idx)
        return plain(idx, *rest)
    batch.step = counting
    try:
        batch(P)
    finally:
        batch.step = plain
    steps = counted[0] / P.shape[1]
    wide = P[:, :256]
    # CPU time, not wall: the floor is work, and other work on the machine would inflate it
    one = statistics.median(timed(lambda: batch.bare_step(wide), time.process_time) for _ in range(50)) / wide.shape[1]
    return one * steps, steps


def section(label, path, lo, hi, scipy_one):
    import everycalc
    from everycalc.cli.common import native_stderr_quiet
    from everycalc.studies.sweep import Sweep

    mech = everycalc.load(path)
    ratios = np.linspace(lo, hi, N)
    P, P10 = columns(mech, ratios), columns(mech, np.linspace(lo, hi, BIG * N))
    one, warm = Sweep(mech, jobs=1), Sweep(mech, jobs=2)
    with native_stderr_quiet():
        ref = one.columns(P)
        up = warm.start()
        same = warm.columns(P)
        exact = all(np.array_equal(getattr(ref, k), getattr(same, k), equal_nan=True) for k in ref.FIGURES)
        t1, t2, tc, ts, cpu1, cpu2 = [], [], [], [], [], []
        worker = warm.workers.workers[0].proc.pid
        for r in range(ROUNDS):
            c0 = time.process_time()
            t1.append(timed(lambda: one.columns(P)))
            c1, w1 = time.process_time(), cpu_of(worker)
            t2.append(timed(lambda: warm.columns(P)))
            cpu1.append(c1 - c0)
            cpu2.append((time.process_time() - c1, cpu_of(worker) - w1))

            def cold():
                s = Sweep(mech, jobs=2)
                s.columns(P)
                s.close()
            tc.append(timed(cold))
            if r < SCIPY_ROUNDS:
                ts.append(timed(lambda: [scipy_one(g) for g in ratios]))
        big1 = timed(lambda: one.columns(P10))

        def cold_big():
            s = Sweep(mech, jobs=2)
            s.columns(P10)
            s.close()
        big2 = timed(cold_big)
    warm.close()
    m1, m2, mc, ms = (statistics.median(t) for t in (t1, t2, tc, ts))
    cm1 = statistics.median(cpu1)
    here, there = (statistics.median(c[i] for c in cpu2) for i in (0, 1))
    us = lambda t, n=N: f"{t / n * 1e6:7.1f} us a point"  # noqa: E731
    print(f"\n{label}: {N} ratios {lo:g}..{hi:g}; medians of {ROUNDS} rounds ({SCIPY_ROUNDS} for scipy)")
    print(f"  one core (jobs=1)                 {m1 * 1e3:8.1f} ms  {us(m1)}  "
          f"({int(np.sum(~ref.fast))} points left to the single solve)")
    print(f"  two, warm (jobs=2, {up} worker up)   {m2 * 1e3:8.1f} ms  {us(m2)}  ratio {m1 / m2:4.2f}x one core   "
          f"goal 1.7x: {'MET' if m1 / m2 >= 1.7 else 'NOT MET'}; figures equal to one core's: {exact}")
    print(f"    CPU: one core {cm1 * 1e3:.0f} ms; two: this process {here * 1e3:.0f} ms, the worker "
          f"{there * 1e3:.0f} ms: with a free second core {cm1 / max(here, there):4.2f}x (one core's CPU over "
          f"the larger share)")
    print(f"  two, cold (start-up inside)       {mc * 1e3:8.1f} ms  {us(mc)}  ratio {m1 / mc:4.2f}x one core")
    print(f"  two, cold, {BIG * N} ratios          {big2 * 1e3:8.1f} ms  {us(big2, BIG * N)}  ratio {big1 / big2:4.2f}x "
          f"one core's {big1 * 1e3:.0f} ms (one round)")
    print(f"  scipy solve_ivp loop              {ms * 1e3:8.1f} ms  {us(ms)}  "
          f"one core is {ms / m1:5.1f}x it, two warm {ms / m2:5.1f}x")
    if one.batch is not None:
        fl, steps = floor_per_point(one, P)
        print(f"  compiled floor                    {fl * 1e6:7.1f} us a point ({steps:.1f} steps a point x "
              f"{fl / steps * 1e6:.2f} us a compiled step, CPU time); one core's CPU "
              f"{cm1 / N * 1e6:.1f} us a point is {cm1 / N / fl:4.1f}x it")


def main():
    print(f"Python {sys.version.split()[0]}; {len(os.sched_getaffinity(0))} cores; load average before "
          f"{os.getloadavg()[0]:.2f} (other work on the machine takes cores from the two-process figures)")
    section("Case B", ROOT / "models/case_b_elevator.toml", 60, 150, case_b_scipy)
    section("Kraken elevator", ROOT / "models/elevator_kraken.toml", 5, 15, kraken_scipy)
    print(f"\nload average after {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
