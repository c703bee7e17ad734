"""The search in speed for a figure's peak between two samples of a run whose
figures are functions of the speed alone (see peaks.extremes_in_speed).

A bracket [a, b] of speed holds a peak where the figure rises at a and falls at b.
The peak is a kink (a current limit letting go, a clamp's corner) or, inside the
clamp's 1e-6 C2 corner or at a smooth maximum, a smooth peak:
- at a kink the two ends' tangents meet at it, off by the branches' curvature times
  the width squared: the move from the last estimate bounds that;
- at a smooth peak, the zero of the slope of the cubic through both ends' values
  and slopes, off by no more than its distance from the zero of the slopes'
  straight line.
Each step evaluates the two points EPS either side of the estimate, EPS twice its
error bound, so the peak falls between them and the bracket shrinks quadratically.
A step that does not halve its bracket makes the next one take EPS a quarter of
the width, which cuts it to 3/4 at least: bisection's guarantee, within a factor.
On the Kraken elevator the two kinks took 37 bisection steps each; they take 10.

Every point is solved from both ends' z (Newton steps from each): where they part
onto two roots of the algebraic loop (next to a fold) the figure is no function of
the speed there and the search says so (False): the caller refines in time.
"""
from __future__ import annotations

import math

import numpy as np

from ..evaluate import FIGURES  # noqa: F401  (re-exported: compiled/loop.py reads it here)
from ..idas.integrators import Run

SEARCH = 100            # steps at most (each cut to 3/4 at worst: 3e-13 of the bracket)
RETRIES = 4             # more rounds of Newton steps for a point not yet at rounding (across a kink)
CONVERGED = 1e-12       # Newton's last step, relative to z, at which z is solved
SAME_ROOT = 1e-9        # two Newton solutions closer than this (relative) are one root
HIDDEN = 1e-12          # until slope times width, what the bracket may hide, is below this of the figure
# The figures searched (evaluate.FIGURES, by their names in Evaluator.OUTPUTS): the largest
# |motor current| and |supply current|, and the lowest bus voltage (searched as -bus).  The
# compiled loop's search (compiled/loop.c) gets these constants and the figures' rows from
# here (compiled/loop.py).


class Bracket:
    """One bracket's ends (speed, value, slope, z) and what the search learnt of it."""

    def __init__(self, row, a, b, ya, yb, da, db, za, zb):
        self.row, self.a, self.b, self.ya, self.yb, self.da, self.db = row, a, b, ya, yb, da, db
        self.za, self.zb = za, zb
        self.top = -math.inf
        self.curvature = math.nan   # |d slope / dv| measured on one side
        self.last = math.nan        # the previous step's estimate
        self.guarded = True         # EPS a quarter of the width (first step; after a poor one)

    def points(self, v_end: float) -> tuple[float, float]:
        a, b, w, jump = self.a, self.b, self.b - self.a, self.da - self.db
        secant = self.da / jump
        if self.curvature * w >= 0.5 * jump:  # the slope changes across it as much as between its ends
            t = _cubic_peak(self.da, self.db, (self.yb - self.ya) / w, secant)
            meet, eps = a + t * w, 2 * w * abs(t - secant)
        else:
            meet = min(max((self.yb - self.ya + self.da * a - self.db * b) / jump, a), b)
            # Each tangent is off at the kink by curvature * distance^2 / 2 at most, so where
            # the tangents meet is off by curvature * w^2 / jump: twice that either side.
            eps = 2 * self.curvature * w * w / jump if self.curvature == self.curvature else 2 * abs(meet - self.last)
        eps = 0.25 * w if self.guarded or not eps <= 0.25 * w else eps  # NaN: the first step
        eps = max(eps, 1e-16 * v_end)
        self.last = meet
        return max(meet - eps, 0.5 * (a + meet)), min(meet + eps, 0.5 * (meet + b))

    def narrow(self, c1, c2, y1, y2, d1, d2, z1, z2, v_end: float) -> bool:
        """Keep the first of [a, c1], [c1, c2], [c2, b] whose right end falls (a slope
        of zero counts as falling); whether the bracket is still searched."""
        self.top = max(self.top, y1, y2)
        w = self.b - self.a
        with np.errstate(divide="ignore", invalid="ignore"):
            if d1 <= 0:
                bend = (d2 - d1) / (c2 - c1) if c2 > c1 else math.nan   # c1, c2: the falling side
                self.b, self.yb, self.db, self.zb = c1, y1, d1, z1
            elif d2 <= 0:
                left = (d1 - self.da) / (c1 - self.a) if c1 > self.a else math.nan
                right = (self.db - d2) / (self.b - c2) if self.b > c2 else math.nan
                bend = max((x for x in (left, right) if x == x), key=abs, default=math.nan)
                self.a, self.ya, self.da, self.za = c1, y1, d1, z1
                self.b, self.yb, self.db, self.zb = c2, y2, d2, z2
            else:
                bend = (d2 - d1) / (c2 - c1) if c2 > c1 else math.nan   # c1, c2: the rising side
                self.a, self.ya, self.da, self.za = c2, y2, d2, z2
        if bend == bend:
            self.curvature = abs(bend)
        width = self.b - self.a
        self.guarded = width > 0.5 * w
        # Until what the bracket may still hide, slope times width, is below HIDDEN of the
        # figure: at a kink soon after the 1e-6 corner; where the bus falls to E/2 as a
        # limit lets go (a fold) the slope grows without bound and the search goes on.
        gain = max(abs(self.da), abs(self.db)) * width
        return gain > HIDDEN * (1 + abs(self.top)) and width > 1e-15 * v_end


