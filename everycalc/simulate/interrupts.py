"""Ctrl-C that CasADi swallowed, raised again.

CasADi catches a KeyboardInterrupt raised inside its rootfinders and integrators (Python's
SIGINT handler runs there, when CasADi checks for signals) and raises a RuntimeError in its
place, which the engine takes for a point that did not solve: a single solve then went on to
its fallbacks and printed "not reached", exit 0, and a sweep never stopped.  While
``watched()`` is open, Ctrl-C also sets a flag; ``check()`` raises KeyboardInterrupt once it is
set, and ``checked`` functions (Simulator.run, steady_state) call it as they return or raise,
so no figure computed across an interrupt is ever returned.  The command line opens
``watched()`` around a command (exit 130, one line); a sweep opens it too, for callers in
Python.  Off the main thread, or under a SIGINT handler of the caller's own, nothing is
installed and ``check()`` never raises: the caller's handler decides.
"""
from __future__ import annotations

import contextlib
import functools
import signal
import threading

_flag = threading.Event()
_open = 0   # watched() blocks open with this module's handler installed


def _interrupted(signum, frame):
    _flag.set()
    raise KeyboardInterrupt


@contextlib.contextmanager
def watched():
    """Ctrl-C sets the flag (and raises KeyboardInterrupt as usual) within the block; a block
    inside another shares its flag."""
    global _open
    ours = signal.getsignal(signal.SIGINT) is _interrupted
    if not ours and (threading.current_thread() is not threading.main_thread()
                     or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield
        return
    if not ours:
        _flag.clear()
        signal.signal(signal.SIGINT, _interrupted)
    _open += 1
    try:
        yield
    finally:
        _open -= 1
        if not ours:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            _flag.clear()


def interrupted() -> bool:
    """Whether Ctrl-C came within the open watched() block."""
    return _open > 0 and _flag.is_set()


def check() -> None:
    """KeyboardInterrupt if Ctrl-C came within the open watched() block (CasADi may have
    swallowed it)."""
    if interrupted():
        raise KeyboardInterrupt


def checked(fn):
    """``fn`` that raises KeyboardInterrupt in place of its answer, or of the error it raises,
    where Ctrl-C came while it ran."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            out = fn(*args, **kwargs)
        except KeyboardInterrupt:
            raise
        except BaseException:
            check()
            raise
        check()
        return out
    return wrapper
