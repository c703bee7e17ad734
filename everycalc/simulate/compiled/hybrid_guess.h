/* z's first guess at each stage of an event's probes in the compiled hybrid loop (hybrid_loop.c,
 * which includes this file after loop.c: it uses its Ctx and rates), and the step context that
 * keeps what the guesses are made from.
 *
 * An event is located by steps from the same start for other lengths (automata.h hy_locate's
 * probes), six or seven a crossing of a brownout's guard.  Each probe's stage starts Newton from
 * that stage's z in the last two steps from the start, extrapolated in the step's length (the
 * probes close in on the event, and their stages' z with them), where the one last step's z took
 * 3-4 rounds a stage; a z settled at the first of the two rounds that loop.c's stage function
 * computes in one call is then taken from the second (Ctx second_round).  Where Newton from the
 * guess fails, or lands further from the last step's z than loop.c's stages may move (its jump),
 * the stage is solved again from the stage before's z, as loop.c's are. */
#ifndef EVERYCALC_HYBRID_GUESS_H
#define EVERYCALC_HYBRID_GUESS_H

#ifndef EC_INLINE   /* loop.c's (which defines it), unless the including unit has it already */
#include "loop.c"
#endif
#include "automata.h"

/* A model's automata, with its indicator function (x, z, p) -> the table's rows and their rates
 * (x, z, p, xdot) -> the rows' rates along the DAE (automata_table.indicator_rates). */
typedef struct {
    const HyTable *table;
    int n_p;
    EcFunction indicators;
    EcWork indicators_work;
    EcFunction rates;
    EcWork rates_work;
} EcHybrid;

typedef struct {
    Ctx *c;
    const EcHybrid *hy;
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    const casadi_real *x;   /* the step's start */
    casadi_real *z_acc, *k, *xn, *err;
    double stepped;         /* the length of the step from x that xn, z, k, err, y hold, or NAN */
    double len;             /* the length of the step from x being taken (the stages' times) */
    /* Each stage's z in the last two steps from x of other lengths (DP_STAGES rows of nz + 1
     * each), their lengths, and which rows hold one (bit s: stage s), 0 at each new step from x. */
    casadi_real *stage_z, *stage_z2;
    double kept_len[DP_STAGES], kept_len2[DP_STAGES];
    int stages_kept, stages_kept2;
} HyCtx;

/* Stage `stage`'s guess in a step from x for another length than the last (h->len), from its z in
 * the last two such steps (only the last: that z itself) into z. */
EC_INLINE void length_guess(HyCtx *h, int stage, casadi_real *z) {
    const int NZ = h->c->m->nz;
    const casadi_real *z1 = h->stage_z + (size_t)stage * (NZ + 1), *z2 = h->stage_z2 + (size_t)stage * (NZ + 1);
    const double l1 = h->kept_len[stage], l2 = h->kept_len2[stage];
    if (!(h->stages_kept2 & (1 << stage)) || l1 == l2) {
        copy(z, z1, NZ);
        return;
    }
    const double f = (h->len - l1) / (l1 - l2);
    for (int i = 0; i < NZ; ++i) z[i] = z1[i] + f * (z1[i] - z2[i]);
}

/* Stage `stage`'s z (c->z, the stage's solution) kept for the next steps from x. */
EC_INLINE void keep_stage(HyCtx *h, int stage) {
    const int NZ = h->c->m->nz, bit = 1 << stage;
    casadi_real *z1 = h->stage_z + (size_t)stage * (NZ + 1);
    if ((h->stages_kept & bit) && h->kept_len[stage] != h->len) {
        copy(h->stage_z2 + (size_t)stage * (NZ + 1), z1, NZ);
        h->kept_len2[stage] = h->kept_len[stage];
        h->stages_kept2 |= bit;
    }
    copy(z1, h->c->z, NZ);
    h->kept_len[stage] = h->len;
    h->stages_kept |= bit;
}

/* A new step from x (accepted the one before, or a retry): no stage of it kept. */
EC_INLINE void new_step(HyCtx *h, double len) {
    h->stepped = NAN;
    h->len = len;
    h->stages_kept = h->stages_kept2 = 0;
}

/* stage_rates for the steps from x, each probe's stage z guessed (this file's note).  Not inlined: one
 * copy of the stage (restep's note). */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static int step_rates(void *ctx, int stage, const double *x, double *dx) {
    HyCtx *h = ctx;
    Ctx *c = h->c;
    const int NZ = c->m->nz;
    const casadi_real *kept = h->stage_z + (size_t)stage * (NZ + 1);
    casadi_real chain[NZ + 1];
    int from_kept = h->stages_kept & (1 << stage);
    if (from_kept) {
        copy(chain, c->z, NZ);
        length_guess(h, stage, c->z);
    }
    for (;;) {
        int failed = rates(c, x, c->z, dx, stage == DP_STAGES - 1 ? c->y : 0);
        /* no further from the kept z than from a guess loop.c's stages may move (rates' jump) */
        for (int i = 0; i < NZ && from_kept && !failed; ++i)
            failed = !(fabs(c->z[i] - kept[i]) <= c->m->settings.jump * (1 + fabs(kept[i])));
        if (!failed) {
            keep_stage(h, stage);
            return 0;
        }
        if (!from_kept) return failed;
        from_kept = 0;   /* Newton from the kept z failed: from the stage before's, as stage_rates */
        copy(c->z, chain, NZ);
    }
}

#endif
