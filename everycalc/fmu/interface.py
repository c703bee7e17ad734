"""What an exported FMU shows of a mechanism: its variables, in value-reference order.

The flat DAE (``everycalc/dae.py``) becomes: the inputs (each controller's duty, named
``duty_cycle`` where there is one controller and ``<controller>.duty_cycle`` where there
are several, and each push from outside, ``<component>.force`` or ``.torque``), five
outputs per target body (today's names for one target, ``<target>.position`` ... for
several), the states with settable starts, their derivatives, the algebraic unknowns
(solved inside the FMU), every other parameter under the name ``everycalc inspect``
gives it, and the defaults bound to other parameters (a traction normal force of
``load.mass*g``) as calculated parameters.  The block order is the one
``fmu/templates/config.h.in`` assumes.  Every name comes from the mechanism's roles
(``mech.roles``) and the components' own marks, none from a component's instance name.

``model_hash`` is the mechanism an FMU was made from, its values aside: what
``fmu check`` compares with the file it is given.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca

from ..components.external import input_parameters
from ..errors import EveryCalcError
from .. import components as c
from ..mechanism import Mechanism

INPUT = "duty_cycle"    # a one-controller FMU's input; the controller's duty, inspect's name for it, is its alias

# (name, role of the target's body naming its DAE variable, description)
OUTPUTS = [
    ("position", "position", "travel of the output from the start"),
    ("speed", "speed", "speed of the output"),
    ("motor_current", "motor_current", "current of one motor"),
    ("supply_current", "supply_current", "current drawn from the battery, all motors"),
    ("bus_voltage", "bus_voltage", "voltage at the motor controllers' input"),
]


@dataclass(frozen=True)
class Input:
    name: str           # the FMU's name for it
    parameter: str      # the flat DAE's parameter it sets
    description: str



def with_varying_inputs(mech: Mechanism) -> Mechanism:
    """``mech`` as its FMU runs it, its duties inputs that vary in time: built again from its file
    with every gearbox that loses power the direction-aware one (mechanism/back_drive.py:
    ``Mechanism.from_dict(varying=True)``), as a file that can be back-driven has it; ``mech``
    itself where it has none of the seed's, or no file to build from (a System built in code
    keeps the class it is given)."""
    # A lossless one too: the FMU's efficiency is a start value, held at 1 there (back_drive.guards)
    if mech.built_from is None or not any(type(g) is c.Gearbox for g in mech.system.components.values()):
        return mech
    twin = mech.__dict__.get("_varying")   # built once a mechanism: its DAE and functions with it
    if twin is None:
        data, si, components = mech.built_from
        twin = mech.__dict__["_varying"] = Mechanism.from_dict(data, si=si, components=components, varying=True)
    return twin

def inputs(mech: Mechanism) -> list[Input]:
    """The FMU's inputs: each controller's duty, then each push from outside."""
    ctls = mech.roles.controllers
    if not ctls:
        raise EveryCalcError(f"{mech.name}: an FMU needs a motor controller, its duty the input; "
                             f"this mechanism has none.")
    one = len(ctls) == 1
    out = [Input(INPUT if one else f"{c.component}.duty_cycle", c.duty, "motor command") for c in ctls]
    docs, names = mech.dae.p_checks, set(mech.dae.p_names)
    # (one bound to other parameters, not in p, stays their expression: a calculated parameter)
    return out + [Input(n, n, docs[n].doc if n in docs else "input from outside")
                  for n in input_parameters(mech.system.components.values()) if n in names]


def output_sources(mech: Mechanism) -> list[tuple[str, str, str]]:
    """(FMU name, the DAE variable, description) of the outputs: per target body, its
    position and speed, the current of the motors that drive it, and the supply current
    and bus voltage of their controller."""
    bodies, roles = mech.roles.targets, mech.roles
    out = []
    for body in bodies:
        motor, ctl = roles.drive_of(body)
        if ctl is None:
            raise EveryCalcError(f"{body.component}: no controller drives motor {body.motor}; an FMU's outputs "
                                 f"of a target need its controller.")
        source = {"position": body.position, "speed": body.speed, "motor_current": motor.current,
                  "supply_current": ctl.supply_current, "bus_voltage": ctl.bus}
        prefix = "" if len(bodies) == 1 else f"{body.target.name or body.component}."
        out += [(prefix + name, source[role], doc) for name, role, doc in OUTPUTS]
    return out


def kind_of(mech: Mechanism) -> str:
    """"linear" or "rotary"; with several targets, each body's, in order."""
    return ", ".join(b.kind for b in mech.roles.targets)


