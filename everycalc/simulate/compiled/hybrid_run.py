"""A run with modes switched at events (hybrid.py's automata) through the compiled loop.

compiled/hybrid_loop.c integrates in the current modes and switches them at exact events
by fmu/src/automata.h, the FMU's C; it returns the samples (each in its own mode, the
point sampled on both sides of a switch) and the switches.  Here they become the same
Transient as IDAS's run gives (simulate/idas/events.py): the intervals of each automaton's
reported modes read by hybrid.intervals, a brownout's lowest bus the lowest sample inside
it, the peaks and the lowest bus those of the samples and the events, searched between the
samples where the figures are functions of the speed (searched_extremes).  A run the loop
cannot finish (no solution of z after a switch, a step that vanishes, the step budget) is
None: IDAS takes it.
"""
from __future__ import annotations

import ctypes

import numpy as np

from ...hybrid import Switch, intervals
from ...mechanism.brownout import ROBORIO_2
from ..brownouts import Brownout, acted_note, note as brownout_note, run_off_time, under_in_stretches
from ..evaluate import BUS, FIGURE_ROWS, MOTOR, SUPPLY
from ..extremes.peaks import figure_values, sampled_peaks
from . import loop as native

REACHED, STUCK = 0, 8               # hybrid_loop.c's codes: the target reached; the modes repeat with no progress
_INT = ctypes.POINTER(ctypes.c_int)


class HybridRuns:
    """The compiled hybrid run of one mechanism, on NativeRuns' library."""

    def __init__(self, runs: native.NativeRuns):
        self.runs, self.mech = runs, runs.mech
        lib = runs._lib
        lib.ec_solve_hybrid.restype = ctypes.c_int
        lib.ec_solve_hybrid.argtypes = ([native._REAL] * 4 + [ctypes.c_int] + [ctypes.c_double] * 4 + [ctypes.c_int]
                                        + [native._REAL] * 4 + [ctypes.c_long] * 4 + [_INT, native._REAL, _INT,
                                                                                     ctypes.c_long, _INT])
        self._solve = lib.ec_solve_hybrid
        cap = 2 * native.MAX_STEPS + 2      # a sample a step, and one a switch
        nx, nz, ny = runs.nx, runs.nz, runs.ny
        self._arrays = (np.empty(cap), np.empty((cap, nx)), np.empty((cap, max(nz, 1))), np.empty((cap, ny)))
        self._sw_t, self._sw = np.empty(native.MAX_STEPS), np.empty((native.MAX_STEPS, 3), dtype=np.intc)
        self._n, self._n_sw = ctypes.c_int(), ctypes.c_int()
        # The buffers' arguments, bound once: converting them cost a tenth of a run (the rotors
        # behind a slip latch: 40 of 330 us a call)
        self._outputs = ([a.ctypes.data_as(native._REAL) for a in self._arrays]
                         + [ctypes.c_long(a.size) for a in self._arrays]
                         + [ctypes.byref(self._n), self._sw_t.ctypes.data_as(native._REAL),
                            self._sw.ctypes.data_as(_INT), ctypes.c_long(len(self._sw_t)), ctypes.byref(self._n_sw)])
        self._modes = [list(a.modes) for a in self.mech.automata]

    def __call__(self, p, x0, z0, floor, i_target: int, target: float, t_char: float):
        """(code, t, X, Z, Y, switches) of the run from (x0, z0) at rest."""
        args = [np.ascontiguousarray(a, dtype=float) for a in (p, x0, z0 if self.runs.nz else np.zeros(1), floor)]
        code = self._solve(*(a.ctypes.data_as(native._REAL) for a in args), i_target, target, native.RTOL,
                           native.FIRST_STEP * t_char, native.T_MAX * t_char, native.MAX_STEPS, *self._outputs)
        k = self._n.value
        t, X, Z, Y = (a[:k].copy() for a in self._arrays)
        names = self._modes
        switches = [Switch(float(self._sw_t[i]), int(a), names[a][src], names[a][dst])
                    for i, (a, src, dst) in enumerate(self._sw[:self._n_sw.value].tolist())]
        return code, t, X.T, Z[:, :self.runs.nz].T, Y.T, switches


def brownouts_of(mech, switches, t, Y) -> list[Brownout]:
    """The intervals the outputs were off (every automaton named "brownout"), each with the
    lowest bus of the samples inside it (its ends included: the jumps' sides)."""
    out = []
    for index, automaton in enumerate(mech.automata):
        if automaton.name != "brownout":
            continue
        for start, end in intervals(switches, index, automaton):
            inside = (t >= start) & (t <= (end if end is not None else np.inf))
            out.append(Brownout(start, end, float(np.min(Y[BUS][inside]))))
    return sorted(out, key=lambda b: b.start)


def stuck_reason(mech, brownouts: list[Brownout], switches) -> str:
    """Why a run whose modes repeat with no progress is not reached (events.py's sentence for
    a brownout's)."""
    if brownouts and mech.brownout is not None:
        b = brownouts[-1]
        return (f"the controllers brown out at every re-enable from t = {b.start:.6g} s and the mechanism makes no "
                f"progress: re-enabled, the bus falls at once to {b.min_bus_voltage:.4g} V, under "
                f"{mech.brownout.voltage:g} V (brownout.voltage); this model has no motor inductance, so a "
                "re-enabled output draws its full current at once")
    last = switches[-1]
    name = mech.automata[last.automaton].name
    return (f"the modes of {name} switch at every event from t = {last.t:.6g} s and the mechanism makes no "
            "progress: the run would repeat them forever")


