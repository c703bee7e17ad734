"""``everycalc inspect FILE``: the flat model the solver sees."""
from __future__ import annotations

import json


def add_parser(sub):
    p = sub.add_parser("inspect", help="print the flattened model's equations",
                       description="The flat DAE the solver sees: states, algebraic variables, "
                                   "parameters with their values, and the equations.")
    p.add_argument("file", help="mechanism file (.toml)")
    p.add_argument("--json", action="store_true", help="print as JSON")
    return p


def run(args) -> int:
    from .. import load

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
