"""An independent hybrid model of a drivetrain under the roboRIO's brownout rule, written
out by hand in scipy: solve_ivp with event functions, restarted at each event.

The physics (seed eqs 15-16 per motor, n motors, stator limit I per motor, battery EMF E
behind R, duty d, gearbox G with efficiency eta, wheel radius r, mass m, flat ground):
with a = motor speed / free speed,
  - enabled: the terminal voltage is duty*bus unless that would pass the limit, then the
    voltage V_lim = Vn (I + (Is - If) a)/Is that holds it; the bus is E - R*(supply current),
    supply current = n*i*V/bus (the upper root on the limited branch);
  - disabled, coast: no motor current, so tau = -Ts*(If/Is)*a (the free-current term);
    disabled, brake: V = 0, tau = -Ts*a; either way no supply current: the bus is E.
  - the gearbox by the direction of power (issue 17 item 5, Modelica's LossyGear): where the
    motors drive (tau*v > 0) the wheel gets G*eta*tau, where the body drives them (tau*v < 0:
    disabled, coasting on its free-current term or braking) G*tau/eta_back, eta_back = eta by
    default.  At rest the band is [0, 0] wherever it is met here: disabled the torque is zero
    there, enabled the drive starts the body.
Events: enabled, the bus falling through the level; disabled, the time off_time after
going off (the bus is then E, above recovery); a re-enable whose bus is at once under the
level stays off (the brownout goes on).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

RPM = 2 * math.pi / 60


class Drivetrain:
    def __init__(self, free_rpm, Ts, Is, If, n, G, eta, r, m, E, R, limit, duty=1.0, Vn=12.0, eta_back=None):
        self.wf, self.Ts, self.Is, self.If, self.n = free_rpm * RPM, Ts, Is, If, n
        self.G, self.eta, self.r, self.m, self.E, self.R, self.I, self.d, self.Vn = G, eta, r, m, E, R, limit, duty, Vn
        self.eta_back = eta if eta_back is None else eta_back

    def a(self, v):
        return self.G * v / self.r / self.wf

    def enabled(self, v):
        """(terminal voltage, bus) enabled at speed v."""
        a, E, R, n, d, Is, If, Vn = self.a(v), self.E, self.R, self.n, self.d, self.Is, self.If, self.Vn
        vb = (E + R * d * n * (Is - If) * a) / (1 + R * d * d * n * Is / Vn)
        V = d * vb
        if self.I is not None:
            V_lim = Vn * (self.I + (Is - If) * a) / Is
            if V > V_lim:
                V, vb = V_lim, (E + math.sqrt(E * E - 4 * R * n * self.I * V_lim)) / 2
        return V, vb

    def force(self, v, on: bool, neutral: str) -> float:
        a = self.a(v)
        if on:
            tau = self.Ts * (self.enabled(v)[0] / self.Vn - a)
        else:
            tau = -self.Ts * (self.If / self.Is if neutral == "coast" else 1.0) * a
        passed = self.eta if tau * v >= 0 else 1 / self.eta_back   # the motors drive, or the body drives them
        return self.n * self.G * passed * tau / self.r

    def run(self, target, level=6.75, off_time=0.02, neutral="coast", t_max=30.0):
        """(time to target or None, [(start, end or None), ...])."""
        tol = dict(rtol=1e-12, atol=1e-14, method="DOP853")
        t, y, on, brownouts = 0.0, np.zeros(2), True, []

        def rhs(on_):
            return lambda _t, s: [s[1], self.force(s[1], on_, neutral) / self.m]

        def reached(_t, s):
            return s[0] - target
        reached.terminal, reached.direction = True, 1

        def under(_t, s):
            return self.enabled(s[1])[1] - level
        under.terminal, under.direction = True, -1

        while t < t_max:
            if on:
                if self.enabled(y[1])[1] < level:
                    on = False
                    brownouts.append([t, None])
                    continue
                sol = solve_ivp(rhs(True), (t, t_max), y, events=[reached, under], **tol)
                if sol.t_events[0].size:
                    return sol.t_events[0][0], brownouts
                if not sol.t_events[1].size:
                    return None, brownouts
                t, y, on = sol.t_events[1][0], sol.y_events[1][0], False
                brownouts.append([t, None])
            else:
                sol = solve_ivp(rhs(False), (t, t + off_time), y, events=[reached], **tol)
                if sol.t_events[0].size:
                    return sol.t_events[0][0], brownouts
                t, y = t + off_time, sol.y[:, -1]
                if self.enabled(y[1])[1] >= level:  # else off again at once: the brownout goes on
                    brownouts[-1][1], on = t, True
        return None, brownouts
