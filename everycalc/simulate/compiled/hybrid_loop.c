/* The compiled single solve with modes switched at events (everycalc/hybrid.py): loop.c's
 * Dormand-Prince loop, integrating in the current modes, and fmu/src/automata.h's rule
 * between them, the same C as the FMU's.  Included by a model's unit after loop.c (it uses
 * its Ctx, rates and keep), with the model's automata table and indicator function.
 *
 * After each accepted step the indicators at its end are evaluated; where an active guard
 * turned positive, the first crossing is located by re-stepping from the step's start
 * (automata.h hy_locate, to 1e-12 of the step) and the step is cut there; where none did, a
 * guard whose tangent at either end of the step reaches zero inside it is searched for first
 * (automata.h hy_hidden, IDAS's test: the rates from the step's first and last stages).
 * Steps are cut at the dwells' ends too (time events).  At an event the modes switch (automata.h hy_fire),
 * their parameters are written into p, z is solved again by the loop's Newton steps (from
 * the z all the new modes together had when last left, else from the z the new mode had when it
 * was last left, else from the old mode's, else damped: hybrid_switch.h), and the new
 * modes' transitions are checked at once, up to HY_CHAIN switches at one instant.  Each
 * switch is recorded (time, automaton, source, target) and the point is sampled on both
 * sides of it.  The target is located as loop.c locates it, in whatever mode it is reached.
 *
 * Several targets (mechanisms sharing a supply: simulate/several_compiled.py): each state's
 * crossing of its target is located so, the earliest of those crossed in a step first; the
 * run goes on from there as from an accepted step's end (a guard crossed later in the step is
 * found again by the next) until every target is reached.  One target: the same operations. */
#ifndef EC_INLINE   /* loop.c's (which defines it), unless the including unit has it already */
#include "loop.c"
#endif
#include "automata.h"
#include "hybrid_switch.h"
#include "hybrid_guess.h"
#include "hybrid_locate.h"

/* The hybrid run's codes beyond loop.h's. */
enum { EC_STUCK = 8, EC_CHATTERS = 9, EC_NO_SWITCH = 10 };
#define EC_NO_PROGRESS 1e-12    /* a state that moved less than this of its size between two events has not */
#define EC_SETS 16              /* the sets of modes whose z is kept as each was last left (set_of) */

EC_INLINE int indicators(HyCtx *h, const casadi_real *x, const casadi_real *z, double *ind) {
    if (h->hy->table->n_indicators == 0) return 0;
    h->arg[0] = x; h->arg[1] = z; h->arg[2] = h->c->p;
    h->res[0] = ind;
    if (h->hy->indicators(h->arg, h->res, h->iw, h->w, 0)) return 1;
    for (int r = 0; r < h->hy->table->n_indicators; ++r)
        if (!isfinite(ind[r])) return 1;
    return 0;
}

/* The indicators' rates at (x, z) where the states move at xdot: hy_hidden's tangents. */
EC_INLINE int indicator_rates(HyCtx *h, const casadi_real *x, const casadi_real *z, const casadi_real *xdot,
                              double *rate) {
    if (h->hy->table->n_indicators == 0) return 0;
    h->arg[0] = x; h->arg[1] = z; h->arg[2] = h->c->p; h->arg[3] = xdot;
    h->res[0] = rate;
    if (h->hy->rates(h->arg, h->res, h->iw, h->w, 0)) return 1;
    for (int r = 0; r < h->hy->table->n_indicators; ++r)
        if (!isfinite(rate[r])) return 1;
    return 0;
}

/* The step of length len from the step's start (x, z_acc) into xn, z and the outputs, none where
 * they hold it already (most often the located event's, the last probe's: the same numbers); any
 * other step from x sets stepped NAN.  Not inlined: a copy of the stages for each caller made the
 * unit's build under the sanitizers (tools/sanitize.py) run past the compiler's time limit. */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static int restep(HyCtx *h, double len) {
    const EcModel *m = h->c->m;
    if (h->stepped == len) return 0;
    h->len = len;
    copy(h->c->z, h->z_acc, m->nz);
    int failed = dp_step(m->nx, step_rates, h, h->x, len, h->k, h->xn, h->err);
    h->stepped = failed ? NAN : len;
    return failed;
}

