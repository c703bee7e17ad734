"""Figures that say what they are (issue 14, item 4, and the battery-resistance note).

Every expected figure is a hand computation from the motors' library figures
(WPILib's DCMotor: NEO 5676 rpm, 2.6 N*m, 105 A, 1.8 A; Falcon 500 6380 rpm,
4.69 N*m, 257 A, 1.5 A), written out here, never the code's own output.  The motor
model at rest (w = 0) gives tau = T_s V/V_n and i = (I_s - I_f) tau/T_s + I_f V/V_n,
so i = I_s tau/T_s: a motor held at current I gives tau = T_s I / I_s.
"""
import json
import math
import re
import tomllib

import pytest

import everycalc
from everycalc.report import table, to_json
from everycalc.studies.sensitivity import sensitivities
from tests.cli_process import run_cli
from tests.conftest import INCH, ISSUE_ARM, LBF, MODELS, POUND, ROOT, RPM

# One worker runs the module (pyproject: --dist loadgroup): its module-scoped fixtures
# (arm solve and Case B sensitivities) are computed once, not once a worker.
pytestmark = pytest.mark.xdist_group("figures")

G = 9.80665
NEO = dict(free_speed=5676 * RPM, stall_torque=2.6, stall_current=105.0, free_current=1.8)
FALCON = dict(free_speed=6380 * RPM, stall_torque=4.69, stall_current=257.0, free_current=1.5)

ARM = ISSUE_ARM  # tests/conftest.py

# The issue's tank drive: 4 Falcons, 8.45:1, 6 in wheels, 125 lb, mu 1.1; {extra} adds a section.
TANK = """name = "tank"
kind = "linear"
[motor]
name = "Falcon 500"
count = 4
[gearbox]
ratio = 8.45
[drive]
diameter = "6 in"
[load]
mass = "125 lb"
[traction]
friction_coefficient = {mu}
[target]
distance = "10 ft"
{extra}"""
LIMIT_60 = '[controller]\nstator_current_limit = "60 A"\n'
RATIO, RADIUS, WEIGHT = 8.45, 3 * INCH, 125 * POUND * G


def tank(write_toml, mu=1.1, extra=""):
    return everycalc.solve(everycalc.load(write_toml(TANK.format(mu=mu, extra=extra), "tank.toml")))


@pytest.fixture(scope="module")
def arm(tmp_path_factory):
    path = tmp_path_factory.mktemp("arm") / "arm.toml"
    path.write_text(ARM)
    return path, everycalc.solve(everycalc.load(path))


def rows(text):
    """label -> value text, for each '  label   value' row of a table."""
    out = {}
    for line in text.splitlines():
        if line.startswith("  ") and not line.startswith("  note:"):
            label, _, value = line.strip().partition("  ")
            out[label] = value.strip()
    return out


def test_the_library_figures_written_here_are_the_librarys():
    with open(ROOT / "everycalc" / "motors.toml", "rb") as f:
        lib = tomllib.load(f)["motors"]
    for name, figures in (("NEO", NEO), ("Falcon 500", FALCON)):
        assert float(lib[name]["free_speed"].split()[0]) * RPM == pytest.approx(figures["free_speed"], rel=1e-15)
        for key in ("stall_torque", "stall_current", "free_current"):
            assert float(lib[name][key].split()[0]) == figures[key]


# -- free speed at the battery's EMF -------------------------------------------------------------
def test_arm_free_speed_is_at_the_battery_and_above_the_loaded_speed(arm):
    _, res = arm
    ss = res.steady_state
    nominal = NEO["free_speed"] / 60                  # 9.9065 rad/s at the NEO's 12 V
    assert ss.free_speed_nominal == pytest.approx(nominal, rel=1e-12)
    assert ss.free_speed == pytest.approx(nominal * 12.5 / 12, rel=1e-12)   # 10.319 rad/s
    assert ss.free_speed >= ss.loaded_speed           # 10.273 rad/s: below, as a loaded speed is


def test_arm_json_free_speed_and_nominal(arm):
    path, _ = arm
    proc = run_cli(["solve", path, "--json"], cwd=ROOT, timeout=None)   # a real process (tests/cli_process.py)
    assert proc.returncode == 0, proc.stderr
    ss = json.loads(proc.stdout)["steady_state"]
    assert ss["free_speed_nominal"] == pytest.approx(NEO["free_speed"] / 60, rel=1e-12)
    assert ss["free_speed"] == pytest.approx(ss["free_speed_nominal"] * 12.5 / 12, rel=1e-14)
    assert ss["free_speed"] >= ss["loaded_speed"]


