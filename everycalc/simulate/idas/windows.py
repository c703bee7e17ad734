"""Time windows: the way to the target when the dynamics depend on the position
(arms, springs) or the target is a speed, and wherever the integration in distance
stops early.  A brownout met on the way is followed onto the full-duty state."""
from __future__ import annotations

import numpy as np

from .crossings import last_stretch, touched
from ..evaluate import NoOperatingPoint
from .integrators import GRID, OutOfWork, Run, Stopped, show
from .marching import march

MAX_WINDOWS = 60        # time windows at most
MAX_FOLDS = 4           # brownouts followed in one run
MAX_HORIZON = 50        # longest window, in units of the time to free speed


def windows(run: Run, x, z, horizon, t_char, free, ts, xs, zs, accel, first=None) -> tuple[float | None, str | None]:
    """Window after window from (x, z) at t = 0 (acceleration ``accel``), appending the
    samples to ts, xs, zs; returns (time to target, None) or (None, why it is not
    reached).  ``horizon``: the estimate of the run's length that bounds how the windows
    grow; ``first``: the first window, if shorter.  Raises Stopped where the integrator
    cannot go on."""
    state = {"t0": 0.0}
    try:
        return _windows(run, x, z, horizon, t_char, free, ts, xs, zs, state, accel, first)
    except OutOfWork as spent:
        return None, _how_far(run, state["t0"], xs, f"; {spent}")


def _windows(run: Run, x, z, horizon, t_char, free, ts, xs, zs, state, accel, first):
    ev, target, k = run.ev, run.mech.target, run.integrators.target_index
    t0, first_horizon, folds, recovered, fastest = 0.0, horizon, 0, False, 0.0
    horizon = min(horizon, first) if first else horizon
    tail = (np.array([t0]), x[:, None], z[:, None])  # the last samples before the window
    for _ in range(MAX_WINDOWS):
        stop = None
        # The speed is scaled by the most it has reached or may reach in this window, so its
        # absolute tolerance follows the motion: scaled by the free speed, a motion creeping at
        # 1e-9 of it (an arm a hair under its stall load) was followed to 5e-2, or not at all.
        fastest = max(fastest, abs(x[ev.i_speed]))
        run.scale[ev.i_speed] = min(free, max(fastest, abs(x[ev.i_speed]) + abs(accel) * horizon, 1e-12 * free))
        try:
            X, _, Z = run.call(run.integrators.window, x, z, [], [horizon], t0)
            grid = t0 + horizon * np.linspace(0, 1, GRID + 1)[1:]
        except OutOfWork:
            raise
        except Stopped as failed:
            if failed.code == "IDA_TOO_MUCH_WORK":
                # The window spans more than IDAS's steps can follow (an arm swinging
                # thousands of times in it): a shorter one, not a march.
                horizon /= 10
                continue
            # Where IDAS stops, march on in steps halved at each failure: either
            # the window gets covered after all (a sharp corner), or the steps
            # vanish, and then the limited branch has ended (a brownout) or the
            # model cannot be followed.  Its samples are checked like a window's.
            grid, X, Z, stop = march(run, x, z, t0, horizon)
            recovered = True
        hit = np.flatnonzero(X[k] >= target.value)
        if hit.size and hit[0] == 0 and x[ev.i_speed] <= 0 and t0 == 0:
            horizon /= GRID  # crossed in the first interval from rest: look closer (nothing kept yet)
            continue
        # Passed and left between two samples before the first sampled hit?
        upto = hit[0] + 1 if hit.size else len(grid)
        spent = run.out_of_work
        crossing = touched(run, tail, grid[:upto], X[:, :upto], Z[:, :upto]) if grid.size else None
        if run.out_of_work and not spent and hit.size:
            run.notes.append("the work budget ran out while looking between samples for an earlier crossing of "
                             "the target: the time given is that of the first crossing sampled")
        if crossing is not None:
            tt, XX, ZZ = crossing
            last = np.atleast_1d(ts[-1])
            before = last <= tt[-1]  # a crossing just before t0 leaves the tail's last sample after it
            ts[-1], xs[-1], zs[-1] = last[before], xs[-1][:, before], zs[-1][:, before]
            kept = np.concatenate([np.atleast_1d(a) for a in ts])[-1]
            keep, new = grid < tt[0], tt > kept
            ts.append(np.concatenate([grid[keep], tt[new]]))
            xs.append(np.hstack([X[:, keep], XX[:, new]])), zs.append(np.hstack([Z[:, keep], ZZ[:, new]]))
            return _hit(run, XX[:, -1], ZZ[:, -1], tt[-1], ts, xs, zs), None
        if hit.size:
            j = hit[0]
            x_prev, z_prev, t_prev = (X[:, j - 1], Z[:, j - 1], grid[j - 1]) if j else (x, z, t0)
            ts.append(grid[:j]), xs.append(X[:, :j]), zs.append(Z[:, :j])
            return _hit(run, x_prev, z_prev, t_prev, ts, xs, zs), None
        if grid.size:
            ts.append(grid), xs.append(X), zs.append(Z)
            tail = (np.concatenate([tail[0], grid])[-2:], np.hstack([tail[1], X])[:, -2:],
                    np.hstack([tail[2], Z])[:, -2:])
            x, z, t0 = X[:, -1], Z[:, -1], grid[-1]
            state["t0"] = t0
        if stop is not None:  # the march ended where IDAS cannot go on
            z, folds = _brownout(run, stop, x, z, t0, folds), folds + 1
            ts.append(np.array([t0])), xs.append(x[:, None]), zs.append(z[:, None])  # the jump, sampled
            tail = (np.array([t0]), x[:, None], z[:, None])
            continue
        accel = ev.at(x, run.p, z)["accel"]
        fastest = max(fastest, np.max(np.abs(X[ev.i_speed])) if grid.size else 0.0)
        v = x[ev.i_speed]
        if target.kind == "position":
            # At rest: speed and acceleration under 1e-9 of the fastest the run has gone (not
            # of the free speed: a motion creeping at 1e-10 of it all along is not at rest).
            settled = v < 1e-9 * fastest and abs(accel) * t_char < 1e-9 * fastest
        else:  # the speed stops changing, on the scale of its own size
            settled = abs(accel) * t_char < 1e-9 * max(abs(v), 1e-12 * free)
        if settled:
            what = (f"comes to rest at {show(run.mech, x[ev.i_pos], 'position')}"
                    if target.kind == "position" else
                    f"settles at {show(run.mech, x[ev.i_speed], 'speed')} (the target is "
                    f"{show(run.mech, target.value, 'speed')})")
            return None, f"the mechanism {what}, short of the target"
        # Next window: long enough to get there at the present speed, if it is
        # moving, but at most MAX_HORIZON time scales: a window spanning many
        # cycles of a periodic motion (an arm spinning) defeats IDAS's start.
        to_go = (target.value - x[ev.i_pos]) / x[ev.i_speed] if x[ev.i_speed] > 0 else 0.0
        grown = 2 * horizon if recovered else max(2 * horizon, 1.2 * to_go if target.kind == "position" else 0.0)
        recovered = False
        horizon = min(grown, max(MAX_HORIZON * t_char, 2 * first_horizon, horizon))
    return None, _how_far(run, t0, xs, "")


