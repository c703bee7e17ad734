"""Whether a template mechanism's gearbox can be back-driven: the one rule that picks its law.

[gearbox] back_efficiency defaults to the efficiency (issue 17 item 5): the gearbox is a
LossyGearbox, whose law knows which way power flows (Modelica's LossyGear: forward G*eta*tau_in,
back-driven G*tau_in/eta_back, held within the band between them at rest).  But a mechanism whose
output side can never give the gearbox power gets the seed's Gearbox, because there the two laws
are one: a LossyGearbox driven from its input (tau_in*w > 0) is G*eta*tau_in, the seed's.  That
keeps every such mechanism's DAE, and so its figures, its compiled loop and its sweeps, exactly
as before.

Never back-driven, exactly: a run starts from rest and moves only where the drive beats the load
at rest (transient.py: "cannot start" otherwise).  With the drive's output a function of the speed
alone that does not rise with it (a motor at a duty, a stator, supply or smart limit, a battery's
resistance: no mode switched in time) and a load that only resists (a constant force or torque
>= 0, gravity on a lift, Coulomb and viscous friction), the net force falls as the speed rises
and is positive at rest, so the speed rises monotonically towards the loaded speed and never
reaches it: der(w) > 0 all the way, and the gearbox's input torque,
tau_in = (J*der(w) + F)/(G*eta), stays positive.  Rotor inertia changes nothing.

An arm under gravity whose travel to a position target stays within 90 degrees of horizontal
either way only resists too, though by an amount that changes on the way: while it moves up,
below the free speed (a resisting load never pushes it past), the motor's torque is positive,
and with rotors the gearbox's input torque is more than the motor's where the arm slows down
and positive where it speeds up, so the drive is never back-driven.  A run that reaches its
target never stopped on the way, so it is the same run under either law; one that comes to
rest short of it is not reached under either, but from there the laws part (the seed's lets it
fall back generating power, the direction-aware one holds it within its band or lets it fall at
eta_back), so that run is made again by the LossyGearbox (simulate/back_driven.py), and so is
such a point of a sweep (batch/runs.py).

Behind a [traction] clamp the rule is the same: the clamp transmits what the drive gives it, up
to its cap, and changes nothing in the argument above (a gripping clamp makes drive and body one;
a slipping one transmits the cap, positive, forward).  With rotors there too: where the gearbox
can be back-driven it is the LossyGearbox, and the figures of the body held at rest come from
its seed's twin (``seed_twin``: at rest the drive pushes, where the two laws are one).

Otherwise the gearbox can be back-driven: a load that assists (a negative force or torque; an arm
past vertical, or to a speed target, which has no end to its travel), a spring (it gives back
what it stores, after the body's first rest), a [brownout] (brake shorts the motors; coast
leaves them their free current's torque, which the body drives) or a lower supply limit (a drive
that weakens with time lets the load pull the body back).  Those get the LossyGearbox.  A
lossless gearbox (efficiency 1, no back_efficiency) is the seed's everywhere: both laws are
G*tau_in, the band at rest [0, 0].

The decision reads the file's values; ``guards`` keeps it true for the values a study may set
(an override or a sweep of the force past zero, or of an arm's start past vertical, is refused
with the fix, not run with the seed's law).
"""
from __future__ import annotations

import contextlib
import contextvars
import copy
import math

from .. import components as c
from ..components.base import Bounds
from ..errors import EveryCalcError

# 90 degrees, and 1e-12 of it: an angle written in degrees comes to pi/2 give or take its last
# bit, and past vertical by that much gravity assists by 1e-12 of its torque, which back-drives
# no motor short of its free speed.
VERTICAL = math.pi / 2 * (1 + 1e-12)

# The law a twin is built with (``building``): "seed" for a seed's twin (seed_twin), every gearbox
# the rule picks the seed's; "turning" for a turning twin (turning_twin), every direction-aware
# gearbox the TurningLossyGearbox, the law of an output turning forward throughout; None: the rule's.
_LAW = contextvars.ContextVar("gearbox_law", default=None)


# An FMU's duties and pushes are inputs, which a controller in another model moves at will: a duty
# that falls lets the load drive the motors (an elevator slowing to its setpoint), whatever its file.
VARYING = "its duty varies in time (an FMU's input)"


