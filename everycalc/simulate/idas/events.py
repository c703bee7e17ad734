"""Runs with modes: IDAS windows interpreting a mechanism's automata (hybrid.py) exactly.

Every automaton of ``mech.automata`` is in one of its modes; the modes set their mode
parameters in the parameter vector (``Modes.p``, the one place a mode is changed), and
the DAE is smooth within them, so IDAS integrates it in windows (idas/stretch.py) that
stop at the next event:
  - a state event: the zero crossing of an indicator guarding a transition out of a
    current mode once its dwell has passed, located by Newton on a re-integration with
    the indicator's rate along the DAE as the derivative (brownouts.crossing_of);
  - a time event: the end of a dwell.
At an event the state x is kept, z is solved again in the new modes, and the new modes'
transitions are checked at once, a chain of switches bounded by hybrid.CHAIN (the first
transition listed that may fire, fires; automata in their order).  The samples carry
the outputs of their own modes; at a switch the sample is repeated at that time (a jump).

A chain that returns to the modes of the chain before it, with the state unmoved and
the same time spent in each mode that still has a dwell to wait, starts the same
future again (the DAE does not depend on time): the run is not reached, with that
reason (a roboRIO that browns out at every re-enable from rest: the model has no motor
inductance, so a re-enabled output draws its full current at once).

The run returns its samples, its switches (hybrid.Switch, time order) with the state
each left, and the target's time or the reason it was not reached; what the switches
mean for the result (the brownouts, the supply limit) is read from them afterwards.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ...hybrid import CHAIN, Automaton, Switch, Transition, at_parameters, indicator_rate
from ..brownouts import TIME_RTOL
from ..evaluate import NoOperatingPoint
from .integrators import OutOfWork, Run, Stopped
from .crossings import last_stretch
from .stretch import settled, stretch

NO_PROGRESS = 1e-12     # a state that moved less than this of its scale since the last chain has not moved


@dataclass
class Hybrid:
    """A run with modes: its samples (each with the outputs of its modes) and its switches."""
    t_hit: float | None = None
    reason: str | None = None
    ts: list = field(default_factory=list)
    xs: list = field(default_factory=list)
    zs: list = field(default_factory=list)
    ys: list = field(default_factory=list)
    switches: list[Switch] = field(default_factory=list)
    # The state each switch left: (x, z, p) in its source modes, one per switch.
    left: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    ps: list[np.ndarray] = field(default_factory=list)   # the parameters (modes) of each block kept


class Modes:
    """The automata's current modes, the time each was entered, and the parameter vector
    of the current modes.  The dwells are those of the run's parameters ``base`` (a dwell
    that is a parameter, hybrid.at_parameters: an override or a study's point moves it)."""

    def __init__(self, automata: tuple[Automaton, ...], p_names: list[str], base):
        self.automata = at_parameters(automata, p_names, base)
        self.index = [[p_names.index(n) for n in a.parameters] for a in automata]
        self.current = [a.initial for a in automata]
        self.since = [0.0] * len(automata)

    def key(self) -> tuple[str, ...]:
        return tuple(self.current)

    def p(self, base: np.ndarray) -> np.ndarray:
        q = np.array(base, dtype=float)
        for a, automaton in enumerate(self.automata):
            q[self.index[a]] = automaton.modes[self.current[a]]
        return q

    def out_of(self, a: int) -> list[Transition]:
        return [tr for tr in self.automata[a].transitions if tr.source == self.current[a]]

    def next_dwell(self, t: float) -> tuple[float, float]:
        """The earliest dwell still to end (a time event): its time and the time left to
        it (the dwell itself from the mode's entry, not a difference of times); inf if none."""
        ends = [(self.since[a] + tr.dwell, tr.dwell - (t - self.since[a])) for a in range(len(self.automata))
                for tr in self.out_of(a) if self.since[a] + tr.dwell > t]
        return min(ends, default=(math.inf, math.inf))

    def armed(self, t: float) -> list[tuple[int, str]]:
        """The guards that fire once positive: their transitions' dwells have passed."""
        return [(a, tr.guard) for a in range(len(self.automata)) for tr in self.out_of(a)
                if tr.guard is not None and self.since[a] + tr.dwell <= t]

    def clocks(self, t: float) -> tuple[float, ...]:
        """The time spent in each mode, as far as a dwell still counts it."""
        return tuple(min(t - self.since[a], max((tr.dwell for tr in self.out_of(a)), default=0.0))
                     for a in range(len(self.automata)))


