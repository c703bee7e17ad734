"""Events in the compiled loop: a drivetrain that browns out mid-run, against issue 17's goal
of at least 5x a scipy script of the same physics.

The mechanism is tests/integration/test_brownout.py's drivetrain with [brownout] (37
brownouts coasting, 27 braking, each re-enable browning out again until the speed has
risen); the scipy script is that test's independent hybrid model (brownout_scipy.py:
solve_ivp, DOP853, with event functions, restarted at each event), at the tolerance that
makes it a reference (rtol 1e-12) and at rtol 1e-8, where its time to target is still
within 1e-6 of it.  EveryCalc's solve is ``Simulator.run()`` (the compiled hybrid loop,
built once and reused: compiling is no work), its time to target and its brownouts as the
result reports them.  It prints the medians and the ratios.

Run:  python benchmarks/bench_events.py   (from any folder)

Machines are shared and noisy: medians and ratios count, not a single timing.  The script
prints figures only; it asserts nothing.
"""
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from everycalc.mechanism import Mechanism  # noqa: E402
from everycalc.simulate.transient import Simulator  # noqa: E402
from tests.integration import brownout_scipy  # noqa: E402
from tests.integration.test_brownout import DRIVETRAIN, SCIPY, with_  # noqa: E402

ROUNDS, GOAL = 7, 5.0


def median_time(fn) -> float:
    times = []
    for _ in range(ROUNDS):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def scipy_run(neutral: str, rtol: float):
    """The scipy model's run at another tolerance (its own is rtol 1e-12)."""
    solve_ivp = brownout_scipy.solve_ivp

    def loose(*args, **kw):
        return solve_ivp(*args, **(kw | {"rtol": rtol, "atol": rtol * 1e-2}))
    brownout_scipy.solve_ivp = loose
    try:
        return SCIPY.run(0.5, neutral=neutral)
    finally:
        brownout_scipy.solve_ivp = solve_ivp


def main() -> None:
    for neutral in ("coast", "brake"):
        sim = Simulator(Mechanism.from_dict(with_(DRIVETRAIN, brownout={"neutral": neutral})))
        result = sim.run()  # builds the library (once, cached on disk)
        engine = "compiled loop" if sim.compiled_last else "IDAS"
        ours = median_time(sim.run)
        t_ref, ref = SCIPY.run(0.5, neutral=neutral)
        print(f"{neutral}: EveryCalc ({engine}) {ours * 1e3:.2f} ms, time to target {result.time_to_target:.12f} s, "
              f"{len(result.brownouts)} brownouts (scipy's: {t_ref:.12f} s, {len(ref)})")
        for rtol in (1e-12, 1e-8):
            t_loose, _ = scipy_run(neutral, rtol)
            theirs = median_time(lambda: scipy_run(neutral, rtol))
            ratio = theirs / ours
            print(f"  scipy DOP853 at rtol {rtol:g}: {theirs * 1e3:.2f} ms (time to target off by "
                  f"{abs(t_loose - t_ref):.1e} s); ratio {ratio:.1f}x, goal {GOAL:g}x: "
                  f"{'met' if ratio >= GOAL else 'NOT met'}")


if __name__ == "__main__":
    main()