def test_table_gives_both_free_speeds_with_their_voltages(arm):
    _, res = arm
    text = table(res)
    r = rows(text)
    assert "Steady state (battery 12.5 V)" in text.splitlines()
    assert r["free speed"] == f"{NEO['free_speed'] / 60 * 12.5 / 12:.5g} rad/s" == "10.319 rad/s"
    assert r["free speed at the motor's 12 V"] == "9.9065 rad/s"


def test_at_the_nominal_voltage_one_free_speed():
    res = everycalc.solve(everycalc.load(MODELS / "case_b_elevator.toml"))
    assert res.steady_state.free_speed == res.steady_state.free_speed_nominal
    assert not any(k.startswith("free speed at") for k in rows(table(res)))


# -- what caps the stall load ---------------------------------------------------------------------
def test_arm_stall_load_is_capped_by_the_current_limit(arm):
    _, res = arm
    limited = 2 * NEO["stall_torque"] * 40 / NEO["stall_current"] * 60          # 118.857 N*m
    # Without the limit each motor would draw, through the battery: V = E / (1 + 2 R I_s/V_n).
    bus = 12.5 / (1 + 2 * 0.015 * NEO["stall_current"] / 12)
    unlimited = 2 * NEO["stall_torque"] * bus / 12 * 60                          # 257 N*m
    assert limited < unlimited
    assert res.steady_state.stall_load == pytest.approx(limited, rel=1e-9)
    assert res.steady_state.stall_load_by == "current_limit"
    assert rows(table(res))["stall load capped by"] == "the current limit"


def test_tank_stall_load_is_capped_by_traction(write_toml):
    res = tank(write_toml)
    motors = 4 * FALCON["stall_torque"] * RATIO / RADIUS                         # 467.7 lbf
    cap = 1.1 * WEIGHT                                                           # 137.5 lbf
    assert cap < motors and motors / LBF == pytest.approx(467.68, abs=0.005)
    ss = res.steady_state
    assert ss.stall_load == pytest.approx(cap, rel=1e-9) and cap / LBF == pytest.approx(137.5, rel=1e-12)
    assert ss.stall_load_by == "traction"
    # At the cap the motors turn (the wheels slip) at full voltage: i = (I_s - I_f) tau/T_s + I_f.
    tau = cap * RADIUS / (4 * RATIO)
    current = (FALCON["stall_current"] - FALCON["free_current"]) * tau / FALCON["stall_torque"] + FALCON["free_current"]
    assert ss.traction_limited_current == pytest.approx(current, rel=1e-9)
    assert rows(table(res))["stall load capped by"] == "traction"
    assert not any("traction never limits" in n for n in ss.notes)


def test_limited_tank_stall_load_is_capped_by_the_limit_and_says_so(write_toml):
    res = tank(write_toml, extra=LIMIT_60)
    limited = 4 * FALCON["stall_torque"] * 60 / FALCON["stall_current"] * RATIO / RADIUS   # 109.2 lbf
    assert limited < 1.1 * WEIGHT
    ss = res.steady_state
    assert ss.stall_load == pytest.approx(limited, rel=1e-9)
    assert ss.stall_load_by == "current_limit" and ss.traction_limited_current is None
    text = table(res)
    assert "the drive stalls before the wheels slip" not in text
    assert "stall before the wheels slip" not in text
    assert "note: traction never limits: the current limit keeps the drive under the traction limit" in text


def test_grippy_tank_stall_load_is_the_motors(write_toml):
    res = tank(write_toml, mu=5)
    motors = 4 * FALCON["stall_torque"] * RATIO / RADIUS
    assert motors < 5 * WEIGHT
    ss = res.steady_state
    assert ss.stall_load == pytest.approx(motors, rel=1e-9)
    assert ss.stall_load_by == "motors"
    assert "traction never limits: the motors stall before the wheels slip" in ss.notes
    assert to_json(res)["steady_state"]["stall_load_by"] == "motors"


# -- SLC for a linear drive only; an arm's angles --------------------------------------------------
def test_adjusted_speed_only_for_a_linear_drive(arm, write_toml):
    _, res = arm
    assert res.steady_state.adjusted_speed is None
    assert to_json(res)["steady_state"]["adjusted_speed"] is None
    assert not any(k.startswith("adjusted speed") for k in rows(table(res)))
    lin = tank(write_toml)
    assert lin.steady_state.adjusted_speed == pytest.approx(0.81 * FALCON["free_speed"] / RATIO * RADIUS, rel=1e-12)
    assert "adjusted speed (SLC 0.81)" in rows(table(lin))


