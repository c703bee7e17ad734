"""A template file's [traction]: the friction clamp after the gearbox, as the seed's (one
coefficient), with the slip latch (static and kinetic: components/slip.py), and between two
bodies where the motors have rotors (FrictionClampBetweenBodies)."""
from __future__ import annotations

from .. import components as c
from ..errors import EveryCalcError


def required(spec, section, key):
    """A value the builder needs: present (its range was checked as it was read)."""
    if key not in spec[section]:
        raise EveryCalcError(f"[{section}] needs {key}.")
    return spec[section][key]


def output_inertia(spec: dict) -> float:
    """The load's inertia at the gearbox's output, as written (a numerical scale only: any
    value > 0 gives the same solution, and this one makes the holding law linear)."""
    ld, arm, d = spec["load"], spec["arm"] or spec["load"], spec["drive"]
    if spec[""]["kind"] == "linear":
        radius = d.get("radius", d.get("diameter", 2.0) / 2)
        return ld.get("mass", 1.0) * radius**2
    return ld.get("inertia", arm.get("mass", 1.0) * arm.get("cg_distance", 1.0) ** 2)


def traction(spec: dict, s: System, mot, gb, radius, weight=None):
    """Insert the friction clamp after the gearbox when [traction] is given.

    The normal force defaults to ``weight``, an expression of the body's
    parameters, so a sweep over the mass moves the traction limit with it."""
    t = spec["traction"]
    flange = gb.flange_b
    if not t:
        return flange, False
    latch = _latch(t)
    mu = required(spec, "traction", "friction_coefficient") if latch is None else None
    if "normal_force" not in t and weight is None:
        raise EveryCalcError("[traction] needs normal_force.")
    normal = t.get("normal_force", weight)
    if mot.has_rotor:
        # The rotors and the load are two bodies joined by the clamp: the wheel spins ahead of
        # the ground while it slips.  k*T = the two sides' reduced inertia at the clamp makes the
        # law linear in its torque (any k > 0 gives the same solution: FrictionClampBetweenBodies).
        # (the law departs from Coulomb's exact switch by O(T^2) after a grip: docs/architecture.md)
        grip = t.get("grip_time", c.FrictionClampBetweenBodies.grip_time.default)
        pv, gv = mot.param_values, gb.param_values
        rotors = pv["count"] * pv["rotor_inertia"] * gv["ratio"] ** 2 * gv["efficiency"]
        load = output_inertia(spec)
        common = dict(normal_force=normal, radius=radius, grip_time=grip, slope_scale=rotors * load / (rotors + load) / grip)
        clamp = s.add(c.FrictionClampBetweenBodies("traction", friction_coefficient=mu, **common) if latch is None
                      else c.SlipLatchClampBetweenBodies("traction", **latch, **common))
    else:
        if "grip_time" in t:
            raise EveryCalcError("traction.grip_time applies where the motors have a rotor inertia (the clamp then "
                                 "joins two bodies); give motor.rotor_inertia or leave grip_time out.")
        slope = mot.count * gb.ratio**2 * gb.efficiency * mot.stall_torque / mot.free_speed
        common = dict(normal_force=normal, radius=radius, slope_scale=slope)
        clamp = s.add(c.FrictionClamp("traction", friction_coefficient=mu, **common) if latch is None
                      else c.SlipLatchClamp("traction", **latch, **common))
    s.connect(flange, clamp.flange_a)
    if isinstance(gb, c.LossyGearbox) and not mot.has_rotor:   # the drive side massless: its speed has
        gb.held_with(clamp.flange_b.w)      # no rate; the holding law reads the body's (rotors: their own)
    return clamp.flange_b, True


def _latch(t: dict) -> dict | None:
    """[traction]'s static and kinetic coefficients (the slip latch), or None: one
    friction_coefficient, static and kinetic alike, as the seed's clamp."""
    keys = ("static_friction_coefficient", "kinetic_friction_coefficient")
    given = [k for k in keys if k in t]
    if not given:
        return None
    if "friction_coefficient" in t:
        raise EveryCalcError(f"[traction] has friction_coefficient and {given[0]}; give friction_coefficient (static "
                             f"and kinetic alike) or both static_friction_coefficient and "
                             f"kinetic_friction_coefficient.")
    if len(given) == 1:
        other = keys[1 - keys.index(given[0])]
        raise EveryCalcError(f"[traction] has {given[0]} but no {other}; give both (or friction_coefficient "
                             f"for one coefficient, static and kinetic alike).")
    return {k: t[k] for k in keys}
