"""EveryCalc: transient design calculations for motor-driven mechanisms.

The pipeline, one module a stage:
    mechanism file (mechanism.py) -> components (components/) -> connected system
    and flat DAE (system.py, dae.py) -> studies (studies/) -> result (report.py)

Python use mirrors the command line::

    import everycalc
    mech = everycalc.load("models/case_b_elevator.toml")
    result = everycalc.solve(mech)
    result.transient.time_to_target     # s
    result.steady_state.stall_load      # N
"""
from __future__ import annotations

from pathlib import Path

from .errors import EveryCalcError
from .fmu.export import export_fmu
from .mechanism import Mechanism, Target
from .report import Result
from .studies.steady_state import SteadyState, steady_state
from .studies.transient import Simulator, Transient, time_to_target
from .studies.min_time import MinTime, min_time
from .studies.optimize import Optimum, optimize
from .studies.sensitivity import Sensitivities, sensitivities
from .studies.sweep import Sweep, SweepResult, sweep
from .system import System

__all__ = ["EveryCalcError", "Mechanism", "MinTime", "Optimum", "Result", "Sensitivities", "Simulator",
           "SteadyState", "Sweep", "SweepResult", "System", "Target", "Transient", "export_fmu", "load",
           "min_time", "optimize", "sensitivities", "solve", "steady_state", "sweep", "time_to_target"]


def load(path: str | Path) -> Mechanism:
    """Read a mechanism file (TOML; quantities as unit strings, plain numbers SI)."""
    return Mechanism.from_file(path)


def solve(mech: Mechanism, **overrides: float) -> Result:
    """Steady-state figures and the transient to the target, all SI.

    ``overrides`` set DAE parameters by name (``{"battery.resistance": 0.02}``)
    without rebuilding anything; ``everycalc inspect`` lists the names.
    """
    sim = Simulator(mech)
    p = mech.dae.parameters(**overrides)
    return Result(mech, steady_state(mech, p, ev=sim.ev), sim.run(p))
