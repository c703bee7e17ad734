/* Dormand-Prince 5(4) (Hairer, Norsett and Wanner, Solving ODEs I, II.5): the one
 * source of the method for both of EveryCalc's explicit integrators, the FMU's
 * Co-Simulation solver (fmu/src/solver.c) and the compiled single solve
 * (everycalc/simulate/compiled/loop.c, which reads this file from the shipped
 * sources, everycalc.fmu_sources).  Each caller keeps its own error norm (the FMU an
 * RMS over nominal values, the loop a maximum over each state's size) and its own
 * handling of a failed stage; the tableau, the step with its error estimate and the
 * step-size control are these.
 *
 * A header of static inline functions, not a unit of its own: inlined, the step calls
 * its caller's stage function directly (a call through the pointer cost the compiled
 * loop 2-3% of its time on the bundled models). */
#ifndef EVERYCALC_DOPRI5_H
#define EVERYCALC_DOPRI5_H

#include <math.h>

#define DP_STAGES 7           /* k1..k7, the last at the step's end (first same as last) */
#define DP_SAFETY 0.9         /* of the step the error estimate asks for */
#define DP_GROW_MAX 5.0       /* the most a step may grow over the one before */
#define DP_SHRINK_MIN 0.2     /* the most a rejected step may shrink for its error */
#define DP_FAILED_SHRINK 0.25 /* a step whose stage could not be evaluated is retried this long */

/* Row s: stage s+1's state from k1..ks; row 6 is the fifth-order solution (FSAL). */
static const double DP_A[DP_STAGES][DP_STAGES - 1] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84},
};
/* The fifth-order solution minus the embedded fourth-order one. */
static const double DP_E[DP_STAGES] = {71.0 / 57600, 0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200,
                                       22.0 / 525, -1.0 / 40};

/* dx/dt at the stage state x into dx: the caller's stage function.  ``stage`` is 1..6
 * (k2..k7; 6 is the step's end, where a caller also keeps z and its outputs); nonzero
 * if it cannot be evaluated there (no solution of the algebraic loop). */
typedef int (*DpRates)(void *ctx, int stage, const double *x, double *dx);

/* Stage s+1's state (s = 1..6; 6: the fifth-order solution) from x and k1..ks into xn, the
 * tableau's zeros left out: the one writing of the stages, for dp_step and for a caller that
 * steps several runs stage by stage (compiled/sweep.c).  Called with a constant s, inlined,
 * the switch folds away: a loop over the tableau's rows cost the compiled loop 5% on a model
 * of two states. */
static inline void dp_stage_state(int n, int s, const double *x, double h, const double *k, double *xn) {
    const double *k1 = k, *k2 = k + n, *k3 = k + 2 * n, *k4 = k + 3 * n, *k5 = k + 4 * n, *k6 = k + 5 * n;
    const double (*a)[DP_STAGES - 1] = DP_A;
    int i;
    switch (s) {
    case 1: for (i = 0; i < n; i++) xn[i] = x[i] + h * (a[1][0] * k1[i]); break;
    case 2: for (i = 0; i < n; i++) xn[i] = x[i] + h * (a[2][0] * k1[i] + a[2][1] * k2[i]); break;
    case 3: for (i = 0; i < n; i++) xn[i] = x[i] + h * (a[3][0] * k1[i] + a[3][1] * k2[i] + a[3][2] * k3[i]); break;
    case 4:
        for (i = 0; i < n; i++)
            xn[i] = x[i] + h * (a[4][0] * k1[i] + a[4][1] * k2[i] + a[4][2] * k3[i] + a[4][3] * k4[i]);
        break;
    case 5:
        for (i = 0; i < n; i++)
            xn[i] = x[i] + h * (a[5][0] * k1[i] + a[5][1] * k2[i] + a[5][2] * k3[i] + a[5][3] * k4[i]
                                + a[5][4] * k5[i]);
        break;
    default:  /* 6; a[6][1] is 0 */
        for (i = 0; i < n; i++)
            xn[i] = x[i] + h * (a[6][0] * k1[i] + a[6][2] * k3[i] + a[6][3] * k4[i] + a[6][4] * k5[i]
                                + a[6][5] * k6[i]);
    }
}

/* h times the fifth-order rates' combination minus the embedded fourth-order one's, into err. */
static inline void dp_error(int n, double h, const double *k, double *err) {
    const double *k1 = k, *k3 = k + 2 * n, *k4 = k + 3 * n, *k5 = k + 4 * n, *k6 = k + 5 * n, *k7 = k + 6 * n;
    const double *e = DP_E;
    for (int i = 0; i < n; i++)  /* e[1] is 0 */
        err[i] = h * (e[0] * k1[i] + e[2] * k3[i] + e[3] * k4[i] + e[4] * k5[i] + e[5] * k6[i] + e[6] * k7[i]);
}

/* One step of length h from x, of n states.  k holds DP_STAGES * n values, stage after
 * stage; k[0..n) must be the rates at x on entry, and k[6n..7n) are the rates at xn on
 * return (the next step's k1).  xn receives the fifth-order solution (and serves as the
 * stages' scratch before), err its error estimate (dp_error).  Returns the first nonzero
 * of ``rates``, or 0.  The stages one by one, each with its constant s (dp_stage_state). */
static inline int dp_step(int n, DpRates rates, void *ctx, const double *x, double h, double *k, double *xn,
                          double *err) {
    int failed;
    dp_stage_state(n, 1, x, h, k, xn);
    if ((failed = rates(ctx, 1, xn, k + n))) return failed;
    dp_stage_state(n, 2, x, h, k, xn);
    if ((failed = rates(ctx, 2, xn, k + 2 * n))) return failed;
    dp_stage_state(n, 3, x, h, k, xn);
    if ((failed = rates(ctx, 3, xn, k + 3 * n))) return failed;
    dp_stage_state(n, 4, x, h, k, xn);
    if ((failed = rates(ctx, 4, xn, k + 4 * n))) return failed;
    dp_stage_state(n, 5, x, h, k, xn);
    if ((failed = rates(ctx, 5, xn, k + 5 * n))) return failed;
    dp_stage_state(n, 6, x, h, k, xn);
    if ((failed = rates(ctx, 6, xn, k + 6 * n))) return failed;
    dp_error(n, h, k, err);
    return 0;
}

/* The next step over this one from its error norm e (1: on the tolerance): the
 * classical DP_SAFETY e^(-1/5), within [DP_SHRINK_MIN, DP_GROW_MAX]; a norm that is
 * not a number shrinks the step (fmax would take it for no error and grow it fivefold). */
static inline double dp_factor(double e) {
    if (!(e == e)) return DP_SHRINK_MIN;
    return fmin(DP_GROW_MAX, fmax(DP_SHRINK_MIN, DP_SAFETY * pow(fmax(e, 1e-10), -0.2)));
}

#endif
