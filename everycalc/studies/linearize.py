"""The linear model around an operating point, and WPILib's feedforward constants.

Around (x0, u0), with the input u the duty cycles (each controller's duty parameter,
one column of B and D per controller: ``duty_cycle`` for one, ``<controller>.duty_cycle``
for several, as the FMU names them) and z eliminated through the implicit function theorem on 0 = g(x, z, u),
dz/dx = -(g_z)^-1 g_x and dz/du = -(g_z)^-1 g_u, so
    A = f_x + f_z dz/dx,   B = f_u + f_z dz/du,
    C = h_x + h_z dz/dx,   D = h_u + h_z dz/du,
every partial by CasADi's AD of the flat DAE, with h the outputs position, speed,
motor current (per motor), supply current and bus voltage (of each target's body,
its motors and their controller).  ``B_volts`` is B per volt of the commanded
terminal voltage duty x bus, the bus held at its value at the point: each column
divided by its controller's bus voltage (the battery's sag under the change is in B).
The feedforward constants are of one target's body in its own controller's terminal
voltage, every other controller's duty held (``feedforward(mech, target=NAME)``,
``feedforwards``); where two controllers drive one body they are not defined, and said so.

A limit that holds (a current limit at rest, traction slipping) makes some entries
exactly zero in the seed's kinked model; the smooth corner leaves them at ~1e-14
of their size.  Each entry is compared with the same entry with the limits lifted
(their parameters x1000): below 1e-6 of it, it is the limit's zero and is reported
as 0, with a note saying which limit holds.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from ..components import Friction, RotaryFriction, Spring
from ..errors import EveryCalcError
from ..mechanism import Mechanism
from ..simulate import LoopRoots
from .design import parameters

CURRENT_LIMIT = "the current limit holds the motor current"
SUPPLY_LIMIT = "the supply current limit holds the supply current"
TRACTION_LIMIT = "the wheels slip at the traction limit"
LIFT, ZERO_BELOW = 1e3, 1e-6


@dataclass
class LinearModel:
    """d(dx)/dt = A dx + B du, dy = C dx + D du around one operating point, SI: x the
    states (``states``: position [m or rad], speed [m/s or rad/s]), u the duty cycles [1]
    (``inputs``, one per controller), y the ``outputs`` (per target: position, speed,
    motor current [A per motor], supply current [A, battery total], bus voltage [V]);
    each entry in its row's unit per its column's (A in 1/s between a position and its
    speed, B per unit duty)."""
    label: str
    at: dict[str, float]                # the point: position [m or rad], speed [m/s or rad/s]
    states: list[str]
    outputs: list[str]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    bus_voltage: float                  # V at the point (B_volts = B / bus_voltage: per volt of duty x bus)
    xdot: np.ndarray                    # der(x) at the point: zero only at an equilibrium
    notes: list[str] = field(default_factory=list)
    inputs: tuple[str, ...] = ("duty_cycle",)
    bus_voltages: tuple[float, ...] = ()   # V at each input's controller (several); () for one: bus_voltage

    @property
    def _per_volt(self) -> np.ndarray:
        return np.array(self.bus_voltages or (self.bus_voltage,))

    @property
    def B_volts(self) -> np.ndarray:
        return self.B / self._per_volt

    @property
    def D_volts(self) -> np.ndarray:
        return self.D / self._per_volt

    @property
    def eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    @property
    def time_constants(self) -> list[float | None]:
        """-1/Re(lambda) for each decaying mode; None for one that does not decay."""
        return [float(-1 / ev.real) if ev.real < 0 else None for ev in self.eigenvalues]

    @property
    def input_has_no_effect(self) -> bool:
        return not np.any(self.B)


class Linearizer:
    """The Jacobians of a mechanism's flat DAE, built once; numbers at any point."""

    def __init__(self, mech: Mechanism):
        dae, roles = mech.dae, mech.roles
        if not roles.controllers:
            raise EveryCalcError(f"{mech.name} has no motor controller, whose duty a linearization is in.")
        for ctl in roles.controllers:
            if ctl.duty not in dae.p_names:
                raise EveryCalcError(f"{mech.name} has no {ctl.duty} parameter to linearize in.")
        self.mech, self.dae, self.ev = mech, dae, LoopRoots(mech)
        one = len(roles.controllers) == 1
        self.inputs = tuple("duty_cycle" if one else f"{c.component}.duty_cycle" for c in roles.controllers)
        self.k_inputs = [dae.p_names.index(c.duty) for c in roles.controllers]
        # The limits a linearisation lifts to see what each holds: parameter -> why
        self.limits = {c.current_limit: CURRENT_LIMIT for c in roles.controllers if c.current_limit} | {
            k: CURRENT_LIMIT for c in roles.controllers for k in (c.smart_limits or ())[1:2]} | {
            c.supply_current_limit: SUPPLY_LIMIT for c in roles.controllers if c.supply_current_limit} | {
            f"{b.clamp}.friction_coefficient": TRACTION_LIMIT for b in roles.targets if b.clamp}
        self.outputs = []
        for body in roles.targets:
            motor, ctl = roles.drive_of(body)
            self.outputs += [body.position, body.speed, motor.current] + (
                [ctl.supply_current, ctl.bus] if ctl else [])
        # after the outputs in h: each controller's terminal voltage (the feedforward's), then its bus
        self.extra = [c.terminal for c in roles.controllers] + [c.bus for c in roles.controllers]
        self.bodies = [(dae.x_names.index(b.position), dae.x_names.index(b.speed),
                        ca.Function("free", [dae.ps], [b.free_speed])) for b in roles.targets]

    @property
    def n_out(self) -> int:
        return len(self.outputs)

    @cached_property
    def jacobians(self) -> ca.Function:
        """(x, z, p) -> f_x, f_z, f_u, g_x, g_z, g_u, h_x, h_z, h_u, h, der(x); h ends with each
        controller's terminal voltage (for the feedforward) and bus voltage, after the outputs."""
        dae = self.dae
        u = ca.vertcat(*[dae.p[k] for k in self.k_inputs])
        h = ca.vertcat(*[dae.expr(n) for n in self.outputs + self.extra])
        parts = []
        for e in (dae.odes, dae.algs, h):
            parts += [ca.jacobian(e, dae.xs), ca.jacobian(e, dae.zs), ca.jacobian(e, u)]
        return ca.Function("lin", [dae.xs, dae.zs, dae.ps], parts + [h, dae.odes])

    def state(self, position: float = 0.0, speed: float = 0.0) -> np.ndarray:
        """The state with the target's body at ``position`` and ``speed``; with several
        targets, every body at rest at its start (a point elsewhere: ``at(x=...)``)."""
        x = np.array(self.dae.x0, dtype=float)
        if len(self.bodies) != 1 and (position or speed):
            raise EveryCalcError("a point by position and speed needs a mechanism with one target; this one has "
                                 f"{len(self.bodies)}: give the whole state.")
        for i_pos, i_speed, _ in self.bodies:
            x[i_pos], x[i_speed] = position, speed
        return x

    def raw(self, x: np.ndarray, p: np.ndarray, z: np.ndarray | None = None):
        """A, B, C, D (C and D with the terminal and bus voltages' rows last), h and der(x) at (x, p)."""
        z = self.ev.z_continued(x, p) if z is None else z
        fx, fz, fu, gx, gz, gu, hx, hz, hu, h, xdot = (np.array(m, dtype=float) for m in self.jacobians(x, z, p))
        if self.dae.z:
            dzdx, dzdu = -np.linalg.solve(gz, gx), -np.linalg.solve(gz, gu)
        else:
            dzdx, dzdu = np.zeros((0, len(x))), np.zeros((0, len(self.k_inputs)))
        return fx + fz @ dzdx, fu + fz @ dzdu, hx + hz @ dzdx, hu + hz @ dzdu, h.ravel(), xdot.ravel()

    def lifted(self, p: np.ndarray, which: list[str] | None = None) -> np.ndarray:
        """p with the limits (all, or ``which``) lifted out of reach."""
        q = p.copy()
        for name in which if which is not None else self.limits:
            if name in self.dae.p_names:
                q[self.dae.p_names.index(name)] *= LIFT
        return q

    def at(self, position: float = 0.0, speed: float = 0.0, p: np.ndarray | None = None,
           label: str = "", x: np.ndarray | None = None) -> LinearModel:
        """The linear model at the target's body's ``position`` and ``speed`` (one target), or
        at the whole state ``x``."""
        p = self.dae.parameters() if p is None else p
        x = self.state(position, speed) if x is None else np.asarray(x, dtype=float)
        A, B, C, D, h, xdot = self.raw(x, p)
        n = self.n_out
        mats, notes = [A, B, C[:n], D[:n]], []
        for name, why in self.limits.items():
            if name not in self.dae.p_names:
                continue
            fa, fb, fc, fd = self.raw(x, self.lifted(p, [name]))[:4]
            ref = [fa, fb, fc[:n], fd[:n]]
            held = [np.abs(m) < ZERO_BELOW * np.abs(r) for m, r in zip(mats, ref)]
            if any(k.any() for k in held):
                mats = [np.where(k, 0.0, m) for m, k in zip(mats, held)]
                notes.append(f"{why} here: entries it makes zero are 0 (below {ZERO_BELOW:g} of their "
                             "value with the limit lifted)")
        buses = h[n + len(self.k_inputs):]
        several = len(self.k_inputs) > 1
        at = ({"position": position, "speed": speed} if len(self.bodies) == 1
              else dict(zip(self.dae.x_names, map(float, x))))
        model = LinearModel(label, at, self.dae.x_names, self.outputs, *mats, bus_voltage=float(buses[0]),
                            xdot=xdot, notes=notes, inputs=self.inputs,
                            bus_voltages=tuple(map(float, buses)) if several else ())
        for name, k in zip(self.inputs, self.k_inputs):
            duty = p[k]
            if abs(duty) == 1 and not model.input_has_no_effect:
                model.notes.append(f"{'the duty cycle' if not several else name} is at its limit {duty:g}: B and "
                                   "D are for a move back from it (the terminal voltage cannot pass the bus voltage)")
        if model.input_has_no_effect:
            model.notes.append("the duty cycle has no effect on the motion here: B = 0")
        for i_pos, i_speed, free_fn in self.bodies:
            free = float(free_fn(p))
            if abs(xdot[i_speed]) > 1e-9 * (abs(A[i_speed, i_speed]) * free + np.max(np.abs(B[i_speed]))):
                model.notes.append(f"the mechanism accelerates here (der({self.dae.x_names[i_speed]}) = "
                                   f"{xdot[i_speed]:.6g}): the model is of deviations along that motion")
        return model


