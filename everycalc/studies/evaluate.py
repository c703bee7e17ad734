"""Point evaluation of a mechanism's DAE: solve the algebraic loop, read outputs.

Shared by the steady-state and transient studies.  The algebraic variables are
found with CasADi's Newton rootfinder from a zero guess; the loop is small
(a bus current, a clamp's drive-side speed, a limited terminal voltage) and
piecewise linear or nearly so, so a few iterations suffice.
"""
from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from ..mechanism import Mechanism

ROOT_OPTS = {"abstol": 1e-12, "max_iter": 100, "error_on_fail": True}


class Evaluator:
    """Numbers from a mechanism's DAE at a given state and parameter vector."""

    OUTPUTS = ("accel", "effort", "motor_current", "supply_current", "bus_voltage", "slip")

    def __init__(self, mech: Mechanism):
        self.mech = mech
        self.dae = dae = mech.dae
        self.i_pos = dae.x_names.index(mech.position)
        self.i_speed = dae.x_names.index(mech.speed)

    @cached_property
    def output_exprs(self) -> ca.SX:
        dae, m = self.dae, self.mech
        slip = (dae.expr("traction.flange_a.w") - dae.expr("traction.flange_b.w")
                if m.traction else ca.SX(0))
        return ca.vertcat(dae.ode[self.i_speed], -dae.expr(m.effort), dae.expr(m.motor_current),
                          dae.expr(m.supply_current), dae.expr(m.bus_voltage), slip)

    @cached_property
    def z_solver(self) -> ca.Function:
        """(z_guess, x, p) -> consistent z."""
        dae = self.dae
        x, p = ca.SX.sym("x", len(dae.x)), ca.SX.sym("p", len(dae.p))
        if not dae.z:
            return ca.Function("z_of_x", [ca.SX(0, 1), x, p], [ca.SX(0, 1)])
        g = ca.substitute(dae.algs, ca.vertcat(dae.xs, dae.ps), ca.vertcat(x, p))
        rf = ca.rootfinder("z_of_x", "newton", {"x": dae.zs, "p": ca.vertcat(x, p), "g": g}, ROOT_OPTS)
        zg, xm, pm = ca.MX.sym("z0", len(dae.z)), ca.MX.sym("x", len(dae.x)), ca.MX.sym("p", len(dae.p))
        return ca.Function("z_of_x", [zg, xm, pm], [rf(zg, ca.vertcat(xm, pm))])

    @cached_property
    def outputs_fn(self) -> ca.Function:
        return ca.Function("outputs", [self.dae.xs, self.dae.zs, self.dae.ps], [self.output_exprs])

    def state(self, position: float = 0.0, speed: float = 0.0) -> np.ndarray:
        x = np.array(self.dae.x0, dtype=float)
        x[self.i_pos], x[self.i_speed] = position, speed
        return x

    def solve_z(self, x: np.ndarray, p: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
        if not self.dae.z:
            return np.zeros(0)
        guess = np.zeros(len(self.dae.z)) if guess is None else guess
        return np.array(self.z_solver(guess, x, p)).ravel()

    def at(self, x: np.ndarray, p: np.ndarray, z: np.ndarray | None = None) -> dict[str, float]:
        """The study outputs at state x (solving z unless given)."""
        z = self.solve_z(x, p) if z is None else z
        vals = np.array(self.outputs_fn(x, z, p)).ravel()
        return dict(zip(self.OUTPUTS, vals.tolist())) | {"z": z}
