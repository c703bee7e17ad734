"""Many parameter vectors at once: the sweeps' runs."""
