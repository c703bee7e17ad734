"""The ``everycalc`` command: parse arguments, call the API, print.  Nothing else."""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from pathlib import Path

from .errors import EveryCalcError

DESCRIPTION = """\
EveryCalc: how fast, how much current, and how long until a motor-driven
mechanism (drivetrain, elevator, arm, flywheel) reaches its target.

A mechanism file (TOML) names the motor, gearbox, battery, load and target;
quantities are unit strings such as "12 in", "154 lbf" or "13180 rpm".
Examples are in the models/ folder.
"""

EXAMPLES = """\
examples:
  everycalc solve models/case_b_elevator.toml              table in the file's units
  everycalc solve models/case_b_elevator.toml --json       SI figures as JSON
  everycalc solve models/case_b_elevator.toml --plot b.png the transient as a figure
  everycalc inspect models/case_b_elevator.toml            the flat model's equations
  everycalc motors                                         the motor library
"""


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="everycalc", description=DESCRIPTION, epilog=EXAMPLES,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)
    solve = sub.add_parser("solve", help="steady-state figures and time to target",
                           description="Steady-state figures (free, adjusted and loaded speed, current, "
                                       "stall load) and the transient from rest to the target.")
    solve.add_argument("file", help="mechanism file (.toml)")
    solve.add_argument("--json", action="store_true", help="print SI figures as JSON instead of a table")
    solve.add_argument("--plot", metavar="PNG", help="also write a figure of the transient to PNG")
    inspect = sub.add_parser("inspect", help="print the flattened model's equations",
                             description="The flat DAE the solver sees: states, algebraic variables, "
                                         "parameters with their values, and the equations.")
    inspect.add_argument("file", help="mechanism file (.toml)")
    inspect.add_argument("--json", action="store_true", help="print as JSON")
    sub.add_parser("motors", help="list the motor library", description="The motor library, with sources.")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"solve": _solve, "inspect": _inspect, "motors": _motors}[args.command](args)
    except EveryCalcError as e:
        print(f"everycalc: error: {e}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `everycalc inspect ... | head`: the reader left, nothing is wrong
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


def _solve(args) -> int:
    from . import load, solve
    from .report import plot, table, to_json

    if args.plot:
        out = Path(args.plot)
        if out.suffix.lower() != ".png":
            raise EveryCalcError(f"--plot {args.plot}: give a file name ending in .png.")
        if not out.parent.is_dir():
            raise EveryCalcError(f"--plot {args.plot}: folder {out.parent} does not exist.")
    mech = load(args.file)
    with _native_stderr_quiet():
        result = solve(mech)
    print(json.dumps(to_json(result), indent=2) if args.json else table(result))
    if args.plot:
        if sys.stderr.isatty():
            print(f"writing {args.plot} ...", file=sys.stderr)
        plot(result, args.plot)
    return 0


@contextlib.contextmanager
def _native_stderr_quiet():
    """CasADi's C++ core prints its diagnostics (a Newton iteration that failed on a
    branch we then leave) straight to file descriptor 2; the study turns every such
    failure into a reason, so on the command line they are noise.  Python's own
    stderr is restored before anything is raised past here."""
    sys.stderr.flush()
    saved = os.dup(2)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 2)
    try:
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _inspect(args) -> int:
    from . import load

    mech = load(args.file)
    d = mech.dae.describe()
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    units = mech.dae.units
    print(f"{mech.name}: {len(d['states'])} states, {len(d['algebraic'])} algebraic, "
          f"{len(d['parameters'])} parameters")
    print("states:")
    for s in d["states"]:
        print(f"  {s['name']} [{s['unit']}], start {s['start']:g}")
    print("algebraic:")
    for a in d["algebraic"]:
        print(f"  {a['name']} [{a['unit']}]")
    print("parameters (SI):")
    for name, value in d["parameters"].items():
        print(f"  {name} = {value:.10g} [{units.get(name, '')}]")
    print("equations:")
    for e in d["equations"]:
        print(f"  {e}")
    own = {n: e for n, e in d["observed"].items() if n.count(".") == 1}
    print(f"observed (eliminated, computed from the above; {len(d['observed']) - len(own)} port "
          "aliases more with --json):")
    for name, e in own.items():
        print(f"  {name} [{units.get(name, '')}] = {e}")
    return 0


def _motors(args) -> int:
    from .motors import library

    lib = library()
    head = f"{'motor':<16}{'free speed':>12}{'stall torque':>14}{'stall current':>15}{'free current':>14}"
    print(head)
    for name, m in lib.items():
        print(f"{name:<16}{m['free_speed']:>12}{m['stall_torque']:>14}{m['stall_current']:>15}"
              f"{m['free_current']:>14}")
    print("\nsources:")
    for name, m in lib.items():
        print(f"  {name}: {m['source']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
