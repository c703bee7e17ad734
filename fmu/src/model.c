/* The generic model core: values by reference, parameter checks, and the
 * algebraic loop solved by Newton's method (see model.h). */
#define EVERYCALC_MODEL_TABLES
#include "model.h"
#include "model_functions.h"
#include "solver.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* As the Python side's rootfinder (everycalc/studies/evaluate.py ROOT_OPTS):
 * residuals are torques, forces and currents of any size, so convergence is on
 * the step, with the residual as a backstop. */
#define NEWTON_ABSTOL 1e-9
#define NEWTON_STEPTOL 1e-12
#define NEWTON_MAX_ITER 100
#define DEFAULT_RTOL 1e-8

#define MAX2(a, b) ((a) > (b) ? (a) : (b))
#define SZ_ARG MAX2(MAX2(MAX2(MAX2(ec_residual_SZ_ARG, ec_derivatives_SZ_ARG), ec_outputs_SZ_ARG), ec_indicators_SZ_ARG), \
               ec_indicator_rates_SZ_ARG)
#define SZ_RES MAX2(MAX2(MAX2(MAX2(ec_residual_SZ_RES, ec_derivatives_SZ_RES), ec_outputs_SZ_RES), ec_indicators_SZ_RES), \
               ec_indicator_rates_SZ_RES)
#define SZ_IW MAX2(MAX2(MAX2(MAX2(ec_residual_SZ_IW, ec_derivatives_SZ_IW), ec_outputs_SZ_IW), ec_indicators_SZ_IW), \
               ec_indicator_rates_SZ_IW)
#define SZ_W MAX2(MAX2(MAX2(MAX2(ec_residual_SZ_W, ec_derivatives_SZ_W), ec_outputs_SZ_W), ec_indicators_SZ_W), \
               ec_indicator_rates_SZ_W)

typedef int (*CasadiFn)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);

/* Every generated function takes (x, z, p); the results go to r0 and r1. */
static int eval(CasadiFn f, const double *x, const double *z, const double *p, double *r0, double *r1) {
    const casadi_real *arg[ALLOC(SZ_ARG)] = {x, NZ > 0 ? z : NULL, p};
    casadi_real *res[ALLOC(SZ_RES)] = {r0, r1};
    casadi_int iw[ALLOC(SZ_IW)];
    casadi_real w[ALLOC(SZ_W)];
    return f(arg, res, iw, w, 0);
}

/* b := A^-1 b for a dense column-major n x n A (n is 1 to 3 here), partial pivoting. */
static int solve_dense(double *A, double *b, int n) {
    for (int k = 0; k < n; k++) {
        int piv = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(A[i + k * n]) > fabs(A[piv + k * n])) piv = i;
        if (!(fabs(A[piv + k * n]) > 0)) return 0;
        if (piv != k) {
            for (int j = 0; j < n; j++) {
                double t = A[k + j * n]; A[k + j * n] = A[piv + j * n]; A[piv + j * n] = t;
            }
            double t = b[k]; b[k] = b[piv]; b[piv] = t;
        }
        for (int i = k + 1; i < n; i++) {
            double m = A[i + k * n] / A[k + k * n];
            for (int j = k + 1; j < n; j++) A[i + j * n] -= m * A[k + j * n];
            b[i] -= m * b[k];
        }
    }
    for (int k = n - 1; k >= 0; k--) {
        for (int j = k + 1; j < n; j++) b[k] -= A[k + j * n] * b[j];
        b[k] /= A[k + k * n];
    }
    return 1;
}

/* z solving g(x, z, p) = 0 from the guess in z; 1 on convergence. */
static int newton(const double *x, const double *p, double *z) {
#if NZ == 0
    (void)x; (void)p; (void)z;
    return 1;
#else
    double g[NZ], J[NZ * NZ];
    for (int it = 0; it < NEWTON_MAX_ITER; it++) {
        if (eval(ec_residual, x, z, p, g, J)) return 0;
        double g_max = 0, step_max = 0;
        for (int i = 0; i < NZ; i++) {
            if (!isfinite(g[i])) return 0;
            g_max = MAX2(g_max, fabs(g[i]));
        }
        if (g_max <= NEWTON_ABSTOL) return 1;
        if (!solve_dense(J, g, NZ)) return 0;
        for (int i = 0; i < NZ; i++) {
            z[i] -= g[i];
            step_max = MAX2(step_max, fabs(g[i]));
        }
        if (!isfinite(step_max)) return 0;
        if (step_max <= NEWTON_STEPTOL) return 1;
    }
    return 0;
#endif
}

