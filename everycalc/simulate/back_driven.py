"""Runs on the seed's gearbox that the gearbox knowing which way power flows would change: made
again by that one, the mechanism's lossy twin (mechanism/back_drive.py).  Two kinds: an arm that
comes to rest short of its target, and a run of several targets that back-drives a gearbox.

The seed's gearbox is exact for an arm whose travel stays within 90 degrees of horizontal while
the arm moves up (the drive never back-driven), and a run that gets to its target never stopped
on the way.  One that comes to rest short of it is not reached under either law, but from there
the laws part: the seed's lets the arm fall back (generating power) and swing about where the
drive meets gravity, the LossyGearbox holds it within its band or lets it fall at eta_back.  So
that run, and only it, is made again with the LossyGearbox, its back efficiency the efficiency:
the mechanism built from the same data with [gearbox] back_efficiency given, at the same
parameters.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..mechanism import back_drive


def arm_kept(mech) -> bool:
    """Whether ``mech`` is such an arm (with the data to build its twin from)."""
    return back_drive.has_lossy_twin(mech)


def stops_short(sim, out) -> bool:
    """Whether ``out``, a run of ``sim``, is one that must be made again (above)."""
    # one that cannot start never moved: nothing for the laws to part on
    return not out.reached and arm_kept(sim.mech) and float(np.max(out.traces["position"])) > 0


def _twin(sim, **options):
    """The simulator of the lossy twin of ``sim``'s mechanism, of ``sim``'s type, built once."""
    from ..mechanism import Mechanism
    twin = getattr(sim, "_lossy_twin", None)
    if twin is None:
        data, si, components = back_drive.lossy_twin(sim.mech)
        twin = sim._lossy_twin = type(sim)(Mechanism.from_dict(data, si=si, components=components), **options)
    return twin


def _twin_p(sim, twin, p):
    """The twin's parameters at ``sim``'s ``p`` (None: the file's)."""
    values = back_drive.twin_values(dict(zip(sim.dae.p_names, sim.dae.parameters() if p is None
                                             else np.asarray(p, dtype=float))))
    return np.array([values.get(n, v) for n, v in zip(twin.dae.p_names, twin.dae.p_values)])


def rerun(sim, p, check: bool):
    """The run of ``sim`` at ``p`` by the lossy twin of its mechanism (built once per Simulator), or
    None where the seed's run stands."""
    twin = _twin(sim, rtol=sim.integrators.opts["reltol"], compiled=sim._compiled)
    out = twin.run(_twin_p(sim, twin, p), check)
    if out.reached:
        # Both laws are one up to the first rest, which ends the question of the target: a twin
        # that gets there crept past that rest by its holding law's O(a*T^2) (components/
        # rotational.py), which LossyGear does not; the seed's run stands.
        return None
    sim.compiled_last = twin.compiled_last
    return out


# Several mechanisms on one battery.  Each one alone would never back-drive its gearbox (the rule
# of mechanism/back_drive.py, which a graph file's gearboxes follow), but beside the others it can:
# a body that cannot start falls back under its load while the others run (a lift too heavy for
# its motors), and a bus that the others' currents move could let a load drive its motors.  Where
# its run shows one, it is made again by the twin, and that run is the answer: under the seed's
# law the gearbox passed its motors 1/eta of what the load gave it.
BACK_DRIVEN = 1e-9   # of a gearbox's largest input power in the run: rounding, not back-driven


def back_driven_gearboxes(sim, run, p) -> list[tuple[str, float]]:
    """(gearbox, the first sample's time) for each of the seed's gearboxes that ``run``, a
    SeveralRun of ``sim`` at parameters ``p``, back-drives (its input power below 0 at a sample)."""
    names = back_drive.seed_gearboxes(sim.mech)
    if not names:
        return []
    t = run.traces.get("time")
    if t is None or not len(t):
        return []
    power = getattr(sim, "_gearbox_power", None)
    if power is None:
        dae = sim.dae
        power = sim._gearbox_power = ca.Function("gearbox_power", [dae.xs, dae.zs, dae.ps], [ca.vertcat(*(
            dae.expr(f"{n}.flange_a.tau") * dae.expr(f"{n}.flange_a.w") for n in names))])
    P = np.array(power.map(len(t))(run.traces["x"], run.traces["z"], np.asarray(p, dtype=float)))
    out = []
    for n, row in zip(names, P):
        back = np.flatnonzero(row < -BACK_DRIVEN * np.max(np.abs(row)))
        if back.size:
            out.append((n, float(t[back[0]])))
    return out


def several_again(sim, run, p, check: bool):
    """``run`` made again by the lossy twin where it back-drives one of the seed's gearboxes,
    with a note of which and from when; else ``run``."""
    p = sim.dae.parameters() if p is None else np.asarray(p, dtype=float)
    back = back_driven_gearboxes(sim, run, p)
    if not back:
        return run
    twin = _twin(sim, rtol=sim.integrators[0].opts["reltol"])
    out = twin.run(_twin_p(sim, twin, p), check)
    sim.compiled_last = twin.compiled_last
    note = "; ".join(f"{n} back-driven from {t:.4g} s" for n, t in back) + (
        ": its load drives its motors, so the run is by the gearbox that knows which way power flows, passing "
        "them back_efficiency (the efficiency) of that power")
    for tr in out.transients.values():
        tr.notes.append(note)
    return out
