"""Mechanisms each on its own battery (issue 16's loose end 1): two separate circuits leave
each controller's bus voltage among the loop's unknowns, and the loop divides by it, so
every engine starts its continuation with each bus at its EMF (evaluate.starting_guess,
and model.c from config.h).  Against what is independent of the several-target run: a
closed form (Case B through a battery resistance is still linear in the speed) and the
one-target engines on one elevator alone on its battery."""
from __future__ import annotations

import json
import math

import pytest

from everycalc import Simulator
from everycalc import components as c
from everycalc.mechanism import Mechanism
from everycalc.mechanism.roles import Target
from everycalc.simulate.several import SeveralSimulator
from everycalc.system import System
from tests.conftest import compiler_found
from tests.integration.graph_cases import CASE_B, to_toml
from tests.integration.test_cli import run as cli
from tests.integration.graphs_in_code import INCH, LB, LBF, TWO, bus, drive_train, elevator, two_elevators

# Seed Case B's BAG elevator: 100:1 at 0.8, a 1 in drum, 154 lb against 154 lbf, to 12 in.
E, R = 12.0, 0.02
WF, TS, IS, IF, VN = 13180 * 2 * math.pi / 60, 0.43, 53.0, 1.8, 12.0
G, ETA, RADIUS, M, F, TARGET = 100.0, 0.8, INCH, 154 * LB, 154 * LBF, 12 * INCH


def case_b_pair() -> Mechanism:
    """Two Case B elevators, each with its own controller, motor, battery (E, R) and ground,
    the batteries added after both drives (as two_elevators(separate=True) does): flattening
    keeps each controller's v_bus among z."""
    s = System("two Case B elevators on two batteries")
    targets, controllers = [], []
    for name in ("a", "b"):
        ctl, out = drive_train(s, f"{name}_", "BAG", 1, G, ETA)
        controllers.append(ctl)
        elevator(s, f"{name}_", out, RADIUS, M, 0.0, F)
        targets.append(Target("position", TARGET, "value", variable=f"{name}_load.s", name=name))
    for name, ctl in zip(("a", "b"), controllers):
        bus(s, s.add(c.Battery(f"{name}_battery", voltage=E, resistance=R)), s.add(c.Ground(f"{name}_ground")), [ctl])
    return Mechanism.of_system(s, targets)


def closed_form_time() -> float:
    """Case B through R at full duty: the bus V = E - R*i with i = I_s V/V_n - (I_s - I_f) w/w_f,
    so V = (E + R (I_s - I_f) w/w_f) / k, k = 1 + R I_s/V_n, and the torque T_s (V/V_n - w/w_f)
    stays linear in w: m dv/dt = a - b v, x(t) = v_ss (t - tau (1 - exp(-t/tau)))."""
    k = 1 + R * IS / VN
    a = G * ETA * TS * E / (VN * k * RADIUS) - F
    b = G**2 * ETA * TS * (1 - R * (IS - IF) / (VN * k)) / (RADIUS**2 * WF)
    v_ss, tau = a / b, M / b
    t = TARGET / v_ss + tau
    for _ in range(100):
        step = (v_ss * (t - tau * (1 - math.exp(-t / tau))) - TARGET) / (v_ss * (1 - math.exp(-t / tau)))
        t -= step
        if abs(step) < 1e-15 * t:
            return t
    raise AssertionError("closed-form Newton did not converge")


def one_of_two(name: str, resistance: float) -> Mechanism:
    """One of graphs_in_code.TWO's elevators alone on its own battery: what it is beside the
    other when each has its own."""
    e = TWO[name]
    s = System(f"{name} alone")
    ctl, out = drive_train(s, f"{name}_", e["motor"], e["count"], e["ratio"], e["eff"], e["limit"])
    elevator(s, f"{name}_", out, e["radius"], e["mass"], 9.80665, e["force"])
    bus(s, s.add(c.Battery(f"{name}_battery", voltage=12.0, resistance=resistance)), s.add(c.Ground(f"{name}_ground")),
        [ctl])
    return Mechanism.of_system(s, [Target("position", e["target"], "value", variable=f"{name}_load.s")])


def case_b_pair_file() -> dict:
    """The pair as a graph file: models/case_b_graph.toml twice, each copy's names suffixed 1
    and 2, each on its own battery of R: two pieces no connection joins."""
    data = {"name": "two Case B elevators, each on its own battery", "connections": [], "components": {},
            "targets": {}}
    for k in ("1", "2"):
        data["connections"] += [[".".join((p.split(".")[0] + k, p.split(".")[1])) for p in join]
                                for join in CASE_B["connections"]]
        data["components"] |= {n + k: dict(t) for n, t in CASE_B["components"].items()}
        data["components"]["battery" + k]["resistance"] = f"{R} ohm"
        data["targets"]["lift" + k] = {"variable": f"load{k}.s", "value": "12 in"}
    return data