def guards_fn(ev, automata) -> tuple[ca.Function, dict[tuple[int, str], int]]:
    """(x, z, p) -> (every indicator, its rate along the DAE), and each (automaton,
    indicator)'s row; built once per Evaluator and set of automata."""
    cache = ev.__dict__.setdefault("_guards", {})
    key = id(automata)
    if key not in cache:
        dae, rows, exprs = ev.dae, {}, []
        for a, automaton in enumerate(automata):
            for name, build in automaton.indicators.items():
                rows[a, name] = len(exprs)
                exprs.append(build(dae))
        g = ca.vertcat(*exprs) if exprs else ca.SX(0, 1)
        rate = indicator_rate(dae, g, dae.odes) if exprs else ca.SX(0, 1)
        cache[key] = (ca.Function("guards", [dae.xs, dae.zs, dae.ps], [g, rate]), rows, automata)
    return cache[key][:2]


class Chatter(Exception):
    pass


class Runner:
    def __init__(self, run: Run, automata, horizon: float, t_char: float, free: float):
        self.run, self.ev, self.t_char, self.free, self.horizon = run, run.ev, t_char, free, horizon
        self.mech = run.mech    # whose automata, roles and [brownout] the reasons read (several_hybrid.py: the whole)
        self.base = np.array(run.p, dtype=float)
        self.modes = Modes(automata, run.mech.dae.p_names, self.base)
        self.guards, self.rows = guards_fn(self.ev, automata)
        self.k, self.goal = run.integrators.target_index, run.mech.target.value
        self.out, self.fastest = Hybrid(), 0.0
        self.p = self.modes.p(self.base)
        self.last: dict[tuple, float] = {}      # modes -> the length of the last stretch in them
        self.guesses: dict[tuple, np.ndarray] = {}   # modes -> the last z in them (their branch)
        self.chain_before = None                # the last chain's (modes, clocks, x, t)

    def keep(self, t, X, Z, p, Y=None):
        """Samples (columns) of one set of modes, with their outputs there (Y, if known)."""
        t, X, Z = np.atleast_1d(t), np.asarray(X), np.asarray(Z)
        X, Z = (X[:, None], Z[:, None]) if X.ndim == 1 else (X, Z)
        if not t.size:
            return
        if Y is None:
            Z, Y = self.run.integrators.outputs(X.copy(), Z.copy(), p)
        self.out.ts.append(t), self.out.xs.append(X), self.out.zs.append(Z), self.out.ys.append(Y)
        self.out.ps.append(np.array(p, dtype=float))

    # The target, as stretch.py asks of it (several_hybrid.py's runner answers for each of several).
    def crossed(self, X) -> np.ndarray:
        """The samples (columns of X) at or past the target."""
        return np.flatnonzero(X[self.k] >= self.goal)

    def land(self, x0, z0, t0, past):
        """(t, x, z) on the target, from the sample (x0, z0, t0) short of it (``past``: the first beyond)."""
        return last_stretch(self.run, x0, z0, t0)

    def reached(self, t, x, z, p):
        """The target landed on at t with no guard crossed first: the run ends (None)."""
        self.keep(t, x, z, p)
        self.out.t_hit = t
        return None

    def seen(self, X):
        self.fastest = max(self.fastest, np.max(np.abs(X[self.ev.i_speed])))

    def settled(self, x, z, p) -> str | None:
        return settled(self, x, z, p)

    def values(self, x, z, p) -> np.ndarray:
        return np.array(self.guards(x, z, p)[0]).ravel()

    def positive(self, t, x, z, p) -> np.ndarray:
        """Which guards are positive just after t: by their sign, but a guard at its zero
        (within its rate times the time an event is located to) by the way it heads.  At
        a located crossing a guard written as the crossed one's negative is at its zero
        on rounding's side; it is not positive, its rate says so."""
        g, rate = (np.array(v).ravel() for v in self.guards(x, z, p))
        at_zero = np.abs(g) <= 10 * TIME_RTOL * max(t, 1e-300) * np.abs(rate)
        return np.where(at_zero, rate > 0, g > 0)

    def z_in(self, x, z, p):
        """z at x in modes p, from the guess z (else by continuation)."""
        return self.ev.at(x, p, guess=z)["z"]

    def chain(self, t, x, z, forced, sampled) -> np.ndarray:
        """The switches at t from (x, z) in the current modes, ``forced`` (automaton,
        indicator) firing first (its crossing located there, its sign rounding's); z in
        the modes the chain ends in.  ``sampled``: (x, z) is a sample already."""
        modes, out, p = self.modes, self.out, self.p
        before, fired = modes.key(), 0
        seen = set()        # the modes and clocks the chain has switched to: back at one, it goes round for ever
        while True:
            move, g = None, None
            for a in range(len(modes.automata)):
                for tr in modes.out_of(a):
                    if t < modes.since[a] + tr.dwell:
                        continue
                    if tr.guard is not None and (a, tr.guard) != forced:
                        g = self.positive(t, x, z, p) if g is None else g
                        if not g[self.rows[a, tr.guard]]:
                            continue
                    move = a, tr
                    break
                if move:
                    break
            if move is None:
                break
            if not fired and not sampled:
                self.keep(t, x, z, p)
            a, tr = move
            forced, fired = None, fired + 1
            if fired > CHAIN:
                raise Chatter(f"the modes chatter at t = {t:.6g} s: more than {CHAIN} switches at that instant "
                              f"({modes.automata[a].name}: {tr.source} -> {tr.target} among them)")
            out.switches.append(Switch(float(t), a, tr.source, tr.target))
            out.left.append((x.copy(), z.copy(), p.copy()))
            self.guesses[modes.key()] = z
            modes.current[a], modes.since[a] = tr.target, t
            p, p_was = modes.p(self.base), p
            if not np.array_equal(p, p_was):   # same parameters (a mode that only times): z as it was
                z = self.z_in(x, self.guesses.get(modes.key(), z), p)
            self.guesses[modes.key()] = z
            if (modes.key(), modes.clocks(t)) in seen:
                raise Stuck(t)
            seen.add((modes.key(), modes.clocks(t)))
        if (fired and modes.key() != before) or (not fired and not sampled):
            self.keep(t, x, z, p)
        self.p = p
        if fired:
            self._progress(t, x)
        return z

    def _progress(self, t, x):
        """A chain back to the last chain's modes, clocks and state: no progress (Stuck)."""
        now = (self.modes.key(), self.modes.clocks(t), x.copy(), t)
        before, self.chain_before = self.chain_before, now
        if before is None or before[0] != now[0]:
            return
        if not np.allclose(before[1], now[1], rtol=0, atol=1e-12 * max(t, 1e-300)):
            return
        scale = self.run.scale[:len(x)]
        if np.all(np.abs(x - before[2]) <= NO_PROGRESS * np.maximum(scale, 1e-300)):
            raise Stuck(before[3])

    def __call__(self, x, z) -> Hybrid:
        out, t = self.out, 0.0
        if not np.array_equal(self.p, self.base):   # initial modes other than the file's values
            z = self.z_in(x, z, self.p)
        self.keep(np.zeros(1), x[:, None], z[:, None], self.p)
        forced, sampled = None, True
        try:
            while True:
                self.run.p = self.p
                time_event = t > 0 and forced is None and sampled
                z = self.chain(t, x, z, forced, sampled)
                self.guesses[self.modes.key()] = z
                if time_event and self._hopeless(t, x, z):
                    return out
                ended = stretch(self, x, z, t)
                if ended is None:
                    return out
                t, x, z, forced, sampled = ended
        except OutOfWork as spent:   # the time the run got to: its last sample, past the last switch
            reached = max(t, float(out.ts[-1][-1])) if out.ts else t
            out.reason = f"not reached within {reached:.6g} s of simulated time ({len(out.switches)} switches); {spent}"
        except (Stopped, NoOperatingPoint, Chatter) as stop:
            out.reason = str(stop)
        except Stuck as stuck:
            out.reason = self._stuck(stuck.since)
        return out

    def _hopeless(self, t, x, z) -> bool:
        """Whether a brownout's outputs, off past their off_time, can never come back (the
        bus with them off is the EMF, under recovery): then the run ends with that reason."""
        from ..brownouts import never_recovers
        for a, automaton in enumerate(self.modes.automata):
            waited = all(self.modes.since[a] + tr.dwell <= t for tr in self.modes.out_of(a))
            if automaton.name == "brownout" and waited:
                why = never_recovers(self.mech, self.out, a, self.modes.current[a], (x, z, self.p))
                if why:
                    self.out.reason = why
                    return True
        return False

    def _stuck(self, since: float) -> str:
        from ..brownouts import no_progress   # the roboRIO's words for its own automaton
        last = self.out.switches[-1]
        automaton = self.modes.automata[last.automaton]
        if automaton.name == "brownout":
            return no_progress(self.mech, self.out, last.automaton)
        shown = ", ".join(f"{a.name} {m}" for a, m in zip(self.modes.automata, self.modes.current))
        return (f"the mechanism makes no progress: at t = {last.t:.6g} s its modes ({shown}) switch back to where "
                f"they were at t = {since:.6g} s with the state unmoved, and would repeat so for ever")


class Stuck(Exception):
    def __init__(self, since: float):
        super().__init__(since)
        self.since = since


def hybrid(run: Run, start, horizon: float, t_char: float, automata=None) -> Hybrid:
    """From rest (the Start ``start``, start.py) to the target under ``automata`` (the
    mechanism's by default); the first window no longer than ten times the time to a
    position target at the acceleration at rest (as transient.py's)."""
    target, accel = run.mech.target, start.outputs["accel"]
    if target.kind == "position" and accel > 0:
        horizon = min(horizon, 10 * math.sqrt(2 * target.value / accel))
    automata = run.mech.automata if automata is None else automata
    out = Runner(run, automata, horizon, t_char, start.free)(run.ev.state(), start.z)
    if out.t_hit is not None:
        out.reason = None
    elif out.reason is None:
        out.reason = "the run ended short of the target"
    return out
