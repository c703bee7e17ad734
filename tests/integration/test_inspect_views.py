"""``inspect --structure``, ``--plot``, ``--latex``, ``--diagram`` and the notebook views."""
import json

import casadi as ca
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components, maximum_bipartite_matching

import everycalc
from everycalc.cli import main
from everycalc.inspection import diagram
from everycalc.inspection.latex import dae_latex, mechanism_latex
from everycalc.inspection.structure import spy_plot, structure
from tests.cli_process import run_cli
from tests.conftest import MODELS, ROOT, bundled_models

BUNDLED = bundled_models()
PNG = b"\x89PNG\r\n\x1a\n"


def structure_json(path, capsys):
    assert main(["inspect", str(path), "--structure", "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def loop_sizes_by_hand(mech):
    """Sizes of the algebraic loops, found without CasADi's BTF: d(alg)/dz's pattern by
    central differences at operating points from rest to past the free speed (where a
    current limit holds and where it lets go), a perfect matching and the strongly
    connected components of the matched graph (scipy).  The battery has some resistance
    here, as the DAE allows: at exactly 0 ohm the bus loop decouples numerically."""
    from everycalc.simulate.evaluate import Evaluator

    dae, ev = mech.dae, Evaluator(mech)
    p = dae.parameters(**{"battery.resistance": max(0.01, dae.parameters()[dae.p_names.index("battery.resistance")])})
    g = ca.Function("g", [dae.xs, dae.zs, dae.ps], [dae.algs])
    nz = len(dae.z)
    pattern = np.zeros((nz, nz), bool)
    free = float(ev.free_fn(p))
    for speed in np.linspace(0, 1.2 * free, 7):
        x = ev.state(speed=speed)
        z = ev.z_continued(x, p)
        for j in range(nz):
            h = 1e-6 * max(1.0, abs(z[j]))
            dz = np.zeros(nz)
            dz[j] = h
            col = (np.array(g(x, z + dz, p)) - np.array(g(x, z - dz, p))).ravel() / (2 * h)
            pattern[:, j] |= np.abs(col) > 1e-9
    match = maximum_bipartite_matching(csr_matrix(pattern.astype(int)), perm_type="column")
    assert (match >= 0).all()
    # Equation i is matched to unknown match[i]; unknown j depends on unknown k if the
    # equation matched to j contains k.
    row_of = {int(match[i]): i for i in range(nz)}
    adj = np.array([[pattern[row_of[j], k] for k in range(nz)] for j in range(nz)], int)
    _, labels = connected_components(csr_matrix(adj), directed=True, connection="strong")
    return sorted(np.bincount(labels).tolist())


def test_case_b_with_battery_resistance_has_one_loop_of_one(write_toml, capsys):
    text = (MODELS / "case_b_elevator.toml").read_text() + '\n[battery]\nresistance = "0.05 ohm"\n'
    path = write_toml(text, "case_b_005.toml")
    assert everycalc.load(path).dae.p_values[everycalc.load(path).dae.p_names.index("battery.resistance")] == 0.05
    s = structure_json(path, capsys)
    loops = [b for b in s["blocks"] if not b["unknowns"][0].startswith("der(")]
    assert [b["unknowns"] for b in loops] == [["battery.i"]]
    assert s["index"] == 1
    assert loop_sizes_by_hand(everycalc.load(path)) == [1]
    assert s["jacobian_alg_z"]["structural_rank"] == 1 and s["jacobian_alg_z"]["condition_at_start"] == 1.0
    # The blocks solve the unknowns in order: each block's equations use only unknowns solved so far.
    inc = s["incidence"]
    solved = set()
    for b in s["blocks"]:
        solved |= {inc["unknowns"].index(u) for u in b["unknowns"]}
        for e in b["equations"]:
            i = inc["equations"].index(e)
            assert {j for r, j in inc["pairs"] if r == i} <= solved


@pytest.mark.parametrize("name", ["elevator_kraken", "arm_neo", "case_a_drivetrain"])
def test_loops_are_the_ones_the_dae_has(name, capsys):
    path = MODELS / f"{name}.toml"
    dae = everycalc.load(path).dae
    s = structure_json(path, capsys)
    loops = sorted(len(b["unknowns"]) for b in s["blocks"] if not b["unknowns"][0].startswith("der("))
    assert loops == loop_sizes_by_hand(everycalc.load(path))
    assert s["index"] == 1 and s["jacobian_alg_z"]["structural_rank"] == len(dae.z)
    assert [b["unknowns"] for b in s["blocks"] if b["unknowns"][0].startswith("der(")] == \
        [[f"der({n})"] for n in dae.x_names if f"der({n})" in {u for b in s["blocks"] for u in b["unknowns"]}]


def test_structure_text_and_index_zero_without_algebraic_unknowns(capsys):
    assert main(["inspect", str(MODELS / "elevator_kraken.toml"), "--structure"]) == 0
    out = capsys.readouterr().out
    assert "block 1" in out and "algebraic loop of 2" in out and "differential index: 1" in out
    assert max(len(s) for s in out.splitlines()) < 160 and "@" not in out
    # A bare inertia driven through no algebraic loop: flatten a code-built ODE.
    from everycalc import components as c
    sys_ = everycalc.System("ode")
    j, t = sys_.add(c.Inertia("j", inertia=1.0)), sys_.add(c.ConstantTorque("t", torque=-1.0))
    sys_.connect(j.flange, t.flange)
    s = structure(sys_.flatten())
    assert s["index"] == 0 and "ODE" in s["index_reason"]


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: p.stem)
def test_spy_plot_and_diagram_render_for_every_model(path, tmp_path):
    import matplotlib.pyplot as plt

    mech = everycalc.load(path)
    s = structure(mech.dae)
    spy = tmp_path / "spy.png"
    spy_plot(mech.dae, s, spy)
    assert spy.read_bytes()[:8] == PNG
    fig = diagram.draw(mech)
    artists = fig.axes[0].get_children()
    boxes = [a for a in artists if (a.get_gid() or "").startswith("component:")]
    lines = [a for a in artists if (a.get_gid() or "").startswith("connection:")]
    assert sorted(b.get_gid()[10:] for b in boxes) == sorted(mech.system.components)
    assert len(lines) == sum(1 if len(ports) == 2 else len(ports) for ports in mech.system.connections)
    colours = {ports[0].kind: diagram.COLOURS[ports[0].kind] for ports in mech.system.connections}
    for line in lines:
        k = int(line.get_gid().split(":")[1])
        assert line.get_color() == colours[mech.system.connections[k][0].kind]
    plt.close(fig)
    assert [p.name for p in tmp_path.iterdir()] == ["spy.png"]      # no temporary left behind


def test_cli_writes_diagram_and_plot(tmp_path):
    out, spy = tmp_path / "d.png", tmp_path / "s.png"
    proc = run_cli(["inspect", MODELS / "arm_neo.toml", "--structure", "--plot", spy, "--diagram", out],
                   cwd=ROOT, timeout=60)   # a real process (tests/cli_process.py)
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:8] == PNG and spy.read_bytes()[:8] == PNG
    assert "differential index: 1" in proc.stdout


