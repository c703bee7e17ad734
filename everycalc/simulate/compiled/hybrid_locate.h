/* The compiled hybrid loop's location of a guard's crossing within a step (hybrid_loop.c, which
 * includes this file after automata.h): automata.h's bracket (HyBracket: hy_bracket, hy_inside,
 * hy_keep, hy_secant, hy_locate_from's own) and answer, its trials by Newton's method on the guard
 * with its rate along the DAE at each probe's end.
 *
 * hy_locate_from (the FMU's too) takes its trials by regula falsi (Illinois) on the guard's values
 * alone: six or seven probes a brownout's crossing, each a step of the DAE from the step's start,
 * the most of such a run's work.  The engine has more at each probe: the rates at its end (the
 * step's last stage), hence the guard's rate there (automata_table.indicator_rates), the slope of
 * the guard in the probe's length to the step's own error.  Newton's trials from it close on the
 * crossing quadratically; once its next step is under the bracket's width, the trial is set just
 * past the crossing (a quarter of the width), so that it lands on the other side and closes the
 * bracket with the probe before.  A trial outside the bracket, or a rate that is not finite or
 * not of the guard's sign of change, falls back on hy_locate_from's secant of the bracket's ends.  The answer
 * is hy_locate_from's: the least length found at which an active guard is positive, within
 * HY_LOCATE of the step from the greatest at which none is. */
#ifndef EVERYCALC_HYBRID_LOCATE_H
#define EVERYCALC_HYBRID_LOCATE_H

#include "automata.h"

/* The indicators' rates at the end of the engine's last probe into rate; nonzero where they cannot
 * be evaluated. */
typedef int (*HyProbeRates)(void *ctx, double *rate);

static inline int hy_locate_rated(const HyTable *T, const int *active, const double *ind0, double *ind1, double h,
                                  double trial, HyProbe probe, HyProbeRates probe_rates, void *ctx,
                                  double *h_event) {
    const int n = T->n_indicators;
    double lo_ind[n > 0 ? n : 1], at[n > 0 ? n : 1], rate[n > 0 ? n : 1];
    HyBracket b;
    if (hy_bracket(T, active, ind0, ind1, h, lo_ind, &b)) return 1;
    const double width = HY_LOCATE * h, margin = 0.5 * width;
    double hx = trial > 0 && trial < h ? trial : hy_secant(&b);
    for (int it = 0; it < HY_LOCATE_ROUNDS && b.hi - b.lo > width; ++it) {
        hx = hy_inside(&b, hx, margin);   /* as hy_locate_from's trials: the bracket always shrinks */
        int failed = probe(ctx, hx, at);
        if (failed) return failed;
        hy_keep(T, active, &b, hx, at);
        if (!(b.hi - b.lo > width)) break;
        /* The next trial: Newton's from this probe, a quarter of the width past its estimate */
        double next = NAN;
        if (!probe_rates(ctx, rate) && isfinite(rate[b.g]) && rate[b.g] > 0) {
            const double step = -at[b.g] / rate[b.g];
            next = hx + step + (step > 0 ? 0.25 : -0.25) * width;
        }
        hx = next > b.lo && next < b.hi ? next : hy_secant(&b);
    }
    *h_event = b.hi;
    return 0;
}

#endif
