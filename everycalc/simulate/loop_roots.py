"""The algebraic loop's solution at a state, for a mechanism with any number of targets.

``Evaluator`` reads one target's body as it starts (its outputs are that body's); the
FMU's IDAS reference and the linearization in several controllers' duties need only z
at a state: the same continuation and Newton solves, with no target asked for.
"""
from __future__ import annotations

import numpy as np

from ..mechanism import Mechanism
from .evaluate import Evaluator, continuation_starts, starting_guess


class LoopRoots(Evaluator):
    """Evaluator's loop solves (``z_solver``, ``z_continued``), and ``z_at``; its
    one-target methods (outputs, state by position and speed) are not for this one."""

    def __init__(self, mech: Mechanism):  # noqa: super().__init__ would ask for the one target
        self.mech, self.dae = mech, mech.dae
        self.continuations = continuation_starts(mech)
        self.guess = starting_guess(mech)

    def z_at(self, x: np.ndarray, p: np.ndarray, guess: np.ndarray | None = None, *more) -> np.ndarray:
        """z at (x, p): Newton from ``guess`` (then from each of ``more`` in turn), and where
        that fails (its branch ended, or no guess), the continuation that finds the operating
        point at rest."""
        for g in (guess, *more):
            if g is None:
                continue
            try:
                z = np.array(self.z_solver()(g, x, p)).ravel()
                if np.all(np.isfinite(z)):
                    return z
            except RuntimeError:
                pass
        return self.z_continued(x, p)
