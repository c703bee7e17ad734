"""Several targets in one run: mechanisms that share a supply (a drivetrain and an
elevator on one battery), each with its own controller, motors and target.

One run goes from rest until every target is reached or cannot be.  Every controller
keeps its duty through the whole run: reaching one target stops nothing, and a
target's time is when its variable first reaches its value.  Without modes the run is
IDAS's, in time windows over the whole DAE (the plain compiled loop and the integration in
distance follow one target); with modes switched at events it is the compiled hybrid loop's
(several_compiled.py), IDAS's interpreter (several_hybrid.py) where that cannot finish.  Each target
crossed inside a window is then landed on exactly, integrating the last stretch with
that target's quantity as the independent variable (idas/crossings.py), as a
one-target run does.

Each target is seen through its *view*: the same system and DAE, with the roles of
its own drive only (the controller feeding the motors that drive its body, those
motors, their supply), so the one-target pieces (the Evaluator's outputs, the
Prober's start, the peaks' refinement, the steady state, the table's rows) serve it
unchanged.  The one difference: a view's supply current is the supply's total, every
controller on it summed (for one controller, its own), so a view's peaks and lowest
bus are the battery's.

The steady-state figures of a target are its mechanism's alone on the supply: the
other controllers at zero duty, their bodies at rest (they then draw nothing), so a
mechanism's figures are those of its own file on that battery; the run is where the
mechanisms meet.  As a one-target run's windows do, the run follows a brownout onto the
full-duty state, and looks between samples for a crossing they hide (an arm swinging
just past its angle and back inside one sample interval).
"""
from __future__ import annotations

import dataclasses
from functools import cached_property

import casadi as ca
import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism
from ..mechanism.roles import Body, Roles
from .brownouts import note as brownout_note, under
from .evaluate import BUS, MOTOR, SUPPLY, Evaluator, NoOperatingPoint, continuation_starts, quiet, starting_guess
from .extremes.peaks import refine_extremes
from .idas.crossings import last_stretch, touched
from .idas.integrators import GRID, SI_COMMON, SI_UNITS, Stopped, show
from .idas.marching import march
from .idas.windows import MAX_HORIZON, MAX_WINDOWS, _brownout
from .compiled import loop as native
from .several_compiled import compiled_run
from .several_hybrid import run_hybrid
from .several_result import SeveralRun, SupplyFigures
from .several_supply import held as supply_held, held_function
from .shared_views import SharedRun, ViewIntegrators
from .back_driven import several_again
from .interrupts import checked
from .start import Prober, first_horizon
from .steady_state import SteadyState, steady_state
from .transient import UNDETERMINED, Transient, Z_RESOLUTION

ALONE_NOTE = ("each target's steady-state figures are its own mechanism's alone on the supply (the other "
              "controllers at zero duty); the transient runs them all together")


class BusEvaluator(Evaluator):
    """A view's Evaluator: its body's outputs, with the supply current the total that
    every controller on its supply draws (``drawn``: their supply-current variables)."""

    def __init__(self, view: Mechanism, drawn: list[str], starts: list[np.ndarray],
                 guess: np.ndarray, like: Evaluator | None = None):
        super().__init__(view)
        self.drawn = drawn
        self.continuations = starts  # the whole mechanism's: every limit, every resistance
        self.guess = guess           # and every bus
        self.like = like  # another view's Evaluator: the same DAE

    @cached_property
    def _z_solvers(self) -> dict[bool, ca.Function]:
        """z from the DAE alone, so every view's are the same Functions: built once."""
        return self.like._z_solvers if self.like is not None else Evaluator._z_solvers.func(self)

    @cached_property
    def output_exprs(self) -> ca.SX:
        y = Evaluator.output_exprs.func(self)
        total = sum((self.dae.expr(name) for name in self.drawn), ca.SX(0))
        return ca.vertcat(y[:SUPPLY], total, y[SUPPLY + 1:])


