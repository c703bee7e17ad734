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

Discretised by direct collocation (collocation.py: Radau IIA of degree 3, x and
z at the collocation points, the duty constant on an interval), solved by IPOPT
with CasADi's exact Hessian, warm-started from the one-switch bang-bang motion
(bang_bang.py).  The first mesh is graded on that motion, with a node where a
limit engages or lets go; then, until the collocation polynomials satisfy the
model between their points to DEFECT, the intervals that miss it are split and
the problem solved again from the last solution.  The switch is a phase boundary
of free time, so it is not rounded to the mesh; the result also gives the time on
half the final intervals, whose difference says what the mesh still costs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism, back_drive
from .bang_bang import bang_bang, limits_held
from .collocation import DEGREE, Collocation, Mesh, Solution
from .design import parameters
from ..simulate import Evaluator, NoOperatingPoint, Simulator, Stopped, quiet

INTERVALS = 40       # on the first mesh
DEFECT = 1e-7        # the largest defect left between collocation points, of the target or the free speed
MAX_PASSES = 6       # of refinement
MAX_SPLIT = 8        # pieces an interval is split in, in one pass
# Not expanded to SX: CasADi then builds the NLP's derivatives on the mapped interval
# Function in ~10 ms, where expanding a 100-interval mesh took ~0.4 s a solve.
IPOPT = {"expand": False, "print_time": False,
         "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10, "max_iter": 300, "mu_strategy": "adaptive",
                   "mu_init": 1e-3, "bound_relax_factor": 0.0}}


@dataclass
class MinTime:
    """The minimum-time motion, SI.  ``reached`` False (with ``reason``) where there is
    none to give: the target is not reached at full duty, no motion starts from rest, or
    the optimiser found none; the figures it could not give are then None."""
    min_time: float | None                      # s, the fastest rest-to-rest move to the target
    time_to_target_full_duty: float | None      # s, the file's run from rest at full duty, beside it
    # At the start and every collocation point: time [s], duty_cycle [1] (the interval's),
    # position [m or rad], speed [m/s or rad/s], motor_current [A per motor],
    # supply_current [A, battery total], bus_voltage [V].
    trajectory: dict[str, np.ndarray]
    intervals: int                              # of the final mesh
    iterations: int                             # IPOPT's, over all the solves of the refinement
    coarse_min_time: float | None = None        # s, on half the final intervals: what the mesh still costs
    notes: list[str] = field(default_factory=list)
    reached: bool = True
    reason: str | None = None                   # why there is no answer, when ``reached`` is False
    # The mechanism the motion is of: the file's, each gearbox that loses power the law of an
    # output turning forward (turning_twin), whose equations the trajectory satisfies.
    model: Mechanism | None = field(default=None, repr=False, compare=False)

    def as_dict(self) -> dict:
        return {"min_time": self.min_time, "reached": self.reached, "reason": self.reason,
                "time_to_target_full_duty": self.time_to_target_full_duty,
                "intervals": self.intervals, "iterations": self.iterations,
                "min_time_on_half_the_intervals": self.coarse_min_time, "notes": self.notes,
                "trajectory": {k: [float(x) for x in v] for k, v in self.trajectory.items()}}


@quiet  # IDAS's complaints at a limit's corner, where the bang-bang windows halve
def min_time(mech: Mechanism, *, intervals: int = INTERVALS, p: np.ndarray | None = None,
             **overrides: float) -> MinTime:
    """The fastest rest-to-rest move to the target over duty cycles in [-1, 1] [s],
    beside the full-duty time to target, with the trajectory (SI), at the file's values
    with ``overrides`` by name (checked as in a file; ``p``: a vector a study already
    made with ``dae.parameters``); ``intervals`` on the first mesh, before refinement.
    A target that is not a position is bad input (EveryCalcError); a motion that cannot
    be found is a result with ``reached`` False and its reason."""
    if mech.target.kind != "position":
        raise EveryCalcError(f"minimum-time motion is rest to rest at a position; this file's target is a "
                             f"{mech.target.key}: give target.distance or target.angle.")
    p = parameters(mech.dae, p, overrides)
    mech, p = turning(mech, p)
    full = Simulator(mech).run(p)
    ev = Evaluator(mech)
    if not full.reached:
        return _none(intervals, None, f"the target is not reached at full duty: {full.reason}")
    try:
        z_rest = ev.z_at_rest(p)
    except NoOperatingPoint as e:
        return _none(intervals, None, f"no minimum-time motion: {e} at rest")
    t_full = full.time_to_target
    try:
        motion = bang_bang(mech, p, t_full)
    except (Stopped, NoOperatingPoint) as e:
        return _none(intervals, t_full, f"no full-duty-then-reverse motion stops at the target to start from: {e}",
                     full.notes)  # the full-duty run's notes say if it browns out
    mesh, durations = graded_mesh(ev, motion, intervals)
    guess = _from_samples(ev, p, mesh, durations, motion)
    x_scale = np.ones(len(mech.dae.x))
    x_scale[ev.i_pos], x_scale[ev.i_speed] = mech.target.value, float(ev.free_fn(p))
    col = Collocation(mech.dae, mech.controller.duty, p, ev.i_pos, ev.i_speed, x_scale, np.maximum(np.abs(motion.Z[:, 0]), 1.0),
                      ev.output_exprs)
    solve = lambda m, g: col.solve(m, g, ev.state(), t_full, _bang_bang_duty(m), IPOPT)  # noqa: E731
    sol = solve(mesh, guess)
    if sol is None:
        return _none(mesh.n, t_full, "the optimiser found no rest-to-rest motion to the target")
    names, ctl = mech.dae.p_names, mech.controller
    limit = p[names.index(ctl.current_limit)] if ctl.current_limit in names else None
    sol, iterations, notes = _refined(col, sol, solve, limit)
    half = sol.mesh.halved()
    coarse = solve(half, col.resampled(sol, half))
    return MinTime(sol.time, t_full, _trajectory(ev, col, sol, z_rest), sol.mesh.n, iterations,
                   coarse_min_time=coarse.time if coarse is not None else None, notes=notes, model=mech)


