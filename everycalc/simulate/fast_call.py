"""CasADi Functions called on numpy arrays through their FunctionBuffer.

CasADi 3.8's Python call converts every numpy argument to a DM and every result
back: measured here, 10-27 us an argument and 6 us a result, so a trivial
three-argument Function costs 44 us a call, against 0.2 us through its
FunctionBuffer, which reads and writes numpy memory in place.  A solve makes from
two calls (Case B) to forty (a peak searched for along a limit's corner), so this
is most of what a solve spends outside IDAS.

Failures are the Function's own: a failed evaluation raises RuntimeError as the
ordinary call does, with CasADi's message (less the ordinary call's first line,
"Error in Function::call for ..."); a Function that reports failure only by its
return code raises here too.
"""
from __future__ import annotations

import casadi as ca
import numpy as np


class Buffered:
    """``fn`` called positionally on numpy arrays (or floats), returning 2-D numpy
    arrays of the outputs' shapes (copies: the buffers are reused).

    ``n_in``/``n_out``: how many leading inputs are given and outputs returned (an
    integrator's adjoint seeds and sensitivities are left null: not computed).
    Not re-entrant: one call at a time per Buffered, as for any Function's memory."""

    def __init__(self, fn: ca.Function, n_in: int | None = None, n_out: int | None = None):
        self.fn = fn
        self._buffer, self._eval = fn.buffer()
        self._in = [self._bind(fn.sparsity_in(i), self._buffer.set_arg, i) for i in range(n_in or fn.n_in())]
        self._out = [self._bind(fn.sparsity_out(i), self._buffer.set_res, i) for i in range(n_out or fn.n_out())]

    @staticmethod
    def _bind(sparsity: ca.Sparsity, setter, i: int) -> np.ndarray:
        if not sparsity.is_dense():
            raise ValueError(f"Buffered needs dense inputs and outputs; argument {i} is sparse")
        flat = np.zeros(sparsity.nnz())
        setter(i, memoryview(flat))
        return flat.reshape(sparsity.shape, order="F")  # a view: CasADi stores column by column

    def __call__(self, *args) -> tuple[np.ndarray, ...]:
        if len(args) != len(self._in):
            raise TypeError(f"{self.fn.name()} takes {len(self._in)} arguments here, got {len(args)}")
        for i, (view, arg) in enumerate(zip(self._in, args)):
            arg = np.asarray(arg, dtype=float)
            # The shape itself, a scalar for all of it, or a flat vector for a row or a column;
            # anything else (a flat 6 for a 2 x 3) would be read in the wrong order.
            if arg.shape == view.shape or arg.size == 1 or (arg.ndim == 1 and min(view.shape) <= 1
                                                            and arg.size == view.size):
                view[...] = arg.reshape(view.shape) if arg.size == view.size else arg.reshape(())
            else:
                raise ValueError(f"{self.fn.name()}: argument {i} has shape {arg.shape}, expected {view.shape}")
        self._eval()
        if self._buffer.ret():
            raise RuntimeError(f"{self.fn.name()} failed (return code {self._buffer.ret()})")
        return tuple(view.copy() for view in self._out)

    def stats(self) -> dict:
        """The last evaluation's statistics (an integrator's nsteps)."""
        return self._buffer.stats()
