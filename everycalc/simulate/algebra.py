"""The algebraic loop 0 = alg(x, z, p), symbolically: the two kernels every path builds on.

- ``newton_steps``: z after a fixed number of Newton steps written out from a guess,
  and the last step relative to z: the cheap point solve (a stage of the compiled
  loop, the IDAS traces' samples, collocation's points, the batch's columns) where
  the guess is near, at a fraction of a rootfinder call's cost.
- ``along_the_loop``: d(expr)/d(x or p) with z following through 0 = alg, by the
  implicit function theorem: dz/d. = -alg_z^-1 alg_. , so
  d(expr)/d. = expr_. - expr_z alg_z^-1 alg_. .

One argument order everywhere: (x, z, p), as the DAE's own Functions.
"""
from __future__ import annotations

import casadi as ca


def _loop(dae) -> ca.Function:
    """(x, z, p) -> (alg, d(alg)/dz)."""
    return ca.Function("loop", [dae.xs, dae.zs, dae.ps], [dae.algs, ca.jacobian(dae.algs, dae.zs)])


def newton_steps(dae, x, z, p, n: int):
    """(z after ``n`` Newton steps on 0 = alg(x, z, p) from the guess z, the last step's
    largest size relative to 1 + |z| before it); x, z, p symbolic or numeric.  With no
    algebraic unknowns: (z, 0)."""
    step = ca.MX(0) if isinstance(z, ca.MX) else ca.SX(0)
    loop = _loop(dae) if dae.z else None
    for _ in range(n if dae.z else 0):
        r, jac = loop(x, z, p)
        dz = ca.solve(jac, r)
        z, step = z - dz, ca.mmax(ca.fabs(dz) / (1 + ca.fabs(z)))
    return z, step


def residual(dae, x, z, p):
    """alg(x, z, p): what the steps leave of the loop."""
    return _loop(dae)(x, z, p)[0] if dae.z else ca.SX(0, 1)


def along_the_loop(dae, expr, wrt, direction=None):
    """d(expr)/d(wrt), z following (x, p) through 0 = alg; ``wrt`` is dae.xs or dae.ps
    (or symbols of them).  With ``direction``, the derivative along it (a column),
    without forming the Jacobian: jtimes, as d/dt along the ode."""
    if direction is None:
        d = ca.jacobian(expr, wrt)
        if dae.z:
            d -= ca.mtimes(ca.jacobian(expr, dae.zs), ca.solve(ca.jacobian(dae.algs, dae.zs),
                                                               ca.jacobian(dae.algs, wrt)))
        return d
    d = ca.jtimes(expr, wrt, direction)
    if dae.z:
        d -= ca.jtimes(expr, dae.zs, ca.solve(ca.jacobian(dae.algs, dae.zs), ca.jtimes(dae.algs, wrt, direction)))
    return d
