"""The C sources of every EveryCalc FMU, shipped inside the package as
``everycalc.fmu_sources`` (see setup.py): ``src/`` the generic FMI 2/3 wrapper,
model core and Co-Simulation solver, written once; ``templates/`` the
per-model configuration that export fills in."""
