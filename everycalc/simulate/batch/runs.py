"""Many configurations of one mechanism at once: the fast way for sweeps.

A sweep's points go through the compiled loop in one call into C (compiled/sweep.c):
for every parameter column, z at rest by the continuation, the scales, the run from
rest to the target (loop.c, the single solve's loop with its settings), its checks,
its peaks and the loaded speed, with no Python in between (up to LANES columns side by
side, their runs stepped together where a stage is small: the same figures, to the bit,
as one after another).  A column whose run the loop cannot vouch for (the single solve
would leave it to IDAS or add a note: see sweep.c) is marked, and left to
``Simulator.run`` by the caller, which then decides exactly as a single solve does.

Every figure is the single compiled solve's, but for the start: z at rest is solved here
by the loop's own Newton steps (stage calls until the last step is under 1e-12 of z),
where the single solve's start uses CasADi's rootfinder; both stop on the root to
rounding, and the run's figures then agree to ~1e-14 (tests/integration/test_sweep.py,
held to 1e-12), not to the bit.

Without a C compiler (or with EVERYCALC_NATIVE=0, or for a mechanism whose currents
depend on more than the speed) ``BatchRuns.available`` is False: the caller then solves
every point singly, as the single solve does.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from ..compiled import loop
from ..evaluate import ROOT_OPTS
from .. import back_driven, transient

_REAL = ctypes.POINTER(ctypes.c_double)


class _Settings(ctypes.Structure):
    """loop.h's EcSweepSettings, field for field."""
    _fields_ = [("n_p", ctypes.c_int), ("x_rest", _REAL), ("continuations", _REAL), ("guess", _REAL),
                ("start_rounds", ctypes.c_int)]
    _fields_ += [(k, ctypes.c_int) for k in ("i_pos", "i_speed", "i_target", "i_emf", "i_nominal", "i_limit",
                                             "target_is_position", "in_distance")]
    _fields_ += [(k, ctypes.c_double) for k in ("target", "rtol", "floor", "first_step", "t_max")]
    _fields_ += [("max_steps", ctypes.c_int)]
    _fields_ += [(k, ctypes.c_double) for k in ("stiff", "creep", "sensitive", "hair", "blurred")]
    _fields_ += [("lanes", ctypes.c_int)]


# Points a sweep runs side by side where a stage of the run is small (compiled/sweep.c): Case B's
# stage (107 instructions, two rounds of Newton's steps on one unknown and dx/dt) waits on a chain
# of dependent divisions, which other runs' stages fill; a large one (the Kraken elevator's 553, a
# 2x2 solve) keeps the divider busy by itself.  CPU time a point of 1,000 measured with 1, 2 and 4
# lanes: Case B and C 142-149, 119-120, 112-117 us; Case A, the arm and the Kraken elevator (417-559
# instructions) 193-337 us with one lane, the same or up to 5% more with more.  The figures are
# the same either way, to the bit: only the order the runs' operations are done in changes.
LANES, SMALL_STAGE = 4, 250


FIGURES = ("time_to_target", "final_speed", "peak_current", "peak_supply_current", "min_bus_voltage",
           "loaded_speed")  # sweep.c's figures of a point, in its order (EC_SWEEP_FIGURES)


@dataclass
class Batch:
    """Figures per column (SI; currents per motor except the supply); ``fast[j]``
    False where column j needs the single solve (its figures here are NaN)."""
    fast: np.ndarray
    time_to_target: np.ndarray
    final_speed: np.ndarray
    peak_current: np.ndarray
    peak_supply_current: np.ndarray
    min_bus_voltage: np.ndarray
    loaded_speed: np.ndarray


def batch_applies(sim) -> bool:
    """Whether the single solve of ``sim`` (a Simulator) takes the compiled loop for an
    ordinary run: then a sweep's points may go through it many at a time."""
    return (loop.enabled() and sim.currents_of_speed and sim.integrators.opts["reltol"] >= loop.RTOL
            and not sim.mech.automata)  # modes switched at events ([brownout], a slip latch) are IDAS's (idas/events.py)


