"""How much rounding a CasADi expression carries: first-order error analysis by AD.

A residual that balances large terms (a drive's stall torque of 1e3 N*m against
a traction force of 1e-2 N) is zero only to eps times those terms, and its
unknown can be solved no finer than that.  The Jacobian does not show it (the
large terms cancel in the derivative too), so each intermediate value w_k of the
expression gets a relative perturbation delta_k, and sum_k |d out/d delta_k| at
delta = 0, times eps, is the output's rounding error to first order.
"""
from __future__ import annotations

import casadi as ca


def rounding_noise(fn: ca.Function) -> ca.Function:
    """A Function with fn's inputs whose outputs are sum_k |d out / d w_k| * |w_k| over
    the intermediate values w_k of the SX Function fn: times eps, each output's
    rounding error."""
    ins = [ca.SX.sym(f"in{j}", fn.sparsity_in(j)) for j in range(fn.n_in())]
    outs = [ca.SX.zeros(fn.sparsity_out(j)) for j in range(fn.n_out())]
    ops = [fn.instruction_id(k) for k in range(fn.n_instructions())]
    # One delta an operation, made in one call (a symbol at a time cost 60 us each); the
    # products through SX.binary, which builds what ``*`` and ``+`` build without their
    # ten-times-dearer overload resolution.
    n_ops = sum(op not in (ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST) for op in ops)
    d = ca.SX.sym("delta", n_ops)
    deltas = ca.vertsplit(d) if n_ops else []
    one, mul, add = ca.SX(1), ca.OP_MUL, ca.OP_ADD
    work, used = {}, 0
    for k, op in enumerate(ops):  # replay fn's algorithm, one operation at a time
        i, o = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]] = ins[i[0]].nz[i[1]]
        elif op == ca.OP_OUTPUT:
            outs[o[0]].nz[o[1]] = work[i[0]]
        elif op == ca.OP_CONST:
            work[o[0]] = ca.SX(fn.instruction_constant(k))
        else:
            args = [work[a] for a in i]
            value = ca.SX.binary(op, *args) if len(args) == 2 else ca.SX.unary(op, args[0])
            work[o[0]] = ca.SX.binary(mul, value, ca.SX.binary(add, one, deltas[used]))
            used += 1
    d = d if n_ops else ca.SX(0, 1)
    noise = [ca.sum2(ca.fabs(ca.substitute(ca.jacobian(out, d), d, ca.DM.zeros(d.shape)))) for out in outs]
    return ca.Function(f"{fn.name()}_rounding", ins, noise)
