"""Several targets with modes switched at events through the compiled loop.

compiled/hybrid_loop.c's run follows every target of the mechanism (ec_solve_hybrid_several):
each state's crossing of its target located exactly and its time recorded, the run going on
from there, the modes switched at exact events by fmu/src/automata.h as a one-target run's
are, until every target is reached.  Its samples (each in its own modes, the point sampled
on both sides of a switch) and switches become the same SeveralRun as IDAS's interpreter
gives (several_hybrid.result): the samples cut into blocks of one set of modes, each switch
with the state it left (the sample before it), each view's outputs at the samples.  As a
one-target run through the compiled loop, the peaks and the lowest bus are those of the samples
and the events (a step a sample, at rtol 1e-10), but not yet searched between them as a one-target
run's are (compiled/hybrid_run.py searched_extremes) nor refined as IDAS's coarser samples are.

A run the loop cannot finish (a target that settles short of its value, no solution of z
after a switch, a step that vanishes, the step budget) is None: IDAS's interpreter takes it
(several_hybrid.run_hybrid), as it takes a one-target run.
"""
from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np

from ..hybrid import Switch, intervals
from .brownouts import Brownout, _bus_of, no_progress
from .evaluate import BUS, Evaluator
from .compiled import loop as native
from .compiled.hybrid_run import REACHED, STUCK, stuck_reason
from .idas.events import Hybrid, Modes

_INT = ctypes.POINTER(ctypes.c_int)


class AllViews:
    """What the compiled loop keeps at each sample for a several-target run: every view's
    outputs, one view's after another (NativeRuns' ``ev`` reads OUTPUTS, outputs_fn, i_speed)."""

    def __init__(self, evs):
        self.OUTPUTS = [name for ev in evs for name in ev.OUTPUTS]
        self.i_speed, dae = evs[0].i_speed, evs[0].dae
        self.outputs_fn = ca.Function("outputs", [dae.xs, dae.zs, dae.ps], [ca.vertcat(*(ev.output_exprs for ev in evs))])


class SeveralRuns(native.NativeRuns):
    """NativeRuns of a mechanism with several targets and automata: its library, for the hybrid
    loop's run of every target (``ev``: AllViews)."""
    SEVERAL = True


