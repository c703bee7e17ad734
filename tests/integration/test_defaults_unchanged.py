"""Issue 17's "Defaults": every bundled model's figures without the new parameters are unchanged.

The references in before_issue_17/ are ``everycalc solve FILE --json`` (and the same under
EVERYCALC_NATIVE=0, ``.idas.json``) as the code printed them before issue 17's first change:
the six one-target files at 1d06c30 (the merge of the graph files, the commit before f2b78b1),
models/robot.toml at 4eecd6e (where its file first loads: the graph reader's units for gravity,
the file's only change since; before it, issue 17's commits there only added controller classes
and the brownout note).  Issue 17 adds ``transient.brownouts`` (``[]`` where the bus never fell
under 6.75 V) to every run's JSON; every other key and figure is compared.  Floats within 1e-12
relative: on this machine they are the same to the bit (compiled at the suite's -O0 here, at
-O1 there); another machine's libm may round the last bit differently."""
import contextlib
import io
import json
import math
from pathlib import Path

import pytest

from everycalc.cli import main
from tests.conftest import bundled_models

BEFORE = Path(__file__).resolve().parent / "before_issue_17"
ADDED = {"brownouts"}   # the keys issue 17 adds to a run whose file uses none of its parameters


def without_added(d):
    if isinstance(d, dict):
        return {k: without_added(v) for k, v in d.items() if k not in ADDED}
    if isinstance(d, list):
        return [without_added(v) for v in d]
    return d


def differences(got, ref, where="") -> list[str]:
    if isinstance(ref, dict) and isinstance(got, dict):
        if got.keys() != ref.keys():
            return [f"{where}: keys {sorted(got.keys() ^ ref.keys())}"]
        return [d for k in ref for d in differences(got[k], ref[k], f"{where}.{k}")]
    if isinstance(ref, list) and isinstance(got, list):
        if len(got) != len(ref):
            return [f"{where}: {len(got)} items, {len(ref)} before"]
        return [d for i, (g, r) in enumerate(zip(got, ref)) for d in differences(g, r, f"{where}[{i}]")]
    if isinstance(ref, float) and isinstance(got, float) and math.isclose(got, ref, rel_tol=1e-12, abs_tol=1e-300):
        return []
    return [] if got == ref else [f"{where}: {got!r}, {ref!r} before"]


@pytest.mark.parametrize("engine", ["compiled", "idas"])
@pytest.mark.parametrize("path", bundled_models(), ids=lambda p: p.stem)
def test_a_bundled_models_figures_are_those_before_issue_17(path, engine, monkeypatch):
    monkeypatch.setenv("EVERYCALC_NATIVE", "1" if engine == "compiled" else "0")
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["solve", str(path), "--json"]) == 0
    got = json.loads(out.getvalue())
    ref = json.loads((BEFORE / f"{path.stem}{'' if engine == 'compiled' else '.idas'}.json").read_text())
    assert differences(without_added(got), ref) == []
