"""Results of the design studies for people and programs: tables in the file's
units, SI JSON (null where a figure does not exist), CSV and plots."""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from .mechanism import Mechanism
from .output import atomic_write, pyplot, save_figure
from .report import draw_traces, start_angle
from .units import from_si, unit_factor

# The SI unit of a parameter -> the display unit key of Mechanism.display_units
_SHOWN = {"m": "position", "N": "force", "m/s": "speed"}


def display_unit(mech: Mechanism, name: str) -> tuple[str, float]:
    """The unit a parameter is shown in ("" for a dimensionless one) and its size in SI:
    the file's where it used one (in, lbf) for a linear mechanism's lengths, forces and
    speeds, else SI."""
    unit = mech.dae.unit_of(name)
    key = _SHOWN.get(unit)
    if key and mech.kind == "linear" and mech.display_units.get(key) not in (None, unit):
        du = mech.display_units[key]
        return du, unit_factor(du)
    return ("" if unit in ("", "1") else unit), 1.0


def shown(mech: Mechanism, name: str, value: float | None) -> str:
    """A parameter value in the file's units where it used them (in, lbf), else SI."""
    if value is None or not math.isfinite(value):
        return "-"
    unit, size = display_unit(mech, name)
    if size != 1.0:
        return f"{from_si(value, unit):.6g} {unit}"
    return f"{value:.6g}" + (f" {unit}" if unit else "")


def per(unit: str) -> str:
    """'s/in', 's/(N*m)', 's' for a dimensionless parameter."""
    if not unit:
        return "s"
    return f"s/{unit}" if unit.isalpha() else f"s/({unit})"


