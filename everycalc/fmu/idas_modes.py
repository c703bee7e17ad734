"""The automata (hybrid.py) in the FMU's IDAS reference (idas_loop.py): the rule the FMU's C
follows (fmu/src/automata.h), here around IDAS, so ``fmu check`` and the tests compare an FMU
with modes against an integrator that knows nothing of the FMU's code.

Between events the reference integrates in the current modes (IdasLoop._advance); a segment
ends at the next dwell's end (a time event), and where an active guard is positive at its end,
the first crossing is located by regula falsi (Illinois) on the segment's length, each trial
IDAS from the segment's start, to 1e-12 of the time, the event taken where the guard is
positive.  At an event the first transition that may fire, fires; z is solved in the new
modes (Newton from the z the mode had when last left, else from the old one's, else by
continuation), and the chain goes on up to hybrid.CHAIN switches.

An importer samples an event twice, before and after the switch (fmpy's rows at one time):
``advance`` stops before an event at its end (within EVENT_WINDOW), ``settle`` takes it.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import EveryCalcError
from ..hybrid import CHAIN, at_parameters, indicator_function

LOCATE = 1e-12          # of the time: an event's location
ROUNDS = 200
EVENT_WINDOW = 1e-9     # of the time: an event this close after a sample is that sample's (fmpy's isclose)


class Modes:
    """The automata's discrete state along one reference run, its dwells those of the run's
    parameters ``p`` (the start values: a dwell that is a parameter, hybrid.at_parameters)."""

    def __init__(self, mech, loop, p):
        dae = mech.dae
        self.loop, self.automata = loop, at_parameters(mech.automata, dae.p_names, p)
        self.fn, rows = indicator_function(dae, self.automata)
        self.rows = {(a, name): r for r, (a, name) in enumerate(rows)}
        self.index = [[dae.p_names.index(q) for q in a.parameters] for a in self.automata]
        self.mode = [a.initial for a in self.automata]
        self.entered = [0.0] * len(self.automata)
        self.memory: dict[tuple[int, str], np.ndarray] = {}
        self.switches: list[tuple[float, int, str, str]] = []

    def apply(self, p: np.ndarray) -> np.ndarray:
        q = np.array(p, dtype=float)
        for a, automaton in enumerate(self.automata):
            q[self.index[a]] = automaton.modes[self.mode[a]]
        return q

    def indicators(self, x, z, p) -> np.ndarray:
        return np.array(self.fn(x, z, p), dtype=float).ravel()

    def _transitions(self):
        for a, automaton in enumerate(self.automata):
            for tr in automaton.transitions:
                if tr.source == self.mode[a]:
                    yield a, tr

    def active(self, t: float) -> np.ndarray:
        on = np.zeros(len(self.rows), dtype=bool)
        for a, tr in self._transitions():
            if tr.guard is not None and t >= self.entered[a] + tr.dwell:
                on[self.rows[(a, tr.guard)]] = True
        return on

    def next_time(self, t: float) -> float:
        ends = [self.entered[a] + tr.dwell for a, tr in self._transitions() if self.entered[a] + tr.dwell > t]
        return min(ends, default=math.inf)

    def fire(self, t: float, ind: np.ndarray):
        """The first transition that may fire at t, fired: (automaton, source, target), or None."""
        for a, tr in self._transitions():
            if t >= self.entered[a] + tr.dwell and (tr.guard is None or ind[self.rows[(a, tr.guard)]] > 0):
                self.mode[a], self.entered[a] = tr.target, t
                return a, tr.source, tr.target
        return None

    def settle(self, x, z, p, t: float):
        """The events at t: switch while a transition fires; (z, p) in the modes after.  A dwell
        that ends within EVENT_WINDOW after t ends at t (an importer's rounding, as the FMU's)."""
        if self.next_time(t) - t <= EVENT_WINDOW * max(abs(t), 1.0):
            t = self.next_time(t)
        for k in range(CHAIN + 1):
            fired = self.fire(t, self.indicators(x, z, p))
            if fired is None:
                return z, p
            if k == CHAIN:
                raise EveryCalcError(f"at t = {t:.9g} s the modes switched {CHAIN} times at one instant: they chatter")
            a, source, target = fired
            self.switches.append((t, a, source, target))
            self.memory[(a, source)] = z
            p = self.apply(p)
            z = self._z_after(x, z, p, self.memory.get((a, target)))
        return z, p

    def _z_after(self, x, z, p, remembered):
        """z in the new modes: from where the target mode left it, else from z before the switch."""
        return self.loop.ev.z_at(x, p, remembered, z)

    def _try(self, x, z, p, h: float, t: float):
        """(x, z) after h from t in the current modes by one IDAS call, or None where IDAS cannot
        get there (past a fold of the mode's branch, which its event comes before)."""
        if h <= 0:
            return x, z
        loop, nx, scale = self.loop, len(x), self.loop.scale
        try:
            out = loop.step_fn(x0=x / scale[:nx], z0=z / scale[nx:], p=np.concatenate([p, scale, [h]]))
        except RuntimeError:
            return None
        x1 = np.array(out["xf"]).ravel() * scale[:nx]
        guess = np.array(out["zf"]).ravel() * scale[nx:] if len(z) else z
        try:
            z1 = np.array(loop.ev.z_solver()(guess, x1, p)).ravel()
        except RuntimeError:
            return None
        return (x1, z1) if np.all(np.isfinite(x1)) and np.all(np.isfinite(z1)) else None

    def advance(self, x, z, p, t: float, dt: float):
        """(x, z, p) after dt from t: the events due at t taken first, those inside in turn, and
        one within EVENT_WINDOW of the end left for the next call (dt 0: the "after" row).
        Pieces a quarter as long where IDAS cannot cross one (a mode's branch folds past its
        event), twice as long after each that it crosses."""
        end = t + dt
        window = EVENT_WINDOW * max(abs(end), 1.0)
        switched = len(self.switches)
        z, p = self.settle(x, z, p, t)
        if dt == 0 and len(self.switches) == switched:
            return self._ahead(x, z, p, t, window)
        piece = getattr(self, "piece", math.inf)
        while t < end:
            t_event = self.next_time(t)
            stop = end if t_event >= end - window else t_event
            length = min(stop - t, piece)
            active = self.active(t)
            got = self._try(x, z, p, length, t)
            if got is None:
                if length > LOCATE * max(t, 1e-3):
                    piece = length / 4
                    continue
                got = self.loop._advance(x, z, p, length, t)  # a fold with no event before it: as ever
            piece = 2 * length
            x1, z1 = got
            ind1 = self.indicators(x1, z1, p) if active.any() else None
            if ind1 is not None and np.any(active & (ind1 > 0)):
                h, x1, z1 = self._locate(x, z, p, t, length, active, ind1, x1, z1)
                piece = math.inf if h <= 0 else max(h, LOCATE)
                if t + h >= end - window:   # at the sample: left for the importer's "after" row
                    self.piece = piece
                    return x1, z1, p
                x, z, t = x1, z1, t + h
            else:
                x, z, t = x1, z1, t + length
                if t >= end - window and t_event >= end - window:
                    break
                if t < stop:
                    continue
            z, p = self.settle(x, z, p, t)
        self.piece = piece
        return x, z, p

    def _ahead(self, x, z, p, t: float, window: float):
        """The importer's "after" row of an event it found within ``window`` before the reference's
        (CVode's state is the reference's to its tolerance, so its crossing is that close): the
        crossing located ahead and taken, (x, z, p) there; as they were where there is none."""
        active = self.active(t)
        got = self._try(x, z, p, window, t) if active.any() else None
        if got is None or not np.any(active & (self.indicators(*got, p) > 0)):
            return x, z, p
        h, x1, z1 = self._locate(x, z, p, t, window, active, self.indicators(*got, p), *got)
        z1, p = self.settle(x1, z1, p, t + h)
        return x1, z1, p

    def _locate(self, x, z, p, t, h, active, ind_hi, x_hi, z_hi):
        """The first crossing in [t, t + h]: (its length from t, x and z there)."""
        ind_lo = self.indicators(x, z, p)
        g = int(np.flatnonzero(active & (ind_hi > 0))[0])
        lo, hi, f_lo, f_hi, side, known = 0.0, h, ind_lo[g], ind_hi[g], 0, True
        for _ in range(ROUNDS):
            if hi - lo <= LOCATE * max(t + hi, 1e-3):
                break
            trial = hi - f_hi * (hi - lo) / (f_hi - f_lo) if known and f_hi != f_lo else 0.5 * (lo + hi)
            margin = 0.25 * LOCATE * max(t + hi, 1e-3)
            if not lo + margin < trial < hi - margin:
                trial = 0.5 * (lo + hi)
            got = self._try(x, z, p, trial, t)
            if got is None:  # past the branch's fold: after the crossing
                hi, known, side = trial, False, 0
                continue
            xt, zt = got
            ind = self.indicators(xt, zt, p)
            crossed = np.flatnonzero(active & (ind > 0))
            if crossed.size:
                if g not in crossed:
                    g, side, f_lo = int(crossed[0]), 0, ind_lo[int(crossed[0])]
                hi, f_hi, x_hi, z_hi, known = trial, ind[g], xt, zt, True
                f_lo, side = (0.5 * f_lo if side == -1 else f_lo), -1
            else:
                lo, f_lo, ind_lo = trial, ind[g], ind
                f_hi, side = (0.5 * f_hi if side == 1 else f_hi), 1
        if not known:
            x_hi, z_hi = self.loop._advance(x, z, p, hi, t)
        return hi, x_hi, z_hi
