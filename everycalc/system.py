"""Connect components and flatten them into one small semi-explicit DAE.

Flattening, in the spirit of ModelingToolkit's structural_simplify:
  1. gather every component equation and every connection equation;
  2. eliminate, one at a time, each unknown that some equation gives
     explicitly (it appears affinely with a constant nonzero coefficient):
     aliases from connections first, then definitions such as a motor's
     current; eliminated unknowns stay queryable as "observed" expressions;
  3. solve each derivative equation for its derivative;
  4. reduce bodies joined through ideal constraints to one (a rotor geared to
     the load), put in the rates components ask for, and merge states that are
     the same integral (a spring's travel and the body's): reduction.py;
  5. what is left is the genuine algebraic loop (bus voltage through the
     battery resistance, a slipping clamp, a current limit): 0 = alg(x, z, p).
docs/architecture.md (Flattening) tells each step.
"""
from __future__ import annotations

import casadi as ca

from .affine import solve_affine, solve_affine_read
from .components.base import Component, Port
from .dae import Dae, Derivation
from .errors import EveryCalcError
from .reduction import merge_states, put_in_rates, reduce_rigid_bodies


class System:
    """A named set of components and the connections between their ports."""

    def __init__(self, name: str):
        self.name = name
        self.components: dict[str, Component] = {}
        self.connections: list[tuple[Port, ...]] = []

    def add(self, component: Component) -> Component:
        if component.name in self.components:
            raise ValueError(f"two components are named {component.name!r}")
        self.components[component.name] = component
        if hasattr(component, "place_parts"):   # a Subsystem: its parts and their connections too
            component.place_parts(self)
        return component

    def connect(self, *ports: Port) -> None:
        kinds = {p.kind for p in ports}
        if len(ports) < 2 or len(kinds) != 1:
            raise ValueError(f"connect needs two or more ports of one kind, got {kinds}")
        self.connections.append(ports)

    def equations(self) -> list[tuple[ca.SX, str]]:
        return self._equations()[0]

    def _equations(self) -> tuple[list[tuple[ca.SX, str]], dict[int, list]]:
        """The equations, and the symbols of the connections' by their place in the list where
        they are distinct port variables (then a - b and a + b + ... have them in that order,
        as ca.symvar gives them, without its call)."""
        eqs = [(r, c.name) for c in self.components.values() for r in c.equations()]
        symbols: dict[int, list] = {}
        for ports in self.connections:
            label = "connect(" + ", ".join(f"{p.owner}.{p.name}" for p in ports) + ")"
            first = ports[0]
            for other in ports[1:]:
                for k in first.potentials:
                    pair = [first.potentials[k], other.potentials[k]]
                    if _distinct_symbols(pair):
                        symbols[len(eqs)] = pair
                    eqs.append((pair[0] - pair[1], label))
            for k in first.flows:   # a + b + ..., as sum1(vertcat(...)) builds it, in one call fewer
                flows = [p.flows[k] for p in ports]
                if _distinct_symbols(flows):
                    symbols[len(eqs)] = flows
                eqs.append((sum(flows[1:], flows[0]), label))
        return eqs, symbols

    def flatten(self, keep=()) -> Dae:
        return flatten(self, keep)


def _distinct_symbols(syms: list) -> bool:
    return all(s.is_symbolic() for s in syms) and len({s.element_hash() for s in syms}) == len(syms)