def _how_far(run: Run, t0, xs, why: str) -> str:
    """Why a run that never got there ends: how far the target quantity got, and
    whether it swings."""
    target, k = run.mech.target, run.integrators.target_index
    g = np.concatenate([X_[k] for X_ in xs])
    swings = int(np.sum((g[1:-1] > g[:-2]) & (g[1:-1] >= g[2:])))  # sampled peaks: an oscillation
    motion = f"oscillating ({swings} swings sampled), " if swings >= 3 else ""
    return (f"not reached within {t0:.6g} s of simulated time{why}: {motion}the {target.key} got to "
            f"{show(run.mech, g.max(), 'position' if target.kind == 'position' else 'speed')} at most")




def _hit(run: Run, x, z, t, ts, xs, zs) -> float:
    """The last stretch from the sample (x, z) at t onto the target; its end joins the samples."""
    t_hit, x_hit, z_hit = last_stretch(run, x, z, t)
    ts.append(np.array([t_hit])), xs.append(x_hit[:, None]), zs.append(z_hit[:, None])
    return t_hit


def _brownout(run: Run, stop: Stopped, x, z, t0, folds: int) -> np.ndarray:
    """Where the limited branch has ended: the full-duty state there, with a note;
    anything else that stops IDAS is the run's end (``stop`` is raised)."""
    z_other = _brownout_branch(run, x, z) if stop.collapse and folds < MAX_FOLDS else None
    if z_other is None:
        raise stop
    bus = lambda z_: run.ev.at(x, run.p, z_)["bus_voltage"]  # noqa: E731
    run.notes.append(f"at t = {t0:.6g} s the battery can no longer feed the motors at their "
                     f"current limit: the bus drops from {bus(z):.4g} V to {bus(z_other):.4g} V "
                     "(brownout) and the controllers run at full duty below the limit")
    return z_other


def _brownout_branch(run: Run, x, z):
    """Where the limited branch folds, the other consistent state (full duty, the
    bus low), if there is one."""
    try:
        z_other = run.ev.z_continued(x, run.p, skip=1)
    except NoOperatingPoint:
        return None
    return z_other if np.max(np.abs(z_other - z) / (1 + np.abs(z))) > 1e-6 else None
