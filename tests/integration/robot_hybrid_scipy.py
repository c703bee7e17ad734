"""The robot of robot_scipy.py (a drivetrain and an elevator on one battery) with modes
switched at events, written out by hand for scipy: solve_ivp with event functions,
restarted at each event (as brownout_scipy.py's drivetrain).  The independent model
tests/integration/test_several_hybrid.py checks the several-target run with modes against.

Modes, each rule as issue 17 writes it:
  - [brownout] (coast): every controller on the battery off when the bus falls under
    ``level``; back on once ``off_time`` has passed and the bus is above ``recovery`` (off,
    nothing draws current: the bus is the EMF, so the time alone decides); a re-enable whose
    bus is at once under the level stays off (the brownout goes on).  Off, a motor draws no
    current: its torque is the free-current term alone, tau = -Ts*(If/Is)*w/wf; the drive's
    clamp grips (that torque is far inside its cap) and the carriage falls back under gravity.
  - a slip latch on the drivetrain (static mu_s, kinetic mu_k): slipping, the clamp passes
    mu_k*N*r exactly and the massless drive side turns where the motors' torque meets it;
    it grips again where that speed meets the ground's (the drive's torque at the ground
    speed down to mu_k*N*r); gripping, robot_scipy's clamp at mu_s*N*r.
  - each gearbox by the direction of power (issue 17 item 5, Modelica's LossyGear, eta_back =
    eta: the files give neither gearbox back_efficiency): G*eta*tau where the motors drive
    (tau*v >= 0), G*tau/eta where the body drives them (tau*v < 0: off, a moving drivetrain or
    carriage turns its motors against their free-current term; on, a carriage still falling
    from a brownout turns its motors backwards against their torque).  Where the carriage turns
    round (falling, re-enabled) it passes the band at rest as EveryCalc's holding law writes it
    (components/rotational.py LossyGearbox, hold_time T = 1 ms): the band's end by the sign of
    w/T + dw/dt, w the drum's speed, and inside the band dw/dt = -w/T, where LossyGear would turn
    round at once: that costs the brownouts up to 1.9e-5 s here (with the exact turn, LossyGear's).
    (The drivetrain never turns round: its motors' speed is far from T*dw/dt of zero.)
  - the elevator's lower supply limit (CTRE): its controller gives the terminal voltage
    nearest duty x bus among the candidates its stator and supply limits allow (the supply
    limit's root of a*V^2 - k*V - S*V_bus = 0, test_supply_and_smart_limits.terminal's);
    the upper limit is in force until it has held ``time`` without a break, then the lower
    one until the supply current the command would draw falls under it; outputs off in a
    brownout draw none, so either way the upper limit is in force again as they go off.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .robot_scipy import NEO, Robot

TOL = dict(method="DOP853", rtol=1e-12, atol=1e-14)
HOLD_TIME = 1e-3   # s: LossyGearbox.hold_time's default


def passed(tau: float, speed: float, eta: float) -> float:
    """The share of a motor torque ``tau`` a gearbox of efficiency eta passes at ``speed``: eta
    where the motor drives, 1/eta_back (eta_back = eta) where the load drives it."""
    return eta if tau * speed >= 0 else 1 / eta


def _bus(f, guess, emf):
    """The bus, the root of f (increasing in it), bracketed from ``guess`` and the EMF without
    leaving the positive bus (robot_scipy._root's symmetric bracket, grown from the EMF at a
    re-enable, stepped below 0 V, where a supply limit's root has no meaning)."""
    lo, hi = min(guess, emf) * (1 - 1e-9), max(guess, emf)
    while f(lo) > 0:
        lo *= 0.9
    while f(hi) < 0:
        hi *= 1.1
    return brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)


