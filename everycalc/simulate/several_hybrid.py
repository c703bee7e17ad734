"""Several targets in one run with modes switched at events: a [brownout] on the shared
supply, a controller's lower supply limit, a drivetrain's slip latch (hybrid.py's automata).

The compiled loop takes such runs (several_compiled.py, whose samples become a SeveralRun by
``result`` below); here is the run it cannot finish: IDAS's interpreter of the automata
(idas/events.py, idas/stretch.py), the one a one-target run with modes takes, over the whole
DAE: every automaton of the mechanism in its mode, the events merged in time order.  What differs is the target: there are several,
and reaching one ends nothing.  SeveralRunner answers stretch.py's questions about it for
every target still open: the first sample past any of them, the landing on the earliest
crossed (its own view's last stretch, in the modes in force), and, landed, the run goes on
from there as from a sample; it ends when every target is reached or has settled short of
it.  A run that stops (no progress: a roboRIO browning out at every re-enable; the work
budget spent) ends every open target with that reason.

Each target's figures are those of the samples and events up to its time, its own view's
outputs at each (its motors, the battery's total current, the bus), as a one-target run
with modes gives them.  What the switches mean is read per target from the switches up to
its time: the brownouts of its supply's automaton, its own controller's supply limit
(transient.supply_limit, report_supply.py), the slip of a latch on its own drive; and per
supply, every brownout over the whole run.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..hybrid import intervals
from .brownouts import Brownout, _acted, _bus_of, acted_note, note as brownout_note, run_off_time, under_in_stretches
from .evaluate import BUS, MOTOR, SUPPLY
from .extremes.peaks import refine_stretches as _span
from .idas.crossings import last_stretch
from .idas.events import Runner
from .several_result import SeveralRun, SupplyFigures
from .several_supply import held as supply_held, held_function, lower_limit_automaton
from ..report_supply import held_from_switches
from .transient import Transient


class SeveralRunner(Runner):
    """events.Runner over the whole DAE for the open targets of a several-target run
    (``sim``: its SeveralSimulator; ``runs`` each view's SharedRun; ``reasons`` the targets
    ended already, by index, filled in as more end)."""

    def __init__(self, sim, runs, starts, horizon, t_char, reasons):
        super().__init__(runs[0], sim.mech.automata, horizon, t_char, max(s.free for s in starts))
        self.mech, self.sim, self.runs = sim.mech, sim, runs
        self.ks = [i.target_index for i in sim.integrators]
        self.goals = [v.target.value for v in sim.views]
        self.frees = [s.free for s in starts]
        self.hits: dict[int, float] = {}
        self.reasons = reasons
        self.fastests = np.zeros(len(runs))
        self.landed = None

    def open(self) -> list[int]:
        return [i for i in range(len(self.runs)) if i not in self.hits and i not in self.reasons]

    @property
    def ps(self) -> list[np.ndarray]:
        """The parameters (modes) of each block of samples kept."""
        return self.out.ps

    def crossed(self, X) -> np.ndarray:
        firsts = [c[0] for c in (np.flatnonzero(X[self.ks[i]] >= self.goals[i]) for i in self.open()) if c.size]
        return np.array([min(firsts)]) if firsts else np.zeros(0, dtype=int)

    def land(self, x0, z0, t0, past):
        """The earliest landing among the open targets past at ``past``, each by its own
        view's last stretch in the current modes."""
        best = None
        for i in self.open():
            if past[self.ks[i]] >= self.goals[i]:
                run = self.runs[i]
                run.p = self.p
                t, x, z = last_stretch(run, x0, z0, t0)
                if best is None or t < best[0]:
                    best = (t, x, z, i)
        self.landed = best[3]
        return best[:3]

    def reached(self, t, x, z, p):
        """A target landed on: kept, and the run goes on from there (as from a sample) while any is open."""
        self.keep(t, x, z, p)
        self.hits[self.landed] = float(t)
        return (t, x, z, None, True) if self.open() else None

    def seen(self, X):
        for i in self.open():
            self.fastests[i] = max(self.fastests[i], np.max(np.abs(X[self.sim.evs[i].i_speed])))

    def settled(self, x, z, p) -> str | None:
        for i in self.open():
            why = self.sim._settled(i, x, z, p, self.fastests[i], self.t_char, self.frees[i])
            if why:
                self.reasons[i] = why
        return None if self.open() else "every target is reached or settled short of it"


def first_window(sim, starts, horizons) -> float:
    """The longest of the targets' first windows, but no longer than ten times the time to
    the nearest position target at its acceleration at rest (as events.hybrid's)."""
    horizon = max(h for h, _ in horizons)
    for view, start in zip(sim.views, starts):
        accel = start.outputs["accel"]
        if view.target.kind == "position" and accel > 0:
            horizon = min(horizon, 10 * math.sqrt(2 * view.target.value / accel))
    return horizon


def run_hybrid(sim, runs, starts, x, z, reasons, horizons):
    """The run from rest (x, z) under the mechanism's automata: a SeveralRun."""
    t_char = max(t for _, t in horizons)
    runner = SeveralRunner(sim, runs, starts, first_window(sim, starts, horizons), t_char, reasons)
    out = runner(x, z)
    for i in runner.open():   # the run stopped short of them: why
        reasons[i] = out.reason or "the run ended short of the target"
    return result(sim, runs, runner, out)


