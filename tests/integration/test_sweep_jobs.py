"""Sweeps on several processes (studies/sweep.py, sweep_workers.py): the figures are
one process's, exactly, point for point; the progress counts the workers' points;
without a C compiler it still works; a bad --jobs is one line and exit 2.

Each test starts one worker (~0.4 s) and waits until it is ready, so that it
computes chunks here rather than the calling process doing them all first."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import everycalc
from everycalc.cli import main
from everycalc.errors import EveryCalcError
from everycalc.studies.sweep import BLOCK, LEAST, SOLO, TAIL, Sweep, check_jobs, chunk_bounds, sweep
from everycalc.studies.design import Axis
from tests.conftest import MODELS
from tests.integration.test_optimize import case_b_time

CASE_B, ARM = MODELS / "case_b_elevator.toml", MODELS / "arm_neo.toml"


def _columns(mech, values):
    P = np.repeat(mech.dae.parameters()[:, None], len(values), axis=1)
    P[mech.dae.p_names.index("gearbox.ratio")] = values
    return P


def _same(a, b):
    for k in a.FIGURES + ("reached", "fast"):
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), k   # exact, NaN where NaN
    assert a.reasons == b.reasons and a.notes == b.notes


def _on_two(mech, P, then=None):
    """Columns of P by this process and one worker, with the progress it reported;
    ``then(sweeper)`` before the worker is closed."""
    sweeper = Sweep(mech, jobs=2)
    try:
        assert sweeper.start() == 1
        calls = []
        cols = sweeper.columns(P, lambda done, total: calls.append((done, total)))
        assert sweeper.workers.last_by_workers >= 1   # the worker did compute some of it
        if then:
            then(sweeper)
    finally:
        sweeper.close()
    return cols, calls


def test_two_processes_give_one_process_figures_exactly():
    """Case B on the batch path, two chunks; ratios from 45, below 50.6 of which the motor
    cannot lift (F r / (eta T_stall): the single solve's reasons), and the reached points
    on the closed form."""
    mech = everycalc.load(CASE_B)
    ratios = np.linspace(45, 300, BLOCK + 44)
    P = _columns(mech, ratios)
    one = Sweep(mech, jobs=1).columns(P)
    two, calls = _on_two(mech, P)
    _same(one, two)
    assert np.array_equal(two.reached, ratios > 50.6)
    assert all(r for r, ok in zip(two.reasons, two.reached) if not ok)
    exact = np.array([case_b_time(g) for g in ratios[two.reached]])
    assert np.max(np.abs(two.time_to_target[two.reached] / exact - 1)) < 1e-9
    n = len(ratios)
    done = [d for d, _ in calls]
    assert calls[-1] == (n, n) and done == sorted(done) and all(t == n for _, t in calls)


def test_single_solved_points_on_two_processes_and_without_a_compiler(monkeypatch, tmp_path):
    """The arm (no batch path: every point a single solve, in chunks of SOLO) with no C
    compiler and an empty compile cache, in this process and in the worker (it inherits
    the environment): IDAS alone, the same figures as one process; and again once the
    worker has been killed."""
    monkeypatch.setenv("CC", "/nonexistent")
    monkeypatch.setenv("EVERYCALC_CACHE", str(tmp_path))
    mech = everycalc.load(ARM)
    P = _columns(mech, np.linspace(30, 90, 10))
    one = Sweep(mech, jobs=1)
    assert one.batch is None
    alone = one.columns(P)

    def worker_killed(sweeper):   # its chunks fall to this process: the same figures again
        dead = sweeper.workers.workers[0]
        dead.proc.kill()
        dead.proc.wait()
        chunks = [P[:, lo:lo + SOLO] for lo in range(0, P.shape[1], SOLO)]
        parts = sweeper.workers.run(chunks, sweeper.chunk)
        assert sweeper.workers.last_by_workers == 0
        assert all(np.array_equal(p.time_to_target, a, equal_nan=True)
                   for p, a in zip(parts, np.split(alone.time_to_target, range(SOLO, P.shape[1], SOLO))))
        # The next sweep does not count the dead worker as one up: it starts another.
        _same(alone, sweeper.columns(P))
        assert sweeper.workers.workers[0] is not dead and sweeper.workers.wait() == 1
    two, _ = _on_two(mech, P, worker_killed)
    _same(alone, two)
    assert two.reached.all()
    assert not list(tmp_path.iterdir())   # nothing was compiled


@pytest.mark.parametrize("n", [1, 23, 24, 25, 300, 1000, 5000])
def test_chunks_cover_the_points_and_shrink_toward_the_end(n):
    """The batch path's chunks: every point once, in order; none over BLOCK; each at most a
    TAIL-th of the points still to go (LEAST at fewest), so the processes finish within a
    small chunk of each other; decided by n alone (no argument could give another count)."""
    bounds = chunk_bounds(n, True)
    assert bounds[0][0] == 0 and bounds[-1][1] == n
    assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:]))
    sizes = [hi - lo for lo, hi in bounds]
    assert max(sizes) <= BLOCK and sizes == sorted(sizes, reverse=True)
    for (lo, hi) in bounds:
        assert hi - lo <= max(LEAST, -(-(n - lo) // TAIL))
    if n >= 1000:   # the dearest end of a sweep is split small: the last chunks are of LEAST or fewer
        assert sizes[-2] == LEAST and sizes[-1] <= LEAST
    assert chunk_bounds(n, False) == [(lo, min(n, lo + SOLO)) for lo in range(0, n, SOLO)]


def test_small_sweeps_stay_in_this_process_by_default():
    mech = everycalc.load(CASE_B)
    sweeper = Sweep(mech)
    r = sweep(mech, [Axis("gearbox.ratio", np.linspace(60, 150, 600))], sweeper=sweeper)
    assert sweeper.workers is None and r.reached.all()   # 600 points: under a second's work


@pytest.mark.parametrize("bad", ["0", "-1", "x", "1.5", ""])
def test_bad_jobs_is_one_line_exit_2(bad, capsys):
    for command in (["sweep", str(CASE_B), "--vary", "gearbox.ratio=60:150:3"],
                    ["optimize", str(CASE_B), "--vary", "gearbox.ratio"]):
        assert main(command + ["--jobs", bad]) == 2
        out, err = capsys.readouterr()
        assert out == "" and len(err.splitlines()) == 1 and "--jobs" in err and "Traceback" not in err


@pytest.mark.parametrize("bad", [0, -2, 2.0, True, "two"])
def test_bad_jobs_in_python(bad):
    with pytest.raises(EveryCalcError, match="--jobs"):
        check_jobs(bad)
    with pytest.raises(EveryCalcError, match="--jobs"):
        sweep(everycalc.load(CASE_B), [Axis("gearbox.ratio", np.array([60.0]))], jobs=bad)


def test_ctrl_c_ends_the_caller_while_a_worker_is_stopped(tmp_path):
    """A review's case: the command line's sweep on two processes, its worker stopped
    (SIGSTOP), Ctrl-C to the caller.  CasADi turned the KeyboardInterrupt into a failed
    point and the caller ran on (30 s and more, with or without the stopped worker): now it
    ends within a point's solve, and takes its stopped worker with it."""
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root))
    caller = subprocess.Popen([sys.executable, "-m", "everycalc.cli", "sweep", str(ARM), "--vary",
                               "gearbox.ratio=3:300:3000", "--jobs", "2"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        worker = None
        for _ in range(400):
            children = subprocess.run(["pgrep", "-P", str(caller.pid)], capture_output=True, text=True).stdout.split()
            if children:
                worker = int(children[0])
                break
            time.sleep(0.05)
        assert worker is not None, "no worker started"
        time.sleep(2.0)   # the worker up and computing chunks
        os.kill(worker, signal.SIGSTOP)
        started = time.monotonic()
        caller.send_signal(signal.SIGINT)
        caller.wait(timeout=30)
        assert time.monotonic() - started < 6
        assert caller.returncode != 0
        time.sleep(0.5)
        state = Path(f"/proc/{worker}/stat")
        assert not state.exists() or state.read_text().rsplit(")", 1)[1].split()[0] == "Z", "the worker is left"
    finally:
        if caller.poll() is None:
            caller.kill()
            caller.wait()


def test_cached_compiles_nothing_and_uses_what_the_cache_holds(monkeypatch, tmp_path):
    """Sweep(compile="cached") with an empty compile cache: no batch path, every point a single
    solve by IDAS (the same figures as a Simulator without the compiled loop, exactly, and on
    the closed form), and nothing compiled, not even by the single solves; once the library is
    in the cache (a Sweep that builds it), a "cached" Sweep takes the batch path from it and
    compiles nothing more."""
    from everycalc.simulate import Simulator
    monkeypatch.setenv("EVERYCALC_CACHE", str(tmp_path))
    mech = everycalc.load(CASE_B)
    ratios = np.linspace(60, 150, 3)
    P = _columns(mech, ratios)
    cold = Sweep(mech, compile="cached", jobs=1)
    assert cold.batch is None
    got = cold.columns(P)
    assert not list(tmp_path.iterdir())   # nothing was compiled
    idas = Simulator(mech, compiled=False)
    assert np.array_equal(got.time_to_target, [idas.run(P[:, j]).time_to_target for j in range(P.shape[1])])
    exact = np.array([case_b_time(g) for g in ratios])
    assert np.max(np.abs(got.time_to_target / exact - 1)) < 1e-6
    assert Sweep(mech, compile=True, jobs=1).batch is not None   # builds the library into the cache
    built = sorted(tmp_path.iterdir())
    assert built
    warm = Sweep(mech, compile="cached", jobs=1)
    assert warm.batch is not None and warm.columns(P).fast.all()
    assert sorted(tmp_path.iterdir()) == built
