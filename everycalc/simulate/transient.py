"""Transient from rest, and the time the mechanism reaches its target.

An ordinary run (the drive starts, the speed rises all the way to the target,
nothing folds) goes through the compiled loop of compiled/loop.py: Dormand-Prince 5(4)
in C around the generated DAE, one call.  Every other run, and every run where no
C compiler is at hand, goes to IDAS, two ways, both ending exactly on the target:
- when the dynamics do not depend on the position (drivetrains, lifts,
  flywheels), speed rises monotonically, so one integration runs with the
  distance itself as independent variable, sigma = sqrt(s / target);
- otherwise (arms, springs, speed targets) time windows on a fixed output grid
  (windows.py), and once a grid interval brackets the target, one more
  integration over that interval with the target quantity as independent
  variable (crossings.py).

The pieces: integrators.py (the scaled IDAS integrators, one run's calls),
start.py (the state at rest), windows.py and marching.py (time windows, marches
through folds), crossings.py (the target), peaks.py (figures between samples).
A target never reached, a bus that collapses, or an integrator that cannot go
on is a result with its reason, never an exception.
"""
from __future__ import annotations

import math
import casadi as ca
import numpy as np

from ..mechanism import Mechanism
from ..mechanism.slip import slip_intervals
from . import back_driven
from .brownouts import acted, acted_note, note as brownout_note, run_off_time, under, under_in_stretches
from .compiled import loop as native
from .compiled.hybrid_run import hybrid_transient
from .dense import dense_traces
from .evaluate import BUS, FIGURE_ROWS, MOTOR, SUPPLY, Evaluator, NoOperatingPoint, quiet
from .extremes.peaks import extremes_in_speed, refine_extremes, refine_stretches
from .idas.events import hybrid
from .idas.integrators import GRID, SIGMA0, Integrators, Run, Stopped, show
from .idas.windows import windows
from .run_checks import (BLURRED, SENSITIVE, UNRESOLVED, _blurred, _conditioning,  # noqa: F401 (batch reads them here)
                         _first_order_time, _unphysical)
from .interrupts import checked
from .start import Prober, first_horizon
from .steady_state import running_speed
from .transient_result import Transient  # noqa: F401 (the run's result; importers read it here)
from .two_bodies import wheel_speed_function

Z_RESOLUTION = 1e3      # z scaled so that its absolute tolerance is this times its resolution
                        # (Prober._function): IDAS's consistency test at each start stops at 0.0033
                        # of the tolerance, so it then asks no more of z than rounding allows
CREEP = 1e-7           # a running speed under this fraction of the free speed: the load is that close to
                        # stall, and the motion creeps (see Simulator._creeps)
HAIR = 1e4              # a net acceleration at rest within this many times its rounding: see HAIR_NOTE
HAIR_NOTE = ("at rest the drive exceeds the load by only {margin:.3g} times the rounding error of the forces: "
             "the start of the motion, and every figure after it, hang on the last digits of the model's figures")
# Under one rounding error (margin < 1) even the sign of the net force at rest is rounding's: a drive
# and a load equal in exact arithmetic (a 1 N*m traction cap against a 1 N*m load) came out 1.5e-14
# rad/s^2 apart and were integrated for 9e6 s of creep, up to 300,000 IDAS steps; a result, not a motion.
UNDETERMINED = ("whether the mechanism starts is not determined: at rest the drive exceeds the load by only "
                "{margin:.3g} times the rounding error of the forces, so they are equal to the last digits of the "
                "model's figures and the sign of the net force is rounding's; not integrated")


def _rises_throughout(v: np.ndarray, floor: float) -> bool:
    """Whether the target's variable never falls on the way, but for the steps' own error, or by
    less than its ``floor`` (the compiled loop's: the least size its absolute tolerance is taken
    of), which the loop does not resolve: a drivetrain at rest with its outputs off wanders by
    1e-65 m about 0, the holding law's decay stepped past its stability (and well within that
    tolerance), and was not taken for a target passed and left."""
    return bool(np.all(np.diff(v) >= -max(1e-9 * float(np.max(np.abs(v))), floor, 1e-300)))


