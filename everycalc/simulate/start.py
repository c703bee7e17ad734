"""The start of a run: the operating point at rest, in one CasADi call, and the
time scales that size the first window."""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..mechanism import Target
from .evaluate import Evaluator, NoOperatingPoint, no_operating_point
from .fast_call import Buffered
from .rounding import rounding_noise

BROWNOUT_AT_REST = ("at rest the battery cannot feed the motors at their current limit through its "
                    "resistance: the run starts in brownout, at full duty below the limit, with the bus "
                    "at {bus:.4g} V (under half the battery's EMF)")


@dataclass
class Start:
    """The state at rest: z, the outputs there and at half the free speed, the free
    speed, d(outputs)/dt and d(x)/dt at rest, and a brownout note if it starts in one."""
    z: np.ndarray
    outputs: dict[str, float]
    half: dict[str, float]
    free: float
    rates: np.ndarray
    ode: np.ndarray
    resolution: np.ndarray  # how finely rounding lets each z be solved: see Prober._function
    accel_rounding: float   # the acceleration's own rounding error at rest (rounding.py)
    note: str | None


class Prober:
    """p -> the Start of a run, in one call to one CasADi Function."""

    def __init__(self, ev: Evaluator, rounding: bool = True, lead: Prober | None = None):
        """``rounding`` False: no resolution of z nor rounding of the acceleration (zeros),
        for a run that takes them from another Prober of the same DAE (simulate/several.py:
        z's resolution is the DAE's, not a target's), saving their build.  ``lead``: that
        Prober, called first at the same p (another view of the same mechanism, its rest the
        same state): z at rest is then its (the same solves of the same DAE from the same
        guesses: the same numbers), not solved again."""
        self.ev, self.rounding = ev, rounding
        same_rest = lead is not None and lead.ev.dae is ev.dae and np.array_equal(lead.ev.state(), ev.state()) and (
            lead.ev.guess is ev.guess and lead.ev.continuations is ev.continuations)
        self.lead = lead if same_rest else None
        self.last = None        # (p, continuation, its start, z, z at its start) of the last call: a follower's
        self.function = self._function()
        self.fast = Buffered(self.function)
        self._following = Buffered(self._function(given=True)) if self.lead is not None else None
        self._direct = None     # the probe straight from the guess with the resistances in (_function)
        nx, nz, no = len(ev.dae.x), len(ev.dae.z), len(ev.OUTPUTS)
        ends = np.cumsum([0, nz, no, no, 1, no, nx, nz, 1, 1, nz])
        self._parts = list(zip(ends[:-1], ends[1:]))  # where each piece sits in the probe's output
        names, limit = ev.dae.p_names, ev.mech.controller.current_limit
        self.i_limit = names.index(limit) if limit in names else None
        self.i_emf = names.index(ev.mech.supply.emf)

    def _function(self, direct: bool = False, given: bool = False) -> ca.Function:
        """p -> [z at rest; outputs at rest; outputs at half free speed; free speed; rates at rest;
        ode at rest; resolution of z; rounding of the acceleration; motor current at the
        continuation's start; z there].  ``given``: (p, start, z at rest, z at the continuation's
        start) -> the same, z taken as given (a lead's: see __init__).

        One call instead of six: each CasADi call from Python costs tens of
        microseconds, as much as the evaluation itself.  z at rest is continued
        through the points of Evaluator.continuation_points (the same path as Evaluator.z_continued;
        a point equal to the one before it, as for the first continuation, is solved again
        from its own solution: the rootfinder stops at once).  The half-speed
        point only sizes the first window, so its solve may fail without harm.

        ``direct``: z at rest solved straight from the guess with the resistances in, the
        last resort where both continuations fail (Evaluator.z_continued's, which see).

        The resolution of z: rounding leaves each residual nonzero by its rounding
        error (rounding.py), so z can be solved no finer than |g_z^-1| times that.
        A tolerance on z below it (a 1 g body's traction force, 1e-2 N, balanced
        against a drive's 2600 N*m and so resolved to 1e-10 N) fails IDAS's
        consistency test at the start, whose Newton steps must fall well inside the
        tolerance.
        """
        ev, dae = self.ev, self.ev.dae
        p, start = ca.MX.sym("p", len(dae.p)), ca.MX.sym("continue_from", len(dae.p))
        free = ev.free_fn(p)
        rest = ca.DM(ev.state())
        half = ev.state_expr(0.5 * free, p)   # the others gripping, where clamps join bodies
        if given:
            z, z_start = ca.MX.sym("z", len(dae.z)), ca.MX.sym("z_start", len(dae.z))
        else:
            z_start = ev.direct_start(rest, p) if direct else ca.mtimes(ca.DM(ev.guess), p)  # evaluate.starting_guess
            for point in () if direct else ev.continuation_points(start):  # as Evaluator.z_continued
                z_start = ev.z_solver()(z_start, rest, p * point)
            z = ev.z_solver()(z_start, rest, p)
        inputs = [p, start] + ([z, z_start] if given else [])
        z_half = ev.z_solver(strict=False)(z, half, p)
        ode = ca.Function("ode", [dae.xs, dae.zs, dae.ps], [dae.odes])
        rates = ca.Function("rates", [dae.xs, dae.zs, dae.ps], [ev.output_rates])
        args = [dae.xs, dae.zs, dae.ps]
        eps = np.finfo(float).eps
        if not self.rounding:
            return ca.Function("probe", inputs, [ca.vertcat(
                z, ev.outputs_fn(rest, z, p), ev.outputs_fn(half, z_half, p), free, rates(rest, z, p),
                ode(rest, z, p), ca.DM.zeros(len(dae.z)), 0, ev.outputs_fn(rest, z_start, p * start)[2], z_start)])
        noise = rounding_noise(ca.Function("alg", args, [dae.algs]))(*args) * eps
        # The acceleration's rounding: its ode's own, and through z (z off by its resolution).
        accel = dae.odes[ev.i_speed]
        accel_noise = (rounding_noise(ca.Function("accel", args, [accel]))(*args) * eps
                       + (ca.mtimes(ca.fabs(ca.jacobian(accel, dae.zs)), ca.mtimes(
                           ca.fabs(ca.inv(ca.jacobian(dae.algs, dae.zs))), noise)) if dae.z else 0))
        resolution = ca.Function("resolution", args, [ca.mtimes(ca.fabs(ca.inv(ca.jacobian(dae.algs, dae.zs))), noise)
                                                      if dae.z else ca.SX(0, 1)])
        return ca.Function("probe", inputs, [ca.vertcat(z, ev.outputs_fn(rest, z, p),
                                                            ev.outputs_fn(half, z_half, p), free,
                                                            rates(rest, z, p), ode(rest, z, p), resolution(rest, z, p),
                                                            ca.Function("accel_rounding", args, [accel_noise])(rest, z, p),
                                                            ev.outputs_fn(rest, z_start, p * start)[2], z_start)])

    def __call__(self, p) -> Start:
        flat, n = self._followed(p) if self.lead is not None else (None, None)
        if flat is None:
            flat, n = self._solved(p)
        z, at_rest, half, free, rates, ode, resolution, rounding, current, _ = (flat[a:b] for a, b in self._parts)
        outputs = self.ev.OUTPUTS
        at_rest, half = dict(zip(outputs, at_rest.tolist())), dict(zip(outputs, half.tolist()))
        note = (BROWNOUT_AT_REST.format(bus=at_rest["bus_voltage"])
                if self._browned_out(p, n, at_rest, current[0]) else None)
        return Start(z, at_rest, half, float(free[0]), rates, ode, resolution, float(rounding[0]), note)

    def _solved(self, p):
        """The probe's output at p with z solved (continued from each start in turn, the direct
        solve last), and which continuation gave it."""
        nz = len(self.ev.dae.z)
        starts = self.ev.continuations
        for n, start in enumerate(starts + [None]):  # as Evaluator.z_continued; None: the direct solve
            fast = self.fast
            if start is None:
                if self._direct is None:   # built where it is needed only
                    self._direct = Buffered(self._function(direct=True))
                fast, start = self._direct, np.ones(len(p))
            try:
                flat = fast(p, start)[0].ravel()  # numpy in place: fast_call.py
            except RuntimeError:
                continue
            # Newton's steps can run off to infinity without failing (a singular Jacobian where
            # a limit and a traction cap both sit saturated at z = 0): the next continuation.
            # The direct solve may land on the battery shorted instead (Evaluator._physical).
            if np.all(np.isfinite(flat[:nz])) and (fast is self.fast or self._physical(flat)):
                self.last = (np.array(p, dtype=float), n, start, flat[:nz], flat[self._parts[-1][0]:])
                return flat, n
        raise no_operating_point(self.ev.mech, p)

    def _followed(self, p):
        """The probe's output at p from the lead's z, where its last call was at p and this view
        accepts that z as its own solve would (_solved's tests); else (None, None)."""
        last = self.lead.last
        if last is None or not np.array_equal(last[0], p):
            return None, None
        _, n, start, z, z_start = last
        try:
            flat = self._following(p, start, z, z_start)[0].ravel()
        except RuntimeError:
            return None, None
        direct = n == len(self.ev.continuations)
        return (flat, n) if np.all(np.isfinite(flat[:len(z)])) and (not direct or self._physical(flat)) else (None, None)

    def _physical(self, flat) -> bool:
        """The direct solve's outputs at rest finite and its bus above 0 V (Evaluator._physical)."""
        a, b = self._parts[1]
        outputs = flat[a:b]
        return bool(np.all(np.isfinite(outputs)) and outputs[self.ev.OUTPUTS.index("bus_voltage")] > 0)

    def _browned_out(self, p, continuation, start, current_without_resistance) -> bool:
        """At rest the bus is below half the EMF, past the battery's maximum-power
        point, because the limited state does not exist: the limit holds at zero
        resistance but not at the battery's (however Newton got there: from zero
        resistance straight to the full-duty state, or by the second continuation).
        Below the limit above E/2 is plain sag, the limit out of reach."""
        if self.i_limit is None:
            return False
        limit, emf = p[self.i_limit], p[self.i_emf]
        held_without_resistance = abs(current_without_resistance) >= limit * (1 - 1e-6)
        held = abs(start["motor_current"]) >= limit * (1 - 1e-6) * (1 - 1e-4)
        lost = continuation > 0 or (held_without_resistance and not held)
        return lost and start["bus_voltage"] < emf / 2


def first_horizon(target: Target, free, accel0, accel_half) -> tuple[float, float, float]:
    """A window that most often just covers the target, the time scale, and an
    estimate of the running speed.

    The accelerations at rest and at half the free speed give a straight-line
    estimate of the running speed and the time constant (exact for the seed's
    model with a constant load); later windows correct a poor guess.
    """
    slope = (accel0 - accel_half) / (0.5 * free)
    v_run = accel0 / slope if np.isfinite(slope) and slope > 0 and accel0 / slope < 10 * free else free
    tau = v_run / accel0
    if target.kind == "position":
        return 1.1 * (target.value / v_run + tau), tau, v_run
    if target.value < v_run:
        return -1.1 * tau * np.log1p(-target.value / v_run), tau, v_run
    return 5 * tau, tau, v_run
