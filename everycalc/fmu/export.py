"""Mechanism -> one FMU file: Model Exchange and Co-Simulation, FMI 3.0 or 2.0.

The FMU carries its C sources (with ``buildDescription.xml`` for FMI 3, the
source list in ``modelDescription.xml`` for FMI 2) and a binary compiled here
with the system's C compiler.  It is built in a temporary folder, zipped to a
temporary file beside the target, validated with fmpy, and only then renamed
into place (``output.atomic_write``, as every written file: the user's umask
gives its mode): a failure leaves no file behind and raises one EveryCalcError line.
"""
from __future__ import annotations

import os
import platform
import re
import shlex
import shutil
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import EveryCalcError

if TYPE_CHECKING:
    from ..mechanism import Mechanism
# The rest is imported when an export runs: `import everycalc` (every command's
# start-up) should not pay for code generation, XML, zip and the compiler's pipes.

CFLAGS = ["-shared", "-fPIC", "-O2", "-fvisibility=hidden"]


def _fmpy():
    try:
        import fmpy  # noqa: F401
        import fmpy.validation
    except ImportError:
        raise EveryCalcError("FMU export needs fmpy (its FMI headers and validation): "
                             "pip install \"everycalc[fmu]\".") from None
    return fmpy


def _platform(fmi_version: int) -> tuple[str, str]:
    """(binaries/ folder name, shared-library suffix) for this machine."""
    machine = {"amd64": "x86_64", "arm64": "aarch64"}.get(platform.machine().lower(), platform.machine().lower())
    system = {"linux": "linux", "darwin": "darwin"}.get(sys.platform)
    if system is None or machine not in ("x86_64", "aarch64"):
        raise EveryCalcError(f"FMU export compiles for Linux or macOS on x86_64 or aarch64; this is "
                             f"{sys.platform} on {platform.machine()}.")
    suffix = ".so" if system == "linux" else ".dylib"
    if fmi_version == 3:
        return f"{machine}-{system}", suffix
    if machine != "x86_64":
        raise EveryCalcError(f"FMI 2.0 names no binary folder for {machine}; export with --fmi-version 3.")
    return f"{system}64", suffix


def _compiler() -> str:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise EveryCalcError("FMU export compiles C: install a C compiler (gcc or cc) or set CC.")
    return cc


