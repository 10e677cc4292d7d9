/*
 * ccdyn_esdirk.c: the ESDIRK integrators of ccdyn_esdirk.h and the block Newton solve they
 * share with the CVODE loop. Hand-written (not generated).
 *
 * The methods (Kennedy and Carpenter, "Additive Runge-Kutta schemes for convection-diffusion-
 * reaction equations", Appl. Numer. Math. 44 (2003), the implicit tableaux of ARK3(2)4L[2]SA
 * and ARK4(3)6L[2]SA): stage 1 is y_n, stages 2 to s solve
 *     z_i = y_n + h sum_{j<i} a_ij k_j + h gamma f(t_n + c_i h, z_i),   k_i = f(z_i),
 * y_{n+1} = z_s (stiffly accurate: b = the last row of a), and the embedded solution's
 * difference e = h sum_i (b_i - bh_i) k_i estimates the local error. Both are L-stable, so the
 * fast decays of short arcs are damped at steps far longer than their time constants.
 * ESDIRK3(2)4L[2]SA (s = 4, the default) is third order with a small error in the phase of an
 * oscillation: on the lightly damped bending oscillations it needs several times fewer steps
 * than BDF of order 2 for the same accuracy (docs/simulation.md has the measurement).
 * ESDIRK4(3)6L[2]SA (s = 6, ccdyn_esdirk_set_order) is fourth order: about 2.4 to 3.3 times
 * fewer steps again, each of five implicit stages instead of three.
 *
 * Around it, as CVODE does:
 *   - every implicit stage has the same diagonal gamma, so one factorization of G (block
 *     solve, ccdyn_newton_factor) serves the whole step; it is refactored when h moves more
 *     than ESDIRK_REFACTOR from the step it was factored for, and the Jacobian's terms are
 *     recomputed every ESDIRK_JACOBIAN_AGE steps, after a Newton failure with older terms, or
 *     after repeated error test failures;
 *   - Newton's iteration starts ESDIRK3's stages 1 and 2 from the Hermite extrapolation of
 *     the previous step and its last stage from the cubic Hermite through stages 2 and 1
 *     (after a jump of the input: stage 1 by Euler from y_n, stage 2 between y_n and stage
 *     1); ESDIRK4's stage 1 the same way and its stages 2 to 5 from the polynomial through
 *     the step's stages before them (stage_weights), and stops
 *     when the correction, times the convergence rate seen so far (CVODE's crate, reset to 1
 *     at a new factorization after a failure or a jump of h, kept over one for the drift of
 *     h), is below the method's newton_tol (0.1 for ESDIRK3, 0.3 for ESDIRK4) in
 *     the error test's norm; it fails when it diverges or after
 *     ESDIRK_NEWTON_ITERS iterations (ccdyn_esdirk_set_newton_iters: the loop allows 8 with
 *     contact, docs/contact.md's Speed);
 *   - the error estimate is filtered through M^-1 (as in Hairer and Wanner's RADAU5 and
 *     Shampine's ode23tb), which keeps it bounded on the stiff components;
 *   - the step size follows 0.9 (1 / err)^(1/p), p = 3 (ESDIRK3) or 4 (ESDIRK4), between a
 *     fifth and five times (not above after a rejection);
 *   - output times and events are read from the cubic Hermite interpolant of the step
 *     (third order, as ESDIRK3; for ESDIRK4 a quintic through the last two steps was
 *     measured and left out: on the 2-arc release, 3001 outputs over 0.3 s, the largest
 *     error against a tight run was the cubic's to 3 digits at 1 to 1/1000 of the stiff
 *     default's tolerances, the steps' own error dominating), the events located on it by
 *     the Illinois method.
 */
#include "ccdyn_esdirk.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ---- Newton's systems by blocks ------------------------------------------------------- */

#include "ccdyn_dense_lu.h"
#include "ccdyn_newton_subspace.h"

int ccdyn_newton_factor(int n, const double *terms, double g, double *lu, int *pivot)
{
    const double g2 = g * g;
    const double *K = terms, *C = K + (size_t)n * n, *H = C + (size_t)n * n;
    for (size_t k = 0; k < (size_t)n * n; ++k) lu[k] = H[k] + g * C[k] + g2 * K[k];
    return lu_factor(lu, n, pivot);
}

