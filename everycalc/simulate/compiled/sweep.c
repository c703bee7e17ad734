/* A sweep's points through the compiled loop in one call (simulate/batch/runs.py): for each
 * parameter column, what the single solve does before, around and after loop.c's run, in C,
 * and a flag where the single solve would take the compiled run as it is (Simulator.run and
 * Simulator._native, transient.py):
 *   - z at rest by the continuation of evaluate.continuation_starts (its rows passed in:
 *     the multiples of p it solves z at in turn, from z = 0), Newton's steps by the stage
 *     function as the loop's own, until its last step is under `converged`;
 *   - the figures at rest (`rest`: the outputs, their rates, the free speed, the resolution
 *     of z and the acceleration's rounding, start.Prober's) and at half the free speed, the
 *     scales and the first window (start.first_horizon, Simulator.scales);
 *   - every test after which the single solve leaves the run to IDAS, or adds a note: a
 *     point that fails one is not vouched for (flag 0), and its caller solves it singly,
 *     which then decides exactly as a single solve does.  A test here may decline more
 *     than the single solve would (a continuation other than the first, a bus under half
 *     the EMF at rest with a limit), never less;
 *   - the run (loop.c's solve), its checks, its peaks (ec_extremes) and its conditioning;
 *   - the loaded speed: steady_state.loaded_point's bracket and Newton steps on the
 *     acceleration, z from z at rest at every speed.
 * Written once for any model, which arrives as the EcModel of its run and an EcStart
 * (loop.h); the constants, from the Python ones, in an EcSweepSettings. */
#include "loop.c"

/* z at x, p solved from the guess z in place by the loop's Newton steps: 0 if the last step
 * fell under `converged` within `rounds` calls and z is finite. */
EC_INLINE int newton(Ctx *c, const casadi_real *x, casadi_real *z, int rounds) {
    const EcModel *m = c->m;
    casadi_real step = 0;
    if (m->nz == 0) return 0;
    for (int k = 0; k < rounds; ++k) {
        c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
        c->res[0] = c->znew; c->res[1] = &step;
        if (m->newton(c->arg, c->res, c->iw, c->w, 0)) return 1;
        copy(z, c->znew, m->nz);
        for (int i = 0; i < m->nz; ++i)
            if (!isfinite(z[i])) return 1;
        if (step < m->settings.converged) return 0;
    }
    return 1;
}

/* The largest work sizes of the run's functions and the start's (loop.c work_sizes). */
EC_INLINE void sweep_work_sizes(const EcModel *m, const EcStart *st, casadi_int *sz) {
    EcWork works[2] = {st->rest_work, st->slope_work};
    work_sizes(m, sz);
    for (int f = 0; f < 2; ++f) {
        casadi_int s[4] = {0, 0, 0, 0};
        works[f](&s[0], &s[1], &s[2], &s[3]);
        for (int i = 0; i < 4; ++i) sz[i] = EC_MAX(sz[i], s[i]);
    }
}

/* f(x, z, p) -> out: one of EcStart's functions (one output). */
EC_INLINE int call1(Ctx *c, EcFunction f, const casadi_real *x, const casadi_real *z, const casadi_real *p,
                 casadi_real *out) {
    c->arg[0] = x; c->arg[1] = z; c->arg[2] = p;
    c->res[0] = out;
    return f(c->arg, c->res, c->iw, c->w, 0);
}

/* The acceleration at speed v from z at rest (into z): 0 if z is solved there. */
EC_INLINE int accel_at(Ctx *c, const EcSweepSettings *s, casadi_real *x, double v, const casadi_real *z_rest,
                    casadi_real *z, casadi_real *y, double *a) {
    x[s->i_speed] = v;
    copy(z, z_rest, c->m->nz);
    if (newton(c, x, z, s->start_rounds)) return 1;
    c->arg[0] = x; c->arg[1] = z; c->arg[2] = c->p;
    c->res[0] = y;
    if (c->m->outputs(c->arg, c->res, c->iw, c->w, 0)) return 1;
    *a = y[0];
    return !isfinite(*a);
}