def default_points(mech: Mechanism, *, p: np.ndarray | None = None,
                   **overrides: float) -> list[tuple[str, float, float]]:
    """At rest at the start, and at the loaded speed (when the mechanism has one), at the
    file's values with ``overrides`` by name (checked as in a file)."""
    from ..simulate import steady_state

    points = [("at rest at the start", 0.0, 0.0)]
    if len(mech.roles.targets) != 1:   # each body's loaded speed is the steady state's with one target
        return points
    loaded = steady_state(mech, p=parameters(mech.dae, p, overrides)).loaded_speed
    if loaded:
        points.append(("at the loaded speed", 0.0, loaded))
    return points


def linearize(mech: Mechanism, points: list[tuple[str, float, float]] | None = None, *,
              p: np.ndarray | None = None, **overrides: float) -> list[LinearModel]:
    """The linear model at each (label, position [m or rad], speed [m/s or rad/s]); by
    default ``default_points``; at the file's values with ``overrides`` by name (a
    parameter or a file's key, checked as a value in a file is; ``p``: a vector a study
    already made with ``dae.parameters``)."""
    lin = Linearizer(mech)
    p = parameters(mech.dae, p, overrides)
    return [lin.at(pos, speed, p, label) for label, pos, speed in (points or default_points(mech, p=p))]


