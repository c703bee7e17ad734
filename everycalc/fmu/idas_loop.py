"""The co-simulation loop on the Python side: a controller sampled at a fixed
rate, its duty held between samples (zero-order hold), IDAS in between.

This is the reference an FMU's run is checked against (``fmu check``, the
tests): the same flat DAE, integrated by IDAS, the operating point found as the
transient study finds it (continuation from zero battery resistance), and a
brownout (the battery no longer able to feed the current limit) crossed as the
study crosses it: located by halving the interval to 1e-9 of the time, then
the loop's solution at the same state found by continuation.  A mechanism with
automata (hybrid.py: [brownout]) switches its modes at the exact events, as its FMU
does (idas_modes.py).  Its inputs and
outputs are the FMU's (``interface.inputs``, ``interface.output_sources``): a
mechanism with several controllers or targets runs here as its FMU does.
"""
from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism
from ..simulate import LoopRoots, NoOperatingPoint
from .idas_modes import Modes
from .interface import INPUT, OUTPUTS, inputs, output_sources, with_varying_inputs

FOLD_RTOL = 1e-9
TRACES = ["time"] + [name for name, _, _ in OUTPUTS] + [INPUT]   # a one-controller, one-target FMU's

# The command at a sample: a duty for a one-input FMU, or inputs by name (the others held
# at their start values).
Controller = Callable[[float, dict], "float | dict[str, float]"]


