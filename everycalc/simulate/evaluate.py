"""Point evaluation of a mechanism's DAE: solve the algebraic loop, read outputs.

Shared by the steady-state and transient studies.  The algebraic unknowns are
found with CasADi's Newton rootfinder.  With battery resistance and a current
limit the loop can have two solutions at rest (the limit holding the current
with the bus near the battery voltage, or full duty with the bus collapsed), so
the operating point at rest is found by continuation from zero resistance: the
solution a real system reaches as the current builds up.
"""
from __future__ import annotations

import contextlib
import functools
import sys
from functools import cached_property

import casadi as ca
import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism
from .algebra import along_the_loop
from .two_bodies import clamps_between_bodies, grip_function, held_slip

# Residuals are torques, forces and currents of any size (a 14000:1 gearbox stalls at
# 1e5 N*m), so convergence is on the step, with the residual test as a backstop.
ROOT_OPTS = {"abstol": 1e-9, "abstolStep": 1e-12, "max_iter": 100}
# The second continuation's current limit, as a multiple of the file's: 1000x the limit is
# more than any motor draws (a limit of 1 A or more), yet small enough that the clamp's
# arithmetic keeps its precision.  The FMU's C reads it from here (fmu/codegen.py).
NO_LIMIT_FACTOR = 1e3
NO_OPERATING_POINT = ("the bus voltage collapses: the battery cannot deliver, through its resistance, "
                      "the power the motors draw")
# With no battery resistance the bus cannot collapse: Newton's method failed for another reason
# (figures so extreme that the loop's terms, 1e7 and more, drown its tolerance).
NO_SOLUTION_FOUND = ("the algebraic loop has no solution Newton's method can find there (with no battery "
                     "resistance this is not a bus collapse: the model's figures are too extreme to solve)")


def no_operating_point(mech: Mechanism, p) -> "NoOperatingPoint":
    """The failure to find z, said as what it is: a bus collapse only with battery resistance."""
    names = mech.dae.p_names
    resistance = max((p[names.index(s.resistance)] for s in mech.roles.supplies if s.resistance in names),
                     default=0.0)
    return NoOperatingPoint(NO_OPERATING_POINT if resistance > 0 else NO_SOLUTION_FOUND)


class _Discard:
    def write(self, text):
        return len(text)

    def flush(self):
        pass


def quiet(study):
    """Run ``study`` with CasADi's diagnostics discarded.  CasADi reports every failed
    Newton or IDAS call on Python's sys.stderr ("The linesearch algorithm failed ...",
    the inputs of the call), dozens a run; every such failure is handled here (a
    branch left, a window shortened, a reason given), so to a user they are noise.
    Python's stderr is restored before anything is raised past the study."""
    @functools.wraps(study)
    def quieted(*args, **kwargs):
        with contextlib.redirect_stderr(_Discard()):
            return study(*args, **kwargs)
    return quieted


class NoOperatingPoint(EveryCalcError):
    """The algebraic loop has no solution at this state: the bus voltage collapses
    (the battery cannot deliver, through its resistance, the power asked of it)."""


def continuation_starts(mech: Mechanism) -> list[np.ndarray]:
    """The starting points of the continuation that finds z at rest, as multiples of p:
    zero battery resistance (the branch a current limit holds), then, with a limit, the
    limits NO_LIMIT_FACTOR times the file's (the full-duty branch, a brownout)."""
    names = mech.dae.p_names
    resistances = {s.resistance for s in mech.roles.supplies}
    limits = {c.current_limit for c in mech.roles.controllers if c.current_limit in names}
    starts = [np.array([0.0 if n in resistances else 1.0 for n in names])]
    if limits:
        starts.append(np.array([NO_LIMIT_FACTOR if n in limits else 1.0 for n in names]))
    return starts


