"""Solving a residual for one of its symbols, where flattening can be sure the division is safe."""
from __future__ import annotations

import casadi as ca


def _surely_nonzero(e, positive: set[str]) -> bool:
    """True when e is built only from nonzero constants and parameters checked
    positive, by products, quotients, squares and negation: then no parameter value a
    user may give makes it zero, and dividing by it is safe in every sweep."""
    if e.is_constant():
        return float(e) != 0.0
    if e.is_symbolic():
        return e.name() in positive
    if e.op() in (ca.OP_MUL, ca.OP_DIV):
        return _surely_nonzero(e.dep(0), positive) and _surely_nonzero(e.dep(1), positive)
    if e.op() in (ca.OP_NEG, ca.OP_SQ):
        return _surely_nonzero(e.dep(0), positive)
    return False


def _sign(e, positive: set[str]) -> int:
    """+1 or -1 when every parameter value a user may give leaves e of that sign, else 0:
    _surely_nonzero's products and quotients, and sums of terms of one sign besides, such
    as the lumped inertia 1/(N*J) + G^2*eta/(r^2*m) that rigid bodies' reduction divides by."""
    if e.is_constant():
        v = float(e)
        return (v > 0) - (v < 0)
    if e.is_symbolic():
        return int(e.name() in positive)
    op, a = e.op(), _sign(e.dep(0), positive)
    if op in (ca.OP_NEG, ca.OP_INV, ca.OP_TWICE):
        return -a if op == ca.OP_NEG else a
    if op == ca.OP_SQ:
        return int(a != 0)
    if op not in (ca.OP_MUL, ca.OP_DIV, ca.OP_ADD, ca.OP_SUB):
        return 0
    b = _sign(e.dep(1), positive)
    if op in (ca.OP_MUL, ca.OP_DIV):
        return a * b
    b = b if op == ca.OP_ADD else -b
    return a if a == b else 0


def solve_affine(res: ca.SX, v: ca.SX, positive: set[str], sums: bool = False) -> ca.SX | None:
    """v = expr from res(v) = 0 when res is affine in v with a safe coefficient (with
    ``sums``, also one of one sign however it is summed: see _sign)."""
    return solve_affine_read(res, v, positive, sums)[0]


def solve_affine_read(res: ca.SX, v: ca.SX, positive: set[str], sums: bool = False,
                      coefs: dict | None = None) -> tuple[ca.SX | None, bool]:
    """solve_affine's (expr, read): ``read`` True where expr was read off res = v - e (or
    e - v, v + e, e + v), so that its symbols are res's other than v.  ``coefs``: res's
    coefficients found so far, by v's name (d res/dv and whether it depends on v), kept by a
    caller that asks again of the same res with other ``positive`` or ``sums``."""
    if res.op() in (ca.OP_SUB, ca.OP_ADD):
        # v - e, e - v, v + e, e + v with e free of v (a connection's alias, a definition
        # such as i - N*i_each: most of a graph's equations): what the general path below
        # gives, without its four CasADi calls.  Symbols compared by their nodes (what
        # is_equal does at depth 0, at a tenth of its cost); e is free of v at once where it
        # is a constant or another symbol.
        x, y = res.dep(0), res.dep(1)
        v_node = v.element_hash()
        for mine, other in ((x, y), (y, x)):
            if mine.is_symbolic() and mine.element_hash() == v_node and not _depends_on(other, v, v_node):
                return (other if res.op() == ca.OP_SUB else -other), True
    known = coefs.get(v.name()) if coefs is not None else None
    if known is None:
        coef = ca.jacobian(res, v)
        known = (coef, coef[0], ca.depends_on(coef, v))
        if coefs is not None:
            coefs[v.name()] = known
    coef, scalar, nonlinear = known
    if nonlinear or not (_sign(scalar, positive) if sums else _surely_nonzero(scalar, positive)):
        return None, False
    return -ca.substitute(res, v, ca.SX(0)) / coef, False


def _depends_on(e: ca.SX, v: ca.SX, v_node: int) -> bool:
    """ca.depends_on(e, v) for a symbol v, without the call where e is a symbol or a constant."""
    if e.is_symbolic():
        return e.element_hash() == v_node
    if e.is_constant():
        return False
    return ca.depends_on(e, v)
