/* The compiled hybrid loop's location of a guard's crossing within a step (hybrid_loop.c, which
 * includes this file after automata.h): automata.h hy_locate_from's bracket and answer, its
 * trials by Newton's method on the guard with its rate along the DAE at each probe's end.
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
    double lo = 0, hi = h, lo_ind[n > 0 ? n : 1], at[n > 0 ? n : 1], rate[n > 0 ? n : 1];
    for (int r = 0; r < n; ++r) lo_ind[r] = ind0[r];
    int g = -1;
    for (int r = 0; r < n && g < 0; ++r)
        if (active[r] && ind1[r] > 0) g = r;
    if (g < 0) return 1;
    const double width = HY_LOCATE * h, margin = 0.5 * width;
    double f_lo = lo_ind[g], f_hi = ind1[g];
    int side = 0;   /* the bracket's end moved last: -1 hi, 1 lo (Illinois, for the secant's trials) */
    double hx = trial > 0 && trial < h ? trial : hi - f_hi * (hi - lo) / (f_hi - f_lo);
    for (int it = 0; it < HY_LOCATE_ROUNDS && hi - lo > width; ++it) {
        /* Strictly inside, as hy_locate_from's trials: the bracket always shrinks. */
        if (!(hx >= lo && hx <= hi)) hx = 0.5 * (lo + hi);
        else if (hx < lo + margin) hx = lo + margin;
        else if (hx > hi - margin) hx = hi - margin;
        int failed = probe(ctx, hx, at);
        if (failed) return failed;
        int first = -1;
        for (int r = 0; r < n && first < 0; ++r)
            if (active[r] && at[r] > 0) first = r;
        if (first >= 0) {
            if (first != g) { g = first; f_lo = lo_ind[g]; side = 0; }   /* another crossed first */
            hi = hx; f_hi = at[g];
            for (int r = 0; r < n; ++r) ind1[r] = at[r];
            if (side == -1) f_lo *= 0.5;
            side = -1;
        } else {
            lo = hx; f_lo = at[g];
            for (int r = 0; r < n; ++r) lo_ind[r] = at[r];
            if (side == 1) f_hi *= 0.5;
            side = 1;
        }
        if (!(hi - lo > width)) break;
        /* The next trial: Newton's from this probe, a quarter of the width past its estimate */
        double next = NAN;
        if (!probe_rates(ctx, rate) && isfinite(rate[g]) && rate[g] > 0) {
            const double step = -at[g] / rate[g];
            next = hx + step + (step > 0 ? 0.25 : -0.25) * width;
        }
        hx = next > lo && next < hi ? next : f_hi != f_lo ? hi - f_hi * (hi - lo) / (f_hi - f_lo) : 0.5 * (lo + hi);
    }
    *h_event = hi;
    return 0;
}

#endif
