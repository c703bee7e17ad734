"""Transient from rest with IDAS, and the time the mechanism reaches its target.

Two ways to the target, both ending exactly on it:
- when the dynamics do not depend on the position (drivetrains, lifts,
  flywheels), speed rises monotonically, so one integration runs with the
  distance itself as independent variable, sigma = sqrt(s / target);
- otherwise (arms, springs, speed targets) time windows on a fixed output grid
  (time scaled by a parameter, so one integrator serves every window), and once
  a grid interval brackets the target, one more integration over that interval
  with the target quantity g as independent variable: dx/dg = f/g', dt/dg = 1/g'.

States and algebraic unknowns are scaled by parameters (target, free speed,
their size at rest) so one tolerance means the same for metres, volts and amps.
A target never reached, a bus that collapses, or an integrator that cannot go
on is a result with its reason, never an exception.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from ..mechanism import Mechanism
from ..units import from_si
from .evaluate import NO_OPERATING_POINT, Evaluator, NoOperatingPoint

GRID = 100              # output points per integration
MAX_WINDOWS = 60        # time windows at most
MAX_FOLDS = 4           # brownouts followed in one run
FOLD_RTOL = 1e-9        # a brownout is located to this fraction of its time
FOLD_STEPS = 200        # IDAS steps for one step towards it: near the fold IDAS crawls
SENSITIVE = 100         # d(ln time)/d(ln target) above which a result says the time is sensitive
MAX_HORIZON = 50        # longest window, in units of the time to free speed
SIGMA0 = 1e-6           # sigma = sqrt(s / target) where the integration in distance starts
ABSTOL_FRACTION = 1e-2  # absolute tolerance on scaled states, relative to rtol: early times are small
REFINE_LEVELS = 20      # an extreme between grid points is re-integrated GRID/2 times finer, at most this often
REFINE_RTOL = 1e-9      # until the extreme stands less than this above its neighbours, relative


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
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("time_to_target", "reached", "reason", "final_speed",
                                                "peak_current", "peak_supply_current", "min_bus_voltage")}


BROWNOUT_AT_REST = ("at rest the battery cannot feed the motors at their current limit through its "
                    "resistance: the run starts in brownout, at full duty below the limit, with the bus "
                    "at {bus:.4g} V (under half the battery's EMF)")


class _Stopped(Exception):
    """IDAS gave up; carries the reason for the result, and whether the bus collapses."""

    def __init__(self, reason: str, collapse: bool = False):
        super().__init__(reason)
        self.collapse = collapse


class Simulator:
    """IDAS integrators for one mechanism, built on first use and reused across calls."""

    def __init__(self, mech: Mechanism, rtol: float = 1e-8):
        self.mech, self.ev = mech, Evaluator(mech)
        dae = self.dae = mech.dae
        # IDAS's own messages would repeat what a failed call reports as a reason.
        self.opts = {"reltol": rtol, "abstol": ABSTOL_FRACTION * rtol, "max_num_steps": 20000,
                     "suppress_algebraic": True, "disable_internal_warnings": True}
        nx, nz = len(dae.x), len(dae.z)
        self.scale = ca.SX.sym("scale", nx + nz)
        xt, zt = ca.SX.sym("x_scaled", nx), ca.SX.sym("z_scaled", nz)
        unscale = lambda e: ca.substitute(e, ca.vertcat(dae.xs, dae.zs), self.scale * ca.vertcat(xt, zt))  # noqa: E731
        self.xt, self.ode = xt, unscale(dae.odes) / self.scale[:nx]
        self.base = {"x": xt, "ode": self.ode} | ({"z": zt, "alg": unscale(dae.algs)} if nz else {})
        self.target_index = self.ev.i_speed if mech.target.kind == "speed" else self.ev.i_pos
        self.in_distance = mech.target.kind == "position" and not ca.depends_on(
            ca.vertcat(dae.odes, dae.algs), dae.x[self.ev.i_pos])
        self.probe = self._probe_function()
        names = dae.p_names
        self._i_limit = names.index("controller.current_limit") if "controller.current_limit" in names else None
        self._i_emf = names.index("battery.voltage")
        self._maps: dict[int, ca.Function] = {}

    # -- integrators --------------------------------------------------------------
    def _integrator(self, name, extra_x, extra_p, ode, t0, grid, t=None, **opts):
        dae = {**self.base, "x": ca.vertcat(self.xt, *extra_x), "p": ca.vertcat(self.dae.ps, self.scale, *extra_p),
               "ode": ode} | ({"t": t} if t is not None else {})
        # IDACalcIC aims at first_time: just past t0 (every interval here is about 1
        # long).  Aiming at the first grid point, its line search failed on states that
        # were consistent already (an arm regenerating), and its long first step could
        # carry z onto another branch (past a fold, silently: a missed brownout).
        # Skipping it (calc_ic False) fails stiff starts: IDAS then begins from xdot = 0.
        return ca.integrator(name, "idas", dae, t0, grid, self.opts | {"first_time": t0 + 1e-6} | opts)

    @cached_property
    def window(self) -> ca.Function:
        """Time from t0 over a horizon (a parameter), on GRID output points."""
        h = ca.SX.sym("horizon")
        return self._integrator("window", [], [h], h * self.ode, 0.0, list(np.linspace(0, 1, GRID + 1)[1:]))

    @cached_property
    def short_window(self) -> ca.Function:
        """A window on a budget of IDAS steps, for closing in on a fold."""
        h = ca.SX.sym("horizon")
        return self._integrator("short_window", [], [h], h * self.ode, 0.0, list(np.linspace(0, 1, GRID + 1)[1:]),
                                max_num_steps=FOLD_STEPS)

    @cached_property
    def last(self) -> ca.Function:
        """The last stretch, in sigma in [0, 1] with g = g0 + sigma * dg."""
        t, dg = ca.SX.sym("t"), ca.SX.sym("dg")
        rate = self.ode[self.target_index]  # d(x_k / scale_k)/dt
        return self._integrator("last_stretch", [t], [dg], ca.vertcat(dg * self.ode / rate, dg / rate), 0.0, 1.0)

    @cached_property
    def sweep(self) -> ca.Function:
        """From rest to the target in sigma = sqrt(distance travelled / target)."""
        sigma, dist, t_scale, t = (ca.SX.sym(n) for n in ("sigma", "distance", "t_scale", "t"))
        i = self.ev.i_speed
        dt_dsigma = 2 * sigma * dist / (self.scale[i] * self.xt[i])  # s = sigma^2 * distance
        return self._integrator("in_distance", [t], [dist, t_scale],
                                ca.vertcat(self.ode * dt_dsigma, dt_dsigma / t_scale),
                                SIGMA0, list(np.linspace(SIGMA0, 1, GRID + 1)[1:]), t=sigma)

    def _call(self, integrator, x, z, extra_x, extra_p, p, scale, t_at):
        """One integrator call in physical units; IDAS failing becomes _Stopped."""
        nx = len(x)
        try:
            out = integrator(np.append(x / scale[:nx], extra_x), z / scale[nx:],
                             np.concatenate([p, scale, extra_p]), 0, 0, 0, 0)
        except RuntimeError as e:
            raise self._why_stopped(x, z, p, t_at, e) from None
        X, Z = np.array(out[0]), np.array(out[1]).reshape(len(z), -1)
        return X[:nx] * scale[:nx, None], X[nx:], Z * scale[nx:, None]

    def _why_stopped(self, x, z, p, t, error: RuntimeError) -> _Stopped:
        """The usual cause first: a little faster, the algebraic loop has no solution."""
        found = re.search(r"IDA_[A-Z_]+", str(error))
        code = found.group(0) if found else "an error"
        ahead, v, free = x.copy(), x[self.ev.i_speed], float(self.ev.free_fn(p))
        for step in (1e-4, 1e-3):  # of the free speed: just ahead, where IDAS is stuck
            ahead[self.ev.i_speed] = v + step * free
            try:
                self.ev.at(ahead, p, guess=z, same_branch=True)
            except NoOperatingPoint as e:
                return _Stopped(f"{e} once the speed passes about {_show(self.mech, v, 'speed')}, "
                                f"{t:.6g} s from the start", collapse=True)
        return _Stopped(f"the integrator could not continue after t = {t:.6g} s ({code}); "
                        "the model changes too sharply there")

    # -- the run --------------------------------------------------------------------
    def run(self, p: np.ndarray | None = None) -> Transient:
        mech, ev, target = self.mech, self.ev, self.mech.target
        self._notes = []  # what a person should know about this run (a brownout)
        p = self.dae.parameters() if p is None else np.asarray(p, dtype=float)
        x = ev.state()
        try:
            z, start, half, free, ode0 = self._probe(p)
        except NoOperatingPoint as e:
            return self._result(p, [np.zeros(1)], [x[:, None]], [np.zeros((len(self.dae.z), 1))], False, None,
                                f"{e} at rest")
        ts, xs, zs = [np.zeros(1)], [x[:, None]], [z[:, None]]
        if start["accel"] <= 0:
            return self._result(p, ts, xs, zs, False, None, (
                f"the mechanism cannot start: at rest the drive gives "
                f"{_show(mech, start['effort'], 'force')}, not more than the load"))
        horizon, t_char = self._first_horizon(free, start["accel"], half["accel"])
        scale = np.concatenate([np.ones(len(x)), np.maximum(np.abs(z), 1.0)])
        scale[ev.i_speed] = free
        scale[ev.i_pos] = target.value if target.kind == "position" else free * t_char
        try:
            if self.in_distance:
                try:
                    return self._in_distance(p, x, z, ode0, start, horizon, scale, ts, xs, zs)
                except _Stopped:
                    pass  # the time windows find where and why, and keep the traces up to there
            return self._windows(p, x, z, horizon, t_char, free, scale, ts, xs, zs)
        except _Stopped as stop:
            return self._result(p, ts, xs, zs, False, None, str(stop), scale)

    def _windows(self, p, x, z, horizon, t_char, free, scale, ts, xs, zs) -> Transient:
        ev, target, k = self.ev, self.mech.target, self.target_index
        t0, first_horizon, folds, recovered = 0.0, horizon, 0, False
        tail = (np.array([t0]), x[:, None], z[:, None])  # the last samples before the window
        for _ in range(MAX_WINDOWS):
            stop = None
            try:
                X, _, Z = self._call(self.window, x, z, [], [horizon], p, scale, t0)
                grid = t0 + horizon * np.linspace(0, 1, GRID + 1)[1:]
            except _Stopped:
                # Where IDAS stops, march on in steps halved at each failure: either
                # the window gets covered after all (a sharp corner), or the steps
                # vanish, and then the limited branch has ended (a brownout) or the
                # model cannot be followed.  Its samples are checked like a window's.
                grid, X, Z, stop = self._march(x, z, t0, horizon, p, scale)
                recovered = True
            hit = np.flatnonzero(X[k] >= target.value)
            if hit.size and hit[0] == 0 and x[ev.i_speed] <= 0 and t0 == 0:
                horizon /= GRID  # crossed in the first interval from rest: look closer (nothing kept yet)
                continue
            # Passed and left between two samples before the first sampled hit?
            upto = hit[0] + 1 if hit.size else len(grid)
            touched = self._touched(tail, grid[:upto], X[:, :upto], Z[:, :upto], p, scale) if grid.size else None
            if touched is not None:
                tt, XX, ZZ = touched
                before = ts[-1] <= tt[-1]  # a crossing just before t0 leaves the tail's last sample after it
                ts[-1], xs[-1], zs[-1] = np.atleast_1d(ts[-1])[before], xs[-1][:, before], zs[-1][:, before]
                kept = np.concatenate([np.atleast_1d(a) for a in ts])[-1]
                keep, new = grid < tt[0], tt > kept
                ts.append(np.concatenate([grid[keep], tt[new]]))
                xs.append(np.hstack([X[:, keep], XX[:, new]])), zs.append(np.hstack([Z[:, keep], ZZ[:, new]]))
                t_hit, x_hit, z_hit = self._last_stretch(XX[:, -1], ZZ[:, -1], tt[-1], p, scale)
                ts.append([t_hit]), xs.append(x_hit[:, None]), zs.append(z_hit[:, None])
                return self._result(p, ts, xs, zs, True, t_hit, None, scale)
            if hit.size:
                j = hit[0]
                x_prev, z_prev, t_prev = (X[:, j - 1], Z[:, j - 1], grid[j - 1]) if j else (x, z, t0)
                ts.append(grid[:j]), xs.append(X[:, :j]), zs.append(Z[:, :j])
                t_hit, x_hit, z_hit = self._last_stretch(x_prev, z_prev, t_prev, p, scale)
                ts.append([t_hit]), xs.append(x_hit[:, None]), zs.append(z_hit[:, None])
                return self._result(p, ts, xs, zs, True, t_hit, None, scale)
            if grid.size:
                ts.append(grid), xs.append(X), zs.append(Z)
                tail = (np.concatenate([tail[0], grid])[-2:], np.hstack([tail[1], X])[:, -2:],
                        np.hstack([tail[2], Z])[:, -2:])
                x, z, t0 = X[:, -1], Z[:, -1], grid[-1]
            if stop is not None:  # the march ended where IDAS cannot go on
                z, folds = self._brownout(stop, x, z, t0, p, folds), folds + 1
                ts.append([t0]), xs.append(x[:, None]), zs.append(z[:, None])  # the jump, sampled
                tail = (np.array([t0]), x[:, None], z[:, None])
                continue
            accel = ev.at(x, p, z)["accel"]
            settled = abs(accel) * t_char < 1e-9 * free
            if target.kind == "position":  # still moving forward: it gets there
                settled = settled and x[ev.i_speed] < 1e-9 * free
            if settled:
                what = (f"comes to rest at {_show(self.mech, x[ev.i_pos], 'position')}"
                        if target.kind == "position" else
                        f"settles at {_show(self.mech, x[ev.i_speed], 'speed')}")
                return self._result(p, ts, xs, zs, False, None, f"the mechanism {what}, short of the target", scale)
            # Next window: long enough to get there at the present speed, if it is
            # moving, but at most MAX_HORIZON time scales: a window spanning many
            # cycles of a periodic motion (an arm spinning) defeats IDAS's start.
            to_go = (target.value - x[ev.i_pos]) / x[ev.i_speed] if x[ev.i_speed] > 0 else 0.0
            grown = 2 * horizon if recovered else max(2 * horizon, 1.2 * to_go if target.kind == "position" else 0.0)
            recovered = False
            horizon = min(grown, max(MAX_HORIZON * t_char, 2 * first_horizon, horizon))
        g = np.concatenate([X_[self.target_index] for X_ in xs])
        swings = int(np.sum((g[1:-1] > g[:-2]) & (g[1:-1] >= g[2:])))  # sampled peaks: an oscillation
        motion = f"oscillating {swings} times, " if swings >= 3 else ""
        return self._result(p, ts, xs, zs, False, None, (
            f"not reached within {t0:.6g} s of simulated time: {motion}the {target.key} got to "
            f"{_show(self.mech, g.max(), 'position' if target.kind == 'position' else 'speed')} at most"), scale)

    def _touched(self, tail, grid, X, Z, p, scale):
        """Where the target quantity peaks between samples close enough below the
        target that it may pass it and fall back in between (an arm swinging just
        past its angle), look closer, GRID/2 times finer a level, peak after peak in
        time order.  The fine samples from the first crossing peak's lower neighbour
        to the last one short of the target, or None."""
        t, Xa, Za = np.concatenate([tail[0], grid]), np.hstack([tail[1], X]), np.hstack([tail[2], Z])
        for j in self._near_peaks(Xa[self.target_index]):
            crossing = self._zoom(j, t, Xa, Za, p, scale)
            if crossing is not None:
                return crossing
        return None

    def _near_peaks(self, g) -> list[int]:
        """Samples where g peaks within reach of the target: a smooth peak stands
        above its highest sample by less than that sample's rise from its lower
        neighbour, and twice that is the margin."""
        goal = self.mech.target.value
        return [j for j in range(1, len(g) - 1) if g[j - 1] <= g[j] >= g[j + 1]
                and g[j] + 2 * (g[j] - min(g[j - 1], g[j + 1])) >= goal]

    def _zoom(self, j, t, Xa, Za, p, scale):
        """Refine around the peak at j until the target is crossed (the samples up
        to there, from j - 1) or the peak is resolved short of it (None)."""
        k, goal = self.target_index, self.mech.target.value
        for _ in range(REFINE_LEVELS):
            fine = self._refine(j - 1, j + 1, t, Xa, Za, p, scale)
            if fine is None:
                return None
            t, Xa, Za = (np.concatenate([t[j - 1:j], fine[0], t[j + 1:j + 2]]),
                         np.hstack([Xa[:, j - 1:j], fine[1], Xa[:, j + 1:j + 2]]),
                         np.hstack([Za[:, j - 1:j], fine[2], Za[:, j + 1:j + 2]]))
            past = np.flatnonzero(Xa[k] >= goal)
            if past.size:  # from a sample already known (j - 1) to the last one short of the target
                return t[:past[0]], Xa[:, :past[0]], Za[:, :past[0]]
            peaks = self._near_peaks(Xa[k])
            if not peaks:
                return None
            j = peaks[0]
        return None

    def _march(self, x, z, t0, horizon, p, scale):
        """Cover [t0, t0 + horizon] in windows that halve whenever IDAS fails and
        double when it succeeds, on a budget of IDAS steps each (failing near a fold,
        IDAS crawls), stopping early once the target is passed.  Returns the samples
        and None, or, where the step falls below FOLD_RTOL of the time (a fold is
        then located to that), why it stops."""
        k, goal = self.target_index, self.mech.target.value
        end, h, stop = t0 + horizon, horizon / GRID, None
        ts, xs, zs = [np.zeros(0)], [np.zeros((len(x), 0))], [np.zeros((len(z), 0))]
        while t0 < end * (1 - FOLD_RTOL):
            h = min(h, end - t0)
            if h <= FOLD_RTOL * max(t0, 1e-6 * horizon):  # from rest, 1e-15 of the stretch
                break
            try:
                X, _, Z = self._call(self.short_window, x, z, [], [h], p, scale, t0)
            except _Stopped as failed:
                h, stop = h / 2, failed
                continue
            ts.append(t0 + h * np.linspace(0, 1, GRID + 1)[1:]), xs.append(X), zs.append(Z)
            x, z, t0, h, stop = X[:, -1], Z[:, -1], t0 + h, 2 * h, None
            if np.any(X[k] >= goal):
                break
        return np.concatenate(ts), np.hstack(xs), np.hstack(zs), stop

    def _brownout(self, stop: _Stopped, x, z, t0, p, folds: int) -> np.ndarray:
        """Where the limited branch has ended: the full-duty state there, with a note;
        anything else that stops IDAS is the run's end (``stop`` is raised)."""
        z_other = self._brownout_branch(x, z, p) if stop.collapse and folds < MAX_FOLDS else None
        if z_other is None:
            raise stop
        self._notes.append(f"at t = {t0:.6g} s the battery can no longer feed the motors at their "
                           f"current limit: the bus drops from {self._bus(x, z, p):.4g} V to "
                           f"{self._bus(x, z_other, p):.4g} V (brownout) and the controllers run "
                           "at full duty below the limit")
        return z_other

    def _brownout_branch(self, x, z, p):
        """Where the limited branch folds, the other consistent state (full duty, the
        bus low), if there is one."""
        try:
            z_other = self.ev.z_continued(x, p, skip=1)
        except NoOperatingPoint:
            return None
        return z_other if np.max(np.abs(z_other - z) / (1 + np.abs(z))) > 1e-6 else None

    def _bus(self, x, z, p) -> float:
        return self.ev.at(x, p, z)["bus_voltage"]

    def _in_distance(self, p, x, z, ode0, start, horizon, scale, ts, xs, zs) -> Transient:
        """From rest to the target with sigma = sqrt(s / target) as independent variable.

        dt/dsigma = 2*sigma*target/v tends to a finite limit as s and v vanish
        together; the first sigma0 of the way is the series s = a0*t^2/2,
        v = a0*t, whose error is O(t0/tau) of a t0 that is 1e-6 of the time scale.
        """
        ev, target, accel0 = self.ev, self.mech.target, start["accel"]
        s0 = SIGMA0**2 * target.value
        t0 = np.sqrt(2 * s0 / accel0)
        x0 = x + ode0 * t0
        x0[ev.i_pos], x0[ev.i_speed] = s0, accel0 * t0
        nx = len(x)
        try:  # the integration and its samples' figures in one CasADi call: this is the hot path
            X, T, Z, Y = (a.full() for a in self.sweep_traces(
                np.append(x0 / scale[:nx], t0 / horizon), z / scale[nx:],
                np.concatenate([p, scale, [target.value, horizon]])))
        except RuntimeError as e:
            raise self._why_stopped(x0, z, p, 0.0, e) from None
        t = T[0] * horizon
        ts.append(t), xs.append(X), zs.append(Z)
        y0 = np.array([start[k] for k in self.ev.OUTPUTS])[:, None]
        return self._result(p, ts, xs, zs, True, float(t[-1]), None, scale,
                            known=(np.hstack([zs[0], Z]), np.hstack([y0, Y])))

    @cached_property
    def sweep_traces(self) -> ca.Function:
        """The integration in distance and, at its output points, z solved again and
        the outputs (see _consistent), as one Function: one call from Python."""
        nx, nz, n_p = len(self.dae.x), len(self.dae.z), len(self.dae.p)
        x0, z0, pp = ca.MX.sym("x0", nx + 1), ca.MX.sym("z0", nz), ca.MX.sym("p", n_p + nx + nz + 2)
        out = self.sweep(x0=x0, z0=z0, p=pp)
        scale = pp[n_p:n_p + nx + nz]
        X = out["xf"][:nx, :] * ca.repmat(scale[:nx], 1, GRID)
        Z = out["zf"] * ca.repmat(scale[nx:], 1, GRID) if nz else ca.MX(0, GRID)
        Zc, Y = self._trace_map(GRID)(Z, X, pp[:n_p])
        return ca.Function("sweep_traces", [x0, z0, pp], [X, out["xf"][nx, :], Zc, Y])

    def _last_stretch(self, x, z, t, p, scale):
        target, k = self.mech.target, self.target_index
        rate = x[self.ev.i_speed] if target.kind == "position" else self.ev.at(x, p, z)["accel"]
        if rate <= 0:
            raise _Stopped(f"the {target.key} crosses the target while it is not increasing, "
                           f"near t = {t:.6g} s; time to target is not defined for this motion")
        X, T, Z = self._call(self.last, x, z, [t], [(target.value - x[k]) / scale[k]], p, scale, t)
        return float(T[0, -1]), X[:, -1], Z[:, -1]

    # -- the start: one CasADi call ---------------------------------------------------
    def _probe_function(self) -> ca.Function:
        """p -> [z at rest; outputs at rest; outputs at half free speed; free speed; ode at rest].

        One call instead of six: each CasADi call from Python costs tens of
        microseconds, as much as the evaluation itself.  z at rest is continued
        from the parameters p * continue_from (see Evaluator.z_at_rest).  The half-speed
        point only sizes the first window, so its solve may fail without harm.
        """
        ev, dae = self.ev, self.dae
        p, start = ca.MX.sym("p", len(dae.p)), ca.MX.sym("continue_from", len(dae.p))
        free = ev.free_fn(p)
        rest = ca.DM(ev.state())
        half = rest + 0.5 * free * ca.DM([float(i == ev.i_speed) for i in range(len(dae.x))])
        z_start = ev.z_solver()(ca.DM.zeros(len(dae.z)), rest, p * start)
        z = ev.z_solver()(z_start, rest, p)
        z_half = ev.z_solver(strict=False)(z, half, p)
        ode = ca.Function("ode", [dae.xs, dae.zs, dae.ps], [dae.odes])
        rates = ca.Function("rates", [dae.xs, dae.zs, dae.ps], [ev.output_rates])
        return ca.Function("probe", [p, start], [ca.vertcat(z, ev.outputs_fn(rest, z, p),
                                                            ev.outputs_fn(half, z_half, p), free,
                                                            rates(rest, z, p), ode(rest, z, p),
                                                            ev.outputs_fn(rest, z_start, p * start)[2])])

    def _probe(self, p):
        for n, start in enumerate(self.ev.continuations):  # see Evaluator.z_at_rest
            try:
                flat = self.probe(p, start).full().ravel()  # one conversion from CasADi to numpy
                break
            except RuntimeError:
                continue
        else:
            raise NoOperatingPoint(NO_OPERATING_POINT)
        nz, no = len(self.dae.z), len(self.ev.OUTPUTS)
        z, flat = flat[:nz], flat[nz:]
        start, half = dict(zip(self.ev.OUTPUTS, flat[:no])), dict(zip(self.ev.OUTPUTS, flat[no:2 * no]))
        self._start_rates = flat[2 * no + 1:3 * no + 1]
        if self._browned_out(p, n, start, flat[-1]):
            self._notes.append(BROWNOUT_AT_REST.format(bus=start["bus_voltage"]))
        return z, start, half, float(flat[2 * no]), flat[3 * no + 1:-1]

    def _browned_out(self, p, continuation, start, current_without_resistance) -> bool:
        """At rest the bus is below half the EMF, past the battery's maximum-power
        point, because the limited state does not exist: the limit holds at zero
        resistance but not at the battery's (however Newton got there: from zero
        resistance straight to the full-duty state, or by the second continuation).
        Below the limit above E/2 is plain sag, the limit out of reach."""
        if self._i_limit is None:
            return False
        limit, emf = p[self._i_limit], p[self._i_emf]
        held_without_resistance = abs(current_without_resistance) >= limit * (1 - 1e-6)
        held = abs(start["motor_current"]) >= limit * (1 - 1e-6) * (1 - 1e-4)
        lost = continuation > 0 or (held_without_resistance and not held)
        return lost and start["bus_voltage"] < emf / 2

    def _first_horizon(self, free, accel0, accel_half) -> tuple[float, float]:
        """A window that most often just covers the target, and the time scale.

        The accelerations at rest and at half the free speed give a straight-line
        estimate of the running speed and the time constant (exact for the seed's
        model with a constant load); later windows correct a poor guess.
        """
        target = self.mech.target
        slope = (accel0 - accel_half) / (0.5 * free)
        v_run = accel0 / slope if np.isfinite(slope) and slope > 0 and accel0 / slope < 10 * free else free
        tau = v_run / accel0
        if target.kind == "position":
            return 1.1 * (target.value / v_run + tau), tau
        if target.value < v_run:
            return -1.1 * tau * np.log1p(-target.value / v_run), tau
        return 5 * tau, tau

    # -- results --------------------------------------------------------------------
    def _result(self, p, ts, xs, zs, reached, t_hit, reason, scale=None, known=None) -> Transient:
        """The result from the samples; ``known``: their consistent z and outputs, if at hand."""
        ev = self.ev
        t, X, Z = np.concatenate(ts), np.hstack(xs), np.hstack(zs)
        Z, Y = known if known is not None else self._outputs(X, Z, p)
        # An extreme strictly between grid points (a current limit letting go) is
        # re-integrated on finer grids, and those samples join the traces.
        # At rest, a current that rises (under a limit, its peak comes when the limit
        # lets go) or a bus that falls has its extreme after the start, maybe before the
        # first grid point: that first interval is refined too.
        r = getattr(self, "_start_rates", np.zeros(len(self.ev.OUTPUTS)))
        leaves_start = [Y[2, 0] * r[2] > 0, Y[3, 0] * r[3] > 0, r[4] < 0]
        for level in range(REFINE_LEVELS if scale is not None else 0):
            values = np.abs(Y[2:5])
            values[2] = -Y[4]  # the bus: its lowest
            where = self._extreme_intervals(values, level == 0, leaves_start, t)
            # Not across a brownout's jump (two samples at one time): its extreme is
            # sampled exactly, at the fold, and IDAS cannot integrate through it.
            fine = [f for lo, hi in where if np.all(np.diff(t[lo:hi + 1]) > 0)
                    and (f := self._refine(lo, hi, t, X, Z, p, scale)) is not None]
            if not fine:
                break
            # A fine sample on top of another (a grid point, the middle of lo..hi, or one
            # of an overlapping bracket) would tie with it and hide the extreme from the
            # next level: the first stays (two samples at one time in the run itself,
            # a brownout's jump, both stay).
            new = np.concatenate([np.zeros(len(t), bool)] + [np.ones(len(f[0]), bool) for f in fine])
            t = np.concatenate([t] + [f[0] for f in fine])
            order = np.argsort(t, kind="stable")
            tie = np.concatenate([[False], np.diff(t[order]) <= 1e-13 * np.abs(t[order][1:])])
            order = order[~(tie & new[order])]
            t = t[order]
            X = np.hstack([X] + [f[1] for f in fine])[:, order]
            Z = np.hstack([Z] + [f[2] for f in fine])[:, order]
            Z, Y = self._outputs(X, Z, p)
        traces = {"time": t, "position": X[ev.i_pos], "speed": X[ev.i_speed],
                  "motor_current": Y[2], "supply_current": Y[3], "bus_voltage": Y[4]}
        notes = list(getattr(self, "_notes", []))
        if reached:
            notes += self._sensitivity(t_hit, X[ev.i_speed, -1] if self.mech.target.kind == "position" else Y[0, -1])
        return Transient(t_hit, reached, reason, float(X[ev.i_speed, -1]),
                         float(np.max(np.abs(Y[2]))), float(np.max(np.abs(Y[3]))), float(np.min(Y[4])), traces,
                         notes)

    def _sensitivity(self, t_hit: float, rate: float) -> list[str]:
        """A target the motion only creeps up to (just below a peak, or the speed it
        settles at) makes the time ill-conditioned: d(ln t)/d(ln target) =
        target / (rate * t).  Past SENSITIVE, say so: the figure moves with any change
        in the model (and carries kappa times the integrator's relative error)."""
        target = self.mech.target
        kappa = target.value / (rate * t_hit) if rate > 0 and t_hit > 0 else np.inf
        if kappa <= SENSITIVE:
            return []
        rate_shown = _show(self.mech, rate, "speed") + ("" if target.kind == "position" else " per s")
        return [f"the {target.key} only creeps up to the target ({rate_shown} there): the time is "
                f"ill-conditioned, d(ln time)/d(ln target) = {kappa:.3g}, so it carries that many times "
                "any relative error in the model's figures"]

    @staticmethod
    def _extreme_intervals(values, first_look: bool, leaves_start, t) -> set[tuple[int, int]]:
        """Brackets that may hide the largest value of a row of ``values``: around
        each peak that stands above both neighbours by more than REFINE_RTOL and
        might, by twice its rise over its lower neighbour, pass the row's largest
        sample (three at most a row; a kink, a limit letting go, closes in ~50x a
        level, a smooth peak faster); and the first interval, where the value rises
        away from the start: once, and again while the start stands above the next
        sample (down to 1e-15 of the run).  All rows at once: this runs every solve."""
        out = set()
        d = values[:, 1:] - values[:, :-1]
        if ((d[:, :-1] > 0) & (d[:, 1:] < 0)).any():  # a peak at all? (most runs: none)
            mid, lo_n, hi_n = values[:, 1:-1], np.minimum(values[:, :-2], values[:, 2:]), np.maximum(
                values[:, :-2], values[:, 2:])
            peak = (mid - hi_n > REFINE_RTOL * (1 + np.abs(mid))) & (3 * mid - 2 * lo_n >= values.max(axis=1)[:, None])
            for row in np.flatnonzero(peak.any(axis=1)):
                j = np.flatnonzero(peak[row]) + 1
                out |= {(i - 1, i + 1) for i in j[np.argsort(-values[row, j])][:3]}
        if len(t) > 1 and t[1] > 1e-15 * t[-1]:
            if any(rises and (first_look or row[0] >= row[1]) for rises, row in zip(leaves_start, values)):
                out.add((0, 1))
        return out

    def _refine(self, lo, hi, t, X, Z, p, scale):
        """GRID samples between grid points lo and hi, or, where IDAS cannot cross
        the stretch in one go (a limit letting go just as the bus reaches E/2, a
        cusp), the samples of a march up to where it stops (None if there are none)."""
        horizon = t[hi] - t[lo]
        try:
            Xf, _, Zf = self._call(self.window, X[:, lo], Z[:, lo], [], [horizon], p, scale, t[lo])
        except _Stopped:
            tf, Xf, Zf, _ = self._march(X[:, lo], Z[:, lo], t[lo], horizon, p, scale)
            inside = tf < t[hi] * (1 - 1e-13)
            return (tf[inside], Xf[:, inside], Zf[:, inside]) if inside.any() else None
        return t[lo] + horizon * np.linspace(0, 1, GRID + 1)[1:-1], Xf[:, :-1], Zf[:, :-1]

    @cached_property
    def _consistent(self) -> ca.Function:
        """(z, x, p) -> (z solved again from z, outputs).  IDAS interpolates z to the
        output times, and near a corner (a limit letting go) the interpolant misses
        the algebraic equations by 1e-4: the figures come from z solved at x."""
        # Two Newton steps, written out: from 1e-4 they reach rounding, at a fraction
        # of a rootfinder call's cost per sample.
        dae = self.dae
        g = ca.Function("g", [dae.zs, dae.xs, dae.ps], [dae.algs, ca.jacobian(dae.algs, dae.zs)])
        zg, x, p = ca.SX.sym("z", len(dae.z)), ca.SX.sym("x", len(dae.x)), ca.SX.sym("p", len(dae.p))
        z = zg
        for _ in range(2 if dae.z else 0):
            r, jac = g(z, x, p)
            z = z - ca.solve(jac, r)
        return ca.Function("consistent", [zg, x, p], [z, self.ev.outputs_fn(x, z, p)])

    def _trace_map(self, n: int) -> ca.Function:
        if n not in self._maps:  # p is shared by every column, not repeated
            self._maps[n] = self._consistent.map("traces", "serial", n, [2], [])
        return self._maps[n]

    def _outputs(self, X, Z, p) -> tuple[np.ndarray, np.ndarray]:
        """Z made consistent with X, and the outputs there, for every sample."""
        Z, Y = self._trace_map(X.shape[1])(Z, X, p)
        return np.array(Z), np.array(Y)


def _show(mech: Mechanism, si_value: float, what: str) -> str:
    """A figure in the mechanism file's own units, for a reason a person reads."""
    unit = mech.display_units[what]
    return f"{from_si(si_value, unit):.5g} {unit}"


def time_to_target(mech: Mechanism, p: np.ndarray | None = None, **tolerances) -> Transient:
    """Simulate from rest to the mechanism's target (see ``Simulator`` to reuse integrators)."""
    return Simulator(mech, **tolerances).run(p)
