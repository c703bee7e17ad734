/* Dormand-Prince 5(4) (Hairer, Norsett and Wanner, Solving ODEs I, II.5) for
 * der(x) = f(x, z(x), p), z from the algebraic loop at each stage.
 *
 * Why an explicit pair: the flat DAE has no electrical time constant (the
 * motors have no inductance), so it is not stiff; its only sharp features are
 * the limits' corners, rounded over 1e-6 of their size, which error control
 * crosses with a few short steps.  The step size is carried from one
 * communication step to the next, so a 1 ms master costs one or two steps per
 * call and a 100 ms master the steps the accuracy needs.  The method itself
 * (tableau, step, step-size control) is dopri5.h, shared with the compiled loop.
 * So is the automata's rule (automata.h): steps end on each dwell's end, and where an
 * active guard turns positive within a step, its first crossing is located by re-stepping
 * and the step cut there; the modes switch at the event (model_events) inside the
 * communication step.  A guard under zero at both ends of a step whose tangents there say it
 * may pass zero inside it (automata.h hy_hidden, the compiled loop's test and IDAS's) is
 * searched for inside the step first.
 */
#include "solver.h"
#include "dopri5.h"
#include "automata.h"

#include <math.h>
#include <string.h>

#define MAX_STEPS 500000
/* The steps aim at a tenth of the tolerance asked: a step across a limit's
 * corner (rounded over 1e-6 of its size) has an error its embedded estimate
 * underrates, by up to a few hundred times at 1e-8 (an arm's 40 A limit letting
 * go: 2.9e-6 of the speed's range), and by about ten at a tenth of it. */
#define TOLERANCE_FACTOR 0.1

/* Weights: the absolute tolerance is the relative one times each state's
 * nominal value, as CVode's is in fmpy, so metres and radians weigh alike. */
static double weighted_norm(const Instance *S, const double *v, const double *x0, const double *x1) {
    double sum = 0;
    for (int i = 0; i < NX; i++) {
        double scale = TOLERANCE_FACTOR * S->d.rtol * (X_NOMINAL[i] + fmax(fabs(x0[i]), x1 ? fabs(x1[i]) : 0));
        sum += (v[i] / scale) * (v[i] / scale);
    }
    return sqrt(sum / NX);
}

/* Hairer's starting step from the derivative and its change over a trial step. */
static double initial_step(Instance *S, const double *f0, double remaining) {
    double d0 = weighted_norm(S, S->d.x, S->d.x, NULL), d1 = weighted_norm(S, f0, S->d.x, NULL);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    h0 = fmin(h0, remaining);
    double x1[NX], f1[NX], z[ALLOC(NZ)], df[NX];
    for (int i = 0; i < NX; i++) x1[i] = S->d.x[i] + h0 * f0[i];
    if (model_rhs(S, x1, z, f1) != ST_OK) return h0 * 1e-3;
    for (int i = 0; i < NX; i++) df[i] = f1[i] - f0[i];
    double d2 = weighted_norm(S, df, S->d.x, NULL) / h0, dmax = fmax(d1, d2);
    double h1 = dmax <= 1e-15 ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / dmax, 1.0 / 5);
    return fmin(100 * h0, h1);
}

/* The stages' z: scratch, and the step's end's kept (z_new) as the next anchor. */
typedef struct { Instance *S; double *z, *z_new; } Stages;

static int stage_rates(void *ctx, int stage, const double *x, double *dx) {
    Stages *st = ctx;
    return model_rhs(st->S, x, stage == DP_STAGES - 1 ? st->z_new : st->z, dx) != ST_OK;
}

/* automata.h's probe: the step of length h from the step's start, the indicators at its end. */
typedef struct { Stages *stages; double *k, *x_new, *err; } Probe;

static int probe(void *ctx, double h, double *ind) {
    Probe *pr = ctx;
    Instance *S = pr->stages->S;
    if (dp_step(NX, stage_rates, pr->stages, S->d.x, h, pr->k, pr->x_new, pr->err)) return 1;
    return model_indicators_at(S, pr->x_new, pr->stages->z_new, ind) != ST_OK;
}

/* The point (its time t) is an event: the automata switch there (model_events), and the next
 * step starts from the new modes' rates k1.  ind and rate receive the indicators and their
 * rates there. */
static int switch_modes(Instance *S, double t, double *k1, double *ind, double *rate) {
    S->d.time = t;
    S->d.valid = 0;
    int switched, status = model_events(S, &switched);
    if (status != ST_OK) return status;
    if ((status = model_update(S)) != ST_OK) return status;
    model_accept(S);
    memcpy(k1, S->d.dx, sizeof S->d.dx);
    if ((status = model_indicators_at(S, S->d.x, S->d.z, ind)) != ST_OK) return status;
    return model_indicator_rates_at(S, S->d.x, S->d.z, k1, rate);
}