/* steady_state.loaded_point in C: the running speed (accel at rest > 0), or NAN where the
 * bracket never closes or z is not solved at a speed (the single steady state then says why). */
EC_INLINE double loaded_speed(Ctx *c, const EcStart *st, const EcSweepSettings *s, const casadi_real *z_rest,
                           double free_at_emf) {
    const EcModel *m = c->m;
    casadi_real x[m->nx], z[m->nz + 1], y[m->ny], slope;
    double lo = 0, hi = 1.5 * free_at_emf, a = NAN, v;
    int closed = 0;
    copy(x, s->x_rest, m->nx);
    for (int k = 0; k < 60; ++k) {
        if (accel_at(c, s, x, hi, z_rest, z, y, &a)) return NAN;
        if (a < 0) { closed = 1; break; }
        lo = hi; hi = 2 * hi;
    }
    if (!closed) return NAN;
    v = hi;
    for (int k = 0; k < 100; ++k) {
        if (a > 0) lo = v; else hi = v;
        x[s->i_speed] = v;
        if (call1(c, st->slope, x, z, c->p, &slope)) return NAN;
        double newton_v = slope < 0 ? v - a / slope : NAN;
        double v_new = (lo <= newton_v && newton_v <= hi) ? newton_v : 0.5 * (lo + hi);
        if (fabs(v_new - v) <= 4e-15 * v) return v_new;
        if (hi - lo <= 1e-13 * hi) break;
        v = v_new;
        if (accel_at(c, s, x, v, z_rest, z, y, &a)) return NAN;
    }
    v = 0.5 * (lo + hi);
    return accel_at(c, s, x, v, z_rest, z, y, &a) ? NAN : v;
}

/* z at rest by the first continuation row (the others, a brownout's, are the single solve's):
 * 0 if found.  Rows: multiples of p, solved at in turn from z = 0, then p itself. */
EC_INLINE int z_at_rest(Ctx *c, const EcSweepSettings *s, const double *p, casadi_real *z) {
    const EcModel *m = c->m;
    const int np = s->n_p;
    casadi_real scaled[np];
    const double *row = s->continuations;  /* continuation 0 */
    for (int i = 0; i < m->nz; ++i) {   /* zero, each bus among z at its EMF (evaluate.starting_guess) */
        z[i] = 0;
        for (int j = 0; j < np; ++j) z[i] += s->guess[i * np + j] * p[j];
    }
    /* evaluate.continuation_points(start 0): start * start, then start; then p */
    for (int point = 0; point < 3; ++point) {
        for (int j = 0; j < np; ++j) scaled[j] = point == 0 ? p[j] * (row[j] * row[j]) : point == 1 ? p[j] * row[j] : p[j];
        c->p = scaled;
        int bad = newton(c, s->x_rest, z, s->start_rounds);
        c->p = p;
        if (bad) return 1;
    }
    return 0;
}

/* -- Points side by side ----------------------------------------------------------------------
 * A stage of the run is a chain of dependent divisions (Newton's steps on z, then dx/dt): on
 * Case B it waits on the divider's latency, ~75 ns, most of a point's time, with the divider
 * idle between.  So the sweep runs several points side by side (s->lanes of them, a lane
 * each) and steps their runs together: stage s of one, then of the next, whose independent
 * chains fill the gaps (Case B's sweep 1.2-1.3x; a larger stage, the Kraken elevator's, keeps
 * the divider busy by itself, and its sweep runs one lane: batch/runs.py chooses).  Each run
 * keeps its own step length, Newton steps, acceptance and samples, and each point's numbers
 * are those of its run alone: the same operations on the same values as loop.c's solve, only
 * interleaved with others'. */

#define EC_LANES_MAX 4     /* EcSweepSettings.lanes at most */
#define EC_DECLINED (-2)   /* point_start: the single solve must solve the point itself */

