"""Sweeps: the time to target and the run's figures over a grid of one or two
parameters.

Every point is the single solve's answer (``Simulator.run`` and the steady
state's loaded speed): where the single solve takes the compiled loop (batch/runs.py:
a C compiler at hand, currents that depend on the speed alone) the batch path runs a
chunk's points through it in one call into C and hands back those the loop cannot
vouch for; those, and every point without a compiler, are solved one by one.

The points go in fixed chunks (``chunk_bounds``: up to BLOCK columns where the batch path
applies, shrinking toward the sweep's end; SOLO otherwise: the same chunks whatever the
number of processes), computed by this process and, for large sweeps or when asked, by
worker processes beside it (sweep_workers.py); so ``jobs=1`` and ``jobs=4`` give the same
figures, exactly.
"""
from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import EveryCalcError
from ..mechanism import Mechanism
from ..simulate import BatchRuns, Simulator, batch_applies, interrupts, steady_state
from .design import Axis, checked, parameters

BLOCK = 256             # batch columns in a chunk at most (and between two progress reports)
# Each batch chunk is at most 1/TAIL of the columns still to go, LEAST at fewest: the chunks
# shrink toward the sweep's end, so that the processes, taking the next chunk as they free up,
# end within a small chunk of one another (a point's cost may vary twofold along a sweep: the
# Kraken elevator's 1,000 ratios in four chunks of 256 left one process 20% more, its last
# chunk the dearest).  A chunk costs some 50 us of Python besides its points.
TAIL, LEAST = 4, 24
SOLO = 8                # points in a chunk solved one by one
# The default (every core) starts workers only for a sweep estimated at WORTH seconds of
# work or more, twice a worker's start-up (~0.5 s: Python, numpy, CasADi, the mechanism):
# at about BATCH_POINT s a point on the batch path (the compiled loop in one call: 0.15 ms
# on Case B to 0.6 ms on the Kraken elevator, one core of this 2-core machine, with some
# points declined to single solves) and SOLVE_POINT one by one (the compiled single solve
# 0.5-0.8 ms, IDAS's several ms), that is some 3,000 points of a batch-path mechanism or
# 200 of another.  These only split the work: every chunk's figures are the same wherever
# it is computed.
WORTH, BATCH_POINT, SOLVE_POINT = 1.0, 0.35e-3, 5e-3


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not on Linux
        return os.cpu_count() or 1


