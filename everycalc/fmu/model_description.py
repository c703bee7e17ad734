"""``modelDescription.xml`` (FMI 3.0 or 2.0) and FMI 3's ``buildDescription.xml``.

One writer for both versions: they differ in element names, in how a
dependency names a variable (FMI 3 by value reference, FMI 2 by 1-based
index), and in where the source files are listed.
"""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from datetime import datetime, timezone

from .codegen import compiled_files
from .interface import Interface, Variable, kind_of, model_hash
from .structure import model_structure

TOLERANCE = 1e-8       # the default experiment's: what the solver comparisons were made at
STEP = 0.01            # the default communication step, s

# SI base-unit exponents of the units the components declare (rad counted, as FMI allows).
BASE = {"m": {"m": 1}, "kg": {"kg": 1}, "s": {"s": 1}, "A": {"A": 1}, "rad": {"rad": 1},
        "N": {"kg": 1, "m": 1, "s": -2}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
        "ohm": {"kg": 1, "m": 2, "s": -3, "A": -2}, "W": {"kg": 1, "m": 2, "s": -3}}
# Display units an importer may show or take start values in (factor: display = factor * SI).
DISPLAY = {"m": [("in", 1 / 0.0254), ("ft", 1 / 0.3048)], "m/s": [("ft/s", 1 / 0.3048)],
           "kg": [("lb", 1 / 0.45359237)], "N": [("lbf", 1 / 4.4482216152605)],
           "rad": [("deg", 180 / math.pi)], "rad/s": [("rpm", 30 / math.pi)]}


def base_units(unit: str) -> dict[str, int]:
    """'N*m*s/rad' -> {'kg': 1, 'm': 2, 's': -1, 'rad': -1}."""
    out: dict[str, int] = {}
    for sign, part in zip([1] + [-1] * unit.count("/"), unit.split("/")):
        for token in part.split("*"):
            sym, _, power = token.partition("^")
            if sym not in BASE:
                raise ValueError(f"unit {unit!r}: no base units known for {sym!r}")
            for base, n in BASE[sym].items():
                out[base] = out.get(base, 0) + sign * n * int(power or 1)
    return {k: n for k, n in out.items() if n}


def _num(value: float) -> str:
    return repr(float(value))


def _variable_attrs(v: Variable, fmi3: bool, index: dict[int, int]) -> tuple[dict, dict]:
    """(attributes of the variable element, attributes of FMI 2's type element)."""
    common = {"name": v.name, "valueReference": str(v.vr), "causality": v.causality,
              "variability": v.variability, "description": v.description}
    if v.initial and v.causality != "input":
        common["initial"] = v.initial
    typed = {}
    if v.unit != "1":
        typed["unit"] = v.unit
    for key in ("start", "nominal", "min", "max"):
        if getattr(v, key) is not None:
            typed[key] = _num(getattr(v, key))
    if v.derivative is not None:
        typed["derivative"] = str(v.derivative if fmi3 else index[v.derivative])
    return (common | typed, {}) if fmi3 else (common, typed)


def _unit_definitions(root: ET.Element, iface: Interface) -> None:
    units = sorted({v.unit for v in iface.variables if v.unit != "1"})
    defs = ET.SubElement(root, "UnitDefinitions")
    for unit in units:
        u = ET.SubElement(defs, "Unit", name=unit)
        ET.SubElement(u, "BaseUnit", {k: str(n) for k, n in base_units(unit).items()})
        for name, factor in DISPLAY.get(unit, []):
            ET.SubElement(u, "DisplayUnit", name=name, factor=_num(factor))


