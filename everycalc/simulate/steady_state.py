"""Steady-state figures: the spreadsheet calculators' numbers, from the same DAE.

Free speed is the seed's eq 23 (motor free speed through the gearing) at the
battery's EMF, the voltage the loaded speed runs from, with the motor's
nominal-voltage figure beside it; the others are solved from the full model at
the start position, so battery resistance, the current limit and traction are in
force, and the stall load says which of them caps it.
"""
from __future__ import annotations

import weakref
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from .. import components as c
from ..errors import EveryCalcError
from ..mechanism import Mechanism, back_drive
from .algebra import along_the_loop
from .evaluate import Evaluator, NoOperatingPoint, quiet
from .two_bodies import clamps_between_bodies, held_at_rest, slipping_current
from .interrupts import checked

# Past these the state at rest is on a cap: the wheels slip by more than this of the
# output's free speed, or the limit holds the terminal voltage this far under duty x bus
# (a holding limit leaves the motors a few volts at most of a 12 V bus).
SLIPPING = 1e-9
LIMITED = 1e-9

# What caps the stall load (JSON ``stall_load_by``).
CAPS = ("motors", "current_limit", "traction")


@dataclass
class SteadyState:
    """SI figures; speeds in m/s or rad/s, loads in N or N*m, currents per motor in A.

    ``free_speed`` is at the battery's EMF, ``free_speed_nominal`` at the motor's
    nominal voltage; ``adjusted_speed`` (JVN's SLC x free speed) is None for a
    rotary mechanism, where the SLC's drivetrain losses do not apply.
    ``stall_load_by`` is one of CAPS.  ``arm_start_angle`` (rad above horizontal,
    None without an arm) is where the figures are taken; not a figure of its own,
    so ``as_dict`` leaves it out as it does the notes.  A figure that does not exist
    (no running speed; no operating point at rest, the bus collapsed) is None, and
    ``notes`` say why.
    """
    free_speed: float                           # m/s or rad/s, at the battery's EMF
    free_speed_nominal: float                   # m/s or rad/s, at the motor's nominal voltage
    adjusted_speed: float | None                # m/s, JVN's SLC x free speed
    loaded_speed: float | None                  # m/s or rad/s, where the load balances the drive
    loaded_current: float | None                # A per motor, there
    stall_load: float | None                    # N or N*m, the drive's effort at rest
    stall_load_by: str | None                   # what caps it, one of CAPS
    traction_limited_current: float | None      # A per motor, where traction caps the stall load
    arm_start_angle: float | None = None        # rad above horizontal
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("notes")
        d.pop("arm_start_angle")
        return d


@checked   # Ctrl-C that CasADi swallowed: no figure returned (interrupts.py)
@quiet
def steady_state(mech: Mechanism, *, p: np.ndarray | None = None, check: bool = True, _ev: Evaluator | None = None,
                 **overrides: float) -> SteadyState:
    """The steady-state figures, SI, at the file's values with ``overrides`` by name (a
    parameter or a file's key: ``steady_state(mech, **{"battery.voltage": 11})`` in a template file), each
    checked as a value in a mechanism file is, as for every study.

    Internal keywords, for a study that calls this one: ``p``, a vector it already made
    with ``dae.parameters(...)`` (checked the same way unless ``check`` is False: a
    finite difference steps just outside a range on purpose, as Simulator.run allows),
    and ``_ev``, the Evaluator it already has (a sweep's, saving its build a point)."""
    ev = _ev or Evaluator(mech)
    if p is None:
        p = mech.dae.parameters(**overrides)
    elif overrides:
        raise EveryCalcError(f"give either a parameter vector p or overrides by name "
                             f"({', '.join(overrides)}), not both.")
    else:
        p = mech.dae.checked(p) if check else np.asarray(p, dtype=float)
    value = dict(zip(mech.dae.p_names, p))
    nominal, free = float(ev.free_fn(p)), free_speed_at_emf(ev, p)
    adjusted = mech.speed_loss_constant * free if mech.kind == "linear" else None
    start_angle = value.get(mech.body.start_angle)
    try:
        z_rest = ev.z_at_rest(p)
    except NoOperatingPoint as e:
        return SteadyState(free, nominal, adjusted, None, None, None, None, None, start_angle, [f"{e} at rest"])
    accel_at_rest = ev.at(ev.state(), p, z_rest)["accel"]
    # The stall figures are those of the body held at rest: no rotor inertia takes a share of
    # the drive's effort there (two_bodies.held_at_rest; at rest itself where no motor has one).
    # Behind a clamp after a direction-aware gearbox, they are its seed's twin's (held_evaluator).
    held_ev, held_p = held_evaluator(ev, p)
    try:
        held_z = z_rest if held_ev is ev else held_ev.z_at_rest(held_p)
    except NoOperatingPoint as e:
        return SteadyState(free, nominal, adjusted, None, None, None, None, None, start_angle, [f"{e} at rest"])
    stall, p_held, z_held = held_at_rest(held_ev, held_p, held_z, lambda out: mech.traction and out["slip"] > SLIPPING)
    by = _stall_cap(held_ev.mech, held_ev, p_held, z_held, stall)
    notes = []
    traction_current = None
    if by == "traction":   # with the drive side a body, held, it spins at the speed where its effort is the cap
        traction_current = (slipping_current(held_ev, held_p, held_z) if held_ev.gripping is not None
                            else stall["motor_current"])
    if mech.traction and by == "current_limit":
        notes.append("traction never limits: the current limit keeps the drive under the traction limit")
    elif mech.traction and by == "motors":
        notes.append("traction never limits: the motors stall before the wheels slip")

    loaded, loaded_current = None, None
    try:
        loaded = running_speed(ev, p, free, accel_at_rest, z_rest)
        if loaded is None:
            notes.append("the load keeps accelerating the mechanism: no running speed")
        elif loaded == 0.0:
            notes.append("the load is at or above the stall load: the drive cannot move it forward (no running speed)")
        else:
            loaded_current = ev.at(ev.state(speed=loaded, p=p), p, guess=z_rest)["motor_current"]
    except NoOperatingPoint as e:
        notes.append(f"no running speed: {e} before the load balances the drive")
    if ca.depends_on(mech.dae.odes, mech.dae.expr(mech.position)):
        notes.append("the load changes with position: loaded speed and current are at the start position")
    return SteadyState(free, nominal, adjusted, loaded, loaded_current, stall["effort"], by, traction_current,
                       start_angle, notes)


