"""One stretch of a run with modes (idas/events.py): IDAS windows in the current modes
from an event to the next one, the target, or the run's end.

The windows grow as windows.py's do, from a few times the last stretch spent in the
same modes (a brownout then chatters, the indicator crossing back within it, and a
window far past the fold of the limited branch costs a march); with no guard armed
they go straight to the next dwell's end, where nothing but the target can come first.
Among the samples, the first with an armed guard positive brackets a crossing with
the one before, located exactly (brownouts.crossing_of; several in one interval: the
earliest); a guard that passes zero and back between two samples none of which shows it
is looked for closer (``hidden``), for one target as for several, before that first sample
(another guard's crossing shown later, a latch's grip, says nothing of the ones before it);
the target is the last stretch onto it (crossings.last_stretch), unless a guard turned
positive on the way there.  What the target is, where it is crossed and
landed on, and when the motion has settled short of it, the runner says (events.Runner's
crossed, land, reached, seen, settled): a run of several targets goes on past the first
(several_hybrid.py).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..brownouts import crossing_of
from ..evaluate import BUS
from .integrators import GRID, OutOfWork, Stopped, show
from .crossings import REFINE_LEVELS
from .marching import march, refine
from .windows import _brownout_branch

MAX_HORIZON = 50        # longest window, in units of the time to free speed (as windows.py)
MAX_WINDOWS = 100_000   # a bound only: the run's work budget (integrators.py) ends it first


def settled(runner, x, z, p) -> str | None:
    """Why the run ends here, if the motion has come to rest (a position target) or its
    speed no longer moves (a speed target), short of the target; or, a position target, if it
    moves away from it at a speed that no longer changes, where nothing depends on the position
    (no mode left to switch in time: the caller's; a lift its lower supply limit cannot hold fell
    at a steady 0.072 m/s for 40,000 s of simulated time, until the work budget ran out)."""
    ev, target, mech = runner.ev, runner.run.mech.target, runner.run.mech
    accel, v = ev.at(x, p, z)["accel"], x[ev.i_speed]
    if target.kind == "position":
        still = abs(v) < 1e-9 * runner.fastest and abs(accel) * runner.t_char < 1e-9 * runner.fastest
        if not still and v < 0 and abs(accel) * runner.t_char < 1e-9 * abs(v) and _speed_only(ev):
            return (f"the mechanism moves away from the target at a steady {show(mech, -v, 'speed')} (at "
                    f"{show(mech, x[ev.i_pos], 'position')}): it never gets there")
    else:
        still = abs(accel) * runner.t_char < 1e-9 * max(abs(v), 1e-12 * runner.free)
    if not still:
        return None
    what = (f"comes to rest at {show(mech, x[ev.i_pos], 'position')}" if target.kind == "position"
            else f"settles at {show(mech, v, 'speed')}")
    return f"the mechanism {what}, short of the target"


def _speed_only(ev) -> bool:
    """Whether the DAE depends on no position (no arm's gravity, no spring): a speed that no longer
    changes then never does.  Once an Evaluator."""
    if "_speed_only" not in ev.__dict__:
        dae = ev.dae
        ev.__dict__["_speed_only"] = not ca.depends_on(ca.vertcat(dae.odes, dae.algs), dae.x[ev.i_pos])
    return ev.__dict__["_speed_only"]


def _window(runner, x, z, t, span, p):
    run = runner.run
    run.p = p
    X, _, Z = run.call(run.integrators.window, x, z, [], [span], t)
    return t + span * np.linspace(0, 1, GRID + 1)[1:], X, Z


def _earliest(runner, t0, x0, z0, t1, rows, f0, f1):
    """The earliest crossing in (t0, t1] among the indicator rows (f0 <= 0 < f1 each):
    (t, x, z, row) there."""
    best = None
    for r, a, b in zip(rows, f0, f1):
        fn = (lambda x, z, p, r=r: tuple(float(np.array(v).ravel()[r]) for v in runner.guards(x, z, p)))
        found = crossing_of(runner.run, t0, x0, z0, t1 - t0, fn, a, b)
        if found is not None and (best is None or found[0] < best[0]):
            best = (*found, r)
    if best is None:
        raise Stopped(f"the integrator could not locate the event after t = {t0:.6g} s")
    return best


def hidden(runner, t, x, z, grid, X, Z, p, rows):
    """A guard's crossing that no sample of the window shows: a guard peaking between
    samples close enough under zero that it may pass it and come back (a brownout's bus
    dipping under the level at the corner where a current limit lets go, 1.5 ms into a
    first interval 13 ms long) is looked at closer, GRID/2 times finer a level, as a
    run looks for a target hidden between samples (crossings.touched).  Looked for before
    the window's first sample with a guard positive too (``grid`` ends there, or at the
    target's first sample): another guard's crossing may come first, hidden (the robot's
    elevator reaching its supply limit 0.7 ms into a window whose first positive sample, the
    slip latch's grip, is 0.2 s in), and only intervals where a guard is under zero at
    both ends are looked into for it.  The window's samples after t, finer, up to the first
    with a guard positive that was not at the window's first such sample (a crossing the
    samples did not show); None where there is none (the window's own samples stand)."""
    run = runner.run
    run.p = p
    tt, XX, ZZ = np.concatenate([[t], grid]), np.hstack([x[:, None], X]), np.hstack([z[:, None], Z])
    shown = None    # the window's first sample with a guard positive: (the sample before's time, which are)
    for _ in range(REFINE_LEVELS):
        G, rate = (np.array(v).reshape(-1, len(tt))[rows] for v in runner.guards(XX, ZZ, p))
        # Not the first: the window's start, an event's (a guard just crossed is at its zero there).
        up = np.flatnonzero(np.any(G[:, 1:] > 0, axis=0)) + 1
        end = up[0] if up.size else len(tt) - 1
        if shown is None:
            shown = (tt[end - 1], G[:, end] > 0) if up.size else (math.inf, np.zeros(len(rows), dtype=bool))
        elif up.size and (tt[end] <= shown[0] or np.any((G[:, end] > 0) & ~shown[1])):
            # A crossing the samples did not show: before their interval onto the first positive,
            # or in it by a guard not positive at its end (that interval's own is located as it was).
            return tt[1:end + 1], XX[:, 1:end + 1], ZZ[:, 1:end + 1]
        # Intervals up to that sample where the guard is under zero at every sample but the start's.
        brackets = sorted({(lo, hi) for g, r in zip(G, rate) for lo, hi in may_cross(tt[:end + 1], g[:end + 1],
                                                                                     r[:end + 1])
                           if np.all(g[max(lo, 1):hi + 1] <= 0)})
        if not brackets:
            return None
        lo, hi = brackets[0]
        fine = refine(run, lo, hi, tt, XX, ZZ)
        if fine is None:
            return None
        tt = np.concatenate([tt[:lo + 1], fine[0], tt[hi:]])
        XX, ZZ = np.hstack([XX[:, :lo + 1], fine[1], XX[:, hi:]]), np.hstack([ZZ[:, :lo + 1], fine[2], ZZ[:, hi:]])
    return None


def may_cross(tt, g, rate) -> list[tuple[int, int]]:
    """Brackets (lo, hi) of samples between which g, under zero at both, may pass zero: where
    its tangent at either end reaches zero within the interval (a sharp dip of the bus as a
    current limit lets go, a few ms into a window 13 ms a sample), or around a peak that
    stands within twice its rise from its lower neighbour of zero (crossings.near_peaks')."""
    h = np.diff(tt)
    ahead = (rate[:-1] > 0) & (g[:-1] + rate[:-1] * h >= 0)
    behind = (rate[1:] < 0) & (g[1:] - rate[1:] * h >= 0)
    out = [(j, j + 1) for j in np.flatnonzero((ahead | behind) & (h > 0))]
    return out + [(j - 1, j + 1) for j in range(1, len(g) - 1) if g[j - 1] <= g[j] >= g[j + 1]
                  and g[j] + 2 * (g[j] - min(g[j - 1], g[j + 1])) >= 0 and tt[j + 1] > tt[j - 1]]


def stretch(runner, x, z, t):
    """From (x, z) at t in the current modes to the next event: (t, x, z, forced, sampled)
    there, forced the (automaton, indicator) whose crossing was located (None at a time
    event), sampled whether (x, z) is a sample already; None where the run ends (the
    target, with runner.out.t_hit, or a reason in runner.out.reason)."""
    modes, run, out, p = runner.modes, runner.run, runner.out, runner.p
    key, horizon = modes.key(), runner.horizon
    (t_dwell, left), armed = modes.next_dwell(t), modes.armed(t)
    rows = [runner.rows[g] for g in armed]
    by_row = dict(zip(rows, armed))
    if armed or not math.isfinite(t_dwell):
        span = min(horizon, max(4 * runner.last.get(key, horizon), 1e-9 * horizon))
    else:
        span = left
    began, failures = t, 0
    for _ in range(MAX_WINDOWS):
        stop, to_dwell = None, t + span >= t_dwell
        step = (left if t == began else t_dwell - t) if to_dwell else span
        try:
            grid, X, Z = _window(runner, x, z, t, step, p)
        except OutOfWork:
            raise
        except Stopped as failed:
            failures += 1
            if failed.code == "IDA_TOO_MUCH_WORK" or failures <= 8:
                # More than IDAS's steps can follow in one window (windows.py), or a window
                # reaching past the fold of the limited branch: a shorter one.
                span = step / (10 if failed.code == "IDA_TOO_MUCH_WORK" else 4)
                continue
            # Else a march in halving steps covers what it can (marching.py).
            grid, X, Z, stop = march(run, x, z, t, step)
            if not grid.size:
                raise failed
            to_dwell = to_dwell and stop is None and grid[-1] >= t + step * (1 - 1e-12)
        if to_dwell:
            grid[-1] = t_dwell
        Z, Y = run.integrators.outputs(X.copy(), Z.copy(), p)
        G = np.array(runner.guards(X, Z, p)[0]).reshape(-1, len(grid))[rows] if rows else np.zeros((0, len(grid)))
        up, hit = np.flatnonzero(np.any(G > 0, axis=0)), runner.crossed(X)
        j = min(up[0] if up.size else len(grid), hit[0] if hit.size else len(grid))
        if rows and stop is None:   # a guard's crossing no sample shows, before the first that does
            finer = hidden(runner, t, x, z, grid[:j + 1], X[:, :j + 1], Z[:, :j + 1], p, rows)
            if finer is not None:   # the window's samples, finer, up to the first with a guard positive
                (grid, X, Z), to_dwell = finer, False
                Z, Y = run.integrators.outputs(X.copy(), Z.copy(), p)
                G = np.array(runner.guards(X, Z, p)[0]).reshape(-1, len(grid))[rows]
                up, hit = np.flatnonzero(np.any(G > 0, axis=0)), runner.crossed(X)
                j = min(up[0] if up.size else len(grid), hit[0] if hit.size else len(grid))
        if j == len(grid) and stop is not None and grid.size:
            # The limited branch folded (an EMF over twice the bus there): the bus drops onto
            # the full-duty branch (windows.py), an event if a guard is positive there.
            runner.keep(grid, X, Z, p, Y)
            x, t = X[:, -1], grid[-1]
            z_other = _brownout_branch(run, x, Z[:, -1]) if stop.collapse else None
            if z_other is None:
                raise stop
            bus = runner.ev.at(x, p, z_other)["bus_voltage"]
            run.notes.append(f"at t = {t:.6g} s the limited branch folds: the bus drops from "
                             f"{Y[BUS, -1]:.4g} V to {bus:.4g} V")
            z = z_other
            if rows and np.any(runner.values(x, z, p)[rows] > 0):
                return t, x, z, None, False
            runner.keep(t, x, z, p)
            span = max(span / GRID, 1e-9 * horizon)
            continue
        if j == len(grid):
            runner.keep(grid, X, Z, p, Y)
            runner.seen(X)
            x, z, t = X[:, -1], Z[:, -1], grid[-1]
            if to_dwell:
                runner.last[key] = t - began
                return t, x, z, None, True
            if not math.isfinite(t_dwell):
                why = runner.settled(x, z, p)
                if why:
                    out.reason = why
                    return None
            span = min(2 * span, max(MAX_HORIZON * runner.t_char, horizon))
            continue
        runner.keep(grid[:j], X[:, :j], Z[:, :j], p, Y[:, :j])
        t0, x0, z0 = (grid[j - 1], X[:, j - 1], Z[:, j - 1]) if j else (t, x, z)
        f0 = runner.values(x0, z0, p)[rows] if rows else np.zeros(0)
        t1, f1 = grid[j], G[:, j]
        if hit.size and hit[0] == j:
            t_hit, x_hit, z_hit = runner.land(x0, z0, t0, X[:, j])
            f_hit = runner.values(x_hit, z_hit, p)[rows] if rows else np.zeros(0)
            if not np.any(f_hit > 0):
                return runner.reached(t_hit, x_hit, z_hit, p)
            t1, f1 = t_hit, f_hit   # a guard turned positive first: on the way there
        crossing = [i for i in range(len(rows)) if f1[i] > 0]
        t_c, x_c, z_c, r = _earliest(runner, t0, x0, z0, t1, [rows[i] for i in crossing],
                                     f0[crossing], f1[crossing])
        runner.last[key] = t_c - began
        return t_c, x_c, z_c, by_row[r], False
    raise OutOfWork("the windows ran out")
