"""An arm kept on the seed's gearbox that comes to rest short of its target: its run again by the
gearbox that knows which way power flows (mechanism/back_drive.py).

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

import numpy as np

from ..mechanism import back_drive


def arm_kept(mech) -> bool:
    """Whether ``mech`` is such an arm (with the data to build its twin from)."""
    return back_drive.has_lossy_twin(mech)


def stops_short(sim, out) -> bool:
    """Whether ``out``, a run of ``sim``, is one that must be made again (above)."""
    # one that cannot start never moved: nothing for the laws to part on
    return not out.reached and arm_kept(sim.mech) and float(np.max(out.traces["position"])) > 0


def rerun(sim, p, check: bool):
    """The run of ``sim`` at ``p`` by the lossy twin of its mechanism (built once per Simulator), or
    None where the seed's run stands."""
    from ..mechanism import Mechanism
    Simulator = type(sim)   # transient.Simulator, which calls this (no import back)
    twin = getattr(sim, "_lossy_twin", None)
    if twin is None:
        data, si, components = back_drive.lossy_twin(sim.mech)
        twin = sim._lossy_twin = Simulator(Mechanism.from_dict(data, si=si, components=components),
                                           rtol=sim.integrators.opts["reltol"], compiled=sim._compiled)
    values = back_drive.twin_values(dict(zip(sim.dae.p_names, sim.dae.parameters() if p is None
                                             else np.asarray(p, dtype=float))))
    q = np.array([values.get(n, v) for n, v in zip(twin.dae.p_names, twin.dae.p_values)])
    out = twin.run(q, check)
    if out.reached:
        # Both laws are one up to the first rest, which ends the question of the target: a twin
        # that gets there crept past that rest by its holding law's O(a*T^2) (components/
        # rotational.py), which LossyGear does not; the seed's run stands.
        return None
    sim.compiled_last = twin.compiled_last
    return out