# A parameter's range in the FMU: Bounds (components/base.py) as min/max in the model
# description, and as the FMU's own check, with the same sentence as the Python side's
# (which also refuses an excluded lower end, a fraction of a whole number, and a free
# current not below the stall current).
NO_BOUNDS = (-math.inf, math.inf, False, False, -1)


@dataclass
class Variable:
    name: str
    vr: int
    causality: str           # independent, input, output, local, parameter, calculatedParameter
    variability: str         # continuous or fixed
    description: str
    unit: str = "1"
    initial: str | None = None
    start: float | None = None
    derivative: int | None = None   # value reference of the state this is the derivative of
    nominal: float | None = None
    min: float | None = None
    max: float | None = None
    expr: ca.SX | None = field(default=None, repr=False)   # in (x, z, p), for the dependencies
    aliases: list[str] = field(default_factory=list)  # other names of the same value reference


@dataclass
class Interface:
    """The variables and everything code generation needs to know about them."""
    mech: Mechanism
    variables: list[Variable]
    outputs: list[ca.SX]
    calculated: list[ca.SX]
    x_nominal: list[float]
    p_bounds: list[tuple]   # per dae.p: (lo, hi, lo open, whole, index it must stay below or -1)
    inputs: list[Input] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)      # the automata's mode parameters (hybrid.py), by name
    indicators: list[ca.SX] = field(default_factory=list)  # every automaton's indicators, in the table's rows

    @property
    def dae(self):
        return self.mech.dae

    def by_causality(self, *causalities: str) -> list[Variable]:
        return [v for v in self.variables if v.causality in causalities]

    def input_indices(self) -> list[int]:
        """Each input's parameter's index in p, in value-reference order."""
        return [self.index(u.parameter) for u in self.inputs]

    def parameter_indices(self) -> list[int]:
        """The index in p of each parameter variable, in value-reference order (the inputs'
        left out: they are set through the inputs; and the modes': the automata set them)."""
        taken = set(self.input_indices()) | set(self.mode_indices())
        return [i for i in range(len(self.dae.p)) if i not in taken]

    def mode_indices(self) -> list[int]:
        """The index in p of each mode parameter, in value-reference order."""
        return [self.index(name) for name in self.modes]

    def index(self, name: str) -> int:
        names = self.dae.p_names
        return names.index(name) if name in names else -1


def bound_parameters(mech: Mechanism) -> list[tuple[str, ca.SX, object]]:
    """Component parameters bound to expressions of others (not in the DAE's p):
    (name, expression in p, Param), as the Python API derives them."""
    out = []
    for comp in mech.system.components.values():
        for key, param in comp.params().items():
            if key not in comp.param_values:
                out.append((f"{comp.name}.{key}", comp._param_syms[key], param))
    return out


def _docs(mech: Mechanism) -> dict[str, str]:
    return {f"{c.name}.{k}": v.doc for c in mech.system.components.values() for k, v in c.vars.items()}


def _nominals(mech: Mechanism) -> dict[str, float]:
    """Sizes of the states, for CVode's absolute tolerance (rtol x nominal) and ours:
    of each target's body, the target for a position, the free speed for a speed."""
    out = {}
    for body in mech.roles.targets:
        free = float(ca.Function("free", [mech.dae.ps], [body.free_speed])(mech.dae.p_values))
        target = body.target.value if body.target.kind == "position" else free
        out |= {body.position: target, body.speed: free}
    return out