def starting_guess(mech: Mechanism) -> np.ndarray:
    """z where every continuation starts, as a matrix S with z = S @ p: zero, except each bus
    voltage that flattening kept as an unknown (two separate circuits leave each controller's
    v_bus so), which starts at its battery's EMF.  That is the bus at zero resistance, where
    the continuation starts; at 0 V instead, the controller's supply current v_out*i_out/v_bus
    divides by zero and Newton fails at its first step.  Every engine starts from here: the
    Python continuation, the start's probe (start.py) and the FMU's C (fmu/codegen.py writes
    these pairs into config.h)."""
    dae = mech.dae
    z_names, p_names = dae.z_names, dae.p_names
    guess = np.zeros((len(z_names), len(p_names)))
    for supply in mech.roles.supplies:
        buses = [supply.bus] + [c.bus for c in mech.roles.controllers if c.supply == supply.component]
        for name in buses:
            bus = dae.expr(name)
            if bus.is_symbolic() and bus.name() in z_names:
                guess[z_names.index(bus.name()), p_names.index(supply.emf)] = 1.0
    return guess


def direct_start(dae, guess: np.ndarray) -> ca.Function:
    """(x, p) -> z where the last resort of Evaluator.z_continued starts, Newton straight at
    full resistance: the continuations' guess (starting_guess: no current, each bus at its
    EMF), and each switchable controller's terminal voltage ([brownout]: components/modes.py
    keeps it among z) what its mode applies there: enabled at full duty the bus there, its
    battery's EMF; disabled none.  At 0 V enabled, the supply current v_out*i_out/v_bus,
    quadratic in v_out at rest, has no slope, so Newton's first step overshoots it by the whole
    stall current and CasADi's line search, weighing that against volts, crawls at steps of
    1/128 past its 100 iterations (eight CIMs at rest on 0.01 ohm said "the bus voltage
    collapses" where the bus sits at 6.6 V).  The continuations keep starting at 0 V, as the
    FMU's C does (its undamped Newton cycles on a slip clamp's law at rest from the EMF)."""
    z0 = ca.mtimes(ca.DM(guess), dae.ps)
    z = [z0[k] for k in range(len(dae.z_names))]
    for name in dae.p_names:
        controller = name.removesuffix(".enabled")
        if controller != name and f"{controller}.v_out" in dae.z_names:
            bus = ca.substitute(dae.expr(f"{controller}.v_bus"), dae.zs, z0)
            z[dae.z_names.index(f"{controller}.v_out")] = dae.expr(name) * bus
    return ca.Function("direct_start", [dae.xs, dae.ps], [ca.vertcat(*z) if z else ca.SX(0, 1)])


# slip: of a traction clamp, relative to the free speed at the gearbox output
OUTPUTS = ("accel", "effort", "motor_current", "supply_current", "bus_voltage", "slip")
# The three figures a run reports the extremes of, in this order everywhere (the peak
# searches in Python and C), and their rows: every path reads them from here, none by number.
FIGURES = ("motor_current", "supply_current", "bus_voltage")
MOTOR, SUPPLY, BUS = (OUTPUTS.index(k) for k in FIGURES)
FIGURE_ROWS = slice(MOTOR, BUS + 1)
assert (SUPPLY, BUS) == (MOTOR + 1, MOTOR + 2)  # contiguous: FIGURE_ROWS is the three


