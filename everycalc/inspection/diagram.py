"""A diagram of the connected system: components as labelled boxes, connections as
lines coloured by domain (``inspect --diagram PNG``).

Components are laid out in columns by their distance, through connections, from
the first one (the battery), so the power flows left to right; a connection of
more than two ports meets at a junction dot.  Each box and line carries a ``gid``
("component:NAME", "connection:K:PORT") so a test can count what was drawn.
"""
from __future__ import annotations

from collections import deque
from pathlib import Path

from ..output import save_figure

COLOURS = {"pin": "tab:red", "rotational": "tab:blue", "translational": "tab:green"}
DOMAIN = {"pin": "electrical", "rotational": "rotational", "translational": "translational"}
BOX_W, BOX_H, COL, ROW = 2.9, 0.9, 3.9, 1.6


def _columns(system) -> dict[str, tuple[int, int]]:
    """Component -> (column, row): breadth-first from the first component."""
    names = list(system.components)
    near = {n: [] for n in names}
    for ports in system.connections:
        owners = [p.owner for p in ports]
        for a in owners:
            near[a] += [b for b in owners if b != a]
    col: dict[str, int] = {}
    for root in names:
        if root in col:
            continue
        col[root] = 0 if not col else max(col.values()) + 1
        queue = deque([root])
        while queue:
            n = queue.popleft()
            for m in near[n]:
                if m not in col:
                    col[m] = col[n] + 1
                    queue.append(m)
    # In each column the best-connected first, so the power path stays on one row.
    rows: dict[int, int] = {}
    out = {}
    for n in sorted(names, key=lambda n: (col[n], -len(near[n]), names.index(n))):
        out[n] = (col[n], rows.get(col[n], 0))
        rows[col[n]] = rows.get(col[n], 0) + 1
    return out


def draw(mech):
    """The figure (matplotlib), not yet saved."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import FancyBboxPatch

    system = mech.system
    place = _columns(system)
    centre = {n: (c * COL, -r * ROW) for n, (c, r) in place.items()}
    ncol = max(c for c, _ in place.values()) + 1
    nrow = max(r for _, r in place.values()) + 1
    fig, ax = plt.subplots(figsize=(1.2 + 2.2 * ncol, 1.6 + 1.1 * nrow))
    for n, comp in system.components.items():
        x, y = centre[n]
        ax.add_patch(FancyBboxPatch((x - BOX_W / 2, y - BOX_H / 2), BOX_W, BOX_H, boxstyle="round,pad=0.05",
                                    facecolor="white", edgecolor="black", linewidth=1.2, gid=f"component:{n}"))
        ax.text(x, y, f"{n}\n({type(comp).__name__})", ha="center", va="center", fontsize=8)

    # Where each port sits: on the side of its box that faces what it connects to.
    sides: dict[tuple[str, str], str] = {}
    for ports in system.connections:
        for p in ports:
            others = [centre[q.owner][0] for q in ports if q.owner != p.owner]
            dx = sum(others) / len(others) - centre[p.owner][0]
            sides[(p.owner, p.name)] = "right" if dx > 0 else "left" if dx < 0 else "bottom"
    anchor = {}
    for n in system.components:
        for side in ("left", "right", "bottom"):
            on = [k for k, s in sides.items() if k[0] == n and s == side]
            for i, key in enumerate(on):
                f = (i + 1) / (len(on) + 1)
                x, y = centre[n]
                anchor[key] = {"left": (x - BOX_W / 2, y + BOX_H / 2 - f * BOX_H),
                               "right": (x + BOX_W / 2, y + BOX_H / 2 - f * BOX_H),
                               "bottom": (x - BOX_W / 2 + f * BOX_W, y - BOX_H / 2)}[side]
    for k, ports in enumerate(system.connections):
        colour = COLOURS[ports[0].kind]
        ends = [anchor[(p.owner, p.name)] for p in ports]
        if len(ports) == 2:
            segments = [(ends[0], ends[1], ports[1])]
        else:
            hub = (sum(e[0] for e in ends) / len(ends), sum(e[1] for e in ends) / len(ends) - 0.35)
            ax.plot(*hub, "o", color=colour, markersize=4)
            segments = [(e, hub, p) for e, p in zip(ends, ports)]
        for (x0, y0), (x1, y1), p in segments:
            ax.add_line(Line2D([x0, x1], [y0, y1], color=colour, linewidth=1.6,
                               gid=f"connection:{k}:{p.owner}.{p.name}"))
        for p, (x, y) in zip(ports, ends):
            ax.text(x, y + 0.08, p.name, fontsize=6, ha="center", va="bottom", color=colour)
    present = {ports[0].kind for ports in system.connections}
    fig.legend(handles=[Line2D([], [], color=c, label=DOMAIN[k]) for k, c in COLOURS.items() if k in present],
               loc="lower center", ncol=3, fontsize=7, frameon=False)
    ax.set_xlim(-COL / 2, (ncol - 0.5) * COL)
    ax.set_ylim(-(nrow - 0.5) * ROW - 0.4, ROW / 2)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(mech.name, fontsize=10)
    fig.tight_layout()
    return fig


def save_diagram(mech, path: str | Path) -> None:
    save_figure(draw(mech), path, dpi=130)
