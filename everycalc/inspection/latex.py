"""The readable model as LaTeX: ``inspect --latex`` and the notebooks' ``_repr_latex_``.

Names are subscripted by where they live: ``motor.i_each`` is i with subscript
"motor, each", ``motor.flange.w`` is omega with subscript "motor.flange", a
derivative is a dot.  Every line is one ``lhs &= rhs`` of an aligned environment,
and each renders on its own in matplotlib's mathtext (the tests check it).
"""
from __future__ import annotations

from .equations import Readable, readable
from .expr import ZERO, Expr, Style, _number, render, split

GREEK = {"tau": r"\tau", "phi": r"\varphi", "w": r"\omega", "mu": r"\mu", "eta": r"\eta"}
FUNCTIONS = {"cos": r"\cos", "sin": r"\sin", "tan": r"\tan", "exp": r"\exp", "log": r"\log", "tanh": r"\tanh"}


def _rm(s: str) -> str:
    return r"\mathrm{" + s.replace("_", r"\_") + "}"


def name_latex(n: str) -> str:
    if n.startswith("der(") and n.endswith(")"):
        inner = name_latex(n[4:-1])
        base, _, sub = inner.partition("_")
        return rf"\dot{{{base}}}" + (f"_{sub}" if sub else "")
    path, _, var = n.rpartition(".")
    head, _, rest = var.partition("_")
    if head in GREEK or len(head) == 1:
        symbol = GREEK.get(head, head)
        sub = ",".join(s for s in (path, rest) if s)
    else:
        symbol, sub = _rm(var), path
    return symbol + (f"_{{{_rm(sub)}}}" if sub else "")


class LatexStyle(Style):
    times = r" \, "

    def name(self, n: str) -> str:
        return name_latex(n)

    def number(self, v: float) -> str:
        s = _number(v)
        if "e" in s:
            mant, exp = s.split("e")
            return (rf"{mant} \times " if mant != "1" else "") + f"10^{{{int(exp)}}}"
        return s

    def call(self, fn: str, args: list[str]) -> str:
        if fn == "sqrt":
            return rf"\sqrt{{{', '.join(args)}}}"
        head = FUNCTIONS.get(fn, r"\operatorname{" + fn + "}")
        return head + r"\left(" + ", ".join(args) + r"\right)"

    def paren(self, s: str) -> str:
        return rf"\left({s}\right)"

    def divide(self, a: Expr, b: Expr, go) -> str:
        return rf"\frac{{{go(a, 0)}}}{{{go(b, 0)}}}"

    def power(self, a: Expr, b: Expr, go) -> str:
        return f"{{{go(a, 5)}}}^{{{go(b, 0)}}}"


LATEX = LatexStyle()


def latex(e: Expr) -> str:
    return render(e, LATEX)


def equation_latex(res: Expr) -> str:
    lhs, rhs = split(res)
    return f"{latex(lhs)} &= {latex(rhs) if rhs is not ZERO else '0'}"


def _flat_rows(dae, r: Readable) -> list[str]:
    rows = [r"&\text{flat system: bound parameters, aliases, assignments in a computing order}"]
    rows += [f"{name_latex(b.target)} &:= {latex(b.expr)}" for b in r.bound]
    for cls in r.aliases:
        (_, first), rest = cls[0], cls[1:]
        rows.append(f"{name_latex(first)} &= " + " = ".join(("-" if s < 0 else "") + name_latex(n) for s, n in rest))
    rows += [f"{name_latex(a.target)} &:= {latex(a.expr)}" for a in r.assignments]
    rows.append(r"&\text{derivatives}")
    rows += [f"{name_latex(d.target)} &= {latex(d.expr)}" for d in r.derivatives]
    if r.residuals:
        rows.append(r"&\text{residuals, zero at the algebraic unknowns}")
        rows += [f"0 &= {latex(x.expr)}" for x in r.residuals]
    return rows


def _aligned(rows: list[str]) -> str:
    return "\\begin{aligned}\n" + " \\\\\n".join(rows) + "\n\\end{aligned}"


def dae_latex(dae) -> str:
    """The flat system as one aligned environment."""
    return _aligned(_flat_rows(dae, readable(dae)))


def mechanism_latex(mech) -> str:
    """The components' equations as written, the connections', then the flat system."""
    r = readable(mech.dae)
    rows = []
    for comp in mech.system.components.values():
        rows.append(rf"&\text{{{comp.name} ({type(comp).__name__})}}")
        rows += [equation_latex(e) for e, origin in r.written if origin == comp.name]
    rows.append(r"&\text{connections}")
    rows += [equation_latex(e) for e, origin in r.written if origin.startswith("connect(")]
    return _aligned(rows + _flat_rows(mech.dae, r))
