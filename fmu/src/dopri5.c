/* Dormand-Prince 5(4): see dopri5.h. */
#include "dopri5.h"

#include <math.h>

/* Row s: the stage s+1's state from k1..ks; row 6 is the fifth-order solution (FSAL). */
static const double A[DP_STAGES][DP_STAGES - 1] = {
    {0},
    {1.0 / 5},
    {3.0 / 40, 9.0 / 40},
    {44.0 / 45, -56.0 / 15, 32.0 / 9},
    {19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729},
    {9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656},
    {35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84},
};
/* The fifth-order solution minus the embedded fourth-order one. */
static const double E[DP_STAGES] = {71.0 / 57600, 0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200, 22.0 / 525,
                                    -1.0 / 40};

int dp_step(int n, DpRates rates, void *ctx, const double *x, double h, double *k, double *xn, double *err) {
    for (int s = 1; s < DP_STAGES; s++) {
        for (int i = 0; i < n; i++) {
            double sum = 0;
            for (int j = 0; j < s; j++) sum += A[s][j] * k[j * n + i];
            xn[i] = x[i] + h * sum;
        }
        int failed = rates(ctx, s, xn, k + s * n);
        if (failed) return failed;
    }
    for (int i = 0; i < n; i++) {
        double sum = 0;
        for (int j = 0; j < DP_STAGES; j++) sum += E[j] * k[j * n + i];
        err[i] = h * sum;
    }
    return 0;
}

double dp_factor(double e) {
    return fmin(DP_GROW_MAX, fmax(DP_SHRINK_MIN, DP_SAFETY * pow(fmax(e, 1e-10), -0.2)));
}