def held_evaluator(ev, p):
    """(the Evaluator, p) the figures of the body held at rest are solved by: ``ev`` and ``p``, or
    where rotors are behind a clamp after a direction-aware gearbox, its seed's twin's
    (back_drive.seed_twin, built once per Evaluator) at ``p``'s values by name.  Held, the drive
    pushes, where the two laws are one (G*eta*tau_in); but the direction-aware law keeps the
    gearbox's input torque an unknown of the loop, which the seed's eliminates, and as the rotors
    all but vanish (two_bodies.HELD_ROTOR) it is lost to rounding: at 1e-10 of a pushed
    drivetrain's 1e-5 kg*m^2 rotors Newton found no operating point, and at 1e-15 of 1e-4 kg*m^2
    the wheel held a slip of 2e-4 (rounding: "slipping" at 154.8 N under a 980 N cap).  A mechanism with no
    file to build it from (one built in code) keeps its own, and so does one target of several
    (its twin would be the whole file's, on its battery with the others: simulate/several.py)."""
    if type(ev) is not Evaluator or len(ev.mech.roles.targets) != 1 or not clamps_between_bodies(ev.mech) \
            or not any(isinstance(comp, c.LossyGearbox) for comp in ev.mech.system.components.values()):
        return ev, p
    if not hasattr(ev, "_seed_twin"):
        source, ev._seed_twin = back_drive.seed_twin(ev.mech), None
        if source is not None:
            with back_drive.building("seed"):
                ev._seed_twin = Evaluator(Mechanism.from_dict(source[0], si=source[1], components=source[2]))
    twin = ev._seed_twin
    if twin is None:
        return ev, p
    values = dict(zip(ev.dae.p_names, np.asarray(p, dtype=float)))
    return twin, np.array([values.get(n, v) for n, v in zip(twin.dae.p_names, twin.dae.p_values)])


def free_speed_at_emf(ev: Evaluator, p) -> float:
    """The free speed at the battery's EMF.  The motor's speed is proportional to its
    terminal voltage: the loaded speed runs from the EMF, so the free speed it is read
    against (and bracketed by: loaded_point) does too."""
    names, mech = ev.dae.p_names, ev.mech
    return float(ev.free_fn(p)) * p[names.index(mech.supply.emf)] / p[names.index(mech.motor.nominal_voltage)]


def _stall_cap(mech: Mechanism, ev: Evaluator, p, z_rest, stall) -> str:
    """What caps the drive's effort at rest: the wheels slipping (traction), the
    limit holding the motors' voltage under the bus (current_limit), or neither
    (the motors' own stall current, through the battery's resistance)."""
    if mech.traction and stall["slip"] > SLIPPING:
        return "traction"
    if mech.controller.current_limit in mech.dae.p_names:
        v_out, v_full = (float(v) for v in np.array(_voltages(ev)(ev.state(), z_rest, p)).ravel())
        if v_full - v_out > LIMITED * abs(v_full):
            return "current_limit"
    return "motors"