def reason(spec: dict) -> str | None:
    """Why this template mechanism's gearbox can be back-driven, or None: never (above)."""
    ld, ctl = spec["load"], spec["controller"]
    if spec[""].get("varying"):
        return VARYING
    if spec["brownout"]:
        return "a [brownout] disables the motors mid-run"
    if lower_limit_acts(ctl):
        return "a lower supply limit weakens the drive mid-run"
    if ld.get("force", 0.0) < 0 or ld.get("torque", 0.0) < 0:
        return "the load assists the motion"
    if "spring_rate" in ld or "spring_preload" in ld:
        return "a spring gives back what it stores"
    arm = arm_travel(spec)
    if arm is not None and not (-VERTICAL <= arm[0] and arm[1] <= VERTICAL):
        return "the arm's travel passes 90 degrees from horizontal, where gravity assists"
    return None


def lower_limit_acts(ctl: dict) -> bool:
    """A lower supply limit that can take over: a time of 0 is none, and one not under the upper
    limit has no effect (issue 17 item 1)."""
    lower, upper = ctl.get("supply_current_lower_limit"), ctl.get("supply_current_limit")
    return bool(lower is not None and ctl.get("supply_current_lower_time")
                and (upper is None or lower < upper))


def arm_travel(spec: dict) -> tuple[float, float] | None:
    """(start angle, end angle) of an arm's travel, +inf to a speed target; None: no arm."""
    arm = spec["arm"] or (spec["load"] if spec["load"].get("gravity") and spec[""]["kind"] == "rotary" else {})
    if not arm:
        return None
    start = arm.get("start_angle", 0.0)
    angle = spec["target"].get("angle")
    return (start, start + angle) if angle is not None else (start, math.inf)


def _lossless(spec: dict) -> bool:
    return spec["gearbox"].get("efficiency", 1.0) == 1.0 and "back_efficiency" not in spec["gearbox"]


def guards(spec: dict, system) -> dict[str, tuple[Bounds, str]]:
    """parameter -> (the range that keeps it so, why), where the seed's gearbox stands for the
    direction-aware one: never back-driven (``reason`` None), or lossless; else none."""
    if type(system.components["gearbox"]) is not c.Gearbox or _LAW.get() == "seed":
        return {}   # the direction-aware one, or its seed's twin (checked as the mechanism's values)
    fix = "give [gearbox] back_efficiency (the efficiency, for the default) so that it knows which way power flows"
    why = "back-drives the gearbox, and this mechanism's (its file's load only resisting) has the seed's law, " \
          f"which passes power back at 1/eta; {fix}"
    if reason(spec) is None:
        out = {"resist.force" if spec[""]["kind"] == "linear" else "resist.torque":
               (Bounds(0, 1e6), f"a load that assists the motion {why}")}
        travel = arm_travel(spec)
        if travel is not None:
            out["arm.start_angle"] = (Bounds(-VERTICAL, VERTICAL - (travel[1] - travel[0])),
                                      f"an arm whose travel passes 90 degrees from horizontal {why}")
        return out
    # a gearbox that can be back-driven, the seed's kept only for being lossless: it stays so
    return {"gearbox.efficiency": (Bounds(1, 1), (
        f"a gearbox that loses power can be back-driven here, and this mechanism's (its file's lossless) has "
        f"the seed's law, which passes power back at 1/eta; {fix}"))}