class RobotModes(Robot):
    """``f`` as robot_scipy's ROBOT, with optional "brownout" (level, recovery, off_time),
    "latch" (mu_s, mu_k) in f["drive"], and "supply" (upper, lower, time, per controller) in
    f["elevator"] (the elevator's controller then CTRE's, its stator limit current_limit)."""

    def __init__(self, f: dict):
        super().__init__(f)
        d = f["drive"]
        self.latch = d.get("latch")
        self.brownout = f.get("brownout")
        self.supply = f["elevator"].get("supply")

    # -- the drivetrain --------------------------------------------------------------------
    def _drive_in(self, V, v1, on, slipping):
        """(interface torque, motor current) at bus V, chassis speed v1, in the modes."""
        d = self.f["drive"]
        G, n, wb = d["ratio"], d["count"], v1 / d["radius"]
        gain = G * d["efficiency"] * n
        if not on:   # no current: the free-current term's torque, far inside the cap: it grips;
            # it brakes the wheels turning forwards: the body drives the motors, G*tau/eta
            tau = -NEO["Ts"] * NEO["If"] / NEO["Is"] * G * wb / NEO["wf"]
            return gain * tau * passed(tau, wb, d["efficiency"]) / d["efficiency"], 0.0
        if self.latch is None or not slipping:
            if self.latch is not None:
                self.cap = self.latch[0] * d["normal_force"] * d["radius"]
            T, _, i = self._drive(V, v1)
            return T, i
        kinetic = self.latch[1] * d["normal_force"] * d["radius"]
        # The motors' torque is linear in their speed: where it meets the kinetic level.
        tau = kinetic / gain
        w = NEO["wf"] * (V / NEO["Vn"] - tau / NEO["Ts"])
        return kinetic, self._motor(V, w)[1]

    def grip_excess(self, V, v1):
        """The drive's torque at the ground speed minus the kinetic level (> 0: it slips on)."""
        d = self.f["drive"]
        G, gain = d["ratio"], d["ratio"] * d["efficiency"] * d["count"]
        return gain * self._motor(V, G * v1 / d["radius"])[0] - self.latch[1] * d["normal_force"] * d["radius"]

    # -- the elevator ----------------------------------------------------------------------
    def _ctre(self, V, v2, limit):
        """CTRE's terminal voltage per motor and current per motor at bus V, supply limit
        ``limit`` per controller in force (None: none); with the supply limit's margin
        (the others' nearest candidate minus its own: > 0 it holds)."""
        e = self.f["elevator"]
        wm = e["ratio"] * v2 / e["radius"]
        a, k = NEO["Is"] / NEO["Vn"], (NEO["Is"] - NEO["If"]) * wm / NEO["wf"]
        others = min(V, (e["current_limit"] + k) / a)
        if limit is None:
            return others, a * others - k, -math.inf
        own = (k + math.sqrt(k * k + 4 * a * limit * V)) / (2 * a)
        vm = min(others, own)
        return vm, a * vm - k, others - own

    def _elevator_in(self, V, v2, on, limit):
        """(motor torque, motor current, terminal voltage) per motor."""
        e = self.f["elevator"]
        wm = e["ratio"] * v2 / e["radius"]
        if not on:
            return -NEO["Ts"] * NEO["If"] / NEO["Is"] * wm / NEO["wf"], 0.0, 0.0
        if self.supply is None:
            return self._elevator(V, v2)
        vm, i, _ = self._ctre(V, v2, limit)
        return self._motor(vm, wm)[0], i, vm

    # -- the loop ---------------------------------------------------------------------------
    def limit_in(self, mode):
        return None if self.supply is None else self.supply[1] if mode == "lower" else self.supply[0]

    def state(self, v1, v2, modes):
        """The bus and both bodies' forces in ``modes`` (on, slipping, supply mode)."""
        on, slipping, sup = modes
        d, e = self.f["drive"], self.f["elevator"]
        limit = self.limit_in(sup)

        def parts(V):
            T, i1 = self._drive_in(V, v1, on, slipping)
            tau2, i2, vout2 = self._elevator_in(V, v2, on, limit)
            supply = (V * d["count"] * i1 + vout2 * e["count"] * i2) / V
            return dict(T=T, tau2=tau2, supply=supply, bus=V)
        V = self.E if not on else _bus(lambda V: V - (self.E - self.R * parts(V)["supply"]), self.V, self.E)
        self.V = V
        return parts(V)

    def rhs(self, modes):
        d, e = self.f["drive"], self.f["elevator"]

        def f(_t, x):
            out = self.state(x[1], x[3], modes)
            return [x[1], out["T"] / d["radius"] / d["mass"], x[3], self.lift(out["tau2"], x[3])]
        return f

    def lift(self, tau2, v2):
        """The carriage's acceleration: the gearbox's output at the band's end the motion picks,
        or held inside it (the class doc's holding law)."""
        e = self.f["elevator"]
        w, gear = v2 / e["radius"], e["ratio"] * e["count"] * tau2

        def accel(end_up: bool) -> float:   # the end turning forwards (w > 0) or backwards
            eff = passed(tau2, 1.0 if end_up else -1.0, e["efficiency"])
            return gear * eff / e["radius"] / e["mass"] - e["gravity"]
        up, down = accel(True), accel(False)
        if w / HOLD_TIME + up / e["radius"] >= 0:
            return up
        if w / HOLD_TIME + down / e["radius"] <= 0:
            return down
        return -v2 / HOLD_TIME

    def bus(self, x, modes):
        return self.state(x[1], x[3], modes)["bus"]

    def held(self, x, modes, limit_mode=None):
        """The supply limit's margin in ``limit_mode``'s limit at the state's bus (> 0: held)."""
        V = self.bus(x, modes)
        return self._ctre(V, x[3], self.limit_in(limit_mode or modes[2]))[2]

    def run(self, t_max=20.0):
        """Each target's time (None: not reached by t_max), and the switches (t, what, from, to)."""
        d, e = self.f["drive"], self.f["elevator"]
        goals = [d["target"], e["target"]]
        t, x = 0.0, np.zeros(4)
        on, slipping, sup = True, self.latch is not None, "free" if self.supply else None
        since_off = since_sup = 0.0
        times, switches = [None, None], []
        if self.latch is not None:   # from rest the stall torque is past mu_s*N*r: it slips from the start
            cap_s = self.latch[0] * d["normal_force"] * d["radius"]
            assert d["ratio"] * d["efficiency"] * d["count"] * NEO["Ts"] > cap_s
            switches.append((0.0, "slip", "grip", "slip"))
        located = None
        while t < t_max and None in times:
            # The chain at t: the brownout, then the supply limit (automata in their order).
            while True:
                modes = (on, slipping, sup)
                if self.brownout and on and (located == "under" or self.bus(x, modes) < self.brownout[0]):
                    on, located = False, None
                    since_off = t
                    switches.append((t, "brownout", "on", "off"))
                    continue
                if self.brownout and not on and t >= since_off + self.brownout[2] - 1e-15 and located == "dwell":
                    on, located = True, None
                    switches.append((t, "brownout", "off", "on"))
                    continue
                if sup == "free" and on and (located == "holds" or self.held(x, modes) > 1e-9):
                    sup, since_sup, located = "holding", t, None
                    switches.append((t, "supply", "free", "holding"))
                    continue
                # Off, the controller draws nothing: the limit does not hold (supply_limit.py's note).
                if sup == "holding" and (not on or located == "lets_go" or self.held(x, modes) < -1e-9):
                    sup, located = "free", None
                    switches.append((t, "supply", "holding", "free"))
                    continue
                if sup == "holding" and located == "lower_dwell":
                    sup, located = "lower", None
                    switches.append((t, "supply", "holding", "lower"))
                    continue
                if sup == "lower" and (not on or located == "under_lower" or self.held(x, modes) < -1e-9):
                    sup, located = "free", None
                    switches.append((t, "supply", "lower", "free"))
                    continue
                break
            modes = (on, slipping, sup)
            events, names = [], []
            for k in range(2):
                if times[k] is None:
                    ev = (lambda _t, s, k=k: s[2 * k] - goals[k])
                    ev.direction = 1
                    events.append(ev), names.append(("target", k))
            if self.brownout and on:
                ev = (lambda _t, s, m=modes: self.bus(s, m) - self.brownout[0])
                ev.direction = -1
                events.append(ev), names.append(("under", None))
            if slipping and on:
                ev = (lambda _t, s, m=modes: self.grip_excess(self.bus(s, m), s[1]))
                ev.direction = -1
                events.append(ev), names.append(("grip", None))
            if sup in ("free", "holding", "lower") and on:
                ev = (lambda _t, s, m=modes: self.held(s, m))
                ev.direction = 1 if sup == "free" else -1
                events.append(ev), names.append(({"free": "holds", "holding": "lets_go", "lower": "under_lower"}[sup],
                                                 None))
            for ev in events:
                ev.terminal = True
            ends = [(t_max, None)]
            if not on:
                ends.append((since_off + self.brownout[2], "dwell"))
            if sup == "holding":
                ends.append((since_sup + self.supply[2], "lower_dwell"))
            end, at_end = min(ends, key=lambda e_: e_[0])
            self.V = self.E
            sol = solve_ivp(self.rhs(modes), (t, end), x, events=events, **TOL)
            hit = [(te[0], k) for k, te in enumerate(sol.t_events) if te.size]
            if hit:
                t_ev, k = min(hit)
                t, x = float(t_ev), sol.y_events[k][0]
                what, which = names[k]
                if what == "target":
                    times[which] = t
                    located = None
                elif what == "grip":
                    slipping, located = False, None
                    switches.append((t, "slip", "slip", "grip"))
                else:
                    located = what
            else:
                t, x, located = end, sol.y[:, -1], at_end
        return times, switches
