"""Minimum-time motion: the fastest move from rest to rest at the target, the duty
cycle in [-1, 1] as the control, every limit of the model in force (current
limit, battery sag, traction clamp, gravity).  No profile or controller can beat it.

The problem, stated apart from its discretisation (as rockit does):
    minimise T  over duty(t) in [-1, 1] and T > 0
    subject to  der(x) = ode(x, z, p(duty)),  0 = alg(x, z, p(duty)),
                x(0) = rest,  position(T) = target,  speed(T) = 0,
where p(duty) is the file's parameters with controller.duty replaced by the
control.  The flat DAE's algebraic loop is a constraint like the dynamics, so the
current limit and the bus are the model's, not approximations of them.

Discretised by direct collocation: N intervals of equal length T/N, Radau IIA of
degree 3 on each (x and z at the collocation points, the duty constant on an
interval), solved by IPOPT with CasADi's exact Hessian, warm-started from a
bang-bang guess.  With the duty constant on each interval, a switch inside one
costs O((T/N)^2) of time: the result also gives the time on N/2 intervals, whose
difference bounds that error.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism
from .evaluate import Evaluator, NoOperatingPoint
from .integrators import Run, Stopped
from .transient import Simulator

DEGREE = 3
INTERVALS = 80


@dataclass
class MinTime:
    """SI; the trajectory at the start and at every collocation point (duty: the
    interval's); currents per motor except the supply."""
    min_time: float | None
    time_to_target_full_duty: float | None
    trajectory: dict[str, np.ndarray]
    intervals: int
    iterations: int
    coarse_min_time: float | None = None
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"min_time": self.min_time, "time_to_target_full_duty": self.time_to_target_full_duty,
                "intervals": self.intervals, "iterations": self.iterations,
                "min_time_on_half_the_intervals": self.coarse_min_time, "notes": self.notes,
                "trajectory": {k: [float(x) for x in v] for k, v in self.trajectory.items()}}