def target_view(mech: Mechanism, body: Body) -> Mechanism:
    """The mechanism as one target sees it: the same system and flat DAE, the roles of
    the drive of ``body`` (its controller, motors and supply) and display units for it."""
    roles = mech.roles
    controller = next((c for c in roles.controllers if c.motor == body.motor), None)
    if controller is None:
        raise EveryCalcError(f"{body.motor}: no controller drives these motors, so the target on "
                             f"{body.component} cannot be run; connect a controller's out_p to {body.motor}.p.")
    supply = next(s for s in roles.supplies if s.component == controller.supply)
    motor = next(m for m in roles.motors if m.component == body.motor)
    units = mech.display_units.get(body.target.name, mech.display_units)
    if "position" not in units:
        units = {**SI_UNITS[body.kind], **SI_COMMON}   # a mechanism built in code without display units
    return dataclasses.replace(mech, roles=Roles([supply], [controller], [motor], [body]), display_units=units,
                               _dae=mech.dae)


def alone(mech: Mechanism, view: Mechanism, p: np.ndarray) -> np.ndarray:
    """p with every controller but the view's at zero duty."""
    names, own = mech.dae.p_names, view.controller.component
    q = np.array(p, dtype=float)
    for c in mech.roles.controllers:
        if c.component != own:
            q[names.index(c.duty)] = 0.0
    return q


