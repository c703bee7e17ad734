"""The IDAS integrators of one mechanism, on scaled states, and one run's calls to them.

States and algebraic unknowns are scaled by parameters (the target, the free
speed, their size at rest), so one tolerance means the same for metres, volts and
amps, and one integrator serves every run and every window: time is scaled by a
horizon parameter, so a window of any length is the same Function.
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from ...mechanism import Mechanism
from ...units import from_si
from ..algebra import along_the_loop, newton_steps
from ..evaluate import Evaluator, NoOperatingPoint
from ..fast_call import Buffered
from ..machine_time import MACHINE_SECONDS, MachineTimeLimit

GRID = 100              # output points per integration
CONSISTENT_ROUNDS = 4   # more Newton rounds (two steps each) for a sample whose z is not yet at rounding
SIGMA0 = 1e-6           # sigma = sqrt(s / target) where the integration in distance starts
ABSTOL_FRACTION = 1e-2  # absolute tolerance on scaled states, relative to rtol: early times are small
FOLD_STEPS = 200        # IDAS steps for one step of a march: near a fold IDAS crawls
MAX_STEPS_PER_INTERVAL = 1000  # IDAS steps between two output points; more, and the window is too long
IN_DISTANCE_STEPS = 20_000    # between two output points in distance: a monotone motion, no swings
                               # to cut short, but noise (a traction force blurred by rounding) slows it
LAST_STRETCH_STEPS = 100_000  # for the last stretch onto a target already bracketed
MAX_STEPS = 300_000     # IDAS steps for one run (about a second here): every solve ends
MAX_CALLS = 5_000       # and integrator calls: each costs a start (IDACalcIC) whatever its steps
# Counted in work, never in time: see machine_time.py for the guard apart.


# Newton steps a point of the search for peaks in speed takes (figure_slopes): from the last
# bisection point's z, quadratic from there.
FIGURE_NEWTON_STEPS = 4


@dataclass(frozen=True)
class FigureParts:
    """figure_slopes' pieces: ``figures`` (x, z, p) -> (the figures, their slopes in the
    speed); the rest state ``rest`` whose speed, row ``i_speed``, the search sets."""
    figures: ca.Function
    rest: np.ndarray
    i_speed: int

    def state_at(self, v):
        """The rest state with the speed v (symbolic: SX or MX)."""
        return ca.vertcat(*[v if i == self.i_speed else x0 for i, x0 in enumerate(self.rest)])


class Stopped(Exception):
    """IDAS gave up; carries the reason for the result, IDAS's code, and whether the
    bus collapses."""

    def __init__(self, reason: str, collapse: bool = False, code: str | None = None):
        super().__init__(reason)
        self.collapse, self.code = collapse, code


class OutOfWork(Stopped):
    """The run's work budget is spent: it ends where it got to, with that as its reason."""


# Display units where a mechanism built in code gave none: SI, by the body's kind.
SI_UNITS = {"linear": {"position": "m", "speed": "m/s", "force": "N"},
            "rotary": {"position": "rad", "speed": "rad/s", "force": "N*m"}}
SI_COMMON = {"current": "A", "voltage": "V", "time": "s"}


def show(mech: Mechanism, si_value: float, what: str) -> str:
    """A figure in the mechanism file's own units, for a reason a person reads (SI where a
    mechanism built in code gave no display units: a KeyError on a collapse's reason before)."""
    unit = mech.display_units.get(what)
    if unit is None:
        unit = {**SI_UNITS[mech.kind], **SI_COMMON}[what]
    return f"{from_si(si_value, unit):.5g} {unit}"