/* automata.h's probe: the step of length len from the step's start, its indicators. */
static int probe(void *ctx, double len, double *ind) {
    HyCtx *h = ctx;
    if (restep(h, len)) return 1;
    return indicators(h, h->xn, h->c->z, ind);
}

/* hybrid_locate.h's rates: the indicators' at the end of the last probe (its last stage's rates). */
static int probe_rates(void *ctx, double *rate) {
    HyCtx *h = ctx;
    return indicator_rates(h, h->xn, h->c->z, h->k + (DP_STAGES - 1) * h->c->m->nx, rate);
}

/* Where the cubic of the guard's values (g0 <= 0 < g1) and rates (r0, r1) at a step's ends first
 * passes zero (NAN: nowhere): hy_locate_from's first trial, which the secant on the values alone
 * reached after two or three probes (a bus falling faster as the speed rises). */
EC_INLINE double tangent_crossing(double g0, double g1, double r0, double r1, double len) {
    const double d0 = r0 * len, d1 = r1 * len;
#define EC_HERMITE(s) ((((2 * g0 - 2 * g1 + d0 + d1) * (s) + (3 * g1 - 3 * g0 - 2 * d0 - d1)) * (s) + d0) * (s) + g0)
    double lo = 0, hi = 1;
    for (int q = 1; q <= 16; ++q)   /* the first of 16 parts where it turns positive */
        if (EC_HERMITE(q / 16.0) > 0) { lo = (q - 1) / 16.0; hi = q / 16.0; break; }
    if (!(EC_HERMITE(hi) > 0)) return NAN;
    for (int it = 0; it < 40; ++it) {
        double mid = 0.5 * (lo + hi);
        if (EC_HERMITE(mid) > 0) hi = mid; else lo = mid;
    }
#undef EC_HERMITE
    return hi * len;
}

/* From (x0, z0) at t = 0, in the automata's initial modes (p's mode parameters replaced by
 * theirs), until each state i_targets[j] (j < n_targets) has reached targets[j] (hit_t[j] the
 * time, NAN until then): ec_solve's samples (with the point sampled again after each switch, at
 * the same time) and the switches in sw_t (time) and sw (automaton, transition's source, target:
 * three a switch), *n_sw of them, and where sw_k is given, the index of the sample each switch's
 * new modes begin with (the one before it: the state it left).  Returns ec_solve's codes, and
 * EC_STUCK where the modes and the state after an event are those after the one before (the
 * run would repeat forever), EC_CHATTERS past HY_CHAIN switches at one instant, EC_NO_SWITCH
 * where z cannot be solved after a switch. */
