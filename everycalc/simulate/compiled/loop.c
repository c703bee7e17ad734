/* The compiled single solve's loop (simulate/compiled/loop.py): from rest to the target in
 * one call, with no Python in between.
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
 * from the last accepted point.  The search for the peaks: peaks.c, which a model's unit
 * includes beside this file. */
#include "loop_work.h"
#include "dopri5.h"

#include <math.h>

/* Whether Newton's rounds, spent without a step under `converged`, have settled z as far as
 * rounding lets them: the last step (relative to 1 + |z|) under same_root, and no less than
 * half the one before it (step, before), where quadratic convergence would have taken it to
 * rounding at once.  A law whose residual is a small difference of large terms is evaluated
 * only to their rounding: a LossyGearbox turning, its holding law's trial M*(w/T + der(w))
 * thousands of times the torque it passes (a drivetrain coasting with its outputs off, a
 * flywheel near its back-driven speed), leaves the force it determines to 2e-12 of itself,
 * and Newton's steps go round a cycle of that size for ever; at a fold, where no root is,
 * the steps do not fall under same_root. */
EC_INLINE int newton_stalled(const EcSettings *s, double step, double before) {
    return step < s->same_root && step >= 0.5 * before;
}

/* dx/dt at x, z solved from its guess (updated in place), the outputs in y if given:
 * 0 if Newton's steps settled, no further than jump (relative) from the guess, and
 * every figure is finite.  A stage's z is the stage before's moved a little: a root
 * further away is another branch of the loop (past a fold, the full-duty state),
 * which the step must not cross into unnoticed; smaller steps then either keep to
 * the branch or vanish at the fold, and IDAS takes the run over.  Where the rounds are
 * spent with Newton's step stalled at rounding's floor (newton_stalled), z is taken as
 * settled there. */
EC_INLINE int rates(Ctx *c, const casadi_real *x, casadi_real *z, casadi_real *xdot, casadi_real *y) {
    const EcModel *m = c->m;
    const EcSettings *s = &m->settings;
    casadi_real step = INFINITY, *znew = c->znew, *guess = c->guess, steps[2];
    double before = INFINITY;            /* the step of the round before the last */
    int k = 0, pending = 0, known = 0;   /* pending: z and step from m->stage, not yet tested; known: xdot too */
    copy(guess, z, m->nz);
    if (m->stage && s->rounds >= 2) {   /* the first two rounds and dx/dt after them in one call */
        c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
        c->res[0] = c->zfirst; c->res[1] = &steps[0]; c->res[2] = znew; c->res[3] = &steps[1]; c->res[4] = xdot;
        if (m->stage(c->arg, c->res, c->iw, c->w, 0)) return 1;
        known = !(steps[0] < s->converged) || c->second_round;   /* else z settled at the first round: its dx/dt below */
        copy(z, known ? znew : c->zfirst, m->nz);
        step = steps[known];
        if (known) before = steps[0];
        k = 1 + known;
        pending = 1;
    }
    for (;;) {
        if (!pending) {
            if (k++ >= s->rounds) {
                if (newton_stalled(s, step, before)) break;
                return 1;
            }
            before = step;
            c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
            c->res[0] = znew; c->res[1] = &step;
            if (m->newton(c->arg, c->res, c->iw, c->w, 0)) return 1;
            copy(z, znew, m->nz);
            known = 0;
        }
        pending = 0;
        if (step < s->converged) break;
    }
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
