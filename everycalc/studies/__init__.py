"""The design studies, built on the engine (everycalc.simulate): sweeps, best design,
minimum-time motion, sensitivities and linearization.  See docs/studies.md."""
