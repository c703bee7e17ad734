"""The [brownout] section: how a roboRIO disables the outputs when the bus sags.

Without the section a run only notes where the bus fell under ROBORIO_2 (6.75 V,
the roboRIO 2's default brownout level).  With it, every controller on the supply
is disabled when the bus falls below ``voltage`` and enabled again once the bus is
above ``recovery`` and ``off_time`` has passed since it went off.  ``off_time``
defaults to one 20 ms robot loop: an assumption of EveryCalc's, not a documented
roboRIO figure.

``off_time`` is a parameter of each supply the section acts on, ``NAME.brownout_off_time``
(components/modes.brownout_timed; a template file's ``brownout.off_time`` names its
battery's), the automaton's dwell read from the run's parameters by every engine: an
override, a study's point or an FMU's start value moves it.  Any value in [0, 1000] s
means what it means in the file (0: back on as soon as the bus is above ``recovery``).
``voltage`` and ``recovery`` stay the file's: they are constants of the indicators.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..components.base import Bounds
from ..components.modes import NEUTRALS, OFF_TIME_PARAMETER
from ..errors import EveryCalcError, shown

ROBORIO_2 = 6.75        # V: the roboRIO 2's default brownout level (the roboRIO 1's is fixed at 6.3 V)
RECOVERY = 7.5          # V
OFF_TIME = 0.02         # s: one robot loop (an assumption)
VOLTAGE_BOUNDS = Bounds(0, 1000, lo_open=True)
TIME_BOUNDS = Bounds(0, 1e3)
# The section's keys as templates.SCHEMA reads them: key -> (kind, bounds).
KEYS = {"voltage": ("voltage", VOLTAGE_BOUNDS), "recovery": ("voltage", VOLTAGE_BOUNDS),
        "off_time": ("time", TIME_BOUNDS), "neutral": ("str", None)}


@dataclass(frozen=True)
class BrownoutSettings:
    voltage: float = ROBORIO_2      # V: below it, the outputs are disabled
    recovery: float = RECOVERY      # V: the bus must be back above it
    off_time: float = OFF_TIME      # s: the least time the outputs stay off
    neutral: str = "coast"          # "coast" (no current) or "brake" (terminal voltage 0)


def settings(section: dict) -> BrownoutSettings | None:
    """The settings of a [brownout] section already read in SI (None: no section)."""
    if not section:
        return None
    s = BrownoutSettings(**section)
    if s.neutral not in NEUTRALS:
        raise EveryCalcError(f"brownout.neutral = {shown(s.neutral)} is not known; give \"coast\" (the motors draw "
                             "no current) or \"brake\" (their terminals shorted).")
    if s.recovery < s.voltage:
        raise EveryCalcError(f"brownout.recovery ({s.recovery:g} V) is below brownout.voltage ({s.voltage:g} V); "
                             "the bus must recover above the level it browned out at: raise recovery.")
    return s


def read(section, value) -> BrownoutSettings | None:
    """A graph file's top-level [brownout] table (None: absent) read with ``value(key,
    written, kind, bounds)``, the file's reader of one value (units, range)."""
    if section is None:
        return None
    if not isinstance(section, dict):
        raise EveryCalcError(f"brownout must be a table, [brownout] with its keys, got {shown(section)}.")
    for key in section:
        if key not in KEYS:
            raise EveryCalcError(f"unknown key {shown('brownout.' + str(key))}. Known keys in [brownout]: "
                                 f"{', '.join(KEYS)}.")
    read_ = {k: value(f"brownout.{k}", v, *KEYS[k]) for k, v in section.items()}
    return settings(read_ | {"neutral": read_.get("neutral", "coast")})


def automata(s: BrownoutSettings | None, roles) -> tuple:
    """The rule of ``s`` as hybrid.py's automata, one per supply: "on" (every controller
    on it enabled) and "off" (all disabled), the outputs going off when the bus falls
    under ``voltage`` and on again once ``off_time`` has passed and the bus is above
    ``recovery``.  A re-enable whose bus is at once under ``voltage`` goes off again at
    that instant (the automaton's chain of switches): the model has no motor inductance."""
    from ..hybrid import Automaton, Transition
    if s is None:
        return ()
    out = []
    for supply in roles.supplies:
        modes = tuple(f"{c.component}.enabled" for c in roles.controllers if c.supply == supply.component)
        if not modes:
            continue
        bus = supply.bus
        out.append(Automaton(
            name="brownout", parameters=modes, modes={"on": (1.0,) * len(modes), "off": (0.0,) * len(modes)},
            initial="on",
            transitions=(Transition("on", "off", "under"),
                         Transition("off", "on", "recovered", s.off_time, f"{supply.component}.{OFF_TIME_PARAMETER}")),
            indicators={"under": lambda dae, bus=bus: s.voltage - dae.expr(bus),
                        "recovered": lambda dae, bus=bus: dae.expr(bus) - s.recovery},
            report=("off",)))
    return tuple(out)
