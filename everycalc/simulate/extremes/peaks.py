"""Peaks of the currents and the lowest bus voltage, refined where they fall between
samples (a current limit letting go, a kink), so the figures are the model's, not
the output grid's."""
from __future__ import annotations

import numpy as np

from ..evaluate import BUS, FIGURE_ROWS, MOTOR, SUPPLY
from ..fast_call import Buffered
from ..idas.crossings import REFINE_LEVELS
from ..idas.integrators import Run
from ..idas.marching import refine
from .search import Bracket, search, slopes

REFINE_RTOL = 1e-9      # until the extreme stands less than this above its neighbours, relative


def figure_values(Y) -> np.ndarray:
    """The three figures, a column a sample, each one whose largest is sought: |motor current|,
    |supply current| and -bus (the lowest bus)."""
    return np.vstack([np.abs(Y[MOTOR]), np.abs(Y[SUPPLY]), -Y[BUS]])


def sampled_peaks(values, best) -> np.ndarray:
    """Which interior samples (rows of ``values`` by their samples but the two ends) are a sampled
    peak above its higher neighbour by more than rounding (a plateau, a limit holding, is none),
    that might, by twice its rise over its lower neighbour, pass ``best``, the row's largest."""
    d = values[:, 1:] - values[:, :-1]
    mid = values[:, 1:-1]
    noise = 1e-14 * (1 + np.abs(mid))
    return (d[:, :-1] > noise) & (-d[:, 1:] > noise) & (3 * mid - 2 * np.minimum(values[:, :-2], values[:, 2:])
                                                        >= best[:, None])


def extremes_in_speed(run: Run, X, Z, Y, duration: float) -> np.ndarray | None:
    """The largest |motor current|, |supply current| and -bus over a run whose figures
    are functions of the speed alone (nothing depends on the position: the speed then
    rises monotonically from rest to the target).  Around each sampled peak that may
    hold the largest value, and the first interval if a figure rises from rest, the
    speed where its derivative changes sign is searched for; no re-integration, and a
    kink (a limit letting go) is found until what its bracket may hide is 1e-12 of the
    figure, however the samples fall around it.  None where the search's Newton steps,
    from the two ends of a bracket, part onto two roots of the algebraic loop (next to a fold, where a limit lets go
    just as the bus reaches half the EMF): the caller then refines in time.  (The compiled
    run's own, in C, is native.NativeRuns.extremes: the same brackets, the same search.)"""
    v = X[run.ev.i_speed]
    values = figure_values(Y)
    best = values.max(axis=1)
    rows, centres = np.nonzero(sampled_peaks(values, best))   # this runs every solve
    if rows.size:
        top = values[rows, centres + 1]
        top3 = [i for row in sorted(set(rows.tolist())) for i in np.flatnonzero(rows == row)[np.argsort(-top[rows == row])][:3]]
        rows, centres = rows[top3], centres[top3] + 1
    rows, lo, hi = list(rows), list(centres - 1), list(centres + 1)
    r = run.start_rates  # d/dt at rest, of the same sign as d/dv there (the speed rises from rest)
    # ... and enough to move the figure over the run's ``duration`` (a bus with no battery
    # resistance has a rate of 1e-17: rounding, not a rise)
    (i0, s0, b0), (ri, rs, rb) = Y[FIGURE_ROWS, 0].tolist(), r[FIGURE_ROWS].tolist()  # plain floats: this runs every solve
    rising = (i0 * ri > 0 or (i0 == 0 and ri != 0), s0 * rs > 0 or (s0 == 0 and rs != 0), rb < 0)
    for row, (rises, rate, y0) in enumerate(zip(rising, (ri, rs, rb), (i0, s0, b0))):
        if rises and abs(rate) * duration > 1e-12 * (1 + abs(y0)):  # rising from rest: the first interval may hide it
            rows.append(row), lo.append(0), hi.append(1)
    # And the last interval, where a figure may rise and fall back before the target with
    # neither sample showing it (a limit letting go just before it: an arm's battery current
    # read 0.64% low); the search looks only where it rises at one end and falls at the other.
    if len(v) > 2:
        for row in range(3):
            rows.append(row), lo.append(len(v) - 2), hi.append(len(v) - 1)
    if not rows:
        return best
    n = len(rows)
    ends = slopes(run, np.concatenate([v[lo], v[hi]]), np.hstack([Z[:, lo], Z[:, hi]]))[1].tolist()
    vl, vals = v.tolist(), values.tolist()
    brackets = [Bracket(row, vl[i], vl[j], vals[row][i], vals[row][j], ends[row][k], ends[row][n + k],
                        Z[:, i], Z[:, j]) for k, (row, i, j) in enumerate(zip(rows, lo, hi))]
    if not search(run, brackets, vl[-1]):
        return None
    for br in brackets:
        best[br.row] = max(best[br.row], br.top)
    return best


