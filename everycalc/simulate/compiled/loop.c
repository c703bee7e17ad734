/* The compiled single solve's loop (simulate/compiled/loop.py): from rest to the target in
 * one call, with no Python in between.
 *
 * compiled/loop.py puts CasADi's generated code of the stage and slopes functions first and
 * defines NX, NZ, NY (states, algebraic unknowns, outputs), WORK_IW, WORK_W (their
 * work sizes), ROUNDS, CONVERGED, ABSTOL_FRACTION and JUMP.  stage(x, z guess, p) -> (dx/dt, z after Newton
 * steps on the algebraic loop from the guess, the last Newton step relative to z,
 * the outputs at that z).
 *
 * The states are stepped by Dormand-Prince 5(4) with error control (the same
 * method as the batch path's, batch/functions.py); z is solved at every stage from
 * the stage before's z until Newton's step is at rounding, so the DAE of index 1 is
 * followed as the ODE it is.  A stage whose Newton steps do not settle rejects the
 * step, which is retried a quarter as long.  The target is located by the secant
 * method on the length of the last step from the last accepted point. */

#include <math.h>
#include <string.h>

#define EC_MAX(a, b) ((a) > (b) ? (a) : (b))
#define EC_MIN(a, b) ((a) < (b) ? (a) : (b))

typedef struct {
    const casadi_real* p;
    casadi_int iw[WORK_IW + 1];
    casadi_real w[WORK_W + 1];
} Ctx;

static const double A21 = 1. / 5, A31 = 3. / 40, A32 = 9. / 40, A41 = 44. / 45, A42 = -56. / 15,
    A43 = 32. / 9, A51 = 19372. / 6561, A52 = -25360. / 2187, A53 = 64448. / 6561, A54 = -212. / 729,
    A61 = 9017. / 3168, A62 = -355. / 33, A63 = 46732. / 5247, A64 = 49. / 176, A65 = -5103. / 18656,
    B1 = 35. / 384, B3 = 500. / 1113, B4 = 125. / 192, B5 = -2187. / 6784, B6 = 11. / 84,
    E1 = 71. / 57600, E3 = -71. / 16695, E4 = 71. / 1920, E5 = -17253. / 339200, E6 = 22. / 525,
    E7 = -1. / 40;

/* -- the loop: compiled/loop.py puts it here twice, for the run (N = NE = NX) and for the run with
 * its sensitivities to the parameters (N = NE = NX (1 + n_p), the sensitivities' error
 * measured with the states', NAME(f) f##_sens).  -- loop begin -- */

/* dx/dt at x, z solved from its guess (updated in place), the outputs in y if given:
 * 0 if Newton's steps settled, no further than JUMP (relative) from the guess, and
 * every figure is finite.  A stage's z is the stage before's moved a little: a root
 * further away is another branch of the loop (past a fold, the full-duty state),
 * which the step must not cross into unnoticed; smaller steps then either keep to
 * the branch or vanish at the fold, and IDAS takes the run over. */
static int NAME(rates)(Ctx* c, const casadi_real* x, casadi_real* z, casadi_real* xdot, casadi_real* y) {
    casadi_real step, znew[NZ + 1], guess[NZ + 1];
    const casadi_real* arg[3] = {x, z, c->p};
    casadi_real* res[3] = {xdot, znew, &step};
    memcpy(guess, z, sizeof(casadi_real) * NZ);
    for (int k = 0; k < ROUNDS; ++k) {
        if (STAGE(arg, res, c->iw, c->w, 0)) return 1;
        memcpy(z, znew, sizeof(casadi_real) * NZ);
        if (step < CONVERGED) {
            for (int i = 0; i < NZ; ++i)
                if (!(fabs(z[i] - guess[i]) <= JUMP * (1 + fabs(guess[i])))) return 1;
            for (int i = 0; i < N; ++i)
                if (!isfinite(xdot[i])) return 1;
            if (y) {
                casadi_real* out[1] = {y};
                if (outputs(arg, out, c->iw, c->w, 0)) return 1;
                for (int i = 0; i < NY; ++i)
                    if (!isfinite(y[i])) return 1;
            }
            return 0;
        }
    }
    return 1;
}

