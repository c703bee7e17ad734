"""Transient from rest with IDAS, and the time the mechanism reaches its target.

One IDAS integration runs over a window on a fixed output grid (time scaled by
a parameter, so one integrator serves every window length).  Once a grid
interval brackets the target, a second IDAS call integrates that last stretch
with the target quantity g (position or speed) as the independent variable:
dx/dg = f / g', dt/dg = 1 / g'.  The target is then the end of an integration,
not a root searched for, and its time is as accurate as the integrator.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism
from .evaluate import Evaluator

GRID = 100          # output points per window
MAX_WINDOWS = 40    # each at least doubles the horizon: never a hang


@dataclass
class Transient:
    """SI results; currents per motor except ``peak_supply_current`` (battery total)."""
    time_to_target: float | None
    reached: bool
    reason: str | None
    final_speed: float
    peak_current: float
    peak_supply_current: float
    min_bus_voltage: float
    traces: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("time_to_target", "reached", "reason", "final_speed",
                                                "peak_current", "peak_supply_current", "min_bus_voltage")}


class Simulator:
    """IDAS integrators for one mechanism, built once and reused across calls."""

    def __init__(self, mech: Mechanism, rtol: float = 1e-10, atol: float = 1e-10):
        self.mech, self.ev = mech, Evaluator(mech)
        dae = self.dae = mech.dae
        opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 100000}
        horizon = ca.SX.sym("horizon")
        scaled = dae.dae_dict() | {"p": ca.vertcat(dae.ps, horizon), "ode": horizon * dae.odes}
        self.window = ca.integrator("window", "idas", scaled, 0.0, list(np.linspace(0, 1, GRID + 1)[1:]), opts)
        self.target_index = self.ev.i_speed if mech.target.kind == "speed" else self.ev.i_pos
        # Last stretch: independent variable sigma in [0, 1], g = g0 + sigma * dg.
        t_sym, dg = ca.SX.sym("t"), ca.SX.sym("dg")
        g_rate = dae.odes[self.target_index]
        last = dae.dae_dict() | {"x": ca.vertcat(dae.xs, t_sym), "p": ca.vertcat(dae.ps, dg),
                                 "ode": ca.vertcat(dg * dae.odes / g_rate, dg / g_rate)}
        self.last = ca.integrator("last_stretch", "idas", last, 0.0, 1.0, opts)
        self.g_rate = ca.Function("g_rate", [dae.xs, dae.zs, dae.ps], [g_rate])
        self.traces_fn = ca.Function("traces", [dae.xs, dae.zs, dae.ps], [self.ev.output_exprs])

    def run(self, p: np.ndarray | None = None) -> Transient:
        mech, ev, target = self.mech, self.ev, self.mech.target
        p = self.dae.parameters() if p is None else np.asarray(p, dtype=float)
        x = ev.state()
        z = ev.solve_z(x, p)
        start = ev.at(x, p, z)
        free = float(ca.Function("free", [self.dae.ps], [mech.free_speed_expr])(p))
        ts, xs, zs = [0.0], [x], [z]

        def finish(reached, t_hit=None, reason=None):
            return self._result(p, np.array(ts), np.column_stack(xs), np.column_stack(zs),
                                reached, t_hit, reason)

        if start["accel"] <= 0:
            return finish(False, reason=(
                f"the mechanism cannot start: at rest the drive gives {start['effort']:.6g} "
                f"{'N' if mech.kind == 'linear' else 'N*m'}, not more than the load"))
        t_char = free / start["accel"]     # time to free speed at the starting acceleration
        horizon = 5 * t_char + (target.value / free if target.kind == "position" else 0.0)
        t0 = 0.0
        for _ in range(MAX_WINDOWS):
            out = self.window(x0=x, z0=z, p=np.append(p, horizon))
            X, Z = np.array(out["xf"]), np.array(out["zf"]).reshape(len(self.dae.z), -1)
            grid = t0 + horizon * np.linspace(0, 1, GRID + 1)[1:]
            g = X[self.target_index] - target.value
            hit = np.flatnonzero(g >= 0)
            if hit.size:
                k = hit[0]
                x_prev = X[:, k - 1] if k > 0 else x
                z_prev = Z[:, k - 1] if k > 0 else z
                t_prev = grid[k - 1] if k > 0 else t0
                t_hit, x_hit, z_hit = self._last_stretch(x_prev, z_prev, t_prev, p)
                ts.extend(grid[:k]); xs.extend(X[:, :k].T); zs.extend(Z[:, :k].T)
                ts.append(t_hit); xs.append(x_hit); zs.append(z_hit)
                return finish(True, t_hit)
            ts.extend(grid); xs.extend(X.T); zs.extend(Z.T)
            x, z, t0 = X[:, -1], Z[:, -1], grid[-1]
            end = ev.at(x, p, z)
            settled = abs(end["accel"]) * t_char < 1e-9 * free
            if target.kind == "position":  # still moving forward: it gets there
                settled = settled and x[ev.i_speed] < 1e-9 * free
            if settled:
                what = (f"comes to rest at {x[ev.i_pos]:.6g} {'m' if mech.kind == 'linear' else 'rad'}"
                        if target.kind == "position" else
                        f"settles at {x[ev.i_speed]:.6g} {'m/s' if mech.kind == 'linear' else 'rad/s'}")
                return finish(False, reason=f"the mechanism {what}, short of the target")
            remaining = (target.value - x[ev.i_pos]) / max(x[ev.i_speed], 1e-300)
            horizon = max(2 * horizon, 1.2 * remaining) if target.kind == "position" else 2 * horizon
        return finish(False, reason=f"not reached within {t0:.6g} s of simulated time")

    def _last_stretch(self, x, z, t, p):
        g0 = x[self.target_index] - self.mech.target.value
        if float(self.g_rate(x, z, p)) <= 0:
            raise EveryCalcError("the target is crossed while its rate is not positive; "
                                 "time to target is not defined for this motion.")
        out = self.last(x0=np.append(x, t), z0=z, p=np.append(p, -g0))
        xa = np.array(out["xf"]).ravel()
        return xa[-1], xa[:-1], np.array(out["zf"]).ravel()

    def _result(self, p, t, X, Z, reached, t_hit, reason) -> Transient:
        ev = self.ev
        Y = np.array(self.traces_fn.map(X.shape[1])(X, Z, np.tile(p[:, None], X.shape[1])))
        traces = {"time": t, "position": X[ev.i_pos], "speed": X[ev.i_speed],
                  "motor_current": Y[2], "supply_current": Y[3], "bus_voltage": Y[4]}
        return Transient(t_hit, reached, reason, float(X[ev.i_speed, -1]),
                         float(np.max(np.abs(Y[2]))), float(np.max(np.abs(Y[3]))),
                         float(np.min(Y[4])), traces)


def time_to_target(mech: Mechanism, p: np.ndarray | None = None, **tolerances) -> Transient:
    """Simulate from rest to the mechanism's target (see ``Simulator`` to reuse integrators)."""
    return Simulator(mech, **tolerances).run(p)
