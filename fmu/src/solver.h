/* The embedded Co-Simulation solver: Dormand-Prince 5(4) with error control
 * on the states, the algebraic loop solved by Newton at every stage. */
#ifndef EVERYCALC_SOLVER_H
#define EVERYCALC_SOLVER_H

#include "model.h"

/* Advance S from its time to t_end with the inputs held (zero-order hold). */
int solver_advance(Instance *S, double t_end);

#endif
