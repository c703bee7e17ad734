"""The flat DAE: der(x) = ode(x, z, p), 0 = alg(x, z, p), with observed outputs.

Parameters stay CasADi symbols; ``p_values`` are the numbers the mechanism file
gave.  The same object serves every study (steady state, transient, sweeps,
derivatives) and, later, FMU export, without rebuilding.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np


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
    units: dict[str, str] = field(default_factory=dict)

    # -- names -----------------------------------------------------------
    @property
    def x_names(self) -> list[str]:
        return [s.name() for s in self.x]

    @property
    def z_names(self) -> list[str]:
        return [s.name() for s in self.z]

    @property
    def p_names(self) -> list[str]:
        return [s.name() for s in self.p]

    def parameters(self, **overrides: float) -> np.ndarray:
        """Parameter vector, with values overridden by name (``{"load.mass": 70}``)."""
        values = dict(zip(self.p_names, self.p_values))
        unknown = set(overrides) - set(values)
        if unknown:
            raise KeyError(f"unknown parameter(s) {sorted(unknown)}")
        values.update(overrides)
        return np.array([values[n] for n in self.p_names], dtype=float)

    def expr(self, name: str) -> ca.SX:
        """Any variable or parameter as an expression of (x, z, p)."""
        for syms in (self.x, self.z, self.p):
            for s in syms:
                if s.name() == name:
                    return s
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

    def function(self, name: str, outputs: list[str]) -> ca.Function:
        """A CasADi Function (x, z, p) -> the named variables, stacked."""
        out = ca.vertcat(*[self.expr(n) for n in outputs])
        return ca.Function(name, [self.xs, self.zs, self.ps], [out], ["x", "z", "p"], ["y"])

    def dae_dict(self) -> dict:
        d = {"x": self.xs, "p": self.ps, "ode": self.odes}
        if self.z:
            d.update(z=self.zs, alg=self.algs)
        return d

    # -- for people ----------------------------------------------------------
    def describe(self) -> dict:
        """The flat model as readable equations (the ``inspect`` command)."""
        return {
            "states": [{"name": n, "unit": u, "start": s} for n, u, s in
                       zip(self.x_names, self.x_units, self.x0)],
            "algebraic": [{"name": n, "unit": self.units.get(n, "")} for n in self.z_names],
            "parameters": {n: v for n, v in zip(self.p_names, self.p_values)},
            "equations": [f"der({n}) = {e}" for n, e in zip(self.x_names, self.ode)]
            + [f"0 = {e}    # {o}" for e, o in zip(self.alg, self.alg_origin)],
            "observed": {n: str(e) for n, e in self.observed.items()},
        }
