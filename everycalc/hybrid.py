"""Modes switched at events: the hybrid part of a mechanism, one description for every engine.

A mechanism is one flat DAE plus zero or more automata.  An automaton owns some of
the DAE's parameters (its *mode parameters*, e.g. each controller's ``enabled``,
components/modes.py): each of its modes gives them fixed values, so within a mode
the DAE is smooth and any engine integrates it as it integrates a mechanism without
modes.  Between modes the automaton moves at events:

  - a transition leaves ``source`` for ``target`` when its ``guard`` indicator is
    positive (a state event: the indicator's zero crossing, located exactly), but not
    before ``dwell`` seconds have passed in ``source`` (a time event); with no guard
    it fires when the dwell ends, with a guard positive already then it fires then.
    A dwell that is a parameter of the DAE (``dwell_parameter``: a supply limit's
    supply_current_lower_time, a brownout's off_time) is that parameter's value in the
    run's parameter vector, read when the run starts (``at_parameters``, and in C the
    table's parameter row), so an override, a study's point or an FMU's start value moves
    it; ``dwell`` is then the file's value, for a reader of the automaton alone;
  - the first transition listed that may fire, fires; at a switch the state x is
    kept, the algebraic unknowns z are solved again with the new mode's parameters,
    and the transitions of the new mode are checked at once (a chain of instantaneous
    switches, bounded by CHAIN);
  - several automata run side by side, each in its own mode; their events are merged
    in time order.

An indicator is a scalar expression of the flat DAE's x, z and p (built from the
DAE's symbols once it is flat, so it reads any variable by its inspect name): a
brownout's is ``voltage - bus`` while enabled, ``bus - recovery`` while off.  The
same table drives IDAS's windows (simulate/idas/events.py), the compiled loop (C,
compiled/loop.c) and the FMU (its event indicators in Model Exchange, its own steps
in Co-Simulation), so a mode means the same thing everywhere.

What each automaton reports (the intervals a mode was in force, for the result's
JSON: ``transient.brownouts``, ``transient.supply_limit``, ``transient.slip``) is
named by ``report``: the modes whose intervals the result lists; two intervals that
meet (a switch out of the mode and straight back at one time) are one.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

import casadi as ca

CHAIN = 8          # instantaneous switches allowed at one time before the run says it chatters


@dataclass(frozen=True)
class Transition:
    source: str                 # the mode it leaves
    target: str                 # the mode it enters
    guard: str | None = None    # an indicator of the automaton: fires when it is > 0; None: the dwell alone
    dwell: float = 0.0          # s: the least time spent in ``source`` before it may fire
    dwell_parameter: str | None = None  # the DAE parameter whose value is the dwell; None: ``dwell``


@dataclass(frozen=True)
class Automaton:
    name: str                               # "brownout", "supply_limit", "slip": the result's key
    parameters: tuple[str, ...]             # the DAE's mode parameters, by name
    modes: dict[str, tuple[float, ...]]     # mode -> the parameters' values in it
    initial: str
    transitions: tuple[Transition, ...]
    # indicator name -> the expression, built from the flat DAE once it exists
    indicators: dict[str, Callable] = field(default_factory=dict)   # name -> (dae) -> ca.SX scalar
    report: tuple[str, ...] = ()            # the modes whose intervals the result lists

    def __post_init__(self):
        for mode, values in self.modes.items():
            if len(values) != len(self.parameters):
                raise ValueError(f"automaton {self.name}: mode {mode} gives {len(values)} values "
                                 f"for {len(self.parameters)} parameters")
        names = set(self.modes)
        for t in self.transitions:
            if t.source not in names or t.target not in names:
                raise ValueError(f"automaton {self.name}: transition {t.source} -> {t.target} names an unknown mode")
            if t.guard is not None and t.guard not in self.indicators:
                raise ValueError(f"automaton {self.name}: transition {t.source} -> {t.target} has no indicator {t.guard}")
        if self.initial not in names:
            raise ValueError(f"automaton {self.name}: initial mode {self.initial} is not one of its modes")


def at_parameters(automata: tuple[Automaton, ...], p_names: list[str], p) -> tuple[Automaton, ...]:
    """``automata`` with each dwell that is a parameter set to its value in ``p`` (the run's
    parameter vector, named by ``p_names``): what the Python engines step by."""
    def resolved(t: Transition) -> Transition:
        if t.dwell_parameter is None:
            return t
        return replace(t, dwell=float(p[p_names.index(t.dwell_parameter)]))
    return tuple(a if all(t.dwell_parameter is None for t in a.transitions)
                 else replace(a, transitions=tuple(resolved(t) for t in a.transitions)) for a in automata)


def indicator_function(dae, automata: tuple[Automaton, ...]) -> tuple[ca.Function, list[tuple[int, str]]]:
    """(x, z, p) -> every indicator of every automaton, one column; with the list of
    (automaton index, indicator name) giving each row.  The one function every engine
    evaluates (the compiled loop and the FMU get it generated as C)."""
    rows, exprs = [], []
    for a, automaton in enumerate(automata):
        for name, build in automaton.indicators.items():
            rows.append((a, name))
            exprs.append(build(dae))
    out = ca.vertcat(*exprs) if exprs else ca.SX(0, 1)
    return ca.Function("indicators", [dae.xs, dae.zs, dae.ps], [out]), rows


def indicator_rate(dae, g, xdot):
    """The rate of the indicators g (expressions of the flat DAE) along the DAE where the
    states move at xdot, z following x through the loop: the one definition the engines'
    searches for a crossing hidden inside a step read (IDAS's with xdot the odes,
    idas/events.guards_fn; the C's with its steps' end stages, automata_table.indicator_rates)."""
    from .simulate.algebra import along_the_loop   # here: simulate imports this module
    return along_the_loop(dae, g, dae.xs, xdot)


@dataclass(frozen=True)
class Switch:
    """One event of a run: automaton ``automaton`` (its index in mech.automata) left
    ``source`` for ``target`` at time ``t``.  Every engine returns its run's switches in
    time order; the result's intervals are read from them (``intervals``)."""
    t: float
    automaton: int
    source: str
    target: str


def sampled_intervals(on, t, edge) -> list[list]:
    """The intervals [start, end] where a condition held, from its value ``on[k]`` at the samples
    ``t[k]`` of a run without its modes (a plain supply limit's hold): each change between
    samples k and k+1 at ``edge(k)``; one still holding at the end closes at the last sample."""
    out, start = [], float(t[0]) if on[0] else None
    for k in range(len(t) - 1):
        if on[k + 1] != on[k]:
            at = edge(k)
            if on[k + 1]:
                start = at
            else:
                out.append([start, at])
                start = None
    if start is not None:
        out.append([start, float(t[-1])])
    return out


def intervals(switches: list[Switch], index: int, automaton: Automaton) -> list[list]:
    """The intervals [start, end] that automaton ``index`` spent in its ``report`` modes
    (end None: still in one when the run ended); intervals that meet are one."""
    out: list[list] = []
    inside = automaton.initial in automaton.report
    if inside:
        out.append([0.0, None])
    for s in switches:
        if s.automaton != index:
            continue
        entering, leaving = s.target in automaton.report, s.source in automaton.report
        if entering and not inside:
            if out and out[-1][1] == s.t:
                out[-1][1] = None      # back at once: the interval goes on
            else:
                out.append([s.t, None])
        elif leaving and not entering and inside:
            out[-1][1] = s.t
        inside = entering or (inside and not leaving)
    return out