int solver_advance(Instance *S, double t_end) {
    int status = model_update(S);
    if (status != ST_OK) return status;
    model_accept(S);  /* the inputs may have changed since the last step: the stages start from here */
    double k[DP_STAGES][NX], x_new[NX], err[NX], z[ALLOC(NZ)], z_new[ALLOC(NZ)], ind0[ALLOC(NI)], ind1[ALLOC(NI)];
    double rate0[ALLOC(NI)], rate1[ALLOC(NI)];   /* the indicators' rates at the step's ends */
    int active[ALLOC(NI)];
    double t = S->d.time;
    memcpy(k[0], S->d.dx, sizeof k[0]);
    if (model_indicators_at(S, S->d.x, S->d.z, ind0) != ST_OK
        || model_indicator_rates_at(S, S->d.x, S->d.z, k[0], rate0) != ST_OK) return ST_ERROR;
    if (!(S->d.h > 0)) S->d.h = initial_step(S, k[0], t_end - t);
    int rejected = 0;
    for (int n = 0; t < t_end; n++) {
        /* Steps end on the next dwell's end (a time event) and on the first guard crossing. */
        const double t_event = model_next_event(S), stop = fmin(t_end, t_event);
        if (t_event <= t) {  /* a dwell ends here: switch, and step on */
            if (switch_modes(S, t, k[0], ind0, rate0) != ST_OK) return ST_ERROR;
            continue;
        }
        model_active(S, t, active);
        if (n == MAX_STEPS) {
            model_log(S, ST_ERROR, "The solver took %d steps from t = %.9g s without reaching %.9g s.", MAX_STEPS,
                      S->d.time, t_end);
            return ST_ERROR;
        }
        double h = S->d.h;
        int last = t + 1.01 * h >= stop;  /* no sliver of a step left before t_end or the event */
        if (last) h = stop - t;
        Stages stages = {S, z, z_new};
        int failed = dp_step(NX, stage_rates, &stages, S->d.x, h, k[0], x_new, err) != 0;
        double e = failed ? HUGE_VAL : weighted_norm(S, err, S->d.x, x_new);
        int crossed = 0;
        double h_cross = h;
        Probe pr = {&stages, k[0], x_new, err};
        if (e <= 1.0 && NI > 0) {
            if (model_indicators_at(S, x_new, z_new, ind1) != ST_OK) return ST_ERROR;
            crossed = model_crossed(active, ind1);
            if (!crossed) {  /* one passing zero and back inside the step, by its ends' tangents */
                int probed = 0;
                if (model_indicator_rates_at(S, x_new, z_new, k[DP_STAGES - 1], rate1) != ST_OK) return ST_ERROR;
                crossed = model_hidden(active, ind0, ind1, rate0, rate1, h, probe, &pr, &h_cross, &probed);
                if (crossed == 2 || (!crossed && probed  /* the step as it was: the probes overwrote it */
                                     && dp_step(NX, stage_rates, &stages, S->d.x, h, k[0], x_new, err))) {
                    model_log(S, ST_ERROR, "After t = %.9g s the solver could not search its step for an event.", t);
                    return ST_ERROR;
                }
            }
        }
        if (e <= 1.0) {
            double grow = dp_factor(e), taken = h;
            if (rejected) grow = fmin(grow, 1.0);
            if (crossed) {  /* the first crossing, located as the compiled loop locates it */
                if (model_locate(active, ind0, ind1, h_cross, probe, &pr, &taken)
                    || dp_step(NX, stage_rates, &stages, S->d.x, taken, k[0], x_new, err)) {
                    model_log(S, ST_ERROR, "After t = %.9g s the solver could not locate an event.", t);
                    return ST_ERROR;
                }
            }
            /* A step cut short to land on t_end or an event says nothing about the next one. */
            S->d.h = last || crossed ? fmax(S->d.h, h * grow) : h * grow;
            t = crossed ? t + taken : last ? stop : t + h;
            memcpy(S->d.x, x_new, sizeof x_new);
            memcpy(S->d.anchor, z_new, sizeof S->d.anchor);
            memcpy(k[0], k[DP_STAGES - 1], sizeof k[0]);
            memcpy(ind0, ind1, sizeof ind0);
            memcpy(rate0, rate1, sizeof rate0);   /* where no switch follows: this end's, computed above */
            rejected = 0;
            if (crossed || (last && stop == t_event)) {
                S->d.valid = 0;
                if (switch_modes(S, t, k[0], ind0, rate0) != ST_OK) return ST_ERROR;
            }
        } else {
            /* A stage with no solution of the loop (past a fold) or too large an error. */
            S->d.h = h * (failed ? DP_FAILED_SHRINK : dp_factor(e));
            rejected = 1;
            if (S->d.h < 1e-14 * fmax(1.0, fabs(t))) {
                S->d.time = t;
                S->d.valid = 0;
                if (failed)
                    model_log(S, ST_ERROR, "Just after t = %.9g s the algebraic loop has no solution: the bus "
                              "voltage collapses (the battery cannot deliver, through its resistance, the power "
                              "the motors draw).", t);
                else
                    model_log(S, ST_ERROR, "At t = %.9g s the step size fell below %.3g s: the model changes too "
                          "sharply there.", t, S->d.h);
                return ST_ERROR;
            }
        }
    }
    S->d.time = t_end;
    S->d.valid = 0;  /* outputs are computed on request, from the new anchor */
    return ST_OK;
}
