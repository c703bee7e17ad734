"""CTRE's lower supply current limit (issue 17 item 1) against a hybrid model written out by
hand here in scipy, on the hand model of test_supply_and_smart_limits.py: per speed the
terminal voltage is the nearest to duty x bus among the candidates the limits allow, the
bus solved from its loop; the limit in force is the upper one until it has held for
supply_current_lower_time, then the lower one until the supply current the commanded
duty would draw falls below it (solve_ivp with event functions, restarted at each)."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import everycalc
import everycalc.errors
import everycalc.report
from tests.cli_process import run_cli
from tests.conftest import MODELS

from .test_supply_and_smart_limits import drive, elevator, terminal, torque

UPPER, LOWER, STATOR, TIME = 30.0, 20.0, 40.0, 0.1


def lower_elevator(lower=LOWER, time=TIME, stator=STATOR):
    d = elevator(stator, UPPER)
    d["controller"] |= {"supply_current_lower_limit": lower, "supply_current_lower_time": time}
    return d


def hand_run(lower=LOWER, time=TIME, stator=STATOR, target=3.0):
    """(time to target, [held intervals], lower from, lower until) by the written rule."""
    tol = dict(method="DOP853", rtol=1e-12, atol=1e-12)
    t, y, mode, since, switches = 0.0, np.array([0.0, 0.0]), "free", 0.0, []

    def limits(m):
        return dict(stator=stator, supply=lower if m == "lower" else UPPER)

    def held(m, y_):   # > 0: the supply limit in force holds (its candidate the nearest to duty x bus)
        w = 12.0 * y_[1] / 0.05
        return terminal(w, drive(w, 12.5, 0.02, 2, limits(m))[0], **limits(m), held=True)

    located = None
    while True:
        while True:   # the chain at t; a guard at its zero (within 1e-9 V) is the one just crossed, not yet past
            if mode == "free" and (located == "holds" or held("free", y) > 1e-9):
                new = "holding"
            elif mode == "holding" and (located == "lets_go" or held("holding", y) < -1e-9):
                new = "free"
            elif mode == "holding" and t >= since + time:
                new = "lower"
            elif mode == "lower" and (located == "under" or held("lower", y) < -1e-9):
                new = "free"
            else:
                break
            switches.append((t, mode, new))
            mode, since, located = new, t, None

        def rhs(_t, s, m=mode):
            w = 12.0 * s[1] / 0.05
            return [s[1], (2 * 12.0 * 0.9 * torque(drive(w, 12.5, 0.02, 2, limits(m))[1], w) / 0.05 - 50.0) / 60.0]
        events, names = [lambda _t, s: s[0] - target], [None]
        events[0].direction = 1
        guard = {"free": ("holds", 1), "holding": ("lets_go", -1), "lower": ("under", -1)}[mode]
        event = (lambda _t, s, m=mode: held(m, s))
        event.direction = guard[1]
        events.append(event), names.append(guard[0])
        for e in events:
            e.terminal = True
        end = since + time if mode == "holding" else 20.0
        sol = solve_ivp(rhs, (t, end), y, events=events, **tol)
        if sol.t_events[0].size:
            t_hit = float(sol.t_events[0][0])
            break
        if sol.t_events[1].size:
            t, y, located = float(sol.t_events[1][0]), sol.y_events[1][0], names[1]
        else:
            t, y = end, sol.y[:, -1]
    edges, inside = [], False
    for ts, src, dst in switches:
        now = dst != "free"
        if now != inside:
            edges.append(ts)
        inside = now
    if inside:
        edges.append(t_hit)
    into = [ts for ts, _, dst in switches if dst == "lower"]
    out_of = [ts for ts, src, _ in switches if src == "lower"]
    return t_hit, [list(p) for p in zip(edges[::2], edges[1::2])], into[0] if into else None, \
        out_of[0] if out_of else None


@pytest.fixture(scope="module")
def solved():
    return everycalc.solve(everycalc.Mechanism.from_dict(lower_elevator(), si=True)), hand_run()


def test_the_lower_limit_takes_over_and_gives_way_where_the_hand_model_says(solved):
    res, (t_ref, held_ref, from_ref, until_ref) = solved
    got = everycalc.report.to_json(res)["transient"]["supply_limit"]
    assert from_ref is not None and until_ref is not None and from_ref < until_ref < t_ref  # both events happen
    assert got["lower_limit_from"] == pytest.approx(from_ref, abs=1e-6)
    assert got["lower_limit_until"] == pytest.approx(until_ref, abs=1e-6)
    assert len(got["held"]) == len(held_ref)
    np.testing.assert_allclose(got["held"], held_ref, rtol=0, atol=1e-6)
    assert res.transient.reached and res.transient.time_to_target == pytest.approx(t_ref, abs=1e-6)


def test_the_lower_limit_costs_time():
    """Against the same elevator without it: the lower limit in force, the motion slows."""
    plain = everycalc.solve(everycalc.Mechanism.from_dict(elevator(STATOR, UPPER), si=True))
    timed = everycalc.solve(everycalc.Mechanism.from_dict(lower_elevator(), si=True))
    assert timed.transient.time_to_target > plain.transient.time_to_target + 1e-3


@pytest.mark.parametrize("lower, time", [(35.0, TIME), (LOWER, 0.0)])
def test_a_lower_limit_above_the_upper_or_a_time_of_0_has_no_effect(lower, time):
    plain = everycalc.solve(everycalc.Mechanism.from_dict(elevator(STATOR, UPPER), si=True))
    other = everycalc.solve(everycalc.Mechanism.from_dict(lower_elevator(lower, time), si=True))
    assert other.transient.time_to_target == pytest.approx(plain.transient.time_to_target, abs=1e-9)
    held = everycalc.report.to_json(other)["transient"]["supply_limit"]
    assert held["lower_limit_from"] is None and held["lower_limit_until"] is None


FILE = """name = "bad"
kind = "linear"
[motor]
name = "NEO"
[gearbox]
ratio = 12
[drive]
radius = "5 cm"
[load]
mass = "60 kg"
[target]
distance = "3 m"
[controller]
supply_current_limit = "30 A"
"""


@pytest.mark.parametrize("keys, words", [
    ('supply_current_lower_limit = "20 A"', "controller.supply_current_lower_limit needs"),
    ('supply_current_lower_time = "1 s"', "controller.supply_current_lower_time needs"),
    ('supply_current_lower_limit = "-20 A"\nsupply_current_lower_time = "1 s"', "controller.supply_current_lower_limit"),
    ('supply_current_lower_limit = "20 A"\nsupply_current_lower_time = "-1 s"', "controller.supply_current_lower_time"),
])
def test_bad_lower_limit_values_are_one_line_and_exit_2(tmp_path, keys, words):
    path = tmp_path / "bad.toml"
    path.write_text(FILE + keys + "\n")
    done = run_cli(["solve", path])   # a real process (tests/cli_process.py)
    assert done.returncode == 2 and words in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert "Traceback" not in done.stderr


GRAPH = {
    "name": "the elevator as a graph",
    "connections": [["battery.p", "controller.bus_p"], ["battery.n", "controller.bus_n", "ground.g"],
                    ["controller.out_p", "motor.p"], ["controller.out_n", "motor.n"],
                    ["motor.flange", "gearbox.flange_a"], ["gearbox.flange_b", "drive.flange_a"],
                    ["drive.flange_b", "load.flange", "resist.flange"]],
    "components": {
        "battery": {"type": "Battery", "voltage": "12.5 V", "resistance": "0.02 ohm"},
        "ground": {"type": "Ground"},
        "controller": {"type": "StatorSupplyLimitedController", "current_limit": f"{STATOR} A",
                       "supply_current_limit": f"{UPPER} A", "supply_current_lower_limit": f"{LOWER} A",
                       "supply_current_lower_time": f"{TIME} s"},
        "motor": {"type": "DCMotor", "free_speed": "5676 rpm", "stall_torque": "2.6 N*m", "stall_current": "105 A",
                  "free_current": "1.8 A", "count": 2},
        "gearbox": {"type": "Gearbox", "ratio": 12, "efficiency": 0.9},
        "drive": {"type": "Wheel", "radius": "5 cm"},
        "load": {"type": "Mass", "mass": "60 kg"},
        "resist": {"type": "ConstantForce", "force": "50 N"},
    },
    "target": {"variable": "load.s", "value": "3 m"},
}


def test_a_graph_file_takes_the_lower_limit_as_a_template_does(solved):
    res, (t_ref, _, from_ref, until_ref) = solved
    graph = everycalc.solve(everycalc.Mechanism.from_dict(GRAPH))
    got = everycalc.report.to_json(graph)["transient"]["supply_limit"]
    assert got["lower_limit_from"] == pytest.approx(from_ref, abs=1e-6)
    assert got["lower_limit_until"] == pytest.approx(until_ref, abs=1e-6)
    assert graph.transient.time_to_target == pytest.approx(t_ref, abs=1e-6)
    half = {k: v for k, v in GRAPH["components"]["controller"].items() if k != "supply_current_lower_time"}
    with pytest.raises(everycalc.errors.EveryCalcError, match="controller.supply_current_lower_limit needs"):
        everycalc.Mechanism.from_dict(GRAPH | {"components": GRAPH["components"] | {"controller": half}})


def test_the_solve_table_and_json_show_the_lower_limit(tmp_path, solved):
    _, (_, _, from_ref, until_ref) = solved
    path = tmp_path / "lower.toml"
    path.write_text(FILE.replace('name = "NEO"', 'name = "NEO"\ncount = 2').replace("ratio = 12", "ratio = 12\nefficiency = 0.9")
                    .replace('mass = "60 kg"', 'mass = "60 kg"\nforce = "50 N"')
                    + f'stator_current_limit = "{STATOR} A"\nsupply_current_lower_limit = "{LOWER} A"\n'
                    f'supply_current_lower_time = "{TIME} s"\n[battery]\nvoltage = "12.5 V"\nresistance = "0.02 ohm"\n')
    table = run_cli(["solve", path])   # a real process (tests/cli_process.py)
    assert table.returncode == 0, table.stderr
    assert f"lower supply limit in force          {from_ref:.4g} s to {until_ref:.4g} s" in table.stdout
    import json
    done = run_cli(["solve", path, "--json"])
    got = json.loads(done.stdout)["transient"]["supply_limit"]
    assert got["lower_limit_from"] == pytest.approx(from_ref, abs=1e-6)
    assert got["lower_limit_until"] == pytest.approx(until_ref, abs=1e-6)


def test_a_lift_its_lower_limit_cannot_hold_falls_at_the_closed_form_speed_and_is_not_reached(both_paths):
    # Case B (BAG, 100:1 at 0.8, 1 in drum, 154 lbf, 12 V and no resistance) to 60 in with a 30 A
    # supply limit falling to 2 A after 0.05 s: at 2 A the drive cannot hold the weight, the lift
    # falls, and the supply current the duty would draw unlimited never comes under 2 A, so the
    # lower limit stays.  Falling steadily the motor pushes up (tau > 0, w < 0: the load drives it
    # through the gearbox), G*tau/(eta_back*r) = F, with tau = T_s*(u - w/w_f) and the supply
    # current i*u = 2 A (u = V/12 V, i = I_f*u + (I_s - I_f)*tau/T_s): a quadratic in u.  The run
    # ended when its work budget ran out, 40,000 s of simulated time and 18 s in, with a reason
    # that gave the time of the lower limit's switch.
    import math
    import tomllib
    i_s, i_f, t_s, w_f = 53.0, 1.8, 0.43, 13180 * math.pi / 30
    force, ratio, radius, eta = 154 * 4.4482216152605, 100.0, 0.0254, 0.8
    tau = force * eta * radius / ratio
    k = (i_s - i_f) * tau / t_s
    u = (-k + math.sqrt(k * k + 8 * i_f)) / (2 * i_f)
    v_fall = w_f * (u - tau / t_s) * radius / ratio
    data = tomllib.loads((MODELS / "case_b_elevator.toml").read_text())
    data["target"] = {"distance": "60 in"}
    data["controller"] = {"supply_current_limit": "30 A", "supply_current_lower_limit": "2 A",
                          "supply_current_lower_time": "0.05 s"}
    solved = everycalc.solve(everycalc.Mechanism.from_dict(data))
    res, held = solved.transient, everycalc.report.to_json(solved)["transient"]["supply_limit"]
    assert not res.reached and "moves away from the target at a steady" in res.reason
    assert res.final_speed == pytest.approx(v_fall, rel=1e-9)
    assert held["lower_limit_from"] == pytest.approx(0.05, abs=1e-9) and held["lower_limit_until"] is None
    assert res.traces["time"][-1] < 100   # simulated seconds: it ends once the fall is steady
