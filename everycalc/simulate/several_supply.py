"""When a controller's supply current limit held in a run of several targets:
transient.supply_limit of its target (report_supply.py reads it from here).

A one-target run reads it from its own position and speed (report_supply.py: the supply
current drawn without the limit, the bus solved anew), which a view of a several-target
run cannot: the bus is every mechanism's, so the state is the whole DAE's.  Here the limit
holds where the supply current the controller's command would draw (duty x bus, within
its stator limit, at the bus as it is: mechanism/supply_limit.py's reading, the lower
limit automaton's "holds") is above the limit, read on the run's own samples; between two
samples on either side the crossing is located on a re-integration from the first
(brownouts.crossing_of, the indicator's rate along the DAE as Newton's derivative), so
the times are the model's, not the grid's.  With a lower limit the run's switches say it
all (report_supply.held_from_switches).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..mechanism.supply_limit import _count, commanded_supply_current
from ..hybrid import sampled_intervals
from .algebra import along_the_loop
from .brownouts import crossing_of


def lower_limit_automaton(mech, view) -> int | None:
    """The index in mech.automata of the view's controller's lower supply limit, or None."""
    ctl = view.controller
    return next((a for a, automaton in enumerate(mech.automata) if automaton.name == "supply_limit"
                 and automaton.parameters[0].startswith(ctl.component + ".")), None) if ctl.supply_current_limit else None


def held_function(mech, view) -> ca.Function | None:
    """(x, z, p) -> (the command's supply current over the limit, its rate along the DAE) for
    the view's controller; None where it has no supply limit, or a lower one (its automaton's)."""
    ctl = view.controller
    if not ctl.supply_current_limit or lower_limit_automaton(mech, view) is not None:
        return None
    dae, motor = mech.dae, view.roles.motors[0]
    excess = commanded_supply_current(ctl, motor)(dae) - _count(dae, ctl, motor) * dae.expr(ctl.supply_current_limit)
    return ca.Function("supply_held", [dae.xs, dae.zs, dae.ps],
                       [excess, along_the_loop(dae, excess, dae.xs, dae.odes)])


def held(run, fn, t, X, Z, groups) -> dict:
    """transient.supply_limit of samples (t, X, Z) in ``groups``: (first, last + 1, p) index
    ranges of one set of modes each (a run without modes: one)."""
    of = np.empty(len(t), dtype=int)
    for k, (lo, hi, _) in enumerate(groups):
        of[lo:hi] = k
    values = np.array([float(fn(X[:, j], Z[:, j], groups[of[j]][2])[0]) for j in range(len(t))])
    on = values > 0

    def edge(j):
        """Where it changes between samples j and j + 1: located, or at j + 1 (a jump, another mode)."""
        if t[j + 1] <= t[j] or of[j] != of[j + 1]:
            return float(t[j + 1])
        run.p = groups[of[j]][2]
        found = crossing_of(run, float(t[j]), X[:, j], Z[:, j], float(t[j + 1] - t[j]),
                            lambda x, z, p: tuple(float(v) for v in fn(x, z, p)), values[j], values[j + 1])
        return float(found[0]) if found is not None else float(t[j + 1])
    return {"held": sampled_intervals(on, t, edge), "lower_limit_from": None, "lower_limit_until": None}
