"""The whole model as ``everycalc inspect`` prints it: components with their parameters
and equations as written, the connections, then the flat system (equations.py)."""
from __future__ import annotations

from pathlib import Path

from .equations import Readable, flat_json, flat_lines, readable
from .expr import ZERO, Expr, split, text, wrap_line

DOMAINS = {"pin": "electrical", "rotational": "rotational", "translational": "translational"}


def equation_text(res: Expr) -> str:
    """An equation as written: ``lhs = rhs`` from the residual ``lhs - rhs``."""
    lhs, rhs = split(res)
    return f"{text(lhs)} = {text(rhs)}" if rhs is not ZERO else f"{text(lhs)} = 0"


def equation_lines(res: Expr, indent: str, width: int) -> list[str]:
    """The same, wrapped under its right-hand side (a long ``x = 0`` as ``0 = x``)."""
    lhs, rhs = split(res)
    if rhs is ZERO:
        one = f"{indent}{text(lhs)} = 0"
        return [one] if len(one) <= width else wrap_line(f"{indent}0 = ", text(lhs), width)
    return wrap_line(f"{indent}{text(lhs)} = ", text(rhs), width)


def _unit(u: str) -> str:
    return "" if u in ("1", "") else f" {u}"


def components(mech, r: Readable, written: dict[str, str] | None = None) -> list[dict]:
    """Each component: its type, parameters (free ones with values, bound ones with their
    expression), its own variables and its equations as written."""
    written = written or {}
    bound = {b.target: b for b in r.bound}
    out = []
    for comp in mech.system.components.values():
        params = {}
        for key, p in comp.params().items():
            full = f"{comp.name}.{key}"
            entry = {"unit": p.unit, "doc": p.doc}
            if key in comp.param_values:
                entry["value"] = comp.param_values[key]
                if full in written:
                    entry["written"] = written[full]
            else:
                entry["bound"] = text(bound[full].expr)
            params[full] = entry
        own = [v for v in comp.vars.values() if v.name.count(".") == 1]
        out.append({
            "name": comp.name, "type": type(comp).__name__,
            "doc": (type(comp).__doc__ or "").strip().split("\n")[0],
            "parameters": params,
            "variables": [{"name": v.name, "unit": v.unit, "doc": v.doc} for v in own],
            "equations": [equation_text(e) for e, origin in r.written if origin == comp.name],
        })
    return out


def connections(mech, r: Readable) -> list[dict]:
    out = []
    for ports in mech.system.connections:
        label = "connect(" + ", ".join(f"{p.owner}.{p.name}" for p in ports) + ")"
        out.append({"ports": [f"{p.owner}.{p.name}" for p in ports], "domain": DOMAINS[ports[0].kind],
                    "equations": [equation_text(e) for e, origin in r.written if origin == label]})
    return out


def describe(mech, path: str | Path | None = None) -> dict:
    """``inspect --json``: the flat system's keys (``Dae.describe``) plus components and connections."""
    from .sources import written

    r = readable(mech.dae)
    return flat_json(mech.dae, r) | {
        "components": components(mech, r, written(path, mech.dae.units) if path else None),
        "connections": connections(mech, r),
    }


def lines(mech, path: str | Path | None = None, width: int = 159) -> list[str]:
    """The text ``everycalc inspect FILE`` prints."""
    from .sources import written

    dae, r = mech.dae, readable(mech.dae)
    out = [f"{mech.name}: {len(dae.x)} states, {len(dae.z)} algebraic, {len(dae.p)} parameters", "components"]
    for comp in components(mech, r, written(path, dae.units) if path else None):
        out.append(f"  {comp['name']} ({comp['type']}): {comp['doc']}")
        for full, p in comp["parameters"].items():
            if "value" in p:
                head = f"    {full} = {p['value']:.10g}{_unit(p['unit'])}"
                note = p["doc"] + (f"; {p['written']}" if "written" in p else "")
            else:
                head, note = f"    {full} := {p['bound']}", f"{p['doc']} (bound)"
            one = f"{head:<44}    # {note}"
            out += [one] if len(one) <= width else wrap_line(f"    {full} := ", p["bound"], width) + [f"{'':8}# {note}"]
        if comp["variables"]:
            out += wrap_line("    variables: ", ", ".join(f"{v['name']} [{v['unit']}]"
                                                          for v in comp["variables"]), width)
        for e, origin in r.written:
            if origin == comp["name"]:
                out += equation_lines(e, "    ", width)
    out.append("connections")
    for c in connections(mech, r):
        out += wrap_line(f"  {c['domain']:<14}", f"connect({', '.join(c['ports'])}): " + "; ".join(c["equations"]),
                         width)
    return out + flat_lines(dae, r, width)