def test_arm_table_and_json_give_the_arms_angles(arm):
    _, res = arm
    r = rows(table(res))
    assert r["arm angle at start"] == "-90 deg"
    assert r["arm angle at target"] == "0 deg (travel 90 deg)"
    assert "Transient from rest to angle 90 deg of travel" in table(res)
    d = to_json(res)
    assert d["target"] == {"angle": pytest.approx(math.pi / 2, rel=1e-15)}
    assert d["arm"]["angle_at_start"] == pytest.approx(-math.pi / 2, rel=1e-15)
    assert d["arm"]["angle_at_target"] == pytest.approx(0.0, abs=1e-15)
    assert d["units"]["arm"] == "rad"


def test_no_arm_no_angles():
    res = everycalc.solve(everycalc.load(MODELS / "case_b_elevator.toml"))
    assert "arm" not in to_json(res)
    assert not any(k.startswith("arm angle") for k in rows(table(res)))


# -- the note for a battery with no resistance -----------------------------------------------------
def test_high_current_with_no_battery_resistance_gets_a_note(write_toml):
    res = tank(write_toml)
    # Traction-limited from rest: 4 motors at the traction-limited current, on a flat 12 V.
    assert res.transient.peak_supply_current > 300
    text_notes = [line for line in table(res).splitlines() if line.startswith("  note:")]
    said = [n for n in to_json(res)["notes"] if "no battery resistance" in n]
    assert len(said) == 1 and "0.02 ohm" in said[0] and "WPILib's BatterySim" in said[0]
    assert f"{res.transient.peak_supply_current:.4g} A" in said[0]
    assert f"  note: {said[0]}" in text_notes


def test_no_note_with_a_resistance_or_a_small_current(write_toml):
    mech = everycalc.load(write_toml(TANK.format(mu=1.1, extra='[battery]\nresistance = "0.015 ohm"\n')))
    sagging = everycalc.solve(mech)
    assert sagging.transient.peak_supply_current > 100    # the current is high: the resistance alone keeps the note out
    assert not any("no battery resistance" in n for n in to_json(sagging)["notes"])
    # The same tank with the resistance given as an override: the note reads the run's parameters.
    plain = everycalc.load(write_toml(TANK.format(mu=1.1, extra=""), "plain.toml"))
    with_r = everycalc.solve(plain, **{"battery.resistance": 0.02})
    assert with_r.transient.peak_supply_current > 100
    assert not any("no battery resistance" in n for n in to_json(with_r)["notes"])
    # Case B's BAG stalls at 53 A: under 100 A, no note.
    case_b = everycalc.solve(everycalc.load(MODELS / "case_b_elevator.toml"))
    assert case_b.transient.peak_supply_current < 100 and to_json(case_b)["notes"] == []


# -- sensitivity: units, -0, the mechanism's parameters --------------------------------------------
def _sensitivity_rows(mech, s):
    from everycalc.report_studies import sensitivity_table
    out = {}
    for line in sensitivity_table(mech, s).splitlines()[4:]:
        if line.startswith("  note:"):
            continue
        m = re.match(r"^  (\S+)\s+(.+?)\s{2,}(\S+) (\S+)\s+(\S+)\s+(\S+)$", line)
        assert m, line
        out[m.group(1)] = m.groups()[1:]
    return out


@pytest.fixture(scope="module")
def case_b_sensitivities():
    mech = everycalc.load(MODELS / "case_b_elevator.toml")
    return mech, sensitivities(mech)