class SeveralSimulator:
    """IDAS for a mechanism with several targets, built on first use and reused across runs.

    ``rtol`` 1e-10 by default: the accuracy of the compiled loop a one-target solve
    gets (its times 5e-11 from exact), so a mechanism's time with others beside it is
    comparable with its own file's."""

    def __init__(self, mech: Mechanism, rtol: float = 1e-10):
        self.mech, self.dae = mech, mech.dae
        # With modes, the compiled loop's run of every target (several_compiled.py), as a one-target
        # Simulator's: not with EVERYCALC_NATIVE=0, nor for a tolerance tighter than its own.
        self._compiled = native.enabled() and rtol >= native.RTOL
        self._native = None
        self.compiled_last = False   # whether the last run was the compiled loop's
        starts = continuation_starts(mech)
        # By the file's [targets.NAME]; a target built without a name, by its variable.
        self.names = [b.target.name or b.target.variable for b in mech.roles.targets]
        self.views = [target_view(mech, b) for b in mech.roles.targets]
        self.evs = []
        guess = starting_guess(mech)
        for v in self.views:
            self.evs.append(BusEvaluator(v, [c.supply_current for c in mech.roles.controllers
                                             if c.supply == v.supply.component], starts, guess,
                                         self.evs[0] if self.evs else None))
        self.integrators = []
        for v, ev in zip(self.views, self.evs):
            self.integrators.append(ViewIntegrators(v, ev, rtol, self.integrators[0] if self.integrators else None))
        # z's resolution is the DAE's: the first view's probe finds it for every view's start,
        # and its z at rest is theirs (Prober's lead).
        self.probes = [Prober(self.evs[0])]
        self.probes += [Prober(ev, rounding=False, lead=self.probes[0]) for ev in self.evs[1:]]

    def steady_states(self, p: np.ndarray) -> dict[str, SteadyState]:
        """Each target's figures, its mechanism alone on the supply (see the module's note)."""
        return {n: steady_state(v, p=alone(self.mech, v, p), check=False, _ev=ev)
                for n, v, ev in zip(self.names, self.views, self.evs)}

    def rest(self) -> np.ndarray:
        x = np.array(self.dae.x0, dtype=float)
        for ev in self.evs:
            x[ev.i_pos], x[ev.i_speed] = 0.0, 0.0
        return x

    @checked   # Ctrl-C that CasADi swallowed: no figure returned (interrupts.py)
    @quiet
    def run(self, p: np.ndarray | None = None, check: bool = True) -> SeveralRun:
        """From rest until every target is reached or cannot be, at parameters p; by the gearboxes
        that know which way power flows where the run back-drives one (back_driven.py)."""
        p = self.dae.parameters() if p is None else self.dae.checked(p) if check else np.asarray(p, dtype=float)
        return several_again(self, self._run(p), p, check)

    def _run(self, p: np.ndarray) -> SeveralRun:
        memo: dict = {}  # every view's integrator calls, for the others' (shared_views.py)
        runs = [SharedRun(i, p, memo=memo) for i in self.integrators]
        x = self.rest()
        try:
            starts = [probe(p) for probe in self.probes]
        except NoOperatingPoint as e:
            return self._ended(runs, f"{e} at rest")
        z = starts[0].z
        scale = self._scale(starts, z)
        for run, start in zip(runs, starts):
            run.scale, run.start_rates = scale, start.rates
            if start.note:
                run.notes.append(start.note)
        reasons: dict[int, str] = {}
        horizons = []
        for i, (ev, start) in enumerate(zip(self.evs, starts)):
            if start.outputs["accel"] <= 0:
                reasons[i] = (f"the mechanism cannot start: at rest the drive gives "
                              f"{show(self.views[i], start.outputs['effort'], 'force')}, not more than the load")
            elif start.outputs["accel"] < start.accel_rounding:   # as a one-target run says it (transient.py)
                reasons[i] = UNDETERMINED.format(margin=start.outputs["accel"] / start.accel_rounding)
            else:
                horizons.append(first_horizon(self.views[i].target, start.free, start.outputs["accel"],
                                              start.half["accel"])[:2])
        if not horizons:
            return self._ended(runs, None, reasons, (np.zeros(1), x[:, None], z[:, None]))
        self.compiled_last = False
        if self.mech.automata:   # modes switched at events: the compiled loop's (several_compiled.py), else
            if self._compiled and not any(r.notes for r in runs):   # IDAS's interpreter (several_hybrid.py)
                done = compiled_run(self, runs, starts, x, z, reasons, horizons)
                if done is not None:
                    self.compiled_last = True
                    return done
            return run_hybrid(self, runs, starts, x, z, reasons, horizons)
        samples, hits = self._windows(runs, starts, x, z, reasons, horizons)
        return self._result(runs, samples, hits, reasons)

    def _scale(self, starts, z) -> np.ndarray:
        """States by their targets and free speeds, z by its size at rest (as Simulator.scales)."""
        finest = Z_RESOLUTION * starts[0].resolution / self.integrators[0].opts["abstol"]
        finest[~np.isfinite(finest)] = 0.0
        scale = np.concatenate([np.ones(len(self.dae.x)), np.maximum(np.maximum(np.abs(z), 1.0), finest)])
        for view, ev, start in zip(self.views, self.evs, starts):
            scale[ev.i_speed] = start.free
            if view.target.kind == "position":
                scale[ev.i_pos] = view.target.value
                continue
            # A body that cannot start (its controller at zero duty) has no time scale of its own: 1 s.
            t_char = first_horizon(view.target, start.free, start.outputs["accel"], start.half["accel"])[1] if (
                start.outputs["accel"] > 0) else 1.0
            scale[ev.i_pos] = start.free * t_char
        return scale

    def _windows(self, runs, starts, x, z, reasons, horizons):
        """Window after window over the whole DAE, landing on each target crossed; the
        samples (t, X, Z) in time order, and each target's (time, x, z) where reached."""
        run, k = runs[0], [i.target_index for i in self.integrators]
        goal = [v.target.value for v in self.views]
        horizon = max(h for h, _ in horizons)
        t_char = max(t for _, t in horizons)
        first, t0, folds, fastest = horizon, 0.0, 0, np.zeros(len(self.views))
        ts, xs, zs = [np.zeros(1)], [x[:, None]], [z[:, None]]
        tail = (np.zeros(1), x[:, None], z[:, None])  # the last samples before the window
        hits: dict[int, tuple] = {}
        for _ in range(MAX_WINDOWS):
            open_ = [i for i in range(len(self.views)) if i not in hits and i not in reasons]
            if not open_:
                break
            stop = None
            try:
                X, _, Z = run.call(run.integrators.window, x, z, [], [horizon], t0)
                grid = t0 + horizon * np.linspace(0, 1, GRID + 1)[1:]
            except Stopped:
                grid, X, Z, stop = march(run, x, z, t0, horizon)
            crossed = {i: np.flatnonzero(X[k[i]] >= goal[i]) for i in open_}
            if t0 == 0 and any(c.size and c[0] == 0 for c in crossed.values()):
                horizon /= GRID  # crossed in the first interval from rest: look closer (nothing kept yet)
                continue
            for i, c in crossed.items():
                before = self._before_crossing(runs[i], c, tail, grid, X, Z, (x, z, t0))
                if before is not None:
                    try:
                        hits[i] = last_stretch(runs[i], *before)
                    except Stopped as e:
                        reasons[i] = str(e)
            if grid.size:
                ts.append(grid), xs.append(X), zs.append(Z)
                tail = (np.concatenate([tail[0], grid])[-2:], np.hstack([tail[1], X])[:, -2:],
                        np.hstack([tail[2], Z])[:, -2:])
                x, z, t0 = X[:, -1], Z[:, -1], grid[-1]
            if stop is not None:  # where IDAS cannot go on: a brownout is followed, as windows.py does
                try:
                    z, folds = _brownout(run, stop, x, z, t0, folds), folds + 1
                except Stopped as end:
                    for i in open_:
                        if i not in hits:
                            reasons[i] = str(end)
                    break
                ts.append(np.array([t0])), xs.append(x[:, None]), zs.append(z[:, None])  # the jump, sampled
                tail = (np.array([t0]), x[:, None], z[:, None])
                continue
            for i in open_:
                if i not in hits and i not in reasons:
                    fastest[i] = max(fastest[i], np.max(np.abs(X[self.evs[i].i_speed])) if grid.size else 0.0)
                    settled = self._settled(i, x, z, runs[i].p, fastest[i], t_char, starts[i].free)
                    if settled:
                        reasons[i] = settled
            horizon = min(2 * horizon, max(MAX_HORIZON * t_char, 2 * first, horizon))
        for i in range(len(self.views)):
            if i not in hits and i not in reasons:
                reasons[i] = (f"not reached within {t0:.6g} s of simulated time: the "
                              f"{self.views[i].target.key} got to "
                              f"{show(self.views[i], np.concatenate(xs, axis=1)[k[i]].max(), self._what(i))} at most")
        for t_hit, x_hit, z_hit in hits.values():
            ts.append(np.array([t_hit])), xs.append(x_hit[:, None]), zs.append(z_hit[:, None])
        t = np.concatenate(ts)
        order = np.argsort(t, kind="stable")
        return (t[order], np.hstack(xs)[:, order], np.hstack(zs)[:, order]), hits

    @staticmethod
    def _before_crossing(run, hit, tail, grid, X, Z, start):
        """The sample (x, z, t) the last stretch onto a target starts from: before its first
        crossing, sampled (``hit``: the samples at or past it) or hidden between two samples
        (touched: a peak just short of the target that may pass it and fall back, looked at
        closer, as a one-target run's windows do), or None where it is not crossed."""
        upto = hit[0] + 1 if hit.size else len(grid)
        crossing = touched(run, tail, grid[:upto], X[:, :upto], Z[:, :upto]) if grid.size else None
        if crossing is not None:
            tt, XX, ZZ = crossing
            return XX[:, -1], ZZ[:, -1], tt[-1]
        if not hit.size:
            return None
        j = hit[0]
        return (X[:, j - 1], Z[:, j - 1], grid[j - 1]) if j else start

    def _what(self, i) -> str:
        return "position" if self.views[i].target.kind == "position" else "speed"

    def _settled(self, i, x, z, p, fastest, t_char, free) -> str | None:
        """Why target i cannot be reached, if its body has stopped short of it (as windows.py)."""
        ev, view = self.evs[i], self.views[i]
        accel, v = ev.at(x, p, z)["accel"], x[ev.i_speed]
        if view.target.kind == "position":
            if v < 1e-9 * fastest and abs(accel) * t_char < 1e-9 * fastest:
                return f"the mechanism comes to rest at {show(view, x[ev.i_pos], 'position')}, short of the target"
        elif abs(accel) * t_char < 1e-9 * max(abs(v), 1e-12 * free):
            return (f"the mechanism settles at {show(view, v, 'speed')} (the target is "
                    f"{show(view, view.target.value, 'speed')}), short of the target")
        return None

    def _result(self, runs, samples, hits, reasons) -> SeveralRun:
        """Each target's figures up to its time (or the run's end), each supply's over the
        run: up to the last target's time where every target is reached, else to the end."""
        t, X, Z = samples
        end = max(h[0] for h in hits.values()) if len(hits) == len(self.views) else t[-1]
        transients, spans = {}, {}
        for i, (name, run) in enumerate(zip(self.names, runs)):
            until = hits[i][0] if i in hits else end
            upto = t <= until
            ti, Xi, Zi, Yi = self._figures(run, t[upto], X[:, upto], Z[:, upto])
            spans[i] = (until, Yi)
            held = held_function(self.mech, self.views[i])
            ev = self.evs[i]
            traces = {"time": ti, "position": Xi[ev.i_pos], "speed": Xi[ev.i_speed], "motor_current": Yi[MOTOR],
                      "supply_current": Yi[SUPPLY], "bus_voltage": Yi[BUS]}
            # Where its supply's bus was under the roboRIO's brownout level, up to its time.
            dips = under(run, ti, Xi, Zi[:, :len(ti)], Yi)
            transients[name] = Transient(
                hits[i][0] if i in hits else None, i in hits, reasons.get(i), float(Xi[ev.i_speed, -1]),
                float(np.max(np.abs(Yi[MOTOR]))), float(np.max(np.abs(Yi[SUPPLY]))), float(np.min(Yi[BUS])),
                traces, list(dict.fromkeys(run.notes + runs[0].notes))  # the run's events are every target's
                + ([brownout_note(dips)] if dips else []), brownouts=dips,
                supply_limit=None if held is None else supply_held(run, held, ti, Xi, Zi, [(0, len(ti), run.p)]))
        supplies = {}
        for s in self.mech.roles.supplies:
            on = [i for i, v in enumerate(self.views) if v.supply.component == s.component]
            if not on:
                supplies[s.component] = SupplyFigures(None, None)
                continue
            # A view's supply rows are its supply's: one whose span is the run's has them refined already.
            whole = next((i for i in on if spans[i][0] == end), None)
            if whole is not None:
                Y = spans[whole][1]
            else:
                upto = t <= end
                Y = self._figures(runs[on[0]], t[upto], X[:, upto], Z[:, upto])[3]
            supplies[s.component] = SupplyFigures(float(np.max(np.abs(Y[SUPPLY]))), float(np.min(Y[BUS])))
        return SeveralRun(transients, supplies, {"time": t, "x": X, "z": Z})

    def _figures(self, run, t, X, Z):
        """The samples with the extremes of one view's figures refined between them."""
        Z, Y = run.outputs(X, Z)
        if len(t) > 1:
            t, X, Z, Y = refine_extremes(run, t, X, Z, Y)
        return t, X, Z, Y

    def _ended(self, runs, reason, reasons=None, samples=None) -> SeveralRun:
        """A run that never started: every target not reached, with its reason."""
        reasons = reasons or {}
        transients = {n: Transient(None, False, reasons.get(i, reason), None, None, None, None, {}, list(r.notes))
                      for i, (n, r) in enumerate(zip(self.names, runs))}
        if samples is not None:  # the state at rest: its figures are the run's
            t, X, Z = samples
            for i, (n, run) in enumerate(zip(self.names, runs)):
                _, Y = run.outputs(X, Z)
                tr = transients[n]
                tr.final_speed, tr.peak_current = 0.0, float(abs(Y[MOTOR, 0]))
                tr.peak_supply_current, tr.min_bus_voltage = float(abs(Y[SUPPLY, 0])), float(Y[BUS, 0])
        return SeveralRun(transients, {s.component: SupplyFigures(None, None) for s in self.mech.roles.supplies})
