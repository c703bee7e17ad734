"""``everycalc linearize FILE``: the linear model around operating points, and the
feedforward constants (kS, kV, kA, kG) in WPILib's conventions."""
from __future__ import annotations

import json
import textwrap

import numpy as np

from ..errors import EveryCalcError
from .common import add_components_option, native_stderr_quiet

KEYS = {"position": {"linear": "length", "rotary": "angle"}, "speed": {"linear": "speed", "rotary": "angular_speed"}}


def add_parser(sub):
    p = sub.add_parser("linearize", help="linear model (A, B, C, D) and feedforward constants",
                       description="The linear model d(dx)/dt = A dx + B du, dy = C dx + D du around operating "
                                   "points (by default at rest at the start and at the loaded speed), with the duty "
                                   "cycle as input (also per volt), exact by AD of the flat DAE; its eigenvalues and "
                                   "time constants; and the feedforward constants kS, kV, kA, kG in WPILib's "
                                   "conventions.")
    p.add_argument("file", help="mechanism file (.toml)")
    add_components_option(p)
    p.add_argument("--at", action="append", metavar="POINT",
                   help='an operating point, such as "speed=1 m/s" or "position=0.3 m, speed=1 m/s" '
                        "(unit strings; a missing one is 0); repeat for more points")
    p.add_argument("--json", action="store_true", help="print SI figures as JSON")
    return p


def parse_point(text: str, kind: str) -> tuple[str, float, float]:
    """'position=0.3 m, speed=1 m/s' -> (label, position, speed) in SI."""
    from ..units import with_unit

    values = {"position": 0.0, "speed": 0.0}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in KEYS:
            raise EveryCalcError(f"--at {text!r}: give position=... and/or speed=..., such as --at \"speed=1 m/s\".")
        values[key] = with_unit(value.strip(), KEYS[key][kind], f"--at {key}")
    return f"at {text.strip()}", values["position"], values["speed"]


def _matrix(name: str, m, rows: list[str], cols: list[str]) -> list[str]:
    width = max(12, *(len(c) + 2 for c in cols))
    lead = max(len(r) for r in rows) + 4
    out = [f"  {name} =".ljust(lead) + "".join(c.rjust(width) for c in cols)]
    out += [f"    {r}".ljust(lead) + "".join(f"{v:{width}.6g}" for v in row) for r, row in zip(rows, m)]
    return out


def text(mech, models, ff) -> list[str]:
    dae = mech.dae
    units = [dae.units.get(n, "") for n in dae.x_names]
    out = [f"{mech.name}: linear model d(dx)/dt = A dx + B du, dy = C dx + D du (SI)",
           "  states: " + ", ".join(f"{n} [{u}]" for n, u in zip(dae.x_names, units)),
           _inputs_line(mech, models),
           "  outputs: " + ", ".join(f"{n} [{dae.units.get(n, '')}]" for n in models[0].outputs if models)]
    for m in models:
        at = ", ".join(f"{k} {v:.6g} {u}" for (k, v), u in zip(m.at.items(), units))
        out += ["", f"{m.label} ({at}; bus {m.bus_voltage:.6g} V)"]
        out += _matrix("A", m.A, m.states, m.states)
        if m.input_has_no_effect:
            out.append("  B = 0: the duty cycle has no effect on the motion here")
        else:
            out += _matrix("B", np.hstack([m.B, m.B_volts]), m.states, _columns(m))
        out += _matrix("C", m.C, m.outputs, m.states)
        out += _matrix("D", np.hstack([m.D, m.D_volts]), m.outputs, _columns(m))
        eig = ", ".join(f"{e.real:.6g}" if e.imag == 0 else f"{e.real:.6g}{e.imag:+.6g}j" for e in m.eigenvalues)
        tc = ", ".join("-" if t is None else f"{t:.6g} s" for t in m.time_constants)
        out += [f"  eigenvalues: {eig} (1/s); time constants: {tc}"] + _notes(m.notes)
    if isinstance(ff, dict):   # several targets: each one's, or why it has none
        for name, each in ff.items():
            out += _feedforward(each, f" of {name}")
        return out
    return out + _feedforward(ff, "")