@pytest.mark.parametrize("argv, needle", [(["--plot", "x.png"], "--structure"),
                                          (["--diagram", "x.txt"], "--diagram"),
                                          (["--latex", "--json"], "--latex")])
def test_bad_option_combinations_are_one_line(argv, needle, capsys, tmp_path):
    argv = [a if not a.endswith((".png", ".txt")) else str(tmp_path / a) for a in argv]
    assert main(["inspect", str(MODELS / "case_b_elevator.toml"), *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err
    assert list(tmp_path.iterdir()) == []


def test_latex_renders_line_by_line():
    """Every row of every bundled model's LaTeX renders in matplotlib's mathtext (each
    distinct row once: parsing costs ~40 ms a row)."""
    from matplotlib.mathtext import MathTextParser

    from everycalc.inspection.equations import readable

    rows = set()
    for path in BUNDLED:
        mech = everycalc.load(path)
        doc = mechanism_latex(mech)
        assert doc.startswith("\\begin{aligned}") and doc.endswith("\\end{aligned}") and "@" not in doc
        mine = doc.removeprefix("\\begin{aligned}\n").removesuffix("\n\\end{aligned}").split(" \\\\\n")
        r = readable(mech.dae)
        equations = [row for row in mine if "&=" in row or "&:=" in row]
        assert len(equations) == (len(r.written) + len(r.bound) + len(r.aliases) + len(r.assignments)
                                  + len(r.derivatives) + len(r.residuals))
        rows |= set(mine)
        assert mech._repr_latex_() == f"$${doc}$$" and mech._repr_html_().startswith("<pre>")
        assert mech.dae._repr_latex_() == f"$${dae_latex(mech.dae)}$$" and "<pre>" in mech.dae._repr_html_()
    parser = MathTextParser("path")
    for row in rows:
        parser.parse(f"${row.replace('&', '')}$")
