"""Rotational components: gearbox, friction clamp, inertia and rotary loads."""
import casadi as ca

from .base import SOFTNESS, Bounds, Component, Param, TwoFlange, _phi, smooth_clamp

STANDARD_GRAVITY = 9.80665  # m/s^2, a physical constant rather than a mechanism number


class Gearbox(TwoFlange):
    """Ideal reduction with a constant efficiency (seed eq 3).

    flange_a turns ``ratio`` times for each turn of flange_b; the torque out is
    ratio x efficiency x torque in.  The efficiency applies whichever way power
    flows (as in the seed), so a back-driven gearbox passes more power than it is given:
    LossyGearbox knows which way power flows.
    """
    ratio = Param("1", "input turns per output turn", None, Bounds(1e-3, 1e6))
    efficiency = Param("1", "torque efficiency, 0 to 1", 1.0, Bounds(0.01, 1))

    def speed_ratio(self):
        """flange_b's speed per unit of flange_a's."""
        return 1 / self.ratio

    def equations(self):
        a, b = self.flange_a, self.flange_b
        return [a.w - self.ratio * b.w, b.tau + self.ratio * self.efficiency * a.tau]


class LossyGearbox(Gearbox):
    """A gearbox whose efficiency depends on which way power flows: Modelica's LossyGear
    without bearing friction.

    With tau_in the torque into flange_a and w flange_b's speed, the torque out is
    G*tau_in - L, the loss L opposing the motion:
        input drives  (tau_in*w > 0): G*eta*tau_in,        L = G*tau_in*(1 - eta)
        output drives (tau_in*w < 0): G*tau_in/eta_back,   L = G*tau_in*(1 - 1/eta_back)
    (back-driven, the input receives eta_back of the output's power).  At w = 0 the
    gearbox holds: L anywhere in the band between the two, [lo, hi], as LossyGear sticks.
    That is Coulomb's law with a band that moves with tau_in, so it is written as
    friction.py's stick law: L = clamp(L + M*(w/T + der(w)), lo, hi) (turning, L is at
    the band's end the motion picks, exactly; held, der(w) = -w/T), the clamp's corners rounded
    as ``clamp_size`` says.  The band's ends are
    the two losses joined at tau_in = 0, where both are zero, with a corner rounded within
    SOFTNESS of ``torque_scale``.  Driven from the input the law is Gearbox's; ``back_efficiency``
    defaults to ``efficiency`` (bound to its symbol, so a sweep of one moves both).
    """
    back_efficiency = Param("1", "torque efficiency when the output side drives, 0 to 1 (default: the "
                            "efficiency)", None, Bounds(0, 1, lo_open=True))
    hold_time = Param("s", "time over which the output coming to a stop inside the band decays", 1e-3,
                      Bounds(1e-6, 1))
    hold_scale = Param("kg*m^2", "numerical scale of the holding law (any value > 0; the output's inertia "
                       "is best)", 1.0, "positive")
    torque_scale = Param("N*m", "input torque the band's corner is rounded within a 1e-6 of (any value > 0; "
                         "the motors' stall torque is best)", 1.0, "positive")

    def __init__(self, name, **values):
        given = "back_efficiency" in values
        super().__init__(name, **({"back_efficiency": 1.0} | values))
        if not given:   # the efficiency's own symbol: one parameter, as the default reads
            del self.param_values["back_efficiency"]
            self._param_syms["back_efficiency"] = self._param_syms["efficiency"]
        self.loss = self.var("loss", "N*m", "torque lost at the output, opposing the motion")
        self._held_with = None   # the speed whose rate the holding law reads: flange_b's (held_with)
        self._scaled = False

    def scaled_by(self, inertia):
        """Bind hold_scale to the output's inertia (an expression of the body's parameters), so
        the holding law stays linear for any value a study gives them, and no bare scale is
        left for it to set."""
        if not self._scaled:   # the first binding stands
            self.param_values.pop("hold_scale", None)
            self._param_syms["hold_scale"] = inertia
            self._scaled = True

    def held_with(self, speed):
        """Read the holding law's rate on ``speed``, the speed beyond a friction clamp after the
        gearbox, where the drive side between them has no inertia (its speed is no state, and has
        no rate): while the clamp grips the two speeds are one, and the law is the same; while it
        slips, the trial w/T + der(speed) still picks the band's end by the sign of w, the
        gearbox's own speed, but within T*|der(speed)| of rest (docs/architecture.md)."""
        self._held_with = speed

    def band(self):
        """(lo, hi): the loss at the output turning backwards and forwards, for tau_in."""
        tau_in, g = self.flange_a.tau, self.ratio
        width = SOFTNESS * self.torque_scale
        pushing = tau_in + width * _phi(-tau_in / width)   # max(tau_in, 0), its corner rounded
        pulling = tau_in - pushing                          # min(tau_in, 0)
        forward, back = 1 - self.efficiency, 1 - 1 / self.back_efficiency
        return g * (back * pushing + forward * pulling), g * (forward * pushing + back * pulling)

    def equations(self):
        a, b = self.flange_a, self.flange_b
        lo, hi = self.band()
        rate = self.rate(b.w if self._held_with is None else self._held_with)
        trial = self.loss + self.hold_scale * (b.w / self.hold_time + rate)
        return [a.w - self.ratio * b.w, b.tau + self.ratio * a.tau - self.loss,
                self.loss - smooth_clamp(trial, lo, hi, self.clamp_size(lo, hi))]

    def clamp_size(self, lo, hi):
        """The holding clamp's rounding scale: the output's stall-torque scale, G*torque_scale, but
        never more than 1e5 times the band's width (a harmonic mean of the two, smooth), so that
        its corners, within 1e-6 of it, leave the band an inside.  At tau_in = 0 the band is only
        its rounded corner's width, and a clamp rounded by the torque scale had no inside there:
        it leaked 2e-7 of that scale into a body at rest with no torque on it.  (Rounded within
        1e-6 of the band's width everywhere, Newton lost its way at a brownout's switch.)"""
        scale = self.ratio * self.torque_scale
        return 1 / (1 / scale + 1e-5 / (hi - lo + 1e-12 * scale))


