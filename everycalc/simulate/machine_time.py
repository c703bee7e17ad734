"""The machine's time limit: a guard apart from the work budget, kept light (no CasADi)
so that the command line can catch it without importing the solvers.

The work budget (integrators.MAX_STEPS, MAX_CALLS) counts work, so a run ends at the
same step on any machine however loaded, and compiling is no work.  This guard is
the wall time spent inside one run's integrator calls, far above any real solve
(the bundled models take milliseconds, the slowest runs of the tests a few seconds):
crossing it means the machine is too slow to answer, never a result."""
from __future__ import annotations

MACHINE_SECONDS = 120.0
COMPILER_SECONDS = 300.0  # for gcc to build one library (a second or a few): past it, no answer
                          # rather than a silent fall-back to another engine, whose figures differ


class MachineTimeLimit(Exception):
    """No result: where a run got to by MACHINE_SECONDS would depend on the machine (the
    command line prints this one line and exits 1).  Not an integrators.Stopped, so
    nothing takes it for the reason of a result."""

    def __init__(self, seconds: float, limit: float = MACHINE_SECONDS, what: str = "computing in one run"):
        super().__init__(f"the machine's time limit ({limit:g} s of {what}) was reached after {seconds:.3g} s"
                         f"{', before the work budget ran out' if what.startswith('computing') else ''}: this "
                         "machine is too slow or too loaded to finish; no result is given")
