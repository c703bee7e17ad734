"""EveryCalc: transient design calculations for motor-driven mechanisms.

The pipeline, one module a stage:
    mechanism file (mechanism.py) -> components (components/) -> connected system
    and flat DAE (system.py, dae.py) -> engine (simulate/) -> studies (studies/) -> result (report.py)

Python use mirrors the command line::

    import everycalc
    mech = everycalc.load("models/case_b_elevator.toml")
    result = everycalc.solve(mech)
    result.transient.time_to_target     # s
    result.steady_state.stall_load      # N

Every study takes the mechanism, what it asks, then parameter overrides by name (a
parameter or a file's key, SI, range-checked as in a file): ``solve(mech, **overrides)``,
``steady_state(mech, **overrides)``, ``time_to_target(mech, **overrides)``, ``sweep(mech, axes, **overrides)``,
``optimize(mech, vary, bounds, **overrides)``, ``min_time(mech, **overrides)``,
``sensitivities(mech, **overrides)``, ``linearize(mech, points, **overrides)``,
``feedforward(mech, target=None, **overrides)`` (several targets: name one).  Bad input raises EveryCalcError; a study that
cannot answer returns its result with ``reached`` False and a ``reason``
(docs/architecture.md, "The public API").
"""
from __future__ import annotations

import importlib
from pathlib import Path

from .errors import EveryCalcError
from .inspection import notebook
from .mechanism import Mechanism, Target
from .report import Result
from .simulate import Simulator, SteadyState, Transient, steady_state
from .system import System

notebook.install()  # a notebook cell shows a Mechanism or its Dae as its equations

# The design studies and the FMU export, imported on first use (PEP 562): a solve from the
# command line should not pay for IPOPT's problem builders or the FMU's code generator.
_LAZY = {"SeveralResult": ".report_several", "export_fmu": ".fmu.export", "cosimulate": ".fmu.cosim",
         "MinTime": ".studies.min_time", "min_time": ".studies.min_time",
         "Optimum": ".studies.optimize", "optimize": ".studies.optimize", "Sensitivities": ".studies.sensitivity",
         "sensitivities": ".studies.sensitivity", "Sweep": ".studies.sweep", "SweepResult": ".studies.sweep",
         "sweep": ".studies.sweep", "Axis": ".studies.design", "linearize": ".studies.linearize",
         "LinearModel": ".studies.linearize", "feedforward": ".studies.linearize",
         "Feedforward": ".studies.linearize", "describe": ".inspection.equations",
         "structure": ".inspection.structure", "mechanism_latex": ".inspection.latex",
         "save_diagram": ".inspection.diagram"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'everycalc' has no attribute {name!r}")


__all__ = ["Axis", "EveryCalcError", "Feedforward", "LinearModel", "Mechanism", "MinTime", "Optimum",
           "Result", "Sensitivities", "SeveralResult", "Simulator", "SteadyState", "Sweep", "SweepResult",
           "System", "Target", "Transient", "cosimulate", "describe", "export_fmu", "feedforward", "linearize", "load", "mechanism_latex",
           "min_time", "optimize", "save_diagram", "sensitivities", "solve", "steady_state", "structure",
           "sweep", "time_to_target"]


def load(path: str | Path, components=None) -> Mechanism:
    """Read a mechanism file (TOML; every quantity with a dimension as a unit string,
    "2 in"; a bare number there is refused, never guessed): a template (``kind = "linear"``)
    or a graph of components (``[components.NAME]`` and ``connections``).  A graph's
    ``type`` may name your own Component classes, given as ``components``: a list of
    them (``[Damper]``), a dict of type name -> class, or the path of a .py file defining
    them (loading it runs it), as ``--components`` does (docs/components.md)."""
    return Mechanism.from_file(path, components=components)


def solve(mech: Mechanism, **overrides: float) -> Result:
    """Steady-state figures and the transient to the target, all SI.

    ``overrides`` set DAE parameters by name (``**{"battery.resistance": 0.02}``), or by
    the file's key for one (``**{"drive.diameter": 0.1}``: a 0.05 m radius), without
    rebuilding anything, each checked as a value in a file is; ``everycalc inspect``
    lists the names.  A target not reached is ``result.transient.reached`` False with its
    ``reason``, not an error.

    A mechanism with several targets (a drivetrain and an elevator on one battery) gets a
    ``SeveralResult`` instead: each target's Result by its name in ``targets``, each
    supply's peak current and lowest bus in ``supplies`` (simulate/several.py).
    """
    if len(mech.roles.targets) > 1:
        from .report_several import solve_several
        return solve_several(mech, mech.dae.parameters(**overrides))
    sim = Simulator(mech)
    p = mech.dae.parameters(**overrides)
    return Result(mech, steady_state(mech, p=p, _ev=sim.ev), sim.run(p), p)


def time_to_target(mech: Mechanism, *, p=None, **overrides: float) -> Transient:
    """The run from rest to the target alone (``solve`` without the steady state), SI, at the
    file's values with ``overrides`` by name, checked as in a file (``p``: a vector made with
    ``dae.parameters``).  ``Simulator(mech).run(p)`` reuses its integrators across runs."""
    if p is not None and overrides:
        raise EveryCalcError(f"give either a parameter vector p or overrides by name "
                             f"({', '.join(overrides)}), not both.")
    return Simulator(mech).run(mech.dae.parameters(**overrides) if p is None else p)
