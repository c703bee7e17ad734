"""The robot of models/robot.toml (a drivetrain and an elevator on one battery, two targets in
one run) with modes switched at events, against a scipy script of the same physics (issue 17's
goal: single solves with these features at least 5x it, the compiled loop taking them).

The runs, each against tests/integration/robot_hybrid_scipy.py's hand model (solve_ivp, DOP853,
with event functions, restarted at each event; the algebraic loop solved by Brent's method at
each right-hand side):
  - brownout, coast: 0.024 ohm, [brownout] with its defaults: driving and lifting at once the
    bus falls under 6.75 V 38 times (each re-enable browns out again while the elevator is at
    its current limit);
  - lower supply limit: the elevator's controller CTRE's, 25 A falling to 15 A after 3 ms and back;
  - slip latch: the drivetrain's clamp with mu_s 1.1, mu_k 0.9, slipping from the start;
and, for a disabled output braking as well as coasting, test_several_hybrid's two identical
drivetrains on 0.02 ohm with [brownout] (27 brownouts braking, 36 coasting), against
brownout_scipy.py's drivetrain on 0.04 ohm, which runs as either of them (the scipy script
integrates one: half the work of integrating both, in scipy's favour).  (The robot itself with
neutral = "brake" on 0.024 ohm browns out at every re-enable for as long as it is run, in the
hand model too (test_several_hybrid.BrakingRobot, 1827 switches in 20 s): not a single solve to time.)
The reference is each hand model at its own tolerance (rtol 1e-12, atol 1e-14); the scipy script
is the same model at looser tolerances (atol rtol/100), each one's error printed (the worst over
the targets' times and every switch's time, and whether the number of switches is the reference's).  The goal is
measured in CPU time against the fastest scipy tolerance whose worst error is at most ten times
EveryCalc's, with the same switches ("comparable accuracy"); the others are printed beside it,
and every ratio in wall time too.  EveryCalc's solve is
``SeveralSimulator.run()`` (the compiled loop's run of every target, its library built once and
reused: compiling is no work), and the same through IDAS's interpreter (EVERYCALC_NATIVE=0's
engine) for comparison.

Run:  python benchmarks/bench_robot_modes.py   (from any folder)

Machines are shared and noisy: medians of ROUNDS runs, CPU time (time.process_time) beside wall,
EveryCalc's rounds and each scipy tolerance's taken in turn (paired_medians), after an untimed
call of each.  The machine runs at about half its speed for seconds at a time (the host's other
work: a plain Python loop timed between the rounds slows with them, with the garbage collector
off too); where each side's rounds were taken together, one side's could fall in such a spell and
the other's not (the braking drivetrains 2.7x one run, 7.5x the next), which taken in turn they
cannot.  The script prints figures only; it asserts nothing.
"""
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from everycalc.simulate.several import SeveralSimulator  # noqa: E402
from benchmarks.bench_events import median_time as events_median_time, tolerance  # noqa: E402
from tests.integration import brownout_scipy, robot_hybrid_scipy as hand  # noqa: E402
from tests.integration.robot_scipy import NEO  # noqa: E402
from tests.integration.test_brownout import SCIPY  # noqa: E402
from tests.integration.test_several_hybrid import BROWNOUT_R, LATCH, LOWER, drivetrains, robot_file  # noqa: E402,F401
from tests.robot_builder import ROBOT  # noqa: E402

ROUNDS, GOAL = 9, 5.0
IDAS_ROUNDS = 3   # IDAS's interpreter, a second or two a run: for comparison, not the goal
TOLERANCES = (1e-6, 1e-8, 1e-10)


def robot(model):
    """The scipy script of a hand model of the robot: (each target's time, every switch's time) at
    rtol (its own 1e-12 where None)."""
    def script(rtol=None):
        saved = hand.TOL
        if rtol is not None:
            hand.TOL = dict(method="DOP853", rtol=rtol, atol=rtol * 1e-2)
        try:
            times, switches = model().run()
        finally:
            hand.TOL = saved
        return times, [s[0] for s in switches]
    return script


def two_drivetrains(neutral):
    """brownout_scipy's drivetrain on 0.04 ohm, as each of two on 0.02: both targets' times (the
    same), every brownout's start and end."""
    def script(rtol=None):
        with tolerance(brownout_scipy, rtol):
            t, brownouts = SCIPY.run(0.5, neutral=neutral)
        return [t, t], [e for b in brownouts for e in b if e is not None]
    return script


BROWNOUT = ROBOT | {"resistance": BROWNOUT_R, "brownout": (6.75, 7.5, 0.02)}
CASES = [
    ("robot, brownout, coast", robot_file(BROWNOUT_R, brownout=True), robot(lambda: hand.RobotModes(BROWNOUT))),
    ("robot, lower supply limit", robot_file(lower=LOWER),
     robot(lambda: hand.RobotModes(ROBOT | {"elevator": dict(ROBOT["elevator"], supply=LOWER)}))),
    ("robot, slip latch", robot_file(latch=LATCH),
     robot(lambda: hand.RobotModes(ROBOT | {"drive": dict(ROBOT["drive"], latch=LATCH)}))),
    ("two drivetrains, brownout, brake", drivetrains(2, 0.02, {"neutral": "brake"}), two_drivetrains("brake")),
    ("two drivetrains, brownout, coast", drivetrains(2, 0.02, {"neutral": "coast"}), two_drivetrains("coast")),
]
assert NEO["Vn"] == 12.0 and SCIPY.R == 0.04   # the hand models' motor (robot.toml's NEOs) and battery


