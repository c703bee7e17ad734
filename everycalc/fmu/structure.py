"""The FMU's ``<ModelStructure>``: which knowns each unknown depends on.

An output or a derivative is an expression of (x, z, p), and z depends on x
and p through the algebraic loop 0 = g(x, z, p): dz/dk = -(dg/dz)^-1 dg/dk.
Its structure is that of a generic matrix with dg/dz's pattern, inverted:
taken here from one instance with random entries on the pattern (nonzero
with probability one where the structure allows it, as structural analysis
defines it), so a dependency through the loop is listed even when no single
equation shows it.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .interface import Interface, Variable


def _pattern(jac: ca.SX) -> np.ndarray:
    sp = jac.sparsity()
    out = np.zeros(sp.shape, dtype=bool)
    rows, cols = sp.get_triplet()
    out[rows, cols] = True
    return out


def _random_on(pattern: np.ndarray, rng) -> np.ndarray:
    return np.where(pattern, rng.uniform(1.0, 2.0, pattern.shape) * rng.choice([-1, 1], pattern.shape), 0.0)


def dependencies(iface: Interface, unknowns: list[Variable], knowns: list[Variable]) -> dict[int, list[int]]:
    """Value references of the knowns each unknown depends on, structurally."""
    dae = iface.dae
    k = ca.vertcat(*[v.expr for v in knowns])
    e = ca.vertcat(*[v.expr for v in unknowns])
    direct = _pattern(ca.jacobian(e, k))
    if dae.z:
        rng = np.random.default_rng(7)
        gz, gk = _pattern(ca.jacobian(dae.algs, dae.zs)), _pattern(ca.jacobian(dae.algs, k))
        dz_dk = np.linalg.solve(_random_on(gz, rng), _random_on(gk, rng))
        through = _random_on(_pattern(ca.jacobian(e, dae.zs)), rng) @ dz_dk
        direct = direct | (np.abs(through) > 1e-12)
    return {u.vr: sorted(kv.vr for kv, on in zip(knowns, row) if on) for u, row in zip(unknowns, direct)}


def model_structure(iface: Interface) -> dict[str, list[tuple[Variable, list[int]]]]:
    """Outputs and derivatives on the states and the input (the knowns of
    continuous-time and step mode); initial unknowns on the input, the
    parameters and the states' start values (the knowns of initialization)."""
    vs = iface.variables
    states = [v for v in vs if v.causality == "local" and v.initial == "exact"]
    inputs = iface.by_causality("input")
    params = iface.by_causality("parameter")
    outputs = iface.by_causality("output")
    derivatives = [v for v in vs if v.derivative is not None]
    running = dependencies(iface, outputs + derivatives, states + inputs)
    initial = sorted(outputs + derivatives + iface.by_causality("calculatedParameter"), key=lambda v: v.vr)
    at_start = dependencies(iface, initial, inputs + states + params)
    return {
        "outputs": [(v, running[v.vr]) for v in outputs],
        "derivatives": [(v, running[v.vr]) for v in derivatives],
        "initial": [(v, at_start[v.vr]) for v in initial],
    }
