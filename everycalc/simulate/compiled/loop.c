/* The compiled single solve's loop (simulate/compiled/loop.py): from rest to the target in
 * one call, with no Python in between; and the search for the run's peaks between its samples.
 *
 * Written once for any model, which arrives as an EcModel (loop.h): its sizes, its
 * CasADi-generated functions with their work sizes, and the constants of the run and
 * the search, from the Python ones.  The run and the run with its sensitivities are
 * the same loop with another EcModel (more states, other functions).
 * newton(x, z guess, p) -> (z after Newton steps on the algebraic loop from the guess, the
 * last Newton step relative to z); ode(x, z, p) -> dx/dt; outputs(x, z, p) -> the outputs.
 *
 * The states are stepped by Dormand-Prince 5(4) with error control (fmu/src/dopri5.h,
 * the FMU's method too); z is solved at every stage from the stage before's z until
 * Newton's step is at rounding, so the DAE of index 1 is followed as the ODE it is.  A
 * stage whose Newton steps do not settle rejects the step, which is retried a quarter
 * as long.  The target is located by the secant method on the length of the last step
 * from the last accepted point. */
#include "loop.h"
#include "dopri5.h"

#include <math.h>
#include <string.h>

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
             scratch_ + 2 * ((model)->nz + 1)}

/* dx/dt at x, z solved from its guess (updated in place), the outputs in y if given:
 * 0 if Newton's steps settled, no further than jump (relative) from the guess, and
 * every figure is finite.  A stage's z is the stage before's moved a little: a root
 * further away is another branch of the loop (past a fold, the full-duty state),
 * which the step must not cross into unnoticed; smaller steps then either keep to
 * the branch or vanish at the fold, and IDAS takes the run over. */
EC_INLINE int rates(Ctx *c, const casadi_real *x, casadi_real *z, casadi_real *xdot, casadi_real *y) {
    const EcModel *m = c->m;
    const EcSettings *s = &m->settings;
    casadi_real step, *znew = c->znew, *guess = c->guess, steps[2];
    int k = 0, pending = 0, known = 0;   /* pending: z and step from m->stage, not yet tested; known: xdot too */
    copy(guess, z, m->nz);
    if (m->stage && s->rounds >= 2) {   /* the first two rounds and dx/dt after them in one call */
        c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
        c->res[0] = c->zfirst; c->res[1] = &steps[0]; c->res[2] = znew; c->res[3] = &steps[1]; c->res[4] = xdot;
        if (m->stage(c->arg, c->res, c->iw, c->w, 0)) return 1;
        known = !(steps[0] < s->converged);   /* else z settled at the first round: its dx/dt below */
        copy(z, known ? znew : c->zfirst, m->nz);
        step = steps[known];
        k = 1 + known;
        pending = 1;
    }
    for (;;) {
        if (!pending) {
            if (k++ >= s->rounds) return 1;
            c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
            c->res[0] = znew; c->res[1] = &step;
            if (m->newton(c->arg, c->res, c->iw, c->w, 0)) return 1;
            copy(z, znew, m->nz);
            known = 0;
        }
        pending = 0;
        if (!(step < s->converged)) continue;
        for (int i = 0; i < m->nz; ++i)
            if (!(fabs(z[i] - guess[i]) <= s->jump * (1 + fabs(guess[i])))) return 1;
        c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
        c->res[0] = xdot;
        if (!known && m->ode(c->arg, c->res, c->iw, c->w, 0)) return 1;
        for (int i = 0; i < m->nx; ++i)
            if (!isfinite(xdot[i])) return 1;
        if (y) {
            c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
            c->res[0] = y;
            if (m->outputs(c->arg, c->res, c->iw, c->w, 0)) return 1;
            for (int i = 0; i < m->ny; ++i)
                if (!isfinite(y[i])) return 1;
        }
        return 0;
    }
}

/* dopri5.h's stage function: z carried from stage to stage, the outputs at the step's end. */
EC_INLINE int stage_rates(void *ctx, int stage, const double *x, double *dx) {
    Ctx *c = ctx;
    return rates(c, x, c->z, dx, stage == DP_STAGES - 1 ? c->y : 0);
}

