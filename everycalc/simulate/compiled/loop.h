/* The compiled single solve's interface (loop.c), and what loop.c needs of CasADi's
 * generated code: its number types and its functions' calling convention.  loop.py
 * generates the model's translation unit (CasADi's code of the stage functions and an
 * EcModel describing them, with the run's settings from the Python constants), which
 * includes loop.c after them and specialises its loop to them (EC_SPECIALISED); loop.c
 * (with fmu/src/dopri5.h) compiles on its own. */
#ifndef EVERYCALC_LOOP_H
#define EVERYCALC_LOOP_H

/* As CasADi's generated code defines them (macros, so both may be seen in one unit). */
#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int long long int
#endif

typedef int (*EcFunction)(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem);
typedef int (*EcWork)(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);

/* The figures whose peaks are searched, in this order: |motor current|, |supply
 * current| and -bus voltage (its lowest); the last is the one taken negated. */
#define EC_FIGURES 3
#define EC_BUS_FIGURE (EC_FIGURES - 1)

/* The constants of the run and of the search, from loop.py's and extremes/search.py's. */
typedef struct {
    int rounds;               /* stage calls at most, until Newton's last step is under converged */
    double converged;         /* Newton's last step, relative to z, at which z is solved */
    double jump;              /* the most a stage's z may move from the stage before's, relative */
    double abstol_fraction;   /* of rtol, on the largest size each state has had */
    int search;               /* the peak search's steps at most */
    int retries;              /* its further rounds of Newton steps for a point */
    double same_root;         /* two Newton solutions closer than this (relative) are one root */
    double hidden;            /* what a bracket may still hide, relative to the figure */
} EcSettings;

/* One model's functions (loop.py _newton, _ode, _outputs, Integrators.figure_slopes, _stage),
 * with their work-size queries.  Newton's steps and the right-hand side are two functions, so
 * that a stage's rounds of Newton steps before the last do not evaluate dx/dt (the same numbers
 * as one function giving both: the same operations on the same values); `stage` is a stage's
 * usual course in one call, two rounds and dx/dt after the second, what depends on x and p
 * alone computed once for the three (the same numbers again); 0 where a model has none. */
typedef struct {
    int nx;                   /* states stepped: the model's, or with their sensitivities */
    int nz, ny;               /* algebraic unknowns; outputs (Evaluator.OUTPUTS) */
    int figure_row[EC_FIGURES]; /* each figure's row of the outputs */
    EcFunction newton;        /* (x, z guess, p) -> (z after Newton steps, the last step relative to z) */
    EcFunction ode;           /* (x, z, p) -> dx/dt */
    EcFunction outputs;       /* (x, z, p) -> the outputs */
    EcFunction slopes;        /* (v, z guess, p) -> (figures, their slopes in v, z, the last step) */
    EcWork newton_work, ode_work, outputs_work, slopes_work;
    EcSettings settings;
    EcFunction stage;         /* (x, z guess, p) -> (z1, its step, z2 from z1, its step, dx/dt at z2), or 0 */
    EcWork stage_work;
} EcModel;

/* What a sweep (sweep.c) needs beyond the run's EcModel, each (x, z, p) -> one output:
 * rest -> [the outputs; their rates d/dt; the free speed; the resolution of z (nz); the
 * acceleration's rounding] (start.Prober's figures at rest, n_rest = 2 ny + 2 + nz numbers);
 * slope -> da/dv, z following v through the loop (steady_state._accel_slope). */
typedef struct {
    int n_rest;
    EcFunction rest, slope;
    EcWork rest_work, slope_work;
} EcStart;

/* A sweep's constants, from the Python ones (compiled/sweep.py reads them where they live). */
typedef struct {
    int n_p;                    /* parameters a column */
    const double *x_rest;       /* the state at rest (nx) */
    const double *continuations; /* evaluate.continuation_starts' first row (n_p): multiples of p */
    const double *guess;        /* evaluate.starting_guess (nz x n_p, by rows): z starts at guess @ p */
    int start_rounds;           /* stage calls at most for z at rest, at half speed, at a loaded-speed guess */
    int i_pos, i_speed, i_target, i_emf, i_nominal, i_limit;  /* i_limit -1: no current limit */
    int target_is_position, in_distance;
    double target;
    double rtol, floor, first_step, t_max;  /* loop.py RTOL, FLOOR, FIRST_STEP, T_MAX */
    int max_steps;                          /* loop.py MAX_STEPS */
    double stiff, creep, sensitive, hair, blurred;  /* loop.py STIFF; transient.py CREEP, SENSITIVE, HAIR, BLURRED */
    int lanes;                  /* points run side by side (sweep.c), 1 to 4 */
} EcSweepSettings;

/* The figures a sweep's point returns (sweep.c ec_sweep). */
#define EC_SWEEP_FIGURES 6

/* Codes of ec_solve: EC_REACHED the target reached; the others why not. */
enum {
    EC_REACHED = 0, EC_MAX_STEPS = 1, EC_NO_START = 2, EC_STEP_VANISHED = 3, EC_PAST_T_MAX = 4,
    EC_SPEED_FELL = 5, EC_BUFFER_FULL = 6, EC_BAD_CALL = 7
};

/* See loop.c.  cap_t, cap_x, cap_z, cap_y: how many numbers ts, xs, zs, ys hold.  (A model's
 * unit also exports ec_solve_run and ec_solve_sens: the same with its EcModels built in.) */
int ec_solve(const EcModel *m, const double *p, const double *x0, const double *z0, const double *floor,
             int i_target, int i_speed, double target, double rtol, double h0, double t_max, int max_steps,
             double *ts, double *xs, double *zs, double *ys, long cap_t, long cap_x, long cap_z, long cap_y, int *n);
int ec_extremes(const EcModel *m, const double *p, int n, const double *v, const double *y, const double *z,
                const double *rates, double duration, double *best, int n_best);

int ec_sweep(const EcModel *m, const EcStart *st, const EcSweepSettings *s, const double *P, int n, double *out,
             long cap_out, int *vouched, long cap_vouched, double *ts, double *xs, double *zs, double *ys,
             long cap_t, long cap_x, long cap_z, long cap_y);
int ec_rates_repeated(const EcModel *m, const double *p, const double *x, const double *z0, int times);

#endif