def test_sensitivity_derivatives_are_per_the_unit_shown(case_b_sensitivities):
    """Case B's file writes diameter = "2 in" and force = "154 lbf": the rows are those keys,
    with dT/d(diameter) in s/in and dT/dF in s/lbf, against central differences of tight
    solves over the key's own value (an override by the file's key) times the unit's size."""
    mech, s = case_b_sensitivities
    r = _sensitivity_rows(mech, s)
    tight = everycalc.Simulator(mech, rtol=1e-12)
    for key, value, unit, size in (("drive.diameter", 2 * INCH, "s/in", INCH), ("load.force", 154 * LBF, "s/lbf", LBF),
                                   ("load.mass", 154 * 0.45359237, "s/kg", 1)):
        h = 1e-4 * value
        up, down = (mech.dae.parameters(**{key: value + d}) for d in (h, -h))
        fd = (tight.run(up).time_to_target - tight.run(down).time_to_target) / (2 * h)
        shown, shown_unit = r[key][1], r[key][2]
        assert shown_unit == unit
        assert float(shown) == pytest.approx(fd * size, rel=1e-3), key
    assert r["drive.diameter"][0] == "2 in" and r["load.force"][0] == "154 lbf"
    assert "drive.radius" not in r and "resist.force" not in r  # one name for each: the file's


def test_sensitivity_prints_no_minus_zero_and_no_roundoff(case_b_sensitivities, arm):
    mech, s = case_b_sensitivities
    arm_path, _ = arm
    arm_mech = everycalc.load(arm_path)
    for m, sens in ((mech, s), (arm_mech, sensitivities(arm_mech))):
        for fields in _sensitivity_rows(m, sens).values():
            for text in (fields[1], fields[3], fields[4]):
                assert text != "-0" and not text.startswith("-0 ") and "e-3" not in text, (m.name, fields)
        for d in sens.as_dict().values():
            for v in (d or {}).values() if isinstance(d, dict) else []:
                assert not (v == 0 and math.copysign(1, v) < 0)
    # With no battery resistance the motors' stall current cannot matter: exactly 0, shown as 0.
    assert _sensitivity_rows(mech, s)["motor.stall_current"][1:] == ("0", "s/A", "0", "0")
    # At -90 deg the arm's weight has no lever arm: its loaded speed does not depend on the mass.
    arm_rows = _sensitivity_rows(arm_mech, sensitivities(arm_mech))
    assert arm_rows["arm.mass"][4] == "0" and arm_rows["arm.cg_distance"][4] == "0"


def test_sensitivity_lists_only_the_mechanisms_parameters(case_b_sensitivities):
    # Case A gives no force, no battery resistance and no gravity: none of them is listed.
    mech = everycalc.load(MODELS / "case_a_drivetrain.toml")
    s = sensitivities(mech)
    listed = set(_sensitivity_rows(mech, s))
    assert not listed & {"resist.force", "load.force", "battery.resistance", "load.gravity"}
    by_file = mech.file_names()  # the rows carry the file's names: diameter for the radius
    assert {by_file.get(n, (n,))[0] for n in s.as_dict()["d_time_to_target"]} == listed
    assert {"motor.count", "traction.friction_coefficient", "drive.diameter", "load.mass"} <= listed
    # Case B gives a force: listed.  The Kraken elevator gives gravity and a resistance: listed.
    mech_b, s_b = case_b_sensitivities
    assert "load.force" in _sensitivity_rows(mech_b, s_b)
    kraken = everycalc.load(MODELS / "elevator_kraken.toml")
    assert {"load.gravity", "battery.resistance"} <= set(sensitivities(kraken).as_dict()["d_time_to_target"])


def test_sensitivity_lists_what_the_file_gave_even_at_zero_and_no_count_it_did_not(write_toml):
    # A review's case: a flywheel whose file writes resistance = "0 ohm" hid dT/dR = 9.8 s/ohm
    # (worth 0.2 s at a real 0.02 ohm), and a file with no count listed motor.count.
    path = write_toml('name = "flywheel"\nkind = "rotary"\n[motor]\nname = "Kraken X60"\n[gearbox]\nratio = 1\n'
                      '[battery]\nresistance = "0 ohm"\n[load]\ninertia = "0.002 kg*m^2"\n[target]\nspeed = "5000 rpm"\n')
    mech = everycalc.load(path)
    s = sensitivities(mech)
    rows = _sensitivity_rows(mech, s)
    assert "battery.resistance" in rows and "battery.resistance" in s.as_dict()["d_time_to_target"]
    assert "motor.count" not in rows
    # The derivative shown against central differences of solves at +-1 mohm (one side is out of
    # range at 0: the forward difference, which the linear sag makes exact to the step's order).
    tight = everycalc.Simulator(mech, rtol=1e-12)
    h = 1e-4
    fd = (tight.run(mech.dae.parameters(**{"battery.resistance": h})).time_to_target
          - tight.run(mech.dae.parameters()).time_to_target) / h
    assert float(rows["battery.resistance"][1]) == pytest.approx(fd, rel=1e-2)
