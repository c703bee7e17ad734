"""Where a run's bus was under a brownout level: the intervals, located exactly.

Between two samples on either side of the level, the crossing is found by
re-integrating from the earlier sample (IDAS, the run's own integrator and
tolerances) for a time h that Newton's method on bus(h) = level picks, with the
bus's rate along the DAE (Evaluator.output_rates) as the derivative and the two
samples as a bracket: the time is the model's, not the output grid's, and the
compiled loop's run and IDAS's give the same intervals.  A dip under the level
that starts and ends between two samples is looked for where the run's lowest bus
(refined between samples) is under the level but no sample is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..mechanism.brownout import ROBORIO_2
from .evaluate import BUS
from .idas.crossings import REFINE_LEVELS
from .idas.integrators import OutOfWork, Run, Stopped
from .idas.marching import refine

TIME_RTOL = 1e-13       # a crossing is located to this fraction of its time (1e-15 s from rest)
NEWTON_STEPS = 40


@dataclass
class Brownout:
    """One interval the bus was under the level (with [brownout]: the outputs were off), SI."""
    start: float                  # s
    end: float | None             # s; None: not over when the run ended
    min_bus_voltage: float        # V, the lowest bus inside it

    def as_dict(self) -> dict:
        return {"start": float(self.start), "end": None if self.end is None else float(self.end),
                "min_bus_voltage": float(self.min_bus_voltage)}


def bus_rate_fn(ev) -> ca.Function:
    """(x, z, p) -> (bus, d bus/dt), built once per Evaluator."""
    fn = getattr(ev, "_bus_rate", None)
    if fn is None:
        dae = ev.dae
        fn = ev._bus_rate = ca.Function("bus_rate", [dae.xs, dae.zs, dae.ps],
                                        [ev.output_exprs[BUS], ev.output_rates[BUS]])
    return fn


def crossing(run: Run, t0: float, x0, z0, h_max: float, level: float, f0: float, f1: float):
    """The time in (t0, t0 + h_max] at which the bus crosses ``level``, integrating from
    (x0, z0) at t0 (the bus minus the level is f0 there and f1 at t0 + h_max, of opposite
    signs): (t, x, z) there, or None where IDAS cannot cross the stretch."""
    rate = bus_rate_fn(run.ev)

    def bus_over(x, z, p):
        bus, dbus = (float(v) for v in rate(x, z, p))
        return bus - level, dbus
    return crossing_of(run, t0, x0, z0, h_max, bus_over, f0, f1)


def crossing_of(run: Run, t0: float, x0, z0, h_max: float, fn, f0: float, f1: float):
    """The time in (t0, t0 + h_max] at which f crosses zero, integrating from (x0, z0) at
    t0; ``fn(x, z, p)`` gives (f, df/dt along the DAE), f is f0 at t0 and f1 at
    t0 + h_max, of opposite signs: (t, x, z) there, or None where IDAS cannot cross the
    stretch.  Newton's steps in h, kept inside the bracket the trials narrow."""
    lo, hi, flo = 0.0, h_max, f0
    h = h_max * f0 / (f0 - f1) if f0 != f1 else 0.5 * h_max
    x, z = None, None
    for _ in range(NEWTON_STEPS):
        h = min(max(h, lo + 1e-3 * (hi - lo)), hi - 1e-3 * (hi - lo)) if not lo < h < hi else h
        try:
            X, _, Z = run.call(run.integrators.window, x0, z0, [], [h], t0, budgeted=False)
        except Stopped:
            return None
        x, z = X[:, -1], Z[:, -1]
        f, df = fn(x, z, run.p)
        if f == 0:
            break
        if (f > 0) == (flo > 0):
            lo, flo = h, f
        else:
            hi = h
        step = f / df if df != 0 else np.inf
        new = h - step
        if not lo < new < hi:
            new = 0.5 * (lo + hi)
        if abs(new - h) <= TIME_RTOL * (t0 + h) or hi - lo <= TIME_RTOL * (t0 + h):
            h = new
            X, _, Z = run.call(run.integrators.window, x0, z0, [], [h], t0, budgeted=False)
            x, z = X[:, -1], Z[:, -1]
            break
        h = new
    return t0 + h, x, z