def everycalc_figures(run, brownouts: bool, mech):
    """(each target's time, every switch's time) of a SeveralRun (``brownouts``: the brownouts'
    starts and ends instead, as brownout_scipy gives them).  Not the gearboxes' direction of
    power switches (mechanism/back_drive.py): the hand models have the law, not its switches."""
    times = [tr.time_to_target for tr in run.transients.values()]
    if brownouts:
        return times, [e for b in run.supplies[next(iter(run.supplies))].brownouts for e in (b.start, b.end)
                       if e is not None]
    last = max(run.transients.values(), key=lambda tr: tr.time_to_target or 0.0)
    return times, [s.t for s in last.switches if mech.automata[s.automaton].name != "gearbox"]


def error(got, ref) -> tuple[float, bool]:
    """The worst difference of the times and the switches' times, and whether as many switches."""
    (times, sw), (t_ref, sw_ref) = got, ref
    same = len(sw) == len(sw_ref)
    if None in times + t_ref:
        return float("inf"), same
    worst = max(abs(a - b) for a, b in zip(times + (sw if same else []), t_ref + (sw_ref if same else [])))
    return worst, same


def median_time(fn, rounds=IDAS_ROUNDS):
    return events_median_time(fn, rounds)


def paired_medians(ours, theirs, rounds=ROUNDS):
    """The (wall, CPU) medians of ``rounds`` calls of ``ours`` and of ``theirs``, taken in turn
    (one of ours, one of theirs) after an untimed call of each, so that a slow spell of the
    machine falls on both alike; and ours' rounds themselves (CPU), to pool over the pairings."""
    ours()
    theirs()
    rounds_of = {ours: ([], []), theirs: ([], [])}
    for _ in range(rounds):
        for fn in (ours, theirs):
            wall, cpu = time.perf_counter(), time.process_time()
            fn()
            rounds_of[fn][0].append(time.perf_counter() - wall)
            rounds_of[fn][1].append(time.process_time() - cpu)
    (ours_wall, ours_cpu), (wall, cpu) = rounds_of[ours], rounds_of[theirs]
    median = statistics.median
    return (median(ours_wall), median(ours_cpu)), (median(wall), median(cpu)), ours_cpu


def main():
    print(f"robot (drive + lift on one battery) with modes, {ROUNDS} rounds in turn with each scipy tolerance, "
          "medians (wall, CPU):")
    for name, mech, scipy_script in CASES:
        ref = scipy_script()
        figures = lambda run: everycalc_figures(run, name.startswith("two"), mech)  # noqa: E731
        sim = SeveralSimulator(mech)
        first_began = time.process_time()
        run = sim.run()      # the library built (or found in the cache) and loaded
        first = time.process_time() - first_began
        engine = "compiled loop" if sim.compiled_last else "IDAS (the compiled loop did not take it)"
        ours_err = error(figures(run), ref)
        idas = SeveralSimulator(mech)
        idas._compiled = False
        idas_err = error(figures(idas.run()), ref)
        idas_time = median_time(idas.run)
        lines, comparable, pooled = [], None, []
        for rtol in TOLERANCES:
            err = error(scipy_script(rtol), ref)
            ours, theirs, ours_rounds = paired_medians(sim.run, lambda: scipy_script(rtol))
            pooled += ours_rounds
            fair = err[1] and err[0] <= 10 * max(ours_err[0], 1e-12)
            if fair and (comparable is None or theirs[1] / ours[1] < comparable[1][1] / comparable[2][1]):
                comparable = (rtol, theirs, ours)
            lines.append(f"  scipy DOP853 rtol {rtol:g}: {theirs[0] * 1e3:.1f} ms wall, {theirs[1] * 1e3:.1f} ms CPU, "
                         f"worst error {err[0]:.1e} s{'' if err[1] else ', NOT the same switches'}"
                         f"{'' if fair else ' (not comparable)'}; EveryCalc in turn with it {ours[1] * 1e3:.1f} ms CPU: "
                         f"ratio {theirs[0] / ours[0]:.1f}x wall, {theirs[1] / ours[1]:.1f}x CPU")
        if comparable is None:
            lines.append(f"  no scipy tolerance above 1e-12 is within ten times EveryCalc's error: against the "
                         f"reference itself, goal {GOAL:g}x")
            ours, theirs, ours_rounds = paired_medians(sim.run, scipy_script)
            pooled += ours_rounds
            comparable = (1e-12, theirs, ours)
        print(f"{name}: {len(ref[1])} switches; EveryCalc ({engine}) {statistics.median(pooled) * 1e3:.1f} ms CPU "
              f"(the median of its {len(pooled)} rounds; first run {first * 1e3:.0f} ms CPU), worst error "
              f"{ours_err[0]:.1e} s{'' if ours_err[1] else ', NOT the same switches'}")
        print(f"  IDAS's interpreter: {idas_time[0] * 1e3:.1f} ms wall, {idas_time[1] * 1e3:.1f} ms CPU "
              f"({IDAS_ROUNDS} rounds), worst error {idas_err[0]:.1e} s{'' if idas_err[1] else ', NOT the same switches'}")
        print("\n".join(lines))
        rtol, theirs, ours = comparable
        ratio = theirs[1] / ours[1]
        print(f"  goal {GOAL:g}x in CPU time against scipy at rtol {rtol:g}, the least ratio of comparable accuracy: "
              f"{ratio:.1f}x ({'met' if ratio >= GOAL else 'NOT met'}; {theirs[0] / ours[0]:.1f}x in wall time)")


if __name__ == "__main__":
    main()