def test_a_graph_file_of_two_circuits_solves_to_the_closed_form(tmp_path):
    path = tmp_path / "pair.toml"
    path.write_text(to_toml(case_b_pair_file()))
    done = cli("solve", path, "--json")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert set(out["targets"]) == {"lift1", "lift2"}
    for figures in out["targets"].values():
        assert figures["transient"]["time_to_target"] == pytest.approx(closed_form_time(), abs=1e-9)


def test_the_bus_voltages_are_unknowns_of_the_loop_here():
    """What these tests are about: z holds each bus (at z = 0 the loop divided by 0 V)."""
    assert case_b_pair().dae.z_names == ["a_controller.v_bus", "b_controller.v_bus"]
    assert {"left_controller.v_bus", "right_controller.v_bus"} <= set(two_elevators(separate=True).dae.z_names)


def test_two_case_b_elevators_each_on_its_own_battery_reach_the_closed_form_time():
    run = SeveralSimulator(case_b_pair()).run()
    t_star = closed_form_time()
    assert t_star == pytest.approx(1.96, abs=0.01)   # the bus sags: slower than Case B's 1.94 s on no resistance
    for name in ("a", "b"):
        tr = run.transients[name]
        assert tr.reached, tr.notes
        assert tr.time_to_target == pytest.approx(t_star, abs=1e-9)
        # at rest w = 0: V = E / k, i = I_s V / V_n
        assert run.supplies[f"{name}_battery"].min_bus_voltage == pytest.approx(E / (1 + R * IS / VN), rel=1e-9)


@pytest.mark.parametrize("resistance", [0.02, 0.05])
def test_two_limited_elevators_each_on_its_own_battery_run_as_each_alone(resistance):
    """Different motors, limits and loads (graphs_in_code.TWO): each beside the other, on its own
    battery, is the one-target run of itself alone, by IDAS and by the compiled loop."""
    run = SeveralSimulator(two_elevators(resistance=resistance, separate=True)).run()
    for name in TWO:
        one = one_of_two(name, resistance)
        tr = run.transients[name]
        assert tr.reached, tr.notes
        for compiled, rtol in ((False, 1e-10), (None, 1e-8)):
            if compiled is None and not compiler_found():
                continue
            alone = Simulator(one, compiled=compiled, rtol=rtol).run()
            assert alone.reached
            assert tr.time_to_target == pytest.approx(alone.time_to_target, abs=1e-9), (name, compiled)
            assert tr.peak_current == pytest.approx(alone.peak_current, rel=1e-9), (name, compiled)
            assert tr.min_bus_voltage == pytest.approx(alone.min_bus_voltage, rel=1e-9), (name, compiled)
        own = run.supplies[f"{name}_battery"]   # its battery's law, nothing of the other's current
        assert own.min_bus_voltage == pytest.approx(12.0 - resistance * own.peak_supply_current, rel=1e-9)


@pytest.mark.skipif(not compiler_found(), reason="no C compiler")
@pytest.mark.parametrize("build", [case_b_pair, lambda: two_elevators(resistance=0.05, separate=True)],
                         ids=["case_b", "limited"])
def test_the_fmu_of_two_circuits_initializes_and_reproduces_idas(build, tmp_path):
    """model.c's continuation starts each bus at its EMF (config.h's I_BUS_Z): the FMU
    initializes, and Model Exchange and Co-Simulation follow IDAS within check.py's tolerances."""
    from everycalc.fmu import export_fmu
    from everycalc.fmu.check import TOLERANCES, check_fmu
    mech = build()
    path = export_fmu(mech, tmp_path / "two.fmu", fmi_version=3)
    report = check_fmu(path, mech)
    assert not report.problems, report.problems
    assert set(report.differences) == {"ModelExchange", "CoSimulation"}
    for kind, diffs in report.differences.items():
        assert len(diffs) == 10, diffs   # both elevators' five outputs
        assert max(diffs.values()) <= TOLERANCES[kind], (kind, diffs)


@pytest.mark.skipif(not compiler_found(), reason="no C compiler")
def test_the_compiled_sweep_starts_each_bus_at_its_emf_too():
    """One elevator alone on its own battery keeps its bus among z as well: sweep.c's z at rest
    starts there (EcSweepSettings.guess) and vouches for every point, each IDAS's time."""
    import numpy as np

    from everycalc.simulate.batch.runs import BatchRuns
    mech = one_of_two("left", 0.05)
    assert "left_controller.v_bus" in mech.dae.z_names
    p = mech.dae.parameters()
    P = np.tile(p[:, None], (1, 3))
    P[mech.dae.p_names.index("left_battery.resistance")] = [0.01, 0.02, 0.05]
    batch = BatchRuns(Simulator(mech))(P)
    assert batch.fast.all()
    idas = Simulator(mech, compiled=False, rtol=1e-10)
    for k in range(3):
        assert batch.time_to_target[k] == pytest.approx(idas.run(P[:, k]).time_to_target, abs=1e-9)