EC_INLINE int solve_hybrid(const EcModel *m, const EcHybrid *hy, const double *p0, const double *x0,
                           const double *z0, const double *floor, int n_targets, const int *i_targets,
                           const double *targets, double *hit_t, double rtol, double h0, double t_max,
                           int max_steps, double *ts, double *xs, double *zs, double *ys, long cap_t, long cap_x,
                           long cap_z, long cap_y, int *n, double *sw_t, int *sw, int *sw_k, long cap_sw,
                           int *n_sw) {
    const int N = m->nx, NZ = m->nz, NI = hy->table->n_indicators, NA = hy->table->n;
    const HyTable *T = hy->table;
    const long cap[4] = {cap_t, cap_x, cap_z, cap_y};
    *n = 0; *n_sw = 0;
    if (!(n_targets >= 1)) return EC_BAD_CALL;
    for (int j = 0; j < n_targets; ++j) {
        if (!(i_targets[j] >= 0 && i_targets[j] < N)) return EC_BAD_CALL;
        hit_t[j] = NAN;
    }
    int n_open = n_targets, crossed[n_targets];
    double p[hy->n_p];
    copy(p, p0, hy->n_p);
    EC_WORK(c, m, p);
    casadi_int isz[4] = {3, 1, 0, 0}, rsz[4] = {4, 1, 0, 0};   /* the work of both functions: the larger */
    hy->indicators_work(&isz[0], &isz[1], &isz[2], &isz[3]);
    hy->rates_work(&rsz[0], &rsz[1], &rsz[2], &rsz[3]);
    for (int q = 0; q < 4; ++q) isz[q] = EC_MAX(isz[q], rsz[q]);
    const casadi_real *iarg[EC_MAX(isz[0], 4)];
    casadi_real *ires[EC_MAX(isz[1], 1)], iw_w[isz[3] + 1];
    casadi_int iw_i[isz[2] + 1];
    casadi_real x[N], z[NZ + 1], k[DP_STAGES * N], xn[N], err[N], z_acc[NZ + 1], y[m->ny], top[N];
    casadi_real stage_z[DP_STAGES * (NZ + 1)], stage_z2[DP_STAGES * (NZ + 1)], before_z[HY_BEFORE * (NZ + 1)];
    double ind0[NI + 1], ind1[NI + 1], rate0[NI + 1], rate1[NI + 1], before_x[N];
    int have_rate0 = 0;   /* rate0 is the rates at the step's start (the step before's end's) */
    int active[NI + 1], modes_before[NA + 1], total_modes = 0;
    double pending_before[NA + 1];
    for (int a = 0; a < NA; ++a) total_modes += T->automata[a].n_modes;
    casadi_real memory[(total_modes + 1) * (NZ + 1)];  /* z as each mode was last left */
    int remembered[total_modes + 1], first_mode[NA + 1];
    int sets[EC_SETS * NA + 1], n_sets = 0, oldest = 0;   /* set_of's: their modes, and z as each was left */
    casadi_real set_z[EC_SETS * (NZ + 1)];
    for (int a = 0, o = 0; a < NA; o += T->automata[a].n_modes, ++a) first_mode[a] = o;
    for (int i = 0; i < total_modes; ++i) remembered[i] = 0;
    HyCtx hc = {.c = &c, .hy = hy, .arg = iarg, .res = ires, .iw = iw_i, .w = iw_w, .x = x, .z_acc = z_acc, .k = k,
                .xn = xn, .err = err, .stepped = NAN, .stage_z = stage_z, .stage_z2 = stage_z2, .before_z = before_z};
    HyMode s[NA + 1];
    double t = 0, h = h0;
    int events = 0;
    /* When the modes last switched, and each guard's crossing last located, its time from there */
    double t_switched = 0, delay[NI + 1];
    for (int r = 0; r < NI; ++r) delay[r] = NAN;
    c.z = z; c.y = y;
    c.second_round = 1;
    hy_start(T, s, 0.0);
    hy_apply(T, s, p);
    copy(x, x0, N);
    for (int i = 0; i < N; ++i) top[i] = EC_MAX(fabs(x0[i]), floor[i]);
    copy(z, z0, NZ);
    if (resolve(&c, x, z, k, y)) return EC_NO_START;
    if (keep(m, n, t, x, z, y, ts, xs, zs, ys, cap)) return EC_BUFFER_FULL;
    for (int steps = 0;; ++steps) {
        /* -- an event at t: switch while a transition fires -- */
        int switched = 0;
        for (;;) {
            int which, a;
            if (indicators(&hc, x, z, ind0)) return EC_NO_SWITCH;
            int from[NA + 1];
            for (int b = 0; b < NA; ++b) from[b] = s[b].mode;
            if ((a = hy_fire(T, s, t, ind0, &which)) < 0) break;
            if (switched == HY_CHAIN) return EC_CHATTERS;
            if (*n_sw >= cap_sw) return EC_BUFFER_FULL;
            sw_t[*n_sw] = t;
            sw[3 * *n_sw] = a; sw[3 * *n_sw + 1] = from[a]; sw[3 * *n_sw + 2] = s[a].mode;
            ++*n_sw; ++switched;
            hc.n_before = 0;   /* the step before's z are the old modes' */
            int left = first_mode[a] + from[a], entered = first_mode[a] + s[a].mode;
            copy(memory + (size_t)left * (NZ + 1), z, NZ);
            remembered[left] = 1;
            int e = set_of(sets, n_sets, NA, from);
            if (e < 0) {   /* a set not kept: in a free entry, else in the oldest's */
                e = n_sets < EC_SETS ? n_sets++ : oldest;
                if (e == oldest && n_sets == EC_SETS) oldest = (oldest + 1) % EC_SETS;
                for (int b = 0; b < NA; ++b) sets[e * NA + b] = from[b];
            }
            copy(set_z + (size_t)e * (NZ + 1), z, NZ);
            hy_apply(T, s, p);
            if (sw_k) sw_k[*n_sw - 1] = *n;   /* the sample kept below */
            copy(z_acc, z, NZ);
            /* First from the z these modes together had when last left (a brownout's cycles pass
             * the same sets at states that differ little: 1-2 Newton rounds, where the entered
             * mode's own z took 4), then as before. */
            int entered_set[NA + 1], settled = 0;
            for (int b = 0; b < NA; ++b) entered_set[b] = s[b].mode;
            if ((e = set_of(sets, n_sets, NA, entered_set)) >= 0) {
                copy(z, set_z + (size_t)e * (NZ + 1), NZ);
                settled = !resolve(&c, x, z, k, y);
            }
            if (!settled && !(remembered[entered]
                              && (copy(z, memory + (size_t)entered * (NZ + 1), NZ), !resolve(&c, x, z, k, y)))) {
                copy(z, z_acc, NZ);
                if (resolve(&c, x, z, k, y) && (copy(z, z_acc, NZ), resolve_damped(&c, x, z, k, y))) {
                    /* last: from the z the modes together had when last left, damped */
                    if ((e = set_of(sets, n_sets, NA, entered_set)) < 0) return EC_NO_SWITCH;
                    const casadi_real *was = set_z + (size_t)e * (NZ + 1);
                    copy(z, was, NZ);
                    if (resolve(&c, x, z, k, y) && (copy(z, was, NZ), resolve_damped(&c, x, z, k, y)))
                        return EC_NO_SWITCH;
                }
            }
            if (keep(m, n, t, x, z, y, ts, xs, zs, ys, cap)) return EC_BUFFER_FULL;
        }
        if (switched) {
            /* The same modes and state as after the event before: every later one repeats it. */
            int same = events > 0;
            for (int a = 0; a < NA && same; ++a) same = modes_before[a] == s[a].mode;
            /* and each dwell that has yet to end as far off (a supply limit's timer running
             * while the outputs brown out at every re-enable from rest: its lower limit ends it) */
            double pending[NA + 1];
            for (int a = 0; a < NA; ++a) pending[a] = pending_dwell(&T->automata[a], &s[a], t);
            for (int a = 0; a < NA && same; ++a) same = pending[a] == pending_before[a];
            for (int i = 0; i < N && same; ++i)
                same = fabs(x[i] - before_x[i]) <= EC_NO_PROGRESS * EC_MAX(top[i], floor[i]);
            if (same) return EC_STUCK;
            for (int a = 0; a < NA; ++a) modes_before[a] = s[a].mode, pending_before[a] = pending[a];
            copy(before_x, x, N);
            ++events;
            t_switched = t;
        }
        /* -- a step in the current modes, cut at the next dwell's end -- */
        hy_active(T, s, t, active);
        have_rate0 = 0;
        int watched = 0;   /* an active guard: hy_hidden's tangents to compute */
        for (int r = 0; r < NI; ++r) watched |= active[r];
        const double t_event = hy_next_time(T, s, t);
        for (;; ++steps) {
            if (steps >= max_steps) return EC_MAX_STEPS;
            if (t_event - t <= 1e-14 * EC_MAX(t, h0)) { t = t_event; break; }  /* on it already */
            const int landing = t + h >= t_event;
            const double len = landing ? t_event - t : h;
            if (!(len > 1e-14 * EC_MAX(t, h0))) return EC_STEP_VANISHED;
            copy(z_acc, z, NZ);
            new_step(&hc, len);
            if (dp_step(N, step_rates, &hc, x, len, k, xn, err)) {
                copy(z, z_acc, NZ);
                h = len * DP_FAILED_SHRINK;
                continue;
            }
            double e = 0;
            for (int i = 0; i < N; ++i)
                e = EC_MAX(e, fabs(err[i]) / (rtol * (m->settings.abstol_fraction * EC_MAX(top[i], fabs(xn[i]))
                                                      + EC_MAX(fabs(x[i]), fabs(xn[i])))));
            if (!(e <= 1)) {
                copy(z, z_acc, NZ);
                h = len * dp_factor(e);
                continue;
            }
            double taken = len;
            int state_event = 0;
            if (indicators(&hc, xn, z, ind1)) return EC_NO_SWITCH;
            double h_cross = len;
            int hidden = 0, probed = 0;
            if (watched && !hy_crossed(T, active, ind1)) {
                /* the tangents at the step's ends: its first stage (x's rates) and its last (xn's) */
                if ((!have_rate0 && indicator_rates(&hc, x, z_acc, k, rate0))
                    || indicator_rates(&hc, xn, z, k + (DP_STAGES - 1) * N, rate1)) return EC_NO_SWITCH;
                have_rate0 = 1;
                hidden = hy_hidden(T, active, ind0, ind1, rate0, rate1, len, probe, &hc, &h_cross, &probed);
                if (hidden == 2 || (!hidden && probed && restep(&hc, len))) return EC_STEP_VANISHED;
            }
            if (hidden || hy_crossed(T, active, ind1)) {
                double first = NAN;   /* a crossing at the step's end: the tangents' estimate of it */
                int g = -1;
                for (int r = 0; r < NI && g < 0; ++r)
                    if (active[r] && ind1[r] > 0) g = r;
                if (!hidden && g >= 0 && (have_rate0 || !indicator_rates(&hc, x, z_acc, k, rate0))
                    && !indicator_rates(&hc, xn, z, k + (DP_STAGES - 1) * N, rate1))
                    first = tangent_crossing(ind0[g], ind1[g], rate0[g], rate1[g], len);
                /* A brownout's cycles repeat: the outputs browning out again as long after the
                 * re-enable as the time before, to 1e-7 s or to the bit once the speed has settled,
                 * where the tangents' estimate is some 3 % of the step off.  That time again is the
                 * first trial where it lies within a tenth of the step of the tangents' estimate. */
                if (g >= 0 && isfinite(delay[g])) {
                    const double again = t_switched + delay[g] - t;
                    if (again > 0 && again < h_cross && (isnan(first) || fabs(again - first) < 0.1 * len))
                        first = again;
                }
                if (hy_locate_rated(T, active, ind0, ind1, h_cross, first, probe, probe_rates, &hc, &taken))
                    return EC_STEP_VANISHED;
                for (int r = 0, done = 0; r < NI && !done; ++r)
                    if (active[r] && ind1[r] > 0) delay[r] = t + taken - t_switched, done = 1;
                if (restep(&hc, taken)) return EC_STEP_VANISHED;
                state_event = 1;
            }
            int n_crossed = 0;
            for (int j = 0; j < n_targets; ++j)
                if (isnan(hit_t[j]) && xn[i_targets[j]] >= targets[j]) crossed[n_crossed++] = j;
            if (n_crossed) {
                /* A target within the step (or before its event): loop.c's secant on the length;
                 * of several, each located from the step's end, the earliest landed on. */
                double hx;
                int j = crossed[0];
                if (n_crossed > 1) {
                    double first = INFINITY;
                    for (int q = 0; q < n_crossed; ++q) {
                        if (restep(&hc, taken) || (hc.stepped = NAN, onto_target(&c, x, z_acc, taken, k, xn, err,
                                                               i_targets[crossed[q]], targets[crossed[q]], &hx)))
                            return EC_STEP_VANISHED;
                        if (hx < first) first = hx, j = crossed[q];
                    }
                    if (restep(&hc, taken)) return EC_STEP_VANISHED;
                }
                hc.stepped = NAN;
                if (onto_target(&c, x, z_acc, taken, k, xn, err, i_targets[j], targets[j], &hx)) return EC_STEP_VANISHED;
                if (keep(m, n, t + hx, xn, z, y, ts, xs, zs, ys, cap)) return EC_BUFFER_FULL;
                /* and those there already, reached at the same instant (two identical drivetrains) */
                for (int q = 0; q < n_crossed; ++q)
                    if (crossed[q] == j || xn[i_targets[crossed[q]]] >= targets[crossed[q]]) {
                        hit_t[crossed[q]] = t + hx;
                        --n_open;
                    }
                if (n_open == 0) return EC_REACHED;
                hc.n_before = 0;   /* the step's stages are not the landing's */
                /* On from the landing as from a step's end: its indicators (and any guard positive
                 * there fired) at the events' head. */
                t += hx;
                copy(x, xn, N);
                copy(k, k + (DP_STAGES - 1) * N, N);
                for (int i = 0; i < N; ++i) top[i] = EC_MAX(top[i], fabs(x[i]));
                if (t > t_max) return EC_PAST_T_MAX;
                h = EC_MAX(len * dp_factor(e), h);
                break;
            }
            step_taken(&hc, state_event ? taken : len);
            t = state_event ? t + taken : landing ? t_event : t + len;
            copy(x, xn, N);
            copy(k, k + (DP_STAGES - 1) * N, N);
            for (int i = 0; i < N; ++i) top[i] = EC_MAX(top[i], fabs(x[i]));
            if (keep(m, n, t, x, z, y, ts, xs, zs, ys, cap)) return EC_BUFFER_FULL;
            if (t > t_max) return EC_PAST_T_MAX;
            h = EC_MAX(len * dp_factor(e), landing || state_event ? h : 0);
            if (state_event || landing) break;
            copy(ind0, ind1, NI);
            copy(rate0, rate1, NI);   /* this step's end's tangents: the next one's start's */
        }
    }
}