def describe(mech: Mechanism) -> Interface:
    dae, given = mech.dae, inputs(mech)
    for u in given:
        if u.parameter not in dae.p_names:
            raise ValueError(f"{mech.name}: the flat DAE has no {u.parameter}, the FMU's input {u.name}")
    # The automata's mode parameters (a controller's ``enabled``) change at events: discrete
    # variables the FMU sets, after the calculated parameters, not parameters an importer sets.
    modes = list(dict.fromkeys(q for a in mech.automata for q in a.parameters))
    taken = {u.parameter for u in given} | set(modes)
    units, docs = dae.units, _docs(mech)
    values = dict(zip(dae.p_names, dae.p_values))
    nominal = _nominals(mech)
    vs: list[Variable] = []

    def add(**kw) -> Variable:
        vs.append(Variable(vr=len(vs), **kw))
        return vs[-1]

    add(name="time", causality="independent", variability="continuous", description="simulation time", unit="s")
    for u in given:
        param = dae.p_checks[u.parameter]
        lo, hi = param.bounds.lo, param.bounds.hi
        add(name=u.name, causality="input", variability="continuous", unit=units.get(u.parameter, "1"),
            start=values[u.parameter], description=f"{u.description}: {param.doc}" if u.name != u.parameter
            else param.doc, min=lo if math.isfinite(lo) else None, max=hi if math.isfinite(hi) else None,
            expr=dae.expr(u.parameter),
            # so every name `everycalc inspect` prints is a start value the FMU takes
            aliases=[u.parameter] if u.name != u.parameter else [])
    outputs = []
    for name, source, doc in output_sources(mech):
        outputs.append(dae.expr(source))
        add(name=name, causality="output", variability="continuous", initial="calculated",
            unit=units.get(source, "1"), description=f"{doc} ({source})", expr=outputs[-1])
    x_nominal = []
    for sym, unit, start in zip(dae.x, dae.x_units, dae.x0):
        x_nominal.append(nominal.get(sym.name(), 1.0))
        add(name=sym.name(), causality="local", variability="continuous", initial="exact", start=start,
            unit=unit, nominal=x_nominal[-1], description=docs.get(sym.name(), "state") + " (start settable)",
            expr=sym)
    first_state = vs[-1].vr - len(dae.x) + 1
    for i, (sym, unit, ode) in enumerate(zip(dae.x, dae.x_units, dae.ode)):
        add(name=f"der({sym.name()})", causality="local", variability="continuous", initial="calculated",
            unit=_per_second(unit), derivative=first_state + i, description=f"time derivative of {sym.name()}",
            expr=ode)
    for sym in dae.z:
        add(name=sym.name(), causality="local", variability="continuous", initial="calculated",
            unit=units.get(sym.name(), "1"),
            description=docs.get(sym.name(), "algebraic unknown") + " (solved inside the FMU)", expr=sym)
    for sym, value in zip(dae.p, dae.p_values):
        name = sym.name()
        if name in taken:
            continue
        param = dae.p_checks.get(name)
        lo, hi = _bounds(dae, name)[:2] if param else (-math.inf, math.inf)
        # The file's keys for it that name it as it is (controller.stator_current_limit), so they
        # are start values too; one that scales it (drive.diameter, twice the radius) cannot be
        # an alias of the same value, and the FMU takes the parameter's own name for it.
        keys = sorted(k for k, (target, scale) in dae.aliases.items() if target == name and scale == 1.0)
        add(name=name, causality="parameter", variability="fixed", initial="exact", start=value,
            unit=units.get(name, "1"), description=param.doc if param else "parameter",
            min=lo if math.isfinite(lo) else None, max=hi if math.isfinite(hi) else None, expr=sym,
            aliases=keys)
    calculated = []
    for name, expr, param in bound_parameters(mech):
        calculated.append(expr)
        add(name=name, causality="calculatedParameter", variability="fixed", initial="calculated",
            unit=param.unit, description=f"{param.doc}, bound to {expr}", expr=expr)
    for name in modes:
        add(name=name, causality="local", variability="discrete", initial="calculated", unit=units.get(name, "1"),
            description=f"{dae.p_checks[name].doc if name in dae.p_checks else 'mode'}: set by the FMU at events",
            expr=dae.expr(name))
    indicators = []
    if mech.automata:
        from ..hybrid import indicator_function
        fn, rows = indicator_function(dae, mech.automata)
        exprs = fn(dae.xs, dae.zs, dae.ps)
        counts = {a.name: sum(b.name == a.name for b in mech.automata) for a in mech.automata}
        for r, (a, ind) in enumerate(rows):
            automaton = mech.automata[a]
            name = automaton.name if counts[automaton.name] == 1 else f"{automaton.name}[{a + 1}]"
            indicators.append(exprs[r])
            add(name=f"{name}.{ind}", causality="local", variability="continuous", initial="calculated",
                description=f"event indicator of {automaton.name}: a transition guarded by it fires when it "
                            "turns positive", expr=exprs[r])
    return Interface(mech, vs, outputs, calculated, x_nominal, [_bounds(dae, n) for n in dae.p_names], given,
                     modes, indicators)


