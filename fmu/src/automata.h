/* Modes switched at events (everycalc/hybrid.py), in C: the one source of the rule for both
 * of EveryCalc's C engines, the compiled loop (everycalc/simulate/compiled/hybrid_loop.c, which
 * reads this file from the shipped sources) and the FMU (model.c in Model Exchange, solver.c
 * in Co-Simulation).  What it holds is the automata's table, generated per model as data
 * (each automaton's mode parameters, its modes' values, its transitions), and the stepping:
 *
 *   - a transition of the current mode may fire once `dwell` has passed in it (a time event,
 *     hy_next_time) and its guard indicator is > 0 (a state event) or it has no guard;
 *     a dwell that is a parameter (a supply limit's lower time, a brownout's off_time) is read
 *     from the run's p by hy_apply into each automaton's HyMode, so an FMU's start value or a
 *     study's point moves it;
 *   - the first transition listed that may fire, fires (hy_fire); the engine then solves z
 *     in the new modes and asks again, at most HY_CHAIN times at one instant;
 *   - within a step, the first active guard to turn positive is located by re-stepping
 *     (hy_locate): the engine's probe steps from the step's start for a trial length and
 *     gives the indicators there; the bracket shrinks to HY_LOCATE of the step, and the
 *     event is taken at its end where the guard is positive, so the rule "> 0" is exact.
 *
 * The indicator function (x, z, p) -> every indicator, one column, is the model's
 * generated code (hybrid.indicator_function); the table numbers its rows. */
#ifndef EVERYCALC_AUTOMATA_H
#define EVERYCALC_AUTOMATA_H

#include <math.h>

#define HY_CHAIN 8          /* hybrid.CHAIN: switches at one instant before the run chatters */
#define HY_LOCATE 1e-12     /* an event is located to this fraction of its step */
#define HY_LOCATE_ROUNDS 200
#define HY_TRANSITIONS 8    /* the most transitions an automaton has (the table asserts it) */

typedef struct {
    int source, target;     /* modes of the automaton, by index */
    int guard;              /* the indicator function's row, or -1: the dwell alone */
    double dwell;           /* s in `source` before it may fire, where dwell_param is -1 */
    int dwell_param;        /* the dwell's index in p (its value the dwell), or -1: `dwell` */
    int slot;               /* its index among the automaton's transitions: HyMode.dwell's */
} HyTransition;

typedef struct {
    int n_params;
    const int *params;              /* the mode parameters' indices in p */
    int n_modes;
    const double *values;           /* n_modes rows of n_params: each mode's values */
    int initial;
    int n_transitions;
    const HyTransition *transitions;
} HyAutomaton;

typedef struct {
    int n;                          /* automata */
    const HyAutomaton *automata;
    int n_indicators;               /* rows of the indicator function */
} HyTable;

/* One automaton's discrete state: its mode, when it entered it, and its transitions' dwells at
 * the run's parameters (hy_apply; plain data, so an FMU state copied or serialized keeps them). */
typedef struct {
    int mode;
    double entered;
    double dwell[HY_TRANSITIONS];
} HyMode;

/* When a transition's dwell ends: the one expression both the firing test and the time
 * events use, so an engine that lands on the time it was given finds the dwell over. */
static inline double hy_dwell_end(const HyMode *s, const HyTransition *tr) { return s->entered + s->dwell[tr->slot]; }

static inline void hy_start(const HyTable *T, HyMode *s, double t) {
    for (int a = 0; a < T->n; ++a) {
        s[a].mode = T->automata[a].initial;
        s[a].entered = t;
    }
}

/* The mode parameters of the current modes, written into p: the one place a mode changes p;
 * and the dwells read from p (a dwell parameter is no mode parameter: the run's value stays).
 * Every engine calls it after hy_start and after each switch. */
