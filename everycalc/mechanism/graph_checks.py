"""A graph's whole-system checks, before flattening: every port connected, each piece of
the graph a mechanism of its own, no two ideal batteries in parallel.

A graph may fall into pieces joined by no connection: two mechanisms each on its own
battery (each piece a supply, a motor and a body) are one file's, run together.  A piece
without them is a mistake, said by name: a body in it has no force on it from any drive
(it would coast as nothing in the file moves it: structurally it is no part of the
mechanism), and any other piece is cut off from the rest.
"""
from __future__ import annotations

from .. import components as c
from ..components.subsystem import Subsystem
from ..errors import EveryCalcError
from ..system import System

BODIES = (c.Mass, c.Inertia)


def check_whole(system: System, exposed: dict) -> None:
    """Every port connected, every piece a mechanism, no ideal batteries in parallel."""
    nodes = {(p.owner, p.name): i for i, ports in enumerate(system.connections) for p in ports}
    parts = [comp for comp in system.components.values() if not isinstance(comp, Subsystem)]
    for comp in parts:
        for pname, port in comp.ports.items():
            if (port.owner, port.name) not in nodes:
                shown_as = exposed.get((port.owner, port.name), f"{comp.name}.{pname}")
                raise EveryCalcError(f"{shown_as} is not connected; add it to a connection (every port is "
                                     f"joined to another: a flange with nothing on it has no force to balance).")
    pieces = _pieces(system, parts)
    whole = [g for g in pieces if _is_mechanism(system, g)]
    if len(pieces) > 1 and len(whole) < len(pieces):
        main = max(whole or pieces, key=len)
        _refuse_piece(system, next(g for g in pieces if g not in whole and g is not main), main)
    if len(pieces) > 1:   # each circuit its own reference: without one its voltages float
        for piece in pieces:
            if not any(isinstance(system.components[n], c.Ground) for n in piece):
                battery = next(n for n in piece if isinstance(system.components[n], c.Battery))
                raise EveryCalcError(f"{battery}.n: the circuit of {battery} ({', '.join(piece[:4])}"
                                     f"{', ...' if len(piece) > 4 else ''}) has no Ground, and no connection "
                                     f"joins it to another's; add a Ground's g to the connection of {battery}.n.")
    _check_parallel_sources(system, nodes)


def _pieces(system: System, parts: list) -> list[list[str]]:
    """The components in groups joined by connections (within a component, through its own ports)."""
    parent = {comp.name: comp.name for comp in parts}

    def root(n):
        while parent[n] != n:
            parent[n] = parent[parent[n]]
            n = parent[n]
        return n
    for ports in system.connections:
        for p in ports[1:]:
            parent[root(p.owner)] = root(ports[0].owner)
    groups: dict[str, list[str]] = {}
    for comp in parts:
        groups.setdefault(root(comp.name), []).append(comp.name)
    return list(groups.values())


def _is_mechanism(system: System, piece: list[str]) -> bool:
    """A supply, a motor and a body: a mechanism on its own battery."""
    kinds = [system.components[n] for n in piece]
    return all(any(isinstance(k, cls) for k in kinds) for cls in (c.Battery, c.DCMotor, BODIES))


def _refuse_piece(system: System, apart: list[str], main: list[str]) -> None:
    rest = f"{', '.join(main[:4])}{', ...' if len(main) > 4 else ''}"
    them = "it" if len(apart) == 1 else "them"
    bodies = [n for n in apart if isinstance(system.components[n], BODIES)]
    if bodies and not any(isinstance(system.components[n], c.DCMotor) for n in apart):
        body = bodies[0]
        flange = f"{body}.flange"
        node = next(ports for ports in system.connections if any(f"{p.owner}.{p.name}" == flange for p in ports))
        beside = [f"{p.owner}.{p.name}" for p in node if f"{p.owner}.{p.name}" != flange]
        raise EveryCalcError(
            f"{flange}: {body} has no force on it from the drive (its flange joins only {', '.join(beside)}, "
            f"and nothing joins {', '.join(apart)} to the rest: {rest}); connect {flange} to the mechanism, where "
            f"a wheel or gearbox drives it, or remove {them}.")
    port = next(iter(system.components[apart[0]].ports))
    raise EveryCalcError(f"{', '.join(apart)} {'has' if len(apart) == 1 else 'have'} no path to the rest "
                         f"({rest}): nothing from the drive reaches {them}, and {them} "
                         f"{'is' if len(apart) == 1 else 'are'} no mechanism of {them} own (a battery, a motor "
                         f"and a body); connect {apart[0]}.{port} to the mechanism, or remove {them}.")


def _check_parallel_sources(system: System, nodes: dict) -> None:
    """Two ideal batteries across the same nodes fix one voltage twice and leave their
    currents undetermined: a structurally singular system, said by name before flattening."""
    ideal = [b for b in system.components.values() if isinstance(b, c.Battery)
             and b.param_values.get("resistance", 1.0) == 0.0]
    across: dict[tuple, str] = {}
    for b in ideal:
        key = (nodes[b.name, "p"], nodes[b.name, "n"])
        if key in across or key[::-1] in across:
            other = across.get(key, across.get(key[::-1]))
            raise EveryCalcError(f"{b.name}.p and {other}.p: two ideal batteries (no resistance) in parallel fix "
                                 f"one voltage twice and leave the current each gives undetermined; give each a "
                                 f"resistance, or keep one battery.")
        across[key] = b.name
