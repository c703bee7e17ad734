"""CTRE's lower supply current limit as hybrid.py automata, one per controller that has one.

Phoenix 6's rule (issue 17): the limit in force starts at supply_current_limit; once the
supply limit has held for supply_current_lower_time without a break, the limit in force
becomes supply_current_lower_limit; it stays there until the supply current the
commanded duty would draw unlimited falls below the lower limit, and then the upper
limit is in force again and the timer starts from zero the next time the limit holds.
A lower limit above the upper one has no effect, and a time of 0 is no lower limit
(no automaton: the run is the one without the keys).

The modes: "free" (upper limit in force, not holding), "holding" (upper limit in force and
holding: the dwell runs), "lower" (the lower limit in force), through the controller's
mode parameter ``lower_limit_in_force`` (components/electrical.py lower_limited).  Where
the limit holds is read from the state as the controller would: the supply current its
commanded terminal voltage (duty x bus, within the stator limit) would draw at the bus
as it is, above the limit in force.  For a controller alone on its battery that is the
supply current it would draw with no supply limit at all, the bus solved anew (the bus
only rises as the limit holds, and the commanded current with it), so the rule's two
readings agree.  The dwell is the parameter supply_current_lower_time, read from the
run's parameters by every engine (hybrid.Transition.dwell_parameter): an override, a
study's point (a sweep's, optimize's grid, min_time's full-duty run) or an FMU's start
value moves it.  (A sensitivity across a switch is not computed: simulate/derivatives.py.)

Whether the automaton exists is the file's: a time of 0 there is no lower limit, and a
lower limit above the upper one has no effect; the mechanism is then built without one.
So a study may not cross that line (``guards``, one line naming the key and the fix, not
a run that silently means something else): where the file has the lower limit, a study's
time must be above 0 (a 0 there would be the rule's "no lower limit", which this automaton
cannot be: it would take the lower limit at once); where the file's time is 0 it stays 0;
where the file's lower limit is above its upper one, a study keeps it at or above.  Where the
automaton exists, a study's lower limit above the upper one is the rule's "no effect":
the timer's transition is guarded by ``lower_applies`` (1 while the lower limit is not
above the upper, -1 else, constant along a run), so "lower" is never entered and the
result has no lower_limit_from, as for a file with those values.

While a [brownout] has the controller's outputs off (mechanism/brownout.py, its mode
parameter ``enabled`` 0) the controller draws no supply current, and the current its
command would draw is none either: a disabled output is neutral, whatever duty the robot
program last asked for.  So the limit does not hold there, and the rule reads plainly:
"held for supply_current_lower_time without a break" is broken, "holding" goes back to
"free" as the outputs go off (the timer starts from zero the next time the limit holds,
at the re-enable at the soonest); and in "lower" the current the command would draw has
fallen below the lower limit, so the upper limit is in force again.  That is also what
the controller does: CTRE's SupplyCurrentLowerTime counts the time the firmware spends
limiting to SupplyCurrentLimit, and a neutral output limits nothing.  In the indicators
the commanded current is multiplied by ``enabled`` (commanded_supply_current), so every
engine (IDAS's interpreter, the compiled loop, the FMU: they read these indicators)
switches at the brownout's own event, in the chain of switches at that instant.
"""
from __future__ import annotations

import casadi as ca


def automata(system, roles) -> tuple:
    from ..hybrid import Automaton, Transition
    out = []
    for ctl in roles.controllers:
        comp = system.components[ctl.component]
        values = comp.param_values
        time, lower = values.get("supply_current_lower_time"), values.get("supply_current_lower_limit")
        upper = values.get("supply_current_limit")
        if not time or lower is None or upper is None or lower > upper:
            continue
        motor = next(m for m in roles.motors if m.component == ctl.motor)
        drawn = commanded_supply_current(ctl, motor)
        n = ctl.component

        def limit(dae, key, n=n, ctl=ctl, motor=motor):
            return _count(dae, ctl, motor) * dae.expr(f"{n}.{key}")

        def lower_in_force(dae, n=n, ctl=ctl, motor=motor):
            return _count(dae, ctl, motor) * ca.fmin(dae.expr(f"{n}.supply_current_lower_limit"),
                                                     dae.expr(f"{n}.supply_current_limit"))
        out.append(Automaton(
            name="supply_limit", parameters=(f"{n}.lower_limit_in_force",),
            modes={"free": (0.0,), "holding": (0.0,), "lower": (1.0,)}, initial="free",
            transitions=(Transition("free", "holding", "holds"), Transition("holding", "free", "lets_go"),
                         Transition("holding", "lower", "lower_applies", time, f"{n}.supply_current_lower_time"),
                         Transition("lower", "free", "under_lower")),
            indicators={"holds": lambda dae, d=drawn, lim=limit: d(dae) - lim(dae, "supply_current_limit"),
                        # constant along a run: 1 where the lower limit is not above the upper (a
                        # study's values may put it above, where the rule gives it no effect)
                        "lower_applies": lambda dae, n=n: ca.if_else(
                            dae.expr(f"{n}.supply_current_lower_limit") <= dae.expr(f"{n}.supply_current_limit"),
                            1.0, -1.0),
                        "lets_go": lambda dae, d=drawn, lim=limit: lim(dae, "supply_current_limit") - d(dae),
                        "under_lower": lambda dae, d=drawn, lo=lower_in_force: lo(dae) - d(dae)},
            report=("holding", "lower")))
    return tuple(out)