def search(run: Run, brackets: list[Bracket], v_end: float) -> bool:
    """Search every bracket whose figure rises at its start and falls at its end
    (the others have their largest value at an end, a sample); their ``top`` is
    the largest value found.  False where two ends' Newton steps part (see above)."""
    live = [br for br in brackets if br.da > 0 > br.db]
    for _ in range(SEARCH):
        if not live:
            break
        m = len(live)
        pts = [br.points(v_end) for br in live]
        for second in (False, True):
            v = np.array([c for pair in pts for c in pair] * 2)  # each point from both ends' z
            z0 = np.hstack([np.repeat(br.za[:, None], 2, axis=1) for br in live]
                           + [np.repeat(br.zb[:, None], 2, axis=1) for br in live])
            y, dy, z, step = _solved(run, v, z0)
            solved = (step[:2 * m] < CONVERGED) & (step[2 * m:] < CONVERGED)
            if second or solved.all():
                break
            # Newton's steps from the ends did not settle at a point well away from the
            # middle (they cycled, across a limit engaging): that bracket is halved instead.
            for i, br in enumerate(live):
                if not (solved[2 * i] and solved[2 * i + 1]):
                    pts[i] = (0.5 * (br.a + br.b),) * 2
                    br.last, br.guarded = math.nan, True
        z_a, z_b = z[:, :2 * m], z[:, 2 * m:]
        same = np.max(np.abs(z_a - z_b) / (1 + np.abs(z_a)), axis=0, initial=0.0) < SAME_ROOT
        rows = np.repeat([br.row for br in live], 2)
        yc, dc = y[rows, np.arange(2 * m)], dy[rows, np.arange(2 * m)]
        if not np.all(np.isfinite(yc) & solved & same):
            return False
        yc, dc = yc.tolist(), dc.tolist()
        live = [br for i, br in enumerate(live)
                if br.narrow(*pts[i], yc[2 * i], yc[2 * i + 1], dc[2 * i], dc[2 * i + 1],
                             z_a[:, 2 * i], z_a[:, 2 * i + 1], v_end)]
    return True


def slopes(run: Run, v, z):
    """(figures, their slopes in v, z, Newton's last step per column) at the speeds v,
    z by four Newton steps from the guesses."""
    y, dy, z_new, step = run.integrators.fast(run.integrators.slopes_map(len(v)))(v[None, :], z, run.p)
    return y, dy, z_new, step.ravel()


def _solved(run: Run, v, z):
    """slopes(), with more rounds of Newton steps for the points not yet at rounding."""
    y, dy, z, step = slopes(run, v, z)
    for _ in range(RETRIES):  # a first step across a kink may need more Newton steps than four
        again = np.flatnonzero(~(step < CONVERGED))
        if not again.size:
            break
        y[:, again], dy[:, again], z[:, again], step[again] = slopes(run, v[again], z[:, again])
    return y, dy, z, step


def _cubic_peak(da: float, db: float, mean: float, secant: float) -> float:
    """Where, as a fraction of the bracket, the slope of the cubic through its ends'
    values and slopes (da > 0 > db; mean, the rise over the width) is zero.  That slope
    is da (1 - t) + db t + c t (1 - t), with c = 6 (mean - (da + db) / 2): one root in
    (0, 1); the secant's where rounding leaves none."""
    c = 6 * (mean - 0.5 * (da + db))
    B = db - da + c
    disc = B * B + 4 * c * da
    if c == 0 or disc < 0:
        return secant
    q = 0.5 * (B + math.copysign(math.sqrt(disc), B))   # the roots q / c and -da / q, without cancellation
    for t in (q / c, -da / q if q else math.nan):
        if 0 <= t <= 1:
            return t
    return secant