/* A lane: the point it runs (column j, -1 none) and its run, with what its end needs. */
typedef struct {
    Ctx c;
    Run r;
    int j, code, n;           /* code: EC_RUNNING, else the run's or EC_DECLINED */
    casadi_real *z, *rest;    /* z at rest; the figures at rest (EcStart rest) */
    casadi_real *floor;
    double *ts, *xs, *zs, *ys;
    long cap[4];
} Lane;

/* dopri5.h's dp_step for the runs of the lanes l with live[l] (failed[l] its value for lane l):
 * each stage's state by dp_step's expressions, then the stage's rates of one run after the
 * other.  A run whose stage fails stops there, as dp_step returns. */
EC_INLINE void dp_step_lanes(int n, Lane *lane, int lanes, const int *live, int *failed) {
    for (int l = 0; l < lanes; ++l) failed[l] = !live[l];
    for (int s = 1; s < DP_STAGES; ++s) {
        for (int l = 0; l < lanes; ++l)   /* dopri5.h's stages, one at a time, lane after lane */
            if (!failed[l]) dp_stage_state(n, s, lane[l].r.x, lane[l].r.h, lane[l].r.k, lane[l].r.xn);
        for (int l = 0; l < lanes; ++l)
            if (!failed[l]) failed[l] = stage_rates(&lane[l].c, s, lane[l].r.xn, lane[l].r.k + s * n);
    }
    for (int l = 0; l < lanes; ++l)
        if (!failed[l]) dp_error(n, lane[l].r.h, lane[l].r.k, lane[l].r.err);
}

/* The column p's start in lane L: z at rest, the tests before the run, the scales, the run
 * begun (run_begin's code: EC_RUNNING, or why it ended at once), or EC_DECLINED. */
EC_INLINE int point_start(Lane *L, const EcStart *st, const EcSweepSettings *s, const double *p) {
    Ctx *c = &L->c;
    const EcModel *m = c->m;
    const int NX = m->nx, NZ = m->nz, NY = m->ny;
    casadi_real *z = L->z, *rest = L->rest, *floor = L->floor, x_half[NX], z_half[NZ + 1], y_half[NY];
    c->p = p;
    if (z_at_rest(c, s, p, z)) return EC_DECLINED;
    if (call1(c, st->rest, s->x_rest, z, p, rest)) return EC_DECLINED;
    const casadi_real *at_rest = rest, *resolution = rest + 2 * NY + 1;
    const double free = rest[2 * NY], accel0 = at_rest[0], rounding = rest[2 * NY + 1 + NZ];
    const double bus0 = at_rest[m->figure_row[EC_BUS_FIGURE]], emf = p[s->i_emf];
    for (int i = 0; i < st->n_rest; ++i)
        if (!isfinite(rest[i])) return EC_DECLINED;
    if (!(accel0 > 0)) return EC_DECLINED;                            /* cannot start: the single solve's reason */
    if (s->i_limit >= 0 && bus0 < 0.5 * emf) return EC_DECLINED;      /* maybe a brownout at rest: its note */
    for (int i = 0; i < NZ; ++i)                                      /* z blurred by rounding: a note or a reason */
        if (fabs(z[i]) > 0 && resolution[i] / fabs(z[i]) > s->blurred) return EC_DECLINED;
    if (accel0 < s->hair * rounding) return EC_DECLINED;              /* a hair's margin at rest: a note */
    /* the acceleration at half the free speed, z from z at rest (the lenient solve: its last iterate) */
    copy(x_half, s->x_rest, NX);
    x_half[s->i_speed] += 0.5 * free;
    copy(z_half, z, NZ);
    newton(c, x_half, z_half, s->start_rounds);
    if (call1(c, m->outputs, x_half, z_half, p, y_half)) return EC_DECLINED;
    const double accel_half = y_half[0];
    /* start.first_horizon and Simulator.scales */
    double slope = (accel0 - accel_half) / (0.5 * free);
    double v_run = isfinite(slope) && slope > 0 && accel0 / slope < 10 * free ? accel0 / slope : free;
    double tau = v_run / accel0, horizon, t_char = tau;
    if (s->target_is_position)
        horizon = 1.1 * (s->target / v_run + tau);
    else
        horizon = s->target < v_run ? -1.1 * tau * log1p(-s->target / v_run) : 5 * tau;
    if (s->in_distance && v_run < 100 * s->creep * free) return EC_DECLINED;   /* maybe creeping: the single solve sees */
    if (!(horizon < s->stiff * t_char)) return EC_DECLINED;                     /* stiff: IDAS */
    for (int i = 0; i < NX; ++i) floor[i] = s->floor * 1.0;
    {
        double reach = s->in_distance ? EC_MIN(sqrt(2 * accel0 * s->target), 10 * v_run) : free;
        floor[s->i_speed] = s->floor * EC_MIN(free, reach);
        floor[s->i_pos] = s->floor * (s->target_is_position ? s->target : free * t_char);
    }
    return run_begin(&L->r, s->x_rest, z, floor, s->i_target, s->i_speed, s->target, s->rtol,
                     s->first_step * t_char, s->t_max * t_char, s->max_steps, L->ts, L->xs, L->zs, L->ys, L->cap,
                     &L->n);
}