def _clip(spans, until):
    """Intervals [start, end] up to ``until``: those started by then, an end after it None (not over then)."""
    return [[s, e if e is not None and e <= until else None] for s, e in spans if s <= until]


def latches_of(sim, i) -> list[int]:
    """The slip latches (automaton indices) on target i's own drive: those whose slip speed
    moves with its body's speed."""
    dae, ev = sim.dae, sim.evs[i]
    found = []
    for a, automaton in enumerate(sim.mech.automata):
        if automaton.name == "slip" and ca.depends_on(automaton.indicators["caught_up"](dae), dae.x[ev.i_speed]):
            found.append(a)
    return found


def result(sim, runs, runner, out, span=None, acted=None):
    """The SeveralRun of the run ``out`` (``runner``: its hits, reasons and each block's
    parameters), each view's samples up to its time by ``span`` (_span's arguments and answer;
    _span where None), each brownout automaton's intervals by ``acted`` (brownouts._acted's).
    What depends on the mechanism alone (its functions) is built once a simulator."""
    span, acted = span or _span, acted or _acted
    mech = sim.mech
    built = sim.__dict__.setdefault("_result_parts", {})
    t, X, Z = np.concatenate(out.ts), np.hstack(out.xs), np.hstack(out.zs)
    hits, reasons = runner.hits, runner.reasons
    end = max(hits.values()) if len(hits) == len(sim.views) else float(t[-1])
    # Each brownout automaton's intervals, by the bus it watches.
    brownouts = {a: acted(mech, out, a) for a, automaton in enumerate(mech.automata) if automaton.name == "brownout"}
    by_bus = {_bus_of(mech, mech.automata[a]): a for a in brownouts}
    transients, spans = {}, {}
    for i, (name, run, view, ev) in enumerate(zip(sim.names, runs, sim.views, sim.evs)):
        until = hits.get(i, end)
        ti, Xi, Zi, Yi, groups = span(run, out, runner.ps, until, i == 0)
        spans[i] = (until, Yi)
        traces = {"time": ti, "position": Xi[ev.i_pos], "speed": Xi[ev.i_speed],
                  "motor_current": Yi[MOTOR], "supply_current": Yi[SUPPLY], "bus_voltage": Yi[BUS]}
        a = by_bus.get(view.supply.bus)
        mine = [] if a is None else [Brownout(s, e, b.min_bus_voltage) for (s, e), b in
                                     zip(_clip([[b.start, b.end] for b in brownouts[a]], until), brownouts[a])]
        off_time = run_off_time(mech, runner.ps[0] if runner.ps else None, a)   # the run's: a parameter
        notes = list(dict.fromkeys(run.notes + runs[0].notes)) + (
            [acted_note(mech.brownout, mine, off_time)] if mine else [])
        if mech.brownout is None:   # where its supply's bus was under the roboRIO's level, as without modes
            mine = under_in_stretches(run, ti, Xi, Zi[:, :len(ti)], Yi, groups)
            notes += [brownout_note(mine)] if mine else []
        latches = built["latches", i] if ("latches", i) in built else built.setdefault(("latches", i),
                                                                                         latches_of(sim, i))
        slip = None if not latches else sorted(
            (iv for a_ in latches for iv in _clip(intervals(out.switches, a_, mech.automata[a_]), until)),
            key=lambda iv: iv[0])
        switches = [s for s in out.switches if s.t <= until]
        transients[name] = Transient(
            hits.get(i), i in hits, None if i in hits else reasons.get(i), float(Xi[ev.i_speed, -1]),
            float(np.max(np.abs(Yi[MOTOR]))), float(np.max(np.abs(Yi[SUPPLY]))), float(np.min(Yi[BUS])),
            traces, notes, None, mine, switches, slip=slip)
        held = built["held", i] if ("held", i) in built else built.setdefault(("held", i), held_function(mech, view))
        if held is not None:
            transients[name].supply_limit = supply_held(run, held, ti, Xi, Zi, groups)
        elif (lower := lower_limit_automaton(mech, view)) is not None:   # its automaton's switches say it all
            transients[name].supply_limit = held_from_switches(transients[name], lower, mech.automata[lower])
    supplies = {}
    for s in mech.roles.supplies:
        on = [i for i, v in enumerate(sim.views) if v.supply.component == s.component]
        if not on:
            supplies[s.component] = SupplyFigures(None, None)
            continue
        # A view whose span is the run's has its supply's rows refined already.
        whole = next((i for i in on if spans[i][0] == end), None)
        Y = spans[whole][1] if whole is not None else span(runs[on[0]], out, runner.ps, end, on[0] == 0)[3]
        a = by_bus.get(s.bus)
        listed = None if mech.brownout is None else [] if a is None else [
            Brownout(b.start, b.end if b.end is None or b.end <= end else None, b.min_bus_voltage)
            for b in brownouts[a] if b.start <= end]
        supplies[s.component] = SupplyFigures(float(np.max(np.abs(Y[SUPPLY]))), float(np.min(Y[BUS])), listed)
    return SeveralRun(transients, supplies, {"time": t, "x": X, "z": Z})
