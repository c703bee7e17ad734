"""Best design for time to target: the continuous parameters (gear ratio, drum
radius, current limit, ...) that get the mechanism to its target fastest, at full
duty from rest with every limit of the file in force.

1. A coarse grid over the bounds (the sweep's batch path where it applies):
   the global best of an ordinary one-dimensional case lies between the best
   grid point's neighbours.
2. IPOPT (shipped with CasADi) from the best grid point, inside that bracket, on
   the time with its exact gradient from the sensitivity equations (derivatives.py);
   quasi-Newton Hessian.  Variables are scaled to [0, 1] across the bracket
   (geometrically for positive ranges wider than 4x).
3. Where the time depends on the varied parameters only through a combination
   (a linear drive's ratio and drum radius through ratio / radius), the
   right-hand side's derivatives along the optimal motion are rank-deficient in
   them: the result names the combination, and the optimum is one point of a ridge.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism
from ..simulate import TimeDerivative, Transient, total_rhs_jacobian
from .design import Range, check_name, checked, default_range, example_name, parameters
from .sweep import Sweep

GRID = {1: 41, 2: 13, 3: 7}     # coarse points per parameter by how many vary; 4 beyond
RIDGE_RTOL = 1e-8               # singular values below this (relative): a direction the time does not feel
ON_BOUND = 1e-9                 # within this of a bound (relative to the range): on it


@dataclass
class Optimum:
    """The best design, SI.  ``reached`` False (with ``reason``) where nothing in the
    bounds reaches the target: ``optimal`` is then the grid point nearest the starting
    values (the file's, with any overrides) and ``time_to_target`` None."""
    optimal: dict[str, float]               # the best values by the names varied, SI (a diameter in m)
    time_to_target: float | None            # s, there
    reached: bool
    reason: str | None
    baseline: dict                          # the starting values by name, and their time_to_target [s] or None
    bounds: dict[str, tuple[float, float]]  # (low, high) by name, SI
    on_bound: list[str]                     # the names whose optimum is on a bound
    iterations: int                         # IPOPT's
    evaluations: int                        # runs: the coarse grid's points and the optimiser's
    ridge: dict | None = None               # a direction (in ln p, unit length) the time does not feel, and its note
    notes: list[str] = field(default_factory=list)
    transient: Transient | None = field(default=None, repr=False)  # the run at the optimum

    def as_dict(self) -> dict:
        return {"optimal": self.optimal, "time_to_target": self.time_to_target, "reached": self.reached,
                "reason": self.reason, "baseline": self.baseline,
                "bounds": {k: list(v) for k, v in self.bounds.items()}, "on_bound": self.on_bound,
                "iterations": self.iterations, "evaluations": self.evaluations, "ridge": self.ridge,
                "notes": self.notes}


class _Scale:
    """Parameter <-> u in [0, 1] across a range, geometric where the range is positive and wide."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray):
        self.lo, self.hi = lo, hi
        self.log = (lo > 0) & (hi / np.where(lo > 0, lo, 1) > 4)

    def to_p(self, u):
        shape = (-1, 1) if np.ndim(u) == 2 else (-1,)  # a column per point
        lo, hi, log = (a.reshape(shape) for a in (self.lo, self.hi, self.log))
        return np.where(log, lo * (hi / np.where(log, lo, 1)) ** u, lo + u * (hi - lo))

    def dp_du(self, u):
        return np.where(self.log, self.to_p(u) * np.log(np.where(self.log, self.hi / np.where(self.log, self.lo, 1), 1)),
                        self.hi - self.lo)


class _Time(ca.Callback):
    """u -> time to target / its scale, for IPOPT; NaN where the target is not reached."""

    def __init__(self, objective, n: int, name: str = "time_to_target"):
        ca.Callback.__init__(self)
        self.objective, self.n = objective, n
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    def eval(self, arg):
        return [self.objective.value(np.array(arg[0]).ravel())]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _Gradient(self.objective, self.n, name)
        return self._jac


class _Gradient(ca.Callback):
    """(u, value) -> d(value)/du, a row."""

    def __init__(self, objective, n: int, name: str):
        ca.Callback.__init__(self)
        self.objective, self.n = objective, n
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1) if i == 0 else ca.Sparsity.dense(1, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self.n)

    def eval(self, arg):
        return [self.objective.gradient(np.array(arg[0]).ravel())[None, :]]


class _Objective:
    """The time at u, its gradient, each run cached by u (IPOPT asks for both at a point)."""

    def __init__(self, td: TimeDerivative, base: np.ndarray, index: list[int], scale: _Scale, t_scale: float,
                 factor: np.ndarray):
        self.td, self.base, self.index, self.scale, self.t_scale = td, base, index, scale, t_scale
        self.factor = factor  # parameter per varied value (0.5: a radius per diameter)
        self.runs: dict[bytes, Transient] = {}
        self.evaluations = 0

    def p(self, u):
        p = self.base.copy()
        p[self.index] = self.scale.to_p(np.clip(u, 0, 1)) * self.factor
        return p

    def run(self, u) -> Transient:
        key = np.asarray(u, dtype=float).tobytes()
        if key not in self.runs:
            self.evaluations += 1
            self.runs[key] = self.td.sim.run(self.p(u))
        return self.runs[key]

    def value(self, u) -> float:
        tr = self.run(u)
        return tr.time_to_target / self.t_scale if tr.reached else np.nan

    def gradient(self, u) -> np.ndarray:
        _, grad, _ = self.td(self.p(u), self.run(u))
        if grad is None:
            return np.full(len(self.index), np.nan)
        return grad[self.index] * self.factor * self.scale.dp_du(np.clip(u, 0, 1)) / self.t_scale


def optimize(mech: Mechanism, vary: list[str], bounds: dict[str, tuple[float, float]] | None = None, *,
             sweeper: Sweep | None = None, jobs: int | None = None, p: np.ndarray | None = None,
             **overrides: float) -> Optimum:
    """Minimise the time to target over the parameters ``vary`` (``everycalc inspect``'s
    names, or the file's keys for them: drive.diameter, controller.stator_current_limit)
    within ``bounds`` (SI (low, high) by name, each end checked as a value in a file is;
    a decade either side of the starting value for any not given), every other parameter
    at the file's value with ``overrides`` by name (checked the same way; ``p``: a vector
    a study already made with ``dae.parameters``); ``jobs``: processes for the coarse grid
    (see ``Sweep``).  Returns the best values, the time there, the starting values and
    time, which parameters end on a bound, and any ridge."""
    dae = mech.dae
    base = parameters(dae, p, overrides)
    if not vary:
        raise EveryCalcError(f"give at least one parameter to vary, such as --vary {example_name(dae)}.")
    # Names as given (a parameter, or a file key for one: drive.diameter), values in their
    # terms; a parameter is its name's scale times the value (a radius, half the diameter).
    vary = [check_name(dae, n, continuous=True) for n in vary]
    placed = [dae.resolve(n) for n in vary]
    params = [param for param, _ in placed]
    if len(set(params)) != len(params):
        raise EveryCalcError("each parameter can be varied once; a name is repeated (or two name one parameter).")
    given = {}
    for n, (lo_, hi_) in dict(bounds or {}).items():  # a bound under another name of a varied parameter
        param, scale = dae.resolve(n)
        if param not in params:
            raise EveryCalcError(f"--bounds names {n}, which is not varied; add --vary {n}.")
        i = params.index(param)
        lo_, hi_ = (checked(dae, n, v) for v in (lo_, hi_))  # in the name given, as a file's value
        given[vary[i]] = (lo_ * scale / placed[i][1], hi_ * scale / placed[i][1])
        if not lo_ < hi_:
            raise EveryCalcError(f"the bounds of {n} must have the low end below the high end, "
                                 f"got {lo_:g} and {hi_:g}.")
    start = {n: float(base[dae.p_names.index(param)] / scale) for n, (param, scale) in zip(vary, placed)}
    ranges = {n: Range(n, *given[n]) if n in given else default_range(dae, n, start[n]) for n in vary}
    lo, hi = np.array([ranges[n].lo for n in vary]), np.array([ranges[n].hi for n in vary])
    index = [dae.p_names.index(p) for p in params]
    factor = np.array([scale for _, scale in placed])
    # compile=True, as every single solve: "cached" compiles nothing, and with a cold cache every run
    # here would be IDAS's, its figures a few 1e-9 off the compiled loop's: an answer that depended
    # on what the cache held.  The library is built once a model structure (a second or two).
    sweeper = sweeper or Sweep(mech, jobs=jobs)
    td = TimeDerivative(mech)
    tr0 = sweeper.sim.run(base)
    baseline = {n: float(base[i] / f) for n, i, f in zip(vary, index, factor)} | {
        "time_to_target": tr0.time_to_target if tr0.reached else None}
    result = dict(baseline=baseline, bounds={n: (float(a), float(b)) for n, a, b in zip(vary, lo, hi)})

    # 1. The coarse grid.
    scale = _Scale(lo, hi)
    k = GRID.get(len(vary), 4)
    axis = np.linspace(0, 1, k)
    U = np.array(list(itertools.product(axis, repeat=len(vary)))).T
    P = np.repeat(base[:, None], U.shape[1], axis=1)
    P[index] = scale.to_p(U) * factor[:, None]
    cols = sweeper.columns(P)
    if not cols.reached.any():
        j = int(np.argmin(np.sum((P[index] - base[index, None]) ** 2, axis=0)))
        at = P[index, j] / factor
        return Optimum({n: float(v) for n, v in zip(vary, at)}, None, False,
                       f"no value in the bounds reaches the target; at {_point(vary, at)}: {cols.reasons[j]}",
                       on_bound=[], iterations=0, evaluations=U.shape[1], **result)
    best = int(np.nanargmin(cols.time_to_target))
    t_scale = float(cols.time_to_target[best])

    # 2. IPOPT inside the best grid point's bracket.
    step = 1 / (k - 1)
    u_lo, u_hi = np.clip(U[:, best] - step, 0, 1), np.clip(U[:, best] + step, 0, 1)
    obj = _Objective(td, base, index, scale, t_scale, factor)
    u = ca.MX.sym("u", len(vary))
    f = _Time(obj, len(vary))
    solver = ca.nlpsol("best_design", "ipopt", {"x": u, "f": f(u)}, {
        "ipopt.hessian_approximation": "limited-memory", "ipopt.tol": 1e-9, "ipopt.acceptable_tol": 1e-7,
        "ipopt.acceptable_iter": 3,
        "ipopt.max_iter": 60, "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
        "ipopt.bound_relax_factor": 0.0, "ipopt.honor_original_bounds": "yes",
        "ipopt.mu_strategy": "adaptive"})
    sol = solver(x0=U[:, best], lbx=u_lo, ubx=u_hi)
    u_opt = np.clip(np.array(sol["x"]).ravel(), 0, 1)
    iterations = int(solver.stats()["iter_count"])
    tr = obj.run(u_opt)
    notes = []
    if not tr.reached or tr.time_to_target > t_scale:  # IPOPT did worse than the grid: keep the grid's
        u_opt, tr = U[:, best], obj.run(U[:, best])
    if not np.all(np.isfinite(obj.gradient(U[:, best]))):
        _, _, why = td(obj.p(U[:, best]), tr)
        notes.append(f"at the best point of the coarse grid {why}: the optimiser had no derivative to follow, "
                     "so the result is that grid point")
    p_opt = obj.p(u_opt)
    on_bound = [n for n, x in zip(vary, u_opt) if x <= ON_BOUND or x >= 1 - ON_BOUND]
    if on_bound:
        notes.append(f"the optimum lies on a bound of {', '.join(on_bound)}: a wider range may do better")
    ridge = _ridge(td, vary, index, p_opt, tr)
    if ridge:
        notes.append(ridge["note"])
    return Optimum({n: float(p_opt[i] / f) for n, i, f in zip(vary, index, factor)}, float(tr.time_to_target), True, None,
                   on_bound=on_bound, iterations=iterations, evaluations=U.shape[1] + obj.evaluations,
                   ridge=ridge, notes=notes, transient=tr, **result)


def _point(names, values) -> str:
    return ", ".join(f"{n} = {v:.6g}" for n, v in zip(names, values))


def _ridge(td: TimeDerivative, vary, index, p, tr: Transient) -> dict | None:
    """A combination of the varied parameters the motion does not feel: the
    right-hand side's derivatives in ln p along the optimal motion, z following x,
    have a null direction.  Returns it (unit length, in ln p) and the combination
    that the time depends on, or None."""
    if len(vary) < 2 or len(td.dae.x) != 2:
        return None
    dae, ev = td.dae, td.ev
    tc = tr.traces
    jac = ca.Function("rhs_p", [dae.xs, dae.zs, dae.ps], [total_rhs_jacobian(dae)])
    rows, z = [], ev.z_at_rest(p)
    for j in np.linspace(0, len(tc["time"]) - 1, min(40, len(tc["time"]))).astype(int):
        x = ev.state(tc["position"][j], tc["speed"][j])
        z = ev.at(x, p, guess=z)["z"]
        rows.append(np.array(jac(x, z, p))[:, index] * p[index])
    M = np.vstack(rows)
    M = M[np.linalg.norm(M, axis=1) > 0]
    M /= np.linalg.norm(M, axis=1, keepdims=True)
    _, sv, vt = np.linalg.svd(M, full_matrices=False)
    if sv[-1] > RIDGE_RTOL * sv[0]:
        return None
    d = vt[-1] / np.sign(vt[-1][np.argmax(np.abs(vt[-1]))])
    moving = [i for i, x in enumerate(d) if abs(x) > 1e-6]
    if len(moving) == 2:  # p_a^x_a p_b^x_b with x . d = 0: ratio/radius for d = (1, 1)
        a, b = moving
        e = -d[a] / d[b]
        combo = f"{vary[a]} / {vary[b]}" if abs(e + 1) < 1e-6 else (
            f"{vary[a]} * {vary[b]}" if abs(e - 1) < 1e-6 else f"{vary[a]} * {vary[b]}^{e:.4g}")
        what = f"only through {combo}"
    else:
        what = "only through a combination of " + ", ".join(vary[i] for i in moving)
    return {"direction": {vary[i]: float(d[i] / np.linalg.norm(d)) for i in range(len(vary))},
            "note": (f"the time depends on {', '.join(vary[i] for i in moving)} {what}: the optimum is a ridge "
                     f"(scaling them together along the direction given changes nothing); this is one point of it")}
