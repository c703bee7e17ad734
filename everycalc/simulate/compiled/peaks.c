/* The search for a run's peaks between its samples (extremes/search.py's search, in C), for
 * the compiled loop (loop.py ec_extremes, sweep.c): a model's unit includes this file beside
 * loop.c.  Point solves through the model's slopes function (loop.h EcModel). */
#include "loop_work.h"

#include <math.h>

/* slopes(v, z guess, p) -> (the figures |motor current|, |supply current|, -bus at rest but
 * for the speed v, their slopes in v, z after Newton steps, the last step relative to z):
 * Integrators.figure_slopes, its steps calls of the run's newton_step (loop.py _slopes).  See
 * extremes/search.py for the method and its constants (EcSettings carries them); this is the
 * same, point for point, so the compiled run and IDAS's agree. */

typedef struct { double y, dy; casadi_real *z; } Point;

/* The figure `figure` and its slope at v, z solved from the guess (into out->z): 0 if Newton settled. */
static int point(Ctx *c, int figure, double v, const casadi_real *guess, Point *out) {
    const EcModel *m = c->m;
    casadi_real y[EC_FIGURES], dy[EC_FIGURES], step, zin[m->nz + 1];
    copy(zin, guess, m->nz);
    for (int k = 0; k <= m->settings.retries; ++k) {
        c->arg[0] = &v; c->arg[1] = zin; c->arg[2] = c->p;
        c->res[0] = y; c->res[1] = dy; c->res[2] = out->z; c->res[3] = &step;
        if (m->slopes(c->arg, c->res, c->iw, c->w, 0)) return 1;
        if (step < m->settings.converged) {
            out->y = y[figure]; out->dy = dy[figure];
            return !(isfinite(out->y) && isfinite(out->dy));
        }
        copy(zin, out->z, m->nz);
    }
    return 1;
}

