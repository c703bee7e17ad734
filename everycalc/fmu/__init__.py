"""The FMU side: a mechanism's flat DAE as a Functional Mock-up Unit, and running it.

    export.py             mechanism -> .fmu (FMI 3.0 or 2.0, Model Exchange and Co-Simulation)
    interface.py          the FMU's variables, from the flat DAE
    structure.py          their dependencies (<ModelStructure>)
    model_description.py  modelDescription.xml, buildDescription.xml
    codegen.py            CasADi's C code and the per-model config.h
    check.py              validate, simulate both interfaces, compare with IDAS
    cosim.py              step an FMU under a Python controller, with fmpy only
    idas_loop.py          the same loop on the Python side, IDAS between samples: the reference

The generic C sources are the top-level fmu/ folder, shipped as everycalc.fmu_sources.
"""
from .export import export_fmu

__all__ = ["export_fmu"]
