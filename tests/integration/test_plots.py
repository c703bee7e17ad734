import math
"""Plots as a person reads them, checked on the figures' matplotlib objects: traces dense
enough to be smooth, log axes for log grids, contour labels inside the frame, any
format matplotlib writes, an arm's angle on its axis."""
import tomllib

import numpy as np
import pytest

import everycalc
from everycalc.simulate.dense import CHORD_TOL
from tests.cli_process import run_cli
from tests.conftest import ISSUE_ARM, MODELS, ROOT, one_target_models
from tests.integration.test_closed_form import MOTOR, coefficients, linear

# One worker runs the module (pyproject: --dist loadgroup): its module-scoped fixtures
# (Case B sweeps) are computed once, not once a worker.
pytestmark = pytest.mark.xdist_group("plots")

ARM = ISSUE_ARM  # tests/conftest.py


def _chords(t, y, exact):
    """The largest distance, relative to y's range, between each drawn segment's middle
    and the exact curve there."""
    mid = 0.5 * (t[1:] + t[:-1])
    keep = np.diff(t) > 0
    chord = 0.5 * (y[1:] + y[:-1])
    return np.max(np.abs(chord[keep] - exact(mid[keep]))) / np.ptp(y)


# --- traces -----------------------------------------------------------------------------------

@pytest.mark.usefixtures("both_paths")
def test_plotted_traces_are_smooth_against_the_closed_form():
    # No resistance, no limit: v = v_ss (1 - exp(-t/tau)), x = v_ss (t - tau (1 - exp(-t/tau)))
    # (tests/test_closed_form.py).  Every drawn segment lies within 0.1% of each trace's range
    # from the closed form (measured: 6e-5 compiled, 5e-4 IDAS), and every plotted point within
    # 1e-4 (measured: 1.5e-10 compiled, 2.7e-5 IDAS, whose first interval in distance is long).
    spec = linear(target={"distance": 2.0})
    res = everycalc.solve(everycalc.Mechanism.from_dict(spec, si=True))
    a, b = coefficients(spec["gearbox"]["ratio"], spec["gearbox"]["efficiency"], spec["drive"]["radius"],
                        1, 1.0, spec["load"]["force"])
    v_ss, tau = a / b, spec["load"]["mass"] / b
    x = lambda t: v_ss * (t - tau * (1 - np.exp(-t / tau)))  # noqa: E731
    v = lambda t: v_ss * (1 - np.exp(-t / tau))               # noqa: E731
    ratio, radius = spec["gearbox"]["ratio"], spec["drive"]["radius"]
    torque = lambda t: 1 - ratio * v(t) / (radius * MOTOR["free_speed"])  # noqa: E731  (seed eq 16)
    i = lambda t: (MOTOR["stall_current"] - MOTOR["free_current"]) * torque(t) + MOTOR["free_current"]  # noqa: E731
    samples, plotted = res.transient.traces, res.transient.plotted_traces()
    t = plotted["time"]
    assert len(t) >= 400 and np.all(np.diff(t) >= 0)
    assert set(samples["time"]) <= set(t)  # the run's samples are all drawn
    assert t[-1] == samples["time"][-1]
    for key, exact in (("position", x), ("speed", v), ("motor_current", i)):
        y = plotted[key]
        assert np.max(np.abs(y - exact(t))) <= 1e-4 * np.ptp(y), key       # the points: on the curve
        assert _chords(t, y, exact) <= CHORD_TOL, key                        # the segments: within 0.1%


def _with_target(path, **target):
    spec = tomllib.loads(path.read_text())
    spec["target"] = target
    return everycalc.Mechanism.from_dict(spec)


@pytest.mark.usefixtures("both_paths")
def test_plotted_kraken_traces_pass_through_independent_solves():
    # The Kraken elevator: a limit that lets go (a corner at 8 ms) and battery sag.  Runs to
    # intermediate targets, each its own solve ending exactly on its target, give the time
    # each position and speed is reached: the plotted curve, joined by straight lines as
    # matplotlib draws it, passes within 0.1% of the trace's range of every one.
    path = MODELS / "elevator_kraken.toml"
    res = everycalc.solve(everycalc.load(path))
    plotted = res.transient.plotted_traces()
    t = plotted["time"]
    for key, targets in (("position", [f"{d} in" for d in (0.05, 0.3, 1, 3, 10, 25, 39)]),
                         ("speed", [f"{s} ft/s" for s in (0.2, 1, 2, 3, 4, 4.4, 4.5)])):
        span = np.ptp(plotted[key])
        for target in targets:
            one = everycalc.solve(_with_target(path, **{"distance" if key == "position" else "speed": target}))
            value = one.mechanism.target.value
            drawn = np.interp(one.transient.time_to_target, t, plotted[key])
            assert abs(drawn - value) <= CHORD_TOL * span, (key, target)
    # The peaks the table solves between samples are on the drawn curve, within 0.1%.
    tr = res.transient
    assert max(plotted["supply_current"]) == pytest.approx(tr.peak_supply_current, rel=CHORD_TOL)
    assert min(plotted["bus_voltage"]) == pytest.approx(tr.min_bus_voltage, rel=CHORD_TOL)


