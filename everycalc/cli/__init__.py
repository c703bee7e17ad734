"""The ``everycalc`` command: parse arguments, call the API, print.  Nothing else.

One module a command (``solve``, ``inspect``, ``motors``, ...), each with
``add_parser(subparsers)`` and ``run(args) -> exit code``; this module only
assembles them and turns an EveryCalcError into one line and exit code 2 (the
machine's time limit, studies.machine_time, into one line and exit code 1; Ctrl-C, even where
CasADi swallowed it, simulate/interrupts.py, into one line and exit code 130).
Commands import the API lazily, so ``everycalc --help`` stays quick.
"""
from __future__ import annotations

import argparse
import os
import sys

from ..errors import EveryCalcError
from ..simulate import interrupts
from ..simulate.machine_time import MachineTimeLimit
from . import fmu, inspect, linearize, motors, optimize, sensitivity, solve, sweep

# In the order ``everycalc --help`` lists them.
COMMANDS = [solve, inspect, linearize, sweep, optimize, sensitivity, fmu, motors]

DESCRIPTION = """\
EveryCalc: how fast, how much current, and how long until a motor-driven
mechanism (drivetrain, elevator, arm, flywheel) reaches its target.

A mechanism file (TOML) names the motor, gearbox, battery, load and target,
or wires components by name (a graph file: models/case_b_graph.toml);
quantities are unit strings such as "12 in", "154 lbf" or "13180 rpm".
Examples are in the models/ folder.
"""

EXAMPLES = """\
examples:
  everycalc solve models/case_b_elevator.toml              table in the file's units
  everycalc solve models/case_b_elevator.toml --json       SI figures as JSON
  everycalc solve models/case_b_elevator.toml --plot b.png the transient as a figure
  everycalc inspect models/case_b_elevator.toml            the model's equations, as written and flat
  everycalc inspect models/case_b_elevator.toml --graph    the same mechanism as a graph file
  everycalc solve graph.toml --components parts.py         a graph with your own components
  everycalc linearize models/case_b_elevator.toml          A, B, C, D and the feedforward constants
  everycalc sweep models/case_b_elevator.toml --vary gearbox.ratio=60:300:50 --plot s.png
  everycalc optimize models/case_b_elevator.toml --vary gearbox.ratio
  everycalc optimize models/elevator_kraken.toml --min-time --plot m.png
  everycalc sensitivity models/case_b_elevator.toml        derivatives per parameter
  everycalc fmu export models/case_b_elevator.toml         the mechanism as an FMU (FMI 3, ME and CS)
  everycalc motors                                         the motor library
"""


def package_version() -> str:
    """The version of the everycalc that runs: a checkout's pyproject.toml when run from one
    (its metadata, if any, may be another checkout's install), else the installed metadata."""
    from pathlib import Path

    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    if pyproject.is_file():
        import tomllib
        try:
            project = tomllib.loads(pyproject.read_text()).get("project", {})
        except (OSError, tomllib.TOMLDecodeError):
            project = {}
        if project.get("name") == "everycalc" and "version" in project:
            return str(project["version"])
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("everycalc")
    except PackageNotFoundError:
        return "unknown (not installed, and no pyproject.toml beside the package)"


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="everycalc", description=DESCRIPTION, epilog=EXAMPLES,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"everycalc {package_version()}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.add_parser(sub).set_defaults(run=command.run)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    with interrupts.watched():
        try:
            code = args.run(args)
        except BaseException as e:   # noqa: B036 (re-raised below unless handled)
            # Ctrl-C, or an error it caused (CasADi raises a RuntimeError in its place): the interrupt
            code = None if isinstance(e, KeyboardInterrupt) or interrupts.interrupted() else _failed(e)
        if code is None or interrupts.interrupted():
            print("everycalc: interrupted", file=sys.stderr)
            return 130    # as a shell reports a command that SIGINT ended
        return code


def _failed(e: BaseException) -> int:
    """The exit code of a command that raised ``e``, its one line printed; ``e`` raised again
    if it is not one the command line handles."""
    if isinstance(e, EveryCalcError):
        print(f"everycalc: error: {e}", file=sys.stderr)
        return 2
    if isinstance(e, MachineTimeLimit):  # not the user's input, and no answer: one line, exit 1
        print(f"everycalc: error: {e}", file=sys.stderr)
        return 1
    if isinstance(e, BrokenPipeError):  # `everycalc inspect ... | head`: the reader left, nothing is wrong
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    raise e
