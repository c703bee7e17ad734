"""What the views of a several-target run (several.py) share, built or computed once for all
of them: they are the same DAE, so the windows' IDAS is one Function, and a window one view
integrates (a peak refined between two samples of the battery's current, every view's
figure) is the same call, with the same answer, for another."""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from ..mechanism import Mechanism
from .evaluate import Evaluator
from .idas.integrators import Integrators, Run


class ViewIntegrators(Integrators):
    """A view's integrators: the windows integrate the whole DAE whichever target a view
    follows, so every view's are the first view's (one IDAS built, not one a view)."""

    def __init__(self, mech: Mechanism, ev: Evaluator, rtol: float, like: Integrators | None = None):
        super().__init__(mech, ev, rtol)
        self.like = like

    @cached_property
    def window(self) -> ca.Function:
        return self.like.window if self.like is not None else Integrators.window.func(self)

    @cached_property
    def short_window(self) -> ca.Function:
        return self.like.short_window if self.like is not None else Integrators.short_window.func(self)


@dataclass
class SharedRun(Run):
    """A view's Run whose integrator calls are remembered for the others' (``memo``, one
    dict for a run's views): the same Function on the same inputs is answered from there,
    and counts the steps and calls it took as if made again, so the work budget runs out
    exactly where it did.  A failed call is not remembered (it raises again)."""
    memo: dict = field(default_factory=dict, repr=False)

    def call(self, integrator, x, z, extra_x, extra_p, t_at, budgeted=True):
        key = (id(integrator), t_at, budgeted,
               *(np.asarray(a, dtype=float).tobytes() for a in (x, z, extra_x, extra_p, self.p, self.scale)))
        hit = self.memo.get(key)
        if hit is None:
            steps, calls = self.steps, self.calls
            out = Run.call(self, integrator, x, z, extra_x, extra_p, t_at, budgeted)
            self.memo[key] = (integrator, out, self.steps - steps, self.calls - calls)  # the Function held: its id stays its own
            return tuple(a.copy() for a in out)
        if budgeted:
            self.check_budget(t_at)
        _, out, steps, calls = hit
        self.steps += steps
        self.calls += calls
        return tuple(a.copy() for a in out)
