"""What a mechanism file wrote for each component parameter ("13180 rpm", diameter "2 in").

``inspect`` shows a parameter in SI and, where the file (or the motor library it
named) used other units, as written.  The file's keys map onto the parameters the
builders in mechanism.py create; the map is small and kept here, beside its only
use, so reading the file stays mechanism.py's business.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

from ..motors import FIGURES, library

_LOAD = {"force": "resist.force", "torque": "resist.torque", "spring_rate": "spring.rate",
         "spring_preload": "spring.preload", "cg_distance": "arm.cg_distance",
         "start_angle": "arm.start_angle", "inertia": "load.inertia"}
_OTHER = {("gearbox", "stages"): "gearbox.ratio", ("controller", "stator_current_limit"): "controller.current_limit",
          ("drive", "diameter"): "drive.radius", ("drive", "radius"): "drive.radius"}


def _parameter(section: str, key: str, kind: str) -> str | None:
    if section == "load":
        return ("load.mass" if kind == "linear" else "arm.mass") if key == "mass" else _LOAD.get(key)
    if (section, key) in _OTHER:
        return _OTHER[(section, key)]
    if section in ("battery", "motor", "gearbox", "controller", "traction") and key not in ("name",):
        return f"{section}.{key}"
    return None


def written(path: str | Path, units: dict[str, str]) -> dict[str, str]:
    """Parameter name -> the file's text for it, where that is not plain SI.

    ``units`` gives each parameter's SI unit (``Dae.units``); a value written in
    it, or as a bare number, is not repeated.
    """
    with open(path, "rb") as f:
        data = tomllib.load(f)
    kind = data.get("kind", "linear")
    out: dict[str, str] = {}
    motor = data.get("motor", {})
    if isinstance(motor.get("name"), str) and motor["name"] in library():
        entry = library()[motor["name"]]
        for key in FIGURES:
            unit = entry.get(key, "").split(maxsplit=1)[-1]
            if key in entry and key not in motor and unit != units.get(f"motor.{key}"):
                out[f"motor.{key}"] = f'"{entry[key]}" ({motor["name"]}, motor library)'
    for section, body in data.items():
        if not isinstance(body, dict):
            continue
        for key, value in body.items():
            param = _parameter(section, key, kind)
            if param is None:
                continue
            if key == "stages":
                out[param] = f"stages = {value}"
            elif isinstance(value, str):
                unit = value.split(maxsplit=1)[1].strip() if len(value.split(maxsplit=1)) == 2 else ""
                if unit != units.get(param) or key != param.rsplit(".", 1)[1]:
                    out[param] = f'{key} = "{value}"' if key != param.rsplit(".", 1)[1] else f'"{value}"'
            elif key == "diameter":
                out[param] = f"diameter = {value}"
    return out