class Integrators:
    """The IDAS integrators and the traces' point solves, built on first use."""

    def __init__(self, mech: Mechanism, ev: Evaluator, rtol: float):
        self.mech, self.ev = mech, ev
        dae = self.dae = mech.dae
        # IDAS's own messages would repeat what a failed call reports as a reason.
        self.opts = {"reltol": rtol, "abstol": ABSTOL_FRACTION * rtol, "max_num_steps": MAX_STEPS_PER_INTERVAL,
                     "suppress_algebraic": True, "disable_internal_warnings": True}
        nx, nz = len(dae.x), len(dae.z)
        self.scale = ca.SX.sym("scale", nx + nz)
        xt, zt = ca.SX.sym("x_scaled", nx), ca.SX.sym("z_scaled", nz)
        unscale = lambda e: ca.substitute(e, ca.vertcat(dae.xs, dae.zs), self.scale * ca.vertcat(xt, zt))  # noqa: E731
        self.xt, self.ode = xt, unscale(dae.odes) / self.scale[:nx]
        self.base = {"x": xt, "ode": self.ode} | ({"z": zt, "alg": unscale(dae.algs)} if nz else {})
        self.target_index = ev.i_speed if mech.target.kind == "speed" else ev.i_pos
        self._maps: dict = {}  # n -> Function mapped over n samples
        self._fast: dict = {}  # (id(Function), inputs, outputs) -> its Buffered call (fast_call.py)

    def fast(self, fn: ca.Function, n_in: int | None = None, n_out: int | None = None) -> Buffered:
        """``fn`` (one of these cached Functions) called through its buffer: numpy in and out."""
        key = (id(fn), n_in, n_out)
        fast = self._fast.get(key)
        if fast is None or fast.fn is not fn:
            fast = self._fast[key] = Buffered(fn, n_in, n_out)
        return fast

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
        # One output point: its step cap is the whole stretch's.  Where the net force is a hair
        # of the forces (a load 1e-12 under a traction cap), rounding makes IDAS crawl.
        return self._integrator("last_stretch", [t], [dg], ca.vertcat(dg * self.ode / rate, dg / rate), 0.0, 1.0,
                                max_num_steps=LAST_STRETCH_STEPS)

    @cached_property
    def in_distance(self) -> ca.Function:
        """From rest to the target in sigma = sqrt(distance travelled / target)."""
        sigma, dist, t_scale, t = (ca.SX.sym(n) for n in ("sigma", "distance", "t_scale", "t"))
        i = self.ev.i_speed
        dt_dsigma = 2 * sigma * dist / (self.scale[i] * self.xt[i])  # s = sigma^2 * distance
        return self._integrator("in_distance", [t], [dist, t_scale],
                                ca.vertcat(self.ode * dt_dsigma, dt_dsigma / t_scale),
                                SIGMA0, list(np.linspace(SIGMA0, 1, GRID + 1)[1:]), t=sigma,
                                max_num_steps=IN_DISTANCE_STEPS)

    @cached_property
    def in_distance_traces(self) -> ca.Function:
        """The integration in distance and, at its output points, z solved again and
        the outputs (see consistent), as one Function: one call from Python."""
        nx, nz, n_p = len(self.dae.x), len(self.dae.z), len(self.dae.p)
        x0, z0, pp = ca.MX.sym("x0", nx + 1), ca.MX.sym("z0", nz), ca.MX.sym("p", n_p + nx + nz + 2)
        out = self.in_distance(x0=x0, z0=z0, p=pp)
        scale = pp[n_p:n_p + nx + nz]
        X = out["xf"][:nx, :] * ca.repmat(scale[:nx], 1, GRID)
        Z = out["zf"] * ca.repmat(scale[nx:], 1, GRID) if nz else ca.MX(0, GRID)
        Zc, Y, step = self.trace_map(GRID)(Z, X, pp[:n_p])
        return ca.Function("in_distance_traces", [x0, z0, pp], [X, out["xf"][nx, :], Zc, Y, step])

    @cached_property
    def consistent(self) -> ca.Function:
        """(z, x, p) -> (z solved again from z, outputs, Newton's last step relative to z).
        IDAS interpolates z to the output times, and near a corner (a limit letting go)
        the interpolant misses the algebraic equations by 1e-4: the figures come from z
        solved at x (``outputs`` repeats the steps where the last is not at rounding)."""
        # Two Newton steps, written out: from 1e-4 they reach rounding, at a fraction
        # of a rootfinder call's cost per sample.
        dae = self.dae
        zg, x, p = ca.SX.sym("z", len(dae.z)), ca.SX.sym("x", len(dae.x)), ca.SX.sym("p", len(dae.p))
        z, step = newton_steps(dae, x, zg, p, 2)
        return ca.Function("consistent", [zg, x, p], [z, self.ev.outputs_fn(x, z, p), step])

    @cached_property
    def figure_parts(self) -> FigureParts:
        """The pieces of ``figure_slopes``, written once: the compiled loop composes the same
        steps from its own Newton function (compiled/loop.py _slopes)."""
        dae, ev = self.dae, self.ev
        y = ev.output_exprs
        y = ca.vertcat(ca.fabs(y[2]), ca.fabs(y[3]), -y[4])
        dy = along_the_loop(dae, y, dae.xs)[:, ev.i_speed]
        return FigureParts(ca.Function("figures", [dae.xs, dae.zs, dae.ps], [y, dy]), ev.state(), ev.i_speed)

    @cached_property
    def figure_slopes(self) -> ca.Function:
        """(v, z guess, p) -> (figures, d(figures)/dv, z, residual) at rest but for the speed
        v: the figures |motor current|, |supply current| and -bus, z by FIGURE_NEWTON_STEPS
        Newton steps from the guess, d/dv with z following v through 0 = alg (the implicit
        function theorem), and the largest residual left, relative to z's Newton step.  Where
        nothing depends on the position, these are the run's figures as it passes v."""
        parts, dae = self.figure_parts, self.dae
        v, zg, p = ca.SX.sym("v"), ca.SX.sym("z", len(dae.z)), ca.SX.sym("p", len(dae.p))
        x = parts.state_at(v)
        z, step = newton_steps(dae, x, zg, p, FIGURE_NEWTON_STEPS)
        y_v, dy_v = parts.figures(x, z, p)
        return ca.Function("figure_slopes", [v, zg, p], [y_v, dy_v, z, step])

    def slopes_map(self, n: int) -> ca.Function:
        key = ("slopes", n)
        if key not in self._maps:  # p is shared by every column, not repeated
            self._maps[key] = self.figure_slopes.map("slopes", "serial", n, [2], [])
        return self._maps[key]

    def trace_map(self, n: int) -> ca.Function:
        if n not in self._maps:  # p is shared by every column, not repeated
            self._maps[n] = self.consistent.map("traces", "serial", n, [2], [])
        return self._maps[n]

    def outputs(self, X, Z, p) -> tuple[np.ndarray, np.ndarray]:
        """Z made consistent with X, and the outputs there, for every sample."""
        Z, Y, step = self.fast(self.trace_map(X.shape[1]))(Z, X, p)
        return self.converged(X, Z, Y, step, p)

    def converged(self, X, Z, Y, step, p) -> tuple[np.ndarray, np.ndarray]:
        """(Z, Y) with the samples whose last Newton step was not at rounding solved
        again, CONSISTENT_ROUNDS times at most: near a fold or a limit letting go two
        steps from IDAS's z can leave a sample far off (a lift's bus at -1.5e-5 V that
        four more steps take to 7.9 V), and a figure or the physical-state check would
        read it.  Where rounding bounds z coarser than 1e-12 the rounds run out: harmless."""
        for _ in range(CONSISTENT_ROUNDS):
            again = np.flatnonzero(~(step[0] < 1e-12))  # NaN too
            if not again.size:
                break
            Z[:, again], Y[:, again], step[:, again] = self.fast(self.trace_map(len(again)))(
                Z[:, again], X[:, again], p)
        return Z, Y