/* One step of length h from x (rates k1): the 5th-order state xn, its error estimate,
 * the rates k7, z and the outputs y at xn; nonzero if a stage's Newton steps did not settle. */
static int NAME(dp_step)(Ctx* c, const casadi_real* x, const casadi_real* k1, casadi_real* z, double h,
                   casadi_real* xn, casadi_real* err, casadi_real* k7, casadi_real* y) {
    casadi_real k2[N], k3[N], k4[N], k5[N], k6[N], s[N];
    int i;
    for (i = 0; i < N; ++i) s[i] = x[i] + h * A21 * k1[i];
    if (NAME(rates)(c, s, z, k2, 0)) return 1;
    for (i = 0; i < N; ++i) s[i] = x[i] + h * (A31 * k1[i] + A32 * k2[i]);
    if (NAME(rates)(c, s, z, k3, 0)) return 1;
    for (i = 0; i < N; ++i) s[i] = x[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    if (NAME(rates)(c, s, z, k4, 0)) return 1;
    for (i = 0; i < N; ++i) s[i] = x[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    if (NAME(rates)(c, s, z, k5, 0)) return 1;
    for (i = 0; i < N; ++i)
        s[i] = x[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    if (NAME(rates)(c, s, z, k6, 0)) return 1;
    for (i = 0; i < N; ++i) xn[i] = x[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
    if (NAME(rates)(c, xn, z, k7, y)) return 1;
    for (i = 0; i < N; ++i)
        err[i] = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
    return 0;
}

static void NAME(keep)(int n, double t, const casadi_real* x, const casadi_real* z, const casadi_real* y,
                 double* ts, double* xs, double* zs, double* ys) {
    ts[n] = t;
    memcpy(xs + (size_t)n * N, x, sizeof(casadi_real) * N);
    if (NZ) memcpy(zs + (size_t)n * NZ, z, sizeof(casadi_real) * NZ);
    memcpy(ys + (size_t)n * NY, y, sizeof(casadi_real) * NY);
}

/* From (x0, z0) at t = 0 until the state i_target reaches target (from below):
 * samples at the start, after every accepted step, and at the target (ts, and
 * xs, zs, ys one sample after another, capacity max_steps + 2), their number in
 * *n.  Returns 0 when the target is reached; 1 when max_steps are spent; 2 when z
 * cannot be solved at the start; 3 when the step vanishes (h under 1e-14 of t: a
 * corner or a fold the method cannot cross); 4 past t_max (not reached in time); 5
 * when the speed (state i_speed) falls by more than 1e-9 of the most it has been
 * (a swing back, a stall: the caller needs a speed rising throughout).
 * The error of a step is measured against rtol times each state's size, plus an
 * absolute ABSTOL_FRACTION of that times the largest size it has had (floor[i] at
 * least): a speed creeping at 1e-9 of the free speed is followed to rtol of itself,
 * as the time windows rescale theirs (windows.py). */
int NAME(ec_solve)(const double* p, const double* x0, const double* z0, const double* floor, int i_target, int i_speed,
             double target, double rtol, double h0, double t_max, int max_steps,
             double* ts, double* xs, double* zs, double* ys, int* n) {
    Ctx c;
    casadi_real x[N], z[NZ + 1], k1[N], xn[N], err[N], k7[N], z_acc[NZ + 1], y[NY], top[N];
    double t = 0, h = h0;
    c.p = p;
    memcpy(x, x0, sizeof(casadi_real) * N);
    for (int i = 0; i < NE; ++i) top[i] = EC_MAX(fabs(x0[i]), floor[i]);
    memcpy(z, z0, sizeof(casadi_real) * NZ);
    *n = 0;
    if (NAME(rates)(&c, x, z, k1, y)) return 2;
    NAME(keep)((*n)++, t, x, z, y, ts, xs, zs, ys);
    for (int steps = 0; steps < max_steps; ++steps) {
        if (!(h > 1e-14 * EC_MAX(t, h0))) return 3;
        memcpy(z_acc, z, sizeof(casadi_real) * NZ);
        if (NAME(dp_step)(&c, x, k1, z, h, xn, err, k7, y)) {
            memcpy(z, z_acc, sizeof(casadi_real) * NZ);
            h *= 0.25;
            continue;
        }
        double e = 0;
        for (int i = 0; i < NE; ++i)
            e = EC_MAX(e, fabs(err[i]) / (rtol * (ABSTOL_FRACTION * EC_MAX(top[i], fabs(xn[i]))
                                                  + EC_MAX(fabs(x[i]), fabs(xn[i])))));
        if (!(e <= 1)) {
            memcpy(z, z_acc, sizeof(casadi_real) * NZ);
            h *= EC_MAX(0.2, 0.9 * pow(e, -0.2));
            continue;
        }
        if (xn[i_target] >= target) {
            /* The step from x whose end is on the target: secant iterations on its length. */
            double lo = 0, s_lo = x[i_target] - target, hi = h, s_hi = xn[i_target] - target, hx = h;
            for (int it = 0; it < 40 && !(fabs(s_hi) <= 1e-15 * fabs(target)); ++it) {
                hx = hi - s_hi * (hi - lo) / (s_hi - s_lo);
                if (!(hx > 0 && hx <= h)) hx = 0.5 * (lo + hi);
                memcpy(z, z_acc, sizeof(casadi_real) * NZ);
                if (NAME(dp_step)(&c, x, k1, z, hx, xn, err, k7, y)) return 3;
                lo = hi; s_lo = s_hi; hi = hx; s_hi = xn[i_target] - target;
            }
            if (!(fabs(s_hi) <= 1e-13 * fabs(target))) return 3;
            NAME(keep)((*n)++, t + hx, xn, z, y, ts, xs, zs, ys);
            return 0;
        }
        t += h;
        memcpy(x, xn, sizeof(casadi_real) * N);
        memcpy(k1, k7, sizeof(casadi_real) * N);
        if (x[i_speed] < top[i_speed] * (1 - 1e-9)) return 5;
        for (int i = 0; i < NE; ++i) top[i] = EC_MAX(top[i], fabs(x[i]));
        NAME(keep)((*n)++, t, x, z, y, ts, xs, zs, ys);
        if (t > t_max) return 4;
        h *= EC_MIN(5.0, 0.9 * pow(EC_MAX(e, 1e-10), -0.2));
    }
    return 1;
}

/* -- loop end -- */

/* -- Peaks between samples: extremes/search.py's search, in C ----------------------------------
 * slopes(v, z guess, p) -> (the figures |motor current|, |supply current|, -bus at rest but
 * for the speed v, their slopes in v, z after Newton steps, the last step relative to z):
 * Integrators.figure_slopes, generated beside the stage function.  See extremes/search.py for
 * the method; this is the same, point for point, so the compiled run and IDAS's agree. */

#define SEARCH 100
#define RETRIES 4
#define SAME_ROOT 1e-9
#define HIDDEN 1e-12

typedef struct { double y, dy; casadi_real z[NZ + 1]; } Point;

/* The figure `row` and its slope at v, z solved from the guess: 0 if Newton settled. */
static int point(Ctx* c, int row, double v, const casadi_real* guess, Point* out) {
    casadi_real y[3], dy[3], step, zin[NZ + 1];
    const casadi_real* arg[3] = {&v, zin, c->p};
    casadi_real* res[4] = {y, dy, out->z, &step};
    memcpy(zin, guess, sizeof(casadi_real) * NZ);
    for (int k = 0; k <= RETRIES; ++k) {
        if (slopes(arg, res, c->iw, c->w, 0)) return 1;
        if (step < CONVERGED) {
            out->y = y[row]; out->dy = dy[row];
            return !(isfinite(out->y) && isfinite(out->dy));
        }
        memcpy(zin, out->z, sizeof(casadi_real) * NZ);
    }
    return 1;
}

static int same_root(const casadi_real* z1, const casadi_real* z2) {
    for (int i = 0; i < NZ; ++i)
        if (!(fabs(z1[i] - z2[i]) / (1 + fabs(z1[i])) < SAME_ROOT)) return 0;
    return 1;
}

static double cubic_peak(double da, double db, double mean, double secant) {
    double cc = 6 * (mean - 0.5 * (da + db)), B = db - da + cc, disc = B * B + 4 * cc * da;
    if (cc == 0 || disc < 0) return secant;
    double q = 0.5 * (B + copysign(sqrt(disc), B)), t1 = q / cc, t2 = q != 0 ? -da / q : NAN;
    if (t1 >= 0 && t1 <= 1) return t1;
    if (t2 >= 0 && t2 <= 1) return t2;
    return secant;
}

/* The largest value of figure `row` over [a, b] (ya, yb its sampled values, za, zb z there);
 * 0 on success, 1 where Newton's steps do not settle even at the middle or part onto two roots. */
static int search_one(Ctx* c, int row, double a, double b, double ya, double yb, const casadi_real* za0,
                      const casadi_real* zb0, double v_end, double* top) {
    Point pa, pb, p1a, p1b, p2a, p2b;
    casadi_real za[NZ + 1], zb[NZ + 1];
    *top = -INFINITY;
    if (point(c, row, a, za0, &pa) || point(c, row, b, zb0, &pb)) return 1;
    double da = pa.dy, db = pb.dy, curvature = NAN, last = NAN;
    int guarded = 1;
    if (!(da > 0 && db < 0)) return 0;  /* its largest value is at an end: a sample */
    memcpy(za, za0, sizeof(casadi_real) * NZ);
    memcpy(zb, zb0, sizeof(casadi_real) * NZ);
    for (int it = 0; it < SEARCH; ++it) {
        double w = b - a, jump = da - db, secant = da / jump, meet, eps, c1, c2;
        if (curvature * w >= 0.5 * jump) {
            double t = cubic_peak(da, db, (yb - ya) / w, secant);
            meet = a + t * w; eps = 2 * w * fabs(t - secant);
        } else {
            meet = EC_MIN(EC_MAX((yb - ya + da * a - db * b) / jump, a), b);
            eps = curvature == curvature ? 2 * curvature * w * w / jump : 2 * fabs(meet - last);
        }
        eps = (guarded || !(eps <= 0.25 * w)) ? 0.25 * w : eps;
        eps = EC_MAX(eps, 1e-16 * v_end);
        last = meet;
        c1 = EC_MAX(meet - eps, 0.5 * (a + meet)); c2 = EC_MIN(meet + eps, 0.5 * (meet + b));
        int bad = point(c, row, c1, za, &p1a) | point(c, row, c1, zb, &p1b) | point(c, row, c2, za, &p2a)
                  | point(c, row, c2, zb, &p2b);
        if (bad) {  /* Newton's steps did not settle at a point well away from the middle: halve instead */
            c1 = c2 = 0.5 * (a + b); last = NAN; guarded = 1;
            if (point(c, row, c1, za, &p1a) || point(c, row, c1, zb, &p1b)) return 1;
            p2a = p1a; p2b = p1b;
        }
        if (!same_root(p1a.z, p1b.z) || !same_root(p2a.z, p2b.z)) return 1;
        double y1 = p1a.y, y2 = p2a.y, d1 = p1a.dy, d2 = p2a.dy, bend = NAN;
        *top = EC_MAX(*top, EC_MAX(y1, y2));
        if (d1 <= 0) {
            if (c2 > c1) bend = (d2 - d1) / (c2 - c1);
            b = c1; yb = y1; db = d1; memcpy(zb, p1a.z, sizeof(casadi_real) * NZ);
        } else if (d2 <= 0) {
            double left = c1 > a ? (d1 - da) / (c1 - a) : NAN, right = b > c2 ? (db - d2) / (b - c2) : NAN;
            bend = left != left ? right : right != right ? left : (fabs(left) >= fabs(right) ? left : right);
            a = c1; ya = y1; da = d1; memcpy(za, p1a.z, sizeof(casadi_real) * NZ);
            b = c2; yb = y2; db = d2; memcpy(zb, p2a.z, sizeof(casadi_real) * NZ);
        } else {
            if (c2 > c1) bend = (d2 - d1) / (c2 - c1);
            a = c2; ya = y2; da = d2; memcpy(za, p2a.z, sizeof(casadi_real) * NZ);
        }
        if (bend == bend) curvature = fabs(bend);
        double width = b - a;
        guarded = width > 0.5 * w;
        if (!(EC_MAX(fabs(da), fabs(db)) * width > HIDDEN * (1 + fabs(*top)) && width > 1e-15 * v_end)) break;
    }
    return 0;
}

/* The run's largest |motor current|, |supply current| and -bus (best[3]), from its n
 * samples (speeds v; outputs y, NY a sample, as ec_solve keeps them; z, NZ a sample)
 * and the searches between them: peaks.extremes_in_speed, in C.  Around each sampled
 * peak above its higher neighbour by more than rounding that might pass the row's
 * largest sample (three a row, the highest), the first interval where a figure
 * rises from rest (rates: d/dt of the three at rest) by enough to move it over the
 * run's duration, and the last interval.  Returns 0, or 1 as search_one. */
int ec_extremes(const double* p, int n, const double* v, const double* y, const double* z, const double* rates,
                double duration, double* best) {
    Ctx c;
    c.p = p;
    static const int col[3] = {2, 3, 4};
    for (int r = 0; r < 3; ++r) {
        double sign = r == 2 ? -1.0 : 1.0, top = -INFINITY;
#define EC_VAL(i) (r == 2 ? -y[(size_t)(i) * NY + col[r]] : fabs(y[(size_t)(i) * NY + col[r]]))
        best[r] = -INFINITY;
        for (int i = 0; i < n; ++i) best[r] = EC_MAX(best[r], EC_VAL(i));
        int pick[3] = {-1, -1, -1};
        for (int i = 1; i + 1 < n; ++i) {
            double lo = EC_VAL(i - 1), mid = EC_VAL(i), hi = EC_VAL(i + 1), noise = 1e-14 * (1 + fabs(mid));
            if (!(mid - lo > noise && mid - hi > noise && 3 * mid - 2 * EC_MIN(lo, hi) >= best[r])) continue;
            for (int k = 0; k < 3; ++k) {  /* keep the three highest, highest first */
                if (pick[k] < 0 || mid > EC_VAL(pick[k])) {
                    for (int m = 2; m > k; --m) pick[m] = pick[m - 1];
                    pick[k] = i;
                    break;
                }
            }
        }
        for (int k = 0; k < 3 && pick[k] >= 0; ++k) {
            int i = pick[k];
            if (search_one(&c, r, v[i - 1], v[i + 1], EC_VAL(i - 1), EC_VAL(i + 1), z + (size_t)(i - 1) * NZ,
                           z + (size_t)(i + 1) * NZ, v[n - 1], &top))
                return 1;
            best[r] = EC_MAX(best[r], top);
        }
        double y0 = sign * y[col[r]], rate = rates[r], raw = y[col[r]];
        int rises = r == 2 ? rate < 0 : (raw * rate > 0 || (raw == 0 && rate != 0));
        if (n > 1 && rises && fabs(rate) * duration > 1e-12 * (1 + fabs(y0))) {
            if (search_one(&c, r, v[0], v[1], EC_VAL(0), EC_VAL(1), z, z + NZ, v[n - 1], &top)) return 1;
            best[r] = EC_MAX(best[r], top);
        }
        if (n > 2) {  /* the last interval, where the figure may rise and fall back before the target */
            if (search_one(&c, r, v[n - 2], v[n - 1], EC_VAL(n - 2), EC_VAL(n - 1), z + (size_t)(n - 2) * NZ,
                           z + (size_t)(n - 1) * NZ, v[n - 1], &top))
                return 1;
            best[r] = EC_MAX(best[r], top);
        }
#undef EC_VAL
    }
    return 0;
}