/* x (2n) = M^-1 [r1; r2] given r1 (n) and hr2 = H r2 (n), the residual form's right-hand
   side (ccdyn_esdirk_set_residual): G x2 = hr2 - g K r1, x1 = r1 + g x2; x may be r1 (the
   2n vector [r1; hr2]) */
static void newton_solve_forces(int n, const double *terms, double g, const double *lu,
                                const int *pivot, const double *r1, const double *hr2,
                                double *x, double *scratch)
{
    const double *K = terms;
    double *t = scratch;
    int j = 0;
    memcpy(t, hr2, (size_t)n * sizeof(double));
    for (; j + 1 < n; j += 2) {   /* t = hr2 - g K r1, by columns, two per sweep over t */
        const double *K0 = K + (size_t)j * n, *K1 = K0 + n;
        const double k0 = -g * r1[j], k1 = -g * r1[j + 1];
        for (int i = 0; i < n; ++i) t[i] = (t[i] + K0[i] * k0) + K1[i] * k1;
    }
    for (; j < n; ++j) {
        const double *Kj = K + (size_t)j * n, k = -g * r1[j];
        for (int i = 0; i < n; ++i) t[i] += Kj[i] * k;
    }
    lu_solve(lu, n, pivot, t);
    for (int i = 0; i < n; ++i) {
        x[i] = r1[i] + g * t[i];
        x[n + i] = t[i];
    }
}

void ccdyn_newton_solve(int n, const double *terms, double g, const double *lu,
                        const int *pivot, const double *r, double *x, double *scratch)
{
    const double *r1 = r, *r2 = r + n;
    const double *K = terms, *H = K + 2 * (size_t)n * n;
    double *t = scratch;
    int j = 0;
    memset(t, 0, (size_t)n * sizeof(double));
    for (; j + 1 < n; j += 2) {   /* t = H r2 - g K r1, by columns, two per sweep over t */
        const double *H0 = H + (size_t)j * n, *K0 = K + (size_t)j * n, *H1 = H0 + n,
                     *K1 = K0 + n;
        const double h0 = r2[j], k0 = -g * r1[j], h1 = r2[j + 1], k1 = -g * r1[j + 1];
        for (int i = 0; i < n; ++i)
            t[i] = (t[i] + (H0[i] * h0 + K0[i] * k0)) + (H1[i] * h1 + K1[i] * k1);
    }
    for (; j < n; ++j) {
        const double *Hj = H + (size_t)j * n, *Kj = K + (size_t)j * n;
        const double h = r2[j], k = -g * r1[j];
        for (int i = 0; i < n; ++i) t[i] += Hj[i] * h + Kj[i] * k;
    }
    lu_solve(lu, n, pivot, t);   /* x2 = G^-1 t, x1 = r1 + g x2 (r may be x) */
    for (int i = 0; i < n; ++i) {
        x[i] = r1[i] + g * t[i];
        x[n + i] = t[i];
    }
}

/* ---- the method ------------------------------------------------------------------------- */

#define ESDIRK_REFACTOR 0.2       /* refactor G when |h / h_factored - 1| exceeds this */
#define ESDIRK_JACOBIAN_AGE 50    /* steps between two evaluations of the terms (CVODE's msbj) */
#define ESDIRK_NEWTON_ITERS 4
#define ESDIRK_SAFETY 0.9
#define ESDIRK_GROW 5.0
#define ESDIRK_SHRINK 0.2
#define ESDIRK_NEWTON_SHRINK 0.25 /* the step after a Newton failure with fresh terms */
#define ESDIRK_MAX_FAILURES 10    /* failures in a row at one step before giving up */

#include "ccdyn_esdirk_methods.h"