def clean(x):
    """JSON-safe: NaN and inf to null, numpy to Python, recursively."""
    if isinstance(x, dict):
        return {k: clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [clean(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


def _table(title: str, rows) -> str:
    width = max(len(k) for k, _ in rows) + 2
    return "\n".join([title] + [f"  {k:<{width}}{v}" for k, v in rows])


# -- optimize --------------------------------------------------------------------------------
def optimum_table(mech: Mechanism, o) -> str:
    rows = []
    for n, v in o.optimal.items():
        lo, hi = o.bounds[n]
        rows.append((f"{n} (best)", shown(mech, n, v) + ("  [on a bound]" if n in o.on_bound else "")))
        rows.append((f"{n} (file)", shown(mech, n, o.baseline[n])))
        rows.append((f"{n} bounds", f"{shown(mech, n, lo)} .. {shown(mech, n, hi)}"))
    t0 = o.baseline["time_to_target"]
    rows.append(("time to target (best)", f"{o.time_to_target:.6g} s" if o.reached else f"not reached: {o.reason}"))
    rows.append(("time to target (file)", f"{t0:.6g} s" if t0 is not None else "not reached"))
    rows.append(("optimiser iterations", f"{o.iterations} (IPOPT), {o.evaluations} runs"))
    lines = _table(f"{mech.name}: best design for time to target", rows)
    return lines + "".join(f"\n  note: {n}" for n in o.notes)


def min_time_table(mech: Mechanism, r) -> str:
    rows = [("minimum time, rest to rest", f"{r.min_time:.6g} s" if r.reached else f"none: {r.reason}"),
            ("time to target at full duty", f"{r.time_to_target_full_duty:.6g} s"
             if r.time_to_target_full_duty is not None else "-"),
            ("on half the intervals", f"{r.coarse_min_time:.6g} s" if r.coarse_min_time is not None else "-"),
            ("intervals, IPOPT iterations", f"{r.intervals}, {r.iterations}")]
    du = mech.display_units["position"]
    lines = _table(f"{mech.name}: minimum-time motion, rest to rest over {mech.target.key} "
                   f"{from_si(mech.target.value, du):.6g} {du}", rows)
    return lines + "".join(f"\n  note: {n}" for n in r.notes)


# -- sensitivity -------------------------------------------------------------------------------
def sensitivity_table(mech: Mechanism, s) -> str:
    """Ranked by the relative sensitivity of the time; each dT/dp per the unit its
    parameter's value is shown in (a radius shown as 1 in: s/in)."""
    lines = [f"{mech.name}: sensitivities at the file's values"]
    lines.append(f"  time to target {s.time_to_target:.6g} s" if s.time_to_target is not None
                 else f"  time to target: not reached: {s.reason}")
    if s.loaded_speed:
        lines.append(f"  loaded speed   {from_si(s.loaded_speed, mech.display_units['speed']):.6g} "
                     f"{mech.display_units['speed']}")
    lines.append(f"  {'parameter':<30}{'value':>16}{'dT/dp':>22}{'%/% time':>11}{'%/% speed':>11}")
    rel = s.relative or {}
    order = sorted(s.listed, key=lambda n: -abs(rel.get(n) or 0.0))
    by_file = mech.file_names()  # a parameter the file set by another key is shown by that key
    for n in order:
        key, scale = by_file.get(n, (n, 1.0))
        unit, size = display_unit(mech, key)
        # parameter = scale * key: the key's value is value/scale, and dT/d(key) = scale * dT/dp
        dt = s.d_time_to_target[n] * scale * size if s.d_time_to_target else None
        rs = (s.relative_loaded_speed or {}).get(n)
        lines.append(f"  {key:<30}{shown(mech, key, s.values[n] / scale):>16}"
                     f"{'-' if dt is None else f'{dt + 0.0:.4g} {per(unit)}':>22}"
                     f"{'-' if n not in rel else f'{rel[n]:.4g}':>11}"
                     f"{'-' if rs is None else f'{rs:.4g}':>11}")
    return "\n".join(lines + [f"  note: {n}" for n in s.notes])


# -- sweep -------------------------------------------------------------------------------------
def sweep_json(mech: Mechanism, r) -> dict:
    f = r.figures
    return clean({"vary": {a.name: a.values for a in r.axes},
                  "time_to_target": f["time_to_target"], "reached": r.reached,
                  "loaded_speed": f["loaded_speed"], "peak_current": f["peak_current"],
                  "peak_supply_current": f["peak_supply_current"], "min_bus_voltage": f["min_bus_voltage"],
                  "best": r.best})


def sweep_table(mech: Mechanism, r) -> str:
    f = r.figures
    du = mech.display_units
    lines = [f"{mech.name}: sweep over {' x '.join(f'{a.name} ({len(a.values)})' for a in r.axes)}"]
    head = "".join(f"{a.name:>22}" for a in r.axes)
    lines.append(f"  {head}{'time [s]':>12}{'loaded ' + du['speed']:>16}{'peak A':>10}{'supply A':>10}{'bus V':>8}")
    shape = r.reached.shape
    for index in np.ndindex(*shape):
        vals = "".join(f"{shown(mech, a.name, a.values[i]):>22}" for a, i in zip(r.axes, index))
        t = f["time_to_target"][index]
        speed = from_si(f["loaded_speed"][index], du["speed"])
        cells = ((t, ".6g", 12), (speed, ".5g", 16), (f["peak_current"][index], ".4g", 10),
                 (f["peak_supply_current"][index], ".4g", 10), (f["min_bus_voltage"][index], ".4g", 8))
        # '-' where a figure does not exist (a run the budget stopped: no peaks), as solve prints it
        lines.append(f"  {vals}" + "".join(f"{'-' if not np.isfinite(v) else format(v, spec):>{w}}"
                                           for v, spec, w in cells))
    if r.best:
        at = ", ".join(f"{a.name} = {shown(mech, a.name, r.best[a.name])}" for a in r.axes)
        lines.append(f"  best: {r.best['time_to_target']:.6g} s at {at}")
    else:
        first = next((x for x in r.reasons.ravel() if x), None)
        lines.append(f"  no point reaches the target ({first})")
    return "\n".join(lines)


def write_sweep_csv(mech: Mechanism, r, path: str | Path) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    unit_of = mech.dae.unit_of
    speed = "m/s" if mech.kind == "linear" else "rad/s"
    w.writerow([f"{a.name} [{unit_of(a.name)}]" for a in r.axes]
               + ["time_to_target [s]", "reached", f"loaded_speed [{speed}]", "peak_current [A]",
                  "peak_supply_current [A]", "min_bus_voltage [V]"])
    f = r.figures
    for index in np.ndindex(*r.reached.shape):
        vals = [repr(float(a.values[i])) for a, i in zip(r.axes, index)]
        figs = [f[k][index] for k in ("time_to_target",)]
        w.writerow(vals + ["" if not np.isfinite(figs[0]) else repr(float(figs[0])), str(bool(r.reached[index])).lower()]
                   + ["" if not np.isfinite(f[k][index]) else repr(float(f[k][index]))
                      for k in ("loaded_speed", "peak_current", "peak_supply_current", "min_bus_voltage")])
    atomic_write(path, lambda tmp: Path(tmp).write_text(buf.getvalue()))


# -- plots -------------------------------------------------------------------------------------
def _axis_values(mech: Mechanism, name: str, values):
    """An axis's values and label in the unit display_unit gives the parameter."""
    unit, size = display_unit(mech, name)
    values = np.asarray(values, dtype=float)
    if size != 1.0:
        values = np.array([from_si(v, unit) for v in values])
    return values, f"{name}" + (f" [{unit}]" if unit else "")


def is_geometric(values) -> bool:
    """Whether a grid's values are spaced by a constant ratio (``:log``, or any three or more
    such values given from Python): its axis is then drawn on a log scale, where its points
    stand evenly.  Equal ratios to 1e-6, so a count grid rounded to 9 digits still counts;
    two points are a straight line either way and stay linear."""
    v = np.asarray(values, dtype=float)
    if len(v) < 3 or not np.all(v > 0):
        return False
    ratios = v[1:] / v[:-1]
    return bool(abs(ratios[0] - 1) > 1e-6 and np.allclose(ratios, ratios[0], rtol=1e-6, atol=0))


def _log_scale(ax, which: str) -> None:
    """A log scale on ax's ``which`` ("x" or "y") axis with its ticks as plain numbers
    (3, 4, 6, 10, 20), the steps between decades labelled over a decade and a half or less."""
    from matplotlib.ticker import LogFormatter

    class Plain(LogFormatter):  # LogFormatter picks the ticks to label; each is then written plain
        def _num_to_string(self, x, vmin, vmax):  # (its own writes 0.3 as '3e-01')
            return f"{x:g}"
    getattr(ax, f"set_{which}scale")("log")
    axis = getattr(ax, f"{which}axis")
    axis.set_major_formatter(Plain(labelOnlyBase=False))
    axis.set_minor_formatter(Plain(labelOnlyBase=False, minor_thresholds=(1.5, 0.5)))


def _cell_edges(v, geometric: bool):
    """The edges of a heat map's cells around the grid values v: midway between two, in
    the axis's own scale (geometric means on a log axis), as far beyond the ends."""
    u = np.log(v) if geometric else np.asarray(v, dtype=float)
    mid = 0.5 * (u[1:] + u[:-1])
    edges = np.concatenate([[2 * u[0] - mid[0]], mid, [2 * u[-1] - mid[-1]]])
    return np.exp(edges) if geometric else edges


def _label_inside(ax, cs, margin: float = 0.08) -> None:
    """One label on each contour, at the middle of its longest run of points at least
    ``margin`` of the frame away from its edges, so no label is clipped by the frame
    (matplotlib's own placement put them on the edges, cut in half)."""
    to_axes = ax.transData + ax.transAxes.inverted()
    where = []
    for segments in cs.allsegs:
        best = None
        for seg in segments:
            if len(seg) < 2:
                continue
            inside = np.all((to_axes.transform(seg) > margin) & (to_axes.transform(seg) < 1 - margin), axis=1)
            runs = np.split(np.arange(len(seg)), np.flatnonzero(np.diff(inside.astype(int))) + 1)
            for run in runs:
                if inside[run[0]] and (best is None or len(run) > len(best[1])):
                    best = (seg, run)
        if best is not None:
            seg, run = best
            where.append(tuple(seg[run[len(run) // 2]]))
    if where:
        ax.clabel(cs, fontsize=7, fmt="%.3g", manual=where, inline=True)


def plot_sweep(mech: Mechanism, r, path) -> None:
    """The figure of sweep_figure written to ``path`` (its suffix names the format)."""
    save_figure(sweep_figure(mech, r), path)


def sweep_figure(mech: Mechanism, r):
    """Time to target against the parameter with the best point marked; for two,
    a heat map with contours.  A geometric grid is drawn on a log axis."""
    plt = pyplot()
    t = r.figures["time_to_target"]
    if len(r.axes) == 1:
        x, label = _axis_values(mech, r.axes[0].name, r.axes[0].values)
        fig, ax = plt.subplots(figsize=(7, 4.5))
        if is_geometric(x):
            _log_scale(ax, "x")
        ax.plot(x, t, lw=1.5)
        if r.best:
            ax.plot(x[r.best["index"][0]], r.best["time_to_target"], "o", color="C3",
                    label=f"best: {r.best['time_to_target']:.4g} s")
            ax.legend(loc="best")
        ax.set_xlabel(label)
        ax.set_ylabel("time to target [s]")
    else:
        x, xl = _axis_values(mech, r.axes[0].name, r.axes[0].values)
        y, yl = _axis_values(mech, r.axes[1].name, r.axes[1].values)
        fig, ax = plt.subplots(figsize=(7, 5.5))
        log_x, log_y = is_geometric(x), is_geometric(y)
        # The first parameter on the vertical axis, the second on the horizontal.
        for which, log in (("x", log_y), ("y", log_x)):
            if log:
                _log_scale(ax, which)
        if min(len(x), len(y)) > 1:  # cells edged in the axes' own scales, the frame on their edges
            cells = (_cell_edges(y, log_y), _cell_edges(x, log_x))
            mesh = ax.pcolormesh(*cells, np.ma.masked_invalid(t), shading="flat", cmap="viridis_r")
            ax.set_xlim(cells[0][0], cells[0][-1])
            ax.set_ylim(cells[1][0], cells[1][-1])
        else:
            mesh = ax.pcolormesh(y, x, np.ma.masked_invalid(t), shading="auto", cmap="viridis_r")
        fig.colorbar(mesh, ax=ax, label="time to target [s]")
        if np.isfinite(t).sum() > 3 and min(t.shape) > 1:
            cs = ax.contour(y, x, np.ma.masked_invalid(t), colors="white", linewidths=0.7)
            _label_inside(ax, cs)
        if r.best:
            i, j = r.best["index"]
            ax.plot(y[j], x[i], "*", ms=14, color="C3", label=f"best: {r.best['time_to_target']:.4g} s")
            ax.legend(loc="best")
        ax.set_xlabel(yl)
        ax.set_ylabel(xl)
    ax.set_title(f"{mech.name}: time to target")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def plot_min_time(mech: Mechanism, r, path) -> None:
    """The minimum-time trajectory: position, speed, duty, currents, bus voltage."""
    plt = pyplot()
    tr, du = r.trajectory, mech.display_units
    t = tr["time"]
    fig, axes = plt.subplots(5, 1, figsize=(7, 10), sharex=True)
    draw_traces(axes, t, tr, du, start_angle(mech))  # the duty on the third axes, between speed and currents
    axes[2].step(t, tr["duty_cycle"], where="pre")
    axes[2].set_ylabel("duty cycle")
    axes[2].set_ylim(-1.1, 1.1)
    axes[0].set_title(f"{mech.name}: minimum time, rest to rest, {r.min_time:.4g} s\n"
                      f"(at full duty the target is passed after {r.time_to_target_full_duty:.4g} s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
