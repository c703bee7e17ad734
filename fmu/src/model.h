/* The generic model core of every EveryCalc FMU, written once for FMI 2 and 3.
 *
 * A mechanism is the flat DAE  der(x) = f(x, z, p),  0 = g(x, z, p)  of
 * everycalc/dae.py.  The per-model parts are generated at export: config.h
 * (sizes, value references, start values, parameter checks) and
 * model_functions.c (CasADi's C code for g and dg/dz, f, and the outputs).
 * Everything here works on those through the names below, for any model.
 *
 * The algebraic loop (bus voltage through the battery resistance, a current
 * limit, a slipping clamp) is solved here at every evaluation, by Newton's
 * method from the last accepted solution, so an importer that knows nothing of
 * algebraic variables still gets the right answer.
 */
#ifndef EVERYCALC_MODEL_H
#define EVERYCALC_MODEL_H

#include <stddef.h>
#include "config.h"

/* Arrays of zero length are not C: a model without algebraic unknowns or
 * calculated parameters still gets one slot. */
#define ALLOC(n) ((n) > 0 ? (n) : 1)

/* FMI 2 and FMI 3 number their statuses alike: OK, Warning, Discard, Error, Fatal. */
enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 };

/* Where an instance is in the FMI state machine (both versions' names). */
typedef enum {
    MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_EVENT, MODE_CONTINUOUS_TIME,
    MODE_STEP, MODE_TERMINATED
} Mode;

/* Everything a saved FMU state holds: plain data, copied and serialized whole,
 * so restoring it and stepping again repeats the continuation bit for bit. */
typedef struct {
    double time;
    double x[NX];
    double p[NP];            /* every parameter of the flat DAE, the inputs included */
    double z[ALLOC(NZ)];     /* the algebraic unknowns at (x, p), when valid */
    double anchor[ALLOC(NZ)];/* z at the last accepted point: where Newton starts */
    double dx[NX];           /* der(x) at (x, z, p), when valid */
    double y[NY];            /* outputs, when valid */
    double c[ALLOC(NC)];     /* calculated parameters, when valid */
    HyMode hy[ALLOC(N_AUTOMATA)]; /* each automaton's mode and when it entered it (automata.h) */
    double h;                /* the Co-Simulation solver's next step (0: not yet chosen) */
    double rtol;             /* the solver's relative tolerance */
    int valid;               /* z, dx, y, c belong to the current x, p */
    int initialized;         /* exitInitializationMode has run */
    Mode mode;
} ModelData;

typedef struct Instance Instance;

/* The version-specific layer supplies how to log (FMI 2's variadic logger,
 * FMI 3's plain one). */
typedef void (*LogFn)(Instance *S, int status, const char *category, const char *message);

struct Instance {
    ModelData d;
    int co_simulation;       /* 1: Co-Simulation, 0: Model Exchange */
    int logging_on;
    char *name;
    LogFn log;
    const void *callbacks;   /* FMI 2: the fmi2CallbackFunctions */
    void *environment;       /* FMI 3: the instance environment */
    void (*log_message)(void); /* FMI 3: the fmi3LogMessageCallback */
};

Instance *model_new(const char *name, int co_simulation, int logging_on, LogFn log);
void model_free(Instance *S);
void model_reset(Instance *S);
void model_log(Instance *S, int status, const char *format, ...);

/* Values by reference; these check the value, the mode, and that the reference exists. */
int model_set(Instance *S, unsigned int vr, double value);
int model_get(Instance *S, unsigned int vr, double *value);

/* Initialization: z by continuation from zero battery resistance, as the Python
 * side finds the operating point, so both land on the same root. */
int model_initialize(Instance *S);
/* z, der(x), outputs and calculated parameters at the current x, p. */
int model_update(Instance *S);
/* The current point is accepted (an integrator step completed): Newton starts here next. */
void model_accept(Instance *S);
/* der(x) at a trial state x, z solved from the anchor; z receives the solution. */
int model_rhs(Instance *S, const double *x, double *z, double *dx);
void model_set_states(Instance *S, const double *x);

/* The automata (automata.h, the compiled loop's rule too).  The indicators at the current
 * point, the watched ones (a guard of a current mode whose dwell is over) as they are and the
 * others -1, so an importer's root finder sees no crossing of a guard that cannot fire. */
int model_indicators(Instance *S, double *ind, size_t ni);
/* The transitions that may fire at the current point, fired, z solved again after each:
 * *switched how many (0: none); an error past HY_CHAIN at one instant. */
int model_events(Instance *S, int *switched);
/* Every indicator at a trial point (x, z solved there), watched or not (Co-Simulation's steps). */
int model_indicators_at(Instance *S, const double *x, const double *z, double *ind);
/* Every indicator's rate along the DAE at (x, z) where the states move at xdot (the steps' ends'
 * stages): model_hidden's tangents. */
int model_indicator_rates_at(Instance *S, const double *x, const double *z, const double *xdot, double *rate);
/* automata.h's hy_active, hy_crossed, hy_locate and hy_hidden on this model's table (model.c holds it). */
void model_active(Instance *S, double t, int *active);
int model_crossed(const int *active, const double *ind);
int model_locate(const int *active, const double *ind0, double *ind1, double h, HyProbe probe, void *ctx,
                 double *h_event);
int model_hidden(const int *active, const double *ind0, double *ind1, const double *rate0, const double *rate1,
                 double h, HyProbe probe, void *ctx, double *h_pos, int *probed);
/* When the next dwell ends (INFINITY: none), a time event. */
double model_next_event(Instance *S);
extern const HyTable *const MODEL_AUTOMATA;   /* the table in config.h (model.c) */

/* What both FMI layers do alike.  Modes a call is allowed in, as a mask of
 * MODE_BIT(mode); a call in another mode is logged and refused. */
#define MODE_BIT(mode) (1u << (mode))
#define BEFORE_INIT (MODE_BIT(MODE_INSTANTIATED) | MODE_BIT(MODE_INITIALIZATION))
#define RUNNING (MODE_BIT(MODE_INITIALIZATION) | MODE_BIT(MODE_EVENT) | MODE_BIT(MODE_CONTINUOUS_TIME) | \
                 MODE_BIT(MODE_STEP))
int model_allowed(Instance *S, const char *fn, unsigned mask);
/* "This FMU has no <what>.", logged; the status is an error. */
int model_unsupported(void *instance, const char *what);
/* A Co-Simulation step from t (which must be the instance's time) by h > 0. */
int model_do_step(Instance *S, const char *fn, double t, double h);
/* Model Exchange: the integrator accepted this point. */
int model_completed_step(Instance *S);
/* Model Exchange vectors, with the size the importer gives checked. */
int model_derivatives(Instance *S, double *dx, size_t nx);
int model_states(Instance *S, double *x, size_t nx);
int model_nominals(Instance *S, double *nominals, size_t nx);
int model_put_states(Instance *S, const double *x, size_t nx);

/* FMU states, for both versions: a copy of ModelData; serialized with a header
 * that names the model, so a state from another FMU is refused. */
int model_get_state(Instance *S, void **state);
int model_set_state(Instance *S, const void *state);
void model_free_state(void **state);
size_t model_serialized_size(void);
int model_serialize(Instance *S, const void *state, unsigned char *bytes, size_t size);
int model_deserialize(Instance *S, const unsigned char *bytes, size_t size, void **state);

extern const double X_NOMINAL[NX];

#endif