struct ccdyn_esdirk {
    const tableau *tab;   /* ESDIRK3 or ESDIRK4 (ccdyn_esdirk_set_order) */
    double predict[MAX_STAGES][MAX_STAGES];   /* stage_weights of tab's stages 2 on */
    int n, m, n_roots, event, have_prev, need_terms, factored, started, stopped;
    int jumped;   /* the input jumped at the current time (input_changed), or the run has
                     just started: no step since */
    int factored_once;   /* h_factored holds a factorization's step */
    int newton_iters;   /* Newton's iterations per stage at most (ccdyn_esdirk_set_newton_iters) */
    int n_active;       /* Newton's systems on these coordinates (ccdyn_newton_subspace.h) */
    int *active;
    char *outside;
    double *sub_terms, *sub_r;   /* the kept block of the terms, a right-hand side there */
    long max_steps, terms_age;
    double t, h, t_stop, rtol, max_step, first_step, crate, h_factored;
    double t_prev, h_prev, t_root;
    double *atol, *y, *fy, *y_prev, *f_prev, *k, *z, *base, *dz, *err, *ewt, *y_root;
    double *terms, *lu, *scratch, *root_threshold, *accel;
    int *pivot, *root_index;
    ccdyn_esdirk_rhs_fn f;
    ccdyn_esdirk_terms_fn terms_fn;
    ccdyn_esdirk_residual_fn residual;   /* NULL: Newton iterates on f */
    void *data;
    ccdyn_esdirk_stats stats;
};

static double *doubles(int count)
{
    return (double *)calloc((size_t)(count > 0 ? count : 1), sizeof(double));
}

void ccdyn_esdirk_free(ccdyn_esdirk *e)
{
    if (!e) return;
    free(e->atol); free(e->y); free(e->fy); free(e->y_prev); free(e->f_prev); free(e->k);
    free(e->z); free(e->base); free(e->dz); free(e->err); free(e->ewt); free(e->y_root);
    free(e->terms); free(e->lu); free(e->scratch); free(e->root_threshold); free(e->accel);
    free(e->pivot); free(e->root_index); free(e->active); free(e->outside);
    free(e->sub_terms); free(e->sub_r);
    free(e);
}

ccdyn_esdirk *ccdyn_esdirk_create(int n, double t0, const double *y0, double t_stop,
                                  double rtol, const double *atol, double first_step,
                                  double max_step, long max_steps, int n_roots,
                                  const int *root_index, const double *root_threshold,
                                  ccdyn_esdirk_rhs_fn f, ccdyn_esdirk_terms_fn terms,
                                  void *data)
{
    const int m = 2 * n;
    ccdyn_esdirk *e = (ccdyn_esdirk *)calloc(1, sizeof *e);
    if (!e) return NULL;
    e->n = n;
    e->m = m;
    e->t = t0;
    e->t_stop = t_stop;
    e->rtol = rtol;
    e->first_step = first_step;
    e->max_step = max_step > 0 ? max_step : INFINITY;
    e->max_steps = max_steps;
    e->n_roots = n_roots;
    e->event = -1;
    e->need_terms = 1;
    e->newton_iters = ESDIRK_NEWTON_ITERS;
    e->tab = &ESDIRK3;
    e->crate = 1.0;
    /* the initial state is treated as a jump of the input: a state off the slow manifold (a
       bent robot released at rest, its short arcs' fast damped modes) starts a stiff
       transient whose error estimate stays near its value at every step far above the
       transient's time constant, so the error's own factor would crawl down to it and give
       up at ESDIRK_MAX_FAILURES (16 arcs per section, Table 1's damping, an out-of-plane
       bend of 1.25e-3 rad per arc at rest: 11 failures at t = 0, the estimate near 2
       from h = 1.7e-7 s to 6e-9 s) */
    e->jumped = 1;
    e->f = f;
    e->terms_fn = terms;
    e->data = data;
    e->stats.t = t0;
    e->atol = doubles(m); e->y = doubles(m); e->fy = doubles(m); e->y_prev = doubles(m);
    e->f_prev = doubles(m); e->k = doubles(MAX_STAGES * m); e->z = doubles(m);
    e->base = doubles(m); e->dz = doubles(m); e->err = doubles(m); e->ewt = doubles(m);
    e->y_root = doubles(m); e->terms = doubles(3 * n * n); e->lu = doubles(n * n);
    e->scratch = doubles(n); e->root_threshold = doubles(n_roots); e->accel = doubles(n);
    e->pivot = (int *)calloc((size_t)n, sizeof(int));
    e->active = (int *)calloc((size_t)n, sizeof(int));
    e->outside = (char *)calloc((size_t)n, 1);
    e->sub_terms = doubles(3 * n * n);
    e->sub_r = doubles(m);
    e->n_active = n;
    e->root_index = (int *)calloc((size_t)(n_roots > 0 ? n_roots : 1), sizeof(int));
    if (!e->atol || !e->y || !e->fy || !e->y_prev || !e->f_prev || !e->k || !e->z || !e->base
        || !e->dz || !e->err || !e->ewt || !e->y_root || !e->terms || !e->lu || !e->scratch
        || !e->root_threshold || !e->accel || !e->pivot || !e->root_index || !e->active
        || !e->outside || !e->sub_terms || !e->sub_r) {
        ccdyn_esdirk_free(e);
        return NULL;
    }
    memcpy(e->atol, atol, (size_t)m * sizeof(double));
    memcpy(e->y, y0, (size_t)m * sizeof(double));
    if (n_roots > 0) {
        memcpy(e->root_index, root_index, (size_t)n_roots * sizeof(int));
        memcpy(e->root_threshold, root_threshold, (size_t)n_roots * sizeof(double));
    }
    return e;
}