def chunk_bounds(n: int, batch: bool) -> list[tuple[int, int]]:
    """The chunks of a sweep of n points, (first, past the last) each: the number of points
    alone decides them, never the processes or the machine (see TAIL; SOLO a chunk off the
    batch path)."""
    bounds, lo = [], 0
    while lo < n:
        size = min(BLOCK, max(LEAST, -(-(n - lo) // TAIL))) if batch else SOLO
        bounds.append((lo, min(n, lo + size)))
        lo += size
    return bounds


def check_jobs(jobs) -> int | None:
    """``jobs`` as given (None: every core, for large sweeps), checked: a whole number from 1."""
    if jobs is None:
        return None
    if isinstance(jobs, str):
        try:
            jobs = int(jobs.strip())
        except ValueError:
            raise EveryCalcError(f"--jobs must be a whole number of processes from 1, such as --jobs 2; "
                                 f"got {jobs!r}.") from None
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise EveryCalcError(f"--jobs must be a whole number of processes from 1, such as --jobs 2; got {jobs!r}.")
    return int(jobs)


@dataclass
class Columns:
    """Figures per parameter column, SI; NaN where the target is not reached
    (``reasons`` says why) or a figure does not exist."""
    time_to_target: np.ndarray
    reached: np.ndarray
    final_speed: np.ndarray
    loaded_speed: np.ndarray
    peak_current: np.ndarray
    peak_supply_current: np.ndarray
    min_bus_voltage: np.ndarray
    fast: np.ndarray
    reasons: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    FIGURES = ("time_to_target", "loaded_speed", "peak_current", "peak_supply_current", "min_bus_voltage",
               "final_speed")


class Sweep:
    """Runs of one mechanism at many parameter vectors; its solvers are built once."""

    def __init__(self, mech: Mechanism, compile: bool | str = True, jobs: int | None = None):
        """``compile``: True builds the batch path's library (the compiled loop's, once a model
        structure; then from the on-disk cache); "cached" uses it only if the cache has it and
        compiles nothing (without it, every point a single solve by IDAS); False no batch path
        (every point a single solve, as ``solve`` runs it, the compiled loop built if need be).
        ``jobs``: processes at most, this one included; None every core, for sweeps worth
        it (see WORTH); 1 this process alone.  Workers start at the first sweep that uses
        them and stay until ``close()`` or the Sweep is collected."""
        self.mech, self.sim = mech, Simulator(mech, compiled="cached" if compile == "cached" else None)
        batch = BatchRuns(self.sim, build=compile is True) if compile and batch_applies(self.sim) else None
        self.batch = batch if batch is not None and batch.available else None
        self.compile, self.jobs, self.workers = compile, check_jobs(jobs), None

    def columns(self, P: np.ndarray, progress=None) -> Columns:
        """Figures for the parameter columns of P (n_p x N, ``dae.parameters()`` each);
        ``progress(done, total)`` is called as points complete."""
        with interrupts.watched():   # Ctrl-C that CasADi swallows raised at the next point
            return self._columns(P, progress)

    def _columns(self, P: np.ndarray, progress) -> Columns:
        P = np.asarray(P, dtype=float)
        n = P.shape[1]
        chunks = [P[:, lo:hi] for lo, hi in chunk_bounds(n, self.batch is not None)]
        # Workers only for sweeps of more than BLOCK points where they are batch columns (a small
        # sweep's shrinking chunks would not repay a worker's start-up: the rule as before them).
        count = self._processes(n, -(-n // BLOCK) if self.batch is not None else len(chunks))
        if count > 1 and self._start(count):
            parts = self.workers.run(chunks, self.chunk, progress and (lambda done: progress(done, n)))
        else:
            parts, done = [], 0
            for c in chunks:
                parts.append(self.chunk(c, progress and (lambda k: progress(done + k, n))))
                done += c.shape[1]
        return Columns(**{k: np.concatenate([getattr(c, k) for c in parts]) if parts else np.zeros(0)
                          for k in Columns.FIGURES + ("reached", "fast")},
                       reasons=[r for c in parts for r in c.reasons], notes=[m for c in parts for m in c.notes])

    def _processes(self, n: int, chunks: int) -> int:
        """How many processes compute this sweep: one unless it has two chunks or more, and
        (with the default jobs) enough work to repay a worker's start, or workers already up."""
        if self.mech.source is None or chunks < 2:   # a Mechanism built by hand: no file data to rebuild it from
            return 1
        if self.jobs is not None:
            return min(self.jobs, chunks)
        if self.workers is None and n * (BATCH_POINT if self.batch is not None else SOLVE_POINT) < WORTH:
            return 1
        return min(cores(), chunks)

    def _start(self, count: int) -> bool:
        """Whether ``count - 1`` workers (or more) are up or starting, starting them if not."""
        if self.workers is None or sum(w.alive for w in self.workers.workers) < count - 1:   # the dead not counted
            from .sweep_workers import Workers
            self.close()
            try:
                self.workers = Workers(self.mech, self.compile, count - 1)
            except OSError:   # no process to be had (a limit on them): this one computes it all
                return False
        return True

    def start(self, processes: int | None = None) -> int:
        """Starts the workers now, for ``processes`` in all (default ``jobs``, else every
        core), and waits until they are ready (to time sweeps without their start-up);
        returns how many workers are up (0 for a Mechanism without ``source``)."""
        count = processes or self.jobs or cores()
        if self.mech.source is None or count < 2:
            return 0
        return self.workers.wait() if self._start(count) else 0

    def close(self) -> None:
        """Ends the worker processes, if any (they end with this process anyway)."""
        if self.workers is not None:
            self.workers.close()
            self.workers = None

    def chunk(self, P: np.ndarray, progress=None) -> Columns:
        """Figures for one chunk of columns, in this process; ``progress(done)`` within it."""
        n = P.shape[1]
        out = {k: np.full(n, np.nan) for k in Columns.FIGURES}
        fast = np.zeros(n, bool)
        if self.batch is not None:
            b = self.batch(P)
            fast[:] = b.fast
            for k in Columns.FIGURES:
                out[k][:] = getattr(b, k)
            if progress:
                progress(n * 0.9)
        reasons, notes = [None] * n, [[] for _ in range(n)]
        slow = np.flatnonzero(~fast)
        for count, j in enumerate(slow):
            interrupts.check()
            tr = self.sim.run(P[:, j])
            ss = steady_state(self.mech, p=P[:, j], _ev=self.sim.ev)
            if tr.reached:
                out["time_to_target"][j] = tr.time_to_target
            else:
                reasons[j] = tr.reason
            for k in ("final_speed", "peak_current", "peak_supply_current", "min_bus_voltage"):
                out[k][j] = getattr(tr, k)
            out["loaded_speed"][j] = np.nan if ss.loaded_speed is None else ss.loaded_speed
            notes[j] = list(tr.notes)
            if progress:
                progress(n - len(slow) + count + 1)
        interrupts.check()
        reached = np.isfinite(out["time_to_target"])
        return Columns(reached=reached, fast=fast, reasons=reasons, notes=notes, **out)


@dataclass
class SweepResult:
    """A grid of one or two parameters: each figure has the grid's shape, [i][j] the
    i-th value of the first axis and the j-th of the second; NaN where the target is
    not reached (``reached`` False there, ``reasons`` says why) or a figure does not
    exist (no running speed).  Figures (``Columns.FIGURES``), SI: time_to_target [s],
    loaded_speed and final_speed [m/s or rad/s], peak_current [A per motor],
    peak_supply_current [A, battery total], min_bus_voltage [V]."""
    axes: list[Axis]                # the varied parameters and their values, SI in the names given
    figures: dict[str, np.ndarray]
    reached: np.ndarray             # bool, the grid's shape
    reasons: np.ndarray             # why a point does not reach (None where it does), the grid's shape
    best: dict | None               # the fastest point (each axis's value, time_to_target [s], index), or None
    batched: int                    # points the batch path computed (the rest solved one by one)


def _check_grid(dae, axes: list[Axis], base: np.ndarray, rows: list[int], placed) -> None:
    """Every value of the grid as a file's would be, in a few checks rather than one a
    point (a sweep's point costs microseconds): a range is an interval, so each axis's
    ends decide, in the axis's name (the file's sentence); a whole number is checked
    value by value; and an order two parameters must keep (the free current below the
    stall current), each axis moving one of them, is at its tightest on a corner of the
    grid, checked with the overrides in place."""
    ends = []
    for a in axes:
        values = np.asarray(a.values, dtype=float)
        if values.ndim != 1 or len(values) == 0:
            raise EveryCalcError(f"the axis {a.name} needs its values as a list of one number or more.")
        whole = getattr(dae.p_checks.get(dae.resolve(a.name)[0]), "check", None) == "count"
        lo, hi = np.min(values), np.max(values)
        for v in np.unique(values) if whole else (lo, hi):
            checked(dae, a.name, v)
        ends.append((lo, hi))
    for corner in itertools.product(*ends):
        q = base.copy()
        for row, (_, scale), v in zip(rows, placed, corner):
            q[row] = scale * v
        dae.checked(q)


def sweep(mech: Mechanism, axes: list[Axis], progress=None, *, sweeper: Sweep | None = None,
          jobs: int | None = None, p: np.ndarray | None = None, **overrides: float) -> SweepResult:
    """Figures over the grid of ``axes`` (one or two; values SI, in their names' terms,
    see design.parse_axis), each value checked as in a mechanism file, every other
    parameter at the file's value with ``overrides`` by name (checked the same way;
    ``p``: a vector a study already made with ``dae.parameters``).
    ``progress(done, total)`` is called as points complete.  ``jobs``: processes at most
    (None: every core, for sweeps worth it; 1: this process alone), see ``Sweep``; a
    ``sweeper`` given keeps its own ``jobs`` and its workers."""
    jobs = check_jobs(jobs)
    own = sweeper is None
    sweeper = sweeper or Sweep(mech, jobs=jobs)
    dae = mech.dae
    shape = tuple(len(a.values) for a in axes)
    base = parameters(dae, p, overrides)
    placed = [dae.resolve(a.name) for a in axes]  # (parameter, scale): a diameter is twice the radius
    swept = [param for param, _ in placed]
    if len(set(swept)) != len(swept):
        raise EveryCalcError(f"the axes {', '.join(a.name for a in axes)} set one parameter twice; "
                             "give two different parameters.")
    for name in overrides:
        if dae.resolve(name)[0] in swept:
            raise EveryCalcError(f"{name} is set by an axis of the sweep; drop the override or the axis.")
    rows = [dae.p_names.index(param) for param in swept]
    _check_grid(dae, axes, base, rows, placed)
    P = np.repeat(base[:, None], int(np.prod(shape)), axis=1)
    for col, point in enumerate(itertools.product(*(a.values for a in axes))):
        for row, (_, scale), v in zip(rows, placed, point):
            P[row, col] = scale * v
    try:
        cols = sweeper.columns(P, progress)
    finally:
        if own:
            sweeper.close()
    figures = {k: getattr(cols, k).reshape(shape) for k in Columns.FIGURES}
    best = None
    if cols.reached.any():
        j = int(np.nanargmin(cols.time_to_target))
        index = np.unravel_index(j, shape)
        best = {a.name: float(a.values[i]) for a, i in zip(axes, index)}
        best |= {"time_to_target": float(cols.time_to_target[j]), "index": [int(i) for i in index]}
    return SweepResult(axes, figures, cols.reached.reshape(shape), np.array(cols.reasons, dtype=object).reshape(shape),
                       best, int(cols.fast.sum()))
