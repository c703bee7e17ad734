"""``everycalc fmu check``: validate an FMU, run both its interfaces, compare with IDAS.

fmpy's ``validate_fmu`` checks the model description; ``simulate_fmu`` runs
Model Exchange (fmpy's CVode at a tight tolerance) and Co-Simulation (the
FMU's own solver at a 10 ms step) at its start inputs (the file's duties: full
duty unless the file says otherwise) over the default experiment; the report says
which (``held``), read from the FMU itself.
Given the mechanism file, the same run with IDAS (``IdasLoop``) is the
reference: the largest difference of each output, relative to its range over
the run, must stay within TOLERANCES.  An FMU made from another mechanism (its
``model_hash`` annotation not the file's) is refused before anything runs; one
made from the same mechanism with other values is run, and the values named.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism
from .idas_loop import TRACES, IdasLoop
from .interface import INPUT, inputs, kind_of

OUTPUTS = TRACES[1:-1]      # a one-target FMU's; an FMU's own are in its model description
ME_RTOL = 1e-10     # CVode's relative tolerance for the Model Exchange run
CS_STEP = 0.01      # s, the Co-Simulation communication step
TOLERANCES = {"ModelExchange": 1e-6, "CoSimulation": 1e-5}   # of each output's range


@dataclass
class CheckReport:
    problems: list[str]
    stop_time: float
    final: dict[str, dict[str, float]] = field(default_factory=dict)        # interface -> output -> value
    other_values: list[str] = field(default_factory=list)   # the FMU's start values that are not the file's
    differences: dict[str, dict[str, float]] = field(default_factory=dict)  # interface -> output -> of range
    outputs: list[str] = field(default_factory=lambda: list(OUTPUTS))     # the FMU's, in order
    inputs: dict[str, tuple[float, str]] = field(default_factory=dict)  # name -> (start, unit): as the runs hold them

    @property
    def ok(self) -> bool:
        return not self.problems and all(d <= TOLERANCES[kind] for kind, diffs in self.differences.items()
                                         for d in diffs.values())


def scale_of(trace: np.ndarray) -> float:
    """An output's range over the run; its size where it hardly moves (a bus with no sag,
    a slipping clutch's constant current)."""
    rng, size = float(np.ptp(trace)), float(np.max(np.abs(trace)))
    return rng if rng >= 1e-3 * size else max(size, 1e-300)


def differences(run: dict, ref: dict, names=OUTPUTS) -> dict[str, float]:
    return {k: float(np.max(np.abs(np.asarray(run[k]) - ref[k]))) / scale_of(ref[k]) for k in names}


def check_fmu(path: str | Path, mech: Mechanism | None = None) -> CheckReport:
    from .interface import with_varying_inputs
    try:
        from fmpy import read_model_description, simulate_fmu
        from fmpy.validation import validate_fmu
    except ImportError:
        raise EveryCalcError("fmu check needs fmpy: pip install \"everycalc[fmu]\".") from None
    path = Path(path)
    if not path.is_file():
        raise EveryCalcError(f"{path}: no such file; give the path of an .fmu file.")
    try:
        md = read_model_description(str(path))
    except Exception as e:
        raise EveryCalcError(f"{path} is not a readable FMU: {e}") from None
    if mech is not None:
        mech = with_varying_inputs(mech)   # the FMU's model (export.py)
        _same_mechanism(path, mech)
    report = CheckReport(problems=validate_fmu(str(path)), stop_time=float(md.defaultExperiment.stopTime),
                         outputs=[v.name for v in md.modelVariables if v.causality == "output"],
                         inputs=_inputs(md))
    if mech is not None:
        report.other_values = _other_values(md, mech)
    runs = {}
    for kind, opts in (("ModelExchange", {"relative_tolerance": ME_RTOL}), ("CoSimulation", {})):
        try:
            runs[kind] = simulate_fmu(str(path), fmi_type=kind, stop_time=report.stop_time,
                                      output_interval=CS_STEP, output=report.outputs, **opts)
        except Exception as e:
            report.problems.append(f"{kind}: the simulation failed: {e}")
            continue
        report.final[kind] = {k: float(runs[kind][k][-1]) for k in report.outputs}
    if mech is not None:
        values = dict(zip(mech.dae.p_names, map(float, mech.dae.p_values)))
        held = {u.name: values[u.parameter] for u in inputs(mech)}   # the file's, as the FMU's starts
        loop = IdasLoop(mech)
        for kind, run in runs.items():
            ref = loop.run_at(lambda t, y: held, run["time"])
            report.differences[kind] = differences(run, ref, report.outputs)
    return report