class TurningLossyGearbox(LossyGearbox):
    """LossyGearbox for an output that turns forward throughout (w >= 0): a minimum-time motion
    from rest to rest (studies/min_time.py), where the duty, its control, brakes the load through
    the gearbox backwards.  The loss is the band's forward end, the law of an output turning
    forward, G*(1 - eta)*tau_in pushing and G*(1 - 1/eta_back)*tau_in pulling, with no holding
    law: at rest it is that law still (a motion at rest only at its two ends), and the
    collocation's IPOPT, on the holding law's clamp, stalled short of its defects (Case B:
    0.0094 of the target left after 225 iterations)."""

    def equations(self):
        a, b = self.flange_a, self.flange_b
        return [a.w - self.ratio * b.w, b.tau + self.ratio * a.tau - self.loss, self.loss - self.band()[1]]


class FrictionClamp(TwoFlange):
    """Torque-limiting friction interface (seed eq 5): |torque| <= mu * N * r.

    Below the cap both sides turn together; at the cap the interface slips and
    the drive side (motor and gearbox, massless here) runs faster.  Coulomb's
    law "stick with |tau| <= cap, or slip with tau = cap*sign(slip)" is the
    projection tau = clamp(tau + k*(w_a - w_b), -cap, cap), for any k > 0.  With
    k the drive's own torque-speed slope the law is linear in the slip speed, so
    Newton converges in one step whether the interface sticks or slips.
    """
    friction_coefficient = Param("1", "friction coefficient mu", None, Bounds(1e-3, 10))
    normal_force = Param("N", "normal force on the interface", None, Bounds(1e-3, 1e7))
    radius = Param("m", "radius of the friction interface", None, Bounds(1e-5, 10))
    slope_scale = Param("N*m*s/rad", "numerical scale of the slip law (any value > 0)", 1.0, "positive")

    def __init__(self, name, **values):
        super().__init__(name, **values)
        self.tau = self.var("tau", "N*m", "torque transmitted through the interface")

    def speed_ratio(self):
        """flange_b's speed per unit of flange_a's while it grips."""
        return 1

    def equations(self):
        a, b = self.flange_a, self.flange_b
        cap = self.friction_coefficient * self.normal_force * self.radius
        return [
            a.tau + b.tau,
            self.tau - a.tau,
            self.tau - smooth_clamp(self.tau + self.slope_scale * (a.w - b.w), -cap, cap, cap),
        ]