class _Work:
    """The equations flattening has left, the unknowns they still have, and what it has
    found so far: eliminated unknowns (observed) and the states' derivatives (ode_of).

    Which equations each symbol appears in is kept, so that eliminating one substitutes into
    those few only, and the observed expressions are resolved only when read: substituting
    into every equation and every observed expression at each elimination made flattening
    quadratic (0.8 s for 50 components)."""

    def __init__(self, eqs, unknowns: dict[str, ca.SX], der_names: set[str], positive: set[str],
                 known: dict[int, list] | None = None):
        self.live = dict(enumerate(eqs))        # equation id -> (residual, origin), those left
        self.ids = list(range(len(eqs)))        # their ids in order: which equation as written each is
        self.where: dict[str, set[int]] = {}    # symbol name -> ids of the equations using it
        # equation id -> its symbols and their names, while it is unchanged (a CasADi call costs
        # tens of microseconds, a symbol's name() two: each is asked once an equation)
        self._symbols: dict[int, tuple[list, list[str]]] = {i: (syms, [x.name() for x in syms])
                                                            for i, syms in (known or {}).items()}
        self.has_der = {}
        for i in self.live:
            _, names = self.symbols_of(i)
            self._index(i, names)
            self.has_der[i] = not der_names.isdisjoint(names)   # as depends_on(res, ders), one symvar fewer
        self.unknowns, self.positive = unknowns, positive
        self._observed: dict[str, ca.SX] = {}
        self.eliminated: list[tuple[ca.SX, ca.SX]] = []   # (symbol, what replaced it), in order
        self.ode_of: dict[str, ca.SX] = {}
        # equation id -> the (symbol, numeric_only, sums) it could not be solved for, while it is
        # unchanged: solve_affine would say None again (each sweep after the first asks); and
        # ("coefs", id) -> its coefficients found so far (solve_affine_read's coefs), likewise
        self._failed: dict = {}
        # While eliminating: equation id -> {name of a symbol it was written with: (that symbol,
        # the symbol now in its place)}, renames not yet made in live (see _rename)
        self._renames: dict[int, dict[str, tuple[ca.SX, ca.SX]]] = {}
        self._deferring = False

    def _index(self, i: int, names) -> None:
        for name in names:
            self.where.setdefault(name, set()).add(i)

    def symbols_of(self, i: int) -> tuple[list, list[str]]:
        """The symbols of equation i, in CasADi's order, and their names."""
        if i not in self._symbols:
            syms = ca.symvar(self.live[i][0])
            self._symbols[i] = (syms, [s.name() for s in syms])
        return self._symbols[i]

    @property
    def eqs(self) -> list[tuple[ca.SX, str]]:
        return [self.live[i] for i in self.ids]

    def keep_only(self, ids: list[int]) -> None:
        """Leave the equations ``ids`` (in that order), dropping the rest."""
        for i in set(self.live) - set(ids):
            del self.live[i]
        self.ids = list(ids)

    def replace(self, idx: int, new_id: int, res: ca.SX, origin: str) -> None:
        """Put equation ``new_id`` (res, origin) in the place of the idx-th left."""
        del self.live[self.ids[idx]]
        self.ids[idx], self.live[new_id], self.has_der[new_id] = new_id, (res, origin), False
        self._index(new_id, self.symbols_of(new_id)[1])

    def observe(self, name: str, expr: ca.SX) -> None:
        self._observed[name] = expr   # in symbols that may be eliminated later: resolved when read

    @property
    def observed(self) -> dict[str, ca.SX]:
        """Every eliminated unknown's expression in the symbols that remain."""
        self._observed = _resolved(self._observed, self.eliminated)
        return self._observed

    def _rename(self, i: int, name: str, new: ca.SX, new_name: str) -> bool:
        """Replace symbol ``name`` by another symbol ``new`` in equation i where it does not
        have ``new``: a leaf renamed, so CasADi's simplifications see the same shapes, and the
        symbols are the same in the same order with the one renamed.  The rename is only
        noted while eliminating (_made makes them, one substitution for a chain of them): an
        alias equation x - y renamed is solved without being made at all.  False where it is
        not such a rename (then it is for ca.substitute)."""
        known = self._symbols.get(i)
        if known is None or new_name in known[1] or name not in known[1]:
            return False
        syms, names = known
        k = names.index(name)
        self._symbols[i] = (syms[:k] + [new] + syms[k + 1:], names[:k] + [new_name] + names[k + 1:])
        if self._deferring:
            renames = self._renames.setdefault(i, {})
            first = next((w for w, (_, now) in renames.items() if now.name() == name), None)
            renames[first or name] = (renames[first][0] if first else syms[k], new)
        else:
            res, origin = self.live[i]
            self.live[i] = (ca.substitute(res, syms[k], new), origin)
        return True

    def _made(self, i: int) -> ca.SX:
        """Equation i with its noted renames made."""
        res, origin = self.live[i]
        for old, new in self._renames.pop(i, {}).values():
            res = ca.substitute(res, old, new)
        self.live[i] = (res, origin)
        return res

    def _make_all(self) -> None:
        for i in list(self._renames):
            self._made(i)

    def substitute(self, syms, exprs, names=None) -> None:
        """Replace each of syms by its expression in the equations using it.  ``names``: the
        names of the symbols of each expression where the caller knows them (else symvar)."""
        for k, (sym, expr) in enumerate(zip(syms, exprs)):
            name = sym.name()
            expr_names = names[k] if names is not None else [s.name() for s in ca.symvar(expr)]
            leaf = expr.is_symbolic() and len(expr_names) == 1
            for i in self.where.pop(name, ()):
                if i in self.live:
                    if not (leaf and self._rename(i, name, expr, expr_names[0])):
                        res = self._made(i)
                        self.live[i] = (ca.substitute(res, sym, expr), self.live[i][1])
                        self._symbols.pop(i, None)
                    self._failed.pop(i, None)
                    self._failed.pop(("coefs", i), None)
                    self._index(i, expr_names)
            self.eliminated.append((sym, expr))
        if self.ode_of:   # one expression a state
            vals = ca.substitute(ca.vertcat(*self.ode_of.values()), ca.vertcat(*syms), ca.vertcat(*exprs))
            self.ode_of = dict(zip(self.ode_of, ca.vertsplit(vals)))

    def sweep(self, alias_only: bool, numeric_only: bool, sums: bool = False) -> int:
        """One pass over the equations; returns how many unknowns it eliminated."""
        done, idx = 0, 0
        while idx < len(self.ids):
            i = self.ids[idx]
            if self.has_der[i]:   # a derivative equation defines a derivative
                idx += 1
                continue
            syms, names = self.symbols_of(i)
            if alias_only and len(syms) != 2:
                idx += 1
                continue
            # Port variables (``motor.p.i``) go first, so the names that survive
            # are the components' own (``controller.i_bus``).
            for k in sorted((k for k, n in enumerate(names) if n in self.unknowns), key=lambda k: -names[k].count(".")):
                s, name = syms[k], names[k]
                failed = self._failed.setdefault(i, set())
                if (name, numeric_only, sums) in failed:
                    continue
                expr, plain = self._alias(i, s)
                if expr is None:
                    expr, plain = solve_affine_read(self._made(i), s, set() if numeric_only else self.positive, sums,
                                                    self._failed.setdefault(("coefs", i), {}))
                if expr is None:
                    failed.add((name, numeric_only, sums))
                else:
                    del self.live[self.ids.pop(idx)]
                    self._renames.pop(i, None)
                    del self.unknowns[name]
                    self.observe(name, expr)
                    # v = e read off res = v - e: e has res's other symbols, known without a symvar
                    self.substitute([s], [expr], [names[:k] + names[k + 1:]] if plain else None)
                    done += 1
                    break
            else:
                idx += 1
        return done

    def eliminate(self, sums: bool = False) -> None:
        """Cheapest, most readable eliminations first: aliases, then definitions with a
        constant coefficient (tau = ...), then those needing a division by a positive
        parameter (w = v / radius)."""
        self._deferring = True
        try:
            while sum(self.sweep(alias_only, numeric_only, sums)
                      for alias_only, numeric_only in ((True, True), (False, True), (False, False))):
                pass
        finally:
            self._deferring = False
            self._make_all()

    def _alias(self, i: int, v: ca.SX) -> tuple[ca.SX | None, bool]:
        """solve_affine's answer for v where equation i was written x - y or x + y of two
        symbols and has only been renamed since: read off the renamed symbols, not made."""
        renames = self._renames.get(i)
        if not renames:
            return None, False
        res = self.live[i][0]
        op = res.op()
        if op not in (ca.OP_SUB, ca.OP_ADD):
            return None, False
        x, y = res.dep(0), res.dep(1)
        if not (x.is_symbolic() and y.is_symbolic()):
            return None, False
        x, y = (renames.get(e.name(), (e, e))[1] for e in (x, y))
        node = v.element_hash()
        for mine, other in ((x, y), (y, x)):
            if mine.element_hash() == node:
                return (other if op == ca.OP_SUB else -other), True
        return None, False