@dataclass
class Run:
    """One run's parameters, scales and findings: what its integrator calls share.

    Kept apart from the Simulator, so a Simulator can run again (or be shared)
    without one run's notes leaking into the next."""
    integrators: Integrators
    p: np.ndarray
    scale: np.ndarray | None = None
    notes: list[str] = field(default_factory=list)  # what a person should know (a brownout)
    start_rates: np.ndarray | None = None           # d(outputs)/dt at rest
    steps: int = 0                                  # IDAS steps taken so far
    calls: int = 0                                  # integrator calls made so far
    seconds: float = 0.0                            # wall time inside them: the machine's guard only
    out_of_work: bool = False

    @property
    def mech(self) -> Mechanism:
        return self.integrators.mech

    @property
    def ev(self) -> Evaluator:
        return self.integrators.ev

    def call(self, integrator, x, z, extra_x, extra_p, t_at, budgeted=True):
        """One integrator call in physical units; IDAS failing, or the run's work
        budget spent before the call (unless not ``budgeted``: the last stretch onto
        a target already passed), becomes Stopped.  The machine's time limit crossed
        raises MachineTimeLimit, budgeted or not."""
        if budgeted:
            self.check_budget(t_at)
        nx, scale = len(x), self.scale
        call = self.integrators.fast(integrator, 3, 2)  # x0, z0, p -> xf, zf (built before the clock)
        began = time.monotonic()
        try:
            X, Z = call(np.append(x / scale[:nx], extra_x), z / scale[nx:], np.concatenate([self.p, scale, extra_p]))
        except RuntimeError as e:
            raise self.why_stopped(x, z, t_at, e) from None
        finally:
            self.steps += int(call.stats().get("nsteps", 0))
            self.calls += 1
            self.seconds += time.monotonic() - began
            if self.seconds > MACHINE_SECONDS:
                raise MachineTimeLimit(self.seconds, MACHINE_SECONDS)
        Z = Z.reshape(len(z), -1)
        return X[:nx] * scale[:nx, None], X[nx:], Z * scale[nx:, None]

    def check_budget(self, t_at):
        """The work budget: counted in steps and calls, never in time (see MACHINE_SECONDS)."""
        if self.steps > MAX_STEPS or self.calls >= MAX_CALLS:
            self.out_of_work = True
            spent = f"{MAX_STEPS:,} integrator steps" if self.steps > MAX_STEPS else f"{MAX_CALLS:,} integrator calls"
            raise OutOfWork(f"the work budget ({spent}) ran out there")

    def why_stopped(self, x, z, t, error: RuntimeError) -> Stopped:
        """The usual cause first: a little faster, the algebraic loop has no solution."""
        found = re.search(r"IDA_[A-Z_]+", str(error))
        code = found.group(0) if found else "an error"
        ev, p = self.ev, self.p
        ahead, v, free = x.copy(), x[ev.i_speed], float(ev.free_fn(p))
        for step in (1e-4, 1e-3):  # of the free speed: just ahead, where IDAS is stuck
            ahead[ev.i_speed] = v + step * free
            try:
                ev.at(ahead, p, guess=z, same_branch=True)
            except NoOperatingPoint as e:
                return Stopped(f"{e} once the speed passes about {show(self.mech, v, 'speed')}, "
                               f"{t:.6g} s from the start", collapse=True)
        return Stopped(f"the integrator could not continue after t = {t:.6g} s ({code}); "
                       "the model changes too sharply there", code=code)

    def outputs(self, X, Z):
        return self.integrators.outputs(X, Z, self.p)