def _feedforward(ff, of: str) -> list[str]:
    if isinstance(ff, str):
        return ["", f"feedforward{of}: none: {ff}"]
    classes = {"simple": "SimpleMotorFeedforward", "elevator": "ElevatorFeedforward", "arm": "ArmFeedforward"}
    u = ff.units
    out = ["", f"feedforward{of} ({classes[ff.kind]}; V = kS*sgn(v) + kG{'*cos(angle)' if ff.kind == 'arm' else ''}"
               " + kV*v + kA*a):",
           f"  kS = {ff.kS:.6g} {u['kS']}   kG = {ff.kG:.6g} {u['kG']}   kV = {ff.kV:.6g} {u['kV']}   "
           f"kA = {ff.kA:.6g} {u['kA']}"]
    return out + _notes(ff.notes)


def _inputs_line(mech, models) -> str:
    ctls = mech.roles.controllers
    if len(ctls) == 1:
        return (f"  input: duty_cycle (the parameter {ctls[0].duty}); per volt: divided by the bus voltage "
                "at the point")
    return ("  inputs: " + ", ".join(f"{c.component}.duty_cycle (the parameter {c.duty})" for c in ctls)
            + "; per volt: divided by each controller's bus voltage at the point")


def _columns(m) -> list[str]:
    """B's and D's columns: each input's, then each per volt."""
    if len(m.inputs) == 1:
        return [m.inputs[0], "per volt"]
    return list(m.inputs) + [f"{name} per volt" for name in m.inputs]


def _notes(notes: list[str]) -> list[str]:
    return [s for n in notes for s in textwrap.wrap(n, 150, initial_indent="  note: ", subsequent_indent="        ")]


def _json(models, ff) -> dict:
    def eig(e):
        return float(e.real) if e.imag == 0 else [float(e.real), float(e.imag)]

    return {"points": [{"label": m.label, "at": m.at, "states": m.states, "inputs": list(m.inputs),
                        "outputs": m.outputs, "A": m.A.tolist(), "B": m.B.tolist(), "C": m.C.tolist(),
                        "D": m.D.tolist(), "B_volts": m.B_volts.tolist(), "D_volts": m.D_volts.tolist(),
                        "bus_voltage": m.bus_voltage, **({"bus_voltages": list(m.bus_voltages)} if m.bus_voltages
                                                         else {}), "xdot": m.xdot.tolist(),
                        "eigenvalues": [eig(e) for e in m.eigenvalues], "time_constants": m.time_constants,
                        "input_has_no_effect": m.input_has_no_effect, "notes": m.notes} for m in models],
            "feedforward": ({n: each if isinstance(each, str) else each.as_dict() for n, each in ff.items()}
                            if isinstance(ff, dict) else ff.as_dict())}


def run(args) -> int:
    from .. import load
    from ..studies.linearize import default_points, feedforward, linearize

    mech = load(args.file, components=args.components)
    if args.at and len(mech.roles.targets) != 1:
        raise EveryCalcError(f"--at gives one target's position and speed; {args.file} has "
                             f"{len(mech.roles.targets)} targets: leave --at out (the point at rest).")
    points = [parse_point(a, mech.kind) for a in args.at] if args.at else None
    with native_stderr_quiet():
        models = linearize(mech, points or default_points(mech))
        ff = feedforward(mech) if len(mech.roles.targets) == 1 else _each_feedforward(mech, feedforward)
    print(json.dumps(_json(models, ff), indent=2) if args.json else "\n".join(text(mech, models, ff)))
    return 0


def _each_feedforward(mech, feedforward) -> dict:
    """Each target's constants, or the sentence saying why it has none (the others still given)."""
    out = {}
    for body in mech.roles.targets:
        name = body.target.name or body.target.variable
        try:
            out[name] = feedforward(mech, target=name)
        except EveryCalcError as e:
            out[name] = str(e)
    return out
