"""The per-model C sources: CasADi's generated code and the filled-in config.h.

Three plain C functions of (x, z, p), generated from the same SX expressions
the studies use: the loop's residual with its Jacobian in z (for the FMU's
Newton solve; CasADi 3.8 cannot generate its own Newton rootfinder), the
states' derivatives, and the outputs with the calculated parameters.
"""
from __future__ import annotations

import importlib.resources
import math
import string
from pathlib import Path

import casadi as ca

from ..simulate.compiled import automata_table
from ..simulate.evaluate import NO_LIMIT_FACTOR, starting_guess
from .interface import Interface

GENERATED = "model_functions"


def source_files() -> Path:
    """The folder of the shipped generic sources: ``fmu/`` in the repository, installed
    as ``everycalc.fmu_sources``.  Run from a checkout (the tests, with everycalc
    imported from the source tree beside an ordinary install), it is the checkout's."""
    beside = Path(__file__).resolve().parents[2] / "fmu"
    if (beside / "src" / "model.c").is_file():
        return beside
    return Path(str(importlib.resources.files("everycalc.fmu_sources")))


def casadi_functions(iface: Interface) -> list[ca.Function]:
    dae = iface.dae
    args = [dae.xs, dae.zs, dae.ps]
    empty = ca.SX(0, 1)
    return [
        ca.Function("ec_residual", args, [dae.algs, ca.densify(ca.jacobian(dae.algs, dae.zs))]),
        ca.Function("ec_derivatives", args, [dae.odes]),
        ca.Function("ec_outputs", args, [ca.vertcat(*iface.outputs),
                                         ca.vertcat(*iface.calculated) if iface.calculated else empty]),
        # the automata's indicators (hybrid.indicator_function), as the compiled loop's
        automata_table.indicators(dae, iface.mech.automata, "ec_indicators"),
        # and their rates along the DAE (hybrid.indicator_rate): Co-Simulation's steps' tangents
        automata_table.indicator_rates(dae, iface.mech.automata, "ec_indicator_rates"),
    ]


def write_generated(iface: Interface, folder: Path) -> None:
    gen = ca.CodeGenerator(f"{GENERATED}.c", {"with_header": True})
    for f in casadi_functions(iface):
        gen.add(f)
    gen.generate(str(folder) + "/")


def _c_list(values, fmt=repr) -> str:
    return ", ".join(fmt(v) for v in values)


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_double(x: float) -> str:
    return repr(float(x)) if math.isfinite(x) else ("INFINITY" if x > 0 else "-INFINITY")


def loop_indices(iface: Interface) -> tuple[list[int], list[int]]:
    """The indices in p of every supply's resistance and every controller's current limit:
    model.c's continuation starts with the resistances at 0 and, failing that, the limits
    lifted, as the Python side's (evaluate.continuation_starts) does."""
    roles = iface.mech.roles
    resistances = [iface.index(s.resistance) for s in roles.supplies]
    limits = [iface.index(c.current_limit) for c in roles.controllers if c.current_limit]
    return [i for i in resistances if i >= 0], [i for i in limits if i >= 0]


def bus_guesses(iface: Interface) -> tuple[list[int], list[int]]:
    """The z index of each bus voltage among z and the p index of its battery's EMF, where
    model.c's continuation starts it (evaluate.starting_guess, the Python side's)."""
    rows, cols = starting_guess(iface.mech).nonzero()
    return [int(r) for r in rows], [int(c) for c in cols]


def no_limit_factor(iface: Interface) -> float:
    """The factor the Python side's continuation without the current limits multiplies them
    by (evaluate.NO_LIMIT_FACTOR), so model.c's continuation is the same; 1 (unused:
    N_LIMITS is 0) for a model without a limit."""
    return NO_LIMIT_FACTOR if loop_indices(iface)[1] else 1.0


def _c_indices(indices: list[int]) -> str:
    """A C initializer of indices; {-1} where there are none (C has no empty arrays; the
    count beside it says none)."""
    return _c_list(indices, str) if indices else "-1"


def config_header(iface: Interface, model_identifier: str, token: str) -> str:
    dae = iface.dae
    template = (source_files() / "templates" / "config.h.in").read_text()
    p_units = [dae.units.get(n, "1") for n in dae.p_names]
    resistances, limits = loop_indices(iface)
    bus_z, bus_emf = bus_guesses(iface)
    return string.Template(template).substitute(
        model_name=iface.mech.name.replace("*/", "* /"),
        model_identifier=model_identifier, token=token,
        nx=len(dae.x), nz=len(dae.z), np=len(dae.p), ny=len(iface.outputs), nc=len(iface.calculated),
        nu=len(iface.inputs), i_input=_c_indices(iface.input_indices()),
        nm=len(iface.modes), ni=len(iface.indicators), n_automata=len(iface.mech.automata),
        i_mode=_c_indices(iface.mode_indices()), automata=automata_table.table_c(dae, iface.mech.automata, "HY_TABLE"),
        p_index=_c_indices(iface.parameter_indices()),
        n_resistances=len(resistances), i_resistances=_c_indices(resistances),
        n_limits=len(limits), i_limits=_c_indices(limits), no_limit_factor=_c_double(no_limit_factor(iface)),
        n_bus_guess=len(bus_z), i_bus_z=_c_indices(bus_z), i_bus_emf=_c_indices(bus_emf),
        x_start=_c_list(map(float, dae.x0)), x_nominal=_c_list(map(float, iface.x_nominal)),
        p_start=_c_list(map(float, dae.p_values)),
        p_lo=_c_list([_c_double(b[0]) for b in iface.p_bounds], str),
        p_hi=_c_list([_c_double(b[1]) for b in iface.p_bounds], str),
        p_lo_open=_c_list([int(b[2]) for b in iface.p_bounds], str),
        p_whole=_c_list([int(b[3]) for b in iface.p_bounds], str),
        p_below=_c_list([b[4] for b in iface.p_bounds], str),
        p_name=_c_list(dae.p_names, _c_string),
        p_unit=_c_list(p_units, _c_string),
        var_name=_c_list([v.name for v in iface.variables], _c_string),
    )


# The shipped generic sources each FMU carries, and the C files compiled of them.
COMMON = ["model.h", "model.c", "events.c", "state.c", "solver.h", "solver.c", "dopri5.h", "automata.h"]
WRAPPER = {3: ["fmi3_functions.c", "fmi3_unsupported.c"], 2: ["fmi2_functions.c"]}


def compiled_files(fmi_version: int) -> list[str]:
    """The C files of an FMU's sources, generated one included (buildDescription, FMI 2's list)."""
    return WRAPPER[fmi_version] + [f for f in COMMON if f.endswith(".c")] + [f"{GENERATED}.c"]


def write_sources(iface: Interface, folder: Path, model_identifier: str, token: str, fmi_version: int) -> list[str]:
    """Every C source of the FMU into ``folder``; returns the names of the files to compile."""
    src = source_files() / "src"
    for name in COMMON + WRAPPER[fmi_version]:
        (folder / name).write_text((src / name).read_text())
    (folder / "config.h").write_text(config_header(iface, model_identifier, token))
    write_generated(iface, folder)
    return compiled_files(fmi_version)
