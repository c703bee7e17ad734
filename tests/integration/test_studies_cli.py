"""The design-study commands as real processes: bad requests get one line and exit
code 2; the JSON has the documented keys; files are written whole."""
import json

import pytest

from tests.conftest import MODELS
from tests.integration.test_cli import PNG_SIGNATURE, assert_one_line_error, run

CASE_B, KRAKEN = MODELS / "case_b_elevator.toml", MODELS / "elevator_kraken.toml"

BAD = {
    "unknown parameter": (["optimize", CASE_B, "--vary", "gearbox.ration"], ["gearbox.ration", "'gearbox.ratio'"]),
    "unknown in a sweep": (["sweep", CASE_B, "--vary", "load.mas=1 kg:2 kg:3"], ["load.mas", "'load.mass'"]),
    "empty bounds": (["optimize", CASE_B, "--vary", "gearbox.ratio", "--bounds", "gearbox.ratio="],
                     ["gearbox.ratio"]),
    "empty low end": (["optimize", CASE_B, "--vary", "gearbox.ratio", "--bounds", "gearbox.ratio=:300"],
                      ["value is missing"]),
    "inverted bounds": (["optimize", CASE_B, "--vary", "gearbox.ratio", "--bounds", "gearbox.ratio=300:5"],
                        ["low end must be below"]),
    "bounds out of range": (["optimize", CASE_B, "--vary", "gearbox.efficiency", "--bounds",
                             "gearbox.efficiency=0.5:1.5"], ["gearbox.efficiency", "[0.01, 1]"]),
    "bounds in a wrong unit": (["optimize", CASE_B, "--vary", "drive.radius", "--bounds", "drive.radius=1 lb:2 lb"],
                               ["length"]),
    "a count in a continuous optimisation": (["optimize", CASE_B, "--vary", "motor.count"],
                                             ["motor.count", "whole number", "sweep"]),
    "grid without count": (["sweep", CASE_B, "--vary", "gearbox.ratio=20:300"], ["START:STOP:COUNT"]),
    "grid with a bad count": (["sweep", CASE_B, "--vary", "gearbox.ratio=20:300:x"], ["COUNT"]),
    "grid with zero points": (["sweep", CASE_B, "--vary", "gearbox.ratio=20:300:0"], ["COUNT"]),
    "grid without =": (["sweep", CASE_B, "--vary", "gearbox.ratio"], ["NAME=START:STOP:COUNT"]),
    "grid with a bad scale": (["sweep", CASE_B, "--vary", "gearbox.ratio=20:300:5:exp"], [":log"]),
    "log grid through zero": (["sweep", CASE_B, "--vary", "resist.force=0 N:10 N:5:log"], [":log"]),
    "grid out of range": (["sweep", CASE_B, "--vary", "gearbox.ratio=-5:300:5"], ["gearbox.ratio"]),
    "a count grid of fractions": (["sweep", CASE_B, "--vary", "motor.count=1:2:3"], ["motor.count", "whole"]),
    "three grids": (["sweep", CASE_B, "--vary", "gearbox.ratio=1:2:2", "--vary", "load.mass=1 kg:2 kg:2",
                     "--vary", "drive.radius=0.01 m:0.02 m:2"], ["one or two"]),
    "min-time with a speed target": None,
}


@pytest.mark.parametrize("case", [k for k, v in BAD.items() if v])
def test_bad_request_one_line_exit_2(case):
    args, needles = BAD[case]
    assert_one_line_error(run(*args), *needles)


def test_min_time_needs_a_position_target(write_toml):
    text = (MODELS / "case_b_elevator.toml").read_text().replace('distance = "12 in"', 'speed = "0.5 ft/s"')
    assert_one_line_error(run("optimize", write_toml(text), "--min-time"), "target.distance")


