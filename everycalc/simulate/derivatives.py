"""The time to target as a differentiable function of the parameters.

Where the compiled loop followed the run (compiled/loop.py), the forward sensitivity
equations below, for every parameter at once, are stepped with the motion in C by
the same Dormand-Prince steps, their errors controlled like the states', and the
crossing gives dT/dp as below (agreeing with the IDAS way to 1e-9 on the bundled
models).  Otherwise the derivative comes from the sensitivity equations integrated
beside the motion by IDAS, written out here as one augmented DAE:
    dX_p/ds = f_x X_p + f_z Z_p + f_p D,    0 = g_x X_p + g_z Z_p + g_p D
for a few parameter directions D (the columns of ``directions``).  Written out, IDAS
controls their error like the states' and runs them in its value mode: CasADi's own
forward derivative of an integrator cost ~8 ms for one direction on Case B (a run
costs ~1 ms), and its adjoint was off by 5-10 % on these DAEs (reproducer in
/work/notes/studies_requests.md), so neither is used.

Few directions suffice: the time depends on p only through the right-hand side
along the motion, and the parameters enter it in a few combinations (Case B's 15
through about 4: the drive's force, its slope, the mass, the bus).  The directions
are a basis of the row space of d(ode)/dp (z following x through 0 = alg) sampled
on the run's trajectory; a direction the motion does not feel has a zero
derivative.  Too many directions only cost time, so samples that fail count too.

Two ways to the time, as in transient.py:
- in distance (dynamics independent of position): the time is the end value of
  the integration in sigma = sqrt(s / target) from the series start, whose own
  dependence on p (through the acceleration at rest) is differentiated by CasADi;
- otherwise: an integration in time from rest to the run's time to target T,
  then the implicit function theorem at the crossing g(x(T; p)) = target:
  dT/dp = -(dg/dx . dx(T)/dp) / (dg/dt).
"""
from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from ..mechanism import Mechanism
from .algebra import along_the_loop
from .idas.integrators import SIGMA0
from .transient import Simulator, Transient

RANK_RTOL = 1e-10       # singular values below this (relative) are directions the motion does not feel
SENSITIVITY_RTOL = 1e-10


def total_rhs_jacobian(dae) -> ca.SX:
    """d(ode)/dp with z following (x, p) through 0 = alg (algebra.along_the_loop)."""
    return along_the_loop(dae, dae.odes, dae.ps)


