"""``python -m everycalc.cli ARGS`` as a real process, without paying the interpreter's start-up
and the ~0.7 s CPU of importing CasADi and NumPy each time: a zygote process imports the
command once, and each command is a fork of it (its own pid, file descriptors 1 and 2 on files,
its exit code), running ``everycalc.cli``'s ``__main__`` exactly as ``-m`` does, in the caller's
working directory and environment of the moment (os.environ, as subprocess would inherit it).

What a fresh interpreter decides at start-up (the PYTHON* variables: path, hash seed, warnings)
is the zygote's, so a call whose environment differs there runs as an ordinary subprocess.  The
forks share the zygote's hash seed, where fresh interpreters draw one each: an output that
depends on it would be the same in every call here (no test's checks read such an order).
"""
from __future__ import annotations

import atexit
import ctypes
import json
import os
import runpy
import select
import signal
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_START_ENV = dict(os.environ)   # the zygote starts with the environment the session started with
_zygote: subprocess.Popen | None = None


def _startup(env: dict) -> dict:
    return {k: v for k, v in env.items() if k.startswith("PYTHON")}


def _translate(data: bytes) -> str:
    """As subprocess.run(text=True) reads a pipe: the locale's encoding, universal newlines."""
    import locale
    return data.decode(locale.getpreferredencoding(False)).replace("\r\n", "\n").replace("\r", "\n")


def _start() -> subprocess.Popen:
    global _zygote
    if _zygote is None or _zygote.poll() is not None:
        _zygote = subprocess.Popen([sys.executable, "-c", "from tests.cli_process import serve; serve()"],
                                   cwd=ROOT, env=_START_ENV, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                   stderr=subprocess.DEVNULL, text=True, bufsize=1)
        atexit.register(_stop, _zygote)
    return _zygote


def _stop(zygote: subprocess.Popen) -> None:
    if zygote.poll() is None:
        zygote.stdin.close()
        zygote.wait(timeout=10)


def run_cli(args, cwd=None, timeout: float | None = 60, umask: int | None = None,
            env: dict | None = None) -> subprocess.CompletedProcess:
    """subprocess.run([sys.executable, "-m", "everycalc.cli", *args], cwd=cwd, env=env,
    capture_output=True, text=True, timeout=timeout) with the process forked from the zygote;
    ``umask``: the process's (as a preexec_fn setting it)."""
    argv = [str(a) for a in args]
    cwd = os.getcwd() if cwd is None else cwd   # subprocess's default: the caller's
    env = dict(os.environ if env is None else env)
    if _startup(env) != _startup(_START_ENV):
        return subprocess.run([sys.executable, "-m", "everycalc.cli", *argv], cwd=cwd, env=env, capture_output=True,
                              text=True, timeout=timeout,
                              preexec_fn=None if umask is None else (lambda: os.umask(umask)))
    zygote = _start()
    with tempfile.TemporaryDirectory() as tmp:
        out, err = Path(tmp) / "out", Path(tmp) / "err"
        zygote.stdin.write(json.dumps({"argv": argv, "cwd": str(cwd), "env": env, "out": str(out),
                                       "err": str(err), "umask": umask}) + "\n")
        pid = int(zygote.stdout.readline())
        ready, _, _ = select.select([zygote.stdout], [], [], timeout)
        if not ready:
            os.kill(pid, signal.SIGKILL)
            zygote.stdout.readline()
            raise subprocess.TimeoutExpired([sys.executable, "-m", "everycalc.cli", *argv], timeout)
        code = int(zygote.stdout.readline())
        return subprocess.CompletedProcess([sys.executable, "-m", "everycalc.cli", *argv], code,
                                           _translate(out.read_bytes()), _translate(err.read_bytes()))


def serve() -> None:
    """The zygote: import the command, then fork one child a request (one JSON line on stdin)."""
    import everycalc.cli  # noqa: F401  what `python -m everycalc.cli` imports before running __main__
    libc = ctypes.CDLL(None)
    for line in sys.stdin:
        request = json.loads(line)
        sys.stdout.flush()
        libc.fflush(None)
        pid = os.fork()
        if pid == 0:
            _child(request, libc)
        print(pid, flush=True)
        _, status = os.waitpid(pid, 0)
        print(os.waitstatus_to_exitcode(status), flush=True)


def _child(request: dict, libc) -> None:
    """One command, as `python -m everycalc.cli ARGV` would run it; never returns."""
    code = 1
    try:
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        if request["umask"] is not None:
            os.umask(request["umask"])
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        for fd, name in ((1, "out"), (2, "err")):
            f = os.open(request[name], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            os.dup2(f, fd)
            os.close(f)
        sys.argv = ["-m", *request["argv"]]  # runpy puts the module's file first, as -m does
        try:
            runpy.run_module("everycalc.cli", run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
            if not isinstance(e.code, (int, type(None))):
                print(e.code, file=sys.stderr)
        except BaseException:
            traceback.print_exc()
            code = 1
        atexit._run_exitfuncs()
    except BaseException:
        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            libc.fflush(None)
            os._exit(code)
