"""Traction with static and kinetic friction: a friction clamp with a slip latch (Ether's
drivetrain model), as modes switched at events (components/modes.py, hybrid.py).

Two mode parameters: ``slipping`` (0 the wheel grips, 1 it slips) and ``slip_direction``
(+1 the drive side runs ahead, -1 behind).  Gripping, the law is FrictionClamp's (between two
bodies, its form in the accelerations below) with the static level mu_s*N*r: the two sides turn
together while the torque needed stays within it.  Slipping, the clamp passes the kinetic level,
tau = slip_direction * mu_k*N*r, whatever the speeds.  Each residual is
slipping*(slip law) + (1 - slipping)*(grip law), exact at 0 and 1.  The automaton
(mechanism/slip.py) switches them: grip -> slip where the law's trial torque (the torque
needed to grip: at zero slip, the drive's at the ground speed) passes mu_s*N*r; slip -> grip
where the two sides' speeds meet.  With the drive side massless its speed follows the kinetic
torque at once, so they meet where the drive's torque at the ground speed falls to mu_k*N*r;
with the rotors a body they meet when the ground catches the wheel up.

The grip law between two bodies is tau = clamp(tau + k*T*der(slip), -mu_s*N*r, mu_s*N*r),
slip = w_a - w_b: within the static level der(slip) = 0, the two sides' accelerations held
together (index one: tau is what the two bodies' equations need for it), and the slip keeps its
value at the switch into grip, which the caught_up event puts at zero to within its location.
Not FrictionClampBetweenBodies's slip + T*der(slip) = 0: its eigenvalue -1/T (-1000/s at the
default 1 ms) held the compiled loop's explicit steps to a few ms while it gripped, and its
departure from Coulomb's switch (the last T of a slip) does not arise here, the slip ending at
the event.  T (grip_time) only scales k (k*T the reduced inertia at the clamp: the law linear
in tau); a latch's figures do not depend on it.
"""
from ..errors import EveryCalcError
from .base import Bounds, Param, TwoFlange, smooth_clamp
from .rotational import FrictionClamp, FrictionClampBetweenBodies

COEFFICIENT = FrictionClamp.friction_coefficient.bounds


class _Latch(TwoFlange):
    static_friction_coefficient = Param("1", "static friction coefficient mu_s: the most it holds gripping",
                                        None, COEFFICIENT)
    kinetic_friction_coefficient = Param("1", "kinetic friction coefficient mu_k: what it passes slipping",
                                         None, COEFFICIENT)
    normal_force = FrictionClamp.normal_force
    radius = FrictionClamp.radius
    slope_scale = FrictionClamp.slope_scale
    slipping = Param("1", "mode: 0 the wheel grips, 1 it slips", 0.0, Bounds(0, 1))
    slip_direction = Param("1", "mode: +1 the drive side runs ahead while it slips, -1 behind", 1.0, Bounds(-1, 1))

    def __init__(self, name, **values):
        super().__init__(name, **values)
        self.tau = self.var("tau", "N*m", "torque transmitted through the interface")
        mu_s, mu_k = (self.param_values.get(k) for k in ("static_friction_coefficient", "kinetic_friction_coefficient"))
        if mu_s is not None and mu_k is not None and mu_k > mu_s:
            raise EveryCalcError(f"{name}.kinetic_friction_coefficient ({mu_k:g}) is above "
                                 f"{name}.static_friction_coefficient ({mu_s:g}); a sliding wheel holds at most "
                                 f"what a gripping one does: give a kinetic coefficient at or below the static one.")

    def speed_ratio(self):
        """flange_b's speed per unit of flange_a's while it grips."""
        return 1

    def levels(self):
        """(static, kinetic) torque levels, N*m."""
        n_r = self.normal_force * self.radius
        return self.static_friction_coefficient * n_r, self.kinetic_friction_coefficient * n_r

    def slip(self):
        """The slip in the grip law (FrictionClamp's: the slip speed)."""
        return self.flange_a.w - self.flange_b.w

    def trial(self):
        """The grip law's argument: the torque needed to grip, at zero slip."""
        return self.tau + self.slope_scale * self.slip()

    def equations(self):
        a, b = self.flange_a, self.flange_b
        static, kinetic = self.levels()
        grip = self.tau - smooth_clamp(self.trial(), -static, static, static)
        slide = self.tau - self.slip_direction * kinetic
        return [a.tau + b.tau, self.tau - a.tau, self.slipping * slide + (1 - self.slipping) * grip]


class SlipLatchClamp(_Latch):
    """Traction with static and kinetic friction, the drive side massless (FrictionClamp's law
    at mu_s gripping; mu_k slipping): the wheel breaks loose where the drive's torque at the
    ground speed passes mu_s*N*r, and grips again where it falls under mu_k*N*r."""


class SlipLatchClampBetweenBodies(_Latch):
    """Traction with static and kinetic friction between two bodies (the rotors, and the load):
    slipping at mu_k*N*r until the speeds meet, gripping while the torque needed stays within
    mu_s*N*r, with the two sides' accelerations held together (der(slip) = 0: the module's
    note)."""
    grip_time = FrictionClampBetweenBodies.grip_time

    def slip(self):
        """T*der(slip): the grip law holds the two sides' accelerations together, not their
        speeds' difference (see the module's note on the grip law between bodies)."""
        a, b = self.flange_a, self.flange_b
        return self.grip_time * (self.rate(a.w) - self.rate(b.w))
