"""Flattening's steps after the derivative equations (system.py): bodies joined through ideal
constraints reduced to one, the rates components ask for put in, and states that are one
integral merged.  ``work`` is flattening's system.py._Work: the equations left, the unknowns,
the observed expressions and the derivatives."""
from __future__ import annotations

import casadi as ca

from .affine import solve_affine
from .errors import EveryCalcError


def reduce_rigid_bodies(work, states, written: list, params, keep: set[str]) -> dict[str, ca.SX]:
    """Bodies joined through ideal constraints (a rotor through a gearbox to the load) become
    one.  An equation left with states only is such a constraint, g(x) = 0: it gives one of
    the states it joins as an expression of the others (a body named in ``keep``, else the
    later-declared, keeps its states), and since it holds at every instant, so does its rate,
    dg/dx * der(x) = 0.  That rate replaces it; it is what determines the torque the
    constraint carries (the index reduction), and eliminating that torque lumps the inertias,
    each reflected through the gearbox equations as written, efficiency included:
    m + eta*N*J*G^2/r^2 for a rotor through a gearbox and a wheel.  Returns each removed
    state -> its expression."""
    reduced: dict[str, ca.SX] = {}
    live = list(states)
    p_syms, p_vals = ca.vertcat(*[s for s, _ in params]), [v for _, v in params]
    idx = 0
    while idx < len(work.ids):
        res, origin = work.live[work.ids[idx]]
        zs = ca.vertcat(*work.unknowns.values()) if work.unknowns else ca.SX(0, 1)
        joined = [v for v in live if ca.depends_on(res, v.sym)]
        if ca.depends_on(res, zs) or not joined:
            idx += 1
            continue
        gone = expr = None
        for v in sorted(joined, key=lambda v: v.name.rpartition(".")[0] in keep):   # the first declared gives way
            expr = solve_affine(res, v.sym, work.positive, sums=True)
            if expr is not None:
                gone = v
                break
        if gone is None:
            raise EveryCalcError(f"{origin}: an equation constrains {', '.join(v.name for v in joined)} "
                                 "with a coefficient some parameter value makes zero (bodies joined twice over, "
                                 "through two paths?); remove one of the paths, or join the bodies through a clamp.")
        at_start = ca.substitute(ca.substitute(expr, ca.vertcat(*[v.sym for v in live]),
                                               ca.DM([v.start for v in live])), p_syms, ca.DM(p_vals))
        if abs(float(ca.evalf(at_start)) - gone.start) > 1e-12 * (1 + abs(gone.start)):
            raise EveryCalcError(f"{origin}: {gone.name} starts at {gone.start:g}, which the constraint "
                                 f"does not allow; start the bodies it joins consistently.")
        x = ca.vertcat(*[v.sym for v in live])
        rate = ca.mtimes(ca.jacobian(res, x), ca.vertcat(*[work.ode_of[v.name] for v in live]))
        written.append((rate, f"d/dt of {origin}"))
        work.replace(idx, len(written) - 1, rate, f"d/dt of {origin}")
        live = [v for v in live if v is not gone]
        del work.ode_of[gone.name]
        work.observe(gone.name, expr)
        reduced[gone.name] = expr
        work.substitute([gone.sym], [expr])
        idx = 0     # a substitution may leave another equation with states only
    return reduced


def put_in_rates(work, states, rates) -> None:
    """Each rate a component asked for (Component.rate) as dv/dx * der(x), where its
    variable v has become a function of the states; where v depends on an algebraic
    unknown, no such rate exists, and the component's law cannot be used there."""
    if not rates:
        return
    x = ca.vertcat(*[v.sym for v in states])
    zs = ca.vertcat(*work.unknowns.values()) if work.unknowns else ca.SX(0, 1)
    ode = ca.vertcat(*[work.ode_of[v.name] for v in states])
    ders = []
    for var, der in rates:
        expr = work.observed.get(var.name(), var)
        if ca.depends_on(expr, zs):
            raise EveryCalcError(
                f"{der.name()}: the law of {var.name().partition('.')[0]} needs the rate of {var.name()}, "
                "but that is no function of the states (no inertia on that side); "
                "use the component meant for a side without inertia.")
        ders.append(ca.mtimes(ca.jacobian(expr, x), ode))
    work.substitute([d for _, d in rates], ders)


def merge_states(work, states, reduced: dict) -> tuple[list, dict]:
    """States that integrate the same expression from the same start are one (a spring's
    travel is the body's): the first declared stays.  After a reduction, a state that
    integrates a constant multiple of the speed another integrates as it is (a reduced
    rotor's angle, ratio times the load's) is that multiple of it, both from rest."""
    kept, merged = [], {}
    simple: dict[int, tuple] = {}   # an ode's node -> (the ode, kept so the node lives; it simplified)

    def simplified(ode):
        node = ode.element_hash()
        if node not in simple:
            simple[node] = (ode, ca.simplify(ode))
        return simple[node][1]

    for v in states:
        ode_v = simplified(work.ode_of[v.name])
        twin = next((k for k in kept if k.start == v.start
                     and _same(simplified(work.ode_of[k.name]), ode_v)), None)
        if twin is not None:
            if _integrates_its_own_speed(v, ode_v) and not _integrates_its_own_speed(twin, ode_v):
                # A reduced body's angle, and its rotor's before it: the body's own names it.
                kept = [v if s is twin else s for s in kept]
                v, twin = twin, v
            work.observe(v.name, twin.sym)
            merged[v.name] = twin.name
            work.substitute([v.sym], [twin.sym])
            continue
        multiple = _multiple(work, kept, v) if reduced else None
        if multiple is not None:
            gone, factor, stays = multiple
            work.observe(gone.name, factor * stays.sym)
            reduced[gone.name] = factor * stays.sym
            work.substitute([gone.sym], [factor * stays.sym])
            if gone is not v:
                kept = [v if s is gone else s for s in kept]
            continue
        kept.append(v)
    return kept, merged


def _same(a, b) -> bool:
    """ca.is_equal(a, b, 20), without the call where either is a symbol: then only the same
    node is equal."""
    if a.is_symbolic() or b.is_symbolic():
        return a.element_hash() == b.element_hash()
    return ca.is_equal(a, b, 20)


def _integrates_its_own_speed(v, ode) -> bool:
    """Whether state v's derivative is a speed of v's own component (load.phi's load.w)."""
    return ode.is_symbolic() and ode.name().rpartition(".")[0] == v.name.rpartition(".")[0]


def _multiple(work, kept, v):
    """(gone, c, stays): of v and a kept state, both from rest, the one whose derivative is c
    times the other's, where the other's is a bare speed and c a constant or parameters."""
    variables = ca.vertcat(*work.unknowns.values(), *[s.sym for s in kept], v.sym)
    for k in kept:
        for gone, stays in ((k, v), (v, k)):
            speed, ode = (ca.simplify(work.ode_of[n.name]) for n in (stays, gone))
            if gone.start != 0 or stays.start != 0 or not speed.is_symbolic():
                continue
            factor = ca.jacobian(ode, speed)
            if not ca.depends_on(factor, variables) and ca.simplify(ode - factor * speed).is_zero():
                return gone, factor, stays
    return None