class BatchRuns:
    """Runs of one mechanism over parameter columns, through the compiled loop's library
    (built once per model structure, then from the on-disk cache); ``available`` False
    where it cannot be built (no compiler) or does not apply (``batch_applies``)."""

    def __init__(self, sim, build: bool = True):
        mech, ev = sim.mech, sim.ev
        self.mech, self.n_p = mech, len(mech.dae.p)
        self.runs = (loop.NativeRuns(mech, ev, sim.integrators.figure_parts, build, studies=True) if batch_applies(sim)
                     else None)
        self.available = self.runs is not None and self.runs.available
        if not self.available:
            return
        lib = self.runs._lib
        lib.ec_sweep_run.restype = ctypes.c_int
        # settings; P, n; out, its capacity; vouched, its capacity; ts, xs, zs, ys; their capacities
        lib.ec_sweep_run.argtypes = ([ctypes.POINTER(_Settings), _REAL, ctypes.c_int, _REAL, ctypes.c_long,
                                      ctypes.POINTER(ctypes.c_int), ctypes.c_long] + [_REAL] * 4 + [ctypes.c_long] * 4)
        self._sweep = lib.ec_sweep_run
        lanes = LANES if self.runs.stage_size <= SMALL_STAGE else 1
        # sweep.c runs `lanes` points side by side, each lane in its part of these: a run's samples each
        self._buffers = loop._buffers(self.runs.nx, self.runs.nz, self.runs.ny, runs=lanes)
        self._x_rest = np.ascontiguousarray(ev.state(), dtype=float)
        self._continuation = np.ascontiguousarray(ev.continuations[0], dtype=float)
        self._guess = np.ascontiguousarray(ev.guess, dtype=float)   # nz x n_p, by rows, as sweep.c reads it
        names, target = mech.dae.p_names, mech.target
        limit = sim.probe.i_limit
        self.settings = _Settings(
            len(names), self._x_rest.ctypes.data_as(_REAL), self._continuation.ctypes.data_as(_REAL),
            self._guess.ctypes.data_as(_REAL), ROOT_OPTS["max_iter"], ev.i_pos, ev.i_speed, sim.integrators.target_index, sim.probe.i_emf,
            names.index(mech.motor.nominal_voltage), -1 if limit is None else limit, target.kind == "position",
            sim.in_distance, target.value, loop.RTOL, loop.FLOOR, loop.FIRST_STEP, loop.T_MAX, loop.MAX_STEPS,
            loop.STIFF, transient.CREEP, transient.SENSITIVE, transient.HAIR, transient.BLURRED, lanes)

    def __call__(self, P: np.ndarray) -> Batch:
        """Figures for the parameter columns of P (n_p x N)."""
        n = P.shape[1]
        if not self.available:
            nan = np.full(n, np.nan)
            return Batch(np.zeros(n, bool), *(nan.copy() for _ in FIGURES))
        cols = np.ascontiguousarray(np.asarray(P, dtype=float).T)   # a column's parameters side by side
        out, vouched = np.empty((n, len(FIGURES))), np.zeros(n, dtype=np.intc)
        code = self._sweep(ctypes.byref(self.settings), cols.ctypes.data_as(_REAL), n, out.ctypes.data_as(_REAL),
                           out.size, vouched.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), vouched.size,
                           *self._buffers[1])
        if code:
            raise RuntimeError(f"the compiled sweep refused its call (code {code})")   # a bug here, not the user's
        if back_driven.arm_kept(self.mech):   # a point that stops short is the lossy gearbox's: a single solve
            vouched[~np.isfinite(out[:, 0])] = 0
        return Batch(vouched.astype(bool), *(out[:, k].copy() for k in range(len(FIGURES))))