static inline void hy_apply(const HyTable *T, HyMode *s, double *p) {
    for (int a = 0; a < T->n; ++a) {
        const HyAutomaton *A = &T->automata[a];
        for (int j = 0; j < A->n_params; ++j) p[A->params[j]] = A->values[s[a].mode * A->n_params + j];
        for (int k = 0; k < A->n_transitions; ++k) {
            const HyTransition *tr = &A->transitions[k];
            s[a].dwell[tr->slot] = tr->dwell_param >= 0 ? p[tr->dwell_param] : tr->dwell;
        }
    }
}

/* active[r] = 1 where row r guards a transition of a current mode whose dwell is over at t:
 * its sign decides; the others are not watched. */
static inline void hy_active(const HyTable *T, const HyMode *s, double t, int *active) {
    for (int r = 0; r < T->n_indicators; ++r) active[r] = 0;
    for (int a = 0; a < T->n; ++a) {
        const HyAutomaton *A = &T->automata[a];
        for (int k = 0; k < A->n_transitions; ++k) {
            const HyTransition *tr = &A->transitions[k];
            if (tr->source == s[a].mode && tr->guard >= 0 && t >= hy_dwell_end(&s[a], tr)) active[tr->guard] = 1;
        }
    }
}

/* The first time after t at which a dwell of a current mode's transition ends (INFINITY: none). */
static inline double hy_next_time(const HyTable *T, const HyMode *s, double t) {
    double next = INFINITY;
    for (int a = 0; a < T->n; ++a) {
        const HyAutomaton *A = &T->automata[a];
        for (int k = 0; k < A->n_transitions; ++k) {
            const HyTransition *tr = &A->transitions[k];
            double end = hy_dwell_end(&s[a], tr);
            if (tr->source == s[a].mode && end > t && end < next) next = end;
        }
    }
    return next;
}

/* The first automaton (in order) with a transition that may fire at t, the indicators `ind`
 * at the current point: that automaton switched (entered at t), its index returned and the
 * transition's in *which; -1 where none fires. */
static inline int hy_fire(const HyTable *T, HyMode *s, double t, const double *ind, int *which) {
    for (int a = 0; a < T->n; ++a) {
        const HyAutomaton *A = &T->automata[a];
        for (int k = 0; k < A->n_transitions; ++k) {
            const HyTransition *tr = &A->transitions[k];
            if (tr->source != s[a].mode || !(t >= hy_dwell_end(&s[a], tr))) continue;
            if (tr->guard >= 0 && !(ind[tr->guard] > 0)) continue;
            s[a].mode = tr->target;
            s[a].entered = t;
            *which = k;
            return a;
        }
    }
    return -1;
}

/* Whether an active guard is positive in ind (the step that ends there crossed one). */
static inline int hy_crossed(const HyTable *T, const int *active, const double *ind) {
    for (int r = 0; r < T->n_indicators; ++r)
        if (active[r] && ind[r] > 0) return 1;
    return 0;
}

/* The engine's trial step: the indicators after a step of length h from the step's start
 * into ind; nonzero where the step cannot be taken. */
typedef int (*HyProbe)(void *ctx, double h, double *ind);

/* A bracket [lo, hi] of the first crossing of an active guard within a step, which hy_locate_from
 * and the compiled loop's hy_locate_rated (everycalc/simulate/compiled/hybrid_locate.h) shrink
 * alike: g the guard positive at hi (the first in order), f_lo and f_hi its values at the ends
 * (Illinois: the end kept twice in a row weighs half), side the end moved last (-1 hi, 1 lo, 0
 * none yet), lo_ind and hi_ind every indicator at the ends. */
typedef struct { double lo, hi, f_lo, f_hi; int g, side; double *lo_ind, *hi_ind; } HyBracket;

/* The bracket of a step of length h whose start has every active guard <= 0 (ind0, copied into
 * lo_ind) and whose end has one > 0 (ind1, which hi_ind then is): 0, or 1 where none is. */
