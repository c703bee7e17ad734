"""Ctrl-C during a single solve (simulate/interrupts.py, cli/__init__.py): CasADi turns a
KeyboardInterrupt raised inside its integrators into a RuntimeError, which the engine took
for a run that did not reach (the command printed its figures, exit 0).  Now the command
stops with one line and exit code 130, and writes nothing.

The signal is real and arrives while CasADi integrates: the child process's first CasADi
call inside Simulator.run is a CVODES integration of a stiff oscillator over a long span
(seconds of work), and a timer sends the child SIGINT 0.1 s in; CasADi catches the
interrupt there and raises its RuntimeError into the engine, as it does from the run's own
IDAS calls (EVERYCALC_NATIVE=0: the run through CasADi)."""
import os
import signal
import subprocess
import sys
from pathlib import Path

from tests.conftest import MODELS

CHILD = r"""
import os, signal, sys, threading
from pathlib import Path
import casadi as ca
import numpy as np
import everycalc.simulate.transient as transient
from everycalc.simulate import interrupts

marker, call, armed = Path(sys.argv[1]), ca.Function.__call__, [False]
x = ca.SX.sym("x", 2)
slow = ca.integrator("slow", "cvodes", {"x": x, "ode": ca.vertcat(x[1], -1e4 * x[0])}, 0,
                     np.linspace(0, 2000, 20000), {"reltol": 1e-12, "abstol": 1e-12, "max_num_steps": 10**8})

def interrupted_call(f, *args, **kwargs):
    if armed[0]:
        armed[0] = False
        threading.Timer(0.1, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        try:
            call(slow, x0=[1.0, 0.0])
        except RuntimeError as e:
            # the command's SIGINT handler ran (its flag set) and CasADi raised this in place of its interrupt
            marker.write_text("swallowed" if interrupts.interrupted() else f"other: {e}")
            raise
        marker.write_text("not interrupted")
    return call(f, *args, **kwargs)

run = transient.Simulator.run
def armed_run(self, *args, **kwargs):
    armed[0] = True
    return run(self, *args, **kwargs)

ca.Function.__call__ = interrupted_call
transient.Simulator.run = armed_run
from everycalc.cli import main
sys.exit(main(sys.argv[2:]))
"""


def test_ctrl_c_that_casadi_swallows_ends_a_solve_with_exit_130(tmp_path):
    root = Path(__file__).resolve().parents[2]
    marker, figure = tmp_path / "marker", tmp_path / "run.png"
    env = dict(os.environ, PYTHONPATH=str(root), EVERYCALC_NATIVE="0")
    done = subprocess.run([sys.executable, "-c", CHILD, str(marker), "solve", str(MODELS / "case_b_elevator.toml"),
                           "--json", "--plot", str(figure)], env=env, capture_output=True, text=True, timeout=300,
                          preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert marker.read_text() == "swallowed"   # CasADi caught the interrupt and raised its RuntimeError
    assert done.returncode == 130, done.stdout[-300:] + done.stderr[-600:]
    assert done.stderr == "everycalc: interrupted\n"
    assert done.stdout == "" and not figure.exists()   # nothing half-written
