"""Studies of a mechanism's flat DAE: steady state, the transient to the target (IDAS),
linearization, and the design studies (sweeps, best design, minimum-time motion,
sensitivities).  Each module is one study or one piece of one; see docs/transient.md
and docs/studies.md."""