/* Sample *n (t, x, z, y) into the buffers and *n one up, if they hold it: 0, else EC_BUFFER_FULL. */
EC_INLINE int keep(const EcModel *m, int *count, double t, const casadi_real *x, const casadi_real *z,
                const casadi_real *y, double *ts, double *xs, double *zs, double *ys, const long *cap) {
    const int n = *count;
    long k = (long)n + 1;
    if (k > cap[0] || k * m->nx > cap[1] || k * m->nz > cap[2] || k * m->ny > cap[3]) return EC_BUFFER_FULL;
    *count = n + 1;
    ts[n] = t;
    copy(xs + (size_t)n * m->nx, x, m->nx);
    copy(zs + (size_t)n * m->nz, z, m->nz);
    copy(ys + (size_t)n * m->ny, y, m->ny);
    return 0;
}

/* The step from x (z from z_acc) whose end is on the target: secant iterations on its length
 * in (0, h], the step's end left in xn (and c->z), the length in *hx.  Nonzero where the target
 * is not met to 1e-13 of itself.  Once a run, for solve and hybrid_loop.c's solve_hybrid: one
 * definition, not inlined. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static int onto_target(Ctx *c, const casadi_real *x, const casadi_real *z_acc, double h, casadi_real *k,
                       casadi_real *xn, casadi_real *err, int i_target, double target, double *hx) {
    const int N = c->m->nx, NZ = c->m->nz;
    double lo = 0, s_lo = x[i_target] - target, hi = h, s_hi = xn[i_target] - target;
    *hx = h;
    for (int it = 0; it < 40 && !(fabs(s_hi) <= 1e-15 * fabs(target)); ++it) {
        *hx = hi - s_hi * (hi - lo) / (s_hi - s_lo);
        if (!(*hx > 0 && *hx <= h)) *hx = 0.5 * (lo + hi);
        copy(c->z, z_acc, NZ);
        if (dp_step(N, stage_rates, c, x, *hx, k, xn, err)) return 1;
        lo = hi; s_lo = s_hi; hi = *hx; s_hi = xn[i_target] - target;
    }
    return !(fabs(s_hi) <= 1e-13 * fabs(target));
}

/* One run of the loop between its steps (solve below; sweep.c steps several at once): its arrays
 * (EC_RUN declares them in the caller's frame), where it is and what it keeps. */
#define EC_RUNNING (-1)   /* run_begin, run_ready and run_after: the run goes on */
typedef struct {
    Ctx *c;
    casadi_real *x, *k, *xn, *err, *z_acc, *top;   /* the state, the stages' rates, ...; c->z, c->y beside */
    double t, h, h0, target, rtol, t_max;
    int i_target, i_speed, max_steps, steps, *n;
    double *ts, *xs, *zs, *ys;
    long cap[4];
} Run;

