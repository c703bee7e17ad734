"""What the command writes: ``--version``, ``inspect --diagram`` alone, and every written
file's mode from the user's umask."""
import os
import shutil
import stat
import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import pytest

from tests.cli_process import run_cli

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "models"
PNG = b"\x89PNG\r\n\x1a\n"


def everycalc(*argv, cwd=ROOT, env=None, umask=None):
    """A real process, forked from a zygote that imported the command (tests/cli_process.py); with
    another PYTHONPATH (the package copied elsewhere) an ordinary one."""
    return run_cli(argv, cwd=cwd, env=env, timeout=300, umask=umask)


def test_version_is_the_checkouts_pyproject_version():
    expected = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    run = everycalc("--version")
    assert run.returncode == 0, run.stderr
    assert run.stdout == f"everycalc {expected}\n"


def test_version_outside_a_checkout_is_the_installed_metadata(tmp_path):
    """The package copied where no pyproject.toml is beside it: the installed
    distribution's metadata, or a plain 'unknown' when there is none."""
    shutil.copytree(ROOT / "everycalc", tmp_path / "everycalc", ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ, PYTHONPATH=str(tmp_path))
    run = everycalc("--version", cwd=tmp_path, env=env)
    assert run.returncode == 0, run.stderr
    try:
        assert run.stdout == f"everycalc {version('everycalc')}\n"
    except PackageNotFoundError:
        assert run.stdout.startswith("everycalc unknown")


def test_diagram_alone_writes_the_picture_and_prints_nothing(tmp_path):
    out = tmp_path / "d.png"
    run = everycalc("inspect", MODELS / "arm_neo.toml", "--diagram", out)
    assert run.returncode == 0, run.stderr
    assert run.stdout == ""
    assert out.read_bytes()[:8] == PNG
    # The text model is still what inspect prints without --diagram.
    assert "flat system (what the solver integrates)" in everycalc("inspect", MODELS / "arm_neo.toml").stdout


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_every_written_file_takes_the_users_umask(tmp_path, umask):
    """Figures, CSV and the FMU alike: 0666 less the umask (mkstemp's 0600 was the FMU's)."""
    elevator = MODELS / "case_b_elevator.toml"
    commands = {
        "solve.png": ["solve", elevator, "--plot"],
        "diagram.png": ["inspect", elevator, "--diagram"],
        "spy.png": ["inspect", elevator, "--structure", "--plot"],
        "sweep.csv": ["sweep", elevator, "--vary", "gearbox.ratio=150:200:2", "--csv"],
        "elevator.fmu": ["fmu", "export", elevator, "-o"],
    }
    for name, argv in commands.items():
        run = everycalc(*argv, tmp_path / name, umask=umask)
        assert run.returncode == 0, (name, run.stderr)
    written = {p.name: stat.S_IMODE(p.stat().st_mode) for p in tmp_path.iterdir()}
    assert written == {name: 0o666 & ~umask for name in commands}
