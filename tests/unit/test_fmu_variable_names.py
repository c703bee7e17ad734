"""The export's check of the FMU's variable names (fmu/export.py _STRUCTURED, which stands in
for fmpy's Earley parse of each name: 3-4 ms a name) against fmpy's own grammar of structured
names: every name the export accepts, fmpy accepts; names the export refuses are illegal, or
legal but of a form EveryCalc never writes (quoted names, der(x, 2)).  And every name the
interface gives robot.toml with [brownout] (a brownout automaton, two LossyGearboxes' by their
names: "drive_gearbox.pulls"; two automata of one name are indexed, "slip[2].caught_up") is one
the export accepts: the export refused the indexed names it then gave the gearboxes."""
from types import SimpleNamespace

from fmpy.validation import _validate_variable_names

from everycalc.fmu.export import _STRUCTURED

WRITTEN = ["battery.i", "bus_voltage", "der(load.s)", "der(left_load.v)", "elevator.controller.duty",
           "brownout.recovered", "_private", "a", "Z9._9", "arm_2.motor.stall_current", "gearbox[2].pulls",
           "a[1,2].b", "der(a[1].v)"]
ILLEGAL = ["2arm.x", "a.", ".a", "a..b", "der(a", "der()", "a b", "élévateur.x", "a-b", "", "der(2a)", "a[]",
           "a[1", "a[-1]", "a[1,]"]
LEGAL_BUT_NOT_OURS = ["'a b'", "der(a.b,2)"]


def fmpy_problems(names: list[str]) -> list[str]:
    md = SimpleNamespace(variableNamingConvention="structured",
                         modelVariables=[SimpleNamespace(name=n, sourceline=i) for i, n in enumerate(names)])
    return _validate_variable_names(md)


def test_what_the_export_accepts_fmpy_accepts_and_what_it_refuses_is_illegal_or_not_ours():
    assert all(_STRUCTURED.fullmatch(n) for n in WRITTEN)
    assert fmpy_problems(WRITTEN) == []
    assert not any(_STRUCTURED.fullmatch(n) for n in ILLEGAL + LEGAL_BUT_NOT_OURS)
    assert len(fmpy_problems(ILLEGAL)) == len(ILLEGAL)
    assert fmpy_problems(LEGAL_BUT_NOT_OURS) == []


def test_every_name_of_a_mechanism_with_two_automata_of_one_name_is_accepted():
    import everycalc
    from everycalc.fmu.interface import describe
    from tests.conftest import MODELS
    data = everycalc.toml_file.read_toml(MODELS / "robot.toml") | {"brownout": {}}
    iface = describe(everycalc.Mechanism.from_dict(data))
    names = [v.name for v in iface.variables]
    assert "drive_gearbox.pulls" in names and "elevator_gearbox.pushes" in names
    assert [n for n in names if not _STRUCTURED.fullmatch(n)] == []
    assert fmpy_problems(names) == []