class IdasLoop:
    """IDAS over one sample interval at a time, for one mechanism."""

    def __init__(self, mech: Mechanism, rtol: float = 1e-10):
        mech = with_varying_inputs(mech)   # the FMU's model (export.py)
        self.mech, self.ev = mech, LoopRoots(mech)
        dae = self.dae = mech.dae
        self.inputs = inputs(mech)
        self.i_inputs = [dae.p_names.index(u.parameter) for u in self.inputs]
        sources = output_sources(mech)
        self.output_names = [name for name, _, _ in sources]
        self.traces = ["time"] + self.output_names + [u.name for u in self.inputs]
        nx, nz = len(dae.x), len(dae.z)
        # States and unknowns scaled by parameters (their sizes, set per run), as the
        # transient study scales them, so one tolerance fits metres, amps and newtons:
        # unscaled, IDAS's Newton test asked a force near zero for 1e-11 N, and failed.
        h, scale = ca.SX.sym("interval"), ca.SX.sym("scale", nx + nz)
        xt, zt = ca.SX.sym("x_scaled", nx), ca.SX.sym("z_scaled", nz)
        unscale = lambda e: ca.substitute(e, ca.vertcat(dae.xs, dae.zs), scale * ca.vertcat(xt, zt))  # noqa: E731
        problem = {"x": xt, "p": ca.vertcat(dae.ps, scale, h), "ode": h * unscale(dae.odes) / scale[:nx]}
        if nz:
            problem |= {"z": zt, "alg": unscale(dae.algs)}
        # Time runs over [0, 1] in units of the interval, so one integrator serves every rate.
        # A step budget: next to a fold IDAS crawls, and failing early is what locates it.
        # z is the loop's own, solved by Newton at every start (z_at, z_continued, the modes'
        # settle): IDAS's consistent-start search, not needed, failed on it where a
        # direction-aware gearbox's input torque is near its kink (Case A cruising behind its clamp).
        opts = {"reltol": rtol, "abstol": rtol * 1e-2, "max_num_steps": 2000, "suppress_algebraic": True,
                "disable_internal_warnings": True, "first_time": 1e-6, "calc_ic": False}
        self.step_fn = ca.integrator("zoh_interval", "idas", problem, 0.0, 1.0, opts)
        y = ca.vertcat(*[dae.expr(source) for _, source, _ in sources])
        self.outputs_fn = ca.Function("outputs", [dae.xs, dae.zs, dae.ps], [y])
        self.alg_fn = ca.Function("alg", [dae.xs, dae.zs, dae.ps], [dae.algs])
        # each target body's (position, speed) state indices, and its free speed in p
        self.bodies = [(dae.x_names.index(b.position), dae.x_names.index(b.speed), b.target,
                        ca.Function("free", [dae.ps], [b.free_speed])) for b in mech.roles.targets]

    def _scale(self, p: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The target and the free speed for each body's states, the unknowns' size at the start."""
        x_scale = np.ones(len(self.dae.x))
        for i_pos, i_speed, target, free_fn in self.bodies:
            free = float(free_fn(p))
            x_scale[i_speed] = free
            x_scale[i_pos] = target.value if target.kind == "position" else free
        return np.concatenate([x_scale, np.maximum(np.abs(z), 1.0)])

    def split(self, start_values: dict | None) -> tuple[np.ndarray, np.ndarray]:
        """FMU-style start values (parameters, inputs and states by name) -> (p, x0)."""
        start_values = dict(start_values or {})
        for u in self.inputs:
            if u.name in start_values and u.name != u.parameter:
                start_values[u.parameter] = start_values.pop(u.name)
        x = np.array(self.dae.x0, dtype=float)
        for i_pos, i_speed, _, _ in self.bodies:   # each body from rest at its start
            x[i_pos] = x[i_speed] = 0.0
        for i, name in enumerate(self.dae.x_names):
            if name in start_values:
                x[i] = float(start_values.pop(name))
        return self.dae.parameters(**start_values), x

    def commands(self, p: np.ndarray, command) -> np.ndarray:
        """The inputs' values a controller's command sets: a number, the one input (a
        one-input FMU); inputs by name, those (the others as they were)."""
        u = p[self.i_inputs].copy()
        if not isinstance(command, dict):
            if len(self.inputs) != 1:
                raise EveryCalcError(f"this FMU has {len(self.inputs)} inputs "
                                     f"({', '.join(v.name for v in self.inputs)}); the controller must "
                                     f"return them by name, as a dict.")
            command = {self.inputs[0].name: command}
        names = [v.name for v in self.inputs]
        for name, value in command.items():
            if name not in names:
                raise EveryCalcError(f"the controller returned {name!r}, which is not an input of this FMU; "
                                     f"its inputs: {', '.join(names)}.")
            k = names.index(name)
            duty = self.inputs[k].parameter in {c.duty for c in self.mech.roles.controllers}
            u[k] = checked_duty(value) if duty else checked_input(self.dae, self.inputs[k], value)
        return u

    def _advance(self, x, z, p, dt: float, t: float):
        """x, z after dt with p held; a fold inside is located and crossed."""
        nx, s = len(x), self.scale
        if dt == 0:  # a sample time given twice (a trace's jump): nothing to integrate
            return x, z
        try:
            out = self.step_fn(x0=x / s[:nx], z0=z / s[nx:], p=np.concatenate([p, s, [dt]]))
            x1 = np.array(out["xf"]).ravel() * s[:nx]
            # IDAS interpolates z to the end point: solve the loop there again.
            guess = np.array(out["zf"]).ravel() * s[nx:] if self.dae.z else z
            return x1, self.ev.z_at(x1, p, guess=guess)
        except RuntimeError:
            if dt <= FOLD_RTOL * max(t, 1e-3):
                # The branch ends here (a brownout): the state the study drops to.
                return x, self._solved(x, self.ev.z_continued(x, p, skip=1), p, t)
            x, z = self._advance(x, z, p, dt / 2, t)
            return self._advance(x, z, p, dt / 2, t + dt / 2)

    def _solved(self, x, z, p, t: float) -> np.ndarray:
        """z, if the loop's residual there is a number: a root finder can stop on a z where it
        is not (a division by an unknown at 0), and IDAS then fails on every interval, which
        halving would split without end."""
        if not np.all(np.isfinite(np.array(self.alg_fn(x, z, p), dtype=float))):
            raise NoOperatingPoint(f"at t = {t:.9g} s the algebraic loop has no solution the continuation "
                                   f"finds (its residual is not a number there).")
        return z

    def run(self, controller: Controller, rate: float, stop_time: float,
            start_values: dict | None = None) -> dict[str, np.ndarray]:
        """Traces at the sample times 0, 1/rate, ..., stop_time (SI; duty_cycle the
        controller's command at each sample, applied until the next: ``cosimulate``'s)."""
        return self.run_at(controller, sample_times(rate, stop_time), start_values)

    def run_at(self, controller: Controller, times, start_values: dict | None = None) -> dict[str, np.ndarray]:
        """The same at any increasing sample times from 0."""
        p, x = self.split(start_values)
        # the automata's modes (idas_modes.py), as the FMU switches them; none: the run as ever
        self.modes = Modes(self.mech, self, p) if self.mech.automata else None
        if self.modes:
            p = self.modes.apply(p)
        z = self._solved(x, self.ev.z_continued(x, p), p, 0.0)
        self.scale = self._scale(p, z)
        if self.modes:
            z, p = self.modes.settle(x, z, p, 0.0)
        rows = []
        for k, t in enumerate(times):
            y = np.array(self.outputs_fn(x, z, p)).ravel()
            outputs = dict(zip(self.output_names, y.tolist()))
            u = self.commands(p, controller(t, outputs))
            rows.append([t, *y, *u])
            if k == len(times) - 1:
                break
            if np.any(u != p[self.i_inputs]):
                p = p.copy()
                p[self.i_inputs] = u
                z = self.ev.z_at(x, p, guess=z)
            if self.modes:
                x, z, p = self.modes.advance(x, z, p, t, times[k + 1] - t)
            else:
                x, z = self._advance(x, z, p, times[k + 1] - t, t)
        return dict(zip(self.traces, np.array(rows).T))


def sample_times(rate: float, stop_time: float) -> np.ndarray:
    if not rate > 0 or not stop_time > 0:
        raise EveryCalcError(f"the rate ({rate:g} Hz) and the stop time ({stop_time:g} s) must be greater than 0.")
    n = int(round(stop_time * rate))
    if abs(n / rate - stop_time) > 1e-9 * stop_time:
        raise EveryCalcError(f"stop time {stop_time:g} s is not a whole number of samples at {rate:g} Hz.")
    return np.arange(n + 1) / rate


def checked_duty(value) -> float:
    duty = float(value)
    if not -1 <= duty <= 1:
        raise EveryCalcError(f"the controller returned a duty cycle of {duty:g}; it must be in [-1, 1].")
    return duty


def checked_input(dae, u, value) -> float:
    """A push from outside, in its parameter's range."""
    v, bounds = float(value), dae.p_checks[u.parameter].bounds
    if not bounds.holds(v):
        raise EveryCalcError(f"the controller returned {u.name} = {v:g}; it must be "
                             f"{bounds.text(dae.units.get(u.parameter, '1'))}.")
    return v
