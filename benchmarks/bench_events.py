"""Events in the compiled loop against issue 17's goal: single solves with the supply limit's
lower limit, a brownout and a slip latch at least 5x a scipy script of the same physics, the
compiled loop taking them (events in the loop, not IDAS for every run).

The runs, each against a scipy model written out by hand in the tests (solve_ivp, DOP853, with
event functions, restarted at each event):
  - brownout: tests/integration/test_brownout.py's drivetrain with [brownout] (37 brownouts
    coasting, 27 braking, each re-enable browning out again until the speed has risen),
    against brownout_scipy.py;
  - lower limit: test_supply_lower_limit.py's elevator (two NEOs on a 0.02 ohm battery, 40 A
    stator, 30 A supply falling to 20 A after 0.1 s and back), against its hand_run (the
    terminal voltage per speed from the limits' candidates, the bus by brentq from its loop);
  - slip: test_slip_latch.py's Case A with mu_s = 1.1, mu_k = 0.9, the drive side massless
    (slipping from the start, gripping at mu_k*N), against the two phases integrated here,
    and with 1e-4 kg*m^2 rotors (two bodies until the speeds meet), against its two_bodies.
Each scipy model runs at the tolerance that makes it a reference (its own: rtol 1e-12 or
1e-13) and at rtol 1e-8, where its time to target is still within 1e-6 of it.  EveryCalc's
solve is ``Simulator.run()`` (the compiled hybrid loop, built once and reused: compiling is no
work), its time to target as the result reports it.  It prints the medians (wall and CPU
time) and the ratios, and which engine took each run (Simulator.compiled_last).

Run:  python benchmarks/bench_events.py   (from any folder)

Machines are shared and noisy: medians and ratios count, not a single timing.  The script
prints figures only; it asserts nothing.
"""
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import everycalc  # noqa: E402
from everycalc.mechanism import Mechanism  # noqa: E402
from everycalc.simulate.transient import Simulator  # noqa: E402
from tests.integration import brownout_scipy, test_slip_latch, test_supply_lower_limit  # noqa: E402
from tests.integration.test_brownout import DRIVETRAIN, SCIPY, with_  # noqa: E402

ROUNDS, GOAL = 7, 5.0
REFERENCE = None    # a scipy model at its own tolerance


def median_time(fn, rounds: int = ROUNDS) -> tuple[float, float]:
    """(wall, CPU) medians of ``rounds`` calls: CPU time (time.process_time) is the figure that a
    shared machine's other work disturbs least."""
    wall, cpu = [], []
    for _ in range(rounds):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


@contextmanager
def tolerance(module, rtol):
    """The scipy model of ``module`` with its solve_ivp at rtol (atol rtol/100); its own where None."""
    solve_ivp = module.solve_ivp
    if rtol is not None:
        module.solve_ivp = lambda *args, **kw: solve_ivp(*args, **(kw | {"rtol": rtol, "atol": rtol * 1e-2}))
    try:
        yield
    finally:
        module.solve_ivp = solve_ivp


def massless_slip(rtol=1e-12):
    """The slip latch with a massless drive side by hand: slipping, m*dv/dt = mu_k*m*g, until the
    drive's force at the ground speed, the seed's line A - B*v, falls under mu_k*m*g; gripping,
    m*dv/dt = A - B*v, to the target.  Time to target."""
    from scipy.integrate import solve_ivp
    sl = test_slip_latch
    atol, cap = rtol * 1e-2, sl.MU_K * sl.MASS * sl.G0
    grips = lambda t, y: sl.A - sl.B * y[1] - cap  # noqa: E731
    grips.terminal, grips.direction = True, -1
    slip = solve_ivp(lambda t, y: [y[1], cap / sl.MASS], (0, 10), [0.0, 0.0], method="DOP853", rtol=rtol,
                     atol=atol, events=grips)
    hit = lambda t, y: y[0] - sl.TARGET  # noqa: E731
    hit.terminal = True
    grip = solve_ivp(lambda t, y: [y[1], (sl.A - sl.B * y[1]) / sl.MASS], (slip.t_events[0][0], 20),
                     slip.y_events[0][0], method="DOP853", rtol=rtol, atol=atol, events=hit)
    return float(grip.t_events[0][0])


def cases():
    """(name, mechanism, {rtol: the scipy model's time to target at it})."""
    folder = Path(tempfile.mkdtemp(prefix="everycalc-bench-events-"))

    def write(text, name):
        path = folder / name
        path.write_text(text)
        return path

    def brownout(neutral):
        def run(rtol):
            with tolerance(brownout_scipy, rtol):
                return SCIPY.run(0.5, neutral=neutral)[0]
        return f"brownout ({neutral})", Mechanism.from_dict(with_(DRIVETRAIN, brownout={"neutral": neutral})), run

    def lower(rtol):
        with tolerance(test_supply_lower_limit, rtol):
            return test_supply_lower_limit.hand_run()[0]

    def rotors(rtol):
        with tolerance(test_slip_latch, rtol):
            return test_slip_latch.two_bodies()[1]

    sl = test_slip_latch
    return [brownout("coast"), brownout("brake"),
            ("supply lower limit", Mechanism.from_dict(test_supply_lower_limit.lower_elevator(), si=True), lower),
            ("slip, massless drive", everycalc.load(sl.latched(write)),
             lambda rtol: massless_slip(1e-12 if rtol is None else rtol)),
            ("slip, rotors (two bodies)", everycalc.load(sl.latched(write, sl.ROTOR, name="rotors.toml")), rotors)]


def main() -> None:
    for name, mech, scipy_run in cases():
        sim = Simulator(mech)
        result = sim.run()  # builds the library (once, cached on disk)
        engine = "compiled loop" if sim.compiled_last else "IDAS (the compiled loop did not take it)"
        ours = median_time(sim.run)
        t_ref = scipy_run(REFERENCE)
        print(f"{name}: EveryCalc ({engine}) {ours[0] * 1e3:.2f} ms wall, {ours[1] * 1e3:.2f} ms CPU, time to target {result.time_to_target:.12f} s "
              f"(scipy's {t_ref:.12f} s, off by {abs(result.time_to_target - t_ref):.1e} s), "
              f"{len(result.switches)} switches")
        for rtol in (REFERENCE, 1e-8):
            t_loose = scipy_run(rtol)
            theirs = median_time(lambda: scipy_run(rtol))
            ratio, cpu_ratio = theirs[0] / ours[0], theirs[1] / ours[1]
            print(f"  scipy DOP853 at {'its own rtol' if rtol is None else f'rtol {rtol:g}'}: {theirs[0] * 1e3:.2f} ms "
                  f"wall, {theirs[1] * 1e3:.2f} ms CPU (time to target off by {abs(t_loose - t_ref):.1e} s); ratio "
                  f"{ratio:.1f}x wall, {cpu_ratio:.1f}x CPU, goal {GOAL:g}x: {'met' if min(ratio, cpu_ratio) >= GOAL else 'NOT met'}")


if __name__ == "__main__":
    main()
