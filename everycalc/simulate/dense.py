"""Traces for a plot: the run's samples filled in from the solver's own data.

A run keeps the samples its figures need (the compiled loop's accepted steps, IDAS's
output grid and refinements): 100 to 200 points, fine where the motion turns, far
apart where it is steady, which a plot joins by straight lines (kinks, and a peak that
stands between two samples).  Between two samples the states follow the cubic Hermite
interpolant of their values and their rates dx/dt (the model's own, at the sample):
the dense output of order 3 that explicit Runge-Kutta codes give for free (scipy's
RK23), exact to O(h^4) between steps the solver's tolerance already made short.  The
algebraic unknowns are solved at every new point (Newton from the neighbours' mean,
as the samples' are: Integrators.converged), and the currents and the bus computed
there, so those traces are the model's at the interpolated state, not interpolated.

Points are added until the trace a plot draws is smooth by a measured criterion: at
the middle of every drawn segment, each trace's straight line lies within SMOOTH of
the trace's range from the interpolant (CHORD_TOL of the range, with a margin of 2
for the segment's worst point not being its middle), and no segment is longer than
1/MIN_POINTS of the run.  Only plots ask for this (Transient.plotted_traces): a
solve's figures and its cost do not change.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .evaluate import FIGURE_ROWS

MIN_POINTS = 400        # segments at least, evenly in time: a 7 in figure is about 700 pixels wide
CHORD_TOL = 1e-3        # of a trace's range: the most a drawn segment may stray from the curve
SMOOTH = 0.5 * CHORD_TOL  # asked at the segment's middle
ROUNDS = 16             # halvings at most (a corner, where the chord's error only halves each time)
TRACES = ("position", "speed", "motor_current", "supply_current", "bus_voltage")


def dense_traces(integrators, p, t, X, Z, i_pos: int, i_speed: int) -> dict[str, np.ndarray]:
    """The traces of the run sampled at (t, X, Z) (z consistent), at MIN_POINTS points
    at least and wherever SMOOTH asks for more; samples at one time (a brownout's jump)
    are kept as they are and never joined by the interpolant."""
    t, X, Z = np.asarray(t, float), np.asarray(X, float), np.asarray(Z, float)
    Z, Y = integrators.outputs(X.copy(), Z.copy(), p)
    rates = np.array(_rates(integrators)(X, Z, p)).reshape(X.shape)
    knots = _Knots(t, X, Z, rates)

    def traces(i_samples):
        return np.vstack([i_samples[0][i_pos], i_samples[0][i_speed], i_samples[2][FIGURE_ROWS]])

    # Start: every sample, and each interval cut into equal parts no longer than the run / MIN_POINTS.
    duration = t[-1] - t[0] if len(t) > 1 else 0.0
    if not duration > 0 or np.any(np.diff(t) < 0):  # nothing to fill, or no order to fill it in
        return _as_dict(t, traces((X, Z, Y)))
    parts = np.maximum(1, np.ceil(np.diff(t) / (duration / MIN_POINTS))).astype(int)
    parts[np.diff(t) <= 0] = 1
    new_t, where = [], []
    for k in np.flatnonzero(parts > 1):
        s = np.arange(1, parts[k]) / parts[k]
        new_t.append(t[k] + s * (t[k + 1] - t[k]))
        where.append(np.full(len(s), k))
    T, V = t, traces((X, Z, Y))
    if new_t:
        T, V = _merge(T, V, *knots.at(integrators, p, np.concatenate(new_t), np.concatenate(where), traces))
    span = np.ptp(V, axis=1)
    tol = np.where(span > 0, SMOOTH * span, np.inf)[:, None]
    for _ in range(ROUNDS):
        segments = np.flatnonzero(np.diff(T) > 0)
        mids = 0.5 * (T[segments] + T[segments + 1])
        cell = np.clip(np.searchsorted(t, mids, side="right") - 1, 0, len(t) - 2)
        Tm, Vm = knots.at(integrators, p, mids, cell, traces)
        keep = np.isin(mids, Tm)  # a point whose z did not settle is dropped: its segment stays
        chord = 0.5 * (V[:, segments[keep]] + V[:, segments[keep] + 1])
        rough = np.any(np.abs(Vm - chord) > tol, axis=0)
        if not rough.any():
            break
        T, V = _merge(T, V, Tm[rough], Vm[:, rough])
    return _as_dict(T, V)


def _as_dict(T, V) -> dict[str, np.ndarray]:
    return {"time": T} | dict(zip(TRACES, V))


def _merge(T, V, Tn, Vn):
    """New points into the sorted samples, after any at the same time (a jump's pair stays whole)."""
    at = np.searchsorted(T, Tn, side="right")
    return np.insert(T, at, Tn), np.insert(V, at, Vn, axis=1)


class _Knots:
    """The samples and their rates: the cubic Hermite interpolant between each two."""

    def __init__(self, t, X, Z, rates):
        self.t, self.X, self.Z, self.F = t, X, Z, rates

    def at(self, integrators, p, times, cell, traces):
        """(times kept, their traces): the state interpolated in its interval ``cell``, z solved
        there; points whose Newton steps did not settle, or whose figures are not physical,
        dropped (a plot leaves out what the model cannot be in)."""
        t, X, Z, F = self.t, self.X, self.Z, self.F
        h = t[cell + 1] - t[cell]
        s = (times - t[cell]) / h
        s2, s3 = s * s, s * s * s
        x = ((2 * s3 - 3 * s2 + 1) * X[:, cell] + (s3 - 2 * s2 + s) * h * F[:, cell]
             + (3 * s2 - 2 * s3) * X[:, cell + 1] + (s3 - s2) * h * F[:, cell + 1])
        z_guess = (1 - s) * Z[:, cell] + s * Z[:, cell + 1]
        z, y, step = (np.asarray(a) for a in integrators.fast(integrators.trace_map(len(times)))(z_guess, x, p))
        z, y = integrators.converged(x, z, y, step, p)
        _, _, step = (np.asarray(a) for a in integrators.fast(integrators.trace_map(len(times)))(z, x, p))
        good = (step[0] < 1e-9) & np.all(np.isfinite(x), axis=0) & np.all(np.isfinite(y), axis=0) & (y[4] > 0)
        return times[good], traces((x[:, good], z[:, good], y[:, good]))


def _rates(integrators) -> ca.Function:
    """(X, Z, p) -> dx/dt at each sample (CasADi maps a one-sample Function over columns),
    built once for the integrators' model."""
    fn = getattr(integrators, "_dense_rates", None)
    if fn is None:
        dae = integrators.dae
        fn = integrators._dense_rates = ca.Function("rates", [dae.xs, dae.zs, dae.ps], [dae.odes])
    return fn
