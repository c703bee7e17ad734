"""The flat system's structure: incidence, block-triangular order, differential index.

The system IDAS solves is F(der(x), x, z) = 0: the derivative equations
``der(x) - ode(x, z, p)`` and the residuals ``alg(x, z, p)``, with x known.  Its
unknowns are der(x) and z; CasADi's ``Sparsity.btf`` (Dulmage-Mendelsohn) orders
them into blocks, each solved after the ones before it: the algebraic loops
first (z from x), then one explicit derivative each.  The index of this
semi-explicit form is 0 with no z, and 1 when d(alg)/dz is nonsingular (one
differentiation of alg gives der(z)); flatten refuses anything higher.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .equations import readable
from .expr import wrap_line


def structure(dae, z0: np.ndarray | None = None) -> dict:
    """The structure as ``inspect --structure --json`` prints it; ``z0`` (consistent z at
    the start) adds d(alg)/dz's values there and their condition number."""
    r = readable(dae)
    nx, nz = len(dae.x), len(dae.z)
    equations = [d.text() for d in r.derivatives] + [x.text() for x in r.residuals]
    unknowns = [f"der({n})" for n in dae.x_names] + dae.z_names
    rows_z = ca.jacobian(ca.vertcat(dae.odes, dae.algs), dae.zs).sparsity() if nz else None
    pairs = [(i, i) for i in range(nx)]
    if nz:
        pairs += [(i, nx + j) for i, j in zip(*rows_z.get_triplet())]
    sp = ca.Sparsity.triplet(nx + nz, nx + nz, [p[0] for p in pairs], [p[1] for p in pairs])
    nb, rowperm, colperm, rowblock, colblock, _, _ = sp.btf()
    blocks = [{"unknowns": [unknowns[colperm[c]] for c in range(colblock[k], colblock[k + 1])],
               "equations": [equations[rowperm[i]] for i in range(rowblock[k], rowblock[k + 1])]}
              for k in range(nb)]
    states_read = ca.jacobian(ca.vertcat(dae.odes, dae.algs), dae.xs).sparsity()
    out = {
        "index": 0 if nz == 0 else 1,
        "blocks": blocks,
        "incidence": {"equations": equations, "unknowns": unknowns, "pairs": sorted([list(p) for p in pairs])},
        "states_read": {"states": dae.x_names, "pairs": sorted([list(p) for p in zip(*states_read.get_triplet())])},
    }
    if nz == 0:
        out["index_reason"] = "no algebraic unknowns: der(x) = ode(x, p) is an ODE"
        return out
    jac = ca.jacobian(dae.algs, dae.zs)
    rank = ca.sprank(jac.sparsity())
    out["jacobian_alg_z"] = {"rows": [x.text() for x in r.residuals], "columns": dae.z_names,
                             "pairs": sorted([list(p) for p in zip(*jac.sparsity().get_triplet())]),
                             "structural_rank": int(rank)}
    reason = (f"der(x) is explicit and d(alg)/dz ({nz}x{nz}) has structural rank {rank}, so one "
              "differentiation of the residuals gives der(z)")
    if z0 is not None:
        values = np.array(ca.Function("J", [dae.xs, dae.zs, dae.ps], [jac])(dae.x0, z0, dae.parameters()))
        cond = float(np.linalg.cond(values))
        out["jacobian_alg_z"] |= {"at_start": values.tolist(), "condition_at_start": cond}
        reason += f"; at the start it is nonsingular (condition number {cond:.3g})"
        if not np.isfinite(cond) or cond > 1e14:
            out["index"] = None
            reason = f"d(alg)/dz is singular at the start (condition number {cond:.3g}): the index there is above 1"
    out["index_reason"] = reason
    return out