_VOLTAGES: "weakref.WeakKeyDictionary[Evaluator, ca.Function]" = weakref.WeakKeyDictionary()


def _voltages(ev: Evaluator) -> ca.Function:
    """(x, z, p) -> (terminal voltage, duty x bus voltage): a limit holds where the first
    is under the second.  Built once per evaluator (a sweep calls steady_state per point)."""
    if ev not in _VOLTAGES:
        dae, ctl = ev.dae, ev.mech.controller
        _VOLTAGES[ev] = ca.Function("voltages", [dae.xs, dae.zs, dae.ps], [ca.vertcat(
            dae.expr(ctl.terminal), dae.expr(ctl.duty) * dae.expr(ctl.bus))])
    return _VOLTAGES[ev]


def running_speed(ev: Evaluator, p: np.ndarray, free: float, accel_at_rest: float, z_rest) -> float | None:
    """Running speed: where the acceleration at the start position falls to zero (see
    loaded_point); 0.0 where the drive does not accelerate at rest, None where it never stops."""
    return loaded_point(ev, p, free, accel_at_rest, z_rest)[0]


def loaded_point(ev: Evaluator, p: np.ndarray, free: float, accel_at_rest: float, z_rest):
    """(running speed, z there): the root of the acceleration at the start position, the
    one definition every study uses; (0.0, z_rest) where the drive does not accelerate at
    rest, (None, None) where it still accelerates at 2^60 x 1.5 free speeds.

    The drive's output falls with speed (motor curve, flat at a current limit or a
    traction cap), so the acceleration is monotone: bracketed from 1.5 free speeds
    (doubled while the drive still accelerates), the root is found by Newton's method
    with da/dv along the loop, bisecting wherever a step leaves the bracket (the corners
    and flat stretches where Newton alone would stall): 2 to 3 evaluations on the bundled
    models (the acceleration all but linear in v), where bisection alone took 45.  Ends where a step moves v by under 4e-15 of it, or the bracket is
    under 1e-13 of it (then its middle).  NoOperatingPoint passes through.
    """
    if accel_at_rest <= 0:
        return 0.0, z_rest

    def accel(v):
        # z from z at rest every time, never from the point before: past the free speed the
        # drive regenerates, and chained from there Newton lands on a steady state of the
        # wrong branch (a loaded speed 1.5x the free speed: tests/property, "wrong steady branch").
        out = ev.at(ev.state(speed=v, p=p), p, guess=z_rest)
        return out["accel"], out["z"]
    lo, hi = 0.0, 1.5 * free
    for _ in range(60):
        a, z = accel(hi)
        if a < 0:
            break
        lo, hi = hi, 2 * hi
    else:
        return None, None
    v, slope_fn = hi, _accel_slope(ev)  # a and z are the bracket's end's
    for _ in range(100):
        lo, hi = (v, hi) if a > 0 else (lo, v)
        slope = float(np.array(slope_fn(ev.state(speed=v, p=p), z, p)).ravel()[0])
        newton = v - a / slope if slope < 0 else np.nan
        v_new = newton if lo <= newton <= hi else 0.5 * (lo + hi)
        if abs(v_new - v) <= 4e-15 * v:
            return v_new, z
        if hi - lo <= 1e-13 * hi:
            break
        v = v_new
        a, z = accel(v)
    v = 0.5 * (lo + hi)
    return v, accel(v)[1]


_SLOPES: "weakref.WeakKeyDictionary[Evaluator, ca.Function]" = weakref.WeakKeyDictionary()


def _accel_slope(ev: Evaluator) -> ca.Function:
    """(x, z, p) -> da/dv at the start position, z following v through 0 = alg."""
    if ev not in _SLOPES:
        dae = ev.dae
        slopes = along_the_loop(dae, dae.odes[ev.i_speed], dae.xs)
        if ev.gripping is None:
            slope = slopes[:, ev.i_speed]
        else:   # the other bodies' speeds follow v through the gripping clamps: dx/dv, constant
            v = ca.SX.sym("v")
            slope = ca.mtimes(slopes, ca.jacobian(ev.gripping(0.0, v, dae.ps), v))
        _SLOPES[ev] = ca.Function("accel_slope", [dae.xs, dae.zs, dae.ps], [slope])
    return _SLOPES[ev]