def _all_models(tmp_path):
    arm = tmp_path / "arm.toml"
    arm.write_text(ARM)
    return one_target_models() + [arm]


@pytest.mark.usefixtures("both_paths")
def test_every_model_plots_at_least_400_points_reaching_its_peaks(tmp_path):
    for path in _all_models(tmp_path):
        tr = everycalc.solve(everycalc.load(path)).transient
        plotted = tr.plotted_traces()
        assert len(plotted["time"]) >= 400, path.name
        assert max(np.abs(plotted["motor_current"])) == pytest.approx(tr.peak_current, rel=CHORD_TOL), path.name
        assert max(np.abs(plotted["supply_current"])) == pytest.approx(tr.peak_supply_current, rel=CHORD_TOL)
        assert min(plotted["bus_voltage"]) == pytest.approx(tr.min_bus_voltage, rel=CHORD_TOL), path.name


# --- formats ------------------------------------------------------------------------------------

def _cli(*args):
    return run_cli(args, cwd=ROOT, timeout=None)   # a real process, forked from a zygote (tests/cli_process.py)


SIGNATURES = {".png": b"\x89PNG", ".svg": b"<?xml", ".pdf": b"%PDF", ".eps": b"%!PS", ".jpg": b"\xff\xd8\xff"}


# Every plot option and every format, each in one run: they share one writer (output.save_figure),
# so a command's every format is the same path (this was 20 runs of the CLI, 35 s of the suite).
FORMATS = {"solve": ".svg", "sweep": ".pdf", "min-time": ".eps", "diagram": ".jpg", "structure": ".pdf"}


def test_every_plot_option_writes_the_format_its_suffix_names(tmp_path):
    model = MODELS / "case_b_elevator.toml"
    runs = {"solve": ("solve", model, "--plot"),
            "sweep": ("sweep", model, "--vary", "gearbox.ratio=10:30:3", "--plot"),
            "min-time": ("optimize", model, "--min-time", "--plot"),
            "diagram": ("inspect", model, "--diagram"),
            "structure": ("inspect", model, "--structure", "--plot")}
    assert set(FORMATS.values()) == set(SIGNATURES) - {".png"}   # png: the other plot tests
    for name, args in runs.items():
        suffix = FORMATS[name]
        out = tmp_path / f"{name}{suffix}"
        proc = _cli(*args, out)
        assert proc.returncode == 0, (name, proc.stderr)
        assert out.read_bytes()[:len(SIGNATURES[suffix])] == SIGNATURES[suffix], name
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}{FORMATS[n]}" for n in runs)  # no temporaries


@pytest.mark.parametrize("args", [("solve", "--plot"), ("sweep", "--vary", "gearbox.ratio=10:30:3", "--plot"),
                                  ("optimize", "--min-time", "--plot"), ("inspect", "--diagram")])
def test_a_suffix_matplotlib_cannot_write_is_one_line_exit_2(tmp_path, args):
    out = tmp_path / "figure.docx"
    proc = _cli(args[0], MODELS / "case_b_elevator.toml", *args[1:], out)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "figure.docx" in proc.stderr and ".svg" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert list(tmp_path.iterdir()) == []


# --- sweeps ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def case_b_sweeps():
    from everycalc.studies.design import Axis
    mech = everycalc.load(MODELS / "case_b_elevator.toml")
    ratio_log = Axis("gearbox.ratio", np.geomspace(40, 400, 9))
    ratio_lin = Axis("gearbox.ratio", np.linspace(40, 400, 9))
    radius = Axis("drive.radius", np.linspace(0.01, 0.03, 7))
    return mech, {"log": everycalc.sweep(mech, [ratio_log]), "linear": everycalc.sweep(mech, [ratio_lin]),
                  "log x linear": everycalc.sweep(mech, [ratio_log, radius]),
                  "linear x linear": everycalc.sweep(mech, [ratio_lin, radius])}


def test_a_geometric_grid_is_drawn_on_a_log_axis_and_a_linear_one_stays_linear(case_b_sweeps):
    from everycalc.report_studies import sweep_figure
    mech, runs = case_b_sweeps
    assert sweep_figure(mech, runs["log"]).axes[0].get_xscale() == "log"
    assert sweep_figure(mech, runs["linear"]).axes[0].get_xscale() == "linear"
    # The heat map: the first parameter (the ratio) on the vertical axis, the radius across.
    ax = sweep_figure(mech, runs["log x linear"]).axes[0]
    assert (ax.get_yscale(), ax.get_xscale()) == ("log", "linear")
    ax.figure.canvas.draw()
    # Drawn where a person reads them: the log grid's points stand evenly on the axis
    # (equal steps in display pixels), and the ticks are plain numbers.
    grid = runs["log x linear"].axes[0].values
    rows = ax.transData.transform(np.column_stack([np.full(len(grid), 0.02), grid]))[:, 1]
    assert np.allclose(np.diff(rows), np.diff(rows)[0], rtol=1e-9)
    labels = [t.get_text() for t in ax.get_yticklabels() + ax.get_yticklabels(minor=True) if t.get_text()]
    assert "100" in labels and not [s for s in labels if "times" in s or "^" in s]
    ax = sweep_figure(mech, runs["linear x linear"]).axes[0]
    assert (ax.get_yscale(), ax.get_xscale()) == ("linear", "linear")


