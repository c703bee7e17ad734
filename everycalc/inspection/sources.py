"""What a mechanism file wrote for each component parameter ("13180 rpm", diameter "2 in").

``inspect`` shows a parameter in SI and, where the file (or the motor library it
named) used other units, as written.  The file's keys map onto the parameters the
builders in mechanism.py create (``names.parameter_of``, the map every name
given to a study goes through too).
"""
from __future__ import annotations

import tomllib
from pathlib import Path

from ..motors import FIGURES, library
from ..names import parameter_of


def _parameter(section: str, key: str, kind: str) -> str | None:
    if (section, key) == ("gearbox", "stages"):
        return "gearbox.ratio"  # shown as the stages the ratio is the product of
    found = parameter_of(f"{section}.{key}", kind)  # the one map of file keys to parameters
    return found[0] if found else None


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