def structure_lines(dae, s: dict) -> list[str]:
    """The text ``inspect --structure`` prints."""
    inc = s["incidence"]
    eqs, unk = inc["equations"], inc["unknowns"]
    out = [f"{dae.name}: structure of the flat system F(der(x), x, z) = 0, the states "
           f"({', '.join(dae.x_names)}) known",
           "unknowns:"] + [f"  u{j + 1} {u}" for j, u in enumerate(unk)]
    out.append("equations:")
    out += [s for i, e in enumerate(eqs) for s in wrap_line(f"  e{i + 1} ", e)]
    marks = {tuple(p) for p in inc["pairs"]}
    read = {tuple(p) for p in s["states_read"]["pairs"]}
    head = "      " + " ".join(f"u{j + 1:<3}" for j in range(len(unk))) + " | " + \
        " ".join(f"{n}" for n in dae.x_names)
    out += ["incidence (* an unknown the equation contains; right of |, the states it reads):", head]
    for i in range(len(eqs)):
        row = " ".join(f"{'*' if (i, j) in marks else '.':<4}" for j in range(len(unk)))
        known = " ".join(f"{'*' if (i, k) in read else '.':<{len(n)}}" for k, n in enumerate(dae.x_names))
        out.append(f"  e{i + 1:<3} {row} | {known}".rstrip())
    out.append("block-triangular order (each block solved after those above it):")
    for k, b in enumerate(s["blocks"]):
        what = (f"algebraic loop of {len(b['unknowns'])}" if not b["unknowns"][0].startswith("der(")
                else "explicit")
        labels = ", ".join(f"e{eqs.index(e) + 1}" for e in b["equations"])
        out.append(f"  block {k + 1}: {', '.join(b['unknowns'])} from {labels} ({what})")
    out += wrap_line(f"differential index: {s['index']}: ", s["index_reason"])
    if "jacobian_alg_z" in s:
        j = s["jacobian_alg_z"]
        pat = {tuple(p) for p in j["pairs"]}
        out.append(f"sparsity of d(alg)/dz (rows: the residuals e{len(dae.x) + 1}.., columns: "
                   f"{', '.join(j['columns'])}):")
        for i in range(len(j["rows"])):
            cells = " ".join("*" if (i, k) in pat else "." for k in range(len(j["columns"])))
            vals = ("   at the start: " + ", ".join(f"{v:.6g}" for v in j["at_start"][i])) if "at_start" in j else ""
            out.append(f"  e{len(dae.x) + i + 1:<3} {cells}{vals}")
    return out


def spy_plot(dae, s: dict, path: str) -> None:
    """The incidence in block-triangular order, blocks outlined; the states read in grey."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from ..output import save_figure

    inc = s["incidence"]
    eqs, unk = inc["equations"], inc["unknowns"]
    row_order = [eqs.index(e) for b in s["blocks"] for e in b["equations"]]
    col_order = [unk.index(u) for b in s["blocks"] for u in b["unknowns"]]
    n, nx = len(unk), len(dae.x)
    fig, ax = plt.subplots(figsize=(2.2 + 0.7 * (n + nx), 1.8 + 0.5 * n))
    ri, ci = {r: k for k, r in enumerate(row_order)}, {c: k for k, c in enumerate(col_order)}
    for i, j in inc["pairs"]:
        ax.plot(ci[j], ri[i], "s", color="tab:blue", markersize=12, gid="incidence")
    for i, k in s["states_read"]["pairs"]:
        ax.plot(n + 0.5 + k, ri[i], "s", color="0.6", markersize=10, gid="state")
    start = 0
    for b in s["blocks"]:
        size = len(b["unknowns"])
        ax.add_patch(Rectangle((start - 0.45, start - 0.45), size - 0.1, size - 0.1, fill=False,
                               edgecolor="tab:red", linewidth=1.5, gid="block"))
        start += size
    ax.axvline(n - 0.0, color="0.3", linewidth=0.8)
    ax.set_xticks(list(range(n)) + [n + 0.5 + k for k in range(nx)],
                  [unk[c] for c in col_order] + dae.x_names, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(n), [f"e{r + 1}" for r in row_order], fontsize=8)
    ax.text(n + (nx - 0.5) / 2 + 0.5, -0.55, "states read (known)", ha="center", va="bottom", fontsize=7)
    ax.set_xlim(-0.7, n + nx)
    ax.set_ylim(n - 0.4, -0.6)
    ax.set_title(f"{dae.name}: incidence in block-triangular order (index {s['index']})", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=130)