/* The end of lane L's point, its run ended with `code`: its figures into out (EC_SWEEP_FIGURES
 * of them), 1 if the single solve would take them as they are, 0 if it must solve the point. */
EC_INLINE int point_end(Lane *L, const EcStart *st, const EcSweepSettings *s, int code, double *out) {
    Ctx *c = &L->c;
    const EcModel *m = c->m;
    const int NX = m->nx, NY = m->ny, n = L->n;
    const double *p = c->p, *ts = L->ts, *xs = L->xs, *zs = L->zs, *ys = L->ys;
    if (code != EC_REACHED || n < 1) return 0;
    const casadi_real *rates = L->rest + NY;
    const double free = L->rest[2 * NY], emf = p[s->i_emf];
    /* Simulator._native's checks: time forward, the speed rising throughout (to 1e-9 of its
     * most), every output finite, the bus above zero */
    double v_top = -INFINITY;
    for (int i = 0; i < n; ++i) v_top = EC_MAX(v_top, xs[(size_t)i * NX + s->i_speed]);
    for (int i = 0; i < n; ++i) {
        const double *yi = ys + (size_t)i * NY;
        for (int r = 0; r < NY; ++r)
            if (!isfinite(yi[r])) return 0;
        if (!(yi[m->figure_row[EC_BUS_FIGURE]] > 0)) return 0;
        if (i > 0 && !(ts[i] - ts[i - 1] > 0)) return 0;
        if (i > 0 && !(xs[(size_t)i * NX + s->i_speed] - xs[(size_t)(i - 1) * NX + s->i_speed] > -1e-9 * v_top))
            return 0;
    }
    for (int i = 0; i < NX; ++i)
        if (!isfinite(xs[(size_t)(n - 1) * NX + i])) return 0;
    /* the peaks between the samples (ec_extremes, from the samples' speeds) */
    double v[n], start_rates[EC_FIGURES], best[EC_FIGURES];
    for (int i = 0; i < n; ++i) v[i] = xs[(size_t)i * NX + s->i_speed];
    for (int r = 0; r < EC_FIGURES; ++r) start_rates[r] = rates[m->figure_row[r]];
    const double t_hit = ts[n - 1];
    if (ec_extremes(m, p, n, v, ys, zs, start_rates, t_hit, best, EC_FIGURES)) return 0;
    if (s->i_limit >= 0) {   /* a limit held and the bus came near half the EMF: the limited branch's fold */
        double top = 0;
        for (int i = 0; i < n; ++i) top = EC_MAX(top, fabs(ys[(size_t)i * NY + m->figure_row[0]]));
        if (top >= (1 - 1e-3) * p[s->i_limit] && -best[EC_BUS_FIGURE] <= 0.5 * emf * (1 + 1e-6)) return 0;
    }
    /* transient._conditioning: an ill-conditioned time gets a note */
    const double v_end = xs[(size_t)(n - 1) * NX + s->i_speed];
    const double rate = s->target_is_position ? v_end : ys[(size_t)(n - 1) * NY];
    const double kappa = rate > 0 && t_hit > 0 ? s->target / (rate * t_hit) : INFINITY;
    if (!(kappa <= s->sensitive)) return 0;
    const double free_at_emf = free * p[s->i_emf] / p[s->i_nominal];   /* steady_state.free_speed_at_emf */
    const double loaded = loaded_speed(c, st, s, L->z, free_at_emf);
    if (!isfinite(loaded)) return 0;
    out[0] = t_hit; out[1] = v_end; out[2] = best[0]; out[3] = best[1]; out[4] = -best[EC_BUS_FIGURE];
    out[5] = loaded;
    return 1;
}

