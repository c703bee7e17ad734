"""Electrical components: battery, ground and the motor controller."""
import math

import casadi as ca

from .base import SOFTNESS, Bounds, Component, OnePort, Param, _phi, smooth_clamp, soft_bound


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


def _smax(a, b, size):
    """max(a, b), its corner rounded within SOFTNESS * size, as smooth_clamp's are."""
    w = SOFTNESS * size
    return a + w * _phi((b - a) / w)


def _smin(a, b, size):
    w = SOFTNESS * size
    return a - w * _phi((a - b) / w)


class LimitedController(MotorController):
    """A controller with a supply current limit, REV's smart (speed-tapered) stator limit,
    or both: the terminal voltage closest to duty x bus that keeps each motor's current
    within its stator limit and each controller's supply current (v*i/v_bus, CTRE's
    I_supply = I_stator x duty) within the supply limit.  Subclasses give the limits.

    The rule is the stator limit's complementarity with more than one bound.  With v_cmd
    the voltage the limits ask for, i_c = i + (v_cmd - v_out)/R_s the current there, and
    the gap to the command B = (duty*v_bus - v_cmd)/R_s, all in amps for the whole group:
        up = max(i_c - I_hi, i_bus_c - S)       <= 0: within every upper bound
        lo = min(i_c - I_lo, S - i_bus_c')      >= 0: within every lower bound
        clamp(-B, up, lo) = 0
    (the supply terms written with the same signs and roots but a slope everywhere: below)
    so either v_cmd is the command within all bounds, or v_cmd is below it and one upper
    bound is met exactly, or above it and a lower one.  The supply bound is upward for a
    positive voltage (i_bus_c = max(v_cmd, 0)*i_c/v_bus) and downward for a negative one
    (i_bus_c' = min(v_cmd, 0)*i_c/v_bus); a braking motor returns current and no supply
    limit holds it.  The maxima and the clamp are rounded within 1e-6 of their size
    (components/base.py SOFTNESS), so IDAS and the compiled loop take the law without
    events; the supply bound is quadratic in v_cmd, so Newton takes a few steps there
    rather than one.  The bus bound is the stator limit's: v_out = bound(v_cmd, +-v_bus).
    """
    resistance_scale = Param("ohm", "numerical scale of the limit law (any value > 0)", 1.0, "positive")

    def __init__(self, name, **values):
        super().__init__(name, **values)
        self.v_cmd = self.var("v_cmd", "V", "terminal voltage the current limits ask for")

    def stator_limit(self):
        """The stator limit per motor (an expression), or None."""
        return None

    def supply_limit(self):
        """The supply current limit per controller, or None."""
        return None

    def output_law(self):
        r_s, v_bus, count = self.resistance_scale, self.v_bus, self.count
        i_c = self.i_out + (self.v_cmd - self.v_out) / r_s
        gap = (self.duty * v_bus - self.v_cmd) / r_s
        stator, supply = self.stator_limit(), self.supply_limit()
        scale = count * (stator if stator is not None else supply)
        ups, los = [], []
        if stator is not None:
            ups.append(i_c - count * stator)
            los.append(i_c + count * stator)
        if supply is not None:
            total = count * supply
            # The supply current's excess at v_cmd, drawn only where voltage and current have
            # one sign, divided not by v_bus but by |v_cmd| + v_bus, and continued past zero
            # volts by v/R_s: the same sign and root as v*i/v_bus - S, but rising with v_cmd
            # everywhere (v*i falls with v while a motor brakes), so the law stays monotone
            # in v_cmd and Newton from anywhere heads for its one root.
            pos = _smax(0, self.v_cmd, v_bus)
            neg = self.v_cmd - pos
            i_pos = _smax(0, i_c, scale)
            i_neg = i_c - i_pos
            ups.append((pos * i_pos - total * v_bus) / (pos + v_bus) + neg / r_s)
            los.append((total * v_bus - neg * i_neg) / (v_bus - neg) + pos / r_s)
        up = ups[0] if len(ups) == 1 else _smax(ups[0], ups[1], scale)
        lo = los[0] if len(los) == 1 else _smin(los[0], los[1], scale)
        return [self.v_out - soft_bound(self.v_cmd, -v_bus, v_bus, v_bus),
                smooth_clamp(-gap, up, lo, scale)]


SUPPLY_LIMIT = Param("A", "supply current limit per controller (CTRE's SupplyCurrentLimit)", None,
                     Bounds(0.01, 1e5))
STATOR_LIMIT = Param("A", "stator current limit per motor", None, Bounds(0.01, 1e5))


class SupplyLimitedController(LimitedController):
    """A supply current limit, with or without the stator limit (see LimitedController)."""
    supply_current_limit = SUPPLY_LIMIT

    def supply_limit(self):
        return self.supply_current_limit


class StatorSupplyLimitedController(SupplyLimitedController):
    """CTRE's two limits together: the stator limit per motor and the supply limit."""
    current_limit = STATOR_LIMIT

    def stator_limit(self):
        return self.current_limit