def test_sweep_json_csv_and_plot(tmp_path):
    csv, png = tmp_path / "s.csv", tmp_path / "s.png"
    proc = run("sweep", CASE_B, "--vary", "gearbox.ratio=40:160:4", "--vary", "load.mass=50 kg:70 kg:3", "--json",
               "--csv", csv, "--plot", png)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert set(d) == {"vary", "time_to_target", "reached", "loaded_speed", "peak_current",
                      "peak_supply_current", "min_bus_voltage", "best"}
    assert d["vary"]["gearbox.ratio"] == [40, 80, 120, 160] and len(d["time_to_target"]) == 4
    assert all(len(row) == 3 for row in d["time_to_target"])
    assert d["time_to_target"][0] == [None] * 3 and d["reached"][0] == [False] * 3  # 40 stalls
    best = d["best"]
    i, j = best["index"]
    assert best["time_to_target"] == d["time_to_target"][i][j] == min(
        t for row in d["time_to_target"] for t in row if t is not None)
    lines = csv.read_text().splitlines()
    assert lines[0].startswith("gearbox.ratio [1],load.mass [kg],time_to_target [s],reached")
    assert len(lines) == 1 + 12
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert not [p for p in tmp_path.iterdir() if p.name not in ("s.csv", "s.png")]  # no temporaries left


def test_optimize_json_and_not_reached_exit_0():
    proc = run("optimize", CASE_B, "--vary", "gearbox.ratio", "--bounds", "gearbox.ratio=10:40", "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert {"optimal", "time_to_target", "baseline", "on_bound", "iterations"} <= set(d)
    assert d["reached"] is False and d["time_to_target"] is None and "cannot start" in d["reason"]


def test_optimize_bounds_take_unit_strings():
    proc = run("optimize", CASE_B, "--vary", "drive.radius", "--bounds", "drive.radius=0.5in:2in", "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["bounds"]["drive.radius"] == pytest.approx([0.0127, 0.0508], rel=1e-12)
    assert 0.0127 <= d["optimal"]["drive.radius"] <= 0.0508


def test_min_time_json_and_plot(tmp_path):
    png = tmp_path / "m.png"
    proc = run("optimize", CASE_B, "--min-time", "--json", "--plot", png)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["min_time"] > d["time_to_target_full_duty"] > 0  # rest to rest takes longer than passing it
    assert set(d["trajectory"]) == {"time", "duty_cycle", "position", "speed", "motor_current",
                                    "supply_current", "bus_voltage"}
    assert png.read_bytes()[:8] == PNG_SIGNATURE


def test_sensitivity_json():
    proc = run("sensitivity", KRAKEN, "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert {"time_to_target", "d_time_to_target", "relative", "d_loaded_speed"} <= set(d)
    assert set(d["d_time_to_target"]) >= {"gearbox.ratio", "controller.current_limit", "battery.resistance"}
    assert any("one-sided, from below" in n for n in d["notes"])


def test_sweep_shows_progress_on_a_terminal_only():
    """A sweep draws a bar on stderr when stderr is a terminal (past a second; the
    threshold is set to 0 here, so the test does not depend on the machine's speed)."""
    import os
    import pty
    import subprocess
    import sys

    from tests.conftest import ROOT

    args = [sys.executable, "-m", "everycalc.cli", "sweep", str(MODELS / "arm_neo.toml"), "--vary",
            "gearbox.ratio=40:120:60", "--json"]  # an arm: solved point by point
    master, slave = pty.openpty()
    proc = subprocess.run(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=slave, timeout=120,
                          env=os.environ | {"EVERYCALC_PROGRESS_AFTER": "0"})
    os.close(slave)
    seen = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:
            break
        if not chunk:
            break
        seen += chunk
    os.close(master)
    assert proc.returncode == 0
    assert b"sweep [" in seen and b"of 60 points" in seen
    json.loads(proc.stdout)  # stdout untouched by the bar
    piped = subprocess.run(args, cwd=ROOT, capture_output=True, timeout=120,
                           env=os.environ | {"EVERYCALC_PROGRESS_AFTER": "0"})
    assert piped.returncode == 0 and piped.stderr == b""