/* Lane L ready for its run's next step (run_ready), its points ended as they end (their
 * figures and flags written) and the next columns begun: 1 if it steps, 0 if no column is left. */
EC_INLINE int lane_ready(Lane *L, const EcStart *st, const EcSweepSettings *s, const double *P, int n, int *next,
                         double *out, int *vouched) {
    for (;;) {
        if (L->j >= 0) {
            if (L->code == EC_RUNNING) L->code = run_ready(&L->r);
            if (L->code == EC_RUNNING) return 1;
            double *o = out + (size_t)L->j * EC_SWEEP_FIGURES;
            vouched[L->j] = L->code != EC_DECLINED && point_end(L, st, s, L->code, o);
            if (!vouched[L->j])
                for (int k = 0; k < EC_SWEEP_FIGURES; ++k) o[k] = NAN;
            L->j = -1;
        }
        if (*next >= n) return 0;
        L->j = (*next)++;
        L->code = point_start(L, st, s, P + (size_t)L->j * s->n_p);
    }
}

/* The n columns of P (n_p numbers each, one after another): out[EC_SWEEP_FIGURES * j + k] the
 * figure k of column j (time to target, speed there, peak |motor current|, peak |supply
 * current|, lowest bus, loaded speed), vouched[j] 1 where the single solve would give the
 * same run, 0 where the caller must solve column j itself (its figures then NaN).  ts, xs,
 * zs, ys: the samples of the lanes' runs, each buffer in s->lanes equal parts, one a lane
 * (cap_t, cap_x, cap_z, cap_y the numbers each buffer holds), reused column by column.
 * Returns 0, or EC_BAD_CALL where the outputs' capacities (cap_out, cap_vouched) are short
 * or an index is out of range. */