def stretches_of(mech, p, t, switches) -> list[tuple]:
    """(first, last + 1, parameters) of the samples of each stretch of one set of modes of the
    loop's run at ``p``: the stretches end at the samples taken twice, a switch's two sides.  The
    parameters are a function (called where needed: a braking run has a hundred stretches)."""
    from ..idas.events import Modes
    cuts = np.flatnonzero(np.diff(t) == 0) + 1
    starts, ends = np.concatenate([[0], cuts]), np.concatenate([cuts, [len(t)]])
    modes, out, applied = Modes(mech.automata, mech.dae.p_names, p), [], 0
    current = list(modes.current)
    for lo, hi in zip(starts.tolist(), ends.tolist()):
        for s in switches[applied:]:   # past the switches up to this stretch's first time
            if s.t > t[lo]:
                break
            current[s.automaton], applied = s.target, applied + 1

        def params(these=list(current)):
            modes.current = these
            return modes.p(p)
        out.append((lo, hi, params))
    return out


def searched_extremes(runs, mech, run, t, X, Z, Y, switches) -> np.ndarray:
    """[largest |motor current|, largest |supply current|, -lowest bus] between the samples of a
    run whose figures are functions of the speed alone: the compiled loop's search in speed
    (NativeRuns.extremes_of, peaks.c) in each stretch of one set of modes where the speed rises
    and a sampled peak might pass the run's largest sample (as peaks.extremes_in_speed picks its
    brackets; a latched drivetrain's steps showed 119.968 A of the 120 A where its stator limit
    lets go), and the first.  The stretches end at the samples taken twice, a switch's two sides;
    each one's parameters are the run's with its modes.  A stretch whose search gives up (its
    Newton steps part onto two roots) keeps its samples' figures, as before the search."""
    values = figure_values(Y)
    best = values.max(axis=1)
    peaks = np.flatnonzero(sampled_peaks(values, best).any(axis=0)) + 1
    stretches = stretches_of(mech, run.p, t, switches)
    starts = np.array([lo for lo, _, _ in stretches])
    ends = np.array([hi for _, hi, _ in stretches])
    # the stretches holding such a peak inside (not at either end), and the first
    holding = np.searchsorted(starts, peaks, side="right") - 1
    holding = set(holding[(peaks > starts[holding]) & (peaks < ends[holding] - 1)].tolist()) | {0}
    # a row a sample, C-contiguous: each stretch's rows are then a view, not a copy
    V = np.ascontiguousarray(X[runs.ev.i_speed], dtype=float)
    Zr, Yr = np.ascontiguousarray(Z.T if len(Z) else np.zeros((len(t), 1))), np.ascontiguousarray(Y.T)
    for k in sorted(holding):
        lo, hi, p = stretches[k]
        v = V[lo:hi]
        if hi - lo < 3 or not np.all(np.diff(v) > 0):
            continue
        rates = run.start_rates[FIGURE_ROWS] if lo == 0 else np.zeros(len(native.FIGURES))
        found = runs.extremes_of(p(), v, Zr[lo:hi], Yr[lo:hi], rates, float(t[-1]))
        if found is not None:
            best = np.maximum(best, found)
    return best


def hybrid_transient(sim, run, x, start, t_char) -> dict | None:
    """The run of ``sim`` (transient.Simulator) from rest by the compiled hybrid loop, as the
    fields of its Transient, or None where the loop cannot give it (IDAS then runs it)."""
    if sim._native_runs is None:
        sim._native_runs = native.NativeRuns(sim.mech, sim.ev, sim.integrators.figure_parts,
                                             studies=sim.studies_library)
    runs = sim._native_runs
    if not runs.available:
        return None
    if getattr(runs, "_hybrid", None) is None:
        runs._hybrid = HybridRuns(runs)
    mech, ev = sim.mech, sim.ev
    floor = native.FLOOR * np.asarray(run.scale[:runs.nx], dtype=float)
    code, t, X, Z, Y, switches = runs._hybrid(run.p, x, start.z, floor, sim.integrators.target_index,
                                              mech.target.value, t_char)
    if code not in (REACHED, STUCK) or not len(t) or not (np.isfinite(X).all() and np.isfinite(Y).all()):
        return None
    brownouts = brownouts_of(mech, switches, t, Y)
    reached = code == REACHED
    notes = list(run.notes)
    if brownouts and mech.brownout is not None:
        notes.append(acted_note(mech.brownout, brownouts, run_off_time(mech, run.p)))
    traces = {"time": t, "position": X[ev.i_pos], "speed": X[ev.i_speed],
              "motor_current": Y[MOTOR], "supply_current": Y[SUPPLY], "bus_voltage": Y[BUS]}
    best = (searched_extremes(runs, mech, run, t, X, Z, Y, switches) if sim.currents_of_speed else
            figure_values(Y).max(axis=1))
    # Where the bus was under the roboRIO's level, as without modes (most runs: never, at a glance).
    if mech.brownout is None and min(float(np.min(Y[BUS])), float(-best[2])) < ROBORIO_2:
        ranges = [(lo, hi, p()) for lo, hi, p in stretches_of(mech, run.p, t, switches)]
        brownouts = under_in_stretches(run, t, X, Z, Y, ranges, lowest=float(-best[2]))
        if brownouts:
            notes.append(brownout_note(brownouts))
    return {"time_to_target": float(t[-1]) if reached else None, "reached": reached,
            "reason": None if reached else stuck_reason(mech, brownouts, switches),
            "final_speed": float(X[ev.i_speed, -1]), "peak_current": float(best[0]),
            "peak_supply_current": float(best[1]), "min_bus_voltage": float(-best[2]),
            "traces": traces, "notes": notes, "brownouts": brownouts, "switches": switches,
            "states": X}
