"""Where the target is crossed: the last stretch integrated with the target quantity
as independent variable (the target is then an end point), and crossings hidden
between samples (an arm swinging just past its angle and back)."""
from __future__ import annotations

import numpy as np

from .integrators import Run, Stopped
from .marching import refine

REFINE_LEVELS = 20      # an extreme between grid points is re-integrated GRID/2 times finer, at most this often


def last_stretch(run: Run, x, z, t):
    """From a sample short of the target to the target, with g = the target quantity
    as independent variable: dx/dg = f/g', dt/dg = 1/g'."""
    target, k, ev = run.mech.target, run.integrators.target_index, run.ev
    rate = x[ev.i_speed] if target.kind == "position" else ev.at(x, run.p, z)["accel"]
    if rate <= 0:
        raise Stopped(f"the {target.key} crosses the target while it is not increasing, "
                      f"near t = {t:.6g} s; time to target is not defined for this motion")
    X, T, Z = run.call(run.integrators.last, x, z, [t], [(target.value - x[k]) / run.scale[k]], t, budgeted=False)
    return float(T[0, -1]), X[:, -1], Z[:, -1]


def touched(run: Run, tail, grid, X, Z):
    """Where the target quantity peaks between samples close enough below the
    target that it may pass it and fall back in between (an arm swinging just
    past its angle), look closer, GRID/2 times finer a level, peak after peak in
    time order.  The fine samples from the first crossing peak's lower neighbour
    to the last one short of the target, or None."""
    t, Xa, Za = np.concatenate([tail[0], grid]), np.hstack([tail[1], X]), np.hstack([tail[2], Z])
    for j in near_peaks(run, Xa[run.integrators.target_index]):
        crossing = _zoom(run, j, t, Xa, Za)
        if crossing is not None:
            return crossing
    return None


def near_peaks(run: Run, g) -> list[int]:
    """Samples where g peaks within reach of the target: a smooth peak stands
    above its highest sample by less than that sample's rise from its lower
    neighbour, and twice that is the margin."""
    goal = run.mech.target.value
    return [j for j in range(1, len(g) - 1) if g[j - 1] <= g[j] >= g[j + 1]
            and g[j] + 2 * (g[j] - min(g[j - 1], g[j + 1])) >= goal]


def _zoom(run: Run, j, t, Xa, Za):
    """Refine around the peak at j until the target is crossed (the samples up
    to there, from j - 1) or the peak is resolved short of it (None)."""
    k, goal = run.integrators.target_index, run.mech.target.value
    for _ in range(REFINE_LEVELS):
        fine = refine(run, j - 1, j + 1, t, Xa, Za)
        if fine is None:
            return None
        t, Xa, Za = (np.concatenate([t[j - 1:j], fine[0], t[j + 1:j + 2]]),
                     np.hstack([Xa[:, j - 1:j], fine[1], Xa[:, j + 1:j + 2]]),
                     np.hstack([Za[:, j - 1:j], fine[2], Za[:, j + 1:j + 2]]))
        past = np.flatnonzero(Xa[k] >= goal)
        if past.size:  # from a sample already known (j - 1) to the last one short of the target
            return t[:past[0]], Xa[:, :past[0]], Za[:, :past[0]]
        peaks = near_peaks(run, Xa[k])
        if not peaks:
            return None
        j = peaks[0]
    return None