def _bounds(dae, name: str) -> tuple:
    """(lo, hi, lo_open, whole, the index of the parameter it must stay below or -1): the
    parameter's range, narrowed by the mechanism's guard on it where it has one (a value that
    would back-drive the seed's gearbox kept where nothing else does: mechanism/back_drive.py),
    so the FMU refuses such a value as out of range."""
    param = dae.p_checks.get(name)
    if param is None:
        return NO_BOUNDS
    b = param.bounds
    lo, hi, lo_open = b.lo, b.hi, b.lo_open
    if name in dae.guards:
        g = dae.guards[name][0]
        lo, lo_open = (g.lo, g.lo_open) if g.lo > lo or (g.lo == lo and g.lo_open) else (lo, lo_open)
        hi = min(hi, g.hi)
    other = f"{name.rsplit('.', 1)[0]}.{b.below}" if b.below else None
    return (lo, hi, lo_open, b.whole, dae.p_names.index(other) if other in dae.p_names else -1)


def _per_second(unit: str) -> str:
    return {"m": "m/s", "rad": "rad/s", "m/s": "m/s^2", "rad/s": "rad/s^2"}.get(unit, f"{unit}/s")


def model_hash(mech: Mechanism) -> str:
    """A hash of the mechanism's flat DAE with its values left out: the kind, the
    variables and parameters with their units, the equations, the eliminated
    assignments and the bound defaults.  Two files that differ only in values (a
    battery resistance, a mass, another motor's figures: start values of the same FMU)
    share it; another mechanism (a drivetrain and an arm, an arm with gravity and one
    without, an inertia given rather than derived) does not."""
    import hashlib
    import json

    from ..inspection.equations import describe

    dae = mech.dae
    d = describe(dae)
    structure = {
        "kind": kind_of(mech),
        "states": [(s["name"], s["unit"]) for s in d["states"]],
        "algebraic": [(z["name"], z["unit"]) for z in d["algebraic"]],
        "parameters": [(n, dae.units.get(n, "1")) for n in dae.p_names],
        "outputs": [source for _, source, _ in output_sources(mech)],
        # the guards' ranges are compiled in (_bounds): an arm's depends on its travel
        "guards": {n: [repr(g.lo), repr(g.hi), g.lo_open] for n, (g, _) in sorted(dae.guards.items())},
        **{key: d[key] for key in ("equations", "assignments", "bound_parameters")},
    }
    return hashlib.sha256(json.dumps(structure, sort_keys=True).encode()).hexdigest()