def _interfaces(root, model_identifier: str, fmi3: bool) -> None:
    if fmi3:
        state = {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true"}
        ET.SubElement(root, "ModelExchange", modelIdentifier=model_identifier,
                      needsCompletedIntegratorStep="true", **state)
        ET.SubElement(root, "CoSimulation", modelIdentifier=model_identifier,
                      canHandleVariableCommunicationStepSize="true", **state)
        return
    state = {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
             "canNotUseMemoryManagementFunctions": "true"}
    for kind, extra in (("ModelExchange", {"completedIntegratorStepNotNeeded": "false"}),
                        ("CoSimulation", {"canHandleVariableCommunicationStepSize": "true"})):
        el = ET.SubElement(root, kind, modelIdentifier=model_identifier, **extra, **state)
        files = ET.SubElement(el, "SourceFiles")
        for name in compiled_files(2):
            ET.SubElement(files, "File", name=name)


def _structure(root, iface: Interface, fmi3: bool, index: dict[int, int]) -> None:
    ms = ET.SubElement(root, "ModelStructure")
    ref = (lambda vr: str(vr)) if fmi3 else (lambda vr: str(index[vr]))
    parts = model_structure(iface)
    groups = (("outputs", "Output"), ("derivatives", "ContinuousStateDerivative"), ("initial", "InitialUnknown"))
    for key, tag in groups:
        parent = ms if fmi3 else ET.SubElement(ms, {"Output": "Outputs", "ContinuousStateDerivative": "Derivatives",
                                                   "InitialUnknown": "InitialUnknowns"}[tag])
        for v, deps in parts[key]:
            attrs = {"dependencies": " ".join(ref(d) for d in deps)}
            if fmi3:
                ET.SubElement(parent, tag, valueReference=str(v.vr), **attrs)
            else:
                ET.SubElement(parent, "Unknown", index=str(index[v.vr]), **attrs)
    if fmi3:  # the automata's indicators (FMI 2 gives their number only: numberOfEventIndicators)
        for v in iface.variables[len(iface.variables) - len(iface.indicators):]:
            ET.SubElement(ms, "EventIndicator", valueReference=str(v.vr))


def model_description(iface: Interface, model_identifier: str, token: str, fmi_version: int,
                      stop_time: float) -> bytes:
    fmi3 = fmi_version == 3
    mech = iface.mech
    index = {v.vr: i + 1 for i, v in enumerate(iface.variables)}  # FMI 2 refers to variables by position
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0" if fmi3 else "2.0",
        "modelName": mech.name,
        "description": f"{mech.name} ({kind_of(mech)}): the flat DAE of EveryCalc, its algebraic loop solved inside",
        "generationTool": f"EveryCalc {_version()}",
        "generationDateAndTime": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "variableNamingConvention": "structured",
        ("instantiationToken" if fmi3 else "guid"): token,
        **({} if fmi3 else {"numberOfEventIndicators": str(len(iface.indicators))}),
    })
    _interfaces(root, model_identifier, fmi3)
    _unit_definitions(root, iface)
    cats = ET.SubElement(root, "LogCategories")
    for name, doc in (("logStatusError", "errors: a bad value, a loop with no solution"),
                      ("logStatusWarning", "warnings"), ("logEvents", "information")):
        ET.SubElement(cats, "Category", name=name, description=doc)
    ET.SubElement(root, "DefaultExperiment", startTime="0", stopTime=_num(stop_time), tolerance=_num(TOLERANCE),
                  stepSize=_num(STEP))
    variables = ET.SubElement(root, "ModelVariables")
    for v in iface.variables:
        attrs, typed = _variable_attrs(v, fmi3, index)
        if fmi3:
            el = ET.SubElement(variables, "Float64", attrs)
            for alias in v.aliases:
                ET.SubElement(el, "Alias", name=alias, description=f"{v.name}, under its everycalc inspect name")
        else:
            ET.SubElement(ET.SubElement(variables, "ScalarVariable", attrs), "Real", typed)
    if not fmi3:  # FMI 2's aliases: more variables of the same value reference, after the rest
        for v in iface.variables:   # (the model structure refers to the others by position)
            for alias in v.aliases:
                attrs = {"name": alias, "valueReference": str(v.vr), "causality": v.causality,
                         "variability": v.variability, "description": f"{v.name}, under its everycalc inspect name"}
                ET.SubElement(ET.SubElement(variables, "ScalarVariable", attrs), "Real",
                              _variable_attrs(v, fmi3, index)[1])  # an input needs its start, the same
    _structure(root, iface, fmi3, index)
    _model_annotation(root, iface, fmi3)
    return _serialize(root)


ANNOTATION = "org.everycalc"   # the tool's name in the FMU's annotations


def _model_annotation(root, iface: Interface, fmi3: bool) -> None:
    """The hash of the mechanism the FMU was made from (``interface.model_hash``), where
    ``fmu check`` reads it: FMI 3's last element, FMI 2's before the variables."""
    if fmi3:
        holder = ET.SubElement(ET.SubElement(root, "Annotations"), "Annotation", type=ANNOTATION)
    else:
        tools = ET.Element("VendorAnnotations")
        root.insert(list(root).index(root.find("ModelVariables")), tools)
        holder = ET.SubElement(tools, "Tool", name=ANNOTATION)
    ET.SubElement(holder, "Model", name=iface.mech.name, kind=kind_of(iface.mech), hash=model_hash(iface.mech))


def read_model_annotation(path) -> dict[str, str] | None:
    """The ``Model`` annotation of an FMU file (name, kind, hash), or None if it has none."""
    import zipfile

    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    for holder in (*root.iterfind("Annotations/Annotation"), *root.iterfind("VendorAnnotations/Tool")):
        if ANNOTATION in (holder.get("type"), holder.get("name")) and holder.find("Model") is not None:
            return dict(holder.find("Model").attrib)
    return None


def build_description(model_identifier: str) -> bytes:
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    config = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier)
    files = ET.SubElement(config, "SourceFileSet", language="C99")
    for name in compiled_files(3):
        ET.SubElement(files, "SourceFile", name=name)
    ET.SubElement(config, "Library", name="m", external="true", description="the C math library")
    return _serialize(root)


def _serialize(root: ET.Element) -> bytes:
    ET.indent(root, "  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("everycalc")
    except PackageNotFoundError:
        return "(development)"


def model_identifier(stem: str) -> str:
    """A C identifier from a file name: the binary's name and the functions' prefix."""
    ident = re.sub(r"\W", "_", stem)
    return ident if re.match(r"[A-Za-z_]", ident) else f"m_{ident}"