@dataclass
class Feedforward:
    """WPILib's feedforward constants: V = kS*sgn(v) + kG [* cos(angle) for an arm] + kV*v + kA*a,
    in the units ``units`` names (V*s/m or V*s/rad ...)."""
    kind: str            # "simple", "elevator" (a constant load: gravity, a resisting force) or "arm"
    kS: float            # V
    kV: float            # V per m/s or per rad/s
    kA: float            # V per m/s^2 or per rad/s^2
    kG: float            # V
    units: dict[str, str]
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"kind": self.kind, "kS": self.kS, "kV": self.kV, "kA": self.kA, "kG": self.kG,
                "units": self.units, "notes": self.notes}


def _one_controller_moves(mech: Mechanism, lin: Linearizer, body, j: int, raw) -> None:
    """Refuse where another controller's duty moves the body at a constant terminal voltage of
    its own controller j: da/du_o - (da/du_j) (dV_j/du_o) / (dV_j/du_j) = 0 for every other o,
    within 1e-9 of da/du_j (what a bus shared through a resistance leaves: rounding)."""
    A, B, C, D, h, xdot = raw
    k, t = mech.dae.x_names.index(body.speed), lin.n_out + j
    for o, other in enumerate(mech.roles.controllers):
        if o == j:
            continue
        moved = B[k, o] - B[k, j] * D[t, o] / D[t, j]
        if abs(moved) > 1e-9 * abs(B[k, j]):
            raise EveryCalcError(
                f"{body.component} is driven by {mech.roles.controllers[j].component} and, at a constant terminal "
                f"voltage of that controller, moved by {other.component}'s duty too: the feedforward constants "
                f"of one controller are not defined for it (the linear models give each controller's column).")


