import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"

# Conversion constants written out here, independent of everycalc.units.
INCH, FOOT, POUND = 0.0254, 0.3048, 0.45359237
LBF = POUND * 9.80665
RPM = 2 * math.pi / 60


@pytest.fixture
def write_toml(tmp_path):
    """Write a mechanism file from text and return its path."""
    def write(text: str, name: str = "mech.toml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path
    return write


@pytest.fixture(params=["compiled", "idas"])
def both_paths(request, monkeypatch):
    """Run the test twice: through the compiled loop (studies/native.py, the default for
    ordinary runs) and through IDAS alone (EVERYCALC_NATIVE=0), each against the same
    closed forms and references."""
    monkeypatch.setenv("EVERYCALC_NATIVE", "1" if request.param == "compiled" else "0")
    return request.param
