"""The compiled loop's library (loop.py) built with gcc, cached on disk.

A compile costs one to a few seconds, so the shared library is kept in a cache
folder (``$EVERYCALC_CACHE``, else ``$XDG_CACHE_HOME/everycalc``, else
``~/.cache/everycalc``) under the hash of its generated C source: the same model
structure finds it again in any later process, whatever the parameter values
(they are inputs, not constants).  Without a C compiler, or if anything fails,
there is no library: the runs go to IDAS, and a sweep's points to single solves.  The
compiler is ``$CC`` if set, else gcc; one that runs past COMPILER_SECONDS raises
MachineTimeLimit (machine_time.py): no answer rather than one that depends on the
machine's speed.
"""
from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from ..machine_time import COMPILER_SECONDS, MachineTimeLimit

# -fno-math-errno and -fno-semantic-interposition change no number (sqrt is correctly rounded
# either way; no operation is reordered): the one lets gcc take sqrt in line, the other lets
# the generated functions call CasADi's small helpers (casadi_sq, casadi_fabs) directly rather
# than through the library's symbol table (a sweep's runs, 10-20% faster).
FLAGS = ["-fPIC", "-shared", "-fno-math-errno", "-fno-semantic-interposition"]
# Neither level changes a number (no -ffast-math: IEEE operations in the written order either
# way; the baseline x86-64 has no fused multiply-add to contract into).  A single solve's run is
# a fraction of a millisecond of C inside its Python call, where -O1 compiles in about half of
# -O2's time (the first solve of a new mechanism waits for it); a study's library runs
# thousands of times: -O2.
RUN_LEVEL, STUDIES_LEVEL = "-O1", "-O2"


def flags(level: str = STUDIES_LEVEL) -> list[str]:
    """The optimisation ``level``, FLAGS and $EVERYCALC_CFLAGS (tools/sanitize.py builds with the
    sanitizers through it); part of the cache key, so a library built with other flags is never
    taken for this one."""
    return [level] + FLAGS + shlex.split(os.environ.get("EVERYCALC_CFLAGS", ""))


def cache_dir() -> Path:
    if os.environ.get("EVERYCALC_CACHE"):
        return Path(os.environ["EVERYCALC_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "everycalc"


def shared_library(source: str, name: str, build: bool = True, beside: dict[str, str] | None = None,
                   level: str = STUDIES_LEVEL) -> Path | None:
    """The shared library of the C ``source``, from the cache or built there with gcc at the
    optimisation ``level``; ``beside``: more files by name that the source includes, written
    into the same folder and part of the cache key;
    None without a compiler, where the build fails, or where the cache lacks it and
    ``build`` is False.  Beside each library its content's hash: a file that does not
    match it (damaged on disk) is never loaded (a truncated one kills the process that
    maps it, with no error to catch) but built again."""
    compiler = shutil.which(os.environ.get("CC", "gcc"))
    if compiler is None:
        return None
    try:
        beside = dict(beside or {})
        files = "".join(f"\0{k}\0{beside[k]}" for k in sorted(beside))
        key = hashlib.sha256((source + files + " ".join(flags(level)) + ca.__version__).encode()).hexdigest()[:20]
        folder = cache_dir()
        library, check = folder / f"{name}_{key}.so", folder / f"{name}_{key}.sha256"
        if not _intact(library, check):
            if not build:
                return None
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=folder) as tmp:
                c_file = Path(tmp) / f"{name}.c"
                c_file.write_text(source)
                for other, text in beside.items():
                    (Path(tmp) / other).write_text(text)
                built, digest = Path(tmp) / "lib.so", Path(tmp) / "lib.sha256"
                try:
                    subprocess.run([compiler, *flags(level), str(c_file), "-o", str(built), "-lm"], check=True,
                                   capture_output=True, timeout=COMPILER_SECONDS)
                except subprocess.TimeoutExpired:
                    # A compiler this slow is the machine's limit, not a reason for the run to fall
                    # back to the virtual machine or IDAS: their figures differ in the last digits.
                    raise MachineTimeLimit(COMPILER_SECONDS, COMPILER_SECONDS, "compiling, with $CC or gcc") from None
                digest.write_text(hashlib.sha256(built.read_bytes()).hexdigest())
                # Atomic: a parallel process sees all of each or nothing (and one that sees the
                # new library before its hash builds it again, harmlessly).
                os.replace(built, library)
                os.replace(digest, check)
        return library
    except (OSError, subprocess.SubprocessError):
        return None


def _intact(library: Path, check: Path) -> bool:
    try:
        return hashlib.sha256(library.read_bytes()).hexdigest() == check.read_text().strip()
    except OSError:
        return False