def test_heat_map_contour_labels_lie_inside_the_frame(case_b_sweeps):
    # The Kraken elevator over ratio (log) and current limit: matplotlib's own placement
    # (ax.clabel(cs)) put 3 of its 8 labels across the frame's left edge, cut off.
    from everycalc.report_studies import sweep_figure
    from everycalc.studies.design import Axis
    kraken = everycalc.load(MODELS / "elevator_kraken.toml")
    mech, runs = case_b_sweeps
    cases = [(mech, runs["log x linear"]), (mech, runs["linear x linear"]),
             (kraken, everycalc.sweep(kraken, [Axis("gearbox.ratio", np.geomspace(3, 30, 16)),
                                               Axis("controller.current_limit", np.linspace(30, 120, 31))]))]
    for name, (mech, run) in enumerate(cases):
        fig = sweep_figure(mech, run)
        ax = fig.axes[0]
        fig.canvas.draw()
        frame = ax.get_window_extent()
        labels = [t for t in ax.texts if t.get_text()]
        assert len(labels) >= 3, name
        for label in labels:
            box = label.get_window_extent()
            assert (frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1), \
                (name, label.get_text())


# --- an arm's angle ----------------------------------------------------------------------------

@pytest.mark.parametrize("text, start, travel", [(None, -30.0, 120.0), (ARM, -90.0, 90.0)])
def test_an_arms_plot_gives_its_angle_with_the_travel_beside_it(tmp_path, text, start, travel):
    # The files' own figures: NEO arm from -30 deg through 120 deg of travel (to 90 deg above
    # horizontal); the issue's arm from -90 deg (hanging) through 90 deg (to horizontal).
    from everycalc.report import figure
    path = MODELS / "arm_neo.toml"
    if text is not None:
        path = tmp_path / "arm.toml"
        path.write_text(text)
    res = everycalc.solve(everycalc.load(path))
    fig = figure(res)
    ax = fig.axes[0]
    fig.canvas.draw()
    line = next(li for li in ax.get_lines() if li.get_label().startswith("arm angle"))
    angle = line.get_ydata()
    assert angle[0] == pytest.approx(start, abs=1e-9)
    assert angle[-1] == pytest.approx(start + travel, rel=1e-9)
    assert line.get_label() == f"arm angle: {start:.4g} to {start + travel:.4g} deg"
    assert "angle" in ax.get_ylabel() and "[deg]" in ax.get_ylabel()
    target = next(li for li in ax.get_lines() if li.get_label().startswith("target"))
    assert target.get_ydata()[0] == pytest.approx(start + travel, rel=1e-12)
    # The travel on the second scale: the same line read 0 at the start and the travel at the end.
    (travel_axis,) = ax.child_axes
    assert "travel" in travel_axis.get_ylabel()
    lo, hi = ax.get_ylim()
    assert travel_axis.get_ylim() == pytest.approx((lo - start, hi - start), rel=1e-12)


def test_an_arms_plot_starts_where_the_run_started_when_overridden():
    # A review's case: with the start angle overridden from Python the table said 0 deg while the
    # figure drew the file's -30 deg.  The figure is the run's: from -90 deg through the 120 deg travel.
    # (From 0 deg the travel would pass vertical, where the file's seed gearbox would be back-driven:
    # that override is refused, mechanism/back_drive.py.)
    from everycalc.report import figure
    res = everycalc.solve(everycalc.load(MODELS / "arm_neo.toml"), **{"arm.start_angle": -math.pi / 2})
    line = next(li for li in figure(res).axes[0].get_lines() if li.get_label().startswith("arm angle"))
    assert line.get_ydata()[0] == pytest.approx(-90.0, rel=1e-9)
    assert line.get_ydata()[-1] == pytest.approx(30.0, rel=1e-9)
    assert line.get_label() == "arm angle: -90 to 30 deg"


def test_a_log_axis_under_1_has_plain_ticks():
    # A review's case: a radius in feet on a log axis read '3e-01'; ticks are numbers as written.
    from everycalc.report_studies import sweep_figure
    mech = everycalc.load(MODELS / "case_a_drivetrain.toml")
    r = everycalc.sweep(mech, [everycalc.Axis("gearbox.ratio", np.geomspace(6, 20, 4)),
                               everycalc.Axis("drive.radius", np.geomspace(0.03, 0.09, 4))])
    ax = sweep_figure(mech, r).axes[0]
    ax.figure.canvas.draw()
    labels = [t.get_text() for t in ax.get_xticklabels() + ax.get_xticklabels(minor=True) if t.get_text()]
    assert labels and all(float(s) > 0 and "e" not in s for s in labels), labels
    assert any(float(s) < 1 for s in labels)  # the radius in ft, under 1