EC_INLINE int sweep(const EcModel *m, const EcStart *st, const EcSweepSettings *s, const double *P, int n,
                    double *out, long cap_out, int *vouched, long cap_vouched, double *ts, double *xs, double *zs,
                    double *ys, long cap_t, long cap_x, long cap_z, long cap_y) {
    const int lanes = s->lanes;
    if (n < 0 || (long)n * EC_SWEEP_FIGURES > cap_out || (long)n > cap_vouched) return EC_BAD_CALL;
    if (st->n_rest != 2 * m->ny + 2 + m->nz || s->n_p < 1 || lanes < 1 || lanes > EC_LANES_MAX) return EC_BAD_CALL;
    const int idx[6] = {s->i_pos, s->i_speed, s->i_target, s->i_emf, s->i_nominal, s->i_limit};
    for (int i = 0; i < 6; ++i)
        if (idx[i] < (i == 5 ? -1 : 0) || idx[i] >= (i < 3 ? m->nx : s->n_p)) return EC_BAD_CALL;
    const long cap[4] = {cap_t / lanes, cap_x / lanes, cap_z / lanes, cap_y / lanes};   /* a lane's part of each */
    const int NX = m->nx, NZ = m->nz, NY = m->ny;
    casadi_int sz[4];
    sweep_work_sizes(m, st, sz);
    /* each lane's own work arrays and run, so that the runs' stages share no memory */
    const casadi_real *arg[lanes][sz[0]];
    casadi_real *res[lanes][sz[1]];
    casadi_int iw[lanes][sz[2]];
    casadi_real w[lanes][sz[3]], scratch[lanes][3 * (NZ + 1)], z_rest[lanes][NZ + 1], rest[lanes][st->n_rest],
        floor[lanes][NX];
    casadi_real x[lanes][NX], z[lanes][NZ + 1], k[lanes][DP_STAGES * NX], xn[lanes][NX], err[lanes][NX],
        z_acc[lanes][NZ + 1], y[lanes][NY], top[lanes][NX];
    Lane lane[lanes];
    for (int l = 0; l < lanes; ++l) {
        lane[l].c = (Ctx){m, 0, arg[l], res[l], iw[l], w[l], z[l], y[l], scratch[l], scratch[l] + NZ + 1,
                          scratch[l] + 2 * (NZ + 1), 0};
        lane[l].r = (Run){.c = &lane[l].c, .x = x[l], .k = k[l], .xn = xn[l], .err = err[l], .z_acc = z_acc[l],
                          .top = top[l]};
        lane[l].j = -1; lane[l].code = EC_RUNNING; lane[l].n = 0;
        lane[l].z = z_rest[l]; lane[l].rest = rest[l]; lane[l].floor = floor[l];
        lane[l].ts = ts + l * cap[0]; lane[l].xs = xs + l * cap[1]; lane[l].zs = zs + l * cap[2];
        lane[l].ys = ys + l * cap[3];
        for (int i = 0; i < 4; ++i) lane[l].cap[i] = cap[i];
    }
    int next = 0, live[lanes], failed[lanes];
    for (;;) {
        int any = 0;
        for (int l = 0; l < lanes; ++l) any |= live[l] = lane_ready(&lane[l], st, s, P, n, &next, out, vouched);
        if (!any) break;
        dp_step_lanes(NX, lane, lanes, live, failed);
        for (int l = 0; l < lanes; ++l)
            if (live[l]) lane[l].code = run_after(&lane[l].r, failed[l]);
    }
    return 0;
}

/* ec_sweep for the model MODEL and its EcStart START (constant expressions in the including
 * unit): the entry point NAME, with ec_sweep's arguments but those two. */
#define EC_SWEEP_SPECIALISED(NAME, MODEL, START)                                                           \
    int NAME(const EcSweepSettings *s, const double *P, int n, double *out, long cap_out, int *vouched,      \
             long cap_vouched, double *ts, double *xs, double *zs, double *ys, long cap_t, long cap_x,       \
             long cap_z, long cap_y) {                                                                      \
        return sweep(MODEL, START, s, P, n, out, cap_out, vouched, cap_vouched, ts, xs, zs, ys, cap_t, cap_x, \
                     cap_z, cap_y);                                                                         \
    }

int ec_sweep(const EcModel *m, const EcStart *st, const EcSweepSettings *s, const double *P, int n, double *out,
             long cap_out, int *vouched, long cap_vouched, double *ts, double *xs, double *zs, double *ys,
             long cap_t, long cap_x, long cap_z, long cap_y) {
    return sweep(m, st, s, P, n, out, cap_out, vouched, cap_vouched, ts, xs, zs, ys, cap_t, cap_x, cap_z, cap_y);
}

/* The loop's right-hand side (loop.c rates: dx/dt with z solved by Newton's steps from z) at
 * one state, `times` times over, z from the same guess each time: what benchmarks/bench_sweep.py
 * times for the compiled floor of a run (its cost times the stages a run evaluates).  Returns
 * 0, or 1 where z is not solved there. */
int ec_rates_repeated(const EcModel *m, const double *p, const double *x, const double *z0, int times) {
    EC_WORK(c, m, p);
    casadi_real z[m->nz + 1], xdot[m->nx];
    int bad = 0;
    for (int k = 0; k < times; ++k) {
        copy(z, z0, m->nz);
        bad |= rates(&c, x, z, xdot, 0);
    }
    return bad;
}