class SmartLimitedController(LimitedController):
    """REV's smart current limit: a stator limit per motor that depends on the motor's speed,
    smart_stall_limit below smart_limit_rpm, falling linearly to smart_free_limit at the
    motor's free speed (at its nominal voltage), and smart_free_limit above that.  REV does
    not document where the taper ends; the motor's free speed is EveryCalc's reading.
    With smart_limit_rpm at or above the free speed (REVLib's default, 20000 rpm, is above
    every FRC motor's) the stall limit holds below smart_limit_rpm and the free limit above.

    The controller knows its motor's speed as the motor's own law gives it from the
    terminals: i = I_s*V/V_nom - (I_s - I_f)*w/w_f per motor, so
    w = w_f*(I_s*V/V_nom - i)/(I_s - I_f), exact for the DCMotor it drives; the motor's
    figures are parameters bound to the motor's own (templates.py, graph files)."""
    smart_stall_limit = Param("A", "smart current limit per motor at low speed", None, Bounds(0.01, 1e5))
    smart_free_limit = Param("A", "smart current limit per motor at the free speed", None, Bounds(0.01, 1e5))
    smart_limit_rpm = Param("rad/s", "the speed the smart limit starts to taper at (files give rpm)",
                            20000 * 2 * math.pi / 60, Bounds(0.01, 1e5))
    motor_free_speed = Param("rad/s", "the driven motor's free speed", None, Bounds(1, 1e5))
    motor_stall_current = Param("A", "the driven motor's stall current", None, Bounds(0.01, 1e5))
    motor_free_current = Param("A", "the driven motor's free current", None, Bounds(0, 1e5))
    motor_nominal_voltage = Param("V", "the driven motor's nominal voltage", None, Bounds(1, 1000))

    def __init__(self, name, **values):
        free_given = "smart_free_limit" in values
        if not free_given:   # a placeholder: the free limit is then the stall limit's own symbol
            values["smart_free_limit"] = values.get("smart_stall_limit")
        super().__init__(name, **values)
        if not free_given and "smart_stall_limit" in self._param_syms:
            self._param_syms["smart_free_limit"] = self.smart_stall_limit
            self.param_values.pop("smart_free_limit", None)

    def motor_speed(self):
        """The motors' speed from the terminals, by the motor's law (rad/s)."""
        i_s, i_f, w_f = self.motor_stall_current, self.motor_free_current, self.motor_free_speed
        i_each = self.i_out / self.count
        return w_f * (i_s * self.v_out / self.motor_nominal_voltage - i_each) / (i_s - i_f)

    def stator_limit(self):
        w_f, w_r = self.motor_free_speed, self.smart_limit_rpm
        span = ca.fmax(w_f - w_r, 1e-9 * w_f)   # a step at w_r where the taper has no room
        taper = smooth_clamp((ca.fabs(self.motor_speed()) - w_r) / span, 0, 1, 1)
        return self.smart_stall_limit + (self.smart_free_limit - self.smart_stall_limit) * taper


class SmartSupplyLimitedController(SmartLimitedController):
    """REV's smart limit and a supply limit together."""
    supply_current_limit = SUPPLY_LIMIT

    def supply_limit(self):
        return self.supply_current_limit


SUPPLY_LOWER_LIMIT = Param("A", "supply current limit per controller once the upper one has held for "
                           "supply_current_lower_time (CTRE's SupplyCurrentLowerLimit)", None, Bounds(0.01, 1e5))
SUPPLY_LOWER_TIME = Param("s", "how long the supply limit holds before the lower one takes over "
                          "(CTRE's SupplyCurrentLowerTime)", None, Bounds(0, 1e3))
_LOWER: dict[type, type] = {}


def lower_limited(controller_class: type) -> type:
    """``controller_class`` (a CTRE supply-limited controller) with CTRE's lower supply limit:
    a mode parameter, ``lower_limit_in_force``, 0 the upper limit in force, 1 the lower
    (never above the upper: a lower limit above it has no effect).  When the mode switches
    is the supply_limit automaton's (mechanism/supply_limit.py): after the upper limit has
    held for supply_current_lower_time, until the supply current the commanded duty would
    draw falls below the lower limit."""
    if controller_class not in _LOWER:
        class LowerLimited(controller_class):
            supply_current_lower_limit = SUPPLY_LOWER_LIMIT
            supply_current_lower_time = SUPPLY_LOWER_TIME
            lower_limit_in_force = Param("1", "mode: 0 the upper supply limit in force, 1 the lower", 0.0,
                                         Bounds(0, 1))

            def supply_limit(self):
                upper = super().supply_limit()
                return upper + self.lower_limit_in_force * (ca.fmin(self.supply_current_lower_limit, upper) - upper)

        LowerLimited.__name__ = LowerLimited.__qualname__ = controller_class.__name__
        LowerLimited.__doc__ = controller_class.__doc__
        _LOWER[controller_class] = LowerLimited
    return _LOWER[controller_class]