class FrictionClampBetweenBodies(FrictionClamp):
    """A friction clamp with inertia on both sides (a motor's rotor, and the load): the two
    turn as one while it grips, and the drive side spins ahead (a wheel past the ground
    speed) while it slips.

    FrictionClamp's law holds the slip speed at zero while it grips; with both speeds
    states that is a constraint between states, whose torque only their accelerations
    determine (index two).  So here the slip in the law is the slip plus its rate over the
    grip time T:
        tau = clamp(tau + k*(slip + T*der(slip)), -cap, cap),   slip = w_a - w_b.
    Slipping (|tau| = cap) this is Coulomb's law exactly.  Gripping, der(slip) = -slip/T: a
    slip of zero stays zero, and a slip coming to an end decays over T, where Coulomb's
    would stop at its rate; the two part only within the last T of a slip.  der(slip) holds
    the torque, so the law determines it: index one.  As in FrictionClamp, the solution is
    the same for any k > 0; k*T = the two sides' reduced inertia at the clamp makes the law
    linear in tau, so Newton converges in one step.
    """
    grip_time = Param("s", "time over which a slip coming to an end decays", 1e-3, Bounds(1e-6, 1))

    def equations(self):
        a, b = self.flange_a, self.flange_b
        cap = self.friction_coefficient * self.normal_force * self.radius
        slip = a.w - b.w + self.grip_time * (self.rate(a.w) - self.rate(b.w))
        return [a.tau + b.tau, self.tau - a.tau,
                self.tau - smooth_clamp(self.tau + self.slope_scale * slip, -cap, cap, cap)]


class Inertia(Component):
    """Rigid rotating body; its angle is the angle travelled from the start."""
    inertia = Param("kg*m^2", "moment of inertia about the axis", None, Bounds(1e-8, 1e4))

    def __init__(self, name, **values):
        super().__init__(name, **values)
        self.flange = self.port("rotational", "flange")
        self.phi, self.der_phi = self.state("phi", "rad", "angle travelled from the start")
        self.w, self.der_w = self.state("w", "rad/s", "angular speed")

    def equations(self):
        return [self.der_phi - self.w, self.w - self.flange.w,
                self.inertia * self.der_w - self.flange.tau]


class ConstantTorque(Component):
    """A resisting torque of fixed size (positive opposes forward motion)."""
    torque = Param("N*m", "resisting torque", 0.0, Bounds(-1e6, 1e6))

    def __init__(self, name, **values):
        super().__init__(name, **values)
        self.flange = self.port("rotational", "flange")

    def equations(self):
        return [self.flange.tau - self.torque]


class ArmGravity(Component):
    """Gravity on an arm: torque m*g*d*cos(angle), angle measured from horizontal."""
    mass = Param("kg", "arm mass", None, Bounds(1e-4, 1e5))
    cg_distance = Param("m", "pivot to centre of gravity", None, Bounds(1e-4, 100))
    start_angle = Param("rad", "angle above horizontal at the start", 0.0, Bounds(-100, 100))

    def __init__(self, name, **values):
        super().__init__(name, **values)
        self.flange = self.port("rotational", "flange")
        self.phi, self.der_phi = self.state("phi", "rad", "angle travelled from the start")

    def equations(self):
        angle = self.start_angle + self.phi
        return [self.der_phi - self.flange.w,
                self.flange.tau - self.mass * STANDARD_GRAVITY * self.cg_distance * ca.cos(angle)]
