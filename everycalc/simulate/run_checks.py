"""The checks a run's result gets: states no solution can have, unknowns rounding blurs, a
target the motion only creeps up to (transient.py's Simulator reads them)."""
from __future__ import annotations

import math

import numpy as np

from ..mechanism import Mechanism
from .evaluate import BUS
from .idas.integrators import show

BLURRED, UNRESOLVED = 1e-8, 1e-3  # an unknown resolved only to this of its size: a note; not followed
SENSITIVE = 100         # d(ln time)/d(ln target) above which a result says the time is sensitive


def _unphysical(t, X, Y) -> tuple[int, str | None]:
    """The first sample no solution of the model can have, and why: figures that are
    not finite, a bus at or below zero volts (the spurious root of the controller's
    power balance, v_bus * i_bus = v_out * i_out, when regenerating)."""
    if np.isfinite(X).all() and np.isfinite(Y).all() and Y[BUS].min() > 0:  # every solve: the quick test first
        return len(t), None
    bad = np.flatnonzero(~np.all(np.isfinite(np.vstack([X, Y])), axis=0) | (Y[BUS] <= 0))
    if bad[0] == 0:
        return 0, "the model has no finite state at rest with these figures"
    return int(bad[0]), (f"the integrator left the model's physical states at t = {t[bad[0]]:.6g} s (bus voltage "
                   f"{Y[4, bad[0]]:.4g} V): the solver cannot follow this model there")


def _blurred(dae, start) -> tuple[float, str] | None:
    """The algebraic unknown rounding resolves worst, relative to its size at rest, and its
    name, if past BLURRED (the resolution is a first-order bound: rounding.py)."""
    if not start.z.size:
        return None
    size = np.abs(start.z)
    # This runs every solve: no errstate.  A zero size (nothing to blur) counts 0, and so
    # does a size that is not finite (a broken state, which the run's checks report).
    rel = np.divide(start.resolution, size, out=np.zeros(len(size)), where=(size > 0) & np.isfinite(size))
    if not np.nanmax(rel) > BLURRED:
        return None
    j = int(np.nanargmax(rel))
    return float(rel[j]), dae.z_names[j]


def _first_order_time(target: float, v_run: float, tau: float) -> float:
    """The time a first-order approach to v_run (time constant tau) from rest takes to
    cover ``target``: x(t) = v_run (t - tau (1 - exp(-t/tau))), by bisection; for t << tau
    the bracket is summed as its series (u^2/2 - u^3/6 ...), which the difference loses."""
    def x(t):
        u = t / tau
        bracket = sum((-u) ** k / math.factorial(k) for k in range(2, 14)) if u < 1e-2 else u + math.expm1(-u)
        return v_run * tau * bracket
    lo, hi = 0.0, target / v_run + tau + math.sqrt(2 * target * tau / v_run)
    while hi - lo > 1e-12 * hi:
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if x(mid) < target else (lo, mid)
    return (lo + hi) / 2


def _conditioning(mech: Mechanism, t_hit: float, rate: float) -> list[str]:
    """A target the motion only creeps up to (just below a peak, or the speed it
    settles at) makes the time ill-conditioned: d(ln t)/d(ln target) =
    target / (rate * t).  Past SENSITIVE, say so: the figure moves with any change
    in the model (and carries kappa times the integrator's relative error)."""
    target = mech.target
    kappa = target.value / (rate * t_hit) if rate > 0 and t_hit > 0 else np.inf
    if kappa <= SENSITIVE:
        return []
    rate_shown = show(mech, rate, "speed") + ("" if target.kind == "position" else " per s")
    return [f"the {target.key} only creeps up to the target ({rate_shown} there): the time is "
            f"ill-conditioned, d(ln time)/d(ln target) = {kappa:.3g}, so it carries that many times "
            "any relative error in the model's figures"]
