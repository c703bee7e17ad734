"""Covering a stretch of time in smaller pieces: a march where one IDAS call cannot
cross it (a fold, a cusp), and a finer grid between two samples (a hidden extreme)."""
from __future__ import annotations

import numpy as np

from .integrators import GRID, OutOfWork, Run, Stopped

FOLD_RTOL = 1e-9        # a brownout is located to this fraction of its time


def march(run: Run, x, z, t0, horizon):
    """Cover [t0, t0 + horizon] in windows that halve whenever IDAS fails and
    double when it succeeds, on a budget of IDAS steps each (failing near a fold,
    IDAS crawls), stopping early once the target is passed.  Returns the samples
    and None, or, where the step falls below FOLD_RTOL of the time (a fold is
    then located to that), why it stops."""
    k, goal = run.integrators.target_index, run.mech.target.value
    end, h, stop = t0 + horizon, horizon / GRID, None
    ts, xs, zs = [np.zeros(0)], [np.zeros((len(x), 0))], [np.zeros((len(z), 0))]
    while t0 < end * (1 - FOLD_RTOL):
        h = min(h, end - t0)
        if h <= FOLD_RTOL * max(t0, 1e-6 * horizon):  # from rest, 1e-15 of the stretch
            break
        try:
            X, _, Z = run.call(run.integrators.short_window, x, z, [], [h], t0)
        except OutOfWork as spent:
            stop = spent
            break
        except Stopped as failed:
            h, stop = h / 2, failed
            continue
        ts.append(t0 + h * np.linspace(0, 1, GRID + 1)[1:]), xs.append(X), zs.append(Z)
        x, z, t0, h, stop = X[:, -1], Z[:, -1], t0 + h, 2 * h, None
        if np.any(X[k] >= goal):
            break
    return np.concatenate(ts), np.hstack(xs), np.hstack(zs), stop


def refine(run: Run, lo, hi, t, X, Z):
    """GRID samples between samples lo and hi, or, where IDAS cannot cross the
    stretch in one go (a limit letting go just as the bus reaches E/2, a cusp),
    the samples of a march up to where it stops (None if there are none)."""
    horizon = t[hi] - t[lo]
    try:
        Xf, _, Zf = run.call(run.integrators.window, X[:, lo], Z[:, lo], [], [horizon], t[lo])
    except OutOfWork:
        return None
    except Stopped:
        tf, Xf, Zf, _ = march(run, X[:, lo], Z[:, lo], t[lo], horizon)
        inside = tf < t[hi] * (1 - 1e-13)
        return (tf[inside], Xf[:, inside], Zf[:, inside]) if inside.any() else None
    return t[lo] + horizon * np.linspace(0, 1, GRID + 1)[1:-1], Xf[:, :-1], Zf[:, :-1]