/* the error test's weights 1 / (rtol |y_i| + atol_i), of the larger of |a_i|, |b_i| */
static void weights(const ccdyn_esdirk *e, const double *a, const double *b)
{
    for (int i = 0; i < e->m; ++i) {
        const double s = b ? fmax(fabs(a[i]), fabs(b[i])) : fabs(a[i]);
        e->ewt[i] = 1.0 / (e->rtol * s + e->atol[i]);
    }
}

static double wrms(const ccdyn_esdirk *e, const double *v)
{
    double s = 0.0;
    for (int i = 0; i < e->m; ++i) {
        const double w = v[i] * e->ewt[i];
        s += w * w;
    }
    return sqrt(s / e->m);
}

static int rhs(ccdyn_esdirk *e, double t, const double *y, double *ydot)
{
    e->stats.rhs++;
    return e->f(t, y, ydot, e->data);
}

/* the cubic Hermite interpolant through (t0, y0, f0), (t0 + h, y1, f1) at t (also beyond) */
static double hermite(double s, double h, double y0, double f0, double y1, double f1)
{
    const double s2 = s * s, s3 = s2 * s;
    return (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * h * f0 + (3 * s2 - 2 * s3) * y1
           + (s3 - s2) * h * f1;
}

static void interpolate(const ccdyn_esdirk *e, double t, double *out)
{
    const double s = (t - e->t_prev) / e->h_prev;
    for (int i = 0; i < e->m; ++i)
        out[i] = hermite(s, e->h_prev, e->y_prev[i], e->f_prev[i], e->y[i], e->fy[i]);
}

/* component r of stage j's value, y_n + h sum_{l <= j} a_jl k_l (stage 0: y_n) */
static double stage_value(const ccdyn_esdirk *e, int j, double h, int r)
{
    double s = 0.0;
    for (int l = 0; l <= j; ++l) s += e->tab->a[j][l] * e->k[(size_t)l * e->m + r];
    return e->y[r] + h * s;
}

/* the first step: Hairer and Wanner's estimate from f at y0 and after an Euler step */
static int initial_step(ccdyn_esdirk *e)
{
    const double span = e->t_stop - e->t;
    double h;
    if (e->first_step > 0) {
        h = e->first_step;
    } else {
        double d0, d1, d2, h0, h1;
        weights(e, e->y, NULL);
        d0 = wrms(e, e->y);
        d1 = wrms(e, e->fy);
        h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
        h0 = fmin(h0, span);
        for (int i = 0; i < e->m; ++i) e->z[i] = e->y[i] + h0 * e->fy[i];
        if (rhs(e, e->t + h0, e->z, e->dz) != 0) return CCDYN_ESDIRK_RHS_FAILED;
        for (int i = 0; i < e->m; ++i) e->err[i] = e->dz[i] - e->fy[i];
        d2 = wrms(e, e->err) / h0;
        h1 = fmax(d1, d2) <= 1e-15 ? fmax(1e-6, 1e-3 * h0)
                                   : pow(0.01 / fmax(d1, d2), 1.0 / (e->tab->order + 1));
        h = fmin(100 * h0, h1);
    }
    e->h = fmin(fmin(h, e->max_step), span);
    return CCDYN_ESDIRK_SUCCESS;
}

/* r = M^-1 r (2n: the residual form's [r1; H r2], else [r1; r2]) with the factors of
 * h_factored, on the kept coordinates while r is zero outside them (ccdyn_newton_subspace.h),
 * else on all of them for the rest of the terms' life, refactored at once: 0, or 1 when that
 * factorization is singular */
static int newton_solve(ccdyn_esdirk *e, int residual_form, double *r)
{
    const int n = e->n;
    const double g = e->h_factored * e->tab->gamma;
    if (e->n_active < n && !subspace_holds(n, e->outside, r)) {
        e->n_active = n;
        e->stats.linear_setups++;
        if (ccdyn_newton_factor(n, e->terms, g, e->lu, e->pivot) != 0) {
            e->factored = 0;
            return 1;
        }
    }
    if (e->n_active < n) {
        const int na = e->n_active;
        double *x = e->sub_r;
        subspace_gather(n, na, e->active, r, x);
        if (residual_form)
            newton_solve_forces(na, e->sub_terms, g, e->lu, e->pivot, x, x + na, x, e->scratch);
        else
            ccdyn_newton_solve(na, e->sub_terms, g, e->lu, e->pivot, x, x, e->scratch);
        subspace_scatter(n, na, e->active, e->outside, x, r);
    } else if (residual_form)
        newton_solve_forces(n, e->terms, g, e->lu, e->pivot, r, r + n, r, e->scratch);
    else
        ccdyn_newton_solve(n, e->terms, g, e->lu, e->pivot, r, r, e->scratch);
    return 0;
}

/* Newton's iteration for stage i (the base in e->base, the predictor in e->z): 0, 1 when it
 * did not converge, or a callback's failure */
static int solve_stage(ccdyn_esdirk *e, int i, double h)
{
    const int m = e->m;
    const tableau *T = e->tab;
    const double hg = h * T->gamma;
    double previous = 0.0;
    const int n = e->n;
    for (int it = 0; it < e->newton_iters; ++it) {
        double *kz = e->k + (size_t)i * m, norm;
        if (e->residual) {   /* r1, and H r2 = -hg R(q, qd, (qd - base_qd) / hg) */
            for (int r = 0; r < n; ++r) {
                e->dz[r] = e->base[r] + hg * e->z[n + r] - e->z[r];
                e->accel[r] = (e->z[n + r] - e->base[n + r]) / hg;
            }
            e->stats.rhs++;
            if (e->residual(e->t + T->c[i] * h, e->z, e->accel, e->dz + n, e->data) != 0)
                return CCDYN_ESDIRK_RHS_FAILED;
            for (int r = 0; r < n; ++r) e->dz[n + r] *= -hg;
            if (newton_solve(e, 1, e->dz) != 0) return 1;
        } else {
            if (rhs(e, e->t + T->c[i] * h, e->z, kz) != 0) return CCDYN_ESDIRK_RHS_FAILED;
            for (int r = 0; r < m; ++r) e->dz[r] = e->base[r] + hg * kz[r] - e->z[r];
            if (newton_solve(e, 0, e->dz) != 0) return 1;
        }
        e->stats.nonlinear_iterations++;
        for (int r = 0; r < m; ++r) e->z[r] += e->dz[r];
        norm = wrms(e, e->dz);
        if (it > 0) {
            if (norm > 2.0 * previous) return 1;   /* diverging */
            e->crate = fmax(0.3 * e->crate, norm / previous);
        }
        if (norm * fmin(1.0, e->crate) <= T->newton_tol || norm == 0.0) {
            for (int r = 0; r < m; ++r) kz[r] = (e->z[r] - e->base[r]) / hg;
            return 0;
        }
        previous = norm;
    }
    return 1;
}

/* Attempt one step of size e->h from (e->t, e->y): 0 accepted (the step in y_new = e->z,
 * its f in k[3]), 1 rejected (e->h reduced), 2 Newton failed (e->h or the terms renewed),
 * or a callback's failure */
static int attempt(ccdyn_esdirk *e, int *after_failure)
{
    const int m = e->m, n = e->n;
    const tableau *T = e->tab;
    const double h = e->h;
    double *k = e->k, en;
    if (e->need_terms) {
        if (e->terms_fn(e->t, e->y, e->terms, e->data) != 0) return CCDYN_ESDIRK_TERMS_FAILED;
        e->stats.jacobian_evaluations++;
        e->n_active = subspace_active(n, e->y, e->fy, e->terms, e->active, e->outside);
        if (e->n_active < n) subspace_terms(n, e->n_active, e->active, e->terms, e->sub_terms);
        e->need_terms = 0;
        e->terms_age = 0;
        e->factored = 0;
        e->crate = 1.0;
    }
    if (!e->factored || fabs(h / e->h_factored - 1.0) > ESDIRK_REFACTOR) {
        e->stats.linear_setups++;
        if (ccdyn_newton_factor(e->n_active, e->n_active < n ? e->sub_terms : e->terms,
                                h * T->gamma, e->lu, e->pivot) != 0) {
            e->factored = 0;   /* singular: a smaller step (or fresher terms) */
            if (e->terms_age > 0) e->need_terms = 1;
            else e->h *= ESDIRK_NEWTON_SHRINK;
            return 2;
        }
        const double h_old = e->factored_once ? e->h_factored : 0.0;
        e->factored = 1;
        e->factored_once = 1;
        e->h_factored = h;
        /* a new matrix after a rejection, a Newton failure or a jump of h by more than
           twice: its convergence rate is not the old one's (CVODE resets crate after every
           setup). A rate carried over there shrinks by 0.3 per iteration and let one Newton
           iteration from a poor predictor pass after a rejection, whose leftover error then
           failed the error test at every smaller step (sections of 4 arcs, Table 1's
           damping). A refactorization for the drift of h on accepted steps keeps the rate
           (Newton's rate there was below 0.03 at a fresh matrix, and a reset cost two
           iterations instead of one at each of the step's three stages: 576 instead of 482
           iterations on the 8-arc light-damping release with disks, the tip as close to a
           tight run) */
        if (*after_failure || h > 2.0 * h_old || h < 0.5 * h_old) e->crate = 1.0;
    }
    weights(e, e->y, NULL);
    memcpy(k, e->fy, (size_t)m * sizeof(double));
    for (int i = 1; i < T->stages; ++i) {
        int status;
        for (int r = 0; r < m; ++r) {
            double s = 0.0;
            for (int j = 0; j < i; ++j) s += T->a[i][j] * k[(size_t)j * m + r];
            e->base[r] = e->y[r] + h * s;
        }
        /* the last stage (the solution, at h) and, without the last step's interpolant,
           stage 2: the cubic Hermite through this step's two stages before it */
        if (T->from_stages && i >= 2) {   /* ESDIRK4: the polynomial through its stages */
            const double *w = e->predict[i];
            for (int r = 0; r < m; ++r) {
                double acc = 0.0;
                for (int j = 0; j < i; ++j) acc += w[j] * k[(size_t)j * m + r];
                e->z[r] = e->y[r] + h * acc;
            }
        } else if (i == T->stages - 1 || (i >= 2 && !e->have_prev)) {
            const int a = i - 2, b = i - 1;
            const double ta = T->c[a] * h, span = (T->c[b] - T->c[a]) * h,
                         s = (T->c[i] * h - ta) / span;
            for (int r = 0; r < m; ++r)
                e->z[r] = hermite(s, span, stage_value(e, a, h, r), k[(size_t)a * m + r],
                                  stage_value(e, b, h, r), k[(size_t)b * m + r]);
        } else if (e->have_prev) {   /* the previous step's interpolant, extrapolated */
            const double s = (e->t + T->c[i] * h - e->t_prev) / e->h_prev;
            for (int r = 0; r < m; ++r)
                e->z[r] = hermite(s, e->h_prev, e->y_prev[r], e->f_prev[r], e->y[r], e->fy[r]);
        } else {   /* stage 1 after a jump of the input or at the start: Euler from y_n */
            for (int r = 0; r < m; ++r) e->z[r] = e->y[r] + T->c[1] * h * k[r];
        }
        status = solve_stage(e, i, h);
        if (status < 0) return status;
        if (status > 0) {
            e->stats.nonlinear_failures++;
            if (e->terms_age > 0) e->need_terms = 1;   /* older terms: renew them first */
            else e->h *= ESDIRK_NEWTON_SHRINK;
            *after_failure = 1;
            return 2;
        }
    }
    /* y_new = z (the last stage); the filtered error estimate M^-1 h sum (b - bh) k */
    for (int r = 0; r < m; ++r) {
        double s = 0.0;
        for (int j = 0; j < T->stages; ++j)
            s += (T->a[T->stages - 1][j] - T->bhat[j]) * k[(size_t)j * m + r];
        e->err[r] = h * s;
    }
    if (newton_solve(e, 0, e->err) != 0) {   /* a singular matrix on all coordinates */
        e->h *= ESDIRK_NEWTON_SHRINK;
        *after_failure = 1;
        return 2;
    }
    weights(e, e->y, e->z);
    en = wrms(e, e->err);
    if (!(en <= 1.0)) {   /* also NaN */
        e->stats.error_test_failures++;
        /* after a jump of the input (a stepper's) a repeated failure cuts the step to
           ESDIRK_SHRINK (as CVODE's etamxf): the stiff transient the jump starts has an error
           that grows as the step shrinks towards its time constant, and the error's own
           factor would crawl there and give up at ESDIRK_MAX_FAILURES */
        e->h *= !isfinite(en) || (*after_failure && e->jumped)
                    ? ESDIRK_SHRINK : fmax(ESDIRK_SHRINK, ESDIRK_SAFETY * pow(en, -1.0 / T->order));
        if (*after_failure && e->terms_age > 0) e->need_terms = 1;
        *after_failure = 1;
        return 1;
    }
    {
        double factor = en > 0.0 ? ESDIRK_SAFETY * pow(en, -1.0 / T->order) : ESDIRK_GROW;
        factor = fmin(fmax(factor, ESDIRK_SHRINK), *after_failure ? 1.0 : ESDIRK_GROW);
        e->h_prev = h;
        e->h = h * factor;
    }
    return 0;
}

/* the earliest event in the step just taken (from t_prev, y_prev to t, y), on the
 * interpolant: sets e->event, e->t_root, e->y_root */
static void find_events(ccdyn_esdirk *e)
{
    double t_best = INFINITY;
    int best = -1;
    if (e->n_roots == 0) return;
    e->stats.root_evaluations++;
    for (int k = 0; k < e->n_roots; ++k) {
        const int i = e->root_index[k];
        const double thr = e->root_threshold[k];
        double ga = e->y_prev[i] - thr, gb = e->y[i] - thr, a = 0.0, b = 1.0;
        int side = 0;
        if (!(ga > 0.0 && gb <= 0.0)) continue;   /* falling through only */
        for (int it = 0; it < 60 && b - a > 4 * DBL_EPSILON; ++it) {   /* Illinois */
            const double s = (a * gb - b * ga) / (gb - ga);
            const double gs = hermite(s, e->h_prev, e->y_prev[i], e->f_prev[i], e->y[i],
                                      e->fy[i]) - thr;
            e->stats.root_evaluations++;
            if (gs > 0.0) {
                a = s; ga = gs;
                if (side == -1) gb *= 0.5;
                side = -1;
            } else {
                b = s; gb = gs;
                if (side == 1) ga *= 0.5;
                side = 1;
                if (gs == 0.0) break;
            }
        }
        {
            const double t_k = e->t_prev + b * e->h_prev;   /* on the far side: g <= 0 */
            if (t_k < t_best) { t_best = t_k; best = k; }
        }
    }
    if (best >= 0) {
        e->event = best;
        e->t_root = t_best;
        interpolate(e, t_best, e->y_root);
    }
}

/* one accepted step (or a failure) */
static int step(ccdyn_esdirk *e)
{
    int failures = 0, after_failure = 0;
    if (e->max_steps > 0 && e->stats.steps >= e->max_steps) return CCDYN_ESDIRK_TOO_MUCH_WORK;
    double h_free = e->h;   /* the step before a cut to land on t_stop */
    int cut = 0;
    for (;;) {
        const double left = e->t_stop - e->t;
        int status;
        e->h = fmin(e->h, e->max_step);
        h_free = e->h;
        cut = e->h >= 0.95 * left;
        if (cut) e->h = left;   /* no sliver of a last step */
        if (e->h <= 16.0 * DBL_EPSILON * fmax(fabs(e->t), 1.0) || failures > ESDIRK_MAX_FAILURES)
            return CCDYN_ESDIRK_STEP_TOO_SMALL;
        status = attempt(e, &after_failure);
        if (status < 0) return status;
        if (status == 0) break;
        ++failures;
    }
    /* accept: the previous step for the interpolant, then the new state */
    memcpy(e->y_prev, e->y, (size_t)e->m * sizeof(double));
    memcpy(e->f_prev, e->fy, (size_t)e->m * sizeof(double));
    e->t_prev = e->t;
    e->t = e->h_prev >= e->t_stop - e->t ? e->t_stop : e->t + e->h_prev;
    /* a step cut short to land on t_stop keeps the step the error control wanted (a stepper
       moves t_stop on: the next step need not restart from the cut) */
    if (cut && !after_failure && e->h < h_free) e->h = h_free;
    memcpy(e->y, e->z, (size_t)e->m * sizeof(double));
    memcpy(e->fy, e->k + (size_t)(e->tab->stages - 1) * e->m, (size_t)e->m * sizeof(double));
    e->have_prev = 1;
    e->jumped = 0;
    e->stats.steps++;
    e->stats.last_step = e->h_prev;
    e->stats.t = e->t;
    if (++e->terms_age >= ESDIRK_JACOBIAN_AGE) e->need_terms = 1;
    find_events(e);
    return CCDYN_ESDIRK_SUCCESS;
}

void ccdyn_esdirk_set_residual(ccdyn_esdirk *e, ccdyn_esdirk_residual_fn residual)
{
    e->residual = residual;
}

int ccdyn_esdirk_set_order(ccdyn_esdirk *e, int order)
{
    if (e->started || (order != 3 && order != 4)) return -1;
    e->tab = order == 4 ? &ESDIRK4 : &ESDIRK3;
    for (int i = 2; i < e->tab->stages; ++i) stage_weights(e->tab, i, e->predict[i]);
    return 0;
}

int ccdyn_esdirk_order(const ccdyn_esdirk *e)
{
    return e->tab->order;
}

void ccdyn_esdirk_set_newton_iters(ccdyn_esdirk *e, int iters)
{
    e->newton_iters = iters >= 1 ? iters : ESDIRK_NEWTON_ITERS;
}

int ccdyn_esdirk_advance(ccdyn_esdirk *e, double tout, double *yout, double *tret)
{
    const int m = e->m;
    if (!e->started) {
        int status;
        e->started = 1;
        if (rhs(e, e->t, e->y, e->fy) != 0) return e->stopped = CCDYN_ESDIRK_RHS_FAILED;
        status = initial_step(e);
        if (status != 0) return e->stopped = status;
    }
    if (e->stopped) return e->stopped;
    if (tout > e->t_stop) tout = e->t_stop;
    while (e->event < 0 && e->t < tout) {
        const int status = step(e);
        if (status != CCDYN_ESDIRK_SUCCESS) return e->stopped = status;
    }
    if (e->event >= 0 && e->t_root <= tout) {
        memcpy(yout, e->y_root, (size_t)m * sizeof(double));
        *tret = e->t_root;
        return e->stopped = CCDYN_ESDIRK_ROOT;
    }
    if (!e->have_prev || tout >= e->t) memcpy(yout, e->y, (size_t)m * sizeof(double));
    else interpolate(e, tout, yout);
    *tret = e->have_prev ? tout : e->t;
    return CCDYN_ESDIRK_SUCCESS;
}

void ccdyn_esdirk_set_stop(ccdyn_esdirk *e, double t_stop)
{
    e->t_stop = t_stop;
}

void ccdyn_esdirk_input_changed(ccdyn_esdirk *e)
{
    if (!e->started || e->stopped) return;
    if (rhs(e, e->t, e->y, e->fy) != 0) e->stopped = CCDYN_ESDIRK_RHS_FAILED;
    /* the last step's interpolant ends on the old input's slope: its extrapolation is no
       predictor for the stages after the jump (Newton diverged on it at large jumps) */
    e->have_prev = 0;
    e->jumped = 1;
}

long ccdyn_esdirk_current(const ccdyn_esdirk *e, double *t, double *y)
{
    *t = e->t;
    memcpy(y, e->y, (size_t)e->m * sizeof(double));
    return e->stats.steps;
}

int ccdyn_esdirk_event(const ccdyn_esdirk *e)
{
    return e->event;
}

void ccdyn_esdirk_get_stats(const ccdyn_esdirk *e, ccdyn_esdirk_stats *stats)
{
    *stats = e->stats;
    stats->newton_coordinates = e->n_active;
}
