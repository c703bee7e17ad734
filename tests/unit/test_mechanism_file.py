"""Reading a mechanism file: the bytes are checked before the TOML parser sees them, and
every problem is one EveryCalcError line naming the file or the key."""
import pytest

import everycalc
from everycalc.errors import EveryCalcError
from everycalc.mechanism import Mechanism
from everycalc.toml_file import MAX_FILE_BYTES, read_toml
from tests.conftest import MODELS

CASE_B = (MODELS / "case_b_elevator.toml").read_text()


def one_line_error(call, *needles) -> str:
    with pytest.raises(EveryCalcError) as e:
        call()
    msg = str(e.value)
    assert len(msg.splitlines()) == 1 and len(msg) < 400, msg
    for n in needles:
        assert n in msg, (n, msg)
    return msg


def write(tmp_path, data, name="mech.toml"):
    path = tmp_path / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def test_binary_file(tmp_path):
    one_line_error(lambda: everycalc.load(write(tmp_path, b"\xca\xfe")), "not UTF-8", "0xca", "offset 0")


def test_latin1_file_names_the_byte(tmp_path):
    path = write(tmp_path, CASE_B.replace("Case B", "Cas\xe9 B").encode("latin-1"))
    one_line_error(lambda: everycalc.load(path), "not UTF-8", "0xe9")


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    mech = everycalc.load(write(tmp_path, b"\xef\xbb\xbf" + CASE_B.encode()))
    assert mech.name == "Case B: BAG elevator"


def test_nul_byte_is_a_syntax_error(tmp_path):
    one_line_error(lambda: everycalc.load(write(tmp_path, CASE_B + "\x00\n")), "TOML syntax error")


@pytest.mark.parametrize("depth", [9, 500, 40000])
def test_deep_nesting_is_refused_before_parsing(tmp_path, depth):
    path = write(tmp_path, "x = " + "[" * depth + "]" * depth + "\n")
    one_line_error(lambda: everycalc.load(path), f"nested {depth} deep", "line 1")


def test_brackets_in_strings_and_comments_do_not_count(tmp_path):
    text = CASE_B.replace('name = "Case B: BAG elevator"',
                          'name = "[[[[[[[[[[ \\" [[[[[[[["  # [[[[[[[[[[\n'
                          "x = '''\n[[[[[[[[[[[[\n'''")
    # Parsed (no nesting error); the unknown key x is the first problem found.
    one_line_error(lambda: everycalc.load(write(tmp_path, text)), "unknown key 'x'")


def test_a_huge_file_is_refused_after_reading_its_first_100_kB(tmp_path):
    path = tmp_path / "huge.toml"
    with open(path, "wb") as f:
        f.truncate(100 * 2**20)   # 100 MiB, sparse
    one_line_error(lambda: everycalc.load(path), "larger than 100 kB")
    path.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    one_line_error(lambda: everycalc.load(path), "larger than 100 kB")


def test_missing_file_folder_and_odd_paths(tmp_path):
    one_line_error(lambda: everycalc.load(tmp_path / "nowhere.toml"), "nowhere.toml", "no such file")
    one_line_error(lambda: everycalc.load(tmp_path), "is a folder")
    one_line_error(lambda: everycalc.load(tmp_path / "a\nb.toml"), "'", "\\n", "no such file")
    one_line_error(lambda: everycalc.load(str(tmp_path / "a\x00b.toml")), "cannot be read")
    one_line_error(lambda: everycalc.load(tmp_path / ("x" * 300 + ".toml")), "cannot be read")
    one_line_error(lambda: everycalc.load(3), "give the path of a mechanism .toml file")


