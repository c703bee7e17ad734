/* After a switch of modes in the compiled hybrid loop (hybrid_loop.c, which includes this file
 * after loop.c and automata.h: it uses its Ctx and rates): z by Newton's steps from a guess until
 * they settle, plain (resolve) or shortened where a full step does not shrink the next
 * (resolve_damped), the sets of modes whose z is kept as each was last left (set_of), the
 * guesses' first and last resort; and the dwells still to end (pending_dwell), the test of a repetition. */
#ifndef EVERYCALC_HYBRID_SWITCH_H
#define EVERYCALC_HYBRID_SWITCH_H

#ifndef EC_INLINE   /* loop.c's (which defines it), unless the including unit has it already */
#include "loop.c"
#endif
#include "automata.h"

#define EC_SWITCH_ROUNDS 64     /* Newton calls at most for z after a switch (no jump limit: the mode moved it) */

/* z at x in the current modes from the guess z (in place), dx/dt into xdot and the outputs
 * into y: Newton's steps until they settle, however far the switch moved z. */
EC_INLINE int resolve(Ctx *c, const casadi_real *x, casadi_real *z, casadi_real *xdot, casadi_real *y) {
    const EcModel *m = c->m;
    casadi_real step, znew[m->nz + 1];
    for (int k = 0; k < EC_SWITCH_ROUNDS; ++k) {
        c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
        c->res[0] = znew; c->res[1] = &step;
        if (m->newton(c->arg, c->res, c->iw, c->w, 0)) return 1;
        copy(z, znew, m->nz);
        if (!isfinite(step)) return 1;
        if (step < m->settings.converged) return rates(c, x, z, xdot, y);
    }
    return 1;
}

/* resolve's Newton with its steps shortened where a full one does not shrink the next: a
 * saturating law far from its root (a slip latch's clamp taken off its cap by a brownout, the
 * motors' force gone) makes plain Newton cycle between two points.  The fraction of the step
 * halves after each that does not shrink and doubles after each that does; z is taken only
 * where a full step has fallen under `converged`, as resolve takes it. */
EC_INLINE int resolve_damped(Ctx *c, const casadi_real *x, casadi_real *z, casadi_real *xdot, casadi_real *y) {
    const EcModel *m = c->m;
    casadi_real step, znew[m->nz + 1];
    double fraction = 0.25, last = INFINITY;
    for (int k = 0; k < 4 * EC_SWITCH_ROUNDS; ++k) {
        c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
        c->res[0] = znew; c->res[1] = &step;
        if (m->newton(c->arg, c->res, c->iw, c->w, 0)) return 1;
        if (!isfinite(step)) return 1;
        if (step < m->settings.converged) {
            copy(z, znew, m->nz);
            return rates(c, x, z, xdot, y);
        }
        fraction = step < last ? EC_MIN(1.0, 2 * fraction) : EC_MAX(fraction / 2, 1.0 / 1024);
        last = step;
        for (int i = 0; i < m->nz; ++i) z[i] += fraction * (znew[i] - z[i]);
    }
    return 1;
}

/* The entry of `sets` (n of them, NA modes each: every automaton's together) holding `modes`, or
 * -1.  The z each set had when last left is the first guess after a switch (hybrid_loop.c), and
 * again the last resort (IDAS's interpreter
 * keys its guesses so, idas/events.py): where the z each automaton's new mode had when last left
 * is another set's (a latch gripping with the outputs on, for it gripping with them off), Newton
 * from there, as from the old mode's, went round a cycle between two points. */
EC_INLINE int set_of(const int *sets, int n, int NA, const int *modes) {
    for (int e = 0; e < n; ++e) {
        int same = 1;
        for (int a = 0; a < NA && same; ++a) same = sets[e * NA + a] == modes[a];
        if (same) return e;
    }
    return -1;
}

/* How long until the transitions of automaton A's current mode whose dwell has not ended at
 * t are all free to fire (0: none waits): an event that repeats the one before only in this
 * is no repetition. */
EC_INLINE double pending_dwell(const HyAutomaton *A, const HyMode *s, double t) {
    double wait = 0;
    for (int k = 0; k < A->n_transitions; ++k) {
        const HyTransition *tr = &A->transitions[k];
        if (tr->source == s->mode) wait = EC_MAX(wait, hy_dwell_end(s, tr) - t);
    }
    return wait;
}

#endif