def gearbox(spec: dict, ratio, efficiency, motor) -> c.Gearbox:
    """[gearbox]'s component: by direction of power (back_efficiency, by default the efficiency)
    where it can be back-driven, else the seed's, which is that law there (and within
    ``building("seed")``: a seed's twin).  The holding law's scale is bound to the body's inertia once it
    exists (LossyGearbox.scaled_by)."""
    g = spec["gearbox"]
    if _LAW.get() == "seed" or "back_efficiency" not in g and (reason(spec) is None or _lossless(spec)):
        return c.Gearbox("gearbox", ratio=ratio, efficiency=efficiency)
    back = {"back_efficiency": g["back_efficiency"]} if "back_efficiency" in g else {}
    law = c.TurningLossyGearbox if _LAW.get() == "turning" else c.LossyGearbox
    return law("gearbox", ratio=ratio, efficiency=efficiency, **back,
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
            # Each fires 1e-9 of the torque scale past 0, inside the kink's rounding (1e-6 of it): a
            # torque of exactly 0 (a coasting motor at rest) left both at the rounding's noise, and
            # IDAS's events switched back and forth at one instant (chatter).
            h = 1e-9 * comp.torque_scale
            out.append(Automaton(   # by its gearbox's name: an FMU's indicators say whose (drive_gearbox.pulls)
                name=n, parameters=(), modes={"pushing": (), "pulling": ()}, initial="pushing",
                transitions=(Transition("pushing", "pulling", "pulls"), Transition("pulling", "pushing", "pushes")),
                indicators={"pulls": lambda dae, t=tau_in, h=h: -dae.expr(t) - h,
                            "pushes": lambda dae, t=tau_in, h=h: dae.expr(t) - h}))
    return tuple(out)


def graph_values(tables: dict, target, si: bool, quantity):
    """(value, angle) for the graph rules below: ``value(name, key)`` a component's parameter in
    SI as the file gives it (None where it does not, or where it is bad: the components' own
    checks say so, in the file's order; ``quantity`` graph_file's reading of one), and the
    [target]'s (variable, angle in rad), or None."""
    from ..units import to_si

    def value(n, key):
        cls, body = tables[n]
        try:
            return quantity(f"{n}.{key}", body[key], cls.params()[key], si, {}) if key in body else None
        except EveryCalcError:
            return None
    try:
        angle = (target["variable"], to_si(target["value"], "angle", "target.value")[0]) \
            if isinstance(target, dict) and isinstance(target.get("variable"), str) else None
    except (EveryCalcError, KeyError):
        angle = None   # graph_file._targets says what is wrong with it
    return value, angle


def graph_arm_travel(tables: dict, value, target) -> tuple[str, float, float] | None:
    """(the arm's name, start angle, end angle) of a graph file with one ArmGravity and one angle
    target (``target``: (variable, angle in rad) or None), as ``arm_travel``; None otherwise."""
    arms = [n for n, (cls, _) in tables.items() if issubclass(cls, c.ArmGravity)]
    if len(arms) != 1 or target is None or not target[0].endswith(".phi"):
        return None
    start = value(arms[0], "start_angle") or 0.0
    return arms[0], start, start + target[1]


def graph_reason(tables: dict, rule, value, target=None) -> str | None:
    """A graph file's ``reason``: why one of its gearboxes can be back-driven, or None, read on
    its components as the template's rule reads its sections (a [brownout], a lower supply limit,
    a force or torque that assists, a spring, a push from outside (ExternalForce, ExternalTorque:
    an FMU's input, which another model sets to anything), an arm under gravity whose travel to
    its angle target ``target`` passes vertical, or any other arm).  ``value(name, key)`` is a parameter's
    value in SI as the file gives it, None where it gives none."""
    if rule is not None:
        return "a [brownout] disables the motors mid-run"
    for n, (cls, body) in tables.items():
        if issubclass(cls, c.SupplyLimitedController) and lower_limit_acts(
                {k: value(n, k) for k in ("supply_current_limit", "supply_current_lower_limit",
                                          "supply_current_lower_time") if k in body}):
            return "a lower supply limit weakens the drive mid-run"
        if issubclass(cls, (c.ConstantForce, c.ConstantTorque)):
            given = value(n, "force" if issubclass(cls, c.ConstantForce) else "torque")
            if given is not None and given < 0:
                return "the load assists the motion"
        if issubclass(cls, c.Spring):
            return "a spring gives back what it stores"
        if issubclass(cls, (c.ExternalForce, c.ExternalTorque)):   # an FMU's input: any value, any time
            return "a push from outside can drive the body"
        if issubclass(cls, c.ArmGravity):
            travel = graph_arm_travel(tables, value, target)
            if travel is None or not (-VERTICAL <= travel[1] and travel[2] <= VERTICAL):
                return "gravity on an arm assists past vertical, and pulls back an arm the drive cannot hold"
    return None


def graph_guards(tables: dict, built: dict, value, target, back_driven: str | None = None) -> dict[str, tuple[Bounds, str]]:
    """A graph file's ``guards``: where its gearboxes are the seed's and lose power (nothing
    back-drives them), a force or torque held at >= 0 and an arm's start angle within its
    travel's reach of vertical, as a template's; where one can be back-driven (``back_driven``,
    graph_reason's) and is the seed's for being lossless, its efficiency held at 1, as a template's."""
    if _LAW.get() == "seed":
        return {}
    if back_driven is not None:
        return {f"{n}.efficiency": (Bounds(1, 1), (
            f"a gearbox that loses power can be back-driven here, and {n} (lossless in the file) has the seed's "
            "law, which passes power back at 1/eta; give it back_efficiency so that it knows which way power flows"))
            for n, gb in built.items() if type(gb) is c.Gearbox}
    seeds = [gb for gb in built.values() if type(gb) is c.Gearbox and gb.param_values.get("efficiency", 1.0) != 1.0]
    if not seeds:
        return {}
    why = ("back-drives the gearbox, and this mechanism's (its file's load only resisting) has the seed's law, "
           "which passes power back at 1/eta; give the Gearbox back_efficiency (its efficiency, for the default) "
           "so that it knows which way power flows")
    out = {f"{n}.{'force' if issubclass(cls, c.ConstantForce) else 'torque'}":
           (Bounds(0, 1e6), f"a load that assists the motion {why}")
           for n, (cls, _) in tables.items() if issubclass(cls, (c.ConstantForce, c.ConstantTorque))}
    travel = graph_arm_travel(tables, value, target)
    if travel is not None:
        out[f"{travel[0]}.start_angle"] = (Bounds(-VERTICAL, VERTICAL - (travel[2] - travel[1])),
                                           f"an arm whose travel passes 90 degrees from horizontal {why}")
    return out


def graph_gearbox(cname: str, cls: type, body: dict, why: str | None, value) -> type:
    """A graph file's gearbox class: the direction-aware LossyGearbox where the file gives
    back_efficiency, or where a gearbox can be back-driven (``graph_reason``) and loses power;
    else the seed's Gearbox, which is that law there (the module's doc), and within ``building("seed")``."""
    if _LAW.get() == "turning" and cls is c.LossyGearbox:
        return c.TurningLossyGearbox
    if cls is not c.Gearbox or _LAW.get() == "seed":
        return cls
    if "back_efficiency" in body or (why is not None and value(cname, "efficiency") not in (None, 1.0)):
        return c.TurningLossyGearbox if _LAW.get() == "turning" else c.LossyGearbox
    return cls


def scale_graph_gearboxes(built: dict, joins: list, tables: dict) -> None:
    """A graph file's LossyGearboxes' numerical scales, as a template's: the torque scale its
    motors' stall torque, the holding law's the inertia at its output (so that law is linear),
    and, behind a friction clamp whose drive side has no inertia, its rate read beyond it."""
    def others(cname, port):
        return [q for j in joins if (cname, port) in j for q in j if q != (cname, port)]

    def output_inertia(cname, port):
        for o, p in others(cname, port):
            comp = built[o]
            if isinstance(comp, c.Inertia):
                return comp.inertia
            if isinstance(comp, c.Wheel) and p == "flange_a":
                masses = [built[m] for m, _ in others(o, "flange_b") if isinstance(built[m], c.Mass)]
                if masses:
                    return masses[0].mass * comp.radius ** 2
            if isinstance(comp, (c.FrictionClamp, c.SlipLatchClamp)) and p == "flange_a":
                return output_inertia(o, "flange_b")
        return None

    for n, gb in built.items():
        if not isinstance(gb, c.LossyGearbox):
            continue
        given = tables[n][1]
        motors = [built[o] for o, _ in others(n, "flange_a") if isinstance(built[o], c.DCMotor)]
        if motors and "torque_scale" not in given:
            gb.param_values.pop("torque_scale", None)
            gb._param_syms["torque_scale"] = motors[0].count * motors[0].stall_torque
        inertia = output_inertia(n, "flange_b")
        if inertia is not None and "hold_scale" not in given:
            gb.scaled_by(inertia)
        clamps = [built[o] for o, p in others(n, "flange_b")   # a friction clamp, or a slip latch (mechanism/slip.py)
                  if isinstance(built[o], (c.FrictionClamp, c.SlipLatchClamp)) and p == "flange_a"]
        if clamps and motors and not motors[0].has_rotor:
            gb.held_with(clamps[0].flange_b.w)


def has_lossy_twin(mech) -> bool:
    """Whether ``mech`` is an arm on the seed's gearbox because its travel stays within 90 degrees
    of horizontal (the module's doc), with the data to build its direction-aware twin from: its
    run that comes to rest short of the target is the twin's (simulate/back_driven.py)."""
    return any(k.endswith(".start_angle") for k in mech.guards) and mech.built_from is not None


def seed_gearboxes(mech) -> list[str]:
    """The seed's gearboxes that lose power in a mechanism built from a file, which its lossy
    twin would make direction-aware (a lossless one's law is that one's; a System built in code
    keeps the class it is given)."""
    if mech.built_from is None:
        return []
    return [n for n, comp in mech.system.components.items()
            if type(comp) is c.Gearbox and comp.param_values.get("efficiency", 1.0) != 1.0]


def lossy_twin(mech):
    """(data, si, components) of ``mech``'s twin: its file with back_efficiency given to each
    gearbox without one ([gearbox], or a graph file's every Gearbox), the efficiency (the
    default's value; ``twin_values`` keeps it so at a study's values)."""
    data, si, components = mech.built_from
    data = copy.deepcopy(data)
    tables = [t for t in data.get("components", {}).values() if isinstance(t, dict) and t.get("type") == "Gearbox"]
    for gearbox in tables or ([data.setdefault("gearbox", {})] if "kind" in data else []):
        gearbox.setdefault("back_efficiency", gearbox.get("efficiency", 1.0))
    return data, si, components


def twin_values(values: dict) -> dict:
    """The twin's parameter values from its mechanism's (name -> value): each gearbox's back
    efficiency its efficiency, where it has none of its own."""
    return {n[:-len("efficiency")] + "back_efficiency": v for n, v in values.items()
            if n.endswith(".efficiency")} | values


def turning_twin(mech) -> tuple | None:
    """(data, si, components) of ``mech``'s turning twin, to be built within ``building("turning")``: its
    file with back_efficiency given to every gearbox without one (the efficiency), so each one
    that loses power is the TurningLossyGearbox (a minimum-time motion's: studies/min_time.py);
    None where it has no gearbox, or no file to build from."""
    # Lossless ones too: a study may give the efficiency (the twin's law is the seed's at 1)
    if mech.built_from is None or not any(isinstance(g, c.Gearbox) for g in mech.system.components.values()):
        return None
    return lossy_twin(mech)   # built within building("turning"): the TurningLossyGearbox


def seed_twin(mech) -> tuple | None:
    """(data, si, components) of ``mech``'s seed's twin, to be built within ``building("seed")``: its
    file with the seed's Gearbox for each direction-aware one ([gearbox], a graph file's Gearbox
    tables, and its LossyGearbox tables, their own keys left out); None where it has no file to
    build from.  The body held at rest by rotors behind a clamp has its figures from it
    (simulate/steady_state.held_evaluator): held, the drive pushes, where the two laws are one,
    and the twin is the mechanism such a file made before it could be back-driven, figures and all."""
    if mech.built_from is None:
        return None
    data, si, components = mech.built_from
    data = copy.deepcopy(data)
    tables = [t for t in data.get("components", {}).values()
              if isinstance(t, dict) and t.get("type") in ("Gearbox", "LossyGearbox")]
    for gearbox in tables + [data.get("gearbox", {})]:
        for key in set(c.LossyGearbox.params()) - set(c.Gearbox.params()):
            gearbox.pop(key, None)
        if gearbox.get("type") == "LossyGearbox":
            gearbox["type"] = "Gearbox"
    return data, si, components


@contextlib.contextmanager
def building(law: str):
    """Within it, a twin's gearboxes are built with ``law``: "seed" (a seed's twin: every gearbox
    the rule picks is the seed's) or "turning" (a turning twin: every direction-aware one the
    TurningLossyGearbox)."""
    token = _LAW.set(law)
    try:
        yield
    finally:
        _LAW.reset(token)
