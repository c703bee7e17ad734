"""When a run's supply current limit held: transient.supply_limit in the JSON, a note in the table.

The limit holds where the supply current the controller would draw without it is above
it (count x supply_current_limit for a group of motors, one controller each).  The
samples say between which two the limit took hold or let go; there the motion from the
first is integrated again over the step and the crossing found on it, with the current
solved from the DAE at each trial, so the times do not depend on the output grid.  A
mechanism whose state is more than its position and speed gets the samples' times.
"""
from __future__ import annotations

import numpy as np

# The supply limit times this: no limit at all, for the current drawn without it.
LIFTED = 1e6


def supply_limit_held(result) -> dict | None:
    """{"held": [[start, end], ...], "lower_limit_from": t, "lower_limit_until": t}, or None
    for a mechanism without a supply limit (its JSON stays as it was).  The end of an
    interval still held when the run ends is the run's end.  With a lower limit the run's
    switches say it all (held_from_switches); without one the two times are null."""
    mech = result.mechanism
    ctls = [c for c in mech.roles.controllers if c.supply_current_limit]
    tr = result.transient
    if len(ctls) != 1 or len(mech.roles.controllers) != 1:
        return None
    if tr.supply_limit is not None:   # a target of several: read on the whole run (simulate/several_supply.py)
        return tr.supply_limit
    timed = [a for a, automaton in enumerate(mech.automata) if automaton.name == "supply_limit"
             and automaton.parameters[0].startswith(ctls[0].component + ".")]
    if timed:
        return held_from_switches(tr, timed[0], mech.automata[timed[0]])
    exact = len(mech.dae.x_names) == 2   # else: to the samples (the sample after each change)
    out = {"held": [], "lower_limit_from": None, "lower_limit_until": None}
    t = tr.traces.get("time")
    if t is None or len(t) < 2:
        return out
    from .hybrid import sampled_intervals
    from .simulate.evaluate import Evaluator   # here: report.py is imported before the engine is needed
    from scipy.integrate import solve_ivp      # here: only a run with a supply limit needs them
    from scipy.optimize import brentq
    dae, ctl = mech.dae, ctls[0]
    p = dae.parameters() if result.parameters is None else np.asarray(result.parameters, dtype=float)
    names = dae.p_names
    count = p[names.index(next(m for m in mech.roles.motors if m.component == ctl.motor).count)]
    limit = count * p[names.index(ctl.supply_current_limit)]
    ev = Evaluator(mech)
    # The limit holds where the supply current the controller would draw without it (the
    # same state, the same stator limit, the bus solved anew) is above it: a crossing with
    # a slope, where the limited current's own approach to the limit has a rounded corner.
    free = p.copy()
    free[names.index(ctl.supply_current_limit)] *= LIFTED
    pos, speed = np.asarray(tr.traces["position"]), np.asarray(tr.traces["speed"])
    outs, z = [], None
    for s, v in zip(pos, speed):
        o = ev.at(ev.state(s, v), free, guess=z)
        z = o["z"]
        outs.append(o)
    held = np.array([o["supply_current"] > limit for o in outs])

    def excess(x, guess):
        return ev.at(x, free, guess=guess)["supply_current"] - limit

    def edge(k):
        """The time between samples k and k+1 where held changes: the motion from sample k
        integrated again over the step (DOP853, 1e-12) and the crossing found on it."""
        if not exact:
            return float(t[k + 1])
        def rhs(_, y):
            return [y[1], ev.at(ev.state(y[0], y[1]), p, guess=outs[k]["z"])["accel"]]
        run = solve_ivp(rhs, (t[k], t[k + 1]), [pos[k], speed[k]], method="DOP853", rtol=1e-12,
                        atol=1e-12 * max(abs(pos[k + 1]), abs(speed[k + 1]), 1e-300), dense_output=True)
        g = lambda tau: excess(ev.state(*run.sol(tau)), outs[k]["z"])  # noqa: E731
        a, b = g(t[k]), g(t[k + 1])
        if not (a * b < 0):   # held changed on rounding alone: the sample's side
            return float(t[k + 1])
        return float(brentq(g, t[k], t[k + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps))
    out["held"] += _without(sampled_intervals(held, t, edge), tr.brownouts if mech.brownout else [])
    return out


def _without(spans: list[list], off) -> list[list]:
    """The intervals ``spans`` less those a [brownout] had the outputs off (``off``: Brownouts,
    an end None to the end of the run): off, a controller draws no supply current and its
    command, a neutral output, would draw none, so the limit does not hold there
    (mechanism/supply_limit.py).  The samples' values are read at the file's modes, outputs on."""
    for b in off:
        cut = []
        for start, end in spans:
            if b.start > start:
                cut.append([start, min(end, b.start)])
            if b.end is not None and b.end < end:
                cut.append([max(start, b.end), end])
        spans = [[s, e] for s, e in cut if e > s]
    return spans


def held_from_switches(tr, a: int, automaton) -> dict:
    """The held intervals (the modes "holding" and "lower", hybrid.intervals) and the first
    interval of the lower limit in force, from the run's switches (mechanism/supply_limit.py)."""
    from .hybrid import intervals
    t = tr.traces.get("time")
    end = float(t[-1]) if t is not None and len(t) else None
    held = [[float(s), float(e) if e is not None else end] for s, e in intervals(tr.switches, a, automaton)]
    mine = [s for s in tr.switches if s.automaton == a]
    into = next((k for k, s in enumerate(mine) if s.target == "lower"), None)
    until = None if into is None else next((s.t for s in mine[into + 1:] if s.source == "lower"), None)
    return {"held": held, "lower_limit_from": None if into is None else float(mine[into].t),
            "lower_limit_until": None if until is None else float(until)}


def note(held: dict | None) -> list[str]:
    if not held or not held["held"]:
        return [] if held is None else ["the supply current limit never held"]
    spans = ", ".join(f"{a:.4g} s to {b:.4g} s" for a, b in held["held"])
    lower = held.get("lower_limit_from")
    if lower is None:
        return [f"the supply current limit held from {spans}"]
    until = held.get("lower_limit_until")
    return [f"the supply current limit held from {spans}; the lower limit took over at {lower:.4g} s"
            + (f" and gave way to the upper again at {until:.4g} s" if until is not None else
               " and was still in force at the end")]


def lower_limit_rows(result) -> list[tuple[str, str]]:
    """The table's row for a run with a lower supply limit (mechanism/supply_limit.py): when
    it was in force.  None for any other run, so their tables stay as they were."""
    if not any(a.name == "supply_limit" for a in result.mechanism.automata):
        return []
    held = supply_limit_held(result)
    if held is None:
        return []
    start, end = held["lower_limit_from"], held["lower_limit_until"]
    if start is None:
        return [("lower supply limit in force", "never")]
    return [("lower supply limit in force", f"{start:.4g} s to " + (f"{end:.4g} s" if end is not None else "the end"))]
