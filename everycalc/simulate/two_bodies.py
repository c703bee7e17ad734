"""A drive side and a load joined by a friction clamp (FrictionClampBetweenBodies): two bodies.

With the motors' rotors behind a traction clamp the flat DAE keeps two speeds, the
rotors' and the load's (reduction lumps bodies only through ideal constraints).  The
studies read a mechanism's state as its target body's position and speed; here is what
they need besides:
  - the state at a speed with every such clamp gripping (the steady state's loaded
    speed, the probe at half the free speed): the other bodies' speeds then follow the
    target's through the clamps, a linear system solved once, symbolically;
  - the slip a clamp's law holds at zero while it grips, slip + T*der(slip): zero at rest
    and gripping, positive from rest where the drive breaks the wheel loose (a slip speed
    alone is zero at rest either way);
  - the wheel's speed: the drive side's at the clamp, carried to the body as if it gripped
    (a drivetrain's rim speed, which runs ahead of the ground while it slips).
A mechanism without such a clamp gets None from each, and its studies are as before.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .. import components as c
from .fast_call import Buffered


def clamps_between_bodies(mech) -> list[str]:
    """The FrictionClampBetweenBodies (and latched ones: components/slip.py) of the mechanism, by name."""
    return [n for n, comp in mech.system.components.items()
            if isinstance(comp, (c.FrictionClampBetweenBodies, c.SlipLatchClampBetweenBodies))]


def slip_speed(dae, clamp: str) -> ca.SX:
    """flange_a's speed minus flange_b's, in the DAE's states."""
    return dae.expr(f"{clamp}.flange_a.w") - dae.expr(f"{clamp}.flange_b.w")


def held_slip(dae, clamp: str) -> ca.SX:
    """slip + T*der(slip), the slip the clamp's law holds at zero while it grips; der(slip)
    along the DAE (the speeds are functions of the states alone)."""
    slip = slip_speed(dae, clamp)
    return slip + dae.expr(f"{clamp}.grip_time") * ca.mtimes(ca.jacobian(slip, dae.xs), dae.odes)


def grip_function(dae, i_pos: int, i_speed: int, clamps: list[str]) -> ca.Function | None:
    """(position, speed, p) -> x: the target body at that position and speed, every other
    state at its start value but the speeds the clamps tie to it, gripping (each clamp's
    slip speed zero).  None without clamps, or where the clamps do not fix those speeds
    (then the other bodies stay at rest, as before)."""
    if not clamps:
        return None
    position, speed = ca.SX.sym("position"), ca.SX.sym("speed")
    slips = ca.vertcat(*[slip_speed(dae, k) for k in clamps])
    tied = [j for j in range(len(dae.x)) if j not in (i_pos, i_speed) and ca.depends_on(slips, dae.x[j])]
    if len(tied) != len(clamps):
        return None
    u = ca.SX.sym("u", len(tied))
    x = [ca.SX(v) for v in dae.x0]
    x[i_pos], x[i_speed] = position, speed
    for k, j in enumerate(tied):
        x[j] = u[k]
    x = ca.vertcat(*x)
    r = ca.substitute(slips, dae.xs, x)
    jac = ca.jacobian(r, u)
    if ca.depends_on(jac, u):
        return None     # a clamp's speeds not linear in the states: no such transmission here
    solved = -ca.solve(jac, ca.substitute(r, u, ca.DM.zeros(len(tied))))
    return ca.Function("gripping", [position, speed, dae.ps], [ca.substitute(x, u, solved)])