class Simulator:
    """IDAS integrators for one mechanism, built on first use and reused across runs."""

    def __init__(self, mech: Mechanism, rtol: float = 1e-8, compiled: bool | str | None = None):
        """``compiled``: run ordinary solves through the compiled loop (compiled/loop.py), built
        with gcc on first use and cached on disk; None: unless EVERYCALC_NATIVE=0; "cached":
        as None, but only with a library already in the cache (nothing is compiled; without
        one, IDAS).  Either way IDAS takes every run the compiled loop cannot vouch for.  A
        non-default ``rtol`` under the compiled loop's own (1e-10) asks for IDAS (tight references)."""
        self.mech, self.ev = mech, Evaluator(mech)
        self._build = compiled != "cached"
        self._compiled = (native.enabled() if compiled in (None, "cached") else bool(compiled)) and rtol >= native.RTOL
        self._native_runs = None
        # The compiled loop's studies' library at once (its sensitivities: derivatives.py), not the
        # run's first and the studies' after it, which compiled the run's code twice.
        self.studies_library = False
        self.compiled_last = False   # whether the last run was the compiled loop's (derivatives.py)
        dae = self.dae = mech.dae
        self.integrators = Integrators(mech, self.ev, rtol)
        self.in_distance = mech.target.kind == "position" and not ca.depends_on(
            ca.vertcat(dae.odes, dae.algs), dae.x[self.ev.i_pos])
        self.probe = Prober(self.ev)
        self.wheel = wheel_speed_function(mech)   # None but where the wheel is a body of its own
        # A run in time whose speed rises throughout visits each speed once: where the currents
        # and the bus depend on no state but the speed (an arm's gravity acts on its
        # acceleration alone), their peaks too are searched in speed, not refined in time.
        others = [x for i, x in enumerate(dae.x) if i != self.ev.i_speed]
        self.currents_of_speed = not others or not ca.depends_on(
            ca.vertcat(dae.algs, self.ev.output_exprs[FIGURE_ROWS]), ca.vertcat(*others))
        # Then every figure is a function of the speed alone (see peaks.extremes_in_speed): not
        # where another body's speed moves them (rotors behind a slipping clamp: two_bodies.py).
        self.figures_in_speed = self.in_distance and self.currents_of_speed and not ca.depends_on(
            self.ev.output_exprs, dae.x[self.ev.i_pos])

    @checked   # Ctrl-C that CasADi swallowed: no figure returned (interrupts.py)
    @quiet
    def run(self, p: np.ndarray | None = None, check: bool = True) -> Transient:
        """From rest to the target at parameters p (``dae.parameters(...)``; the file's by default).

        A vector given whole gets the file's range checks unless ``check`` is False: a
        study that differentiates numerically steps just outside them (a resistance
        of -1e-6 ohm, 2.0001 motors) on purpose."""
        out = self._run(p, check)   # an arm on the seed's gearbox stopping short: by the lossy one
        if back_driven.stops_short(self, out):
            again = back_driven.rerun(self, p, check)
            return out if again is None else again
        return out

    def _run(self, p, check) -> Transient:
        mech, ev, target = self.mech, self.ev, self.mech.target
        self.compiled_last = False
        run = Run(self.integrators, self.dae.parameters() if p is None else
                  self.dae.checked(p) if check else np.asarray(p, dtype=float))
        x = ev.state()
        try:
            start = self.probe(run.p)
        except NoOperatingPoint as e:
            return self._result(run, [np.zeros(1)], [x[:, None]], [np.zeros((len(self.dae.z), 1))], None,
                                f"{e} at rest")
        z, free = start.z, start.free
        run.start_rates = start.rates
        if start.note:
            run.notes.append(start.note)
        ts, xs, zs = [np.zeros(1)], [x[:, None]], [z[:, None]]
        if start.outputs["accel"] <= 0:
            return self._result(run, ts, xs, zs, None, (
                f"the mechanism cannot start: at rest the drive gives "
                f"{show(mech, start.outputs['effort'], 'force')}, not more than the load"))
        if start.outputs["accel"] < start.accel_rounding:
            return self._result(run, ts, xs, zs, None,
                                UNDETERMINED.format(margin=start.outputs["accel"] / start.accel_rounding))
        blurred = _blurred(self.dae, start)
        if blurred is not None:
            worst, name = blurred
            what = (f"rounding lets {name} be solved only to about {worst:.2g} of its size (its equation balances "
                    "terms that many times larger: a drive far stronger than a traction cap)")
            if worst > UNRESOLVED:
                return self._result(run, ts, xs, zs, None, f"{what}; the motion cannot be followed at that")
            run.notes.append(f"{what}: the figures carry about that much error")
        if blurred is None and start.outputs["accel"] < HAIR * start.accel_rounding:  # else said already
            run.notes.append(HAIR_NOTE.format(margin=start.outputs["accel"] / start.accel_rounding))
        run.scale, horizon, t_char, v_run = self.scales(start)
        if self.in_distance and v_run < 100 * CREEP * free:  # a straight-line estimate: check it
            creeping = self._creeps(run, start)
            if creeping:
                return self._result(run, ts, xs, zs, None, creeping)
        if mech.automata and self._compiled and not run.notes:  # modes switched at events: the compiled
            done = hybrid_transient(self, run, x, start, t_char)  # loop's (compiled/hybrid_run.py), else IDAS's
            k = ev.i_pos if target.kind == "position" else ev.i_speed   # the target's state
            if done is not None and not _rises_throughout(done["states"][k], native.FLOOR * run.scale[k]):
                # the loop looks for the target at its steps' ends: one passed and left within a step
                # (a swinging arm's speed) it would miss; IDAS's crossings find it (idas/crossings.py)
                done = None
            if done is not None:
                self.compiled_last = True
                states = done.pop("states")
                return Transient(**done, slip=slip_intervals(mech, done["switches"])).with_wheel(self.wheel, states,
                                                                                                 run.p)
        # A gearbox's direction of power sets no parameter, its events only end the compiled loop's
        # steps at the law's kink (back_drive.py): IDAS, within its tolerance across it, leaves it
        # off (the last automata: the others keep their indices); the plain compiled loop may not.
        modal = tuple(a for a in mech.automata if a.parameters)
        if modal:  # modes switched at events: IDAS's windows (idas/events.py)
            return self._hybrid(run, x, start, horizon, t_char, modal)
        # (Bodies joined by a clamp: their figures are no function of the target's speed alone, so
        # the peaks are refined in time after the loop: _native.)
        if (self._compiled and (self.currents_of_speed or ev.gripping is not None) and not run.notes
                and horizon < native.STIFF * t_char and not mech.automata):
            done = self._native(run, x, start, t_char)
            if done is not None:
                self.compiled_last = True
                return done
        try:
            if self.in_distance:
                try:
                    return self._in_distance(run, x, start, horizon, ts, xs, zs)
                except Stopped:
                    pass  # the time windows find where and why, and keep the traces up to there
            # The first window no longer than ten times the time to the target at the
            # acceleration at rest: where the straight-line estimate fails (an arm hanging near
            # its pivot: 817 rad/s, a window of 1632 s), the arm swung past its target and back
            # inside the first interval, 16 s long, and the run read "not reached" (an
            # independent review; the target is passed 0.43 s in).
            distance = target.value - x[ev.i_pos]
            first = 10 * math.sqrt(2 * distance / start.outputs["accel"]) if (
                target.kind == "position" and distance > 0) else None
            t_hit, reason = windows(run, x, z, horizon, t_char, free, ts, xs, zs, start.outputs["accel"], first)
        except Stopped as stop:
            t_hit, reason = None, str(stop)
        return self._result(run, ts, xs, zs, t_hit, reason, in_speed=None if self.currents_of_speed and t_hit else False)

    def scales(self, start) -> tuple[np.ndarray, float, float, float]:
        """For a run from ``start``: the scale of each state and algebraic unknown, the
        first window, the time scale and the straight-line estimate of the running speed."""
        ev, target, free, z = self.ev, self.mech.target, start.free, start.z
        horizon, t_char, v_run = first_horizon(target, free, start.outputs["accel"], start.half["accel"])
        abstol = self.integrators.opts["abstol"]
        finest = Z_RESOLUTION * start.resolution / abstol
        finest[~np.isfinite(finest)] = 0.0  # a resolution rounding.py could not bound: no floor from it
        scale = np.concatenate([np.ones(len(self.dae.x)), np.maximum(np.maximum(np.abs(z), 1.0), finest)])
        # The speed is scaled by the most it will reach: the free speed, or less where the
        # target comes first.  Where the dynamics do not depend on the position, the
        # acceleration only falls as the speed rises, so v^2 <= 2*a0*s on the way; scaled by
        # the free speed, a 5600 m/s drive reaching 17 m/s carried 2e-8 errors.
        # The running speed bounds it too (the speed only rises to it), within a decade for its
        # straight-line estimate; that matters only where the motion creeps (the speed's
        # absolute tolerance is 1e-10 of its scale, so a decade costs nothing elsewhere).  The
        # windows rescale the speed as they go (windows.py).
        reach = min(np.sqrt(2 * start.outputs["accel"] * target.value), 10 * v_run) if self.in_distance else free
        scale[ev.i_speed] = min(free, reach)
        scale[ev.i_pos] = target.value if target.kind == "position" else free * t_char
        return scale, horizon, t_char, v_run

    def at_rest(self, p: np.ndarray):
        """The state at rest at parameters p (start.py's Start: z, the outputs, the free
        speed); raises NoOperatingPoint where the algebraic loop has none."""
        return self.probe(p)

    def window(self, p: np.ndarray, x, z, span: float, scale: np.ndarray):
        """IDAS from (x, z) over [0, span] s at parameters p, the states and unknowns
        scaled by ``scale`` (``scales(at_rest(p))[0]``, reusable for other duties): the
        window's samples after its start as (t, X, Z), SI.  Raises Stopped where IDAS
        cannot cross the window (a study then halves it, as a run's windows do)."""
        X, _, Z = Run(self.integrators, p, scale).call(self.integrators.window, x, z, [], [span], 0.0)
        return np.linspace(0, span, X.shape[1] + 1)[1:], X, Z

    def _creeps(self, run: Run, start) -> str | None:
        """Why the target is not worth integrating to, if the running speed is under
        CREEP of the free speed: the load is then within CREEP of what the drive can
        hold, so the net force, and the time, carry eps/CREEP (2e-9) of relative error
        from rounding alone, more than the integrator's tolerance (a load 1e-10 under
        stall: a year to 1 rad, uncertain by 2e-6).  Integrated in distance with the
        speed scaled by its reach, a running speed above it is followed to 5e-9 (an
        independent review's reference, near-stall loads down to 1e-7)."""
        free, accel0 = start.free, start.outputs["accel"]
        try:
            v_run = running_speed(self.ev, run.p, free, accel0, start.z)
        except NoOperatingPoint:
            return None
        if v_run is None or v_run >= CREEP * free:
            return None
        t = _first_order_time(self.mech.target.value, v_run, v_run / accel0)
        return (f"the mechanism creeps: its running speed, {show(self.mech, v_run, 'speed')}, is under {CREEP:g} "
                f"of its free speed (the load all but stalls the drive), so the target would take about {t:.3g} s "
                "to reach, a figure rounding alone moves by more than the solver's tolerance; not integrated")

    def _native(self, run: Run, x, start, t_char) -> Transient | None:
        """The run by the compiled loop (compiled/loop.py), or None where it cannot vouch for it:
        it did not reach the target (IDAS then finds where and why); a sample is not
        physical; the speed does not rise throughout (the peaks are then searched in
        time); a limit held and the bus came within 1e-6 of half the EMF, where the
        limited branch folds (IDAS follows a brownout); the search for the peaks in
        speed gives up."""
        if self._native_runs is None:
            self._native_runs = native.NativeRuns(self.mech, self.ev, self.integrators.figure_parts, self._build,
                                                  studies=self.studies_library)
        if not self._native_runs.available:
            self._compiled = False
            return None
        ev = self.ev
        code, t, X, Z, Y = self._native_runs(run.p, x, start.z, run.scale, self.integrators.target_index,
                                             self.mech.target.value, t_char)
        v = X[ev.i_speed]
        # The speed rising throughout, but for the steps' own error (1e-10 a step) where it has all
        # but reached its running speed.
        if (code != 0 or not (np.all(np.diff(t) > 0) and np.all(np.diff(v) > -1e-9 * v.max()))
                or not np.isfinite(Y).all() or Y[BUS].min() <= 0):
            return None
        if not self.currents_of_speed:
            # Two bodies (two_bodies.py): the peaks are refined in time around the samples, by IDAS
            # between them (refine_extremes), not searched in speed; a limit holds, IDAS takes it all.
            if self.probe.i_limit is not None:
                return None
            return self._result(run, [t], [X], [Z], float(t[-1]), None, known=(Z, Y))
        extremes = self._native_runs.extremes(run.p, run.start_rates[FIGURE_ROWS], float(t[-1]))
        if extremes is None:
            return None
        # The limited branch folds where the bus reaches half the EMF, onto the full-duty one
        # below it, and the loop's Newton steps may carry z across unnoticed: where a limit held
        # and the bus came that low, IDAS follows the run (with no limit holding, a bus under
        # E/2 is plain sag: nothing folds).
        i_limit = self.probe.i_limit
        limit = run.p[i_limit] if i_limit is not None else math.inf
        if np.max(np.abs(Y[MOTOR])) >= (1 - 1e-3) * limit and -extremes[2] <= 0.5 * run.p[self.probe.i_emf] * (1 + 1e-6):
            return None
        return self._result(run, [t], [X], [Z], float(t[-1]), None, known=(Z, Y), extremes=extremes)

    def _hybrid(self, run: Run, x, start, horizon, t_char, automata) -> Transient:
        """A run with modes (mech.automata, idas/events.py): its samples carry the outputs of
        their own modes; the figures are those of the samples and the events, with the extremes
        between samples refined within each stretch of one set of modes (peaks.refine_stretches,
        as several targets' are: a latched drivetrain's peak supply current read 115.8 A from
        the samples, 3.4% under the 120.0 A the compiled loop's steps showed); what the switches
        mean (the brownouts) is read from them."""
        ev = self.ev
        out = hybrid(run, start, horizon, t_char, automata)
        t, X, Z, Y, ranges = refine_stretches(run, out, out.ps, math.inf, own=True)
        traces = {"time": t, "position": X[ev.i_pos], "speed": X[ev.i_speed],
                  "motor_current": Y[MOTOR], "supply_current": Y[SUPPLY], "bus_voltage": Y[BUS]}
        reached = out.t_hit is not None
        notes, brownouts = list(run.notes), acted(self.mech, out)
        if brownouts:
            notes.append(acted_note(self.mech.brownout, brownouts, run_off_time(self.mech, run.p)))
        elif self.mech.brownout is None:   # where the bus was under the roboRIO's level, as without modes
            brownouts = under_in_stretches(run, t, X, Z, Y, ranges)
            if brownouts:
                notes.append(brownout_note(brownouts))
        return Transient(out.t_hit, reached, out.reason, float(X[ev.i_speed, -1]),
                         float(np.max(np.abs(Y[MOTOR]))), float(np.max(np.abs(Y[SUPPLY]))), float(np.min(Y[BUS])),
                         traces, notes, None, brownouts, out.switches,
                         slip=slip_intervals(self.mech, out.switches)).with_wheel(self.wheel, X, run.p)

    def _in_distance(self, run: Run, x, start, horizon, ts, xs, zs) -> Transient:
        """From rest to the target with sigma = sqrt(s / target) as independent variable.

        dt/dsigma = 2*sigma*target/v tends to a finite limit as s and v vanish
        together; the first sigma0 of the way is the series s = a0*t^2/2,
        v = a0*t, whose error is O(t0/tau) of a t0 that is 1e-6 of the time scale.
        """
        ev, target, accel0, scale = self.ev, self.mech.target, start.outputs["accel"], run.scale
        s0 = SIGMA0**2 * target.value
        t0 = np.sqrt(2 * s0 / accel0)
        x0 = x + start.ode * t0
        x0[ev.i_pos], x0[ev.i_speed] = s0, accel0 * t0
        nx = len(x)
        try:  # the integration and its samples' figures in one CasADi call: this is the hot path
            X, T, Z, Y, step = self.integrators.fast(self.integrators.in_distance_traces)(
                np.append(x0 / scale[:nx], t0 / horizon), start.z / scale[nx:],
                np.concatenate([run.p, scale, [target.value, horizon]]))
        except RuntimeError as e:
            raise run.why_stopped(x0, start.z, 0.0, e) from None
        t = T[0] * horizon
        Z, Y = self.integrators.converged(X, Z, Y, step, run.p)
        if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0) and np.all(X[ev.i_speed] > 0)):
            # Time must run forward and the speed stay positive all the way: if not, the
            # tolerances did not resolve the motion (the windows then say how it goes).
            raise Stopped("the integration in distance did not resolve the motion")
        ts.append(t), xs.append(X), zs.append(Z)
        y0 = np.array([start.outputs[k] for k in ev.OUTPUTS])[:, None]
        return self._result(run, ts, xs, zs, float(t[-1]), None, known=(np.hstack([zs[0], Z]), np.hstack([y0, Y])),
                            in_speed=self.figures_in_speed)

    def _result(self, run: Run, ts, xs, zs, t_hit, reason, known=None, in_speed=False, extremes=None) -> Transient:
        """The result from the samples; ``known``: their consistent z and outputs, if at hand;
        ``in_speed``: the figures are functions of the speed alone (peaks.extremes_in_speed);
        None: if the samples, one at each time and half a window's worth at least, show the speed
        rising throughout (fewer, and the refinement in time gives the traces their detail:
        an arm's first window of 29 s, hitting its target at 0.41 s, had three samples)."""
        ev = self.ev
        t, X, Z = np.concatenate(ts), np.hstack(xs), np.hstack(zs)
        Z, Y = known if known is not None else run.outputs(X, Z)
        if extremes is None:  # else found already (the compiled run's)
            if in_speed is None:
                in_speed = bool(len(t) > GRID // 2 and np.all(np.diff(t) > 0) and np.all(np.diff(X[ev.i_speed]) > 0))
            extremes = extremes_in_speed(run, X, Z, Y, t[-1]) if in_speed else None
            if extremes is None:
                t, X, Z, Y = refine_extremes(run, t, X, Z, Y)
        bad, unphysical = _unphysical(t, X, Y)
        if unphysical:  # never a figure from states the model cannot be in: the run ends before them
            t_hit, reason, t, X, Y = None, unphysical, t[:bad], X[:, :bad], Y[:, :bad]
        traces = {"time": t, "position": X[ev.i_pos], "speed": X[ev.i_speed],
                  "motor_current": Y[MOTOR], "supply_current": Y[SUPPLY], "bus_voltage": Y[BUS]}
        dense = (lambda: dense_traces(run.integrators, run.p, t, X, Z[:, :len(t)], ev.i_pos, ev.i_speed)
                 ) if len(t) > 1 else None
        reached = t_hit is not None
        notes = list(run.notes)
        if run.out_of_work and reached:
            notes.append("the work budget ran out while the peaks were being resolved: the peak currents "
                         "and the lowest bus voltage are those of the samples taken")
        if reached:
            notes += _conditioning(self.mech, t_hit,
                                   X[ev.i_speed, -1] if self.mech.target.kind == "position" else Y[0, -1])
        if not t.size:
            return Transient(None, False, reason, None, None, None, None, traces, notes)
        if run.out_of_work and not reached:
            # Cut short by the budget: the peaks and the lowest bus of the motion are still ahead
            # (a run stopped at rest would report the currents at rest as its peaks).
            return Transient(None, False, reason, float(X[ev.i_speed, -1]), None, None, None, traces,
                             notes).with_wheel(self.wheel, X, run.p)
        if extremes is None or unphysical:
            extremes = [np.max(np.abs(Y[MOTOR])), np.max(np.abs(Y[SUPPLY])), -np.min(Y[BUS])]
        brownouts = under(run, t, X, Z[:, :len(t)], Y, lowest=-float(extremes[2]))
        if brownouts:
            notes.append(brownout_note(brownouts))
        return Transient(t_hit, reached, reason, float(X[ev.i_speed, -1]),
                         float(extremes[0]), float(extremes[1]), -float(extremes[2]), traces, notes, dense,
                         brownouts).with_wheel(self.wheel, X, run.p)


def time_to_target(mech: Mechanism, p: np.ndarray | None = None, **tolerances) -> Transient:
    """Simulate from rest to the mechanism's target (see ``Simulator`` to reuse integrators)."""
    return Simulator(mech, **tolerances).run(p)