/* The operating point as the Python side finds it (Evaluator.z_continued):
 * from z = 0 (each bus among z at its EMF: I_BUS_Z) with no battery resistance
 * (every supply's), where each bus is its
 * battery's EMF and the loop all but linear, then with the resistances in; if
 * that fails (a battery cannot feed the limited motors), the same with every
 * current limit left out first.  With resistance and a limit the loop has two
 * roots at rest; this picks the one a real system reaches as its current
 * builds up. */
static int z_continued(const double *x, const double *p, double *z) {
    double q[NP];
    int starts = N_LIMITS > 0 ? 2 : 1;
    for (int s = 0; s < starts; s++) {
        memset(z, 0, sizeof(double) * ALLOC(NZ));
        for (int b = 0; b < N_BUS_GUESS; b++) z[I_BUS_Z[b]] = p[I_BUS_EMF[b]];
        memcpy(q, p, sizeof q);
        for (int r = 0; r < N_RESISTANCES; r++) q[I_RESISTANCES[r]] = 0;
        if (s == 1)
            for (int l = 0; l < N_LIMITS; l++) q[I_LIMITS[l]] *= NO_LIMIT_FACTOR;
        int ok = newton(x, q, z);
        if (ok && s == 1) {
            for (int r = 0; r < N_RESISTANCES; r++) q[I_RESISTANCES[r]] = p[I_RESISTANCES[r]];
            ok = newton(x, q, z);
        }
        if (ok && newton(x, p, z)) return 1;
    }
    return 0;
}

/* Newton from the last accepted solution keeps the branch the run is on; where
 * that branch ends (a brownout: the battery can no longer feed the limit), the
 * continuation finds the one the system drops to, as the Python side does. */
static int solve_z(Instance *S, const double *x, double *z) {
    if (S->d.initialized) {
        memcpy(z, S->d.anchor, sizeof(double) * ALLOC(NZ));
        if (newton(x, S->d.p, z)) return 1;
    }
    return z_continued(x, S->d.p, z);
}

int model_rhs(Instance *S, const double *x, double *z, double *dx) {
    if (!solve_z(S, x, z)) return ST_ERROR;
    if (eval(ec_derivatives, x, z, S->d.p, dx, NULL)) return ST_ERROR;
    for (int i = 0; i < NX; i++)
        if (!isfinite(dx[i])) return ST_ERROR;
    return ST_OK;
}

static int no_operating_point(Instance *S) {
    model_log(S, ST_ERROR, "At t = %.9g s the algebraic loop has no solution: the bus voltage collapses "
              "(the battery cannot deliver, through its resistance, the power the motors draw).", S->d.time);
    return ST_ERROR;
}

int model_update(Instance *S) {
    if (S->d.valid) return ST_OK;
    if (model_rhs(S, S->d.x, S->d.z, S->d.dx) != ST_OK) return no_operating_point(S);
    if (eval(ec_outputs, S->d.x, S->d.z, S->d.p, S->d.y, S->d.c)) return no_operating_point(S);
    S->d.valid = 1;
    return ST_OK;
}

static int check_pairs(Instance *S);

int model_initialize(Instance *S) {
    if (check_pairs(S) != ST_OK) return ST_ERROR;
    hy_start(&HY_TABLE, S->d.hy, S->d.time);  /* the initial modes, their parameters in p */
    hy_apply(&HY_TABLE, S->d.hy, S->d.p);
    S->d.valid = 0;
    S->d.initialized = 0;  /* a fresh continuation, whatever was solved before */
    int status = model_update(S);
    if (status != ST_OK) return status;
    S->d.initialized = 1;
    model_accept(S);
    int switched;
    return model_events(S, &switched);  /* a guard positive at the start fires at once */
}

int model_indicators_at(Instance *S, const double *x, const double *z, double *ind) {
    if (NI == 0) return ST_OK;
    if (eval(ec_indicators, x, z, S->d.p, ind, NULL)) return ST_ERROR;
    for (int r = 0; r < NI; r++)
        if (!isfinite(ind[r])) return ST_ERROR;
    return ST_OK;
}

int model_indicator_rates_at(Instance *S, const double *x, const double *z, const double *xdot, double *rate) {
    if (NI == 0) return ST_OK;
    const casadi_real *arg[ALLOC(SZ_ARG)] = {x, NZ > 0 ? z : NULL, S->d.p, xdot};
    casadi_real *res[ALLOC(SZ_RES)] = {rate};
    casadi_int iw[ALLOC(SZ_IW)];
    casadi_real w[ALLOC(SZ_W)];
    if (ec_indicator_rates(arg, res, iw, w, 0)) return ST_ERROR;
    for (int r = 0; r < NI; r++)
        if (!isfinite(rate[r])) return ST_ERROR;
    return ST_OK;
}

