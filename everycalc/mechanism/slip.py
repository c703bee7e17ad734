"""The slip latch of a traction clamp with static and kinetic friction (components/slip.py) as
hybrid.py's automaton, one per such clamp.

Modes: "grip" (the static level holds the two sides together), "slip" (the drive side ahead,
passing the kinetic level forwards) and "slip_back" (behind it, backwards).  The wheel breaks
loose when the grip law's trial torque (at zero slip the torque needed to grip: with the drive
side massless, the drive's at the ground speed) passes the static level either way; it grips
again when the two sides' speeds meet.  The intervals reported (``transient.slip``) are those in
either slip mode.
"""
from __future__ import annotations

from ..components.slip import SlipLatchClampBetweenBodies, _Latch
from ..hybrid import Automaton, Transition


def _trial(dae, comp, between: bool):
    """The clamp's grip-law argument in the flat DAE (components/slip.py): tau + k*slip with the
    drive side massless, tau + k*T*der(slip) between bodies (der(slip) along the DAE)."""
    import casadi as ca

    from ..simulate.two_bodies import slip_speed
    slip = slip_speed(dae, comp.name)
    if between:
        slip = dae.expr(f"{comp.name}.grip_time") * ca.mtimes(ca.jacobian(slip, dae.xs), dae.odes)
    return dae.expr(f"{comp.name}.tau") + comp.slope_scale * slip


def _speeds(dae, n: str):
    from ..simulate.two_bodies import slip_speed
    return slip_speed(dae, n)


def automata(system) -> tuple:
    """One automaton per latched traction clamp of ``system``."""
    out = []
    for n, comp in system.components.items():
        if not isinstance(comp, _Latch):
            continue
        between = isinstance(comp, SlipLatchClampBetweenBodies)
        static = comp.levels()[0]   # in the parameters' symbols (a normal force bound to a weight too)
        out.append(Automaton(
            name="slip", parameters=(f"{n}.slipping", f"{n}.slip_direction"),
            modes={"grip": (0.0, 1.0), "slip": (1.0, 1.0), "slip_back": (1.0, -1.0)}, initial="grip",
            transitions=(Transition("grip", "slip", "breaks_forward"), Transition("grip", "slip_back", "breaks_back"),
                         Transition("slip", "grip", "caught_up"), Transition("slip_back", "grip", "caught_down")),
            indicators={
                "breaks_forward": lambda dae, k=comp, b=between, s=static: _trial(dae, k, b) - s,
                "breaks_back": lambda dae, k=comp, b=between, s=static: -s - _trial(dae, k, b),
                # the drive side's speed minus the load side's, at the clamp, down to zero
                "caught_up": lambda dae, n=n: -_speeds(dae, n),
                "caught_down": lambda dae, n=n: _speeds(dae, n)},
            report=("slip", "slip_back")))
    return tuple(out)


def slip_intervals(mech, switches) -> list | None:
    """The intervals [start, end] any slip latch of ``mech`` slipped (hybrid.intervals of its
    switches, in time order; end None: still slipping at the end); None without a latch."""
    from ..hybrid import intervals
    latches = [(a, automaton) for a, automaton in enumerate(mech.automata) if automaton.name == "slip"]
    if not latches:
        return None
    return sorted((iv for a, automaton in latches for iv in intervals(switches, a, automaton)), key=lambda iv: iv[0])
