"""A run's result (transient.py's Simulator.run, the compiled loop's and IDAS's alike): the time
to the target or why not, the peaks and the lowest bus, the traces, the events' intervals."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .brownouts import Brownout


@dataclass
class Transient:
    """One run from rest to the target, SI; currents per motor except
    ``peak_supply_current`` (battery total).  A target never reached is a result, not an
    error: ``reached`` False, ``reason`` one sentence why, ``time_to_target`` None.

    Peaks and the minimum bus voltage are taken over the output grid, refined
    around an extreme that falls between grid points; None where there is no
    physical state to take them from (the model has none at rest), or where the
    work budget ran out short of the target (the motion's peaks are still ahead).
    """
    time_to_target: float | None        # s
    reached: bool
    reason: str | None                  # why not, when ``reached`` is False
    final_speed: float | None           # m/s or rad/s, at the target (or where the run ended)
    peak_current: float | None          # A per motor
    peak_supply_current: float | None   # A, the battery's total
    min_bus_voltage: float | None       # V
    # The samples: time [s], position [m or rad], speed [m/s or rad/s], motor_current [A per
    # motor], supply_current [A, battery total], bus_voltage [V].
    traces: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    notes: list[str] = field(default_factory=list)
    # The traces filled in for a plot (dense.py), computed only when a plot asks for them.
    dense: Callable[[], dict[str, np.ndarray]] | None = field(default=None, repr=False, compare=False)
    # Where the bus was under the roboRIO's brownout level (brownouts.py); with [brownout],
    # where the outputs were off (idas/events.py).
    brownouts: list[Brownout] = field(default_factory=list)
    # A run with modes (mech.automata): its switches in time order (hybrid.Switch).
    switches: list = field(default_factory=list, repr=False)
    # With the drive side a body behind the traction clamp (two_bodies.py): the wheel's speed
    # (the rim's, in the body's units) at the end, and the most it ran ahead of the body's
    # speed (the slip speed) on the samples; None otherwise.
    final_wheel_speed: float | None = None
    peak_slip_speed: float | None = None
    # With a slip latch (static and kinetic friction: mechanism/slip.py): the intervals
    # [start, end] the wheel slipped (end None: still slipping at the end); None without one.
    slip: list | None = None
    # A several-target run's transient.supply_limit, read on the whole DAE's samples
    # (several_supply.py); None otherwise (report_supply.py reads a one-target run's itself).
    supply_limit: dict | None = None

    def plotted_traces(self) -> dict[str, np.ndarray]:
        """The traces as a plot draws them: the samples, filled in where a straight line
        between two would stray from the curve (dense.py)."""
        return self.dense() if self.dense is not None else self.traces

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("time_to_target", "reached", "reason", "final_speed",
                                                "peak_current", "peak_supply_current", "min_bus_voltage")
                } | ({} if self.final_wheel_speed is None else {"final_wheel_speed": self.final_wheel_speed,
                                                                 "peak_slip_speed": self.peak_slip_speed}
                     ) | {"brownouts": [b.as_dict() for b in self.brownouts]
                          } | ({} if self.slip is None else {"slip": [[float(a), None if b is None else float(b)]
                                                                      for a, b in self.slip]})

    def with_wheel(self, wheel, X: np.ndarray, p) -> "Transient":
        """This result with the wheel's speed trace and figures from the states X, where the
        mechanism has a wheel of its own (two_bodies.wheel_speed_function)."""
        if wheel is not None and X.shape[1]:
            speeds = wheel(X, p)   # two_bodies.WheelSpeed
            self.traces["wheel_speed"] = speeds
            self.final_wheel_speed = float(speeds[-1])
            self.peak_slip_speed = float(np.max(speeds - self.traces["speed"]))
        return self
