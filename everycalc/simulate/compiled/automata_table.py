"""A mechanism's automata (hybrid.py) as C for fmu/src/automata.h: the table as data and the
indicator function as CasADi's generated code, one writer for the compiled loop's unit
(compiled/loop.py) and the FMU's sources (fmu/codegen.py), so both switch the same modes
at the same events."""
from __future__ import annotations

import casadi as ca

from ...hybrid import CHAIN, indicator_function, indicator_rate


def indicators(dae, automata, name: str) -> ca.Function:
    """(x, z, p) -> every indicator, one dense column (a sparse output's generated code
    writes only its nonzeros, and the C reads the column whole)."""
    f, _ = indicator_function(dae, automata)
    args = [ca.SX.sym(f.name_in(i), f.size1_in(i), f.size2_in(i)) for i in range(f.n_in())]
    return ca.Function(name, args, [ca.densify(o) for o in f.call(args)])


def indicator_rates(dae, automata, name: str) -> ca.Function:
    """(x, z, p, xdot) -> every indicator's rate along the DAE where the states move at xdot
    (hybrid.indicator_rate, IDAS's rate with xdot the odes), one dense column in the
    indicators' rows: automata.h's hy_hidden reads it at a step's ends, xdot the step's
    first and last stages."""
    f, _ = indicator_function(dae, automata)
    xdot = ca.SX.sym("xdot", dae.xs.numel())
    g = f(dae.xs, dae.zs, dae.ps)
    rate = indicator_rate(dae, g, xdot) if g.numel() else ca.SX(0, 1)
    return ca.Function(name, [dae.xs, dae.zs, dae.ps, xdot], [ca.densify(rate)], {"cse": True})   # loop.py's merge


def _number(x: float) -> str:
    return repr(float(x))


def table_c(dae, automata, name: str) -> str:
    """The C definition of the HyTable ``name`` (with its arrays, static): per automaton the
    mode parameters' indices in p, each mode's values, the initial mode, and the transitions
    (source, target, guard row or -1, the file's dwell, the dwell parameter's index in p or -1
    for a constant dwell, the transition's slot), the rows those of hybrid.indicator_function."""
    _, rows = indicator_function(dae, automata)
    names = dae.p_names
    most = max((len(a.transitions) for a in automata), default=0)
    out = [f'_Static_assert({CHAIN} == HY_CHAIN, "switches at one instant: hybrid.CHAIN");\n'
           f'_Static_assert({most} <= HY_TRANSITIONS, "an automaton\'s transitions: HyMode.dwell");\n']
    parts = []
    for a, automaton in enumerate(automata):
        missing = [q for q in automaton.parameters if q not in names]
        if missing:
            raise ValueError(f"automaton {automaton.name}: the flat DAE has no parameter {missing[0]}")
        modes = list(automaton.modes)
        params = ", ".join(str(names.index(q)) for q in automaton.parameters) or "-1"
        values = ", ".join(_number(v) for m in modes for v in automaton.modes[m]) or "0"
        transitions = ", ".join(
            f"{{{modes.index(t.source)}, {modes.index(t.target)}, "
            f"{rows.index((a, t.guard)) if t.guard is not None else -1}, {_number(t.dwell)}, "
            f"{_dwell_index(automaton, t, names)}, {k}}}"
            for k, t in enumerate(automaton.transitions)) or "{0, 0, -1, 0.0, -1, 0}"
        out.append(f"static const int {name}_params_{a}[] = {{{params}}};\n"
                   f"static const double {name}_values_{a}[] = {{{values}}};\n"
                   f"static const HyTransition {name}_transitions_{a}[] = {{{transitions}}};\n")
        parts.append(f"{{{len(automaton.parameters)}, {name}_params_{a}, {len(modes)}, {name}_values_{a}, "
                     f"{modes.index(automaton.initial)}, {len(automaton.transitions)}, {name}_transitions_{a}}}")
    listed = ", ".join(parts) or "{0, 0, 0, 0, 0, 0, 0}"
    out.append(f"static const HyAutomaton {name}_automata[] = {{{listed}}};\n"
               f"static const HyTable {name} = {{{len(automata)}, {name}_automata, {len(rows)}}};\n")
    return "".join(out)


def _dwell_index(automaton, t, names) -> int:
    """The index in p of the parameter the transition's dwell reads, -1 where it is constant."""
    if t.dwell_parameter is None:
        return -1
    if t.dwell_parameter not in names:
        raise ValueError(f"automaton {automaton.name}: the flat DAE has no parameter {t.dwell_parameter}")
    return names.index(t.dwell_parameter)


def mode_names(automata) -> list[list[str]]:
    """Each automaton's modes in the table's order (the C numbers them so)."""
    return [list(a.modes) for a in automata]
