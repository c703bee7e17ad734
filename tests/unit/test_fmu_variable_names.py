"""The export's check of the FMU's variable names (fmu/export.py _STRUCTURED, which stands in
for fmpy's Earley parse of each name: 3-4 ms a name) against fmpy's own grammar of structured
names: every name the export accepts, fmpy accepts; names the export refuses are illegal, or
legal but of a form EveryCalc never writes (quoted names, array indices, der(x, 2))."""
from types import SimpleNamespace

from fmpy.validation import _validate_variable_names

from everycalc.fmu.export import _STRUCTURED

WRITTEN = ["battery.i", "bus_voltage", "der(load.s)", "der(left_load.v)", "elevator.controller.duty",
           "brownout.recovered", "_private", "a", "Z9._9", "arm_2.motor.stall_current"]
ILLEGAL = ["2arm.x", "a.", ".a", "a..b", "der(a", "der()", "a b", "élévateur.x", "a-b", "", "der(2a)"]
LEGAL_BUT_NOT_OURS = ["'a b'", "a[1]", "der(a.b,2)", "a[1,2].b"]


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