def _compile(sources: Path, files: list[str], out: Path, headers: Path) -> None:
    import subprocess

    extra = shlex.split(os.environ.get("EVERYCALC_CFLAGS", ""))  # tools/sanitize.py: the sanitizers
    cmd = [_compiler(), *CFLAGS, *extra, f"-I{headers}", f"-I{sources}", *[str(sources / f) for f in files],
           "-o", str(out), "-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        first = next((line for line in run.stderr.splitlines() if "error" in line), run.stderr.strip()[:300])
        raise EveryCalcError(f"compiling the FMU failed: {first.replace(str(sources) + os.sep, '').strip()}")


MARGIN = 1.25   # the default experiment's length over the time to the target
CAP = 2.0       # where it is not reached: the longest default, over the estimate of the motion


def _stop_time(mech: Mechanism) -> float:
    """The default experiment covers the motion to the target, with a margin: the transient
    study's time to the target; where it is not reached (a speed that settles short), the
    longer of the study's run and the straight-line estimate of the motion, but at most
    twice the estimate (an arm swinging short of its target until the work budget ran
    out had run 3507 s: a default experiment that long kept `fmu check` busy for minutes);
    1 s (and the margin) of standing still where the drive cannot start.  With several
    targets: ``_stop_time_of_several``."""
    if len(mech.roles.targets) != 1:
        return _stop_time_of_several(mech)
    from ..simulate.evaluate import NoOperatingPoint
    from ..simulate.transient import Simulator

    sim = Simulator(mech)
    run = sim.run()
    if run.reached and run.time_to_target:
        length = run.time_to_target
    else:
        ran = float(run.traces["time"][-1]) if len(run.traces.get("time", [])) else 0.0
        try:
            start = sim.probe(mech.dae.parameters())
            # 1.1 x (distance / running speed + time constant); nothing where it cannot start
            estimate = sim.scales(start)[1] if start.outputs["accel"] > 0 else 0.0
        except NoOperatingPoint:
            estimate = 0.0
        length = (min(max(ran, estimate), CAP * estimate) if estimate else ran) or 1.0  # no motion: a second
    return float(f"{MARGIN * length:.3g}")


SAMPLE = 0.05       # s: the grid a mechanism with several targets is run on for its stop time
FIRST, LONGEST = 1.0, 64.0   # s: its first run's length, doubled until every target is reached, up to this


def _stop_time_of_several(mech: Mechanism) -> float:
    """The FMU's own reference (IDAS at the file's inputs, ``IdasLoop``) run until every
    target is reached, each body's position or speed at its value; the latest time, with
    the margin.  A target not reached in LONGEST s (a body that settles short): LONGEST."""
    import numpy as np

    from .idas_loop import IdasLoop
    from .interface import OUTPUTS, inputs

    loop = IdasLoop(mech)
    values = dict(zip(mech.dae.p_names, map(float, mech.dae.p_values)))
    held = {u.name: values[u.parameter] for u in inputs(mech)}
    names = loop.output_names
    length = FIRST
    while True:
        try:
            run = loop.run_at(lambda t, y: held, np.arange(round(length / SAMPLE) + 1) * SAMPLE)
        except EveryCalcError:
            return LONGEST   # the loop has no solution on the way (a brownout): the longest default
        reached = []
        for k, body in enumerate(mech.roles.targets):   # OUTPUTS per body, in order
            trace = run[names[len(OUTPUTS) * k + [o[1] for o in OUTPUTS].index(body.target.kind)]]
            at = np.flatnonzero(trace >= body.target.value)
            reached.append(float(run["time"][at[0]]) if len(at) else None)
        if all(t is not None for t in reached):
            return float(f"{MARGIN * max(max(reached), SAMPLE):.3g}")
        if length >= LONGEST:
            return LONGEST
        length *= 2


def export_fmu(mech: Mechanism, path: str | Path, fmi_version: int = 3) -> Path:
    """Write ``path`` (an .fmu): both interfaces, sources and this platform's binary."""
    import tempfile
    import zipfile


    from ..output import atomic_write
    from .codegen import write_sources
    from .interface import describe, with_varying_inputs
    from .model_description import build_description, model_description, model_identifier

    path = Path(path)
    if path.suffix.lower() != ".fmu":
        raise EveryCalcError(f"{path}: give a file name ending in .fmu.")
    # Its duties are inputs another model moves: every gearbox that loses power knows which way
    # power flows (back_drive.py), as a solve's does only where its file can back-drive it.
    # (The default experiment is the file's run at full duty, where the two laws are one: its stop
    # time from the mechanism as given, whose compiled run a solve has built already.)
    given, mech = mech, with_varying_inputs(mech)
    if not path.parent.is_dir():
        raise EveryCalcError(f"{path}: folder {str(path.parent)!r} does not exist.")
    if fmi_version not in (2, 3):
        raise EveryCalcError(f"fmi_version must be 3 or 2, got {fmi_version!r}.")
    fmpy = _fmpy()
    binaries, suffix = _platform(fmi_version)
    ident = model_identifier(path.stem)
    iface = describe(mech)
    missing = [s.resistance for s in mech.roles.supplies if iface.index(s.resistance) < 0]
    if missing or not mech.roles.supplies:
        raise EveryCalcError(f"{mech.name}: an FMU needs each battery's resistance in the flat DAE"
                             f"{' (' + missing[0] + ')' if missing else '; this mechanism has no battery'}.")
    with tempfile.TemporaryDirectory(prefix="everycalc-fmu-") as tmp:
        root = Path(tmp)
        src = root / "sources"
        src.mkdir()
        token = _token(iface, ident, fmi_version)
        files = write_sources(iface, src, ident, token, fmi_version)
        xml = model_description(iface, ident, token, fmi_version, _stop_time(given))
        (root / "modelDescription.xml").write_bytes(xml)
        if fmi_version == 3:
            (src / "buildDescription.xml").write_bytes(build_description(ident))
        lib = root / "binaries" / binaries / f"{ident}{suffix}"
        lib.parent.mkdir(parents=True)
        _compile(src, files, lib, Path(fmpy.__file__).parent / "c-code")

        def zip_and_validate(partial: str) -> None:
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
                for f in sorted(p for p in root.rglob("*") if p.is_file()):
                    zf.write(f, f.relative_to(root).as_posix())
            problems = _problems(fmpy, partial)
            if problems:
                raise EveryCalcError(f"the exported FMU does not validate: {problems[0]}")

        # The one writer of output files: whole or not at all, with the user's umask.
        atomic_write(path, zip_and_validate)
    return path


# The FMI standard's structured variable names (variableNamingConvention="structured") in the subset
# EveryCalc writes: dotted identifiers, each maybe with array indices (an automaton's indicators
# where several share its name: "gearbox[2].pulls"), and der() of one.  Every name of this form is
# a legal structured name (tests/unit/test_fmu_variable_names.py holds it to fmpy's grammar); a
# component named outside it (a graph file's "2arm") makes the export fail with the name, as
# fmpy's check did.
_BNAME = r"[A-Za-z_][A-Za-z0-9_]*(?:\[[0-9]+(?:,[0-9]+)*\])?"
_STRUCTURED = re.compile(rf"(?:{_BNAME}(?:\.{_BNAME})*|der\({_BNAME}(?:\.{_BNAME})*\))")


def _problems(fmpy, partial: str) -> list[str]:
    """fmpy's validate_fmu (the XML schema, unique names, the model structure, start values,
    causality and variability, units) but for its check of the names, which parses each name
    with an Earley parser built anew each call: 3-4 ms a name, up to 0.7 s an FMU.  The names
    are checked against _STRUCTURED instead (`everycalc fmu check` and the tests run fmpy's
    whole validate_fmu)."""
    from fmpy.model_description import ValidationError

    try:
        md = fmpy.read_model_description(partial, validate=True, validate_model_structure=True)
    except ValidationError as e:
        return e.problems
    except Exception as e:   # as validate_fmu reports them
        return [str(e)]
    return [f'"{v.name}" is not a structured variable name' for v in md.modelVariables
            if not _STRUCTURED.fullmatch(v.name)]


def _token(iface, ident: str, fmi_version: int) -> str:
    """The same model exported twice gets the same token; any change, another."""
    import hashlib
    import uuid

    from ..inspection.equations import describe

    text = repr([(v.name, v.start, v.unit) for v in iface.variables]) + str(describe(iface.dae)["equations"])
    digest = hashlib.sha256(f"{ident}:{fmi_version}:{text}".encode()).hexdigest()
    return "{" + str(uuid.UUID(digest[:32])) + "}"
