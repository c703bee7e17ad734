"""Whether a template mechanism's gearbox can be back-driven: the one rule that picks its law.

[gearbox] back_efficiency defaults to the efficiency (issue 17 item 5): the gearbox is a
LossyGearbox, whose law knows which way power flows.  But a mechanism whose output side can
never give the gearbox power gets the seed's Gearbox, because there the two laws are one: a
LossyGearbox driven from its input (tau_in*w > 0) is G*eta*tau_in, the seed's.  That keeps every
such mechanism's DAE, and so its figures, its compiled loop and its sweeps, exactly as before.

Never back-driven, exactly: a run starts from rest and moves only where the drive beats the load
at rest (transient.py: "cannot start" otherwise).  With the drive's output a function of the speed
alone that does not rise with it (a motor at a duty, a stator, supply or smart limit, a battery's
resistance: no mode switched in time) and a load that only resists (a constant force or torque
>= 0, gravity on a lift, Coulomb and viscous friction), the net force falls as the speed rises
and is positive at rest, so the speed rises monotonically towards the loaded speed and never
reaches it: der(w) > 0 all the way, and the gearbox's input torque,
tau_in = (J*der(w) + F)/(G*eta), stays positive.  Rotor inertia and traction change neither.
An arm under gravity whose travel to a position target stays within 90 degrees of horizontal
either way only resists too: a run that reaches its target never stopped on the way (the drive
is then never back-driven), and one that stops short is not reached under either law (after
coming to rest it never gets past that angle again: the motor's work over any motion back and
forth is negative); from there the laws part, so that run is made again by the LossyGearbox
(simulate/back_driven.py).

Otherwise the gearbox can be back-driven: a load that assists (a negative force or torque, a
spring, an arm past vertical or to a speed target), a [brownout] (brake shorts the motors; coast
lets a resisting load pull the body back) or a lower supply limit (a drive that weakens with time
lets the load pull it back).  Those get the LossyGearbox.

The decision reads the file's values; ``guards`` keeps it true for the values a study may set
(an override or a sweep of the force past zero is refused with the fix, not run with the seed's
law).
"""
from __future__ import annotations

import math

from .. import components as c
from ..components.base import Bounds

# 90 degrees, and 1e-12 of it: an angle written in degrees comes to pi/2 give or take its last
# bit, and past vertical by that much gravity assists by 1e-12 of its torque, which back-drives
# no motor short of its free speed.
VERTICAL = math.pi / 2 * (1 + 1e-12)


def reason(spec: dict) -> str | None:
    """Why this template mechanism's gearbox can be back-driven, or None: never (above)."""
    ld, ctl = spec["load"], spec["controller"]
    if spec["brownout"]:
        return "a [brownout] disables the motors mid-run"
    if ctl.get("supply_current_lower_limit") is not None and ctl.get("supply_current_lower_time"):
        return "a lower supply limit weakens the drive mid-run"
    if ld.get("force", 0.0) < 0 or ld.get("torque", 0.0) < 0:
        return "the load assists the motion"
    if "spring_rate" in ld or "spring_preload" in ld:
        return "a spring gives back what it stores"
    arm = _arm_travel(spec)
    if arm is not None and not (-VERTICAL <= arm[0] and arm[1] <= VERTICAL):
        return "the arm's travel passes 90 degrees from horizontal, where gravity assists"
    return None


def switched(spec: dict) -> bool:
    """A [brownout] or a lower supply limit: their gearbox stays the seed's unless back_efficiency
    is given (not yet the default there: their tests' independent hybrid models are of the seed's
    law, and a coasting motor's free-current torque alone back-drives it: docs/architecture.md)."""
    ctl = spec["controller"]
    return bool(spec["brownout"]) or bool(ctl.get("supply_current_lower_limit") is not None
                                          and ctl.get("supply_current_lower_time"))


def _arm_travel(spec: dict) -> tuple[float, float] | None:
    """(start angle, end angle) of an arm's travel, +-inf to a speed target; None: no arm."""
    arm = spec["arm"] or (spec["load"] if spec["load"].get("gravity") and spec[""]["kind"] == "rotary" else {})
    if not arm:
        return None
    start = arm.get("start_angle", 0.0)
    angle = spec["target"].get("angle")
    return (start, start + angle) if angle is not None else (start, math.inf)


def guards(spec: dict, system) -> dict[str, tuple[Bounds, str]]:
    """parameter -> (the range that keeps a never-back-driven mechanism so, why), where ``reason``
    let it keep the seed's gearbox; else none."""
    if type(system.components["gearbox"]) is not c.Gearbox or reason(spec) is not None:
        return {}
    why = ("back-drives the gearbox, and this mechanism's (its file's load only resisting) has the seed's law, "
           "which passes power back at 1/eta; give [gearbox] back_efficiency (the efficiency, for the default) "
           "so that it knows which way power flows")
    out = {"resist.force" if spec[""]["kind"] == "linear" else "resist.torque":
           (Bounds(0, 1e6), f"a load that assists the motion {why}")}
    travel = _arm_travel(spec)
    if travel is not None:
        out["arm.start_angle"] = (Bounds(-VERTICAL, VERTICAL - (travel[1] - travel[0])),
                                  f"an arm whose travel passes 90 degrees from horizontal {why}")
    return out


def gearbox(spec: dict, ratio, efficiency, motor) -> c.Gearbox:
    """[gearbox]'s component: by direction of power (back_efficiency, by default the efficiency)
    where it can be back-driven, else the seed's, which is that law there.  The law's holding band
    at zero speed needs the output's acceleration, which a [traction] clamp leaves free (traction.py
    refuses the key there), so behind one the gearbox stays the seed's (docs/architecture.md).
    The holding law's scale is bound to the body's inertia once it exists (LossyGearbox.scaled_by)."""
    g = spec["gearbox"]
    if "back_efficiency" not in g and (spec["traction"] or reason(spec) is None or switched(spec)):
        return c.Gearbox("gearbox", ratio=ratio, efficiency=efficiency)
    back = {"back_efficiency": g["back_efficiency"]} if "back_efficiency" in g else {}
    return c.LossyGearbox("gearbox", ratio=ratio, efficiency=efficiency, **back,
                          torque_scale=motor.count * motor.stall_torque)


def automata(system) -> tuple:
    """One automaton per LossyGearbox: the direction of power at its input, "pushing" (tau_in >= 0)
    or "pulling", switched where tau_in passes 0.  Its modes set no parameter: the law is one
    expression (the band's two ends meet at tau_in = 0, where both are 0, with a kink), and the
    event is there so that every engine ends a step at the kink and starts the next from it: a
    Dormand-Prince step across it, its error estimate blind to the kink, lost 6e-9 of the speed of
    a flywheel pushed past its free speed (the compiled loop, at 1e-10 a step)."""
    from ..hybrid import Automaton, Transition
    out = []
    for n, comp in system.components.items():
        if isinstance(comp, c.LossyGearbox):
            tau_in = f"{n}.flange_a.tau"
            out.append(Automaton(
                name="gearbox", parameters=(), modes={"pushing": (), "pulling": ()}, initial="pushing",
                transitions=(Transition("pushing", "pulling", "pulls"), Transition("pulling", "pushing", "pushes")),
                indicators={"pulls": lambda dae, t=tau_in: -dae.expr(t), "pushes": lambda dae, t=tau_in: dae.expr(t)}))
    return tuple(out)
