"""Several targets with modes switched at events through the compiled loop.

compiled/hybrid_loop.c's run follows every target of the mechanism (ec_solve_hybrid_several):
each state's crossing of its target located exactly and its time recorded, the run going on
from there, the modes switched at exact events by fmu/src/automata.h as a one-target run's
are, until every target is reached.  Its samples (each in its own modes, the point sampled
on both sides of a switch) and switches become the same SeveralRun as IDAS's interpreter
gives (several_hybrid.result): the samples cut into blocks of one set of modes, each switch
with the state it left (the sample before it), each view's outputs at the samples.  As a
one-target run through the compiled loop (compiled/hybrid_run.py), the peaks and the lowest
bus are those of the samples and the events (a step a sample, at rtol 1e-10), not refined
between them as IDAS's coarser samples are.

A run the loop cannot finish (a target that settles short of its value, no solution of z
after a switch, a step that vanishes, the step budget) is None: IDAS's interpreter takes it
(several_hybrid.run_hybrid), as it takes a one-target run.
"""
from __future__ import annotations

import ctypes

import numpy as np

from ..hybrid import Switch
from .brownouts import no_progress
from .compiled import loop as native
from .compiled.hybrid_run import REACHED, STUCK, stuck_reason
from .idas.events import Hybrid, Modes

_INT = ctypes.POINTER(ctypes.c_int)


class SeveralNative:
    """The compiled run of every target of one mechanism with automata, built once."""

    def __init__(self, sim):
        self.mech = sim.mech
        self.runs = native.NativeRuns(sim.mech, sim.evs[0], sim.integrators[0].figure_slopes, several=True)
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
        switches = [Switch(float(self._sw_t[i]), int(a), names[a][src], names[a][dst])
                    for i, (a, src, dst) in enumerate(self._sw[:n_sw].tolist())]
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
    out, ps = _blocks(mech, run.p, t, X, Z, Y, switches, firsts)
    reasons = dict(reasons)
    hits = {i: float(h) for i, h in zip(open_, hit_t) if np.isfinite(h)}
    if code == STUCK:   # the modes repeat with no progress: every target not reached ends so
        last = switches[-1]
        why = (no_progress(mech, out, last.automaton) if mech.automata[last.automaton].name == "brownout"
               else stuck_reason(mech, [], switches))
        reasons |= {i: why for i in open_ if i not in hits}
    runner = _Ended(hits, reasons, ps)
    return result(sim, runs, runner, out, span=SampledSpans(out, ps, Y))


class _Ended:
    """What several_hybrid.result reads of a run's runner: each target's time, the reasons
    of those not reached, the parameters (modes) of each block of samples."""

    def __init__(self, hits, reasons, ps):
        self.hits, self.reasons, self.ps = hits, reasons, ps


def _blocks(mech, base, t, X, Z, Y, switches, firsts):
    """The compiled run's samples as events.Hybrid's: blocks of one set of modes (a new block
    at each switch's first sample), each switch with the state it left (the sample before it,
    in its source modes), and each block's parameters."""
    modes = Modes(mech.automata, mech.dae.p_names)
    p = modes.p(base)
    out, ps = Hybrid(switches=list(switches)), []
    bounds = [0] + list(firsts) + [len(t)]
    for b, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
        if b:
            s = switches[b - 1]
            out.left.append((X[:, lo - 1].copy(), Z[:, lo - 1].copy(), p))
            modes.current[s.automaton] = s.target
            p = modes.p(base)
        if hi > lo:
            out.ts.append(t[lo:hi]), out.xs.append(X[:, lo:hi]), out.zs.append(Z[:, lo:hi])
            out.ys.append(Y[:, lo:hi]), ps.append(p)
    return out, ps


class SampledSpans:
    """several_hybrid._span's answer from the compiled run's samples: a view's samples up to a
    time with its outputs there (the first view's the loop's own; another's evaluated at
    once over every sample), the blocks of one set of modes; no refinement between them."""

    def __init__(self, out, ps, Y):
        self.t = np.concatenate(out.ts)
        self.X, self.Z = np.hstack(out.xs), np.hstack(out.zs)
        sizes = [len(b) for b in out.ts]
        self.P = np.repeat(np.array(ps).T, sizes, axis=1)
        self.own = np.hstack(out.ys)
        self.groups, first = [], 0
        for p, size in zip(ps, sizes):
            if self.groups and np.array_equal(self.groups[-1][2], p):
                self.groups[-1][1] += size
            else:
                self.groups.append([first, first + size, p])
            first += size
        self._outputs: dict[int, np.ndarray] = {}

    def outputs(self, ev) -> np.ndarray:
        if id(ev) not in self._outputs:
            f = ev.outputs_fn.map(len(self.t))
            self._outputs[id(ev)] = np.array(f(self.X, self.Z, self.P))
        return self._outputs[id(ev)]

    def __call__(self, run, out, ps, until, own):
        m = int(np.searchsorted(self.t, until, side="right"))
        Y = self.own if own else self.outputs(run.ev)
        groups = [(lo, min(hi, m), p) for lo, hi, p in self.groups if lo < m]
        return self.t[:m], self.X[:, :m], self.Z[:, :m], Y[:, :m], groups
