"""Component building blocks: parameters, variables, ports and the Component base.

A component owns CasADi symbols named ``<component>.<variable>`` and returns its
equations as residuals (``lhs - rhs``).  Ports are bundles of those symbols with
a flow flag, as in ModelingToolkitStandardLibrary: ``connect`` makes the
potentials equal and the flows sum to zero.  Parameters stay symbols; their
numbers travel beside them until a study needs them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from ..errors import EveryCalcError, shown


class Bounds(str):
    """The values a parameter may take: ``lo`` to ``hi``, ends included unless open,
    whole numbers only if ``whole``.

    It is also a string, its kind ("positive", "nonnegative", "fraction", "duty",
    "count" or "finite"), so code that asks ``check == "positive"`` (flattening
    divides only by parameters that cannot be zero) reads it as before.
    """

    def __new__(cls, lo: float, hi: float, *, lo_open: bool = False, whole: bool = False,
                below: str | None = None):
        kind = ("count" if whole and lo >= 1 else "fraction" if (lo, hi, lo_open) == (0, 1, True)
                else "duty" if (lo, hi) == (-1, 1) else "positive" if lo > 0 or (lo == 0 and lo_open)
                else "nonnegative" if lo == 0 else "finite")
        self = super().__new__(cls, kind)
        self.lo, self.hi, self.lo_open, self.whole = lo, hi, lo_open, whole
        self.below = below  # another parameter of the component this one must stay under
        return self

    def __repr__(self):
        return f"Bounds({self.text()})"

    def holds(self, value: float) -> bool:
        above = value > self.lo if self.lo_open else value >= self.lo
        return above and value <= self.hi and (not self.whole or value == int(value))

    def text(self, unit: str = "") -> str:
        """``(0, 1]``-style, with the unit: what a message says the value must be in."""
        unit = f" {unit}" if unit and unit != "1" else ""
        span = f"in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]{unit}"
        return f"a whole number {span}" if self.whole else span

    def scaled(self, factor: float) -> "Bounds":
        """The same bounds on ``factor`` times the parameter (a diameter for a radius)."""
        return Bounds(self.lo * factor, self.hi * factor, lo_open=self.lo_open, whole=self.whole)


# The bounds the old string checks stand for, with no other limit.
_KIND_BOUNDS = {
    "positive": Bounds(0, math.inf, lo_open=True), "nonnegative": Bounds(0, math.inf),
    "fraction": Bounds(0, 1, lo_open=True), "duty": Bounds(-1, 1),
    "count": Bounds(1, math.inf, whole=True), None: Bounds(-math.inf, math.inf),
}


class Param:
    """A symbolic parameter declared on a component class.

    ``check`` is a ``Bounds`` (the range a user may give, in a file, an override or
    code, chosen so the model never divides by zero and its figures mean something:
    docs/input.md has the table and the reasons), or one of the older kinds
    "positive", "nonnegative", "fraction" (0 < x <= 1), "duty" (-1 to 1), "count"
    (a whole number) or None (any finite number).
    """

    def __init__(self, unit: str, doc: str, default: float | None = None, check: str | None = None,
                 omitted_at: float | None = None):
        self.unit, self.doc, self.default, self.check = unit, doc, default, check
        # A value equal to this leaves the parameter, and the part of the model it sizes,
        # out (a rotor inertia of 0 is no rotor): the flat DAE is then what it was before
        # the part existed, and ``check`` bounds the value where it is present.
        self.omitted_at = omitted_at

    def __set_name__(self, owner, name):
        self.name = name

    def __get__(self, comp, owner=None):
        return self if comp is None else comp._param_syms[self.name]

    @property
    def bounds(self) -> Bounds:
        return self.check if isinstance(self.check, Bounds) else _KIND_BOUNDS[self.check]

    def validate(self, comp_name: str, value) -> float:
        """``value`` as a float in range, or an EveryCalcError naming ``comp_name.name``."""
        key = f"{comp_name}.{self.name}"
        return within(key, as_number(key, value, self.unit), self.bounds, self.unit, value)


def as_number(key: str, value, unit: str) -> float:
    """``value`` as a float (an int too large for one, 10**400, as inf, for the range check
    to refuse), or an EveryCalcError: a bool, a string or None is no number."""
    wanted = f"{key} must be a number{f' in {unit}' if unit not in ('', '1') else ''}, got {shown(value)}."
    if isinstance(value, (bool, str, bytes)) or value is None:
        raise EveryCalcError(wanted)
    try:
        return float(value)
    except OverflowError:
        return math.inf
    except (TypeError, ValueError):
        raise EveryCalcError(wanted) from None


def within(key: str, number: float, bounds: Bounds, unit: str, written=None) -> float:
    """``number`` if finite and in ``bounds``, else an EveryCalcError that names ``key``
    and gives the range; ``written`` is what the user wrote, when it was not a number."""
    si_unit = f" {unit}" if unit != "1" else ""
    got = f"{shown(written)} = {number:g}{si_unit}" if isinstance(written, str) else f"{number:g}"
    if not math.isfinite(number):
        raise EveryCalcError(f"{key} must be a finite number{' in' + si_unit if si_unit else ''}, got {got}.")
    if not bounds.holds(number):
        raise EveryCalcError(f"{key} must be {bounds.text(unit)}, got {got}.")
    return number


@dataclass
class Var:
    """A model variable: an unknown, or a state when it has a derivative."""
    sym: ca.SX
    unit: str
    doc: str
    der: ca.SX | None = None  # derivative symbol for states
    start: float = 0.0        # initial value for states (the mechanism starts at rest)

    @property
    def name(self) -> str:
        return self.sym.name()


@dataclass
class Port:
    """Potentials are equal across a connection; flows sum to zero."""
    kind: str
    owner: str
    name: str
    potentials: dict[str, ca.SX]
    flows: dict[str, ca.SX]

    def __getattr__(self, item):
        try:
            return {**self.potentials, **self.flows}[item]
        except KeyError:
            raise AttributeError(item) from None


# Port kinds: (potential names, flow names, units).  Flanges carry speed rather
# than angle: every dynamic here is first order in speed, and a component that
# needs a position (spring, arm gravity, the body) integrates its own; flattening
# then merges states that are the same integral.
PORT_KINDS = {
    "pin": ({"v": "V"}, {"i": "A"}),
    "rotational": ({"w": "rad/s"}, {"tau": "N*m"}),
    "translational": ({"v": "m/s"}, {"f": "N"}),
}


class _Params:
    """``params()``: the Params a component class declares, by name; asked of a component,
    only those it has (a Param left out at its ``omitted_at`` value is not there)."""

    def __get__(self, comp, owner):
        def params() -> dict[str, Param]:
            out = {}
            for klass in reversed(owner.__mro__):
                out.update({k: v for k, v in vars(klass).items() if isinstance(v, Param)})
            return out if comp is None else {k: v for k, v in out.items() if k not in comp.omitted}
        return params


class Component:
    """Base of every component: declares symbols and returns equations."""
    params = _Params()

    def __init__(self, name: str, **values):
        self.name = name
        self.omitted: set[str] = set()
        self.rates: list[tuple[ca.SX, ca.SX]] = []   # (variable, its rate's symbol): see rate()
        self.vars: dict[str, Var] = {}
        self.ports: dict[str, Port] = {}
        self._param_syms: dict[str, ca.SX] = {}
        self.param_values: dict[str, float] = {}
        params = self.params()
        unknown = set(values) - set(params)
        if unknown:
            raise EveryCalcError(f"{name}: unknown parameter(s) {sorted(unknown)}; "
                                 f"known: {sorted(params)}.")
        for pname, p in params.items():
            value = values.get(pname, p.default)
            if value is None:
                raise EveryCalcError(f"{name}.{pname} is required ({p.doc}, {p.unit}).")
            if (p.omitted_at is not None and isinstance(value, (int, float)) and not isinstance(value, bool)
                    and value == p.omitted_at):
                self.omitted.add(pname)
                continue
            if isinstance(value, ca.SX):
                # Bound to other components' parameters (a controller's motor count,
                # a numerical scale): one symbol, so a sweep changes both together.
                self._param_syms[pname] = value
                continue
            self.param_values[pname] = p.validate(name, value)
            self._param_syms[pname] = ca.SX.sym(f"{name}.{pname}")

    # -- declarations ---------------------------------------------------
    def var(self, name: str, unit: str, doc: str) -> ca.SX:
        sym = ca.SX.sym(f"{self.name}.{name}")
        self.vars[name] = Var(sym, unit, doc)
        return sym

    def state(self, name: str, unit: str, doc: str) -> tuple[ca.SX, ca.SX]:
        """A differential variable; returns (symbol, its time derivative)."""
        sym = self.var(name, unit, doc)
        der = ca.SX.sym(f"der({self.name}.{name})")
        self.vars[name].der = der
        return sym, der

    def rate(self, sym: ca.SX) -> ca.SX:
        """The time derivative of one of this component's variables that is no state of its own
        (a port's speed), for a law that needs an acceleration: flattening puts in the rate of
        what the variable turns out to be, which must be a function of the states (a body's
        speed); a variable the algebraic loop determines has no rate, and flattening says so."""
        der = ca.SX.sym(f"der({sym.name()})")
        self.rates.append((sym, der))
        return der

    def port(self, kind: str, name: str) -> Port:
        pots, flows = PORT_KINDS[kind]
        port = Port(kind, self.name, name,
                    {k: self.var(f"{name}.{k}", u, f"{kind} port {name}: {k}") for k, u in pots.items()},
                    {k: self.var(f"{name}.{k}", u, f"{kind} port {name}: {k} (into the component)")
                     for k, u in flows.items()})
        self.ports[name] = port
        return port

    def equations(self) -> list[ca.SX]:
        """Residuals that are zero on a solution."""
        raise NotImplementedError


class OnePort(Component):
    """Two pins; v = p.v - n.v across, i = p.i through (Modelica's OnePort)."""

    def __init__(self, name: str, **values):
        super().__init__(name, **values)
        self.p, self.n = self.port("pin", "p"), self.port("pin", "n")
        self.v = self.var("v", "V", "voltage across, p minus n")
        self.i = self.var("i", "A", "current through, into p")

    def equations(self):
        return [self.v - (self.p.v - self.n.v), self.p.i + self.n.i, self.i - self.p.i]


class TwoFlange(Component):
    """Rotational flange_a -> flange_b element (a gear, a clamp)."""

    def __init__(self, name: str, **values):
        super().__init__(name, **values)
        self.flange_a = self.port("rotational", "flange_a")
        self.flange_b = self.port("rotational", "flange_b")

    def equations(self):
        return []


# A kink in a DAE (a limit engaging) makes IDAS's Newton iteration fail with the
# step size driven to zero.  These clamps are smooth within ``SOFTNESS`` of the
# bound's size and exact outside that band: a 1e-6 relative rounding at the
# corner, and nothing anywhere else, however far the bound is from the signal
# (a sqrt-rounded clamp is off by SOFTNESS^2 of the bound everywhere, which for a
# traction cap of 1e12 times the drive's torque is more than the torque itself).
SOFTNESS = 1e-6

# So that inspection can print clamp(x, lo, hi) and bound(x, lo, hi) rather than
# their smooth expansions: the node each call returns (CasADi's element_hash, its
# address) -> (function, x, lo, hi, size).  An entry holds its node, so the address
# is not reused while it is listed; the oldest go first past _NAMED_MAX.
_NAMED: dict[int, tuple] = {}
_NAMED_MAX = 100_000


def _record(fn: str, out, x, lo, hi, size):
    if isinstance(out, ca.SX) and out.is_scalar() and not out.is_constant():
        if len(_NAMED) >= _NAMED_MAX:
            del _NAMED[next(iter(_NAMED))]
        # ca.SX(a) only for numbers: copying an SX through that constructor costs 0.2 ms
        _NAMED[out.element_hash()] = (out, fn, *(a if isinstance(a, ca.SX) else ca.SX(a) for a in (x, lo, hi, size)))
    return out


def named_node(e) -> tuple | None:
    """(function, x, lo, hi, size) if e is the node a smooth_clamp or soft_bound returned."""
    entry = _NAMED.get(e.element_hash())
    return entry[1:] if entry is not None else None


def _phi(u):
    """0 for u <= -1, u for u >= 1, and (u + 1)^3 (3 - u) / 16 between: the two joined with
    matching first and second derivatives, so a rounded corner leaves IDAS a C2 residual."""
    return ca.if_else(u <= -1, 0, ca.if_else(u >= 1, u, (u + 1) ** 3 * (3 - u) / 16))


def smooth_clamp(x, lo, hi, size):
    """clamp(x, lo, hi), exact but within w = SOFTNESS * size of either bound, where its
    corners are rounded: min(x, hi) as x - w*phi((x - hi)/w), then max(., lo) as
    y + w*phi((lo - y)/w).  (No negation on top: CasADi folds a - (-b) into a + b, and the
    clamp's node would vanish from the equation that uses it, and from its printing.)"""
    w = SOFTNESS * size
    below_hi = x - w * _phi((x - hi) / w)
    return _record("clamp", below_hi + w * _phi((lo - below_hi) / w), x, lo, hi, size)


def soft_bound(x, lo, hi, size):
    """x inside [lo, hi], exactly; beyond, a smooth turn that stays within
    SOFTNESS * size of the bound.  For a bound the normal state sits on (a
    terminal voltage at full duty), where smooth_clamp would be off by half the
    rounding all the time."""
    w = SOFTNESS * size
    return _record("bound", ca.if_else(x > hi, hi + w * ca.tanh((x - hi) / w),
                                       ca.if_else(x < lo, lo + w * ca.tanh((x - lo) / w), x)),
                   x, lo, hi, size)
