"""Steady-state figures: the spreadsheet calculators' numbers, from the same DAE.

Free speed is the seed's eq 23 (motor free speed through the gearing, nominal
voltage); the others are solved from the full model at the start position, so
battery resistance, the current limit and traction are in force.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from ..mechanism import Mechanism
from .evaluate import Evaluator, NoOperatingPoint, quiet


@dataclass
class SteadyState:
    """SI figures; speeds in m/s or rad/s, loads in N or N*m, currents per motor in A."""
    free_speed: float
    adjusted_speed: float
    loaded_speed: float | None
    loaded_current: float | None
    stall_load: float | None
    traction_limited_current: float | None
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("notes")
        return d


@quiet
def steady_state(mech: Mechanism, p: np.ndarray | None = None, ev: Evaluator | None = None,
                 check: bool = True) -> SteadyState:
    """The steady-state figures at parameters p (the file's by default; a vector given
    whole gets the file's range checks unless ``check`` is False, as Simulator.run)."""
    ev = ev or Evaluator(mech)
    p = mech.dae.parameters() if p is None else mech.dae.checked(p) if check else np.asarray(p, dtype=float)
    free = float(ev.free_fn(p))
    adjusted = mech.speed_loss_constant * free
    try:
        z_rest = ev.z_at_rest(p)
    except NoOperatingPoint as e:
        return SteadyState(free, adjusted, None, None, None, None, [f"{e} at rest"])
    stall = ev.at(ev.state(), p, z_rest)
    notes = []
    traction_current = None
    if mech.traction:
        if stall["slip"] > 1e-9:
            traction_current = stall["motor_current"]
        else:
            notes.append("traction never limits: the drive stalls before the wheels slip")

    loaded, loaded_current = None, None
    try:
        loaded = running_speed(ev, p, free, stall["accel"], z_rest)
        if loaded is None:
            notes.append("the load keeps accelerating the mechanism: no running speed")
        elif loaded == 0.0:
            notes.append("the load is at or above the stall load: the mechanism does not move")
        else:
            loaded_current = ev.at(ev.state(speed=loaded), p, guess=z_rest)["motor_current"]
    except NoOperatingPoint as e:
        notes.append(f"no running speed: {e} before the load balances the drive")
    if ca.depends_on(mech.dae.odes, mech.dae.expr(mech.position)):
        notes.append("the load changes with position: loaded speed and current are at the start position")
    return SteadyState(free, adjusted, loaded, loaded_current, stall["effort"], traction_current, notes)


def running_speed(ev: Evaluator, p: np.ndarray, free: float, accel_at_rest: float, z_rest) -> float | None:
    """Running speed: where the acceleration at the start position falls to zero.

    The drive's output falls with speed (motor curve, flat at a current limit or
    a traction cap), so the acceleration is monotone and bisection is safe
    across the corners where Newton's method would stall.
    """
    if accel_at_rest <= 0:
        return 0.0
    accel = lambda v: ev.at(ev.state(speed=v), p, guess=z_rest)["accel"]  # noqa: E731
    lo, hi = 0.0, 1.5 * free
    for _ in range(60):
        if accel(hi) < 0:
            break
        lo, hi = hi, 2 * hi
    else:
        return None
    while hi - lo > 1e-13 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if accel(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)
