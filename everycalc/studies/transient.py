"""Transient from rest with IDAS, and the time the mechanism reaches its target.

One IDAS integration runs over a window on a fixed output grid (time scaled by
a parameter, so one integrator serves every window length).  Once a grid
interval brackets the target, a second IDAS call integrates that last stretch
with the target quantity g (position or speed) as the independent variable:
dx/dg = f / g', dt/dg = 1 / g'.  The target is then the end of an integration,
not a root searched for, and its time is as accurate as the integrator.

States are scaled by parameters (target distance, free speed) so one relative
tolerance means the same for metres, radians and speeds.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism
from ..units import from_si
from .evaluate import Evaluator

GRID = 100          # output points per window
SIGMA0 = 1e-6       # where the distance-parametrised integration starts (fraction of sqrt(target))
ABSTOL_FRACTION = 1e-2  # absolute tolerance on scaled states, relative to rtol: early times are small
MAX_WINDOWS = 40    # each at least doubles the horizon: never a hang


@dataclass
class Transient:
    """SI results; currents per motor except ``peak_supply_current`` (battery total).

    Peaks and the minimum bus voltage are taken over the output grid, refined
    around an extreme that falls between grid points.
    """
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
    """IDAS integrators for one mechanism, built once and reused across calls.

    ``rtol`` applies to states scaled by the target and the free speed.
    """

    def __init__(self, mech: Mechanism, rtol: float = 1e-8):
        self.mech, self.ev = mech, Evaluator(mech)
        dae = self.dae = mech.dae
        self.opts = {"reltol": rtol, "abstol": ABSTOL_FRACTION * rtol, "max_num_steps": 100000,
                     "suppress_algebraic": True}
        nx = len(dae.x)
        self.scale, self.xt = ca.SX.sym("scale", nx), ca.SX.sym("x_scaled", nx)
        unscale = lambda e: ca.substitute(e, dae.xs, self.scale * self.xt)  # noqa: E731
        self.ode = unscale(dae.odes) / self.scale
        self.base = {"x": self.xt, "ode": self.ode} | ({"z": dae.zs, "alg": unscale(dae.algs)} if dae.z else {})
        self.target_index = self.ev.i_speed if mech.target.kind == "speed" else self.ev.i_pos
        # With dynamics that do not depend on the position, speed rises
        # monotonically from rest, so the distance itself can be the independent
        # variable: one integration that ends exactly at the target.
        self.in_distance = mech.target.kind == "position" and not ca.depends_on(
            ca.vertcat(dae.odes, dae.algs), dae.x[self.ev.i_pos])
        self.probe = self._probe_function()
        self.traces_fn = ca.Function("traces", [dae.xs, dae.zs, dae.ps], [self.ev.output_exprs])
        self._maps: dict[int, ca.Function] = {}

    # The integrators are built on first use: a command-line solve needs one or two.
    @cached_property
    def window(self) -> ca.Function:
        """Time from t0 over a horizon (a parameter), on GRID output points."""
        horizon = ca.SX.sym("horizon")
        return ca.integrator("window", "idas", self.base | {
            "p": ca.vertcat(self.dae.ps, self.scale, horizon), "ode": horizon * self.ode},
            0.0, list(np.linspace(0, 1, GRID + 1)[1:]), self.opts)

    @cached_property
    def last(self) -> ca.Function:
        """The last stretch, in sigma in [0, 1] with g = g0 + sigma * dg."""
        t, dg = ca.SX.sym("t"), ca.SX.sym("dg")
        g_rate = self.ode[self.target_index]  # d(x_k / scale_k)/dt
        return ca.integrator("last_stretch", "idas", self.base | {
            "x": ca.vertcat(self.xt, t), "p": ca.vertcat(self.dae.ps, self.scale, dg),
            "ode": ca.vertcat(dg * self.ode / g_rate, dg / g_rate)}, 0.0, 1.0, self.opts)

    @cached_property
    def sweep(self) -> ca.Function:
        """From rest to the target in sigma = sqrt(distance travelled / target)."""
        sigma, dist, t_scale, t = (ca.SX.sym(n) for n in ("sigma", "distance", "t_scale", "t"))
        i = self.ev.i_speed
        dt_dsigma = 2 * sigma * dist / (self.scale[i] * self.xt[i])  # s = sigma^2 * distance
        return ca.integrator("in_distance", "idas", self.base | {
            "t": sigma, "x": ca.vertcat(self.xt, t), "p": ca.vertcat(self.dae.ps, self.scale, dist, t_scale),
            "ode": ca.vertcat(self.ode * dt_dsigma, dt_dsigma / t_scale)},
            SIGMA0, list(np.linspace(SIGMA0, 1, GRID + 1)[1:]), self.opts)

    def run(self, p: np.ndarray | None = None) -> Transient:
        mech, ev, target = self.mech, self.ev, self.mech.target
        p = self.dae.parameters() if p is None else np.asarray(p, dtype=float)
        x = ev.state()
        z, start, half, free, ode0 = self._probe(p)
        if start["accel"] <= 0:
            return self._result(p, [np.zeros(1)], [x[:, None]], [z[:, None]], False, None, (
                f"the mechanism cannot start: at rest the drive gives "
                f"{_show(mech, start['effort'], 'force')}, not more than the load"))
        horizon, t_char = self._first_horizon(free, start["accel"], half["accel"])
        scale = np.ones(len(x))
        scale[ev.i_speed] = free
        scale[ev.i_pos] = target.value if target.kind == "position" else free * t_char
        ts, xs, zs = [np.zeros(1)], [x[:, None]], [z[:, None]]
        if self.in_distance:
            return self._run_in_distance(p, x, z, ode0, start["accel"], horizon, scale,
                                         ts, xs, zs)
        t0 = 0.0
        for _ in range(MAX_WINDOWS):
            out = self.window(x / scale, z, np.concatenate([p, scale, [horizon]]), 0, 0, 0, 0)
            X = np.array(out[0]) * scale[:, None]
            Z = np.array(out[1]).reshape(len(z), -1)
            grid = t0 + horizon * np.linspace(0, 1, GRID + 1)[1:]
            hit = np.flatnonzero(X[self.target_index] >= target.value)
            if hit.size and hit[0] == 0 and x[ev.i_speed] <= 0:
                horizon /= GRID  # crossed in the first interval from rest: look closer
                continue
            if hit.size:
                k = hit[0]
                x_prev, z_prev = (X[:, k - 1], Z[:, k - 1]) if k else (x, z)
                t_hit, x_hit, z_hit = self._last_stretch(x_prev, z_prev, grid[k - 1] if k else t0, p, scale)
                ts += [grid[:k], [t_hit]]
                xs += [X[:, :k], x_hit[:, None]]
                zs += [Z[:, :k], z_hit[:, None]]
                return self._result(p, ts, xs, zs, True, t_hit, None, scale)
            ts.append(grid), xs.append(X), zs.append(Z)
            x, z, t0 = X[:, -1], Z[:, -1], grid[-1]
            end = ev.at(x, p, z)
            settled = abs(end["accel"]) * t_char < 1e-9 * free
            if target.kind == "position":  # still moving forward: it gets there
                settled = settled and x[ev.i_speed] < 1e-9 * free
            if settled:
                what = (f"comes to rest at {_show(mech, x[ev.i_pos], 'position')}"
                        if target.kind == "position" else
                        f"settles at {_show(mech, x[ev.i_speed], 'speed')}")
                return self._result(p, ts, xs, zs, False, None, f"the mechanism {what}, short of the target",
                                    scale)
            # Next window: long enough to get there at the present speed, if it is
            # moving, but at most ten times this one so a slow creep cannot blow it up.
            to_go = (target.value - x[ev.i_pos]) / x[ev.i_speed] if x[ev.i_speed] > 0 else 0.0
            horizon = min(max(2 * horizon, 1.2 * to_go if target.kind == "position" else 0.0), 10 * horizon)
        return self._result(p, ts, xs, zs, False, None, f"not reached within {t0:.6g} s of simulated time",
                            scale)

    def _probe(self, p):
        flat = self.probe(p).full().ravel()  # one conversion from CasADi to numpy
        nz, no = len(self.dae.z), len(self.ev.OUTPUTS)
        z, start, half = flat[:nz], flat[nz:nz + no], flat[nz + no:nz + 2 * no]
        free, ode0 = flat[nz + 2 * no], flat[nz + 2 * no + 1:]
        return (z, dict(zip(self.ev.OUTPUTS, start)), dict(zip(self.ev.OUTPUTS, half)), float(free), ode0)

    def _probe_function(self) -> ca.Function:
        """p -> [z at rest; outputs at rest; outputs at half free speed; free speed; ode at rest].

        One call instead of five: each CasADi call from Python costs tens of
        microseconds, as much as the evaluation itself.
        """
        ev, dae = self.ev, self.dae
        p = ca.MX.sym("p", len(dae.p))
        free = ca.Function("free", [dae.ps], [self.mech.free_speed_expr])(p)
        outputs = ca.Function("out", [dae.xs, dae.zs, dae.ps], [ev.output_exprs])
        rest = ca.DM(ev.state())
        half = rest + 0.5 * free * ca.DM([float(i == ev.i_speed) for i in range(len(dae.x))])
        z_rest = ev.z_solver(ca.DM.zeros(len(dae.z)), rest, p)
        z_half = ev.z_solver(z_rest, half, p)
        ode = ca.Function("ode", [dae.xs, dae.zs, dae.ps], [dae.odes])
        return ca.Function("probe", [p], [ca.vertcat(z_rest, outputs(rest, z_rest, p), outputs(half, z_half, p),
                                                     free, ode(rest, z_rest, p))])

    def _first_horizon(self, free, accel0, accel_half) -> tuple[float, float]:
        """A window that most often just covers the target.

        The acceleration at rest and at half the free speed give a straight-line
        estimate of the running speed and the time constant (exact for the seed's
        model with a constant load); later windows correct a poor guess.
        """
        target = self.mech.target
        slope = (accel0 - accel_half) / (0.5 * free)
        v_run = accel0 / slope if slope > 0 and accel0 / slope < 10 * free else free
        tau = v_run / accel0
        if target.kind == "position":
            return 1.1 * (target.value / v_run + tau), tau
        if target.value < v_run:
            return -1.1 * tau * np.log1p(-target.value / v_run), tau
        return 5 * tau, tau

    def _run_in_distance(self, p, x, z, ode0, accel0, horizon, scale, ts, xs, zs) -> Transient:
        """From rest to the target with the distance as independent variable.

        sigma = sqrt(s / target) keeps the start regular (dt/dsigma = 2*sigma*target/v
        tends to a finite limit as s and v vanish together); the first sigma0 of the
        way is the series s = a0*t^2/2, v = a0*t, whose error is O(t0/tau) of a
        t0 that is 1e-6 of the time scale.
        """
        ev, target = self.ev, self.mech.target
        s0 = SIGMA0**2 * target.value
        t0 = np.sqrt(2 * s0 / accel0)
        x0 = x + ode0 * t0
        x0[ev.i_pos], x0[ev.i_speed] = s0, accel0 * t0
        out = self.sweep(np.append(x0 / scale, t0 / horizon), z,
                         np.concatenate([p, scale, [target.value, horizon]]), 0, 0, 0, 0)
        X = np.array(out[0])
        t = X[-1] * horizon
        ts.append(t), xs.append(X[:-1] * scale[:, None]), zs.append(np.array(out[1]).reshape(len(z), -1))
        return self._result(p, ts, xs, zs, True, float(t[-1]), None, scale)

    def _last_stretch(self, x, z, t, p, scale):
        target = self.mech.target
        rate = x[self.ev.i_speed] if target.kind == "position" else self.ev.at(x, p, z)["accel"]
        if rate <= 0:
            raise EveryCalcError(f"the target {target.key} is crossed while it is not increasing; "
                                 "time to target is not defined for this motion.")
        k = self.target_index
        dg = (target.value - x[k]) / scale[k]
        out = self.last(np.append(x / scale, t), z, np.concatenate([p, scale, [dg]]), 0, 0, 0, 0)
        xa = np.array(out[0]).ravel()
        return xa[-1], xa[:-1] * scale, np.array(out[1]).ravel()

    def _result(self, p, ts, xs, zs, reached, t_hit, reason, scale=None) -> Transient:
        ev = self.ev
        t, X, Z = np.concatenate(ts), np.hstack(xs), np.hstack(zs)
        Y = self._outputs(X, Z, p)
        # An extreme strictly between grid points (a current limit letting go) is
        # re-integrated on a grid GRID times finer, and those samples join the traces.
        extremes = [(np.abs(Y[2]), 1), (np.abs(Y[3]), 1), (Y[4], -1)]
        fine = [self._refine(j, t, X, Z, p, scale) for j in {self._interior_extreme(v * sign)
                                                            for v, sign in extremes} - {None}]
        if fine and scale is not None:
            t = np.concatenate([t] + [f[0] for f in fine])
            order = np.argsort(t, kind="stable")
            t = t[order]
            X = np.hstack([X] + [f[1] for f in fine])[:, order]
            Z = np.hstack([Z] + [f[2] for f in fine])[:, order]
            Y = self._outputs(X, Z, p)
        traces = {"time": t, "position": X[ev.i_pos], "speed": X[ev.i_speed],
                  "motor_current": Y[2], "supply_current": Y[3], "bus_voltage": Y[4]}
        return Transient(t_hit, reached, reason, float(X[ev.i_speed, -1]),
                         float(np.max(np.abs(Y[2]))), float(np.max(np.abs(Y[3]))), float(np.min(Y[4])), traces)

    @staticmethod
    def _interior_extreme(values) -> int | None:
        """Index of the largest value when it stands above both neighbours."""
        j = int(np.argmax(values))
        if 0 < j < len(values) - 1 and values[j] - max(values[j - 1], values[j + 1]) > 1e-12 * (1 + abs(values[j])):
            return j
        return None

    def _refine(self, j, t, X, Z, p, scale):
        """Samples between grid points j-1 and j+1, GRID of them."""
        horizon = t[j + 1] - t[j - 1]
        out = self.window(X[:, j - 1] / scale, Z[:, j - 1], np.concatenate([p, scale, [horizon]]), 0, 0, 0, 0)
        fine_t = t[j - 1] + horizon * np.linspace(0, 1, GRID + 1)[1:-1]
        return fine_t, (np.array(out[0]) * scale[:, None])[:, :-1], np.array(out[1]).reshape(len(Z), -1)[:, :-1]

    def _outputs(self, X, Z, p) -> np.ndarray:
        n = X.shape[1]
        if n not in self._maps:  # p is shared by every column, not repeated
            self._maps[n] = self.traces_fn.map("traces", "serial", n, [2], [])
        return np.array(self._maps[n](X, Z, p))


def _show(mech: Mechanism, si_value: float, what: str) -> str:
    """A figure in the mechanism file's own units, for a reason a person reads."""
    unit = mech.display_units[what]
    return f"{from_si(si_value, unit):.5g} {unit}"


def time_to_target(mech: Mechanism, p: np.ndarray | None = None, **tolerances) -> Transient:
    """Simulate from rest to the mechanism's target (see ``Simulator`` to reuse integrators)."""
    return Simulator(mech, **tolerances).run(p)