def turning(mech: Mechanism, p: np.ndarray) -> tuple[Mechanism, np.ndarray]:
    """The mechanism a minimum-time motion is of, at ``p``'s values by name: ``mech`` with each
    gearbox that loses power by direction of power (back_drive.turning_twin).  Braking, the duty
    drives the motors backwards while the load turns forward, and the load drives them through the
    gearbox: its output torque is G*tau_in/eta_back there, where the seed's law gave G*eta*tau_in,
    eta*eta_back of it (Case B braked with 0.64 of its force).  No motion turns back before its
    target (rest to rest, forward), so the law is that of an output turning forward throughout,
    with no holding law (TurningLossyGearbox).  ``mech`` itself where it has no such gearbox or
    no file to build the twin from."""
    source = back_drive.turning_twin(mech)
    if source is None:
        return mech, p
    cache = mech.__dict__.setdefault("_turning_twin", {})
    if "twin" not in cache:
        with back_drive.building("turning"):
            cache["twin"] = Mechanism.from_dict(source[0], si=source[1], components=source[2])
    twin = cache["twin"]
    values = back_drive.twin_values(dict(zip(mech.dae.p_names, np.asarray(p, dtype=float))))
    return twin, np.array([values.get(n, v) for n, v in zip(twin.dae.p_names, twin.dae.p_values)])


def _none(intervals: int, t_full: float | None, reason: str, notes: list[str] | None = None) -> MinTime:
    """No minimum-time motion to give, and why."""
    return MinTime(None, t_full, {}, intervals, 0, notes=list(notes or []), reached=False, reason=reason)


def _refined(col: Collocation, sol: Solution, solve, limit) -> tuple[Solution, int, list[str]]:
    """Solve again on finer meshes until no interval's defect exceeds DEFECT (each
    interval over it split in pieces enough for an error falling as h^4) and the duty
    is pinned just where a limit holds, warm-started from the last solution.  With the
    IPOPT iterations of all the solves, and notes."""
    iterations = sol.iterations
    for _ in range(MAX_PASSES):
        worst = np.max(col.defects(sol), axis=0)
        finer = sol.mesh.split(np.clip(np.ceil((worst / DEFECT) ** (1 / (DEGREE + 1))), 1, MAX_SPLIT))
        guess = _repinned(col, col.resampled(sol, finer), limit)
        if worst.max() <= DEFECT and np.array_equal(guess.mesh.pinned, finer.pinned, equal_nan=True):
            return sol, iterations, []
        better = solve(guess.mesh, guess)
        if better is None:
            break
        sol, iterations = better, iterations + better.iterations
    worst = np.max(col.defects(sol))
    if worst <= DEFECT:
        return sol, iterations, []
    return sol, iterations, [f"the motion departs from the model by up to {worst:.2g} of the target or the free "
                             f"speed between collocation points: refining the mesh further did not converge"]


def _repinned(col: Collocation, sol: Solution, limit) -> Solution:
    """sol with the duty pinned on each interval where a limit holds at all its points,
    to full duty in the direction of the current (or the slip): that keeps the limit
    holding, so the motion is the same, and the optimiser does not drift along a duty
    that changes nothing (across the clamps' corners, where it fails); and freed where
    the limit has clearly let go at one of its points (the optimum moved: a pinned duty
    would then cost time)."""
    n = sol.mesh.n
    y = np.array(col.outputs.map(n * DEGREE)(sol.Xc, sol.Zc, np.repeat(sol.U, DEGREE)[None, :]))
    held = limits_held(y[2], y[5], limit)
    direction = np.sign(np.where(held & 1, y[2], y[5])).reshape(n, DEGREE)
    every = np.all(held.reshape(n, DEGREE) > 0, axis=1) & np.all(direction == direction[:, :1], axis=1)
    let_go = np.any(limits_held(y[2], y[5], limit, looser=100).reshape(n, DEGREE) == 0, axis=1)
    pinned = np.where(every, direction[:, 0], np.where(let_go, np.nan, sol.mesh.pinned))
    mesh = Mesh(sol.mesh.phase, sol.mesh.fraction, pinned, sol.mesh.fixed)
    return Solution(mesh, sol.durations, sol.X, sol.Xc, sol.Zc, np.where(np.isnan(pinned), sol.U, pinned))