/* The hybrid solve for the model MODEL with its automata HYBRID (constant expressions in the
 * including unit): the entry points NAME (one target) and NAME##_several (n_targets, their hit
 * times and each switch's sample: solve_hybrid's arguments but those two), one copy of the loop. */
#define EC_HYBRID_SPECIALISED(NAME, MODEL, HYBRID)                                                           \
    int NAME##_several(const double *p, const double *x0, const double *z0, const double *floor,             \
                       int n_targets, const int *i_targets, const double *targets, double *hit_t, double rtol, \
                       double h0, double t_max, int max_steps, double *ts, double *xs, double *zs, double *ys,  \
                       long cap_t, long cap_x, long cap_z, long cap_y, int *n, double *sw_t, int *sw,          \
                       int *sw_k, long cap_sw, int *n_sw) {                                                    \
        return solve_hybrid(MODEL, HYBRID, p, x0, z0, floor, n_targets, i_targets, targets, hit_t, rtol, h0,   \
                            t_max, max_steps, ts, xs, zs, ys, cap_t, cap_x, cap_z, cap_y, n, sw_t, sw, sw_k,    \
                            cap_sw, n_sw);                                                                     \
    }                                                                                                          \
    int NAME(const double *p, const double *x0, const double *z0, const double *floor, int i_target,         \
             double target, double rtol, double h0, double t_max, int max_steps, double *ts, double *xs,      \
             double *zs, double *ys, long cap_t, long cap_x, long cap_z, long cap_y, int *n, double *sw_t,    \
             int *sw, long cap_sw, int *n_sw) {                                                               \
        double hit_t;                                                                                          \
        return NAME##_several(p, x0, z0, floor, 1, &i_target, &target, &hit_t, rtol, h0, t_max, max_steps, ts, \
                              xs, zs, ys, cap_t, cap_x, cap_z, cap_y, n, sw_t, sw, 0, cap_sw, n_sw);           \
    }