class SeveralNative:
    """The compiled run of every target of one mechanism with automata, built once."""

    def __init__(self, sim):
        self.mech, self.evs = sim.mech, sim.evs
        self.runs = SeveralRuns(sim.mech, AllViews(sim.evs), sim.integrators[0].figure_parts)
        self.available = self.runs.available
        if not self.available:
            return
        try:
            solve = self.runs._lib.ec_solve_hybrid_several
        except AttributeError:
            self.available = False
            return
        solve.restype = ctypes.c_int
        solve.argtypes = ([native._REAL] * 4 + [ctypes.c_int, _INT, native._REAL, native._REAL]
                          + [ctypes.c_double] * 3 + [ctypes.c_int] + [native._REAL] * 4 + [ctypes.c_long] * 4
                          + [_INT, native._REAL, _INT, _INT, ctypes.c_long, _INT])
        self._solve = solve
        n = len(sim.views)
        # The step budget is a one-target run's for each target: the run is theirs together.
        self.max_steps = native.MAX_STEPS * n
        cap = 2 * self.max_steps + 2 + n     # a sample a step, one a switch, one a landing
        nx, nz, ny = self.runs.nx, self.runs.nz, self.runs.ny
        self._arrays = (np.empty(cap), np.empty((cap, nx)), np.empty((cap, max(nz, 1))), np.empty((cap, ny)))
        self._sw_t, self._sw = np.empty(self.max_steps), np.empty((self.max_steps, 3), dtype=np.intc)
        self._sw_k = np.empty(self.max_steps, dtype=np.intc)
        self._n, self._n_sw = ctypes.c_int(), ctypes.c_int()
        self._outputs = ([a.ctypes.data_as(native._REAL) for a in self._arrays]
                         + [ctypes.c_long(a.size) for a in self._arrays]
                         + [ctypes.byref(self._n), self._sw_t.ctypes.data_as(native._REAL),
                            self._sw.ctypes.data_as(_INT), self._sw_k.ctypes.data_as(_INT),
                            ctypes.c_long(len(self._sw_t)), ctypes.byref(self._n_sw)])

    def acted(self, Y, firsts):
        """brownouts._acted for this run (``Y`` every view's outputs at the samples, ``firsts`` each
        switch's first sample): the bus at each switch that turns the outputs off read from the
        sample before it, the state it left, in the outputs of a view on that bus."""
        ny = len(self.evs[0].OUTPUTS)

        def acted(mech, out, a: int) -> list[Brownout]:
            automaton = mech.automata[a]
            bus = _bus_of(mech, automaton)
            view = next(i for i, ev in enumerate(self.evs) if ev.mech.supply.bus == bus)
            bus_row, report = Y[view * ny + BUS], automaton.report
            going_off = [(s.t, k - 1) for s, k in zip(out.switches, firsts)
                         if s.automaton == a and s.target in report and s.source not in report]
            # Each interval's lowest of them, the intervals and the switches both in time order.
            found, i = [], 0
            for start, end in intervals(out.switches, a, automaton):
                while i < len(going_off) and going_off[i][0] < start:
                    i += 1
                j = i
                while j < len(going_off) and (end is None or going_off[j][0] <= end):
                    j += 1
                found.append(Brownout(start, end, min(float(v) for v in bus_row[[k for _, k in going_off[i:j]]])))
            return found
        return acted

    def __call__(self, p, x0, z0, floor, i_targets, targets, t_char):
        """(code, t, X, Z, Y, switches, each switch's first sample, each target's time (NaN: not reached))."""
        nz = self.runs.nz
        args = [np.ascontiguousarray(a, dtype=float) for a in (p, x0, z0 if nz else np.zeros(1), floor)]
        ks = np.ascontiguousarray(i_targets, dtype=np.intc)
        goals = np.ascontiguousarray(targets, dtype=float)
        hits = np.empty(len(goals))
        code = self._solve(*(a.ctypes.data_as(native._REAL) for a in args), len(goals), ks.ctypes.data_as(_INT),
                           goals.ctypes.data_as(native._REAL), hits.ctypes.data_as(native._REAL), native.RTOL,
                           native.FIRST_STEP * t_char, native.T_MAX * t_char, self.max_steps, *self._outputs)
        k, n_sw = self._n.value, self._n_sw.value
        t, X, Z, Y = (a[:k].copy() for a in self._arrays)
        names = [list(a.modes) for a in self.mech.automata]
        switches = [Switch(at, a, names[a][src], names[a][dst])
                    for at, (a, src, dst) in zip(self._sw_t[:n_sw].tolist(), self._sw[:n_sw].tolist())]
        return code, t, X.T, Z[:, :nz].T, Y.T, switches, self._sw_k[:n_sw].tolist(), hits


def compiled_run(sim, runs, starts, x, z, reasons, horizons):
    """The run of SeveralSimulator ``sim`` from rest (x, z) by the compiled loop, as
    run_hybrid's (SeveralRun), or None where the loop cannot give it (``reasons`` then as
    they came: IDAS's interpreter runs it)."""
    from .several_hybrid import result   # (several_hybrid imports nothing of this module)
    if getattr(sim, "_native", None) is None:
        sim._native = SeveralNative(sim)
    loop = sim._native
    if not loop.available:
        return None
    mech, dae = sim.mech, sim.dae
    open_ = [i for i in range(len(sim.views)) if i not in reasons]
    ks = [sim.integrators[i].target_index for i in open_]
    goals = [sim.views[i].target.value for i in open_]
    run = runs[0]
    floor = native.FLOOR * np.asarray(run.scale[:len(dae.x)], dtype=float)
    t_char = max(t for _, t in horizons)
    code, t, X, Z, Y, switches, firsts, hit_t = loop(run.p, x, z, floor, ks, goals, t_char)
    if code not in (REACHED, STUCK) or not len(t) or not (np.isfinite(X).all() and np.isfinite(Y).all()):
        return None
    out, blocks = _blocks(mech, run.p, t, X, Z, Y, switches, firsts, left=code == STUCK)
    reasons = dict(reasons)
    hits = {i: float(h) for i, h in zip(open_, hit_t) if np.isfinite(h)}
    if code == STUCK:   # the modes repeat with no progress: every target not reached ends so
        last = switches[-1]
        why = (no_progress(mech, out, last.automaton) if mech.automata[last.automaton].name == "brownout"
               else stuck_reason(mech, [], switches))
        reasons |= {i: why for i in open_ if i not in hits}
    spans = SampledSpans(t, X, Z, Y, blocks, sim.evs)
    return result(sim, runs, _Ended(hits, reasons, [p for _, p in blocks]), out, span=spans,
                  acted=loop.acted(Y, firsts))


