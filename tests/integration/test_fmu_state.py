"""FMU states, memory over many instances, and bad values: through fmpy's own API."""
import shutil

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave

import everycalc
from everycalc.fmu.cosim import CoSimFMU

from tests.conftest import MODELS

from .fmu_helpers import exported

# fmpy's names for the same five functions in FMI 3 and FMI 2.
STATE_API = {3: ("getFMUState", "setFMUState", "freeFMUState", "serializeFMUState", "deserializeFMUState"),
             2: ("getFMUstate", "setFMUstate", "freeFMUstate", "serializeFMUstate", "deSerializeFMUstate")}
# Duty changes and uneven steps, across the current limit letting go (about 8 ms in).
SEQUENCE = [(1.0, 0.002), (0.8, 0.0035), (1.0, 0.004), (-0.3, 0.01), (0.6, 0.0125), (1.0, 0.02)]


def _run(fmu: CoSimFMU) -> list[dict]:
    out = []
    for duty, dt in SEQUENCE:
        fmu.step(duty, dt)
        out.append(fmu.outputs())
    return out


@pytest.mark.parametrize("version", [3, 2])
def test_restoring_a_saved_state_repeats_the_continuation_bit_for_bit(version):
    get, set_, free, serialize, deserialize = STATE_API[version]
    path = exported("elevator_kraken", version)
    with CoSimFMU(path) as a:
        for duty, dt in SEQUENCE[:3]:
            a.step(duty, dt)
        saved_time, state = a.time, getattr(a.fmu, get)()
        blob = getattr(a.fmu, serialize)(state)
        first = _run(a)
        getattr(a.fmu, set_)(state)
        a.time = saved_time
        again = _run(a)
        getattr(a.fmu, free)(state)
    assert again == first  # exactly: every float equal
    with CoSimFMU(path, {"battery.resistance": 0.05}) as b:  # another instance, another parameter
        restored = getattr(b.fmu, deserialize)(blob)
        getattr(b.fmu, set_)(restored)
        b.time = saved_time
        elsewhere = _run(b)
        getattr(b.fmu, free)(restored)
    assert elsewhere == first
    assert first[-1]["position"] != first[0]["position"]


def _rss_kib() -> int:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))


def test_ten_thousand_instantiate_free_cycles_leave_memory_flat():
    """fmpy's freeInstance also unloads the library, so the cycles call
    fmi3FreeInstance directly on one loaded library.  Each cycle also saves,
    serializes and frees an FMU state.  A leaked instance alone (~400 bytes with
    its name) would add about 4 MB over the cycles."""
    path = exported("elevator_kraken", 3)
    md, folder = read_model_description(str(path)), extract(str(path))
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="cycle")
    try:
        def cycle():
            fmu.instantiate()
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            fmu.doStep(0.0, 1e-3)
            state = fmu.getFMUState()
            fmu.serializeFMUState(state)
            fmu.freeFMUState(state)
            fmu.terminate()
            fmu.fmi3FreeInstance(fmu.component)

        for _ in range(500):  # Python's and the allocator's own pools settle first
            cycle()
        before = _rss_kib()
        for _ in range(10_000):
            cycle()
        growth = _rss_kib() - before
    finally:
        fmu.freeLibrary()
        shutil.rmtree(folder, ignore_errors=True)
    assert growth < 512, f"RSS grew by {growth} KiB over 10,000 cycles"


def python_says(mech, overrides) -> str:
    """The Python side's sentence for a bad parameter value (Dae.parameters)."""
    with pytest.raises(everycalc.EveryCalcError) as e:
        mech.dae.parameters(**overrides)
    return str(e.value)


@pytest.mark.parametrize("version", [3, 2])
def test_bad_values_get_an_error_status_and_a_message_not_a_crash(version):
    mech = everycalc.load(MODELS / "case_b_elevator.toml")
    fmu = CoSimFMU(exported("case_b_elevator", version), initialize=False)
    set_real = fmu.fmu.setFloat64 if version == 3 else fmu.fmu.setReal
    try:
        with pytest.raises(FMICallException) as e:
            set_real([fmu.vr["load.mass"]], [-1.0])
        assert e.value.status == 3  # fmi3Error / fmi2Error
        assert fmu.messages[-1] == python_says(mech, {"load.mass": -1.0}) == "load.mass must be in [0.0001, 100000] kg, got -1."
        set_real([fmu.vr["load.mass"]], [70.0])  # the instance goes on: a good value is taken
        fmu.initialize()
        with pytest.raises(FMICallException) as e:
            set_real([fmu.vr["duty_cycle"]], [3.0])
        assert e.value.status == 3
        assert fmu.messages[-1] == python_says(mech, {"controller.duty": 3.0}).replace("controller.duty", "duty_cycle")
        with pytest.raises(FMICallException):
            set_real([fmu.vr["battery.resistance"]], [0.1])  # fixed: not after initialization
        assert fmu.messages[-1] == "battery.resistance can be set only before initialization ends."
        with pytest.raises(FMICallException):
            set_real([fmu.vr["bus_voltage"]], [12.0])
        assert fmu.messages[-1] == "bus_voltage is computed by the FMU and cannot be set."
        fmu.fmu.doStep(0.0, 0.01)  # and it still runs
    finally:
        fmu.close()