def _resolved(observed: dict[str, ca.SX], eliminated: list[tuple[ca.SX, ca.SX]]) -> dict[str, ca.SX]:
    """The observed expressions in the symbols that remain: each eliminated symbol replaced
    by what replaced it, until none is left (a chain of aliases takes one pass a link)."""
    if not observed or not eliminated:
        return observed
    old = ca.vertcat(*[s for s, _ in eliminated])
    new = ca.vertcat(*[e for _, e in eliminated])
    vals = ca.vertcat(*observed.values())
    while ca.depends_on(vals, old):
        vals = ca.substitute(vals, old, new)
    return dict(zip(observed, ca.vertsplit(vals)))   # one call, not one an element


def flatten(system: System, keep=()) -> Dae:
    """The flat DAE of ``system``.  ``keep``: components whose states stay states where
    rigidly joined bodies are reduced to one (a mechanism's target bodies)."""
    comps = system.components.values()
    declared = {c.name: c.params() for c in comps}   # asked once: params() walks the class's bases
    all_vars = [v for c in comps for v in c.vars.values()]
    var_names = [v.name for v in all_vars]
    states = [v for v in all_vars if v.der is not None]
    der_names = {v.name: v.der.name() for v in states}
    unknowns = {n: v.sym for n, v in zip(var_names, all_vars) if v.der is None}
    ders = ca.vertcat(*[v.der for v in states])
    params = [(c._param_syms[k], c.param_values[k]) for c in comps for k in c.param_values]
    positive = {f"{c.name}.{k}" for c in comps for k, p in declared[c.name].items()
                if p.check in ("positive", "fraction", "count")}

    eqs, known = system._equations()
    written = list(eqs)   # for inspection: the equations as written
    work = _Work(eqs, unknowns, set(der_names.values()), positive, known)
    work.eliminate()

    # Derivative equations: one per state, each affine in its own derivative.
    ode_eq: dict[str, int] = {}
    rest_ids = []
    for (res, origin), eq_id in zip(work.eqs, work.ids):
        in_it = set(work.symbols_of(eq_id)[1])   # one look at the symbols, not one a state
        present = [v for v in states if der_names[v.name] in in_it]
        if not present:
            rest_ids.append(eq_id)
            continue
        if len(present) > 1 or ca.depends_on(ca.jacobian(res, present[0].der), ders):
            raise EveryCalcError(
                f"{origin}: an equation couples the derivatives of "
                f"{', '.join(v.name for v in present)}; write each body's own equation for its derivative.")
        v = present[0]
        ode_eq[v.name] = eq_id
        work.ode_of[v.name] = solve_affine(res, v.der, positive)
        if work.ode_of[v.name] is None:
            raise EveryCalcError(f"{origin}: cannot solve for der({v.name}); its coefficient "
                                 "may be zero (a storage element needs a positive mass or inertia).")
    work.keep_only(rest_ids)
    missing = [v.name for v in states if v.name not in work.ode_of]
    if missing:
        raise EveryCalcError(f"no equation gives the derivative of {', '.join(missing)}.")

    reduced = reduce_rigid_bodies(work, states, written, params, set(keep))
    put_in_rates(work, [v for v in states if v.name not in reduced], [r for c in comps for r in c.rates])
    if reduced:
        work.eliminate(sums=True)   # the coupling torques, now given by the constraints' rates
    states = [v for v in states if v.name not in reduced]
    kept, merged = merge_states(work, states, reduced)

    ode = [work.ode_of[v.name] for v in kept]
    eqs, observed, unknowns = work.eqs, work.observed, work.unknowns
    reduced = {name: observed[name] for name in reduced}   # in the states kept, after every reduction
    z_syms = list(unknowns.values())
    if len(eqs) != len(z_syms):
        raise EveryCalcError(
            f"{system.name}: {len(eqs)} algebraic equations for {len(z_syms)} unknowns "
            f"({', '.join(unknowns)}); check the connections.")
    _check_index_one([e for e, _ in eqs], [o for _, o in eqs], z_syms, system.name)
    return Dae(
        name=system.name,
        x=[v.sym for v in kept], x_units=[v.unit for v in kept], x0=[v.start for v in kept],
        ode=ode,
        z=z_syms, alg=[e for e, _ in eqs], alg_origin=[o for _, o in eqs],
        p=[s for s, _ in params], p_values=[val for _, val in params],
        p_checks={f"{c.name}.{k}": declared[c.name][k] for c in comps for k in c.param_values},
        observed=observed,
        units={n: v.unit for n, v in zip(var_names, all_vars)}
        | {f"{c.name}.{k}": p.unit for c in comps for k, p in declared[c.name].items()},
        derivation=Derivation(written, var_names, ode_eq, work.ids, merged,
                              {f"{c.name}.{k}": c._param_syms[k] for c in comps for k in declared[c.name]
                               if k not in c.param_values}, reduced),
    )


def _check_index_one(alg: list[ca.SX], origins: list[str], z: list[ca.SX], name: str) -> None:
    """IDAS needs d(alg)/dz nonsingular; check its structure, and say why not."""
    if not alg:
        return
    zs = ca.vertcat(*z) if z else ca.SX(0, 1)
    states_only = [o for e, o in zip(alg, origins) if not ca.depends_on(e, zs)]
    if states_only:
        raise EveryCalcError(
            f"{name}: an equation from {states_only[0]} is left with no unknown to give (bodies "
            "joined twice over, or a value fixed twice); remove one of the connections that join them.")
    if ca.sprank(ca.jacobian(ca.vertcat(*alg), zs).sparsity()) < len(z):
        raise EveryCalcError(f"{name}: the algebraic equations do not determine "
                             f"{', '.join(s.name() for s in z)}; check the connections.")
