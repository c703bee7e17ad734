"""tests/cli_process.py, the zygote the tests fork the command line from, against a fresh
interpreter: the same stdout, stderr and exit code, in the caller's directory and environment,
with the umask given, and a timeout that kills the process."""
import os
import subprocess
import sys

import pytest

from tests.cli_process import run_cli
from tests.conftest import MODELS, ROOT


def fresh(args, **kw):
    return subprocess.run([sys.executable, "-m", "everycalc.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=120, **kw)


@pytest.mark.parametrize("args", [
    ["--version"],                                              # exit 0, stdout only
    ["solve", MODELS / "case_b_elevator.toml", "--json"],        # a solve through the compiled loop
    ["solve", MODELS / "no-such-file.toml"],                     # exit 2, one line on stderr
    ["solve"],                                                   # argparse's own exit 2 and usage
], ids=["version", "solve", "bad file", "usage"])
def test_a_forked_run_is_a_fresh_interpreters(args):
    a, b = run_cli(args, cwd=ROOT), fresh(args, cwd=ROOT)
    assert (a.returncode, a.stdout, a.stderr) == (b.returncode, b.stdout, b.stderr)


def test_the_fork_takes_the_callers_directory_environment_and_umask(tmp_path, monkeypatch):
    (tmp_path / "m.toml").write_text((MODELS / "case_b_elevator.toml").read_text())
    monkeypatch.setenv("EVERYCALC_NATIVE", "0")   # read by the run, so IDAS's figures
    out = tmp_path / "s.csv"
    a = run_cli(["sweep", "m.toml", "--vary", "gearbox.ratio=150:200:2", "--csv", out], cwd=tmp_path, umask=0o077)
    b = fresh(["solve", "m.toml", "--json"], cwd=tmp_path)
    c = run_cli(["solve", "m.toml", "--json"], cwd=tmp_path)
    assert a.returncode == 0, a.stderr
    assert (os.stat(out).st_mode & 0o777) == 0o600
    assert c.returncode == 0 and c.stdout == b.stdout   # IDAS in both (the environment carried)


def test_a_run_past_its_timeout_is_killed():
    with pytest.raises(subprocess.TimeoutExpired):
        run_cli(["optimize", MODELS / "elevator_kraken.toml", "--min-time"], timeout=0.5)   # tens of seconds
    assert run_cli(["--version"]).returncode == 0   # and the zygote serves the next
