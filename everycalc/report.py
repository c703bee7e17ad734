"""Results for people and programs: a table in the file's units, SI JSON, a plot."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .mechanism import Mechanism
from .output import pyplot, save_figure
from .report_supply import note as supply_note
from .report_supply import lower_limit_rows, supply_limit_held
from .simulate.steady_state import SteadyState
from .simulate.two_bodies import wheel_speed_function
from .simulate.transient import Transient
from .units import from_si


@dataclass
class Result:
    """What ``everycalc.solve`` answers, SI: the steady-state figures (``SteadyState``:
    speeds in m/s or rad/s, loads in N or N*m, currents in A per motor) and the transient
    from rest to the target (``Transient``: the time in s, peaks in A, the bus in V; its
    ``reached`` False and ``reason`` where the target is not reached), at ``parameters``."""
    mechanism: Mechanism
    steady_state: SteadyState
    transient: Transient
    # The parameter vector solved at (None: the file's); the notes read the battery's resistance from it.
    parameters: np.ndarray | None = None

    def parameter(self, name: str) -> float | None:
        dae = self.mechanism.dae
        if name not in dae.p_names:
            return None
        p = dae.parameters() if self.parameters is None else self.parameters
        return float(p[dae.p_names.index(name)])


# A battery current past this, with no battery resistance given, gets RESISTANCE_NOTE.
HIGH_SUPPLY_CURRENT = 100.0
# The typical figure: WPILib's BatterySim.calculateDefaultBatteryLoadedVoltage uses 12 V and
# 0.020 ohm ("most batteries are at or below 20 milliohms"), wpilibj/src/main/java/edu/wpi/
# first/wpilibj/simulation/BatterySim.java in allwpilib.
RESISTANCE_NOTE = ("no battery resistance is given, so the bus stays at the battery's EMF while the battery "
                   "delivers up to {current:.4g} A; a real one sags under that: WPILib's BatterySim takes 0.02 ohm "
                   "as typical (\"most batteries are at or below 20 milliohms\"); add [battery] resistance = "
                   "\"0.02 ohm\"")


def notes(result: Result) -> list[str]:
    """What the figures alone do not say (a brownout, an ill-conditioned time, a bus
    that cannot sag), as the table and the JSON both give them."""
    out = list(result.steady_state.notes) + list(result.transient.notes) + supply_note(supply_limit_held(result))
    peak = result.transient.peak_supply_current
    if result.parameter(result.mechanism.supply.resistance) == 0 and peak is not None and peak > HIGH_SUPPLY_CURRENT:
        out.append(RESISTANCE_NOTE.format(current=peak))
    return out


def si_units(mech: Mechanism) -> dict[str, str]:
    """The SI unit of every figure in the JSON output."""
    lin = mech.kind == "linear"
    speed, load, pos = ("m/s", "N", "m") if lin else ("rad/s", "N*m", "rad")
    units = {"free_speed": speed, "free_speed_nominal": speed, "loaded_speed": speed,
             "loaded_current": "A", "stall_load": load, "traction_limited_current": "A",
             "time_to_target": "s", "final_speed": speed, "peak_current": "A",
             "peak_supply_current": "A", "min_bus_voltage": "V",
             "target": speed if mech.target.kind == "speed" else pos}
    slc = {"adjusted_speed": speed} if lin else {}  # JVN's SLC: a drivetrain's figure only (null otherwise)
    wheel = {"final_wheel_speed": speed, "peak_slip_speed": speed} if wheel_speed_function(mech) is not None else {}
    return units | slc | wheel | ({"arm": "rad"} if _has_arm(mech) else {})


def _has_arm(mech: Mechanism) -> bool:
    return start_angle(mech) is not None


def arm_angles(result: Result) -> tuple[float, float | None] | None:
    """An arm's angle above horizontal at the start and at a position target (rad);
    None without an arm.  The target angle is the travel from the start."""
    start = result.steady_state.arm_start_angle
    if start is None:
        return None
    m = result.mechanism
    return start, start + m.target.value if m.target.kind == "position" else None


def _supply_limit(result: Result) -> dict:
    """transient.supply_limit, for a mechanism with a supply current limit only."""
    held = supply_limit_held(result)
    return {} if held is None else {"supply_limit": held}


def to_json(result: Result) -> dict:
    """SI figures; null where a figure does not apply (an arm's adjusted speed: JVN's SLC
    is a drivetrain's figure).  Several targets: report_several.to_json."""
    if not isinstance(result, Result):  # several targets: it says itself (report_several.py)
        return result.to_json()
    m = result.mechanism

    def clean(d):
        return {k: None if v is None or (isinstance(v, float) and not math.isfinite(v))
                else (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v)
                for k, v in d.items()}
    angles = arm_angles(result)
    return {
        "name": m.name, "kind": m.kind, "units": si_units(m),
        "target": {m.target.key: m.target.value},
        # The target angle is travel from the start; these are the arm's angles above horizontal.
        **({"arm": clean({"angle_at_start": angles[0], "angle_at_target": angles[1]})} if angles else {}),
        "steady_state": clean(result.steady_state.as_dict()),
        "transient": clean(result.transient.as_dict()) | _supply_limit(result),
        "notes": notes(result),
    }


def _fmt(value, unit: str, si_unit: str) -> str:
    if value is None:
        return "-"
    shown = from_si(value, unit) if unit != si_unit else value
    return f"{shown:.5g} {unit}"


# How the table names what caps the stall load (SteadyState.stall_load_by).
CAPPED_BY = {"motors": "the motors' stall", "current_limit": "the current limit", "traction": "traction"}


def table(result: Result) -> str:
    if not isinstance(result, Result):  # several targets: it says itself (report_several.py)
        return result.table()
    m, ss, tr = result.mechanism, result.steady_state, result.transient
    du = m.display_units
    lin = m.kind == "linear"
    spd, load, pos = (du["speed"], du["force"], du["position"])
    si_spd, si_load, si_pos = ("m/s", "N", "m") if lin else ("rad/s", "N*m", "rad")
    tgt_unit, tgt_si = (spd, si_spd) if m.target.kind == "speed" else (pos, si_pos)
    emf, nominal_v = result.parameter(m.supply.emf), result.parameter(m.motor.nominal_voltage)
    transient_head = f"Transient from rest to {m.target.key} {_fmt(m.target.value, tgt_unit, tgt_si)}"
    angles = arm_angles(result)
    if angles and m.target.kind == "position":
        transient_head += " of travel"
    rows = [
        (f"Steady state (battery {emf:g} V)", None),
        ("free speed", _fmt(ss.free_speed, spd, si_spd)),
        # The library's figure, where the battery is at another voltage (at the same, it is the row above).
        *([(f"free speed at the motor's {nominal_v:g} V", _fmt(ss.free_speed_nominal, spd, si_spd))]
          if emf != nominal_v else []),
        # JVN's speed loss constant is a drivetrain's figure: an arm's table has no such row.
        *([(f"adjusted speed (SLC {m.speed_loss_constant:g})", _fmt(ss.adjusted_speed, spd, si_spd))]
          if ss.adjusted_speed is not None else []),
        ("loaded speed", _fmt(ss.loaded_speed, spd, si_spd)),
        ("current per motor, loaded", _fmt(ss.loaded_current, "A", "A")),
        ("stall load", _fmt(ss.stall_load, load, si_load)),
        *([("stall load capped by", CAPPED_BY[ss.stall_load_by])] if ss.stall_load_by else []),
        ("current per motor at traction limit", _fmt(ss.traction_limited_current, "A", "A")),
        (transient_head, None),
        *([("arm angle at start", _fmt(angles[0], pos, si_pos))] if angles else []),
        *([("arm angle at target", f"{_fmt(angles[1], pos, si_pos)} (travel {_fmt(m.target.value, pos, si_pos)})")]
          if angles and angles[1] is not None else []),
        ("time to target", _fmt(tr.time_to_target, "s", "s") if tr.reached else f"not reached: {tr.reason}"),
        ("final speed", _fmt(tr.final_speed, spd, si_spd)),
        # The drive side a body of its own behind the clamp: its rim runs ahead while it slips.
        *([("final wheel (rim) speed", _fmt(tr.final_wheel_speed, spd, si_spd)),
           ("wheel ahead of the ground by, at most", _fmt(tr.peak_slip_speed, spd, si_spd))]
          if tr.final_wheel_speed is not None else []),
        ("peak current per motor", _fmt(tr.peak_current, "A", "A")),
        ("peak supply current (battery)", _fmt(tr.peak_supply_current, "A", "A")),
        ("minimum bus voltage", _fmt(tr.min_bus_voltage, "V", "V")),
        *([("wheel slipped", slip_row(tr.slip))] if tr.slip is not None else []),
        *([("brownouts (outputs off)" if m.brownout is not None else "bus under 6.75 V (roboRIO 2)",
            brownout_row(tr.brownouts))] if tr.brownouts else []),
        *lower_limit_rows(result),
    ]
    width = max(len(k) for k, v in rows if v is not None) + 2
    lines = [f"{m.name} ({m.kind})"]
    for k, v in rows:
        lines.append(k if v is None else f"  {k:<{width}}{v}")
    lines += [f"  note: {n}" for n in notes(result)]
    return "\n".join(lines)


def slip_row(slip) -> str:
    """The slip intervals in a table cell (the first and the last of many); "never" where it gripped."""
    def one(iv):
        return f"{iv[0]:.4g} s to {f'{iv[1]:.4g} s' if iv[1] is not None else 'the end'}"
    if not slip:
        return "never"
    if len(slip) <= 2:
        return ", ".join(one(iv) for iv in slip)
    return f"{len(slip)} times: the first {one(slip[0])}, the last {one(slip[-1])}"


def brownout_row(brownouts) -> str:
    """The brownouts in a table cell: each interval (the first and the last of many)."""
    def one(b):
        end = f"{b.end:.4g} s" if b.end is not None else "the end"
        return f"{b.start:.4g} s to {end} (lowest {b.min_bus_voltage:.4g} V)"
    if len(brownouts) <= 2:
        return f"{len(brownouts)}: " + ", ".join(one(b) for b in brownouts)
    return f"{len(brownouts)}: the first {one(brownouts[0])}, the last {one(brownouts[-1])}"


def start_angle(mech: Mechanism, p=None) -> float | None:
    """An arm's angle above horizontal at the start (SI) at parameters p (the file's by
    default), or None where the position is not an arm's (it is then the travel from the start)."""
    names = [n for n in mech.dae.p_names if n.endswith(".start_angle")]
    if not names:
        return None
    return float((mech.dae.parameters() if p is None else p)[mech.dae.p_names.index(names[0])])


def _shown_angles(*angles: float) -> list[float]:
    """Angles as a label prints them: one that is rounding next to the others (-90 deg
    plus 90 deg of travel: -1.3e-14 deg) is 0, and never -0."""
    size = max(abs(a) for a in angles)
    return [0.0 if abs(a) <= 1e-9 * size else a + 0.0 for a in angles]


def draw_traces(axes, t, traces, du, start: float | None = None) -> None:
    """Position, speed, the currents and the bus against time on four axes (any others
    in ``axes`` are the caller's), in the display units ``du``.  ``start``: an arm's
    angle at the start (SI): the first axes then show the arm's angle, the travel
    beside it on a second scale."""
    conv = lambda v, u: [from_si(x, u) for x in v]  # noqa: E731
    unit = du["position"]
    if start is None:
        axes[0].plot(t, conv(traces["position"], unit))
        axes[0].set_ylabel(f"position [{unit}]")
    else:
        angle = conv(start + np.asarray(traces["position"]), unit)
        ends = _shown_angles(angle[0], angle[-1])
        axes[0].plot(t, angle, label=f"arm angle: {ends[0]:.4g} to {ends[1]:.4g} {unit}")
        axes[0].set_ylabel(f"arm angle above horizontal [{unit}]")
        offset = from_si(start, unit)
        travel = axes[0].secondary_yaxis("right", functions=(lambda a: a - offset, lambda d: d + offset))
        travel.set_ylabel(f"travel from the start [{unit}]")
    axes[1].plot(t, conv(traces["speed"], du["speed"]))
    axes[1].set_ylabel(f"speed [{du['speed']}]")
    axes[-2].plot(t, traces["motor_current"], label="per motor")
    axes[-2].plot(t, traces["supply_current"], label="supply (battery)")
    axes[-2].set_ylabel("current [A]")
    axes[-2].legend(loc="best")
    axes[-1].plot(t, traces["bus_voltage"])
    axes[-1].set_ylabel("bus voltage [V]")
    axes[-1].set_xlabel("time [s]")


def plot(result: Result, path: str | Path) -> None:
    """Position, speed, currents and bus voltage against time; the target marked.

    Written to a temporary file and renamed, so a failure leaves nothing behind.
    Several targets: report_several.figure.
    """
    if not isinstance(result, Result):  # several targets (report_several.py)
        save_figure(result.figure(), path)
        return
    save_figure(figure(result), path)


def figure(result: Result):
    """The figure ``plot`` writes (a matplotlib Figure)."""
    plt = pyplot()
    m, tr = result.mechanism, result.transient
    du, tc = m.display_units, tr.plotted_traces()
    t = tc["time"]
    fig, axes = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
    start = start_angle(m, result.parameters)  # the run's, which an override may have moved
    draw_traces(axes, t, tc, du, start)
    if "wheel_speed" in tr.traces:   # the wheel a body of its own: its rim speed beside the ground's, sampled
        axes[1].plot(tr.traces["time"], [from_si(v, du["speed"]) for v in tr.traces["wheel_speed"]], ls=":",
                     label="wheel (rim) speed")
        axes[1].plot([], [])  # keep the colours of the lines drawn after it
        axes[1].legend(loc="best")
    target_ax = axes[1] if m.target.kind == "speed" else axes[0]
    unit = du["speed"] if m.target.kind == "speed" else du["position"]
    if start is not None and m.target.kind == "position":  # on the arm's angle: start + travel
        end = from_si(start + m.target.value, unit)
        shown = _shown_angles(end, from_si(start, unit))[0]
        target_ax.axhline(end, color="grey", ls="--",
                          label=f"target: {shown:.4g} {unit} ({from_si(m.target.value, unit):.4g} {unit} of travel)")
    else:
        target_ax.axhline(from_si(m.target.value, unit), color="grey", ls="--", label="target")
    if tr.reached:
        for ax in axes:
            ax.axvline(tr.time_to_target, color="grey", ls=":")
        title = f"{m.name}: target reached at {tr.time_to_target:.4g} s"
    else:
        title = f"{m.name}: target not reached"
    target_ax.legend(loc="best")
    _mark_peaks_between_samples(axes[-2], axes[-1], tr, tc)
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def _mark_peaks_between_samples(current_ax, bus_ax, tr, tc) -> None:
    """The table's peaks are solved between the samples (simulate/extremes/peaks.py): a sharp one,
    a limit letting go, can stand above the run's samples (the Kraken elevator's battery
    current under IDAS: 160 A, its samples' highest 149.5 A).  The plotted traces
    ``tc`` are filled in until they are smooth (simulate/dense.py), which brings them to
    within 0.1% of such a peak on the bundled models; any that still stands apart from
    the plotted curve by more is drawn as a dotted line with its value, so the figure
    and the table agree."""
    if not len(tc["time"]) or tr.peak_current is None:
        return
    marks = ((current_ax, tr.peak_current, max(abs(x) for x in tc["motor_current"]), "C0", "per-motor peak", "A"),
             (current_ax, tr.peak_supply_current, max(abs(x) for x in tc["supply_current"]), "C1", "supply peak", "A"),
             (bus_ax, tr.min_bus_voltage, min(tc["bus_voltage"]), "C0", "lowest", "V"))
    for ax, value, sampled, color, what, unit in marks:
        if abs(value - sampled) > 1e-3 * abs(value):
            ax.axhline(value, color=color, ls=":", lw=1, label=f"{what} {value:.4g} {unit} (between samples)")
            ax.legend(loc="best")