static inline int hy_bracket(const HyTable *T, const int *active, const double *ind0, double *ind1, double h,
                             double *lo_ind, HyBracket *b) {
    const int n = T->n_indicators;
    for (int r = 0; r < n; ++r) lo_ind[r] = ind0[r];
    b->lo = 0; b->hi = h; b->g = -1; b->side = 0; b->lo_ind = lo_ind; b->hi_ind = ind1;
    for (int r = 0; r < n && b->g < 0; ++r)
        if (active[r] && ind1[r] > 0) b->g = r;
    if (b->g < 0) return 1;
    b->f_lo = lo_ind[b->g]; b->f_hi = ind1[b->g];
    return 0;
}

/* The secant of the bracket's ends on its guard (the middle where its values there are equal). */
static inline double hy_secant(const HyBracket *b) {
    return b->f_hi != b->f_lo ? b->hi - b->f_hi * (b->hi - b->lo) / (b->f_hi - b->f_lo) : 0.5 * (b->lo + b->hi);
}

/* A trial moved strictly inside the bracket, so that it always shrinks: a point within `margin`
 * of an end to the margin there, not to the middle (it is an end the secant has all but converged
 * on: a guard met to rounding at lo, the other end far; bisections from there took some 17-40
 * more probes a crossing, each a step of the DAE), so that the probe there closes the bracket
 * beside it (Brent's least step, as his zero); one outside it, or NaN, to the middle. */
static inline double hy_inside(const HyBracket *b, double hx, double margin) {
    if (!(hx >= b->lo && hx <= b->hi)) return 0.5 * (b->lo + b->hi);
    if (hx < b->lo + margin) return b->lo + margin;
    if (hx > b->hi - margin) return b->hi - margin;
    return hx;
}

/* The probe at hx, with the indicators `at` there, kept as the bracket's end on its side: hi where
 * an active guard is positive (the first in order, which the bracket follows from then on where
 * it is another: another crossed first), else lo. */
static inline void hy_keep(const HyTable *T, const int *active, HyBracket *b, double hx, const double *at) {
    const int n = T->n_indicators;
    int first = -1;
    for (int r = 0; r < n && first < 0; ++r)
        if (active[r] && at[r] > 0) first = r;
    if (first >= 0) {
        if (first != b->g) { b->g = first; b->f_lo = b->lo_ind[b->g]; b->side = 0; }
        b->hi = hx; b->f_hi = at[b->g];
        for (int r = 0; r < n; ++r) b->hi_ind[r] = at[r];
        if (b->side == -1) b->f_lo *= 0.5;
        b->side = -1;
    } else {
        b->lo = hx; b->f_lo = at[b->g];
        for (int r = 0; r < n; ++r) b->lo_ind[r] = at[r];
        if (b->side == 1) b->f_hi *= 0.5;
        b->side = 1;
    }
}

/* The first crossing of an active guard in a step of length h whose start has every active
 * guard <= 0 (ind0) and whose end has one > 0 (ind1): the least length found at which one is
 * positive, within HY_LOCATE * h of the crossing (Illinois' regula falsi on the guard that
 * crossed, switching to another where it crosses first).  ind1 receives the indicators
 * there.  Returns 0, or the probe's failure.  hy_locate_from takes its first trial at `trial`
 * where that lies inside the step (an engine's estimate of the crossing), hy_locate the secant's. */
static inline int hy_locate_from(const HyTable *T, const int *active, const double *ind0, double *ind1, double h,
                                 double trial, HyProbe probe, void *ctx, double *h_event) {
    const int n = T->n_indicators;
    double lo_ind[n > 0 ? n : 1], at[n > 0 ? n : 1];
    HyBracket b;
    if (hy_bracket(T, active, ind0, ind1, h, lo_ind, &b)) return 1;
    for (int it = 0; it < HY_LOCATE_ROUNDS && b.hi - b.lo > HY_LOCATE * h; ++it) {
        double hx = hy_inside(&b, it == 0 && trial > 0 && trial < h ? trial : hy_secant(&b), 0.5 * HY_LOCATE * h);
        int failed = probe(ctx, hx, at);
        if (failed) return failed;
        hy_keep(T, active, &b, hx, at);
    }
    *h_event = b.hi;
    return 0;
}