class TimeDerivative:
    """p -> (the run at p, d(time to target)/dp), for one mechanism.

    ``rtol`` is the integrators' tolerance, for the run and for the sensitivities.
    """

    def __init__(self, mech: Mechanism, rtol: float = SENSITIVITY_RTOL):
        self.mech, self.sim = mech, Simulator(mech, rtol=rtol)
        self.sim.studies_library = True   # the compiled run's sensitivities are the studies' library's
        self.ev, self.I, self.dae = self.sim.ev, self.sim.integrators, mech.dae
        self.n_p = len(self.dae.p)
        self._aug: dict[tuple[str, int], ca.Function] = {}

    # -- which parameter directions the motion feels ------------------------------
    @cached_property
    def _rates_along(self) -> ca.Function:
        """(x samples, z guess, p) -> stacked d(ode)/dp at every sample, z chained
        from sample to sample by Newton (one call)."""
        dae, ev = self.dae, self.ev
        nx, nz, n_p = len(dae.x), len(dae.z), self.n_p
        jac = ca.Function("rhs_p", [dae.xs, dae.zs, dae.ps], [ca.vec(total_rhs_jacobian(dae))])
        zg, x, p = ca.MX.sym("z", nz), ca.MX.sym("x", nx), ca.MX.sym("p", n_p)
        z = ev.z_solver(strict=False)(zg, x, p)
        step = ca.Function("step", [zg, x, p], [z, jac(x, z, p)])
        return step

    @cached_property
    def _chains(self) -> dict[int, ca.Function]:
        return {}

    def directions(self, p, transient: Transient, z_rest) -> tuple[np.ndarray, np.ndarray]:
        """Parameter directions (columns) spanning what the motion depends on, and
        the parameters' sizes they are orthonormal in (directions = size * basis)."""
        tc, ev = transient.traces, self.ev
        if len(self.dae.x) != 2 or len(tc.get("time", ())) < 3:
            return np.eye(self.n_p), np.ones(self.n_p)
        X = np.zeros((2, len(tc["time"])))
        X[ev.i_pos], X[ev.i_speed] = tc["position"], tc["speed"]
        n = X.shape[1]
        chain = self._chains.get(n) or self._chains.setdefault(n, self._rates_along.mapaccum("chain", n))
        _, J = chain(z_rest, X, np.repeat(p[:, None], X.shape[1], axis=1))
        rows = np.array(J).reshape(2, self.n_p, -1, order="F").transpose(2, 0, 1).reshape(-1, self.n_p)
        rows = rows[np.all(np.isfinite(rows), axis=1)]
        col = np.where(p != 0, np.abs(p), 1.0)  # a parameter's own size, so the rank is unit-free
        scaled = rows * col
        norms = np.linalg.norm(scaled, axis=1)
        scaled = scaled[norms > 0] / norms[norms > 0, None]
        if not len(scaled):
            return np.zeros((self.n_p, 0)), col
        _, sv, vt = np.linalg.svd(_tall_r(scaled))
        rank = int(np.sum(sv > RANK_RTOL * sv[0]))
        return col[:, None] * vt[:rank].T, col

    # -- the augmented integrations -------------------------------------------------
    def _augmented(self, way: str, n_dir: int) -> ca.Function:
        key = (way, n_dir)
        if key not in self._aug:
            self._aug[key] = self._build(way, n_dir)
        return self._aug[key]

    def _build(self, way: str, n_dir: int) -> ca.Function:
        """(x0 scaled + time, z0 scaled, p, scale, target, horizon, dirs, dx0/d dirs) ->
        (x at the end, d(x at the end)/d dirs), from one IDAS call."""
        I, dae, ev = self.I, self.dae, self.ev
        nx, nz, n_p = len(dae.x), len(dae.z), self.n_p
        s, dist, t_scale, t = (ca.SX.sym(k) for k in ("s", "distance", "t_scale", "t"))
        xt = ca.vertcat(I.xt, t)
        if way == "distance":  # s is sigma = sqrt(distance / target), as Integrators.in_distance
            rate = 2 * s * dist / (I.scale[ev.i_speed] * I.xt[ev.i_speed])
            f = ca.vertcat(I.ode * rate, rate / t_scale)
        else:                  # s is time / horizon
            f = ca.vertcat(t_scale * I.ode, 1)
        dirs = ca.SX.sym("dirs", n_p, n_dir)
        Xp = ca.SX.sym("Xp", nx + 1, n_dir)
        zt = I.base.get("z", ca.SX(0, 1))
        Zp = ca.SX.sym("Zp", zt.numel(), n_dir)

        def tangent(e):
            return ca.jacobian(e, xt) @ Xp + ca.jacobian(e, dae.ps) @ dirs + (
                ca.jacobian(e, zt) @ Zp if nz else 0)
        pp = ca.vertcat(dae.ps, I.scale, dist, t_scale, ca.vec(dirs))
        spec = {"x": ca.vertcat(xt, ca.vec(Xp)), "p": pp, "ode": ca.vertcat(f, ca.vec(tangent(f))), "t": s}
        if nz:
            spec |= {"z": ca.vertcat(zt, ca.vec(Zp)), "alg": ca.vertcat(I.base["alg"], ca.vec(tangent(I.base["alg"])))}
        s0 = SIGMA0 if way == "distance" else 0.0
        integ = ca.integrator(f"sensitivity_{way}", "idas", spec, s0, [1.0], I.opts | {"first_time": s0 + 1e-6})
        x0, z0 = ca.MX.sym("x0", nx + 1), ca.MX.sym("z0", nz)
        pv, sc, tg, hz = ca.MX.sym("p", n_p), ca.MX.sym("scale", nx + nz), ca.MX.sym("target"), ca.MX.sym("horizon")
        D, X0p = ca.MX.sym("dirs", n_p, n_dir), ca.MX.sym("x0_dirs", nx + 1, n_dir)
        out = integ(x0=ca.vertcat(x0, ca.vec(X0p)), z0=ca.vertcat(z0, ca.MX.zeros(nz * n_dir)),
                    p=ca.vertcat(pv, sc, tg, hz, ca.vec(D)))
        xf = out["xf"][:, -1]
        return ca.Function(f"d_{way}", [x0, z0, pv, sc, tg, hz, D, X0p],
                           [xf[:nx + 1], ca.reshape(xf[nx + 1:], nx + 1, n_dir)])

    @cached_property
    def _series_start(self) -> ca.Function:
        """(p, z guess, scale, horizon) -> the scaled start of the integration in
        distance (s = a0 t^2 / 2, v = a0 t at sigma0) and its Jacobian in p."""
        ev, dae, target = self.ev, self.dae, self.mech.target
        nx, nz = len(dae.x), len(dae.z)
        p, zg = ca.MX.sym("p", self.n_p), ca.MX.sym("z", nz)
        sc, hz = ca.MX.sym("scale", nx + nz), ca.MX.sym("horizon")
        rest = ca.DM(ev.state())
        z = ev.z_solver()(zg, rest, p)
        ode = ca.Function("ode", [dae.xs, dae.zs, dae.ps], [dae.odes])(rest, z, p)
        a0 = ode[ev.i_speed]
        s0 = SIGMA0**2 * target.value
        t0 = ca.sqrt(2 * s0 / a0)
        x0 = rest + ode * t0
        x0 = ca.vertcat(*[s0 if i == ev.i_pos else a0 * t0 if i == ev.i_speed else x0[i] for i in range(nx)])
        start = ca.vertcat(x0 / sc[:nx], t0 / hz)
        return ca.Function("series_start", [p, zg, sc, hz], [start, ca.jacobian(start, p)])

    # -- the derivative -------------------------------------------------------------
    def __call__(self, p: np.ndarray | None = None, transient: Transient | None = None):
        """(the run, d(time to target)/dp as an array, or None with the reason)."""
        p = self.dae.parameters() if p is None else np.asarray(p, dtype=float)
        tr = transient if transient is not None else self.sim.run(p)
        if not tr.reached:
            return tr, None, "the target is not reached, so the time has no derivative"
        if any("brownout" in n for n in tr.notes):
            return tr, None, ("the run browns out: the motion jumps there, and its derivative "
                              "across the jump is not computed")
        if tr.switches:  # modes switched at events (hybrid.py): the sensitivities here have no events
            names = sorted({self.mech.automata[s.automaton].name for s in tr.switches})
            return tr, None, (f"the run switches modes at events ({', '.join(names)}): the time's derivative "
                              "across a switch is not computed")
        start = self.sim.probe(p)
        ev, target, nx = self.ev, self.mech.target, len(self.dae.x)
        scale, horizon, t_char, _ = self.sim.scales(start)
        if transient is None and self.sim.compiled_last:
            # The compiled loop followed this run: the sensitivity equations stepped with it, in C
            # (compiled/loop.py), every parameter at once, then the crossing as below.
            k = self.I.target_index
            code, _, x_end, S, y_end = self.sim._native_runs.sensitivities(p, ev.state(), start.z, scale, k,
                                                                          target.value, t_char)
            if code == 0:
                return tr, -S[k] / (x_end[ev.i_speed] if target.kind == "position" else y_end[0]), None
        D, size = self.directions(p, tr, start.z)
        if D.shape[1] == 0:
            return tr, np.zeros(self.n_p), None
        nz = len(self.dae.z)
        try:
            if self.sim.in_distance:
                x0, j0 = self._series_start(p, start.z, scale, horizon)
                xf, Xp = self._augmented("distance", D.shape[1])(
                    x0, start.z / scale[nx:], p, scale, target.value, horizon, D, np.array(j0) @ D)
                dT_dirs = np.array(Xp)[nx] * horizon
            else:
                T = tr.time_to_target
                x0 = np.append(ev.state() / scale[:nx], 0.0)
                xf, Xp = self._augmented("time", D.shape[1])(
                    x0, start.z / scale[nx:] if nz else [], p, scale, target.value, T, D, np.zeros((nx + 1, D.shape[1])))
                xf, Xp = np.array(xf).ravel(), np.array(Xp)
                k = self.I.target_index
                x_end = xf[:nx] * scale[:nx]
                z_end = ev.at(x_end, p, guess=start.z)
                rate = x_end[ev.i_speed] if target.kind == "position" else z_end["accel"]
                dT_dirs = -(Xp[k] * scale[k]) / rate
        except RuntimeError as e:
            return tr, None, f"the sensitivity integration could not follow this motion ({str(e).splitlines()[-1][:80]})"
        # In the parameters scaled by their size, the gradient lies in the span of the
        # orthonormal basis D / size, and its components there are the directional derivatives.
        grad = (D / size[:, None]) @ np.ravel(dT_dirs) / size
        return tr, grad, None


def _tall_r(a: np.ndarray, rows: int = 64) -> np.ndarray:
    """R of a QR of a tall matrix, a few rows at a time: LAPACK's threaded
    factorisation of the whole took 0.25 s on a busy machine, the pieces 1 ms."""
    r = np.zeros((0, a.shape[1]))
    for i in range(0, len(a), rows):
        r = np.linalg.qr(np.vstack([r, a[i:i + rows]]), mode="r")
    return r