class Evaluator:
    """Numbers from a mechanism's DAE at a given state and parameter vector."""

    OUTPUTS = OUTPUTS  # the module's, as the class has always named them

    def __init__(self, mech: Mechanism):
        self.mech = mech
        self.dae = dae = mech.dae
        self.i_pos = dae.x_names.index(mech.position)
        self.i_speed = dae.x_names.index(mech.speed)
        self.continuations = continuation_starts(mech)
        # Bodies joined by friction clamps (two_bodies.py): at a speed, the others grip.
        self.between = clamps_between_bodies(mech)
        self.gripping = grip_function(dae, self.i_pos, self.i_speed, self.between)
        self.guess = starting_guess(mech)

    @cached_property
    def direct_start(self) -> ca.Function:
        """(x, p) -> z where the last resort of z_continued starts (direct_start)."""
        return direct_start(self.dae, self.guess)

    @cached_property
    def free_fn(self) -> ca.Function:
        """p -> free speed (seed eq 23)."""
        return ca.Function("free", [self.dae.ps], [self.mech.free_speed_expr])

    @cached_property
    def output_exprs(self) -> ca.SX:
        dae, m = self.dae, self.mech
        # Slip relative to the free speed at the clamp, so one threshold serves every mechanism.
        # Between two bodies, the slip the clamp's law holds at zero (two_bodies.held_slip): a
        # slip speed is zero at rest whether or not the wheel breaks loose there.
        body = m.body
        slip = (((held_slip(dae, body.clamp) if body.clamp in self.between else
                  dae.expr(f"{body.clamp}.flange_a.w") - dae.expr(f"{body.clamp}.flange_b.w"))
                 / body.clamp_speed) if m.traction else ca.SX(0))
        return ca.vertcat(dae.ode[self.i_speed], -dae.expr(m.effort), dae.expr(m.motor_current),
                          dae.expr(m.supply_current), dae.expr(m.bus_voltage), slip)

    @cached_property
    def output_rates(self) -> ca.SX:
        """d(outputs)/dt along the DAE: z follows x through 0 = alg, so
        dz/dt = -(dg/dz)^-1 (dg/dx) f (the implicit function theorem)."""
        return along_the_loop(self.dae, self.output_exprs, self.dae.xs, self.dae.odes)

    @cached_property
    def output_rates_fn(self) -> ca.Function:
        """(x, z, p) -> d(outputs)/dt (output_rates): how each figure leaves a sample."""
        return ca.Function("output_rates", [self.dae.xs, self.dae.zs, self.dae.ps], [self.output_rates])

    @cached_property
    def outputs_fn(self) -> ca.Function:
        """(x, z, p) -> the OUTPUTS, stacked."""
        return ca.Function("outputs", [self.dae.xs, self.dae.zs, self.dae.ps], [self.output_exprs])

    @cached_property
    def ode_fn(self) -> ca.Function:
        """(x, z, p) -> der(x)."""
        return ca.Function("ode", [self.dae.xs, self.dae.zs, self.dae.ps], [self.dae.odes])

    def z_solver(self, strict: bool = True) -> ca.Function:
        """(z_guess, x, p) -> z; a lenient one returns its last iterate instead of raising."""
        return self._z_solvers[strict]

    @cached_property
    def _z_solvers(self) -> dict[bool, ca.Function]:
        dae = self.dae
        x, p = ca.SX.sym("x", len(dae.x)), ca.SX.sym("p", len(dae.p))
        zg, xm, pm = ca.MX.sym("z0", len(dae.z)), ca.MX.sym("x", len(dae.x)), ca.MX.sym("p", len(dae.p))
        if not dae.z:
            none = ca.Function("z_of_x", [zg, xm, pm], [ca.MX(0, 1)])
            return {True: none, False: none}
        g = ca.substitute(dae.algs, ca.vertcat(dae.xs, dae.ps), ca.vertcat(x, p))
        out = {}
        for strict in (True, False):
            rf = ca.rootfinder("z_of_x", "newton", {"x": dae.zs, "p": ca.vertcat(x, p), "g": g},
                               ROOT_OPTS | {"error_on_fail": strict})
            out[strict] = ca.Function("z_of_x", [zg, xm, pm], [rf(zg, ca.vertcat(xm, pm))])
        return out

    def state(self, position: float = 0.0, speed: float = 0.0, p: np.ndarray | None = None) -> np.ndarray:
        """The target body at ``position`` and ``speed``, the rest at their start values; with
        bodies joined by clamps, those the clamps tie to it gripping (at parameters ``p``, the
        file's by default; at rest every body is at rest whatever p)."""
        if self.gripping is not None and speed != 0.0:
            return np.array(self.gripping(position, speed, self.dae.p_values if p is None else p)).ravel()
        x = np.array(self.dae.x0, dtype=float)
        x[self.i_pos], x[self.i_speed] = position, speed
        return x

    def state_expr(self, speed, p):
        """``state(0, speed, p)`` for a symbolic speed and p (start.py's probe)."""
        if self.gripping is not None:
            return self.gripping(0.0, speed, p)
        return ca.DM(self.state()) + speed * ca.DM([float(i == self.i_speed) for i in range(len(self.dae.x))])

    def z_at_rest(self, p: np.ndarray) -> np.ndarray:
        """The operating point at rest, continued from zero battery resistance or,
        if the battery cannot feed the limited motors, from full duty (a brownout):
        continuation_starts."""
        return self.z_continued(self.state(), p)

    def continuation_points(self, start):
        """The multiples of p a continuation from ``start`` (one of ``continuations``) solves z
        at, in turn, before p itself: its start with no battery resistance, then its start."""
        return start * self.continuations[0], start

    def z_continued(self, x: np.ndarray, p: np.ndarray, skip: int = 0) -> np.ndarray:
        """z at x, by the first continuation (after ``skip``) that converges.

        Each goes from its start to p through the start with zero battery
        resistance: there the bus is the battery's EMF and the loop is all but
        linear, so Newton converges from z = 0 (each bus at its EMF: starting_guess) even at speed, where it may not
        with the resistance in (a brownout found mid-run).

        Where both fail, the last resort (not with ``skip``: a search for another branch) is
        Newton straight at full resistance from ``direct_start`` (no current, each bus at its
        EMF, each enabled terminal voltage at the bus).  A [brownout]'s controllers keep their
        terminal voltages among z, and the continuation at zero resistance crawled from 0 V
        (direct_start says why), or from its state, whose current through the battery's
        resistance would put the bus far below zero (1048 A of eight CIMs through 0.03 ohm from
        12 V), Newton's damped steps were drawn to the bus's zero, where the supply current
        v_out*i_out/v_bus is 0/0, and ran out of their 100: "the bus collapses" where it sits
        at 3.3 V.  From the direct start the loop at rest, linear but for that quotient, is
        solved in two steps.  Last, so it changes no branch the continuations find (start.py's
        probe, likewise), and taken only where it is physical (``_physical``)."""
        for start in self.continuations[skip:] + ([None] if not skip else []):
            try:
                z, before = (self.guess @ p if start is not None else
                             np.array(self.direct_start(x, p)).ravel()), None
                for point in self.continuation_points(start) if start is not None else ():
                    if before is None or np.any(point != before):  # a point solved already is not solved again
                        z = self.z_solver()(z, x, p * point)
                    before = point
                z = np.array(self.z_solver()(z, x, p)).ravel()
            except RuntimeError:
                continue
            if np.all(np.isfinite(z)) and (start is not None or self._physical(x, z, p)):
                return z   # Newton can run off to infinity without failing (start.py)
        raise no_operating_point(self.mech, p)

    def _physical(self, x, z, p) -> bool:
        """Whether z, solved straight at full resistance, is a physical operating point: its
        figures finite and the bus above 0 V.  The loop has a spurious root there, the battery
        shorted (the bus 0 V, i = -E/R: the supply current v_out*i_out/v_bus 0/0), which no
        continuation from zero resistance reaches (its bus is the EMF) but a start at full
        resistance may."""
        out = np.array(self.outputs_fn(x, z, p)).ravel()
        return bool(np.all(np.isfinite(out)) and out[self.OUTPUTS.index("bus_voltage")] > 0)

    def at(self, x: np.ndarray, p: np.ndarray, z: np.ndarray | None = None,
           guess: np.ndarray | None = None, same_branch: bool = False) -> dict[str, float]:
        """The study outputs at state x (solving z from ``guess`` unless z is given).

        If the guess's branch has ended before x, another branch is sought, unless
        ``same_branch`` (then NoOperatingPoint: the caller asks whether it ends).
        """
        if z is None:
            try:
                z = np.array(self.z_solver()(self.guess @ p if guess is None else guess, x, p)).ravel()
                if not np.all(np.isfinite(z)):  # run off to infinity without failing (start.py)
                    raise RuntimeError("Newton's steps did not stay finite")
            except RuntimeError:
                if same_branch:
                    raise no_operating_point(self.mech, p) from None
                z = self.z_continued(x, p)
        vals = np.array(self.outputs_fn(x, z, p)).ravel()
        return dict(zip(self.OUTPUTS, vals.tolist())) | {"z": z}
