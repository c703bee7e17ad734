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
  - the machine's own ceiling for two processes: the one-core sweep in two independent
    processes at once (no split, no messages: each does the whole sweep), 2x one's time over
    the pair's; two processes on this VM's two vCPUs run slower each than one alone (shared
    caches and host), so jobs=2 is bounded by this, not by 2.0;
  - the scipy loop: benchmarks/bench_studies.py's scripts (RK45, event, rtol 1e-8);
  - the compiled floor, per point: the generated right-hand side's cost times the stages a
    run evaluates.  The cost: loop.c's rates() (dx/dt with z solved by Newton's steps, as the
    loop calls it at every stage), at a run's samples from the sample before's z, called
    20,000 times in C (compiled/sweep.c ec_rates_repeated), CPU time; the stages: six a step
    (Dormand-Prince, first same as last) times the steps the run accepted (its samples), a
    lower bound, since the rejected steps, the secant steps onto the target, the start, the
    peak search and the loaded speed are left out.  Timed in CPU time, as is "one core's
    CPU", to compare work with work on a shared machine.  The sweep runs several points side
    by side where a stage is small (compiled/sweep.c's lanes: four on Case B, one on the Kraken
    elevator), their stages' chains of divisions overlapping, so a point may cost less than
    this floor of one run's stages each after the one before.
The ratios to scipy are medians of rounds whose two sides ran one after the other, in wall time
and in CPU time (on a loaded machine the 30 s scipy loop waits for a core far more than the
0.2-0.5 s sweep does, and its wall-time ratio then overstates the gain: read the CPU one there).
Run:  python benchmarks/bench_sweep.py   (from any folder; two to three minutes)
The script prints figures only; it asserts nothing.
"""
import ctypes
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


def floor_per_point(sweeper, P, every: int = 25) -> tuple[float, float]:
    """(seconds of compiled right-hand side a point, stages a point), see the docstring; over
    every ``every``-th column the batch path vouches for."""
    from everycalc.simulate.compiled.loop import _REAL
    runs, sim = sweeper.batch.runs, sweeper.sim
    real = lambda a: np.ascontiguousarray(a, dtype=float).ctypes.data_as(_REAL)  # noqa: E731
    runs._lib.ec_rates_repeated.argtypes = [ctypes.c_void_p, _REAL, _REAL, _REAL, ctypes.c_int]
    costs, stages, times = [], [], 20_000
    for j in range(0, P.shape[1], every):
        p = P[:, j]
        start = sim.at_rest(p)
        scale, _, t_char, _ = sim.scales(start)
        code, t, X, Z, Y = runs(p, sim.ev.state(), start.z, scale, sim.integrators.target_index,
                                sweeper.mech.target.value, t_char)
        if code != 0 or len(t) < 3:
            continue
        k = len(t) // 2
        x, z = X[:, k].copy(), Z[:, k - 1].copy()
        keep = (x, z, p)   # alive through the call
        c0 = time.process_time()
        runs._lib.ec_rates_repeated(runs._run_model, real(keep[2]), real(keep[0]), real(keep[1]), times)
        costs.append((time.process_time() - c0) / times)
        stages.append(6 * (len(t) - 2))
    cost, per_point = statistics.median(costs), statistics.mean(stages)
    return cost * per_point, per_point


def _twin(path, ratios, conn):
    """The ceiling's second process: a one-core sweep of the same points, run on each "go"."""
    import everycalc
    from everycalc.cli.common import native_stderr_quiet
    from everycalc.studies.sweep import Sweep
    mech = everycalc.load(path)
    one, P = Sweep(mech, jobs=1), columns(mech, ratios)
    with native_stderr_quiet():
        one.columns(P)
        conn.send("ready")
        while conn.recv() == "go":
            one.columns(P)
            conn.send("done")


def two_at_once(path, ratios, own, rounds: int):
    """(wall times of ``own``, this process's one-core sweep, alone; the same run at the same time
    as the twin's), a round each one after the other, so both see the same load."""
    import multiprocessing as mp
    here, there = mp.Pipe()
    twin = mp.get_context("spawn").Process(target=_twin, args=(path, ratios, there), daemon=True)
    twin.start()
    assert here.recv() == "ready"
    alone, walls = [], []
    for _ in range(rounds):
        alone.append(timed(own))
        t0 = time.perf_counter()
        here.send("go")
        own()
        assert here.recv() == "done"
        walls.append(time.perf_counter() - t0)
    here.send("stop")
    twin.join()
    return alone, walls


def section(label, path, lo, hi, scipy_one, goal):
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
        t1, t2, tc, ts, cpu1, cpu2, paired, paired_cpu = [], [], [], [], [], [], [], []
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
                c2 = time.process_time()
                ts.append(timed(lambda: [scipy_one(g) for g in ratios]))
                paired.append(ts[-1] / t1[-1])
                paired_cpu.append((time.process_time() - c2) / cpu1[-1])
        big1 = timed(lambda: one.columns(P10))

        def cold_big():
            s = Sweep(mech, jobs=2)
            s.columns(P10)
            s.close()
        big2 = timed(cold_big)
        pair = two_at_once(path, ratios, lambda: one.columns(P), ROUNDS)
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
    ceiling = 2 * statistics.median(pair[0]) / statistics.median(pair[1])
    print(f"  the machine's ceiling: two independent one-core sweeps at once, {ceiling:4.2f}x one's "
          f"throughput; jobs=2 warm is {m1 / m2 / ceiling:4.0%} of it")
    print(f"  two, cold (start-up inside)       {mc * 1e3:8.1f} ms  {us(mc)}  ratio {m1 / mc:4.2f}x one core")
    print(f"  two, cold, {BIG * N} ratios          {big2 * 1e3:8.1f} ms  {us(big2, BIG * N)}  ratio {big1 / big2:4.2f}x "
          f"one core's {big1 * 1e3:.0f} ms (one round)")
    ratio = statistics.median(paired)
    print(f"  scipy solve_ivp loop              {ms * 1e3:8.1f} ms  {us(ms)}  "
          f"one core is {ratio:5.1f}x it (median of paired rounds), goal {goal}x: "
          f"{'MET' if ratio >= goal else 'NOT MET'}; two warm {ms / m2:5.1f}x")
    cpu_ratio = statistics.median(paired_cpu)
    print(f"    in CPU time (work against work, waits for a core left out): one core is {cpu_ratio:5.1f}x the "
          f"scipy loop, goal {goal}x: {'MET' if cpu_ratio >= goal else 'NOT MET'}")
    if one.batch is not None:
        fl, stages = floor_per_point(one, P)
        print(f"  compiled floor                    {fl * 1e6:7.1f} us a point ({stages:.0f} stages a point x "
              f"{fl / stages * 1e9:.0f} ns a right-hand side, CPU time); one core's CPU "
              f"{cm1 / N * 1e6:.1f} us a point is {cm1 / N / fl:4.2f}x it ({one.batch.settings.lanes} "
              f"point(s) side by side)")


def main():
    print(f"Python {sys.version.split()[0]}; {len(os.sched_getaffinity(0))} cores; load average before "
          f"{os.getloadavg()[0]:.2f} (other work on the machine takes cores from the two-process figures)")
    section("Case B", ROOT / "models/case_b_elevator.toml", 60, 150, case_b_scipy, 50)
    section("Kraken elevator", ROOT / "models/elevator_kraken.toml", 5, 15, kraken_scipy, 20)
    print(f"\nload average after {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