static inline int hy_locate(const HyTable *T, const int *active, const double *ind0, double *ind1, double h,
                            HyProbe probe, void *ctx, double *h_event) {
    return hy_locate_from(T, active, ind0, ind1, h, NAN, probe, ctx, h_event);
}

/* A crossing no step end shows: an active guard under zero at both ends of a step of length h
 * (ind0, ind1) that may pass zero and come back inside it, as a bus dips under a brownout's
 * level at the corner where a current limit lets go, a few microseconds of a step.  The test is
 * IDAS's (everycalc/simulate/idas/stretch.py may_cross) on the guard's tangents at the step's
 * ends, its rates along the DAE there (rate0, rate1: hybrid.indicator_rate at the step's first
 * and last stages): "ahead", the start's tangent reaching zero within the step, or "behind",
 * the end's reaching zero going back.  Such a guard's largest value in the step is searched
 * for by golden section (it rises, then falls) until an active guard is positive there: 1,
 * with the length in *h_pos and the indicators there in ind1; 0 where none is (*probed set
 * where the probe has run: the engine's step state is the last probe's, to be stepped again);
 * 2 where a probe fails.  hy_locate then finds the first crossing in
 * [0, *h_pos]. */
#define HY_HIDDEN_ROUNDS 40   /* golden-section probes at most a guard: the bracket to 5e-9 of the step */

static inline int hy_may_cross(double g0, double g1, double rate0, double rate1, double h) {
    return g0 <= 0 && g1 <= 0 && ((rate0 > 0 && g0 + rate0 * h >= 0) || (rate1 < 0 && g1 - rate1 * h >= 0));
}

/* hy_hidden's probe at length hx: the guard r's value there in *f; 1 where an active guard is
 * positive there (the indicators then in ind1, hx in *h_pos), 2 where the probe fails, else 0. */
static inline int hy_probe_guard(const HyTable *T, const int *active, int r, double hx, HyProbe probe, void *ctx,
                                 double *at, double *f, double *ind1, double *h_pos) {
    const int n = T->n_indicators;
    if (probe(ctx, hx, at)) return 2;
    *f = at[r];
    if (!hy_crossed(T, active, at)) return 0;
    for (int o = 0; o < n; ++o) ind1[o] = at[o];
    *h_pos = hx;
    return 1;
}

static inline int hy_hidden(const HyTable *T, const int *active, const double *ind0, double *ind1,
                            const double *rate0, const double *rate1, double h, HyProbe probe, void *ctx,
                            double *h_pos, int *probed) {
    const int n = T->n_indicators;
    const double g = 0.6180339887498949;
    double at[n > 0 ? n : 1];
    int got;
    *probed = 0;
    for (int r = 0; r < n; ++r) {
        if (!active[r] || !hy_may_cross(ind0[r], ind1[r], rate0[r], rate1[r], h)) continue;
        double a = 0, b = h, x1 = b - g * (b - a), x2 = a + g * (b - a), f1, f2;
        *probed = 1;
        if ((got = hy_probe_guard(T, active, r, x1, probe, ctx, at, &f1, ind1, h_pos)) ||
            (got = hy_probe_guard(T, active, r, x2, probe, ctx, at, &f2, ind1, h_pos))) return got;
        for (int it = 0; it < HY_HIDDEN_ROUNDS; ++it) {
            if (f1 < f2) {   /* the largest lies in [x1, b] */
                a = x1; x1 = x2; f1 = f2; x2 = a + g * (b - a);
                if ((got = hy_probe_guard(T, active, r, x2, probe, ctx, at, &f2, ind1, h_pos))) return got;
            } else {         /* in [a, x2] */
                b = x2; x2 = x1; f2 = f1; x1 = b - g * (b - a);
                if ((got = hy_probe_guard(T, active, r, x1, probe, ctx, at, &f1, ind1, h_pos))) return got;
            }
        }
    }
    return 0;
}

#endif
