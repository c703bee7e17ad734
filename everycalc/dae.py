"""The flat DAE: der(x) = ode(x, z, p), 0 = alg(x, z, p), with observed outputs.

Parameters stay CasADi symbols; ``p_values`` are the numbers the mechanism file
gave.  The same object serves every study (steady state, transient, sweeps,
derivatives) and, later, FMU export, without rebuilding.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from .components.base import as_number, within
from .errors import EveryCalcError, shown
from .names import NO_PARAMETER
from .units import finite


@dataclass
class Derivation:
    """How flattening got from the equations as written to this DAE (for inspection).

    ``equations`` are the components' and connections' residuals, untouched, with
    their origin; the indices below point into that list.  Which equation gives which
    eliminated unknown is left to inspection (equations.py), which matches them on the
    equations as written: flattening's own order pairs an unknown with an equation it
    entered only by substitution.
    """
    equations: list[tuple[ca.SX, str]]
    variables: list[str]              # every variable, in declaration order
    ode: dict[str, int]               # state (kept or merged) -> its derivative equation
    alg: list[int]                    # one per residual of ``Dae.alg``
    merged: dict[str, str]            # state -> the state it was merged into (the same integral)
    bound: dict[str, ca.SX]           # parameter bound to an expression of others -> that expression
    # state -> its expression in the states kept, where bodies joined rigidly were reduced to one
    reduced: dict[str, ca.SX] = field(default_factory=dict)


@dataclass
class Dae:
    name: str
    x: list[ca.SX]
    x_units: list[str]
    x0: list[float]
    ode: list[ca.SX]
    z: list[ca.SX]
    alg: list[ca.SX]
    alg_origin: list[str]
    p: list[ca.SX]
    p_values: list[float]
    observed: dict[str, ca.SX]
    p_checks: dict = field(default_factory=dict)   # name -> Param: the ranges a value may take
    units: dict[str, str] = field(default_factory=dict)
    derivation: Derivation | None = None
    # A mechanism file's keys for its parameters, where they differ from the parameter's name:
    # key -> (parameter, scale), the parameter being scale times the key's value
    # (drive.diameter -> drive.radius at 0.5).  Set by mechanism.py; a System built in code has none.
    aliases: dict[str, tuple[str, float]] = field(default_factory=dict)
    # A name this mechanism lacks -> why, and what adds it ("this mechanism has no current limit; ...").
    missing: dict[str, str] = field(default_factory=dict)
    # parameter -> (Bounds, why): a narrower range the mechanism holds it to, and the sentence
    # that says why (mechanism/back_drive.py: the seed's gearbox kept where nothing back-drives it).
    guards: dict = field(default_factory=dict)

    # -- names -----------------------------------------------------------
    # Each a fresh list of names read once from the symbols (a CasADi call each: 30 of them
    # were 5% of a short solve).
    @property
    def x_names(self) -> list[str]:
        return list(self._names[0])

    @property
    def z_names(self) -> list[str]:
        return list(self._names[1])

    @property
    def p_names(self) -> list[str]:
        return list(self._names[2])

    @cached_property
    def _names(self) -> tuple[tuple[str, ...], ...]:
        return tuple(tuple(s.name() for s in syms) for syms in (self.x, self.z, self.p))

    # -- the one place a parameter's name is read -------------------------------
    def resolve(self, name) -> tuple[str, float]:
        """(parameter, scale) for a parameter's name (scale 1) or a mechanism file's key
        (``drive.diameter`` -> ``("drive.radius", 0.5)``): the parameter is scale times a
        value given under ``name``.  Anything else is an EveryCalcError that says what
        this mechanism lacks, or suggests only names it has."""
        if isinstance(name, str):
            if name in self._names[2]:
                return name, 1.0
            if name in self.aliases:
                return self.aliases[name]
        raise EveryCalcError(self._unknown(name))

    def unit_of(self, name: str) -> str:
        """The SI unit of a variable, a parameter or a file key for one ("" if none)."""
        return self.units.get(self.aliases.get(name, (name,))[0], "")

    def _unknown(self, name) -> str:
        head = f"{shown(name)} is not a parameter of {shown(self.name)}"
        if isinstance(name, str) and name in self.missing:
            return f"{head}: {self.missing[name]}"
        bound = self.derivation.bound if self.derivation else {}
        if isinstance(name, str) and name in bound:
            follows = ", ".join(s.name() for s in ca.symvar(bound[name]))
            return (f"{head}: here it follows {follows} ({name} = {bound[name]}); "
                    f"vary {'that' if ',' not in follows else 'those'} instead.")
        section = name.partition(".")[0] if isinstance(name, str) else ""
        if section in ("target", "analysis") or name in NO_PARAMETER:
            # A file key that says what to compute or names a thing, not a figure of the model.
            what = {"target": "the target is what a run goes to, not a parameter of the model",
                    "analysis": "[analysis] says how figures are reported, not a parameter of the model"}
            return f"{head}: {what.get(section, f'{name} is not a number the model takes')}; `everycalc inspect` lists them."
        # Suggest only names this mechanism has; a typo of one it lacks gets what adds that part.
        options = list(self._names[2]) + list(self.aliases) + list(self.missing)
        close = difflib.get_close_matches(name, options, n=1) if isinstance(name, str) and len(name) < 100 else []
        if close and close[0] in self.missing:
            return f"{head}: if {close[0]} is meant, {self.missing[close[0]]}"
        hint = f" Did you mean {close[0]!r}?" if close else ""
        return f"{head}.{hint} `everycalc inspect` lists them."

    def parameters(self, **overrides: float) -> np.ndarray:
        """Parameter vector, with values overridden by name (``{"load.mass": 70}``) or by
        the mechanism file's key (``{"drive.diameter": 0.1}``: a radius of 0.05 m), SI.

        An override gets the same checks as a value in a mechanism file, so a sweep
        cannot reach a mass of zero or an efficiency above one; a range is given in
        the name the override used (a diameter's is twice the radius's).
        """
        if not overrides:  # the file's values, checked once (every solve starts here)
            return self._checked_file_values.copy()
        return self._parameters(overrides)

    @cached_property
    def _checked_file_values(self) -> np.ndarray:
        return self._parameters({})

    def _parameters(self, overrides: dict) -> np.ndarray:
        values = dict(zip(self.p_names, self.p_values))
        given: dict[str, str] = {}  # parameter -> the name that set it
        for name, value in overrides.items():
            param, scale = self.resolve(name)
            if param in given:
                raise EveryCalcError(f"{given[param]} and {name} both set {param}; give one.")
            given[param] = name
            values[param] = scale * self._value(name, param, scale, value)
        for name, check in self.p_checks.items():
            # A bound on another parameter of the same component (free current below stall current).
            other = f"{name.rsplit('.', 1)[0]}.{check.bounds.below}" if check.bounds.below else None
            if other in values and name in values and not values[name] < values[other]:
                raise EveryCalcError(f"{name} must be less than {other}, got {values[name]:g} and "
                                     f"{values[other]:g}.")
        for param, (bounds, why) in self.guards.items():
            if not bounds.holds(values[param]):
                unit = self.p_checks[param].unit if param in self.p_checks else "1"
                shown_unit = "" if unit == "1" else f" {unit}"
                raise EveryCalcError(f"{given.get(param, param)} = {values[param]:g}{shown_unit} "
                                     f"(not {bounds.text(unit)}): {why}.")
        return np.array([values[n] for n in self.p_names], dtype=float)

    def _value(self, name: str, param: str, scale: float, value) -> float:
        """``value`` given under ``name`` (a parameter, or a file key ``scale`` times it),
        checked against the parameter's range in ``name``'s terms."""
        check = self.p_checks.get(param)
        if check is None:
            return finite(value, name)
        if name == param:
            return check.validate(name.rsplit(".", 1)[0], value)
        return within(name, as_number(name, value, check.unit), check.bounds.scaled(1 / scale), check.unit)

    def checked(self, p) -> np.ndarray:
        """A parameter vector given whole (``Simulator.run(p)``), with the same checks as
        ``parameters``: a NaN put in by hand must not reach a study."""
        try:
            p = np.asarray(p, dtype=float)
        except (TypeError, ValueError):
            raise EveryCalcError(f"a parameter vector must be numbers, got {shown(p)}.") from None
        if p.shape != (len(self.p),):
            raise EveryCalcError(f"a parameter vector of {shown(self.name)} has {len(self.p)} numbers "
                                 f"({', '.join(self.p_names)}), got shape {p.shape}.")
        lowest, highest, whole, pairs = self._ranges
        # This runs every solve: plain floats (numpy's per-call cost is most of a 15-element check);
        # NaN fails every comparison, and parameters() then says which value is wrong and why.
        v = p.tolist()
        if (all(lo <= x <= hi for lo, x, hi in zip(lowest, v, highest)) and all(v[i] == round(v[i]) for i in whole)
                and all(v[i] < v[j] for i, j in pairs)):
            return p
        return self.parameters(**dict(zip(self.p_names, v)))

    @cached_property
    def _ranges(self):
        """Every parameter's lowest allowed value (the next float above an excluded end) and
        highest, the indices of whole numbers, and the index pairs (i, j) where p[i] < p[j]
        must hold, for checked()'s quick test."""
        names = self.p_names
        bounds = [(self.p_checks[n].bounds if n in self.p_checks else None) for n in names]
        lowest = [(math.nextafter(b.lo, math.inf) if b.lo_open else b.lo) if b else -math.inf for b in bounds]
        highest = [b.hi if b else math.inf for b in bounds]
        for i, n in enumerate(names):   # a guard narrows the range; parameters() says why
            if n in self.guards:
                g = self.guards[n][0]
                low = math.nextafter(g.lo, math.inf) if g.lo_open else g.lo
                lowest[i], highest[i] = max(lowest[i], low), min(highest[i], g.hi)
        whole = [i for i, b in enumerate(bounds) if b and b.whole]
        partners = {i: f"{n.rsplit('.', 1)[0]}.{b.below}" for i, (n, b) in enumerate(zip(names, bounds)) if b and b.below}
        pairs = [(i, names.index(other)) for i, other in partners.items() if other in names]
        return lowest, highest, whole, pairs

    def expr(self, name: str) -> ca.SX:
        """Any variable or parameter as an expression of (x, z, p)."""
        for syms, names in zip((self.x, self.z, self.p), self._names):   # the names read once (_names)
            if name in names:
                return syms[names.index(name)]
        if name in self.observed:
            return self.observed[name]
        raise KeyError(f"{name!r} is not a variable of {self.name}")

    # -- symbolic vectors and functions ------------------------------------
    @cached_property
    def xs(self) -> ca.SX:
        return ca.vertcat(*self.x)

    @cached_property
    def zs(self) -> ca.SX:
        return ca.vertcat(*self.z) if self.z else ca.SX(0, 1)

    @cached_property
    def ps(self) -> ca.SX:
        return ca.vertcat(*self.p)

    @cached_property
    def odes(self) -> ca.SX:
        return ca.vertcat(*self.ode)

    @cached_property
    def algs(self) -> ca.SX:
        return ca.vertcat(*self.alg) if self.alg else ca.SX(0, 1)

    # -- for people ----------------------------------------------------------
