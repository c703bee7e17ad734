"""Results of a mechanism with several targets: each target's figures as a one-target
file gives them, beside each supply's shared figures; a table, JSON and a plot.

Each target is shown through its view (simulate/several.py): a one-target Result of
the same system, so its rows and its JSON object are report.py's own."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .mechanism import Mechanism
from .output import pyplot, save_figure
from .report import Result, brownout_row, draw_traces, start_angle, table as one_table, to_json as one_json
from .simulate.several import ALONE_NOTE, SeveralRun, SeveralSimulator, SupplyFigures
from .units import from_si


@dataclass
class SeveralResult:
    """What ``everycalc.solve`` answers for a mechanism with several targets, SI:
    ``targets`` each target's one-target Result by its name (its steady state with its
    mechanism alone on the supply, its transient in the run of them all), ``supplies``
    each supply's peak current and lowest bus over the whole run, by component."""
    mechanism: Mechanism
    targets: dict[str, Result]
    supplies: dict[str, SupplyFigures]
    parameters: np.ndarray | None = None

    # report.py's table, to_json and plot hand a result of several targets to these
    # (report.py imports nothing of this module: it is the layer beneath).
    def table(self) -> str:
        return table(self)

    def to_json(self) -> dict:
        return to_json(self)

    def figure(self):
        return figure(self)


def solve_several(mech: Mechanism, p: np.ndarray) -> SeveralResult:
    sim = SeveralSimulator(mech)
    steady, run = sim.steady_states(p), sim.run(p)
    return _result(mech, sim, steady, run, p)


def _result(mech, sim: SeveralSimulator, steady, run: SeveralRun, p) -> SeveralResult:
    targets = {n: Result(v, steady[n], run.transients[n], p) for n, v in zip(sim.names, sim.views)}
    return SeveralResult(mech, targets, run.supplies, p)


def to_json(result: SeveralResult) -> dict:
    """{"name", "targets": {NAME: {"kind", "units", "target", "steady_state", "transient",
    "notes"}}, "supplies": {NAME: {"peak_supply_current", "min_bus_voltage"}}, "notes"}."""
    targets = {}
    for name, r in result.targets.items():
        one = one_json(r)
        targets[name] = {k: v for k, v in one.items() if k != "name"}
    return {"name": result.mechanism.name, "targets": targets,
            "supplies": {n: s.as_dict() for n, s in result.supplies.items()}, "notes": [ALONE_NOTE]}


def table(result: SeveralResult) -> str:
    """Each target's rows as its own file's table prints them, then each supply's."""
    m = result.mechanism
    lines = [f"{m.name} ({len(result.targets)} targets)"]
    for name, r in result.targets.items():
        rows = one_table(r).splitlines()
        lines.append(f"target {name}: {r.mechanism.target.variable} ({r.mechanism.kind})")
        lines += ["  " + row for row in rows[1:]]
    for name, s in result.supplies.items():
        lines.append(f"Shared supply {name} (the whole run)")
        for what, value, unit in (("peak supply current", s.peak_supply_current, "A"),
                                  ("lowest bus voltage", s.min_bus_voltage, "V")):
            lines.append(f"  {what:<22}{'-' if value is None else f'{value:.5g} {unit}'}")
        if s.brownouts is not None:   # [brownout]: when every controller on it was off
            lines.append(f"  {'brownouts (outputs off)':<22}  {brownout_row(s.brownouts) if s.brownouts else 'none'}")
    lines.append(f"  note: {ALONE_NOTE}")
    return "\n".join(lines)


def plot(result: SeveralResult, path: str | Path) -> None:
    save_figure(figure(result), path)


def figure(result: SeveralResult):
    """Each target's position and speed, each target's motor current and the battery's,
    and the bus, against time; each target marked where it is reached."""
    plt = pyplot()
    n = len(result.targets)
    fig, axes = plt.subplots(2 * n + 2, 1, figsize=(7, 3 + 2.2 * (2 * n + 2)), sharex=True)
    for k, (name, r) in enumerate(result.targets.items()):
        m, tr = r.mechanism, r.transient
        tc, du = tr.traces, m.display_units
        if not len(tc.get("time", [])):
            continue
        pair = [axes[2 * k], axes[2 * k + 1], axes[-2], axes[-1]]
        draw_traces(pair, tc["time"], tc, du, start_angle(m, result.parameters))
        pair[0].set_ylabel(f"{name}: {pair[0].get_ylabel()}")
        pair[1].set_ylabel(f"{name}: {pair[1].get_ylabel()}")
        target_ax = pair[1] if m.target.kind == "speed" else pair[0]
        unit = du["speed"] if m.target.kind == "speed" else du["position"]
        target_ax.axhline(from_si(m.target.value, unit), color="grey", ls="--", label=f"{name}'s target")
        target_ax.legend(loc="best")
        if tr.reached:
            for ax in (pair[0], pair[1]):
                ax.axvline(tr.time_to_target, color="grey", ls=":")
    _label_currents(axes[-2], axes[-1], result)
    _shade_brownouts(axes, result)
    reached = [f"{n} {r.transient.time_to_target:.4g} s" for n, r in result.targets.items() if r.transient.reached]
    axes[0].set_title(f"{result.mechanism.name}: " + (", ".join(reached) if reached else "no target reached"))
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def _label_currents(ax, bus_ax, result: SeveralResult) -> None:
    """draw_traces labels each target's lines 'per motor' and 'supply (battery)': say whose,
    and keep one battery line and one bus line (the longest run's: every target's are the
    same battery's, up to its own time)."""
    drawn = [n for n, r in result.targets.items() if len(r.transient.traces.get("time", []))]
    if not drawn:
        return
    lines, buses = ax.get_lines(), bus_ax.get_lines()
    longest = max(range(len(drawn)), key=lambda k: result.targets[drawn[k]].transient.traces["time"][-1])
    for k, name in enumerate(drawn):
        lines[2 * k].set_label(f"{name}: per motor")
        if k == longest:
            lines[2 * k + 1].set_label("battery (all controllers)")
        else:
            lines[2 * k + 1].remove()
            buses[k].remove()
    ax.legend(loc="best")


def _shade_brownouts(axes, result: SeveralResult) -> None:
    """Where a supply's controllers were off ([brownout]): shaded on every axis, labelled on the bus's."""
    ends = [r.transient.traces["time"][-1] for r in result.targets.values() if len(r.transient.traces.get("time", []))]
    labelled = False
    for name, s in result.supplies.items():
        for b in s.brownouts or []:
            end = b.end if b.end is not None else max(ends, default=b.start)
            for ax in axes:
                ax.axvspan(b.start, end, color="C3", alpha=0.15, lw=0,
                           label=None if labelled or ax is not axes[-1] else f"{name}: outputs off (brownout)")
            labelled = True
    if labelled:
        axes[-1].legend(loc="best")