def under(run: Run, t, X, Z, Y, level: float = ROBORIO_2, lowest: float | None = None) -> list[Brownout]:
    """The intervals of the run sampled at (t, X, Z, Y) (its outputs) with the bus under
    ``level``; ``lowest``: the run's lowest bus found between samples, if any."""
    bus = Y[BUS]
    if not bus.size or (bus.min() >= level and (lowest is None or lowest >= level)):
        return []
    if bus.min() >= level and len(t) > 2:  # under only between samples: look closer at the lowest
        found = _hidden_dip(run, t, X, Z, level)
        if found is None:
            return []
        t, X, Z = found
        bus = np.array([float(bus_rate_fn(run.ev)(X[:, i], Z[:, i], run.p)[0]) for i in range(len(t))])
    below = bus < level
    out, i = [], 0
    n = len(t)
    while i < n:
        if not below[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and below[j + 1]:
            j += 1
        start = float(t[0]) if i == 0 else _edge(run, t, X, Z, bus, i - 1, level)
        end = None if j == n - 1 else _edge(run, t, X, Z, bus, j, level)
        low = float(bus[i:j + 1].min())
        if lowest is not None and lowest < level and low <= bus.min():  # the run's lowest lies in it
            low = min(low, lowest)
        out.append(Brownout(start, end, low))
        i = j + 1
    return out


def under_in_stretches(run: Run, t, X, Z, Y, ranges, lowest: float | None = None) -> list[Brownout]:
    """``under`` for a run with modes switched at events and no [brownout] (a slip latch, a lower
    supply limit, a gearbox's direction of power): in each stretch of one set of modes
    (``ranges``: (first, last + 1, parameters) of its samples) with that stretch's parameters,
    the crossings located there, an interval still under at a switch joined with the next
    stretch's from its start, or ended at the switch where the bus jumps back over the level.
    ``lowest``: the run's lowest bus between samples, looked for in the stretch of the lowest
    sample."""
    found, saved = [], run.p
    deepest = int(np.argmin(Y[BUS])) if len(t) else -1
    try:
        for first, end, p in ranges:
            if end <= first:
                continue
            run.p = p
            part = under(run, t[first:end], X[:, first:end], Z[:, first:end], Y[:, first:end],
                         lowest=lowest if first <= deepest < end else None)
            if found and found[-1].end is None:   # under at the last stretch's end
                if part and part[0].start <= t[first]:
                    b = part.pop(0)
                    found[-1] = Brownout(found[-1].start, b.end, min(found[-1].min_bus_voltage, b.min_bus_voltage))
                else:
                    found[-1].end = float(t[first])
            found += part
    finally:
        run.p = saved
    return found


def _edge(run, t, X, Z, bus, i, level) -> float:
    """The crossing between samples i and i + 1 (at one time, a jump: that time)."""
    if t[i + 1] <= t[i]:
        return float(t[i])
    found = crossing(run, float(t[i]), X[:, i], Z[:, i], float(t[i + 1] - t[i]), level,
                     bus[i] - level, bus[i + 1] - level)
    if found is None:  # IDAS cannot cross the stretch: the straight line between the samples
        return float(t[i] + (t[i + 1] - t[i]) * (bus[i] - level) / (bus[i] - bus[i + 1]))
    return float(found[0])


def _hidden_dip(run, t, X, Z, level):
    """Samples around the lowest sampled bus, refined until one is under ``level``."""
    rate = bus_rate_fn(run.ev)
    for _ in range(REFINE_LEVELS):
        bus = np.array([float(rate(X[:, i], Z[:, i], run.p)[0]) for i in range(len(t))])
        if bus.min() < level:
            return t, X, Z
        j = int(np.clip(np.argmin(bus), 1, len(t) - 2))
        try:
            fine = refine(run, j - 1, j + 1, t, X, Z)
        except OutOfWork:
            return None
        if fine is None:
            return None
        t = np.concatenate([t[:j], fine[0], t[j + 1:]])
        X, Z = np.hstack([X[:, :j], fine[1], X[:, j + 1:]]), np.hstack([Z[:, :j], fine[2], Z[:, j + 1:]])
    return None


def acted(mech, out) -> list[Brownout]:
    """The brownouts of a run under [brownout] (idas/events.py's Hybrid): the intervals
    each brownout automaton spent with the outputs off (hybrid.intervals), the lowest bus
    in each that at which they went off (the level, or lower at a re-enable that browned
    out at once), in time order."""
    found = [b for a, automaton in enumerate(mech.automata) if automaton.name == "brownout"
             for b in _acted(mech, out, a)]
    return sorted(found, key=lambda b: b.start)


def _acted(mech, out, a: int) -> list[Brownout]:
    from ..hybrid import intervals
    automaton, dae = mech.automata[a], mech.dae
    bus = ca.Function("bus", [dae.xs, dae.zs, dae.ps], [dae.expr(_bus_of(mech, automaton))])
    going_off = [(s.t, float(bus(*left))) for s, left in zip(out.switches, out.left)
                 if s.automaton == a and s.target in automaton.report and s.source not in automaton.report]
    return [Brownout(start, end, min(v for t, v in going_off if start <= t and (end is None or t <= end)))
            for start, end in intervals(out.switches, a, automaton)]


def _bus_of(mech, automaton) -> str:
    """The bus a brownout automaton watches: the supply of the controllers it switches."""
    controller = automaton.parameters[0].removesuffix(".enabled")
    supply = next(c.supply for c in mech.roles.controllers if c.component == controller)
    return next(s.bus for s in mech.roles.supplies if s.component == supply)


def never_recovers(mech, out, a: int, mode: str, state) -> str | None:
    """Why the run ends, if brownout automaton ``a`` is off past its off_time with the bus,
    which with every output on the supply off is the battery's EMF, at or under recovery:
    it never comes back (None: it may)."""
    automaton = mech.automata[a]
    if mode not in automaton.report:
        return None
    dae = mech.dae
    bus = float(ca.Function("bus", [dae.xs, dae.zs, dae.ps], [dae.expr(_bus_of(mech, automaton))])(*state))
    if bus > mech.brownout.recovery:
        return None
    start = _acted(mech, out, a)[-1].start
    return (f"the outputs went off in a brownout at t = {start:.6g} s and the bus, {bus:.4g} V with them off, "
            f"never recovers above {mech.brownout.recovery:g} V (brownout.recovery)")


def no_progress(mech, out, a: int) -> str:
    """Why a run whose brownout automaton ``a`` goes off again at every re-enable, the state
    unmoved, is not reached."""
    b = _acted(mech, out, a)[-1]
    return (f"the controllers brown out at every re-enable from t = {b.start:.6g} s and the mechanism makes no "
            f"progress: re-enabled, the bus falls at once to {b.min_bus_voltage:.4g} V, under "
            f"{mech.brownout.voltage:g} V (brownout.voltage); this model has no motor inductance, so a re-enabled "
            "output draws its full current at once")


def note(intervals: list[Brownout], level: float = ROBORIO_2) -> str | None:
    """What a robot would do where the bus was under the roboRIO's level (no [brownout])."""
    if not intervals:
        return None
    parts = []
    for b in intervals:
        span = (f"from t = {b.start:.4g} s to {b.end:.4g} s ({b.end - b.start:.4g} s)" if b.end is not None
                else f"from t = {b.start:.4g} s to the end of the run")
        parts.append(f"{span}, lowest {b.min_bus_voltage:.4g} V")
    return (f"the bus is under {level:g} V, where a roboRIO 2 browns out, " + "; ".join(parts)
            + ": a robot would disable every motor output there until the bus is back above 7.5 V "
            "(add a [brownout] section to simulate that)")


def acted_note(settings, brownouts: list[Brownout], off_time: float | None = None) -> str:
    """What the brownouts did: how many, the first, and how long the outputs were off in all;
    ``off_time`` the run's (a parameter: run_off_time), else the file's."""
    off_time = settings.off_time if off_time is None else off_time
    off = sum((b.end if b.end is not None else math.nan) - b.start for b in brownouts)
    first = brownouts[0]
    return (f"{len(brownouts)} brownout{'s' if len(brownouts) > 1 else ''} (bus under {settings.voltage:g} V): every "
            f"controller's outputs off ({settings.neutral}), the first from t = {first.start:.6g} s"
            + (f", {off:.4g} s off in all" if math.isfinite(off) else ", the last not over when the run ended")
            + f"; re-enabled once the bus is above {settings.recovery:g} V and {off_time:g} s have passed "
            "(this model has no motor inductance: a re-enabled output draws its full current at once)")


def run_off_time(mech, p, a: int | None = None) -> float | None:
    """The off_time of a run's parameters ``p``: brownout automaton ``a``'s dwell parameter (its
    first brownout automaton's where None); None without p or such a parameter."""
    if p is None:
        return None
    for i, automaton in enumerate(mech.automata):
        if automaton.name == "brownout" and a in (None, i):
            for tr in automaton.transitions:
                if tr.dwell_parameter is not None:
                    return float(p[mech.dae.p_names.index(tr.dwell_parameter)])
    return None
