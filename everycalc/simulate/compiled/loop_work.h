/* One call's model and work arrays, and the small helpers, for the compiled loop's C (loop.c,
 * peaks.c, sweep.c, hybrid_loop.c): written once, included by each. */
#ifndef EVERYCALC_LOOP_WORK_H
#define EVERYCALC_LOOP_WORK_H

#include "loop.h"

#include <stddef.h>

/* The loop's parts inlined into solve(), and solve() into each EC_SPECIALISED entry point: a
 * model's unit that includes this file after its EcModel gets the loop with the model's sizes
 * and functions as constants (direct calls, fixed arrays), as fast as a loop written for it. */
#if defined(__GNUC__)
#define EC_INLINE static inline __attribute__((always_inline))
#else
#define EC_INLINE static inline
#endif

#define EC_MAX(a, b) ((a) > (b) ? (a) : (b))
#define EC_MIN(a, b) ((a) < (b) ? (a) : (b))

/* One call's model and work arrays, sized from the generated functions' own work sizes. */
typedef struct {
    const EcModel *m;
    const casadi_real *p;
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    casadi_real *z, *y;     /* the stages' z (each from the one before's), the outputs at the step's end */
    casadi_real *znew, *guess, *zfirst; /* rates()'s scratch, nz + 1 each */
    /* Where the first of a stage's two rounds in one call (m->stage) settles z: 0 takes that z
     * and computes dx/dt there (a third call), 1 the second round's z and dx/dt, computed
     * beside it (the hybrid loop, whose stages' guesses settle z at the first round: hybrid_guess.h). */
    int second_round;
} Ctx;

/* Small vectors copied in line (memcpy of a size known only at run time is a library call:
 * several a stage, a tenth of the stage's cost on the Kraken elevator). */
EC_INLINE void copy(casadi_real *to, const casadi_real *from, int n) {
    for (int i = 0; i < n; ++i) to[i] = from[i];
}

/* The largest work sizes of m's functions (at least the arguments and results loop.c passes). */
EC_INLINE void work_sizes(const EcModel *m, casadi_int *sz) {
    EcWork works[5] = {m->newton_work, m->ode_work, m->outputs_work, m->slopes_work, m->stage_work};
    sz[0] = 3; sz[1] = 5; sz[2] = 1; sz[3] = 1;
    for (int f = 0; f < 5; ++f) {
        casadi_int s[4] = {0, 0, 0, 0};
        if (!works[f]) continue;
        works[f](&s[0], &s[1], &s[2], &s[3]);
        for (int i = 0; i < 4; ++i) sz[i] = EC_MAX(sz[i], s[i]);
    }
}

/* The work arrays of one call: VLAs in the caller's frame (see EC_WORK). */
#define EC_WORK(c, model, params)                                                              \
    casadi_int sz_[4];                                                                         \
    work_sizes(model, sz_);                                                                    \
    const casadi_real *arg_[sz_[0]];                                                           \
    casadi_real *res_[sz_[1]];                                                                 \
    casadi_int iw_[sz_[2]];                                                                    \
    casadi_real w_[sz_[3]], scratch_[3 * ((model)->nz + 1)];                                   \
    Ctx c = {model, params, arg_, res_, iw_, w_, 0, 0, scratch_, scratch_ + (model)->nz + 1,       \
             scratch_ + 2 * ((model)->nz + 1), 0}

#endif
