/* z's first guess at each stage of the compiled hybrid loop's steps (hybrid_loop.c, which includes
 * this file after loop.c: it uses its Ctx and rates), and the step context that keeps what the
 * guesses are made from.
 *
 * loop.c's stages start Newton on z from the stage before's z.  A brownout's run takes long steps
 * (0.01-0.03 s) over which z moves 0.2-10 % a stage: 3-5 Newton rounds a stage, where a guess
 * within 1e-6 of z takes the two that loop.c's stage function computes in one call (a z settled at
 * the first of them is then taken from the second: Ctx second_round).  Here:
 *   - a step's stage is guessed by extrapolating z in time through the last HY_ORDER + 1 points of
 *     its own earlier stages, the step's start and the step taken before it (in the same modes: a
 *     switch, or a target's landing, forgets them);
 *   - a step from the same start for another length (an event's probes: hybrid_locate.h) guesses
 *     each stage from that stage in the last two such steps, extrapolated in the step's length
 *     (the probes close in on the event, and their stages' z with them).
 * Where Newton from the guess fails, or lands further from the z it stands for (the stage before's,
 * or the probe's kept one) than loop.c's stages may move from their guess (its jump: the loop's
 * branch), the stage is solved again from the stage before's z, as loop.c's are. */
#ifndef EVERYCALC_HYBRID_GUESS_H
#define EVERYCALC_HYBRID_GUESS_H

#ifndef EC_INLINE   /* loop.c's (which defines it), unless the including unit has it already */
#include "loop.c"
#endif
#include "automata.h"

#define HY_ORDER 2    /* the degree of the polynomial through the points a step's stage is guessed from */
#define HY_BEFORE 2   /* points of the step before kept: its stages at 4/5 and 8/9 of it */

/* Stage s's time in its step, as a fraction of the step: Dormand-Prince's c (k1..k7). */
static const double HY_STAGE_C[DP_STAGES] = {0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1, 1};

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
    /* The step before's points: times relative to x's (negative), z; n_before of them. */
    double before_t[HY_BEFORE];
    casadi_real *before_z;
    int n_before;
} HyCtx;

/* The polynomial through the n points (ts[a], zs[a]) at t, into z (nz values). */
EC_INLINE void through_points(int nz, int n, const double *ts, const casadi_real *const *zs, double t,
                              casadi_real *z) {
    for (int i = 0; i < nz; ++i) z[i] = 0;
    for (int a = 0; a < n; ++a) {
        double weight = 1;
        for (int b = 0; b < n; ++b)
            if (b != a) weight *= (t - ts[b]) / (ts[a] - ts[b]);
        for (int i = 0; i < nz; ++i) z[i] += weight * zs[a][i];
    }
}

/* Stage `stage`'s guess in a step from x (its earlier stages' z in stage_z, this step's) into z;
 * 0 where the stage before's z, in z already, is the guess (no other point, or one at its time). */
EC_INLINE int step_guess(HyCtx *h, int stage, casadi_real *z) {
    const int NZ = h->c->m->nz;
    double ts[HY_BEFORE + DP_STAGES];
    const casadi_real *zs[HY_BEFORE + DP_STAGES];
    int n = 0;
    for (int b = 0; b < h->n_before; ++b) ts[n] = h->before_t[b], zs[n++] = h->before_z + (size_t)b * (NZ + 1);
    ts[n] = 0, zs[n++] = h->z_acc;
    for (int s = 1; s < stage; ++s)   /* this step's (kept for its length), one a time */
        if ((h->stages_kept & (1 << s)) && h->kept_len[s] == h->len && HY_STAGE_C[s] * h->len > ts[n - 1])
            ts[n] = HY_STAGE_C[s] * h->len, zs[n++] = h->stage_z + (size_t)s * (NZ + 1);
    const double t = HY_STAGE_C[stage] * h->len;
    if (n < 2 || !(t > ts[n - 1])) return 0;
    const int m = EC_MIN(n, HY_ORDER + 1);
    through_points(NZ, m, ts + n - m, zs + n - m, t, z);
    return 1;
}

/* The step of length len from x taken (its stages' z in stage_z): its points at 4/5 and 8/9 of it
 * kept for the next step's first stages, their times from its end. */
EC_INLINE void step_taken(HyCtx *h, double len) {
    const int NZ = h->c->m->nz;
    h->n_before = 0;
    for (int s = 3; s <= 4 && h->n_before < HY_BEFORE; ++s) {
        if (!(h->stages_kept & (1 << s)) || h->kept_len[s] != len) {
            h->n_before = 0;
            return;
        }
        h->before_t[h->n_before] = (HY_STAGE_C[s] - 1) * len;
        copy(h->before_z + (size_t)h->n_before++ * (NZ + 1), h->stage_z + (size_t)s * (NZ + 1), NZ);
    }
}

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
    casadi_real chain[NZ + 1];
    copy(chain, c->z, NZ);   /* the stage before's */
    const int from_kept = h->stages_kept & (1 << stage);
    /* the z the guess stands for: the kept one (the probes'), else the stage before's */
    const casadi_real *near = from_kept ? h->stage_z + (size_t)stage * (NZ + 1) : chain;
    int guessed = 1;
    if (from_kept) length_guess(h, stage, c->z);
    else guessed = step_guess(h, stage, c->z);
    for (;;) {
        int failed = rates(c, x, c->z, dx, stage == DP_STAGES - 1 ? c->y : 0);
        /* no further from that z than from a guess loop.c's stages may move (rates' jump) */
        for (int i = 0; i < NZ && guessed && !failed; ++i)
            failed = !(fabs(c->z[i] - near[i]) <= c->m->settings.jump * (1 + fabs(near[i])));
        if (!failed) {
            keep_stage(h, stage);
            return 0;
        }
        if (!guessed) return failed;
        guessed = 0;   /* Newton from the guess failed: from the stage before's z, as stage_rates */
        copy(c->z, chain, NZ);
    }
}

#endif