class _Transcription:
    """The collocation NLP of one mechanism at parameters p, on N intervals."""

    def __init__(self, mech: Mechanism, p: np.ndarray, counts: list[int]):
        self.mech, self.ev, self.dae = mech, Evaluator(mech), mech.dae
        self.counts, self.n = list(counts), int(sum(counts))
        self.phase = np.repeat(np.arange(len(counts)), counts)   # the phase of each interval
        dae = self.dae
        if "controller.duty" not in dae.p_names:
            raise EveryCalcError("minimum-time motion needs the controller's duty as a parameter.")
        self.i_duty = dae.p_names.index("controller.duty")
        self.p = p
        self.tau = np.array(ca.collocation_points(DEGREE, "radau"))
        tau = np.append(0, self.tau)
        # Lagrange basis on [0, 1]: C[r, j] = dl_r/dtau at tau_j (j = 1..d), D[r] = l_r(1).
        self.C = np.zeros((DEGREE + 1, DEGREE + 1))
        self.D = np.zeros(DEGREE + 1)
        for r in range(DEGREE + 1):
            poly = np.poly1d([1.0])
            for m in range(DEGREE + 1):
                if m != r:
                    poly *= np.poly1d([1, -tau[m]]) / (tau[r] - tau[m])
            self.D[r] = poly(1.0)
            self.C[r] = np.polyder(poly)(tau)
        u = ca.SX.sym("duty")
        pu = ca.vertcat(*[u if i == self.i_duty else ca.DM(p[i]) for i in range(len(p))])
        f = ca.substitute(ca.vertcat(dae.odes, dae.algs), dae.ps, pu)
        self.f = ca.Function("dae_u", [dae.xs, dae.zs, u], [f[:len(dae.x)], f[len(dae.x):]])
        self.outputs = ca.Function("outputs_u", [dae.xs, dae.zs, u],
                                   [ca.substitute(self.ev.output_exprs, dae.ps, pu)])

    def solve(self, guess: dict, t_guess: float):
        dae, ev, n, d = self.dae, self.ev, self.n, DEGREE
        nx, nz = len(dae.x), len(dae.z)
        target = self.mech.target.value
        free = float(ev.free_fn(self.p))
        xs = np.ones(nx)
        xs[ev.i_pos], xs[ev.i_speed] = target, free
        zs = np.maximum(np.abs(guess["z_scale"]), 1.0)
        opti = ca.Opti()
        phases = opti.variable(len(self.counts))   # durations; a phase's intervals share one length
        T = ca.sum1(phases)
        X = opti.variable(nx, n + 1)               # scaled states at the interval ends
        Xc = opti.variable(nx, n * d)              # scaled states at the collocation points
        Zc = opti.variable(nz, n * d) if nz else None
        U = opti.variable(1, n)
        opti.subject_to(X[:, 0] == ev.state() / xs)
        for k in range(n):
            h = phases[int(self.phase[k])] / self.counts[self.phase[k]]
            points = [X[:, k]] + [Xc[:, k * d + j] for j in range(d)]
            for j in range(d):
                xp = points[j + 1] * xs
                zp = Zc[:, k * d + j] * zs if nz else ca.MX(0, 1)
                ode, alg = self.f(xp, zp, U[k])
                slope = sum(self.C[r, j + 1] * points[r] for r in range(d + 1))
                opti.subject_to(slope == h * ode / xs)
                if nz:
                    opti.subject_to(alg / zs == 0)
            opti.subject_to(X[:, k + 1] == sum(self.D[r] * points[r] for r in range(d + 1)))
        opti.subject_to(X[ev.i_pos, n] == 1)
        opti.subject_to(X[ev.i_speed, n] == 0)
        opti.subject_to(opti.bounded(-1, U, 1))
        for k in np.flatnonzero(self.pinned[self.phase]):  # the limit holds: any duty that keeps it does
            opti.subject_to(U[k] == self.pinned_duty[self.phase[k]])
        opti.subject_to(phases >= 1e-4 * t_guess)
        opti.minimize(T / t_guess)
        opti.set_initial(phases, guess["phases"])
        opti.set_initial(X, guess["X"] / xs[:, None])
        opti.set_initial(Xc, guess["Xc"] / xs[:, None])
        if nz:
            opti.set_initial(Zc, guess["Zc"] / zs[:, None])
        opti.set_initial(U, guess["U"])
        # The clamps' rounded corners (1e-6 of the limit) give the Lagrangian huge
        # curvature there: from the warm start IPOPT is feasible and stationary to 1e-6
        # within a few iterations, and further steps across a corner only wander.
        opti.solver("ipopt", {"expand": True, "print_time": False},
                    {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 300, "mu_strategy": "adaptive",
                     "acceptable_tol": 1e-5, "acceptable_iter": 1, "acceptable_constr_viol_tol": 1e-8,
                     "mu_init": 1e-3, "bound_relax_factor": 0.0})
        try:
            sol = opti.solve()
        except RuntimeError:
            return None
        val = lambda e: np.atleast_2d(np.array(sol.value(e), dtype=float))  # noqa: E731
        zc = val(Zc).reshape(nz, -1) * zs[:, None] if nz else np.zeros((0, n * d))
        self.durations = np.atleast_1d(np.array(sol.value(phases), dtype=float))
        return (float(sol.value(T)), val(X).reshape(nx, -1) * xs[:, None], val(Xc).reshape(nx, -1) * xs[:, None],
                zc, val(U).ravel(), int(sol.stats()["iter_count"]))

    def times(self, durations) -> np.ndarray:
        """Rest, then every collocation point, for the phases' durations."""
        starts = np.concatenate([[0.0], np.cumsum(durations)])
        h = np.asarray(durations) / np.array(self.counts)
        k = np.concatenate([np.arange(c) for c in self.counts])
        hk = h[self.phase][:, None]
        t = starts[self.phase][:, None] + (k[:, None] + self.tau[None, :]) * hk
        return np.concatenate([[0.0], t.ravel()])

    def bang_bang_guess(self, profile) -> dict:
        """The one-switch bang-bang motion (full duty, then full reverse) that
        stops at the target, on the collocation points: phase A up to the switch."""
        durations, t, X, Z, U_phase, pinned = profile
        self.pinned, self.pinned_duty = np.asarray(pinned, bool), np.asarray(U_phase, dtype=float)
        times = self.times(durations)
        t_s = np.cumsum(durations)[:-1]
        xs = np.array([np.interp(times, t, row) for row in X])
        zs = np.array([np.interp(times[1:], t, row) for row in Z]) if len(Z) else np.zeros((0, len(times) - 1))
        U = np.asarray(U_phase, dtype=float)[self.phase]
        for i in range(zs.shape[1]):  # consistent z at each point, from the interpolated one
            p = self.p.copy()
            p[self.i_duty] = U[i // DEGREE]
            try:
                zs[:, i] = self.ev.at(xs[:, i + 1], p, guess=zs[:, i - 1] if i and not np.any(np.isclose(times[i], t_s)) else zs[:, i],
                                      same_branch=True)["z"]
            except NoOperatingPoint:
                pass
        return {"phases": list(durations), "X": xs[:, ::DEGREE], "Xc": xs[:, 1:], "Zc": zs, "U": U,
                "z_scale": Z[:, 0] if len(Z) else np.zeros(0)}


def bang_bang(mech: Mechanism, p: np.ndarray, t_full: float):
    """Full duty to a switch time, full reverse until the speed is zero, the switch
    sized by bisection so that the motion stops at the target: (switch, stop,
    samples t, X, Z).  IDAS time windows (Integrators.window) from each state."""
    sim = Simulator(mech)
    ev, I, target = sim.ev, sim.integrators, mech.target.value
    i_duty = mech.dae.p_names.index("controller.duty")
    reverse = p.copy()
    reverse[i_duty] = -1.0
    forward = p.copy()
    forward[i_duty] = 1.0
    start = sim.probe(forward)
    scale = sim.scales(start)[0]

    def window(pp, x, z, span):
        run = Run(I, pp, scale)
        X, _, Z = run.call(I.window, x, z, [], [span], 0.0)
        return np.linspace(0, span, X.shape[1] + 1)[1:], X, Z

    def motion(t_s):
        # The first stretch finely: a limited start is steep, and the guess comes from these samples.
        t1, X1, Z1 = window(forward, ev.state(), start.z, 0.05 * t_s)
        t2, X2, Z2 = window(forward, X1[:, -1], Z1[:, -1], 0.95 * t_s)
        ta, Xa, Za = np.concatenate([t1, 0.05 * t_s + t2]), np.hstack([X1, X2]), np.hstack([Z1, Z2])
        x, z = Xa[:, -1], ev.at(Xa[:, -1], reverse, guess=Za[:, -1])["z"]
        span = 2 * x[ev.i_speed] / max(abs(ev.at(x, reverse, z)["accel"]), 1e-12)
        for _ in range(40):  # until the speed falls through zero
            tb, Xb, Zb = window(reverse, x, z, span)
            if Xb[ev.i_speed, -1] < 0:
                break
            span *= 2
        j = int(np.argmax(Xb[ev.i_speed] < 0))
        v0, v1 = (Xb[ev.i_speed, j - 1], Xb[ev.i_speed, j]) if j else (x[ev.i_speed], Xb[ev.i_speed, 0])
        t0 = tb[j - 1] if j else 0.0
        frac = v0 / (v0 - v1)
        stop = t0 + frac * (tb[j] - t0)
        s_stop = (Xb[ev.i_pos, j - 1] if j else x[ev.i_pos]) * (1 - frac) + Xb[ev.i_pos, j] * frac
        t = np.concatenate([[0.0], ta, t_s + tb[:j + 1]])
        X = np.hstack([ev.state()[:, None], Xa, Xb[:, :j + 1]])
        Z = np.hstack([start.z[:, None], Za, Zb[:, :j + 1]])
        return s_stop, t_s + stop, t, X, Z
    lo, hi = 0.0, t_full
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        s_stop, *_ = motion(mid)
        lo, hi = (mid, hi) if s_stop < target else (lo, mid)
        if hi - lo < 1e-10 * t_full:
            break
    s_stop, t_end, t, X, Z = motion(0.5 * (lo + hi))
    return 0.5 * (lo + hi), t_end, t, X, Z


def min_time(mech: Mechanism, p: np.ndarray | None = None, intervals: int = INTERVALS) -> MinTime:
    """The fastest rest-to-rest move to the target over duty cycles in [-1, 1] [s],
    beside the full-duty time to target, with the trajectory (SI)."""
    if mech.target.kind != "position":
        raise EveryCalcError(f"minimum-time motion is rest to rest at a position; this file's target is a "
                             f"{mech.target.key}: give target.distance or target.angle.")
    p = mech.dae.parameters() if p is None else np.asarray(p, dtype=float)
    full = Simulator(mech).run(p)
    ev = Evaluator(mech)
    try:
        z_rest = ev.z_at_rest(p)
    except NoOperatingPoint as e:
        raise EveryCalcError(f"no minimum-time motion: {e} at rest.") from None
    if not full.reached:
        return MinTime(None, None, {}, intervals, 0, notes=[f"the target is not reached at full duty: {full.reason}"])
    t_full = full.time_to_target
    try:
        t_s, t_end, t, X, Z = bang_bang(mech, p, t_full)
    except (Stopped, NoOperatingPoint) as e:
        return MinTime(None, t_full, {}, intervals, 0,
                       notes=[f"no full-duty-then-reverse motion stops at the target to start from: {e}"])
    bounds, duty, pinned = _phase_bounds(mech, p, t_s, t, X, Z)
    results = {}
    for n in (intervals // 2, intervals):
        durations = np.diff(np.concatenate([[0.0], bounds, [t_end]]))
        counts = np.maximum(n // 8, np.round(n * durations / t_end)).astype(int)  # short phases steep: not too few
        tx = _Transcription(mech, p, list(counts))
        guess = tx.bang_bang_guess((durations, t, X, Z, duty, pinned))
        if results:  # the coarse solution as the start
            guess = _refined(results[intervals // 2], tx, guess)
        out = tx.solve(guess, t_full)
        if out is None:
            return MinTime(None, t_full, {}, tx.n, 0, notes=["the optimiser found no rest-to-rest motion to the target"])
        results[n] = (tx, out)
    tx, (T, X_, Xc, Zc, U, iters) = results[intervals]
    return MinTime(T, t_full, _trajectory(tx, X_, Xc, Zc, U, z_rest), tx.n, iters,
                   coarse_min_time=results[intervals // 2][1][0])


def _phase_bounds(mech, p, t_s, t, X, Z):
    """Where the phases of the mesh meet: the switch, and each place the bang-bang
    motion's motor current reaches or leaves the current limit (a kink of the
    motion: collocation across it loses its order).  With the duty of each phase."""
    ev, names = Evaluator(mech), mech.dae.p_names
    bounds = [t_s]
    if "controller.current_limit" in names:
        limit = p[names.index("controller.current_limit")]
        i_duty = names.index("controller.duty")
        held, times = [], t[1:]
        for j in range(1, len(t)):
            q = p.copy()
            q[i_duty] = 1.0 if t[j] <= t_s else -1.0
            held.append(abs(ev.at(X[:, j], q, Z[:, j])["motor_current"]) >= limit * (1 - 1e-4))
        held = np.array(held)
        for j in np.flatnonzero(held[1:] != held[:-1]) + 1:
            if 0 < t[j] < t[-1] and abs(t[j] - t_s) > 1e-3 * t[-1]:
                bounds.append(0.5 * (t[j] + t[j + 1]))
    else:
        held, times = np.zeros(len(t) - 1, bool), t[1:]
    bounds = np.array(sorted(bounds))
    edges = np.concatenate([[0.0], bounds, [t[-1]]])
    duty = np.where(edges[:-1] < t_s - 1e-12 * t[-1], 1.0, -1.0)
    # A phase whose every sample has the limit holding: its duty is pinned (not unique there).
    pinned = np.array([bool(np.all(held[(times > a) & (times < b)])) and np.any((times > a) & (times < b))
                       for a, b in zip(edges[:-1], edges[1:])])
    return bounds, duty, pinned


def _refined(coarse, tx: _Transcription, guess: dict) -> dict:
    """The coarse solution on the fine mesh (the same phases, more intervals)."""
    ctx, (T, X, Xc, Zc, U, _) = coarse
    t_c, t_f = ctx.times(ctx.durations), tx.times(ctx.durations)
    states = np.hstack([X[:, :1], Xc])
    fine = np.array([np.interp(t_f, t_c, row) for row in states])
    zf = np.array([np.interp(t_f[1:], t_c[1:], row) for row in Zc]) if len(Zc) else Zc
    starts = np.concatenate([[0.0], np.cumsum(ctx.durations)])
    mid_c = ctx.times(ctx.durations)[1:].reshape(ctx.n, DEGREE)[:, -1]
    mid_f = tx.times(ctx.durations)[1:].reshape(tx.n, DEGREE)[:, -1]
    u = U[np.clip(np.searchsorted(mid_c, mid_f - 1e-12 * starts[-1]), 0, ctx.n - 1)]
    return guess | {"phases": list(ctx.durations), "X": fine[:, ::DEGREE], "Xc": fine[:, 1:], "Zc": zf, "U": u}


def _trajectory(tx: _Transcription, X, Xc, Zc, U, z_rest) -> dict[str, np.ndarray]:
    ev, d = tx.ev, DEGREE
    t = tx.times(tx.durations)
    duty = np.concatenate([[U[0]], np.repeat(U, d)])
    x = np.hstack([X[:, :1], Xc])
    z = np.hstack([z_rest[:, None], Zc]) if len(z_rest) else np.zeros((0, len(t)))
    y = np.array([np.array(tx.outputs(x[:, i], z[:, i], duty[i])).ravel() for i in range(len(t))]).T
    return {"time": t, "duty_cycle": duty, "position": x[ev.i_pos], "speed": x[ev.i_speed],
            "motor_current": y[2], "supply_current": y[3], "bus_voltage": y[4]}