def refine_extremes(run: Run, t, X, Z, Y, floor=None):
    """The samples with finer ones added around every extreme that may lie between
    two of them, until none does; (t, X, Z, Y) with Z consistent and Y its outputs.

    At rest, a current that rises (under a limit, its peak comes when the limit
    lets go) or a bus that falls has its extreme after the start, maybe before the
    first grid point: that first interval is refined too.  ``floor``: the three
    figures' largest values elsewhere in the run (a stretch of a run with modes,
    refine_stretches): what cannot pass them is not refined."""
    r = run.start_rates if run.start_rates is not None else np.zeros(len(run.ev.OUTPUTS))
    leaves_start = [Y[MOTOR, 0] * r[MOTOR] > 0, Y[SUPPLY, 0] * r[SUPPLY] > 0, r[BUS] < 0]
    start_rates = np.abs(r[FIGURE_ROWS])  # how fast each figure leaves its value at rest
    for level in range(REFINE_LEVELS if run.scale is not None else 0):
        values = np.abs(Y[FIGURE_ROWS])
        values[2] = -Y[BUS]  # the bus (the third figure): its lowest
        where = _extreme_intervals(values, level == 0, leaves_start, t, start_rates, floor)
        # Not across a brownout's jump (two samples at one time): its extreme is
        # sampled exactly, at the fold, and IDAS cannot integrate through it.
        fine = [f for lo, hi in where if np.all(np.diff(t[lo:hi + 1]) > 0)
                and (f := refine(run, lo, hi, t, X, Z)) is not None]
        if not fine:
            break
        # A fine sample on top of another (a grid point, the middle of lo..hi, or one
        # of an overlapping bracket) would tie with it and hide the extreme from the
        # next level: the first stays (two samples at one time in the run itself,
        # a brownout's jump, both stay).
        new = np.concatenate([np.zeros(len(t), bool)] + [np.ones(len(f[0]), bool) for f in fine])
        t = np.concatenate([t] + [f[0] for f in fine])
        order = np.argsort(t, kind="stable")
        tie = np.concatenate([[False], np.diff(t[order]) <= 1e-13 * np.abs(t[order][1:])])
        order = order[~(tie & new[order])]
        t = t[order]
        # Only the new samples' z solved again and their figures: the others' are at hand,
        # converged (Integrators.converged; an arm's refinement re-solved all 577 samples at
        # each of its four levels).
        X_new, Z_new = np.hstack([f[1] for f in fine]), np.hstack([f[2] for f in fine])
        Z_new, Y_new = run.outputs(X_new, Z_new)
        X, Z, Y = (np.hstack([old, more])[:, order] for old, more in ((X, X_new), (Z, Z_new), (Y, Y_new)))
    return t, X, Z, Y


def _extreme_intervals(values, first_look: bool, leaves_start, t, start_rates, floor=None) -> set[tuple[int, int]]:
    """Brackets that may hide the largest value of a row of ``values``: around
    each peak that stands above both neighbours by more than REFINE_RTOL and
    might, by twice its rise over its lower neighbour, pass the row's largest
    sample (three at most a row; a kink, a limit letting go, closes in ~50x a
    level, a smooth peak faster); and the first interval, where the value rises
    away from the start: once, and again while the start stands above the next
    sample or rising at its rate at rest it could pass that sample (down to 1e-15
    of the run).  All rows at once: this runs every solve.  ``floor``: each row's
    largest value elsewhere, which a bracket's must be able to pass too."""
    out = set()
    best = values.max(axis=1) if floor is None else np.maximum(values.max(axis=1), floor)
    d = values[:, 1:] - values[:, :-1]
    if ((d[:, :-1] > 0) & (d[:, 1:] < 0)).any():  # a peak at all? (most runs: none)
        mid, lo_n, hi_n = values[:, 1:-1], np.minimum(values[:, :-2], values[:, 2:]), np.maximum(
            values[:, :-2], values[:, 2:])
        peak = (mid - hi_n > REFINE_RTOL * (1 + np.abs(mid))) & (3 * mid - 2 * lo_n >= best[:, None])
        for row in np.flatnonzero(peak.any(axis=1)):
            j = np.flatnonzero(peak[row]) + 1
            out |= {(i - 1, i + 1) for i in j[np.argsort(-values[row, j])][:3]}
    if len(t) > 1 and t[1] - t[0] > 1e-15 * (t[-1] - t[0]):   # t[0]: 0, or a stretch's first sample
        # Again while what it may hide, rising at its rate at rest and falling back just
        # before the next sample, passes what that sample shows: a 2356:1 arm's battery
        # current spiked to 10.4 A and fell back to 6.8 A inside the first interval of
        # the first refinement, and its peak read 6.8 A (an independent review's scipy).
        hides = [row[0] + rate * (t[1] - t[0]) - max(row[0], row[1]) > REFINE_RTOL * (1 + abs(row[1]))
                 for row, rate in zip(values, start_rates)]
        if floor is None:
            first = any(rises and (first_look or row[0] >= row[1] or hide)
                        for rises, row, hide in zip(leaves_start, values, hides))
        else:   # past a switch: once, where rising at its rate there it could pass the run's largest
            # elsewhere (a peak it hid is then a sampled one, which the brackets above take on)
            first = first_look and any(
                rises and row[0] + rate * (t[1] - t[0]) - max(row[0], row[1], top) > REFINE_RTOL * (1 + abs(top))
                for rises, row, rate, top in zip(leaves_start, values, start_rates, floor))
        if first:
            out.add((0, 1))
    return out


