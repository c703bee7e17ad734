"""Which parameter a name given to a study, an override or the FMU stands for.

A mechanism file's keys name their parameters wherever a parameter is named; most
keys are the parameter's own name, the few others are here with their scale (a
diameter is twice the radius).  Where a mechanism lacks a part (no current limit, no
arm), a name of it gets the sentence that says what adds it.  ``Dae.resolve`` reads
the tables ``name_tables`` builds; mechanism.py builds them with the DAE.
"""
from __future__ import annotations

ARM = ("mass", "cg_distance", "start_angle")
# The file's sections whose keys become components' parameters ("" names the mechanism,
# [target] and [analysis] say what to compute).
COMPONENT_SECTIONS = ("motor", "gearbox", "battery", "controller", "drive", "load", "arm", "traction")

# File keys whose parameter has another name: key -> (parameter, scale), the parameter
# being scale times the key's value.  Every other key of a section that becomes components
# is its parameter's own name; parameter_of is the one map from one to the other.
RENAMED = {"controller.stator_current_limit": ("controller.current_limit", 1.0),
           "drive.diameter": ("drive.radius", 0.5),
           "load.force": ("resist.force", 1.0), "load.torque": ("resist.torque", 1.0),
           "load.spring_rate": ("spring.rate", 1.0), "load.spring_preload": ("spring.preload", 1.0),
           "load.coulomb_friction": ("friction.coulomb_friction", 1.0),
           "load.viscous_friction": ("friction.viscous_friction", 1.0),
           **{f"load.{k}": (f"arm.{k}", 1.0) for k in ("cg_distance", "start_angle")}}
NO_PARAMETER = {"motor.name", "gearbox.stages"}  # a name, a list: what a value cannot be given for
# The parts a mechanism may lack: its names (file keys and parameters), what the part is,
# the kind of mechanism it belongs to (None: either), and what adds it.
PARTS = [
    (("controller.stator_current_limit", "controller.current_limit"), "current limit", None,
     "[controller] stator_current_limit"),
    (("traction.friction_coefficient", "traction.normal_force", "traction.radius"), "traction limit", None,
     "[traction] friction_coefficient"),
    (("load.spring_rate", "load.spring_preload", "spring.rate", "spring.preload"), "spring", "linear",
     "[load] spring_rate"),
    (tuple(f"{s}.{k}" for s in ("arm", "load") for k in ARM), "arm under gravity", "rotary",
     "[arm] mass and cg_distance"),
    (("motor.rotor_inertia",), "rotor inertia", None, "[motor] rotor_inertia"),
    (("load.coulomb_friction", "friction.coulomb_friction"), "Coulomb friction", None, "[load] coulomb_friction"),
    (("load.viscous_friction", "friction.viscous_friction"), "viscous friction", None, "[load] viscous_friction"),
    (("gearbox.back_efficiency",), "back efficiency of its own (by default it is the efficiency; a gearbox "
     "nothing back-drives has the seed's law, the same there: docs/architecture.md)", None,
     "[gearbox] back_efficiency"),
    (("drive.radius", "drive.diameter"), "drive", "linear", "[drive] diameter"),
    (("load.inertia",), "inertia", "rotary", "[load] inertia"),
    (("load.torque", "resist.torque"), "load torque", "rotary", "[load] torque"),
    (("load.force", "resist.force"), "load force", "linear", "[load] force"),
]


def parameter_of(key: str, kind: str) -> tuple[str, float] | None:
    """The parameter a mechanism file's ``section.key`` becomes, and its scale (the
    parameter is scale times the key's value); None for a key that is no parameter."""
    section, _, name = key.partition(".")
    if key == "brownout.off_time":      # the battery's parameter (components/modes.brownout_timed)
        return ("battery.brownout_off_time", 1.0)
    if not name or section not in COMPONENT_SECTIONS or key in NO_PARAMETER:
        return None
    if kind == "rotary" and key in ("load.mass", "load.gravity"):
        return ("arm.mass", 1.0) if name == "mass" else None  # gravity = true: the arm's
    return RENAMED.get(key, (key, 1.0))


def name_tables(kind: str, dae, schema: dict) -> tuple[dict, dict]:
    """The file keys that name this mechanism's parameters under another name (key ->
    (parameter, scale)), and a sentence for each name it lacks: what the part is and
    what adds it, or that it belongs to the other kind of mechanism.  A parameter bound
    to others (an arm's default inertia) is there: Dae.resolve says what it follows."""
    present = set(dae.p_names)
    bound = set(dae.derivation.bound) if dae.derivation else set()
    aliases = {}
    for section, keys in schema.items():
        for key in keys:
            full = f"{section}.{key}"
            found = parameter_of(full, kind)
            if found and found[0] in present and found[0] != full:
                aliases[full] = found
    missing = {"gearbox.stages": "the stages are tooth counts; vary gearbox.ratio, their product."}
    for members, part, belongs, adds in PARTS:
        for name in members:
            param = (parameter_of(name, kind) or (name,))[0]
            if name in aliases or {name, param} & (present | bound):
                continue
            missing[name] = (f"{name} applies to a {belongs} mechanism; this one is {kind}." if belongs not in (None, kind)
                             else f"this mechanism has no {part}; add `{adds}`.")
    return aliases, missing
