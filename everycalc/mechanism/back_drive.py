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
tau_in = (J*der(w) + F)/(G*eta), stays positive.  Rotor inertia changes nothing.

A load that assists (a negative force or torque) back-drives it: the LossyGearbox.  So can an
arm (past vertical gravity assists; one the drive cannot hold falls back), a spring, a [brownout]
(brake shorts the motors; coast leaves them their free current's torque, which the body drives)
and a lower supply limit (a drive that weakens with time lets the load pull the body back); those
keep the seed's gearbox unless back_efficiency is given: not yet the default there (``kept``).

The decision reads the file's values; ``guards`` keeps it true for the values a study may set
(an override or a sweep of the force past zero is refused with the fix, not run with the seed's
law).
"""
from __future__ import annotations

from .. import components as c
from ..components.base import Bounds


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
    if spec["arm"] or (spec[""]["kind"] == "rotary" and ld.get("gravity")):
        return "gravity on an arm assists past vertical, and pulls back an arm the drive cannot hold"
    return None


def kept(spec: dict) -> bool:
    """Where the gearbox stays the seed's without back_efficiency, back-drivable or not (not yet the
    default there, docs/architecture.md): behind [traction] (the holding band needs the output's
    acceleration, which a slipping clamp leaves free), with an arm, a spring, a [brownout] or a
    lower supply limit (their tests' independent models, swings, springs and brownouts, are of the
    seed's law, and under the direction-aware one their figures move: a coasting drivetrain's
    brownouts by 9e-5 s), or with an efficiency of 1 (lossless both ways: the two laws are one,
    the band at rest [0, 0])."""
    return _kept_as_written(spec) or _lossless(spec)


def _lossless(spec: dict) -> bool:
    return spec["gearbox"].get("efficiency", 1.0) == 1.0


def _kept_as_written(spec: dict) -> bool:
    ld, ctl = spec["load"], spec["controller"]
    arm = spec["arm"] or (ld.get("gravity") and spec[""]["kind"] == "rotary")
    return bool(spec["traction"] or spec["brownout"] or arm or "spring_rate" in ld or "spring_preload" in ld
                or (ctl.get("supply_current_lower_limit") is not None and ctl.get("supply_current_lower_time")))


def guards(spec: dict, system) -> dict[str, tuple[Bounds, str]]:
    """parameter -> (the range that keeps it so, why), where the seed's gearbox stands for the
    direction-aware one: never back-driven (``reason`` None), or lossless; else none."""
    if type(system.components["gearbox"]) is not c.Gearbox or _kept_as_written(spec):
        return {}   # the lossy one, or the seed's whatever the values (an arm, traction, ...)
    fix = "give [gearbox] back_efficiency (the efficiency, for the default) so that it knows which way power flows"
    if reason(spec) is None:
        return {"resist.force" if spec[""]["kind"] == "linear" else "resist.torque": (Bounds(0, 1e6), (
            f"a load that assists the motion back-drives the gearbox, and this mechanism's (its file's load only "
            f"resisting) has the seed's law, which passes power back at 1/eta; {fix}"))}
    if _lossless(spec):   # a load that assists, the seed's kept only for being lossless: it stays so
        return {"gearbox.efficiency": (Bounds(1, 1), (
            f"a gearbox that loses power can be back-driven here, and this mechanism's (its file's lossless) has "
            f"the seed's law, which passes power back at 1/eta; {fix}"))}
    return {}


def gearbox(spec: dict, ratio, efficiency, motor) -> c.Gearbox:
    """[gearbox]'s component: by direction of power (back_efficiency, by default the efficiency)
    where it can be back-driven, else the seed's, which is that law there.  The law's holding band
    at zero speed needs the output's acceleration, which a [traction] clamp leaves free (traction.py
    refuses the key there), so behind one the gearbox stays the seed's (docs/architecture.md).
    The holding law's scale is bound to the body's inertia once it exists (LossyGearbox.scaled_by)."""
    g = spec["gearbox"]
    if "back_efficiency" not in g and (reason(spec) is None or kept(spec)):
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