/* The automata's table, for events.c (config.h's tables are this unit's). */
const HyTable *const MODEL_AUTOMATA = &HY_TABLE;

void model_accept(Instance *S) {
    if (S->d.valid) memcpy(S->d.anchor, S->d.z, sizeof S->d.anchor);
}

void model_set_states(Instance *S, const double *x) {
    memcpy(S->d.x, x, sizeof S->d.x);
    S->d.valid = 0;
}

void model_log(Instance *S, int status, const char *format, ...) {
    if (!S || !S->log || (status == ST_OK && !S->logging_on)) return;
    char message[512];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    S->log(S, status, status >= ST_ERROR ? "logStatusError" : status == ST_WARNING ? "logStatusWarning" : "logEvents",
           message);
}

/* The same sentence as everycalc/components/base.py Param.validate (within). */
static int check_parameter(Instance *S, int i, const char *name, double v) {
    const char *unit = strcmp(P_UNIT[i], "1") != 0 ? P_UNIT[i] : NULL;
    if (!isfinite(v)) {
        model_log(S, ST_ERROR, "%s must be a finite number%s%s, got %g.", name, unit ? " in " : "",
                  unit ? unit : "", v);
        return ST_ERROR;
    }
    int above = P_LO_OPEN[i] ? v > P_LO[i] : v >= P_LO[i];
    if (above && v <= P_HI[i] && (!P_WHOLE[i] || v == floor(v))) return ST_OK;
    model_log(S, ST_ERROR, "%s must be %sin %c%g, %g]%s%s, got %g.", name, P_WHOLE[i] ? "a whole number " : "",
              P_LO_OPEN[i] ? '(' : '[', P_LO[i], P_HI[i], unit ? " " : "", unit ? unit : "", v);
    return ST_ERROR;
}

/* Parameters that must stay below another (the free current below the stall current):
   checked when initialization ends, since they are set one at a time. */
static int check_pairs(Instance *S) {
    for (int i = 0; i < NP; i++) {
        int j = P_BELOW[i];
        if (j >= 0 && !(S->d.p[i] < S->d.p[j])) {
            model_log(S, ST_ERROR, "%s must be less than %s, got %g and %g.", P_NAME[i], P_NAME[j], S->d.p[i],
                      S->d.p[j]);
            return ST_ERROR;
        }
    }
    return ST_OK;
}

static int before_initialization(Instance *S, unsigned int vr) {
    if (S->d.mode == MODE_INSTANTIATED || S->d.mode == MODE_INITIALIZATION) return ST_OK;
    model_log(S, ST_ERROR, "%s can be set only before initialization ends.", VAR_NAME[vr]);
    return ST_ERROR;
}

int model_set(Instance *S, unsigned int vr, double value) {
    if (vr >= VR_U0 && vr < VR_Y0) {
        int i = I_INPUT[vr - VR_U0];
        int status = check_parameter(S, i, VAR_NAME[vr], value);
        if (status != ST_OK) return status;
        if (S->d.p[i] != value) S->d.valid = 0;
        S->d.p[i] = value;
        return ST_OK;
    }
    if (vr >= VR_X0 && vr < VR_X0 + NX) {
        if (before_initialization(S, vr) != ST_OK) return ST_ERROR;
        if (!isfinite(value)) {
            model_log(S, ST_ERROR, "%s must be a finite number, got %g.", VAR_NAME[vr], value);
            return ST_ERROR;
        }
        S->d.x[vr - VR_X0] = value;
        S->d.valid = 0;
        return ST_OK;
    }
    if (vr >= VR_P0 && vr < VR_C0) {
        int i = P_INDEX[vr - VR_P0];
        if (before_initialization(S, vr) != ST_OK || check_parameter(S, i, VAR_NAME[vr], value) != ST_OK)
            return ST_ERROR;
        S->d.p[i] = value;
        S->d.valid = 0;
        return ST_OK;
    }
    if (vr < VR_END)
        model_log(S, ST_ERROR, "%s is computed by the FMU and cannot be set.", VAR_NAME[vr]);
    else
        model_log(S, ST_ERROR, "No variable has value reference %u.", vr);
    return ST_ERROR;
}