def _coulomb_levels(mech: Mechanism) -> list[str]:
    """The parameters that are Coulomb friction levels on the mechanism's bodies."""
    return [f"{comp.name}.coulomb_friction" for comp in mech.system.components.values()
            if isinstance(comp, (Friction, RotaryFriction)) and comp.sticks]


CONVENTION = ("the gearbox efficiency multiplies the whole output torque (seed eq 3), the back-EMF part "
              "too, so kV = {kv} carries no 1/eta; kA and kG do")


def feedforwards(mech: Mechanism, *, p: np.ndarray | None = None, **overrides: float) -> dict[str, Feedforward]:
    """Each target's feedforward constants (``feedforward``), by the target's name."""
    return {b.target.name or b.target.variable: feedforward(mech, p=p, target=b.target.name or b.target.variable,
                                                            **overrides) for b in mech.roles.targets}


def _body(mech: Mechanism, target: str | None):
    """The target's body a feedforward is of: the only one, or the one named."""
    bodies = mech.roles.targets
    names = [b.target.name or b.target.variable for b in bodies]
    if target is None:
        if len(bodies) != 1:
            raise EveryCalcError(f"the feedforward constants are each target's: name one of {', '.join(names)} "
                                 f"(feedforward(mech, target=NAME), or feedforwards(mech) for all).")
        return bodies[0]
    if target not in names:
        raise EveryCalcError(f"feedforward target {target!r} is not a target of {mech.name}; its targets: "
                             f"{', '.join(names)}.")
    return bodies[names.index(target)]


