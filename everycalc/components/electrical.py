"""Electrical components: battery, ground and the motor controller."""
from .base import Bounds, Component, OnePort, Param, smooth_clamp, soft_bound


class Battery(OnePort):
    """EMF behind a series resistance (battery internal resistance plus wiring).

    The current is into p, so a discharging battery has i < 0 and v = E - R*|i|.
    """
    voltage = Param("V", "open-circuit voltage", 12.0, Bounds(0.1, 1000))
    resistance = Param("ohm", "battery plus wiring resistance, shared by all motors", 0.0, Bounds(0, 1000))

    def equations(self):
        return super().equations() + [self.v - (self.voltage + self.resistance * self.i)]


class Ground(Component):
    """Zero volts: the reference every circuit needs once."""

    def __init__(self, name):
        super().__init__(name)
        self.g = self.port("pin", "g")

    def equations(self):
        return [self.g.v]


class MotorController(Component):
    """Ideal lossless PWM stage, one per motor (``count`` of them in parallel).

    Terminal voltage = duty x bus voltage; the bus supplies the power the motors
    take, so supply current = output current x terminal voltage / bus voltage.
    """
    duty = Param("1", "duty cycle, -1 to 1", 1.0, Bounds(-1, 1))
    count = Param("1", "controllers in parallel, one per motor", 1.0, Bounds(1, 100, whole=True))

    def __init__(self, name, **values):
        super().__init__(name, **values)
        self.bus_p, self.bus_n = self.port("pin", "bus_p"), self.port("pin", "bus_n")
        self.out_p, self.out_n = self.port("pin", "out_p"), self.port("pin", "out_n")
        self.v_bus = self.var("v_bus", "V", "bus voltage at the controller input")
        self.i_bus = self.var("i_bus", "A", "supply current drawn from the bus")
        self.v_out = self.var("v_out", "V", "terminal voltage applied to the motors")
        self.i_out = self.var("i_out", "A", "current delivered to the motors")

    def output_law(self):
        return [self.v_out - self.duty * self.v_bus]

    def equations(self):
        return [
            self.v_bus - (self.bus_p.v - self.bus_n.v),
            self.v_out - (self.out_p.v - self.out_n.v),
            # One common negative, as in a real H-bridge: the motor circuit is
            # referenced to the bus, and the return currents share the pin.
            self.out_n.v - self.bus_n.v,
            self.bus_p.i + self.bus_n.i + self.out_p.i + self.out_n.i,
            self.i_bus - self.bus_p.i,
            self.i_out + self.out_p.i,
            # Written explicit in i_bus so flattening eliminates it; the loop through
            # the battery resistance then stays one algebraic equation, and the
            # spurious V_bus = 0 root of v_bus*i_bus = v_out*i_out never appears.
            self.i_bus - self.v_out * self.i_out / self.v_bus,
        ] + self.output_law()


class CurrentLimitedController(MotorController):
    """A motor controller with a stator (motor) current limit per motor.

    It lowers (or, braking, raises) the terminal voltage from duty x bus just
    enough that each motor's current stays within +-limit, but an H-bridge can
    never apply more than the bus voltage: where holding the limit would need
    more, the terminal voltage stops at +-bus and the current is what the motor
    then draws.  As residuals, with v_cmd the voltage the limit asks for:
        v_out = clamp(v_cmd, -v_bus, v_bus)
        i = clamp(i + (duty*v_bus - v_cmd)/R_s, -I, I) - (v_cmd - v_out)/R_s
    The clamp in the second line is the complementarity "either v_cmd is duty x
    bus, or the current is at the limit"; the last term lets the current pass the
    limit by exactly what the missing headroom forces.  Any R_s > 0 gives the same
    solution; the motors' own resistance makes the law linear in v_cmd, so Newton
    converges in one step on either side of the limit.
    """
    current_limit = Param("A", "stator current limit per motor", None, Bounds(0.01, 1e5))
    resistance_scale = Param("ohm", "numerical scale of the limit law (any value > 0)", 1.0, "positive")

    def __init__(self, name, **values):
        super().__init__(name, **values)
        self.v_cmd = self.var("v_cmd", "V", "terminal voltage the current limit asks for")

    def output_law(self):
        limit, r_s = self.count * self.current_limit, self.resistance_scale
        trial = self.i_out + (self.duty * self.v_bus - self.v_cmd) / r_s
        return [self.v_out - soft_bound(self.v_cmd, -self.v_bus, self.v_bus, self.v_bus),
                self.i_out - smooth_clamp(trial, -limit, limit, limit) + (self.v_cmd - self.v_out) / r_s]