def guards(system, roles) -> dict:
    """parameter -> (the range a study may set, why) for each controller with the lower
    limit's keys (the module's note): its time above 0 where the file has the automaton, 0
    where the file's time is 0; where the file's lower limit is above its upper one, the
    lower limit kept above the file's upper one and the upper under the file's lower."""
    from ..components.base import Bounds
    out = {}
    for ctl in roles.controllers:
        values = system.components[ctl.component].param_values
        if "supply_current_lower_time" not in values or values.get("supply_current_lower_limit") is None:
            continue
        key = f"{ctl.component}.supply_current_lower_time"
        lower, upper = values["supply_current_lower_limit"], values.get("supply_current_limit")
        if values["supply_current_lower_time"] and upper is not None and lower > upper:
            why = (f"the file's supply_current_lower_limit ({lower:g} A) is above its supply_current_limit "
                   f"({upper:g} A), where it has no effect, so the mechanism is built without it: give a lower "
                   "limit under the upper one in the file to study it")
            # (the two equal: the lower limit in force is the upper one, the run the same either way)
            out[f"{ctl.component}.supply_current_lower_limit"] = (Bounds(upper, 1e5), why)
            out[f"{ctl.component}.supply_current_limit"] = (Bounds(0.01, lower), why)
        elif values["supply_current_lower_time"]:
            out[key] = (Bounds(0, 1e3, lo_open=True), (
                "a time of 0 means no lower limit, and this mechanism is built with its lower limit: give a time "
                "above 0, or leave supply_current_lower_limit and supply_current_lower_time out of the file to "
                "run without it"))
        else:
            out[key] = (Bounds(0, 0), (
                "the file's time is 0 s, no lower limit, so the mechanism is built without one: give the time "
                "in the file to study it"))
    return out


def _count(dae, ctl, motor):
    """The controllers in parallel: the controller's own count, else its motors' (bound)."""
    try:
        return dae.expr(f"{ctl.component}.count")
    except KeyError:
        return dae.expr(motor.count)


def commanded_supply_current(ctl, motor):
    """dae -> the supply current of all ``ctl``'s controllers at the terminal voltage their
    duty commands (duty x bus, down to the stator limit's where that holds), the bus as it
    is: the motors' law is linear in the voltage, i(V) = i + (V - v_out)/R with R their
    resistance in parallel, V_nom/(count*I_stall).  None while a [brownout] has the outputs
    off (the module's note): the current times the controller's ``enabled`` mode, where it has one."""
    n = ctl.component

    def drawn(dae):
        i, v, bus, duty = (dae.expr(f"{n}.{k}") for k in ("i_out", "v_out", "v_bus", "duty"))
        r = dae.expr(motor.nominal_voltage) / (dae.expr(motor.count) * dae.expr(motor.stall_current))
        volts = duty * bus
        if ctl.current_limit is not None:
            volts = ca.fmin(volts, v + (_count(dae, ctl, motor) * dae.expr(ctl.current_limit) - i) * r)
        return _enabled(dae, n) * volts * (i + (volts - v) / r) / bus
    return drawn


def _enabled(dae, controller: str):
    """The controller's ``enabled`` mode (components/modes.py): 1 its outputs drive, 0 a
    brownout has them off; 1 without a [brownout] (no such parameter)."""
    try:
        return dae.expr(f"{controller}.enabled")
    except KeyError:
        return 1.0
