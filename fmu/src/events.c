/* The automata (fmu/src/automata.h, the compiled loop's rule too) in the FMU: the event
 * indicators an importer watches (Model Exchange), the switches at an event (both
 * interfaces), the next time event; model.c holds the table (MODEL_AUTOMATA) and the
 * indicator function (model_indicators_at), Co-Simulation's steps (solver.c) call these. */
#include "model.h"

#include <math.h>

#define INDICATOR_MARGIN 1e-9  /* Model Exchange's event indicators: see model_indicators */

/* The indicators at the current point, all of them (z solved). */
static int all_indicators(Instance *S, double *ind) {
    int status = model_update(S);
    if (status != ST_OK) return status;
    if (model_indicators_at(S, S->d.x, S->d.z, ind) == ST_OK) return ST_OK;
    model_log(S, ST_ERROR, "At t = %.9g s an event indicator is not a number.", S->d.time);
    return ST_ERROR;
}

int model_indicators(Instance *S, double *ind, size_t ni) {
    if (ni != NI) {
        model_log(S, ST_ERROR, "This FMU has %d event indicators, not %zu.", NI, ni);
        return ST_ERROR;
    }
    double all[ALLOC(NI)];
    int active[ALLOC(NI)], status = all_indicators(S, all);
    if (status != ST_OK) return status;
    hy_active(MODEL_AUTOMATA, S->d.hy, S->d.time, active);
    /* An importer's root finder returns a point within its rounding of the root, where the
     * FMU's own z (Newton's, to 1e-12) may put the guard a hair under 0, and the event would
     * not fire; the crossing it is given is the guard's at INDICATOR_MARGIN of (1 + its
     * size) past 0: positive beyond doubt there, and 1e-9 V / (the bus's rate) late, ~1e-12 s. */
    for (int r = 0; r < NI; r++) ind[r] = active[r] ? all[r] - INDICATOR_MARGIN * (1 + fabs(all[r])) : -1.0;
    return ST_OK;
}

int model_events(Instance *S, int *switched) {
    *switched = 0;
    /* An importer lands on a time event within its rounding of the time it was given (fmpy
     * takes times within math.isclose's 1e-9 for one): on it. */
    double next = hy_next_time(MODEL_AUTOMATA, S->d.hy, S->d.time);
    if (next - S->d.time <= 1e-9 * fmax(1.0, fabs(S->d.time))) S->d.time = next;
    for (;;) {
        double ind[ALLOC(NI)];
        int which, status = all_indicators(S, ind);
        if (status != ST_OK) return status;
        int from[ALLOC(N_AUTOMATA)];
        for (int a = 0; a < N_AUTOMATA; a++) from[a] = S->d.hy[a].mode;
        int a = hy_fire(MODEL_AUTOMATA, S->d.hy, S->d.time, ind, &which);
        if (a < 0) return ST_OK;
        if (*switched == HY_CHAIN) {
            model_log(S, ST_ERROR, "At t = %.9g s the modes switched %d times at one instant: they chatter.",
                      S->d.time, HY_CHAIN);
            return ST_ERROR;
        }
        ++*switched;
        model_log(S, ST_OK, "t = %.12g s: automaton %d leaves mode %d for %d.", S->d.time, a, from[a],
                  S->d.hy[a].mode);
        hy_apply(MODEL_AUTOMATA, S->d.hy, S->d.p);
        S->d.valid = 0;
        status = model_update(S);  /* z in the new modes: Newton from the old modes' z, else continuation */
        if (status != ST_OK) return status;
        model_accept(S);
    }
}

double model_next_event(Instance *S) { return hy_next_time(MODEL_AUTOMATA, S->d.hy, S->d.time); }

void model_active(Instance *S, double t, int *active) { hy_active(MODEL_AUTOMATA, S->d.hy, t, active); }

int model_crossed(const int *active, const double *ind) { return hy_crossed(MODEL_AUTOMATA, active, ind); }

int model_locate(const int *active, const double *ind0, double *ind1, double h, HyProbe probe, void *ctx,
                 double *h_event) {
    return hy_locate(MODEL_AUTOMATA, active, ind0, ind1, h, probe, ctx, h_event);
}

int model_hidden(const int *active, const double *ind0, double *ind1, const double *rate0, const double *rate1,
                 double h, HyProbe probe, void *ctx, double *h_pos, int *probed) {
    return hy_hidden(MODEL_AUTOMATA, active, ind0, ind1, rate0, rate1, h, probe, ctx, h_pos, probed);
}
