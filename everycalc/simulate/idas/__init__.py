"""IDAS runs: the integrators on scaled states, and one run's windows, marches and crossings."""
