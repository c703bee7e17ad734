/* Dormand-Prince 5(4) (Hairer, Norsett and Wanner, Solving ODEs I, II.5): the one
 * source of the method for both of EveryCalc's explicit integrators, the FMU's
 * Co-Simulation solver (fmu/src/solver.c) and the compiled single solve
 * (everycalc/simulate/compiled/loop.c, which reads this file from the shipped
 * sources, everycalc.fmu_sources).  Each caller keeps its own error norm (the FMU an
 * RMS over nominal values, the loop a maximum over each state's size) and its own
 * handling of a failed stage; the tableau, the step with its error estimate and the
 * step-size control are these. */
#ifndef EVERYCALC_DOPRI5_H
#define EVERYCALC_DOPRI5_H

#define DP_STAGES 7          /* k1..k7, the last at the step's end (first same as last) */
#define DP_SAFETY 0.9        /* of the step the error estimate asks for */
#define DP_GROW_MAX 5.0      /* the most a step may grow over the one before */
#define DP_SHRINK_MIN 0.2    /* the most a rejected step may shrink for its error */
#define DP_FAILED_SHRINK 0.25 /* a step whose stage could not be evaluated is retried this long */

/* dx/dt at the stage state x into dx: the caller's stage function.  ``stage`` is 1..6
 * (k2..k7; 6 is the step's end, where a caller also keeps z and its outputs); nonzero
 * if it cannot be evaluated there (no solution of the algebraic loop). */
typedef int (*DpRates)(void *ctx, int stage, const double *x, double *dx);

/* One step of length h from x, of n states.  k holds DP_STAGES * n values, stage
 * after stage; k[0..n) must be the rates at x on entry, and k[6n..7n) are the rates
 * at xn on return (the next step's k1).  xn receives the fifth-order solution (and
 * serves as the stages' scratch before), err h times the fifth-order solution's rates
 * minus the embedded fourth-order one's.  Returns the first nonzero of ``rates``, or 0. */
int dp_step(int n, DpRates rates, void *ctx, const double *x, double h, double *k, double *xn, double *err);

/* The next step over this one from its error norm e (1: on the tolerance): the
 * classical DP_SAFETY e^(-1/5), within [DP_SHRINK_MIN, DP_GROW_MAX]. */
double dp_factor(double e);

#endif
