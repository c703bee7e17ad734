"""Modes: a parameter that a run switches at exact events (a hybrid system).

A mode is a Param that is exactly 0 or 1.  A component with modes writes each
residual as m*on + (1 - m)*off, so with m at 0 or 1 the equations of that mode hold
exactly, and the flat DAE stays one DAE.  The IDAS windows, the z solver and the last
stretch all read their parameters from one vector, so a mode change is made in one
place, the parameter vector (simulate/idas/events.py), and every solver follows it.
The slip latch and the lossy gear of issue 17 can use the same machinery.
"""
from __future__ import annotations

from .base import Bounds, Param

NEUTRALS = ("coast", "brake")   # what a disabled controller's outputs do
_CLASSES: dict[tuple[type, str], type] = {}
_TIMED: dict[tuple[type, float], type] = {}
OFF_TIME_PARAMETER = "brownout_off_time"   # the supply's parameter a [brownout]'s off_time is


def brownout_timed(supply_class: type, off_time: float) -> type:
    """``supply_class`` (a Battery) with a parameter ``brownout_off_time``, ``off_time`` (s) unless
    set: how long a [brownout] keeps the outputs on this supply off at the least, the dwell
    of its automaton (mechanism/brownout.py), a parameter so that a study or an FMU can vary it.
    No equation reads it: the engines read it from the run's parameters as the dwell."""
    key = (supply_class, float(off_time))
    if key not in _TIMED:
        class Timed(supply_class):
            brownout_off_time = Param("s", "[brownout] off_time: the least time a brownout keeps this supply's "
                                      "outputs off", float(off_time), Bounds(0, 1e3))

        Timed.__name__ = Timed.__qualname__ = supply_class.__name__
        Timed.__doc__ = supply_class.__doc__
        _TIMED[key] = Timed
    return _TIMED[key]


def switchable(controller_class: type, neutral: str) -> type:
    """``controller_class`` with an ``enabled`` mode: 1 drives as the class does, 0 is
    disabled (a roboRIO brownout).  Disabled, ``neutral`` "coast" leaves the motor
    terminals open (the motors draw no current) and "brake" shorts them (terminal
    voltage 0).  The disabled law replaces the class's first output equation (the one
    that sets the terminal voltage); any others (a current limit's v_cmd) stay, and
    only fix their own unknowns, which no longer reach the motors."""
    key = (controller_class, neutral)
    if key not in _CLASSES:
        class Switchable(controller_class):
            enabled = Param("1", "mode: 1 the outputs drive, 0 they are disabled (a brownout)", 1.0, Bounds(0, 1))

            def output_law(self):
                on = super().output_law()
                off = self.i_out if neutral == "coast" else self.v_out
                return [self.enabled * on[0] + (1 - self.enabled) * off] + on[1:]

        Switchable.__name__ = Switchable.__qualname__ = controller_class.__name__
        Switchable.__doc__ = controller_class.__doc__
        _CLASSES[key] = Switchable
    return _CLASSES[key]