class _Ended:
    """What several_hybrid.result reads of a run's runner: each target's time, the reasons
    of those not reached, the parameters (modes) of each block of samples."""

    def __init__(self, hits, reasons, ps):
        self.hits, self.reasons, self.ps = hits, reasons, ps


def _blocks(mech, base, t, X, Z, Y, switches, firsts, left: bool = True):
    """The compiled run's samples as events.Hybrid's (one block: its readers concatenate them),
    each switch with the state it left (the sample before it, in its source modes; ``left``
    False: none, where nothing reads them: brownouts._acted reads them for a run that ends
    stuck, loop.acted reads the samples), and the blocks of one set of modes: (first sample,
    parameters), a new one at each switch's first."""
    modes = Modes(mech.automata, mech.dae.p_names, base)
    current = modes.current
    # One vector for each set of modes, built the first time the run enters it (a run of
    # brownouts enters a few sets hundreds of times; nothing writes into them), and one object
    # for equal vectors: SampledSpans joins blocks by it.
    known: dict[tuple, np.ndarray] = {}

    def parameters():
        key = tuple(current)   # Modes.key
        p = known.get(key)
        if p is None:
            p = modes.p(base)
            p = known[key] = next((q for q in known.values() if np.array_equal(q, p)), p)
        return p
    p = parameters()
    ny = len(Evaluator.OUTPUTS)   # the first view's outputs: the run's own (SeveralSimulator's runs[0])
    out, blocks = Hybrid(ts=[t], xs=[X], zs=[Z], ys=[Y[:ny]], switches=list(switches)), [(0, p)]
    for s, k in zip(switches, firsts):
        if left:
            out.left.append((X[:, k - 1], Z[:, k - 1], p))
        current[s.automaton] = s.target
        p = parameters()
        blocks.append((k, p))
    return out, blocks


class SampledSpans:
    """several_hybrid._span's answer from the compiled run's samples: a view's samples up to a
    time with its outputs there (the loop keeps every view's), and the runs of samples in one
    set of modes; no refinement between them."""

    def __init__(self, t, X, Z, Y, blocks, evs):
        self.t, self.X, self.Z, self.Y, self.evs = t, X, Z, Y, evs
        starts = [k for k, _ in blocks] + [len(t)]
        self.groups = []
        for (first, p), end in zip(blocks, starts[1:]):
            if self.groups and self.groups[-1][2] is p:   # equal parameters, one object (_blocks)
                self.groups[-1][1] = end
            elif end > first:
                self.groups.append([first, end, p])

    def __call__(self, run, out, ps, until, own):
        m = int(np.searchsorted(self.t, until, side="right"))
        view, ny = next(i for i, ev in enumerate(self.evs) if ev is run.ev), len(Evaluator.OUTPUTS)
        groups = [(lo, min(hi, m), p) for lo, hi, p in self.groups if lo < m]
        return self.t[:m], self.X[:, :m], self.Z[:, :m], self.Y[view * ny:(view + 1) * ny, :m], groups