int model_get(Instance *S, unsigned int vr, double *value) {
    if (vr == VR_TIME) { *value = S->d.time; return ST_OK; }
    if (vr >= VR_U0 && vr < VR_Y0) { *value = S->d.p[I_INPUT[vr - VR_U0]]; return ST_OK; }
    if (vr >= VR_X0 && vr < VR_X0 + NX) { *value = S->d.x[vr - VR_X0]; return ST_OK; }
    if (vr >= VR_P0 && vr < VR_C0) {
        int i = P_INDEX[vr - VR_P0];
        *value = S->d.p[i];
        return ST_OK;
    }
    if (vr >= VR_END) {
        model_log(S, ST_ERROR, "No variable has value reference %u.", vr);
        return ST_ERROR;
    }
    int status = model_update(S);
    if (status != ST_OK) return status;
    if (vr < VR_X0) *value = S->d.y[vr - VR_Y0];
    else if (vr < VR_Z0) *value = S->d.dx[vr - VR_DX0];
    else if (vr < VR_P0) *value = S->d.z[vr - VR_Z0];
    else if (vr < VR_M0) *value = S->d.c[vr - VR_C0];
    else if (vr < VR_I0) *value = S->d.p[I_MODE[vr - VR_M0]];
    else {
        double ind[ALLOC(NI)];
        if (model_indicators_at(S, S->d.x, S->d.z, ind) != ST_OK) return no_operating_point(S);
        *value = ind[vr - VR_I0];
    }
    return ST_OK;
}

/* -- what both FMI layers share -------------------------------------------- */

int model_allowed(Instance *S, const char *fn, unsigned mask) {
    if (mask & MODE_BIT(S->d.mode)) return 1;
    static const char *const names[] = {"Instantiated", "Initialization Mode", "Event Mode",
                                        "Continuous-Time Mode", "Step Mode", "Terminated"};
    model_log(S, ST_ERROR, "%s must not be called in %s.", fn, names[S->d.mode]);
    return 0;
}

int model_unsupported(void *instance, const char *what) {
    if (instance) model_log((Instance *)instance, ST_ERROR, "This FMU has no %s.", what);
    return ST_ERROR;
}

int model_do_step(Instance *S, const char *fn, double t, double h) {
    if (!model_allowed(S, fn, MODE_BIT(MODE_STEP))) return ST_ERROR;
    if (!(h > 0)) {
        model_log(S, ST_ERROR, "%s: the communication step must be greater than 0, got %g s.", fn, h);
        return ST_ERROR;
    }
    if (fabs(t - S->d.time) > 1e-9 * fmax(1.0, fabs(S->d.time))) {
        model_log(S, ST_ERROR, "%s: the communication point %.12g s is not the FMU's time, %.12g s.", fn, t,
                  S->d.time);
        return ST_ERROR;
    }
    S->d.time = t;
    return solver_advance(S, t + h);
}

int model_completed_step(Instance *S) {
    int status = model_update(S);
    model_accept(S);  /* the integrator keeps this point: the next Newton starts from its z */
    return status;
}

static int state_count(Instance *S, size_t nx) {
    if (nx == NX) return ST_OK;
    model_log(S, ST_ERROR, "This FMU has %d continuous states, not %zu.", NX, nx);
    return ST_ERROR;
}

int model_derivatives(Instance *S, double *dx, size_t nx) {
    int status = state_count(S, nx) != ST_OK ? ST_ERROR : model_update(S);
    if (status == ST_OK) memcpy(dx, S->d.dx, sizeof S->d.dx);
    return status;
}

int model_states(Instance *S, double *x, size_t nx) {
    if (state_count(S, nx) != ST_OK) return ST_ERROR;
    memcpy(x, S->d.x, sizeof S->d.x);
    return ST_OK;
}

int model_nominals(Instance *S, double *nominals, size_t nx) {
    if (state_count(S, nx) != ST_OK) return ST_ERROR;
    memcpy(nominals, X_NOMINAL, sizeof X_NOMINAL);
    return ST_OK;
}

int model_put_states(Instance *S, const double *x, size_t nx) {
    if (state_count(S, nx) != ST_OK) return ST_ERROR;
    model_set_states(S, x);
    return ST_OK;
}

/* -- instances -------------------------------------------------------------- */

void model_reset(Instance *S) {
    memset(&S->d, 0, sizeof S->d);
    memcpy(S->d.x, X_START, sizeof S->d.x);
    memcpy(S->d.p, P_START, sizeof S->d.p);
    S->d.rtol = DEFAULT_RTOL;
    S->d.mode = MODE_INSTANTIATED;
}

Instance *model_new(const char *name, int co_simulation, int logging_on, LogFn log) {
    Instance *S = calloc(1, sizeof(Instance));
    if (!S) return NULL;
    S->name = malloc(strlen(name) + 1);
    if (!S->name) { free(S); return NULL; }
    strcpy(S->name, name);
    S->co_simulation = co_simulation;
    S->logging_on = logging_on;
    S->log = log;
    model_reset(S);
    return S;
}

void model_free(Instance *S) {
    if (!S) return;
    free(S->name);
    free(S);
}