static int same_root(const EcModel *m, const casadi_real *z1, const casadi_real *z2) {
    for (int i = 0; i < m->nz; ++i)
        if (!(fabs(z1[i] - z2[i]) / (1 + fabs(z1[i])) < m->settings.same_root)) return 0;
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

/* The largest value of figure `figure` over [a, b] (ya, yb its sampled values, za, zb z there);
 * 0 on success, 1 where Newton's steps do not settle even at the middle or part onto two roots. */
static int search_one(Ctx *c, int figure, double a, double b, double ya, double yb, const casadi_real *za0,
                      const casadi_real *zb0, double v_end, double *top) {
    const EcModel *m = c->m;
    const EcSettings *s = &m->settings;
    const size_t nz = (size_t)m->nz, nz1 = nz + 1;
    casadi_real zs[8 * nz1];  /* the six points' z, and the bracket's ends' */
    Point pa = {0, 0, zs}, pb = {0, 0, zs + nz1}, p1a = {0, 0, zs + 2 * nz1}, p1b = {0, 0, zs + 3 * nz1},
          p2a = {0, 0, zs + 4 * nz1}, p2b = {0, 0, zs + 5 * nz1};
    casadi_real *za = zs + 6 * nz1, *zb = zs + 7 * nz1;
    *top = -INFINITY;
    if (point(c, figure, a, za0, &pa) || point(c, figure, b, zb0, &pb)) return 1;
    double da = pa.dy, db = pb.dy, curvature = NAN, last = NAN;
    int guarded = 1;
    if (!(da > 0 && db < 0)) return 0;  /* its largest value is at an end: a sample */
    copy(za, za0, nz);
    copy(zb, zb0, nz);
    for (int it = 0; it < s->search; ++it) {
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
        int bad = point(c, figure, c1, za, &p1a) | point(c, figure, c1, zb, &p1b) | point(c, figure, c2, za, &p2a)
                  | point(c, figure, c2, zb, &p2b);
        if (bad) {  /* Newton's steps did not settle at a point well away from the middle: halve instead */
            c1 = c2 = 0.5 * (a + b); last = NAN; guarded = 1;
            if (point(c, figure, c1, za, &p1a) || point(c, figure, c1, zb, &p1b)) return 1;
            p2a.y = p1a.y; p2a.dy = p1a.dy; copy(p2a.z, p1a.z, nz);
            p2b.y = p1b.y; p2b.dy = p1b.dy; copy(p2b.z, p1b.z, nz);
        }
        if (!same_root(m, p1a.z, p1b.z) || !same_root(m, p2a.z, p2b.z)) return 1;
        double y1 = p1a.y, y2 = p2a.y, d1 = p1a.dy, d2 = p2a.dy, bend = NAN;
        *top = EC_MAX(*top, EC_MAX(y1, y2));
        if (d1 <= 0) {
            if (c2 > c1) bend = (d2 - d1) / (c2 - c1);
            b = c1; yb = y1; db = d1; copy(zb, p1a.z, nz);
        } else if (d2 <= 0) {
            double left = c1 > a ? (d1 - da) / (c1 - a) : NAN, right = b > c2 ? (db - d2) / (b - c2) : NAN;
            bend = left != left ? right : right != right ? left : (fabs(left) >= fabs(right) ? left : right);
            a = c1; ya = y1; da = d1; copy(za, p1a.z, nz);
            b = c2; yb = y2; db = d2; copy(zb, p2a.z, nz);
        } else {
            if (c2 > c1) bend = (d2 - d1) / (c2 - c1);
            a = c2; ya = y2; da = d2; copy(za, p2a.z, nz);
        }
        if (bend == bend) curvature = fabs(bend);
        double width = b - a;
        guarded = width > 0.5 * w;
        if (!(EC_MAX(fabs(da), fabs(db)) * width > s->hidden * (1 + fabs(*top)) && width > 1e-15 * v_end)) break;
    }
    return 0;
}

/* The run's largest |motor current|, |supply current| and -bus (best, n_best = EC_FIGURES
 * of them), from its n samples (speeds v; outputs y, ny a sample, as ec_solve keeps them;
 * z, nz a sample) and the searches between them: peaks.extremes_in_speed, in C.  Around
 * each sampled peak above its higher neighbour by more than rounding that might pass the
 * figure's largest sample (three a figure, the highest), the first interval where a figure
 * rises from rest (rates: d/dt of the three at rest) by enough to move it over the run's
 * duration, and the last interval.  Returns 0, or 1 as search_one (or for a wrong n_best). */
int ec_extremes(const EcModel *m, const double *p, int n, const double *v, const double *y, const double *z,
                const double *rates, double duration, double *best, int n_best) {
    if (n_best != EC_FIGURES || n < 1) return 1;
    for (int r = 0; r < EC_FIGURES; ++r)
        if (!(m->figure_row[r] >= 0 && m->figure_row[r] < m->ny)) return 1;
    EC_WORK(c, m, p);
    const int NY = m->ny;
    const size_t NZ = (size_t)m->nz;
    for (int r = 0; r < EC_FIGURES; ++r) {
        const int col = m->figure_row[r], lowest = r == EC_BUS_FIGURE;
        double sign = lowest ? -1.0 : 1.0, top = -INFINITY;
#define EC_VAL(i) (lowest ? -y[(size_t)(i) * NY + col] : fabs(y[(size_t)(i) * NY + col]))
        best[r] = -INFINITY;
        for (int i = 0; i < n; ++i) best[r] = EC_MAX(best[r], EC_VAL(i));
        int pick[3] = {-1, -1, -1};
        for (int i = 1; i + 1 < n; ++i) {
            double lo = EC_VAL(i - 1), mid = EC_VAL(i), hi = EC_VAL(i + 1), noise = 1e-14 * (1 + fabs(mid));
            if (!(mid - lo > noise && mid - hi > noise && 3 * mid - 2 * EC_MIN(lo, hi) >= best[r])) continue;
            for (int k = 0; k < 3; ++k) {  /* keep the three highest, highest first */
                if (pick[k] < 0 || mid > EC_VAL(pick[k])) {
                    for (int q = 2; q > k; --q) pick[q] = pick[q - 1];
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
        double y0 = sign * y[col], rate = rates[r], raw = y[col];
        int rises = lowest ? rate < 0 : (raw * rate > 0 || (raw == 0 && rate != 0));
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