def graded_mesh(ev: Evaluator, motion, n: int) -> tuple[Mesh, np.ndarray]:
    """The first mesh, on the bang-bang motion, and its phases' durations.

    Intervals graded by the arc length of (t, speed, acceleration), each scaled by its
    range: short where the motion turns fast, as at a limited start.  A node wherever a
    limit engages or lets go (a kink: collocation across one loses its order), the duty
    pinned where a limit holds (any duty that keeps it gives the same motion: the
    optimiser would wander among them).  Phases: one after the switch, of free length,
    and before it one from each event to the next, their lengths fixed (from rest at
    full duty the events come when they come, whatever the switch; were they free, a
    pinned phase could stretch along a free one at the same duty at no cost, and take
    its coarse intervals with it) but the last, which ends at the switch."""
    t, v, t_s, t_end = motion.t, motion.X[ev.i_speed], motion.switch, motion.stop
    a = np.gradient(v, t)
    step = np.sqrt((np.diff(t) / t_end) ** 2 + (np.diff(v) / np.ptp(v)) ** 2 + (np.diff(a) / np.ptp(a)) ** 2)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    events = motion.events[np.abs(motion.events - t_s) > 1e-3 * t_end]
    edges = np.unique(np.concatenate([[0.0, t_s, t_end], events]))
    length = np.diff(np.interp(edges, t, arc))
    counts = np.maximum(2, np.round(n * length / length.sum())).astype(int)
    nodes = np.concatenate([np.interp(np.linspace(*np.interp(edges[i:i + 2], t, arc), c + 1)[:-1], arc, t)
                            for i, c in enumerate(counts)] + [[t_end]])
    bounds = np.concatenate([[0.0], np.sort(events[events < t_s]), [t_s, t_end]])
    durations = np.diff(bounds)
    fixed = np.concatenate([durations[:-2], [np.nan, np.nan]])
    phase = np.searchsorted(bounds, nodes[:-1] * (1 + 1e-12), side="right") - 1
    mid = 0.5 * (nodes[:-1] + nodes[1:])
    # Whether a limit holds, by stretch between events (the sample nearest each stretch's
    # middle): an interval between the last sample that holds and the event holds too.
    middles = 0.5 * (edges[:-1] + edges[1:])
    held = motion.held[np.abs(t[:, None] - middles[None, :]).argmin(axis=0)][np.searchsorted(edges, mid) - 1]
    pinned = np.where(held, np.where(mid < t_s, 1.0, -1.0), np.nan)
    return Mesh(phase, np.diff(nodes) / durations[phase], pinned, fixed), durations


def _from_samples(ev: Evaluator, p, mesh: Mesh, durations, motion) -> Solution:
    """The bang-bang motion on the mesh's points, z re-solved at each from the sampled one."""
    t, X, Z = motion.t, motion.X, motion.Z
    times = mesh.times(durations)
    xs = np.array([np.interp(times, t, row) for row in X])
    zs = np.array([np.interp(times[1:], t, row) for row in Z]) if len(Z) else np.zeros((0, len(times) - 1))
    U = _bang_bang_duty(mesh)
    i_duty = ev.dae.p_names.index(ev.mech.controller.duty)
    for i in range(zs.shape[1]):
        q = p.copy()
        q[i_duty] = U[i // DEGREE]
        try:
            zs[:, i] = ev.at(xs[:, i + 1], q, guess=zs[:, i], same_branch=True)["z"]
        except NoOperatingPoint:
            pass
    X_ends = np.hstack([xs[:, :1], xs[:, DEGREE::DEGREE]])
    return Solution(mesh, np.asarray(durations, float), X_ends, xs[:, 1:], zs, U)


def _bang_bang_duty(mesh: Mesh) -> np.ndarray:
    """Full duty in each interval before the switch, full reverse after (the last phase)."""
    return np.where(mesh.phase < len(mesh.fixed) - 1, 1.0, -1.0)


def _trajectory(ev: Evaluator, col: Collocation, sol: Solution, z_rest) -> dict[str, np.ndarray]:
    t = sol.mesh.times(sol.durations)
    duty = np.concatenate([[sol.U[0]], np.repeat(sol.U, DEGREE)])
    x = np.hstack([sol.X[:, :1], sol.Xc])
    z = np.hstack([z_rest[:, None], sol.Zc]) if len(z_rest) else np.zeros((0, len(t)))
    y = np.array([np.array(col.outputs(x[:, i], z[:, i], duty[i])).ravel() for i in range(len(t))]).T
    return {"time": t, "duty_cycle": duty, "position": x[ev.i_pos], "speed": x[ev.i_speed],
            "motor_current": y[2], "supply_current": y[3], "bus_voltage": y[4]}