@pytest.mark.parametrize("text, needles", [
    ('kind = "linear"\n[load]\n"ma\\nss" = 3\n', ["unknown key 'load.ma\\nss'"]),
    ('kind = "linear"\n["lo\\nad"]\nmass = 3\n', ["unknown section ['lo\\nad']"]),
    ('kind = "linear"\n"\\u2028" = 3\n', ["unknown key '\\u2028'"]),
    ('kind = "linear"\n[[load]]\nmass = 3\n', ["load must be a section", "[load]"]),
    ('kind = "linear"\nload = 3\n', ["load must be a section"]),
    ('kind = "' + "x" * 20000 + '"\n', ["kind is 20000 characters long"]),
    ('name = "' + "x" * 20000 + '"\nkind = "linear"\n', ["name is 20000 characters long"]),
    ('kind = "linear"\n[motor]\nname = "' + "N" * 5000 + '"\n', ["motor.name is 5000 characters long"]),
    ('kind = "linear"\n[load]\nmass = [' + "1, " * 30000 + "]\n", ["load.mass must be a number", "..."]),
    ('kind = "linear"\n[load]\nmass = 1979-05-27\n', ["load.mass must be a number", "datetime"]),
    ('kind = "linear"\n[load]\nmass = nan\n', ["load.mass = nan is not a finite number"]),
    ('kind = "linear"\n[load]\nmass = -inf\n', ["load.mass = -inf is not a finite number"]),
    ('kind = "linear"\n[load]\nmass = 1e400\n', ["load.mass = inf is not a finite number"]),
    ('kind = "linear"\n[load]\nmass = "99999999999999999999 kg"\n', ["load.mass must be in [0.0001, 100000] kg"]),
    # A bare number on a dimensional key is never read as SI (it once was: diameter = 6 a 6 m wheel).
    ('kind = "linear"\n[load]\nmass = 99999999999999999999\n', ['load.mass = 99999999999999999999 has no unit: write "99999999999999999999 lb"']),
    ('kind = "linear"\n[drive]\ndiameter = 6\n', ['drive.diameter = 6 has no unit: write "6 in" or "6 m".']),
    ('kind = "rotary"\n[target]\nangle = "90"\n', ['target.angle = "90" has no unit: write "90 deg" or "90 rad".']),
    ('kind = "linear"\n[battery]\nvoltage = 12.5\n', ['battery.voltage = 12.5 has no unit: write "12.5 V".']),
    ('kind = "linear"\n[load]\nforce = 0\n', ['load.force = 0 has no unit: write "0 lbf" or "0 N".']),
    ('kind = "rotary"\n[load]\ninertia = 0.005\n', ['load.inertia = 0.005 has no unit: write "0.005 lb*in^2" or '
                                                    '"0.005 kg*m^2".']),
    ('kind = "rotary"\n[target]\nspeed = 100\n', ['target.speed = 100 has no unit: write "100 rpm" or "100 rad/s".']),
    ('kind = "linear"\n[load]\nmass = "3 kg"\nforce = "1e7 N"\n', ["load.force must be in [-1e+06, 1e+06] N",
                                                                  "'1e7 N' = 1e+07 N"]),
    ('kind = "linear"\n[drive]\ndiameter = "1 mm"\nradius = "1e-6 m"\n', ["drive.radius must be in [1e-05, 10] m"]),
    ('kind = "linear"\n[drive]\ndiameter = "0.0001 mm"\n', ["drive.diameter must be in [2e-05, 20] m"]),
    ('kind = "linear"\n[gearbox]\nstages = [[1, 1e300], [1, 1e300]]\n', ["gearbox.stages: a tooth count",
                                                                        "(0, 1e+06]"]),
    ('kind = "linear"\n[gearbox]\nstages = [[1, 1e5], [1, 1e5]]\n', ["gearbox.stages", "ratio of 1e+10",
                                                                    "[0.001, 1e+06]"]),
    ('kind = "linear"\n[gearbox]\nstages = [[true, 2]]\n', ["gearbox.stages must be a list"]),
    ('kind = "linear"\n[gearbox]\nstages = [[1, 2], [3]]\n', ["gearbox.stages must be a list"]),
    ('kind = "linear"\n[gearbox]\nstages = ' + "[[1, 2]," * 21 + "]\n", ["nested 22 deep"]),
    ('kind = "linear"\n[gearbox]\nstages = [' + "[1, 2], " * 21 + "]\n", ["at most 20"]),
    ('kind = "linear"\n[gearbox]\nstages = [[1, nan]]\n', ["gearbox.stages", "not a finite number"]),
    ('kind = "linear"\n[gearbox]\nstages = [[1, 10' + "0" * 400 + "]]\n", ["gearbox.stages", "not a finite"]),
    ('kind = "linear"\n[motor]\ncount = 1e300\n', ["motor.count must be a whole number in [1, 100]"]),
    ('kind = "linear"\n[motor]\nfree_speed = "219.667 1/s"\n', ["motor.free_speed", "rad/s, rpm, rps or Hz"]),
    (CASE_B.replace('name = "BAG"', 'name = "BAG"\nfree_current = "60 A"'), [
        "motor.free_current must be less than motor.stall_current, got 60 A and 53 A"]),
    ('kind = "' + "x" * 150 + '"\n', ["kind = 'xxx", "...", 'give kind = "linear"']),
])
def test_bad_values_are_one_line_naming_the_key(tmp_path, text, needles):
    one_line_error(lambda: everycalc.load(write(tmp_path, text)), *needles)


def test_from_dict_refuses_what_is_not_a_mechanism():
    one_line_error(lambda: Mechanism.from_dict([1, 2]), "a mechanism is a dict")
    deep = []
    for _ in range(5000):
        deep = [deep]
    one_line_error(lambda: Mechanism.from_dict({"kind": "linear", "load": {"mass": deep}}), "load.mass")
    one_line_error(lambda: Mechanism.from_dict({"kind": "linear", 3: 4}), "unknown key '3'")


def test_read_toml_returns_the_data(tmp_path):
    assert read_toml(write(tmp_path, 'kind = "linear"\n'))["kind"] == "linear"