class WheelSpeed:
    """(X, p) -> the wheel's speed at each column of the states X: the drive side's speed at
    the target body's clamp, in the body's units (m/s for a drivetrain: the rim speed).

    The rim's speed is a flange's speed scaled, affine in the states: its coefficients at p
    are evaluated once, not the function at each of a run's samples (a CasADi map over a
    run's 1000 samples cost 12 ms, more than the compiled run of the rotors behind a slip
    latch itself).  Where it is not affine, the map."""

    def __init__(self, dae, rim):
        self.fn = ca.Function("wheel_speed", [dae.xs, dae.ps], [rim])
        slope = ca.jacobian(rim, dae.xs)
        # through its buffer (fast_call.py): CasADi's own call cost 45 us of a 600 us compiled run
        self.affine = None if ca.depends_on(slope, dae.xs) else Buffered(ca.Function(
            "wheel_speed_affine", [dae.ps], [ca.densify(slope), ca.substitute(rim, dae.xs, ca.SX.zeros(dae.xs.shape))]))

    def __call__(self, X: np.ndarray, p) -> np.ndarray:
        if self.affine is not None:
            slope, offset = self.affine(p)
            return slope.ravel() @ np.asarray(X, dtype=float) + float(offset[0, 0])
        return np.array(self.fn.map(X.shape[1])(X, p)).ravel()


def wheel_speed_function(mech) -> WheelSpeed | None:
    """The wheel's speed of the states (WheelSpeed); None where the target body's clamp joins
    no two bodies."""
    body, dae = mech.body, mech.dae
    if body.clamp is None or body.clamp not in clamps_between_bodies(mech):
        return None
    return WheelSpeed(dae, dae.expr(f"{body.clamp}.flange_a.w") * body.free_speed / body.clamp_speed)


# The rotors' inertia as fractions of the file's, for the figures of a body held at rest
# (the stall load: the effort that holds it there).  Held, nothing accelerates, so no inertia
# enters them; the DAE takes the limit as the rotors all but vanish.  Whether the held wheel
# slips is asked at the first (a rotor's share of the effort 1e-6 of its own); gripping, the
# effort at the second, where the rotors' share is 1e-15 of theirs.  (Slipping, the effort is
# the clamp's cap whatever the rotor, but the law's argument grows as the rotor shrinks and
# its rounding with it: 4e-11 of the cap at the first.)
HELD_ROTOR = (1e-6, 1e-15)


def held_at_rest(ev, p, z_rest, slips):
    """(outputs, p, z) of the target body held at rest: the outputs at rest where no motor has
    a rotor, or where the wheel slips at rest already (``slips(outputs)``: held, it slips the
    more); else at p with the rotors' inertia scaled by HELD_ROTOR, so that the drive passes
    its whole effort to the body, or to the clamp's cap where that is less."""
    rest = ev.at(ev.state(), p, z_rest)
    names = ev.dae.p_names
    rotors = [names.index(f"{m.component}.rotor_inertia") for m in ev.mech.roles.motors
              if f"{m.component}.rotor_inertia" in names]
    if not rotors or slips(rest):
        return rest, p, z_rest
    for fraction in HELD_ROTOR:
        q = np.array(p, dtype=float)
        q[rotors] *= fraction
        z = ev.z_at_rest(q)
        out = ev.at(ev.state(), q, z)
        if slips(out):
            break
    return out, q, z


def slipping_current(ev, p, z_guess) -> float | None:
    """The motor current with the body held and the wheel slipping at its cap: the drive
    side runs, as it does with a massless drive, at the speed where its effort is the
    clamp's cap (its acceleration zero), a root in that one speed between rest and the
    motors' free speed there.  None where the drive side is not one speed of its own."""
    if ev.gripping is None:
        return None
    base = ev.state()
    tied = [j for j in range(len(base)) if j not in (ev.i_pos, ev.i_speed)]
    if len(tied) != 1:
        return None
    j = tied[0]
    reach = float(np.array(ev.gripping(0.0, float(ev.free_fn(p)), p)).ravel()[j])   # its free speed

    def accel(w):
        x = base.copy()
        x[j] = w
        out = ev.at(x, p, guess=z_guess)
        return float(np.array(ev.ode_fn(x, out["z"], p)).ravel()[j]), out
    lo, hi = 0.0, 1.5 * reach
    a_lo, a_hi = accel(lo)[0], accel(hi)[0]
    if not (a_lo > 0 > a_hi):
        return None
    for _ in range(200):   # bisection: the drive's effort falls with its speed, the cap is flat
        mid = 0.5 * (lo + hi)
        a, out = accel(mid)
        lo, hi = (mid, hi) if a > 0 else (lo, mid)
        if hi - lo <= 1e-15 * hi:
            break
    return accel(0.5 * (lo + hi))[1]["motor_current"]
