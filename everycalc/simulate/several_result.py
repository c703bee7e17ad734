"""What a run of several targets answers (several.py, several_hybrid.py): each target's
Transient, each supply's shared figures."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .transient import Transient


@dataclass
class SupplyFigures:
    """The shared figures of one supply over the whole run, SI; with [brownout], each
    interval its controllers' outputs were off (None without the section: no key in the JSON)."""
    peak_supply_current: float | None   # A, the battery's total
    min_bus_voltage: float | None       # V
    brownouts: list | None = None       # brownouts.Brownout, time order

    def as_dict(self) -> dict:
        return {"peak_supply_current": self.peak_supply_current, "min_bus_voltage": self.min_bus_voltage} | (
            {} if self.brownouts is None else {"brownouts": [b.as_dict() for b in self.brownouts]})


@dataclass
class SeveralRun:
    """One run of a mechanism with several targets: each target's Transient (its time,
    its motors' peak, and the battery's peak current and lowest bus up to its time),
    each supply's figures over the whole run, and the run's samples."""
    transients: dict[str, Transient]
    supplies: dict[str, SupplyFigures]
    traces: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    notes: list[str] = field(default_factory=list)