/* The arrays of a run of the model m with the context c (EC_WORK's), in the caller's frame. */
#define EC_RUN(r, ctx, model)                                                                      \
    casadi_real r##x_[(model)->nx], r##z_[(model)->nz + 1], r##k_[DP_STAGES * (model)->nx],         \
        r##xn_[(model)->nx], r##err_[(model)->nx], r##za_[(model)->nz + 1], r##y_[(model)->ny],      \
        r##top_[(model)->nx];                                                                      \
    (ctx)->z = r##z_; (ctx)->y = r##y_;                                                            \
    Run r = {.c = ctx, .x = r##x_, .k = r##k_, .xn = r##xn_, .err = r##err_, .z_acc = r##za_, .top = r##top_}

/* The run r from (x0, z0) at t = 0 (solve's arguments): EC_RUNNING, or why it cannot start. */
EC_INLINE int run_begin(Run *r, const double *x0, const double *z0, const double *floor, int i_target,
                        int i_speed, double target, double rtol, double h0, double t_max, int max_steps,
                        double *ts, double *xs, double *zs, double *ys, const long *cap, int *n) {
    Ctx *c = r->c;
    const int N = c->m->nx;
    r->t = 0; r->h = h0; r->h0 = h0; r->target = target; r->rtol = rtol; r->t_max = t_max;
    r->i_target = i_target; r->i_speed = i_speed; r->max_steps = max_steps; r->steps = 0; r->n = n;
    r->ts = ts; r->xs = xs; r->zs = zs; r->ys = ys;
    for (int i = 0; i < 4; ++i) r->cap[i] = cap[i];
    *n = 0;
    copy(r->x, x0, N);
    for (int i = 0; i < N; ++i) r->top[i] = EC_MAX(fabs(x0[i]), floor[i]);
    copy(c->z, z0, c->m->nz);
    if (rates(c, r->x, c->z, r->k, c->y)) return EC_NO_START;
    if (keep(c->m, n, r->t, r->x, c->z, c->y, ts, xs, zs, ys, r->cap)) return EC_BUFFER_FULL;
    return EC_RUNNING;
}

/* Before the run's next step: EC_RUNNING (z kept for a retry), or why it ends. */
EC_INLINE int run_ready(Run *r) {
    if (r->steps >= r->max_steps) return EC_MAX_STEPS;
    if (!(r->h > 1e-14 * EC_MAX(r->t, r->h0))) return EC_STEP_VANISHED;
    copy(r->z_acc, r->c->z, r->c->m->nz);
    return EC_RUNNING;
}

/* After the step dp_step took (`failed` its value): the step accepted, retried shorter or
 * landed on the target; EC_RUNNING, or the run's code. */
EC_INLINE int run_after(Run *r, int failed) {
    Ctx *c = r->c;
    const EcModel *m = c->m;
    const int N = m->nx, NZ = m->nz;
    casadi_real *x = r->x, *xn = r->xn, *err = r->err, *top = r->top, *z = c->z;
    ++r->steps;
    if (failed) {
        copy(z, r->z_acc, NZ);
        r->h *= DP_FAILED_SHRINK;
        return EC_RUNNING;
    }
    const double rtol = r->rtol, abstol_fraction = m->settings.abstol_fraction;
    double e = 0;
    for (int i = 0; i < N; ++i)
        e = EC_MAX(e, fabs(err[i]) / (rtol * (abstol_fraction * EC_MAX(top[i], fabs(xn[i]))
                                              + EC_MAX(fabs(x[i]), fabs(xn[i])))));
    if (!(e <= 1)) {
        copy(z, r->z_acc, NZ);
        r->h *= dp_factor(e);
        return EC_RUNNING;
    }
    if (xn[r->i_target] >= r->target) {
        double hx;
        if (onto_target(c, x, r->z_acc, r->h, r->k, xn, err, r->i_target, r->target, &hx)) return EC_STEP_VANISHED;
        if (keep(m, r->n, r->t + hx, xn, z, c->y, r->ts, r->xs, r->zs, r->ys, r->cap)) return EC_BUFFER_FULL;
        return EC_REACHED;
    }
    r->t += r->h;
    copy(x, xn, N);
    copy(r->k, r->k + (DP_STAGES - 1) * N, N);
    if (x[r->i_speed] < top[r->i_speed] * (1 - 1e-9)) return EC_SPEED_FELL;
    for (int i = 0; i < N; ++i) top[i] = EC_MAX(top[i], fabs(x[i]));
    if (keep(m, r->n, r->t, x, z, c->y, r->ts, r->xs, r->zs, r->ys, r->cap)) return EC_BUFFER_FULL;
    if (r->t > r->t_max) return EC_PAST_T_MAX;
    r->h *= dp_factor(e);
    return EC_RUNNING;
}

/* From (x0, z0) at t = 0 until the state i_target reaches target (from below):
 * samples at the start, after every accepted step, and at the target (ts, and
 * xs, zs, ys one sample after another; cap_t, cap_x, cap_z, cap_y the numbers each
 * holds), their number in *n.  Returns EC_REACHED (0) when the target is reached;
 * EC_MAX_STEPS when max_steps are spent; EC_NO_START when z cannot be solved at the
 * start; EC_STEP_VANISHED when the step vanishes (h under 1e-14 of t: a corner or a
 * fold the method cannot cross); EC_PAST_T_MAX past t_max (not reached in time);
 * EC_SPEED_FELL when the speed (state i_speed) falls by more than 1e-9 of the most it
 * has been (a swing back, a stall: the caller needs a speed rising throughout);
 * EC_BUFFER_FULL when a sample would not fit; EC_BAD_CALL for indices out of range.
 * The error of a step is measured against rtol times each state's size, plus an
 * absolute abstol_fraction of that times the largest size it has had (floor[i] at
 * least): a speed creeping at 1e-9 of the free speed is followed to rtol of itself,
 * as the time windows rescale theirs (windows.py). */
EC_INLINE int solve(const EcModel *m, const double *p, const double *x0, const double *z0, const double *floor,
                    int i_target, int i_speed, double target, double rtol, double h0, double t_max, int max_steps,
                    double *ts, double *xs, double *zs, double *ys, long cap_t, long cap_x, long cap_z, long cap_y,
                    int *n) {
    const long cap[4] = {cap_t, cap_x, cap_z, cap_y};
    *n = 0;
    if (!(i_target >= 0 && i_target < m->nx && i_speed >= 0 && i_speed < m->nx)) return EC_BAD_CALL;
    EC_WORK(c, m, p);
    EC_RUN(r, &c, m);
    int code = run_begin(&r, x0, z0, floor, i_target, i_speed, target, rtol, h0, t_max, max_steps, ts, xs, zs, ys,
                         cap, n);
    while (code == EC_RUNNING && (code = run_ready(&r)) == EC_RUNNING)
        code = run_after(&r, dp_step(m->nx, stage_rates, &c, r.x, r.h, r.k, r.xn, r.err));
    return code;
}

/* ec_solve (loop.h) for the model MODEL (a constant expression in the including unit): the
 * entry point NAME, with ec_solve's arguments but the model. */
#define EC_SPECIALISED(NAME, MODEL)                                                                        \
    int NAME(const double *p, const double *x0, const double *z0, const double *floor, int i_target,       \
             int i_speed, double target, double rtol, double h0, double t_max, int max_steps, double *ts,   \
             double *xs, double *zs, double *ys, long cap_t, long cap_x, long cap_z, long cap_y, int *n) {   \
        return solve(MODEL, p, x0, z0, floor, i_target, i_speed, target, rtol, h0, t_max, max_steps, ts, xs, \
                     zs, ys, cap_t, cap_x, cap_z, cap_y, n);                                               \
    }

int ec_solve(const EcModel *m, const double *p, const double *x0, const double *z0, const double *floor,
             int i_target, int i_speed, double target, double rtol, double h0, double t_max, int max_steps,
             double *ts, double *xs, double *zs, double *ys, long cap_t, long cap_x, long cap_z, long cap_y, int *n) {
    return solve(m, p, x0, z0, floor, i_target, i_speed, target, rtol, h0, t_max, max_steps, ts, xs, zs, ys, cap_t,
                 cap_x, cap_z, cap_y, n);
}

/* -- Peaks between samples: extremes/search.py's search, in C ----------------------------------
 * slopes(v, z guess, p) -> (the figures |motor current|, |supply current|, -bus at rest but
 * for the speed v, their slopes in v, z after Newton steps, the last step relative to z):
 * Integrators.figure_slopes, its steps calls of the run's newton_step (loop.py _slopes).  See
 * extremes/search.py for the method and its constants (EcSettings carries them); this is the
 * same, point for point, so the compiled run and IDAS's agree. */

typedef struct { double y, dy; casadi_real *z; } Point;

/* The figure `figure` and its slope at v, z solved from the guess (into out->z): 0 if Newton settled. */
static int point(Ctx *c, int figure, double v, const casadi_real *guess, Point *out) {
    const EcModel *m = c->m;
    casadi_real y[EC_FIGURES], dy[EC_FIGURES], step, zin[m->nz + 1];
    copy(zin, guess, m->nz);
    for (int k = 0; k <= m->settings.retries; ++k) {
        c->arg[0] = &v; c->arg[1] = zin; c->arg[2] = c->p;
        c->res[0] = y; c->res[1] = dy; c->res[2] = out->z; c->res[3] = &step;
        if (m->slopes(c->arg, c->res, c->iw, c->w, 0)) return 1;
        if (step < m->settings.converged) {
            out->y = y[figure]; out->dy = dy[figure];
            return !(isfinite(out->y) && isfinite(out->dy));
        }
        copy(zin, out->z, m->nz);
    }
    return 1;
}

static int same_root(const EcModel *m, const casadi_real *z1, const casadi_real *z2) {
    for (int i = 0; i < m->nz; ++i)
        if (!(fabs(z1[i] - z2[i]) / (1 + fabs(z1[i])) < m->settings.same_root)) return 0;
    return 1;
}

static double cubic_peak(double da, double db, double mean, double secant) {
    double cc = 6 * (mean - 0.5 * (da + db)), B = db - da + cc, disc = B * B + 4 * cc * da;
    if (cc == 0 || disc < 0) return secant;
    double q = 0.5 * (B + copysign(sqrt(disc), B)), t1 = q / cc, t2 = q != 0 ? -da / q : NAN;
    if (t1 >= 0 && t1 <= 1) return t1;
    if (t2 >= 0 && t2 <= 1) return t2;
    return secant;
}

/* The largest value of figure `figure` over [a, b] (ya, yb its sampled values, za, zb z there);
 * 0 on success, 1 where Newton's steps do not settle even at the middle or part onto two roots. */
static int search_one(Ctx *c, int figure, double a, double b, double ya, double yb, const casadi_real *za0,
                      const casadi_real *zb0, double v_end, double *top) {
    const EcModel *m = c->m;
    const EcSettings *s = &m->settings;
    const size_t nz = (size_t)m->nz, nz1 = nz + 1;
    casadi_real zs[8 * nz1];  /* the six points' z, and the bracket's ends' */
    Point pa = {0, 0, zs}, pb = {0, 0, zs + nz1}, p1a = {0, 0, zs + 2 * nz1}, p1b = {0, 0, zs + 3 * nz1},
          p2a = {0, 0, zs + 4 * nz1}, p2b = {0, 0, zs + 5 * nz1};
    casadi_real *za = zs + 6 * nz1, *zb = zs + 7 * nz1;
    *top = -INFINITY;
    if (point(c, figure, a, za0, &pa) || point(c, figure, b, zb0, &pb)) return 1;
    double da = pa.dy, db = pb.dy, curvature = NAN, last = NAN;
    int guarded = 1;
    if (!(da > 0 && db < 0)) return 0;  /* its largest value is at an end: a sample */
    copy(za, za0, nz);
    copy(zb, zb0, nz);
    for (int it = 0; it < s->search; ++it) {
        double w = b - a, jump = da - db, secant = da / jump, meet, eps, c1, c2;
        if (curvature * w >= 0.5 * jump) {
            double t = cubic_peak(da, db, (yb - ya) / w, secant);
            meet = a + t * w; eps = 2 * w * fabs(t - secant);
        } else {
            meet = EC_MIN(EC_MAX((yb - ya + da * a - db * b) / jump, a), b);
            eps = curvature == curvature ? 2 * curvature * w * w / jump : 2 * fabs(meet - last);
        }
        eps = (guarded || !(eps <= 0.25 * w)) ? 0.25 * w : eps;
        eps = EC_MAX(eps, 1e-16 * v_end);
        last = meet;
        c1 = EC_MAX(meet - eps, 0.5 * (a + meet)); c2 = EC_MIN(meet + eps, 0.5 * (meet + b));
        int bad = point(c, figure, c1, za, &p1a) | point(c, figure, c1, zb, &p1b) | point(c, figure, c2, za, &p2a)
                  | point(c, figure, c2, zb, &p2b);
        if (bad) {  /* Newton's steps did not settle at a point well away from the middle: halve instead */
            c1 = c2 = 0.5 * (a + b); last = NAN; guarded = 1;
            if (point(c, figure, c1, za, &p1a) || point(c, figure, c1, zb, &p1b)) return 1;
            p2a.y = p1a.y; p2a.dy = p1a.dy; copy(p2a.z, p1a.z, nz);
            p2b.y = p1b.y; p2b.dy = p1b.dy; copy(p2b.z, p1b.z, nz);
        }
        if (!same_root(m, p1a.z, p1b.z) || !same_root(m, p2a.z, p2b.z)) return 1;
        double y1 = p1a.y, y2 = p2a.y, d1 = p1a.dy, d2 = p2a.dy, bend = NAN;
        *top = EC_MAX(*top, EC_MAX(y1, y2));
        if (d1 <= 0) {
            if (c2 > c1) bend = (d2 - d1) / (c2 - c1);
            b = c1; yb = y1; db = d1; copy(zb, p1a.z, nz);
        } else if (d2 <= 0) {
            double left = c1 > a ? (d1 - da) / (c1 - a) : NAN, right = b > c2 ? (db - d2) / (b - c2) : NAN;
            bend = left != left ? right : right != right ? left : (fabs(left) >= fabs(right) ? left : right);
            a = c1; ya = y1; da = d1; copy(za, p1a.z, nz);
            b = c2; yb = y2; db = d2; copy(zb, p2a.z, nz);
        } else {
            if (c2 > c1) bend = (d2 - d1) / (c2 - c1);
            a = c2; ya = y2; da = d2; copy(za, p2a.z, nz);
        }
        if (bend == bend) curvature = fabs(bend);
        double width = b - a;
        guarded = width > 0.5 * w;
        if (!(EC_MAX(fabs(da), fabs(db)) * width > s->hidden * (1 + fabs(*top)) && width > 1e-15 * v_end)) break;
    }
    return 0;
}

/* The run's largest |motor current|, |supply current| and -bus (best, n_best = EC_FIGURES
 * of them), from its n samples (speeds v; outputs y, ny a sample, as ec_solve keeps them;
 * z, nz a sample) and the searches between them: peaks.extremes_in_speed, in C.  Around
 * each sampled peak above its higher neighbour by more than rounding that might pass the
 * figure's largest sample (three a figure, the highest), the first interval where a figure
 * rises from rest (rates: d/dt of the three at rest) by enough to move it over the run's
 * duration, and the last interval.  Returns 0, or 1 as search_one (or for a wrong n_best). */
int ec_extremes(const EcModel *m, const double *p, int n, const double *v, const double *y, const double *z,
                const double *rates, double duration, double *best, int n_best) {
    if (n_best != EC_FIGURES || n < 1) return 1;
    for (int r = 0; r < EC_FIGURES; ++r)
        if (!(m->figure_row[r] >= 0 && m->figure_row[r] < m->ny)) return 1;
    EC_WORK(c, m, p);
    const int NY = m->ny;
    const size_t NZ = (size_t)m->nz;
    for (int r = 0; r < EC_FIGURES; ++r) {
        const int col = m->figure_row[r], lowest = r == EC_BUS_FIGURE;
        double sign = lowest ? -1.0 : 1.0, top = -INFINITY;
#define EC_VAL(i) (lowest ? -y[(size_t)(i) * NY + col] : fabs(y[(size_t)(i) * NY + col]))
        best[r] = -INFINITY;
        for (int i = 0; i < n; ++i) best[r] = EC_MAX(best[r], EC_VAL(i));
        int pick[3] = {-1, -1, -1};
        for (int i = 1; i + 1 < n; ++i) {
            double lo = EC_VAL(i - 1), mid = EC_VAL(i), hi = EC_VAL(i + 1), noise = 1e-14 * (1 + fabs(mid));
            if (!(mid - lo > noise && mid - hi > noise && 3 * mid - 2 * EC_MIN(lo, hi) >= best[r])) continue;
            for (int k = 0; k < 3; ++k) {  /* keep the three highest, highest first */
                if (pick[k] < 0 || mid > EC_VAL(pick[k])) {
                    for (int q = 2; q > k; --q) pick[q] = pick[q - 1];
                    pick[k] = i;
                    break;
                }
            }
        }
        for (int k = 0; k < 3 && pick[k] >= 0; ++k) {
            int i = pick[k];
            if (search_one(&c, r, v[i - 1], v[i + 1], EC_VAL(i - 1), EC_VAL(i + 1), z + (size_t)(i - 1) * NZ,
                           z + (size_t)(i + 1) * NZ, v[n - 1], &top))
                return 1;
            best[r] = EC_MAX(best[r], top);
        }
        double y0 = sign * y[col], rate = rates[r], raw = y[col];
        int rises = lowest ? rate < 0 : (raw * rate > 0 || (raw == 0 && rate != 0));
        if (n > 1 && rises && fabs(rate) * duration > 1e-12 * (1 + fabs(y0))) {
            if (search_one(&c, r, v[0], v[1], EC_VAL(0), EC_VAL(1), z, z + NZ, v[n - 1], &top)) return 1;
            best[r] = EC_MAX(best[r], top);
        }
        if (n > 2) {  /* the last interval, where the figure may rise and fall back before the target */
            if (search_one(&c, r, v[n - 2], v[n - 1], EC_VAL(n - 2), EC_VAL(n - 1), z + (size_t)(n - 2) * NZ,
                           z + (size_t)(n - 1) * NZ, v[n - 1], &top))
                return 1;
            best[r] = EC_MAX(best[r], top);
        }
#undef EC_VAL
    }
    return 0;
}
