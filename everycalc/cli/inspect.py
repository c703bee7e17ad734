"""``everycalc inspect FILE``: the model as a person reads it."""
from __future__ import annotations

import json


def add_parser(sub):
    p = sub.add_parser("inspect", help="print the model's equations",
                       description="The model the solver sees: the components with their parameters and "
                                   "equations as written, the connections, and the flat system (states, "
                                   "algebraic unknowns, the eliminated variables as assignments in a computing "
                                   "order, the derivatives and the residuals).")
    p.add_argument("file", help="mechanism file (.toml)")
    p.add_argument("--json", action="store_true", help="print as JSON")
    return p


def run(args) -> int:
    from .. import load

    mech = load(args.file)
    if args.json:
        from ..inspection.model import describe
        print(json.dumps(describe(mech, args.file), indent=2))
    else:
        from ..inspection.model import lines
        print("\n".join(lines(mech, args.file)))
    return 0
