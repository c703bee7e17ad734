"""Two drivetrains on one battery, one behind CTRE's supply limit with its lower limit, the
other behind a stator limit alone, under the roboRIO's [brownout]: a hybrid model written out
by hand in scipy (solve_ivp with event functions, restarted at each event), the independent
reference of tests/integration/test_supply_limit_in_brownout.py.

Each drivetrain is test_brownout.py's (four CIMs, 10.71:1 at 95 %, 3 in wheels, 60 kg), each
motor behind a 40 A stator limit.  Per motor, with a its speed over the free speed, the current
at terminal voltage V is i = Is*V/Vn - (Is - If)*a and the torque Ts*(V/Vn - a).  Enabled, the
terminal voltage is the least of the candidates the limits allow (test_supply_and_smart_limits
.terminal's): the bus (duty 1), the stator limit's Vn*(I + (Is - If)*a)/Is, and for drive A its
supply limit S in force per controller, the root of (Is/Vn)*V^2 - (Is - If)*a*V - S*bus = 0.  Each
drive draws 4*V*i/bus; the bus is E - R times the two, its upper root (the one a current
building up from zero reaches).  Off (coast) a motor draws nothing: torque -Ts*(If/Is)*a, the
bus the EMF; braked (terminals shorted, V = 0) torque -Ts*a, no supply current either.  The
gearbox knows which way power flows (issue 17 item 5, as brownout_scipy's): the wheel gets
G*eta*tau where the motors drive (tau*v >= 0), G*tau/eta where the body drives them (a
neutral output's torque on a moving drivetrain).

The rules, as issue 17 writes them and the automata run them (the first transition that may
fire fires, the brownout's before the supply limit's, and the chain goes on at that instant):
  - brownout: off when the bus falls under ``level``; on once ``off_time`` has passed (off, the
    bus is the EMF, above recovery);
  - drive A's supply limit: "holding" while the current its command would draw (the bus, or
    the stator limit's voltage where lower, at the bus as it is) is above the upper limit;
    after ``time`` holding without a break, "lower", the lower limit in force, until that
    current falls below the lower limit.  Off, the controller draws none and its command, a
    neutral output, would draw none: the limit does not hold, so a brownout breaks the timer
    ("holding" goes back to "free") and ends the lower limit ("lower" goes back to "free").
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

RPM = 2 * math.pi / 60
CIM = dict(wf=5330 * RPM, Ts=2.41, Is=131.0, If=2.7, Vn=12.0)
N, G, ETA, RADIUS, MASS, STATOR = 4, 10.71, 0.95, 0.0762, 60.0, 40.0
TOL = dict(method="DOP853", rtol=1e-12, atol=1e-14)


class Pair:
    def __init__(self, emf, resistance, upper, lower, time, level=6.75, off_time=0.02, neutral="coast"):
        self.E, self.R, self.upper, self.lower, self.time = emf, resistance, upper, lower, time
        self.level, self.off_time, self.neutral = level, off_time, neutral

    @staticmethod
    def _a(v):
        return G * v / RADIUS / CIM["wf"]

    @staticmethod
    def _current(V, a):
        return CIM["Is"] * V / CIM["Vn"] - (CIM["Is"] - CIM["If"]) * a

    def _terminal(self, bus, a, supply):
        """The terminal voltage per motor at the bus, supply limit ``supply`` per controller (None: none)."""
        k, c = (CIM["Is"] - CIM["If"]) * a, CIM["Is"] / CIM["Vn"]
        V = min(bus, CIM["Vn"] * (STATOR + k) / CIM["Is"])
        if supply is not None:
            V = min(V, (k + math.sqrt(k * k + 4 * c * supply * bus)) / (2 * c))
        return V

    def limit(self, mode):
        return self.lower if mode == "lower" else self.upper

    def loop(self, s, mode):
        """(bus, terminal voltages (A, B)), both enabled, A's limit that of ``mode``."""
        aA, aB = self._a(s[1]), self._a(s[3])

        def drawn(bus):
            VA, VB = self._terminal(bus, aA, self.limit(mode)), self._terminal(bus, aB, None)
            return N * (VA * self._current(VA, aA) + VB * self._current(VB, aB)) / bus
        f = lambda bus: bus - (self.E - self.R * drawn(bus))   # noqa: E731
        lo = self.E
        while f(lo) > 0:   # down from the EMF to the first sign change: the upper root
            lo *= 0.99
        bus = brentq(f, lo, self.E, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
        return bus, self._terminal(bus, aA, self.limit(mode)), self._terminal(bus, aB, None)

    def bus(self, s, on, mode):
        return self.loop(s, mode)[0] if on else self.E

    def commanded_in(self, s, on, mode):
        """What A's command would draw, the stator limit kept, at the bus as it is in ``mode``
        (0 off: a neutral output draws nothing)."""
        if not on:
            return 0.0
        bus, a = self.loop(s, mode)[0], self._a(s[1])
        V = min(bus, CIM["Vn"] * (STATOR + (CIM["Is"] - CIM["If"]) * a) / CIM["Is"])
        return N * V * self._current(V, a) / bus

    def rhs(self, on, mode):
        def f(_t, s):
            if on:
                _, VA, VB = self.loop(s, mode)
                tau = [CIM["Ts"] * (V / CIM["Vn"] - self._a(v)) for V, v in ((VA, s[1]), (VB, s[3]))]
            else:
                drag = CIM["If"] / CIM["Is"] if self.neutral == "coast" else 1.0   # brake: terminals shorted, V = 0
                tau = [-CIM["Ts"] * drag * self._a(v) for v in (s[1], s[3])]
            eta = [ETA if t * v >= 0 else 1 / ETA for t, v in zip(tau, (s[1], s[3]))]   # who drives: see above
            return [s[1], N * G * eta[0] * tau[0] / RADIUS / MASS, s[3], N * G * eta[1] * tau[1] / RADIUS / MASS]
        return f

    def guards(self, s, on, mode):
        """Each automaton's guards out of its current mode, > 0 to fire (supply_limit.py's)."""
        drawn = self.commanded_in(s, on, mode)
        out = {"under": self.level - self.bus(s, on, mode)} if on else {}
        if mode == "free":
            out["holds"] = drawn - N * self.upper
        elif mode == "holding":
            out["lets_go"] = N * self.upper - drawn
        else:
            out["under_lower"] = N * min(self.lower, self.upper) - drawn
        return out

    def run(self, target=0.5, t_max=5.0):
        """([time to target of A, of B], [(t, automaton, from, to), ...])."""
        t, s = 0.0, np.zeros(4)
        on, mode, off_since, hold_since = True, "free", 0.0, 0.0
        times, switches, located = [None, None], [], None
        while t < t_max and None in times:
            while True:   # the chain at t: the brownout's transitions first, then the supply limit's
                g = self.guards(s, on, mode)
                fired = lambda name: located == name or g.get(name, -1.0) > 1e-9   # noqa: E731
                if on and fired("under"):
                    switches.append((t, "brownout", "on", "off"))
                    on, off_since = False, t
                elif not on and t >= off_since + self.off_time * (1 - 1e-15) and located == "dwell":
                    switches.append((t, "brownout", "off", "on"))
                    on = True
                elif mode == "free" and fired("holds"):
                    switches.append((t, "supply", "free", "holding"))
                    mode, hold_since = "holding", t
                elif mode == "holding" and fired("lets_go"):
                    switches.append((t, "supply", "holding", "free"))
                    mode = "free"
                elif mode == "holding" and located == "lower_dwell":
                    switches.append((t, "supply", "holding", "lower"))
                    mode = "lower"
                elif mode == "lower" and fired("under_lower"):
                    switches.append((t, "supply", "lower", "free"))
                    mode = "free"
                else:
                    break
                located = None
            events, names = [], []
            for k in range(2):
                if times[k] is None:
                    ev = (lambda _t, y, k=k: y[2 * k] - target)
                    ev.direction = 1
                    events.append(ev), names.append(("target", k))
            for name in self.guards(s, on, mode):
                ev = (lambda _t, y, name=name, on=on, mode=mode: self.guards(y, on, mode)[name])
                ev.direction = 1
                events.append(ev), names.append((name, None))
            for ev in events:
                ev.terminal = True
            ends = [(t_max, None)]
            if not on:
                ends.append((off_since + self.off_time, "dwell"))
            if mode == "holding":
                ends.append((hold_since + self.time, "lower_dwell"))
            end, at_end = min(ends, key=lambda e: e[0])
            sol = solve_ivp(self.rhs(on, mode), (t, end), s, events=events, **TOL)
            hit = [(te[0], k) for k, te in enumerate(sol.t_events) if te.size]
            if hit:
                t_ev, k = min(hit)
                t, s = float(t_ev), sol.y_events[k][0]
                what, which = names[k]
                if what == "target":
                    times[which], located = t, None
                else:
                    located = what
            else:
                t, s, located = end, sol.y[:, -1], at_end
        return times, switches