def _inputs(md) -> dict[str, tuple[float, str]]:
    """Each input's start value and unit, once per value reference (FMI 2 lists an alias, such as
    the controller's own name for its duty, as another input of the same reference)."""
    out, seen = {}, set()
    for v in md.modelVariables:
        if v.causality == "input" and v.alias is None and v.valueReference not in seen:
            seen.add(v.valueReference)
            out[v.name] = (float(v.start), v.unit or "")
    return out


def _same_mechanism(path: Path, mech: Mechanism) -> None:
    from .interface import model_hash
    from .model_description import read_model_annotation

    made_from = read_model_annotation(path)
    if made_from is None:
        raise EveryCalcError(f"{path} does not say which mechanism it was made from (an FMU of another tool, "
                             f"or of an older EveryCalc): export the file again and check that FMU.")
    if made_from.get("hash") != model_hash(mech):
        raise EveryCalcError(f"{path} was made from another mechanism ({made_from.get('name')}, "
                             f"{made_from.get('kind')}) than the file's ({mech.name}, {kind_of(mech)}): give the file "
                             f"it was exported from, or export this file and check that FMU.")


def _other_values(md, mech: Mechanism) -> list[str]:
    """'name: FMU value (file value)' for each parameter and state start that differs."""
    dae = mech.dae
    starts = {v.name: float(v.start) for v in md.modelVariables if v.start is not None and v.alias is None}
    file_values = dict(zip(dae.p_names, map(float, dae.p_values))) | dict(zip(dae.x_names, map(float, dae.x0)))
    for u in inputs(mech):
        file_values[u.name] = file_values.pop(u.parameter)
    return [f"{name} {starts[name]:.10g} (file {value:.10g})" for name, value in file_values.items()
            if name in starts and not math.isclose(starts[name], value, rel_tol=1e-12, abs_tol=1e-300)]


def held(report: CheckReport) -> str:
    """What the runs held the inputs at (simulate_fmu gives none: each stays at its start):
    "full duty" where every duty is 1, else each duty's value; then every other input's."""
    duties = {k: v for k, (v, _) in report.inputs.items() if k == INPUT or k.endswith(f".{INPUT}")}
    said = (["full duty"] if duties and all(v == 1.0 for v in duties.values())
            else [f"{k} {v:g}" for k, v in duties.items()])
    said += [f"{k} {v:g} {unit}".rstrip() for k, (v, unit) in report.inputs.items() if k not in duties]
    return ", ".join(said) or "no inputs"


def format_report(report: CheckReport, path, mech_file=None) -> str:
    lines = [f"{path}: validation (fmpy validate_fmu): "
             + ("no problems" if not report.problems else f"{len(report.problems)} problem(s)")]
    lines += [f"  {p}" for p in report.problems]
    if report.other_values:
        lines.append(f"exported with other values than {mech_file or 'the mechanism'} (SI): "
                     + ", ".join(report.other_values))
    kinds = list(report.final)
    width = max([16, *(len(n) + 2 for n in report.outputs)])
    if kinds:
        lines.append(f"{held(report)} from the start to {report.stop_time:g} s (Model Exchange: CVode, rtol {ME_RTOL:g}; "
                     f"Co-Simulation: the FMU's solver, {CS_STEP * 1000:g} ms steps)")
    if report.differences:
        lines.append(f"largest difference from IDAS on {mech_file}, relative to the output's range:")
        lines.append(f"  {'output':<{width}}" + "".join(f"{k:>16}" for k in kinds))
        for name in report.outputs:
            lines.append(f"  {name:<{width}}" + "".join(f"{report.differences[k][name]:>16.2e}" for k in kinds))
        lines.append(f"  {'tolerance':<{width}}" + "".join(f"{TOLERANCES[k]:>16.0e}" for k in kinds))
    elif kinds:
        lines.append("final values (give the mechanism file to compare with IDAS):")
        for name in report.outputs:
            lines.append(f"  {name:<{width}}" + "".join(f"{report.final[k][name]:>16.8g}" for k in kinds))
    lines.append("ok" if report.ok else "FAILED")
    return "\n".join(lines)
