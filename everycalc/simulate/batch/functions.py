"""The one-column CasADi Functions the batch path (batch/runs.py) maps over many
parameter columns, compiled to C as maps of a fixed width.

Speed v is the only state that matters (dynamics independent of position, two
states); z follows it by Newton steps written out from a nearby z, and each
Function returns the algebraic residual it ended on, relative to z's size at
rest, so a column whose Newton steps did not converge is noticed, never used.
"""
from __future__ import annotations

import casadi as ca

from ...mechanism import Mechanism
from ..compiled.build import compiled
from ..algebra import along_the_loop, newton_steps, residual
from ..evaluate import Evaluator

WIDTHS = (256, 16)      # columns per compiled call: wide for sweeps, narrow for a few points
NEWTON = 3              # Newton steps a stage, from the previous stage's z

# Dormand-Prince 5(4): nodes, stage coefficients (the last row is the 5th-order
# solution), error weights (5th minus 4th order).
C = [0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1, 1]
A = [[], [1 / 5], [3 / 40, 9 / 40], [44 / 45, -56 / 15, 32 / 9],
     [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
     [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
     [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]]
E = [71 / 57600, 0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40]
NAMES = ("start", "step", "figures", "accel")


class BatchFunctions:
    """start, step, figures and accel (see each builder), as maps WIDTHS wide."""

    def __init__(self, mech: Mechanism, rtol: float, compile: bool | str = True):
        self.mech, self.ev, self.dae, self.rtol = mech, Evaluator(mech), mech.dae, rtol
        self.nz, self.n_p = len(self.dae.z), len(self.dae.p)
        dae = self.dae
        self._a = ca.Function("a", [dae.xs, dae.zs, dae.ps], [dae.odes[self.ev.i_speed]])
        one = [getattr(self, f"_{n}")() for n in NAMES]
        maps = [f.map(f"{f.name()}_{w}", "serial", w, [], []) for w in WIDTHS for f in one]
        # compile: True builds the library if the cache lacks it, "cached" only uses it if there.
        maps, self.is_compiled = compiled(maps, "everycalc_batch", build=compile is True) if compile else (
            maps, False)
        self.maps = {(n, w): maps[i * len(NAMES) + k] for i, w in enumerate(WIDTHS) for k, n in enumerate(NAMES)}

    # -- pieces ---------------------------------------------------------------------------
    def _x(self, v):
        x0 = self.ev.state()
        return ca.vertcat(*[v if i == self.ev.i_speed else x0[i] for i in range(len(x0))])

    def _newton(self, z, x, p, steps):
        """z after Newton steps on 0 = alg(x, z, p) (algebra.newton_steps), and the residual there."""
        if not self.nz:
            return z, ca.SX(0, 1)
        z, _ = newton_steps(self.dae, x, z, p, steps)
        return z, residual(self.dae, x, z, p)

    def _d_dv(self, e, x, z, p):
        """de/dv with z following v through 0 = alg (algebra.along_the_loop)."""
        dae = self.dae
        return ca.Function("de_dv", [dae.xs, dae.zs, dae.ps], [along_the_loop(dae, e, dae.xs)[:, self.ev.i_speed]])(
            x, z, p)

    def _syms(self):
        return ca.SX.sym("z", self.nz), ca.SX.sym("p", self.n_p), ca.SX.sym("zscale", self.nz)

    @staticmethod
    def _worst(r, zscale):
        return ca.mmax(ca.fabs(r) / zscale) if r.numel() else ca.SX(0)

    # -- the Functions --------------------------------------------------------------------
    def _start(self) -> ca.Function:
        """(p, continue_from, zscale) -> z at rest (Newton from 0 at p*continue_from,
        then at p, as Evaluator.z_at_rest), the OUTPUTS there, free speed, residual."""
        _, p, zscale = self._syms()
        cont = ca.SX.sym("continue_from", self.n_p)
        rest = self._x(0)
        z, _ = self._newton(ca.SX.zeros(self.nz), rest, p * cont, 40)
        z, r = self._newton(z, rest, p, 12)
        return ca.Function("batch_start", [p, cont, zscale],
                           [z, self.ev.outputs_fn(rest, z, p), self.ev.free_fn(p), self._worst(r, zscale)])

    def _step(self) -> ca.Function:
        """One Dormand-Prince step in w = -ln(1 - v / v_run) on y = [t, s], where
        dt/dw = (v_run - v) / a(v) and ds/dw = v dt/dw: a quadrature (the right-hand
        side does not depend on y), smooth and bounded (-> 1/k as v -> v_run).
        (w, h, y, z, p, v_run, zscale, atol) -> (y after, its error over the
        tolerance, z there, the worst residual, the smallest acceleration of the stages)."""
        z_in, p, zscale = self._syms()
        w, h, v_run, atol = ca.SX.sym("w"), ca.SX.sym("h"), ca.SX.sym("v_run"), ca.SX.sym("atol", 2)
        y = ca.SX.sym("y", 2)
        z, worst, lowest, ks = z_in, ca.SX(0), ca.SX(ca.inf), []
        for i in range(7):
            gap = v_run * ca.exp(-(w + C[i] * h))
            v = v_run - gap
            x = self._x(v)
            z, r = self._newton(z, x, p, NEWTON)
            a = self._a(x, z, p)
            ks.append(ca.vertcat(gap / a, v * gap / a))
            worst, lowest = ca.fmax(worst, self._worst(r, zscale)), ca.fmin(lowest, a)
        y5 = y + h * sum((a * k for a, k in zip(A[6], ks)), ca.SX.zeros(2))
        err = h * sum((e * k for e, k in zip(E, ks)), ca.SX.zeros(2))
        scaled = ca.mmax(ca.fabs(err) / (atol + self.rtol * ca.fmax(ca.fabs(y), ca.fabs(y5))))
        return ca.Function("batch_step", [w, h, y, z_in, p, v_run, zscale, atol], [y5, scaled, z, worst, lowest])

    def _figures(self) -> ca.Function:
        """(v, z guess, p, zscale) -> [|motor current|, |supply current|, -bus] at
        speed v, their derivatives in v, z, residual."""
        z_in, p, zscale = self._syms()
        v = ca.SX.sym("v")
        x = self._x(v)
        z, r = self._newton(z_in, x, p, 2 * NEWTON)
        y = self.ev.output_exprs
        y = ca.vertcat(ca.fabs(y[2]), ca.fabs(y[3]), -y[4])
        dae = self.dae
        y_at = ca.Function("y", [dae.xs, dae.zs, dae.ps], [y])(x, z, p)
        return ca.Function("batch_figures", [v, z_in, p, zscale],
                           [y_at, self._d_dv(y, x, z, p), z, self._worst(r, zscale)])

    def _accel(self) -> ca.Function:
        """(v, z guess, p, zscale) -> acceleration at speed v, its derivative in v, z, residual."""
        z_in, p, zscale = self._syms()
        v = ca.SX.sym("v")
        x = self._x(v)
        z, r = self._newton(z_in, x, p, 2 * NEWTON)
        a = self.dae.odes[self.ev.i_speed]
        return ca.Function("batch_accel", [v, z_in, p, zscale],
                           [self._a(x, z, p), self._d_dv(a, x, z, p), z, self._worst(r, zscale)])