def output_rates(ev) -> Buffered:
    """ev.output_rates_fn through its buffer, built once an Evaluator: a run with modes asks it at
    each switch (a braking run's hundred; CasADi's Python call converts every argument and result)."""
    fn = ev.__dict__.get("_output_rates_buffered")
    if fn is None:
        fn = ev.__dict__["_output_rates_buffered"] = Buffered(ev.output_rates_fn)
    return fn


def refine_stretches(run, out, ps, until, own):
    """A run with modes switched at events (idas/events.py's Hybrid ``out``, ``ps`` its blocks'
    parameters): a view's samples up to ``until`` with its outputs, the extremes refined between
    them within each stretch of one set of modes (refine_extremes: its re-integrations need one
    parameter vector): (t, X, Z, Y, groups), groups (first, last + 1, p) of each stretch's
    samples.  ``own``: the samples' outputs are this view's already (one target: its own)."""
    groups = []   # consecutive blocks in the same modes: one stretch
    for k, p in enumerate(ps):
        if groups and (groups[-1][0] is p or np.array_equal(groups[-1][0], p)):
            groups[-1][1].append(k)
        else:
            groups.append((p, [k]))
    # Each stretch's samples with this view's outputs, first all of them: the run's largest sampled
    # figures are the floor a stretch past a switch refines above (a brownout's dozens of
    # stretches each refined their first interval at every level).
    stretches = []
    for p, blocks in groups:
        t = np.concatenate([np.atleast_1d(out.ts[k]) for k in blocks])
        keep = t <= until
        if not keep.any():
            break
        X, Z = (np.hstack([part[k] for k in blocks])[:, keep] for part in (out.xs, out.zs))
        if own:
            Y = np.hstack([out.ys[k] for k in blocks])[:, keep]
        else:
            Z, Y = run.integrators.outputs(X.copy(), Z.copy(), p)
        stretches.append((p, t[keep], X, Z, Y))
    floor = figure_values(np.hstack([s[4] for s in stretches])).max(axis=1)
    ts, xs, zs, ys, ranges = [], [], [], [], []
    rates = run.start_rates
    try:
        for g, (p, t, X, Z, Y) in enumerate(stretches):
            run.p = p
            if len(t) > 1:
                # refine_extremes' first look, at how each figure leaves the stretch's first sample:
                # at rest the start's rates; past a switch, the rates there in the new modes (the
                # latched robot's supply current rose from 173 A, just after its wheel broke loose
                # at t = 0, to 212 A 2.8 ms later and fell under 149 A by the next sample, 12.8 ms:
                # read 204 A, the sample before the switch, while the rates there went unused).
                run.start_rates = rates if g == 0 else output_rates(run.ev)(X[:, 0], Z[:, 0], p)[0].ravel()
                t, X, Z, Y = refine_extremes(run, t, X, Z, Y, floor if g else None)
            first = ranges[-1][1] if ranges else 0
            ts.append(t), xs.append(X), zs.append(Z), ys.append(Y), ranges.append((first, first + len(t), p))
    finally:
        run.start_rates = rates
    return np.concatenate(ts), np.hstack(xs), np.hstack(zs), np.hstack(ys), ranges
