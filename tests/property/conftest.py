"""Hypothesis profiles.  CI runs "ci": a fixed set of examples (derandomized, no example
database), so a run is repeatable and never flakes, and no shrinking, so a failing case
costs one run, not minutes.  EVERYCALC_HYPOTHESIS=thorough draws many more, randomly, and
shrinks what fails to a minimal case (see README, "Tests")."""
import os

from hypothesis import HealthCheck, Phase, settings

SLOW_OK = [HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much]
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True,
                          phases=[Phase.explicit, Phase.generate], suppress_health_check=SLOW_OK)
# No explain phase: its tracer turns the solve's time-limit alarm into a SystemError.
settings.register_profile("thorough", deadline=None, print_blob=True, suppress_health_check=SLOW_OK,
                          phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink])
settings.load_profile(os.environ.get("EVERYCALC_HYPOTHESIS", "ci"))

# Examples per test: (ci, thorough).
EXAMPLES = {"fast": (200, 5000), "solve": (120, 2000)}


def examples(kind: str) -> int:
    return EXAMPLES[kind][os.environ.get("EVERYCALC_HYPOTHESIS", "ci") == "thorough"]