def feedforward(mech: Mechanism, *, p: np.ndarray | None = None, target: str | None = None,
                **overrides: float) -> Feedforward:
    """The voltage the motors need, from the model: with a = (V - kG - kV*v)/kA at the terminal
    voltage V, kA = 1/(da/dV) and kV = -kA*(da/dv at constant V), each from the linearization
    in the duty cycle (the battery's sag cancels: both derivatives carry it); kG is the voltage
    that holds the load at rest (for an arm, the cos coefficient: held horizontal minus held
    vertical).  The limits are lifted: the constants describe the motors and the mechanism.
    At the file's values with ``overrides`` by name (checked as in a file; ``p``: a vector
    a study already made with ``dae.parameters``).

    With several controllers, the constants are of one target's body (``target``, by its name)
    in the terminal voltage of the controller driving it, every other controller's duty held
    at its value and every other body at rest at its start: on a shared battery the others'
    currents sag the bus, but a and V are the body's and its own motors', so the sag cancels
    as it does for one.  Where another controller's duty moves the body at a constant terminal
    voltage of its own (two controllers driving one body), one controller's constants are not
    defined, and that is said."""
    body = _body(mech, target)
    roles = mech.roles
    motor, ctl = roles.drive_of(body)
    if ctl is None:
        raise EveryCalcError(f"{motor.component}: no controller drives these motors, so {body.component} has no "
                             f"feedforward constants; connect a controller's out_p to {motor.component}.p.")
    j = roles.controllers.index(ctl)
    lin = Linearizer(mech)
    dae = mech.dae
    p = lin.lifted(parameters(dae, p, overrides))
    k, i_pos = dae.x_names.index(body.speed), dae.x_names.index(body.position)
    t = lin.n_out + j   # h's row of the controller's terminal voltage

    def rest(position: float) -> np.ndarray:
        x = np.array(dae.x0, dtype=float)   # every other body at rest at its start
        for b in roles.targets:
            x[dae.x_names.index(b.position)], x[dae.x_names.index(b.speed)] = 0.0, 0.0
        x[i_pos] = position
        return x

    def at_rest(position: float, q: np.ndarray = p) -> tuple[float, float, float]:
        A, B, C, D, h, xdot = lin.raw(rest(position), q)
        a_v, a_d, v_v, v_d = A[k, k], B[k, j], C[t, k], D[t, j]
        k_a = v_d / a_d
        return k_a, -(a_v * v_d - a_d * v_v) / a_d, h[t] - k_a * xdot[k]

    _one_controller_moves(mech, lin, body, j, lin.raw(rest(0.0), p))
    v_scale = abs(lin.raw(rest(0.0), p)[4][t])

    def volts(v: float) -> float:
        """Below 1e-9 of the terminal voltage, a hold voltage is the smooth limits' rounding."""
        return 0.0 if abs(v) <= 1e-9 * v_scale else float(v)

    # kS, the Coulomb friction's part: the hold voltage at the edge of moving is linear in its
    # levels (a force or torque through the drive), so twice what halving them takes off.
    coulomb = [dae.p_names.index(n) for n in _coulomb_levels(mech) if n in dae.p_names]
    halved = p.copy()
    halved[coulomb] *= 0.5

    def coulomb_volts(position: float) -> float:
        return 2 * (at_rest(position)[2] - at_rest(position, halved)[2]) if coulomb else 0.0

    k_a, k_v, hold = at_rest(0.0)
    k_s = volts(coulomb_volts(0.0))
    hold = volts(hold - k_s)
    rotary = body.kind == "rotary"
    units = {"kS": "V", "kV": "V*s/rad" if rotary else "V*s/m", "kA": "V*s^2/rad" if rotary else "V*s^2/m",
             "kG": "V"}
    notes = [CONVENTION.format(kv="V_nom*G/w_free" if rotary else "V_nom*G/(r*w_free)")]
    if body.start_angle is not None:
        start = p[dae.p_names.index(body.start_angle)]
        k_s = volts(coulomb_volts(-start))
        horizontal, vertical = (volts(at_rest(a)[2] - k_s) for a in (-start, np.pi / 2 - start))
        if vertical:
            notes.append(f"a constant resisting torque needs {vertical:.6g} V at every angle; ArmFeedforward has "
                         "no term for it (add it to kS for motion forwards)")
        return Feedforward("arm", float(k_s), float(k_v), float(k_a), horizontal - vertical, units, notes)
    if any(isinstance(comp, Spring) for comp in mech.system.components.values()):
        notes.append("the spring's force changes with position: kG is the voltage that holds the start position")
    if hold == 0.0 or rotary:
        if rotary and hold:
            notes.append(f"a constant resisting torque needs {hold:.6g} V at any speed; SimpleMotorFeedforward "
                         "has no term for it (add it to kS for motion forwards)")
        return Feedforward("simple", float(k_s), float(k_v), float(k_a), 0.0, units, notes)
    return Feedforward("elevator", float(k_s), float(k_v), float(k_a), hold, units, notes)
