"""The ``everycalc`` command line, run as a real process.

Each process costs about 0.4 s, so assertions are grouped: one run per input.
"""
import json
import re

import pytest

from tests.cli_process import run_cli
from tests.conftest import FOOT, INCH, LBF, MODELS, ROOT

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

BASE = """\
name = "cli test"
kind = "linear"
[motor]
name = "BAG"
[gearbox]
ratio = 100
efficiency = 0.8
[drive]
diameter = "2 in"
[load]
mass = "154 lb"
force = "154 lbf"
[target]
distance = "12 in"
"""


def run(*args):
    """``python -m everycalc.cli ARGS`` in ROOT as a real process, forked from a zygote that
    imported the command once (tests/cli_process.py): the same stdout, stderr and exit code."""
    return run_cli(args, cwd=ROOT, timeout=60)


def assert_one_line_error(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].strip(), proc.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    assert proc.stdout == ""
    return lines[0]


def edit(old, new, text=BASE):
    assert old in text
    return text.replace(old, new, 1)


# --- bad input: one line, exit 2 ------------------------------------------------------------

BAD_INPUTS = {
    "unknown key": (edit('mass = "154 lb"', 'mas = "154 lb"'), ["load.mas", "'mass'"]),
    "unknown section": (edit("[load]", "[lod]"), ["[lod]", "'load'"]),
    "unknown motor typo": (edit('"BAG"', '"NEO55O"'), ["motor.name", "NEO55O", "'NEO 550'"]),
    "unknown motor case": (edit('"BAG"', '"neo 550"'), ["motor.name", "'NEO 550'"]),
    "wrong dimension": (edit('mass = "154 lb"', 'mass = "3 m"'), ["load.mass", "3 m", "mass"]),
    "wrong dimension via pint": (edit('"2 in"', '"3 kilonewton"'), ["drive.diameter", "length"]),
    "zero mass": (edit('"154 lb"', '"0 kg"'), ["load.mass"]),
    "negative mass": (edit('"154 lb"', "-5"), ["load.mass"]),
    "zero ratio": (edit("ratio = 100", "ratio = 0"), ["gearbox.ratio"]),
    "negative ratio": (edit("ratio = 100", "ratio = -3"), ["gearbox.ratio"]),
    "zero diameter": (edit('"2 in"', '"0 in"'), ["drive.diameter"]),
    "negative diameter": (edit('"2 in"', '"-2 in"'), ["drive.diameter"]),
    "efficiency above 1": (edit("efficiency = 0.8", "efficiency = 1.5"), ["gearbox.efficiency", "1.5"]),
    "efficiency zero": (edit("efficiency = 0.8", "efficiency = 0"), ["gearbox.efficiency"]),
    # issue 17's bad values the other tests check in code (test_supply_and_smart_limits.py): here as a user meets them
    "smart limit rpm above the free speed": (BASE + '[controller]\nsmart_stall_limit = "40 A"\nsmart_limit_rpm = "20000 rpm"\n',
                                             ["smart_limit_rpm = 20000 rpm is above the motor's"]),
    "missing target": (BASE.split("[target]")[0], ["[target]"]),
    "two targets": (BASE + 'speed = "1 ft/s"\n', ["[target]", "distance", "speed"]),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_one_line_exit_2(write_toml, case):
    text, needles = BAD_INPUTS[case]
    assert_one_line_error(run("solve", write_toml(text)), *needles)


CASE_A = (MODELS / "case_a_drivetrain.toml").read_text()
CASE_B = (MODELS / "case_b_elevator.toml").read_text()

# The issue's examples (issue 9), as a new user meets them: one line, exit code 2, quickly
# (the process's timeout is the bound: several of these hung or took seconds before).
ISSUE_EXAMPLES = {
    "not UTF-8": (b"\xca\xfe", ["bin.toml", "not UTF-8"]),
    "nested 500 deep": ("x = " + "[" * 500 + "]" * 500 + "\n", ["nested 500 deep"]),
    "key with a newline": ('kind = "linear"\n[load]\n"ma\\nss" = 3\n', ["'load.ma\\nss'"]),
    "section with a newline": ('kind = "linear"\n["lo\\nad"]\nmass = 3\n', ["['lo\\nad']"]),
    "power tower": (edit('"2 in"', '"9**9**9 m"'), ["drive.diameter", "9**9**9 m"]),
    "huge power": (edit('"2 in"', '"10**400 m"'), ["drive.diameter", "10**400 m"]),
    "20,000 spaces": (edit('name = "BAG"', 'name = "BAG"\ncount = "1 a' + " " * 20000 + 'b"'),
                      ["motor.count", "20004 characters"]),
    "overflowing stages": (edit("ratio = 100", "stages = [[1, 1e300], [1, 1e300]]"), ["gearbox.stages", "(0, 1e+06]"]),
    "stall current 1e300": (edit('name = "BAG"', 'name = "BAG"\nstall_current = "1e+300 A"'),
                            ["motor.stall_current", "[0.01, 100000] A"]),
    # Written bare, as the issue did: now refused for the missing unit (issue 14) before any range.
    "battery resistance 1e300": (BASE + "[battery]\nresistance = 1e300\n",
                                 ["battery.resistance = 1e+300 has no unit", '"1e+300 ohm"']),
    "battery resistance 1e300 ohm": (BASE + '[battery]\nresistance = "1e300 ohm"\n',
                                     ["battery.resistance", "[0, 1000] ohm"]),
    "friction coefficient 1e12": (CASE_A.replace("friction_coefficient = 1.1", "friction_coefficient = 1e12"),
                                  ["traction.friction_coefficient", "[0.001, 10]"]),
    "a rate without its angle": (edit('name = "BAG"', 'name = "BAG"\nfree_speed = "1380 1/s"'),
                                 ["motor.free_speed", "rpm, rps or Hz"]),
    "NaN mass": (edit('"154 lb"', "nan"), ["load.mass", "not a finite number"]),
    "huge integer force": (edit('force = "154 lbf"', "force = 1" + "0" * 30),
                           ['load.force = 1e+30 has no unit: write "1e+30 lbf" or "1e+30 N".']),
    "huge force in N": (edit('force = "154 lbf"', 'force = "1' + "0" * 30 + ' N"'), ["load.force", "[-1e+06, 1e+06] N"]),
    "unit that is no unit": (edit('"154 lb"', '"154 lbs of bricks"'), ["load.mass", "'of' is not a unit"]),
}


@pytest.mark.parametrize("case", list(ISSUE_EXAMPLES))
def test_issue_examples_one_line_exit_2(tmp_path, case):
    text, needles = ISSUE_EXAMPLES[case]
    path = tmp_path / "bin.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "never.png"
    line = assert_one_line_error(run("solve", path, "--plot", out), *needles)
    assert len(line) < 400
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bin.toml"]   # nothing written


def test_huge_file_and_folder_are_one_line(tmp_path):
    huge = tmp_path / "huge.toml"
    with open(huge, "wb") as f:
        f.truncate(100 * 2**20)
    assert_one_line_error(run("solve", huge), "larger than 100 kB")
    assert_one_line_error(run("solve", tmp_path), "is a folder")
    assert_one_line_error(run("inspect", tmp_path / "nowhere.toml"), "no such file")


def test_free_speed_in_hertz_is_turns_per_second(write_toml):
    # 219.667 Hz = 13180 rpm: Case B's free speed 1.1502 ft/s, as with "13180 rpm".
    proc = run("solve", write_toml(CASE_B.replace('name = "BAG"', 'name = "BAG"\nfree_speed = "219.667 Hz"')))
    assert proc.returncode == 0, proc.stderr
    assert _table_rows(proc.stdout)["free speed"] == ("1.1502", "ft/s")


def test_toml_syntax_error_names_the_line(write_toml):
    text = edit("ratio = 100", "ratio = = 100")
    line_no = text.splitlines().index("ratio = = 100") + 1
    line = assert_one_line_error(run("solve", write_toml(text, "broken.toml")), "broken.toml")
    assert f"line {line_no}" in line


def test_missing_file(tmp_path):
    assert_one_line_error(run("solve", tmp_path / "nowhere.toml"), "nowhere.toml")


def test_inspect_reports_bad_input_the_same_way(write_toml):
    assert_one_line_error(run("inspect", write_toml(edit("[load]", "[lod]")), "--json"), "[lod]")


def test_malformed_unit_string_is_one_line(write_toml):
    assert_one_line_error(run("solve", write_toml(edit('"154 lb"', '"154 lb)"'))), "load.mass")


def test_infinite_mass_is_one_line(write_toml):
    assert_one_line_error(run("solve", write_toml(edit('"154 lb"', "inf"))), "load.mass")


# --- --plot ---------------------------------------------------------------------------------

def test_plot_needs_png_suffix_and_creates_nothing(tmp_path):
    out = tmp_path / "out.txt"
    before = set(tmp_path.iterdir())
    assert_one_line_error(run("solve", MODELS / "case_b_elevator.toml", "--plot", out), "out.txt")
    assert not out.exists()
    assert set(tmp_path.iterdir()) == before


def test_plot_into_missing_folder_creates_nothing(tmp_path):
    out = tmp_path / "nope" / "b.png"
    assert_one_line_error(run("solve", MODELS / "case_b_elevator.toml", "--plot", out), "b.png")
    assert not (tmp_path / "nope").exists()
    assert list(tmp_path.iterdir()) == []


def test_plot_writes_png(tmp_path):
    out = tmp_path / "b.png"
    proc = run("solve", MODELS / "case_b_elevator.toml", "--plot", out)
    assert proc.returncode == 0, proc.stderr
    assert "free speed" in proc.stdout
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    assert [p.name for p in tmp_path.iterdir()] == ["b.png"]   # no temporary left behind


def test_plot_reaches_the_peaks_solved_between_samples_or_marks_them(monkeypatch):
    # The Kraken elevator's battery current peaks as its limit lets go, between two of IDAS's
    # samples (their highest is ~150 A).  The plotted traces are filled in (simulate/dense.py)
    # until they reach the table's 160 A and 9.3 V within 0.1%: nothing is marked then.  Drawn
    # from the run's samples alone, the figure marks both as dotted lines with their values.
    monkeypatch.setenv("EVERYCALC_NATIVE", "0")
    import matplotlib
    matplotlib.use("Agg")
    import everycalc
    from everycalc.report import _mark_peaks_between_samples, figure
    res = everycalc.solve(everycalc.load(MODELS / "elevator_kraken.toml"))
    tr = res.transient
    assert max(tr.traces["supply_current"]) < 0.99 * tr.peak_supply_current  # the samples miss it
    fig = figure(res)
    current_ax, bus_ax = fig.axes[2], fig.axes[3]
    drawn = {line.get_label(): line.get_ydata() for line in current_ax.get_lines()}
    assert max(drawn["supply (battery)"]) == pytest.approx(tr.peak_supply_current, rel=1e-3)
    assert min(bus_ax.get_lines()[0].get_ydata()) == pytest.approx(tr.min_bus_voltage, rel=1e-3)
    assert not [line for ax in fig.axes for line in ax.get_lines() if "between samples" in line.get_label()]
    # The marks, from the samples alone: the supply peak and the lowest bus, each with its value.
    _mark_peaks_between_samples(current_ax, bus_ax, tr, tr.traces)
    marked = {line.get_label(): line.get_ydata()[0] for ax in fig.axes for line in ax.get_lines()
              if "between samples" in line.get_label()}
    assert marked == {f"supply peak {tr.peak_supply_current:.4g} A (between samples)": tr.peak_supply_current,
                      f"lowest {tr.min_bus_voltage:.4g} V (between samples)": tr.min_bus_voltage}
    # Case B's peaks are its samples' (the stall current at rest): nothing drawn.
    assert not [line for ax in figure(everycalc.solve(everycalc.load(MODELS / "case_b_elevator.toml"))).axes
                for line in ax.get_lines() if "between samples" in line.get_label()]


# --- solve: table and JSON ------------------------------------------------------------------

def _table_rows(text):
    """label -> (number, unit) for each '  label   1.234 unit' row of the table."""
    rows = {}
    for line in text.splitlines():
        m = re.match(r"^  (\S.*?)\s{2,}([-+0-9.e]+) (\S+)$", line)
        if m:
            rows[m.group(1)] = (m.group(2), m.group(3))
        elif line.startswith("  "):
            label = re.split(r"\s{2,}", line.strip())[0]
            rows[label] = (None, line.strip()[len(label):].strip())
    return rows


def _same_printed(si_value, printed, factor=1.0):
    return f"{si_value / factor:.5g}" == printed


@pytest.fixture(scope="module")
def case_b_runs():
    path = MODELS / "case_b_elevator.toml"
    return run("solve", path), run("solve", path, "--json")


def test_case_b_table_in_file_units(case_b_runs):
    proc, _ = case_b_runs
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert proc.stdout.splitlines()[0] == "Case B: BAG elevator (linear)"
    rows = _table_rows(proc.stdout)
    for label in ("free speed", "adjusted speed (SLC 0.81)", "loaded speed", "final speed"):
        assert rows[label][1] == "ft/s", (label, rows[label])
    assert rows["stall load"][1] == "lbf"
    assert rows["current per motor, loaded"][1] == "A"
    assert rows["current per motor at traction limit"] == (None, "-")
    assert rows["time to target"][1] == "s"
    assert "Transient from rest to distance 12 in" in proc.stdout


def test_case_b_json_schema_and_agreement_with_table(case_b_runs):
    table_proc, proc = case_b_runs
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert set(d) == {"name", "kind", "units", "target", "steady_state", "transient", "notes"}
    assert d["notes"] == []
    assert set(d["steady_state"]) == {"free_speed", "free_speed_nominal", "adjusted_speed", "loaded_speed",
                                      "loaded_current", "stall_load", "stall_load_by", "traction_limited_current"}
    assert set(d["transient"]) == {"time_to_target", "reached", "reason", "final_speed",
                                   "peak_current", "peak_supply_current", "min_bus_voltage", "brownouts"}
    assert d["transient"]["brownouts"] == []  # issue 17: the intervals under 6.75 V; its bus stays at 12 V
    assert d["name"] == "Case B: BAG elevator" and d["kind"] == "linear"
    assert d["units"]["free_speed"] == "m/s" and d["units"]["stall_load"] == "N"
    assert d["target"] == {"distance": pytest.approx(12 * INCH)}
    ss, tr = d["steady_state"], d["transient"]
    assert ss["traction_limited_current"] is None
    assert tr["reached"] is True and tr["reason"] is None
    assert ss["stall_load_by"] == "motors"
    for k, v in {**ss, **tr}.items():
        if k not in ("traction_limited_current", "reached", "reason", "stall_load_by", "brownouts"):
            assert isinstance(v, float), (k, v)
    rows = _table_rows(table_proc.stdout)
    checks = [("free speed", ss["free_speed"], FOOT), ("adjusted speed (SLC 0.81)", ss["adjusted_speed"], FOOT),
              ("loaded speed", ss["loaded_speed"], FOOT), ("current per motor, loaded", ss["loaded_current"], 1),
              ("stall load", ss["stall_load"], LBF), ("time to target", tr["time_to_target"], 1),
              ("final speed", tr["final_speed"], FOOT), ("peak current per motor", tr["peak_current"], 1),
              ("peak supply current (battery)", tr["peak_supply_current"], 1),
              ("minimum bus voltage", tr["min_bus_voltage"], 1)]
    for label, si, factor in checks:
        assert _same_printed(si, rows[label][0], factor), (label, si / factor, rows[label])
    assert rows["free speed"][0] == "1.1502"


def test_case_a_json_has_traction_limited_current():
    proc = run("solve", MODELS / "case_a_drivetrain.toml", "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert d["steady_state"]["traction_limited_current"] == pytest.approx(83.75, abs=0.01)
    assert d["target"] == {"distance": pytest.approx(20 * FOOT)}
    assert all(v is not None for k, v in d["steady_state"].items())


def test_table_keeps_inch_spelling(write_toml):
    text = (MODELS / "case_b_elevator.toml").read_text()
    text = text.replace('"12 in"', '"12 inch"').replace('"2 in"', '"2 inch"')
    proc = run("solve", write_toml(text))
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"Transient from rest to distance 12 in(ch)?$", proc.stdout, re.M), proc.stdout


# --- inspect --------------------------------------------------------------------------------

def test_inspect_json_case_b():
    proc = run("inspect", MODELS / "case_b_elevator.toml", "--json")
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    assert set(d) >= {"states", "algebraic", "parameters", "equations", "observed"}
    assert [s["name"] for s in d["states"]] == ["load.s", "load.v"]
    assert [s["unit"] for s in d["states"]] == ["m", "m/s"]
    assert len(d["algebraic"]) == 1
    p = d["parameters"]
    assert p["gearbox.ratio"] == 100
    assert p["gearbox.efficiency"] == pytest.approx(0.8)
    assert p["drive.radius"] == pytest.approx(INCH)
    assert p["resist.force"] == pytest.approx(154 * LBF)
    assert any(e.startswith("der(load.v) =") for e in d["equations"])
    assert isinstance(d["observed"], dict) and d["observed"]


def test_inspect_text_case_b():
    proc = run("inspect", MODELS / "case_b_elevator.toml")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert out.startswith("Case B: BAG elevator: 2 states, 1 algebraic")
    assert "der(load.v)" in out and "der(load.s)" in out
    assert "gearbox.ratio = 100" in out


# --- motors and help ------------------------------------------------------------------------

PROMISED_MOTORS = ["CIM", "MiniCIM", "BAG", "775pro", "NEO", "NEO 550", "NEO Vortex", "Falcon 500",
                   "Falcon 500 FOC", "Kraken X60", "Kraken X60 FOC", "Kraken X44", "Kraken X44 FOC",
                   "Minion"]


def test_motors_lists_library_with_sources():
    proc = run("motors")
    assert proc.returncode == 0, proc.stderr
    head, _, sources = proc.stdout.partition("\nsources:\n")
    assert sources
    listed = {}
    for line in sources.splitlines():
        if line.strip():
            name, _, src = line.strip().partition(": ")
            listed[name] = src
    table_names = [line[:16].strip() for line in head.splitlines()[1:] if line.strip()]
    for name in PROMISED_MOTORS:
        assert name in table_names, name
        assert listed.get(name, "").strip(), name
    bag = next(line for line in head.splitlines() if line.startswith("BAG "))
    assert "13180 rpm" in bag and "0.43 N*m" in bag and "53 A" in bag and "1.8 A" in bag


def test_help():
    proc = run("--help")
    assert proc.returncode == 0
    for word in ("solve", "inspect", "motors"):
        assert word in proc.stdout
