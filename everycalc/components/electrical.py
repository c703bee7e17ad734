"""Electrical components: battery, ground and the motor controller."""
import casadi as ca

from .base import Component, OnePort, Param


class Battery(OnePort):
    """EMF behind a series resistance (battery internal resistance plus wiring).

    The current is into p, so a discharging battery has i < 0 and v = E - R*|i|.
    """
    voltage = Param("V", "open-circuit voltage", 12.0, "positive")
    resistance = Param("ohm", "battery plus wiring resistance, shared by all motors", 0.0, "nonnegative")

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
    duty = Param("1", "duty cycle, -1 to 1", 1.0)
    count = Param("1", "controllers in parallel, one per motor", 1.0, "positive")

    def __init__(self, name, **values):
        super().__init__(name, **values)
        self.bus_p, self.bus_n = self.port("pin", "bus_p"), self.port("pin", "bus_n")
        self.out_p, self.out_n = self.port("pin", "out_p"), self.port("pin", "out_n")
        self.v_bus = self.var("v_bus", "V", "bus voltage at the controller input")
        self.i_bus = self.var("i_bus", "A", "supply current drawn from the bus")
        self.v_out = self.var("v_out", "V", "terminal voltage applied to the motors")
        self.i_out = self.var("i_out", "A", "current delivered to the motors")

    def output_law(self):
        return self.v_out - self.duty * self.v_bus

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
            self.output_law(),
        ]


class CurrentLimitedController(MotorController):
    """A motor controller with a stator (motor) current limit per motor.

    It lowers the terminal voltage below duty x bus just enough that each motor's
    current stays within +-limit.  The law is the complementarity "either the
    voltage is duty x bus, or the current is at the limit", written as one
    projection: i = clamp(i + (duty*v_bus - v_out)/R_s, -I, I).  Any positive
    R_s gives the same solution; 1 ohm keeps the Newton steps well scaled.
    """
    current_limit = Param("A", "stator current limit per motor", None, "positive")

    def output_law(self):
        limit = self.count * self.current_limit
        trial = self.i_out + (self.duty * self.v_bus - self.v_out) / 1.0
        return self.i_out - ca.fmin(ca.fmax(trial, -limit), limit)
