/*
 * A test driver for the loop's ESDIRKs (tests/test_esdirk_method.py): it includes
 * ccdyn_esdirk.c itself, so that the methods' tableaux (static in that file) can be read out
 * and checked, and runs the integrator at a fixed step on a linear mechanical system
 * H q'' + C q' + K q = 0 (one coordinate), where the exact solution is known, with Newton on
 * f or on the residual of the equation of motion (ccdyn_esdirk_set_residual).
 */
#include "ccdyn_esdirk.c"

/* the tableau of the method of this order (3 or 4): a (s x s, row-major), b (the last row of
   a: stiffly accurate), bhat, c (s entries each, s <= MAX_STAGES); returns s */
int esdirk_tableau(int order, double *a, double *b, double *bhat, double *c, double *gamma)
{
    const tableau *T = order == 4 ? &ESDIRK4 : &ESDIRK3;
    const int s = T->stages;
    for (int i = 0; i < s; ++i) {
        for (int j = 0; j < s; ++j) a[i * s + j] = T->a[i][j];
        b[i] = T->a[s - 1][i];
        bhat[i] = T->bhat[i];
        c[i] = T->c[i];
    }
    *gamma = T->gamma;
    return s;
}

typedef struct { double k, c, h; long f_calls, residual_calls; } oscillator;

static int oscillator_rhs(double t, const double *y, double *ydot, void *data)
{
    oscillator *o = data;
    (void)t;
    o->f_calls++;
    ydot[0] = y[1];
    ydot[1] = -(o->k * y[0] + o->c * y[1]) / o->h;
    return 0;
}

/* the residual of the equation of motion at the acceleration qdd: H qdd + C qd + K q */
static int oscillator_residual(double t, const double *y, const double *qdd, double *res,
                               void *data)
{
    oscillator *o = data;
    (void)t;
    o->residual_calls++;
    res[0] = o->h * qdd[0] + o->c * y[1] + o->k * y[0];
    return 0;
}

static int oscillator_terms(double t, const double *y, double *terms, void *data)
{
    const oscillator *o = data;
    (void)t; (void)y;
    terms[0] = o->k;
    terms[1] = o->c;
    terms[2] = o->h;
    return 0;
}

/* y(t_end) from y0 at the fixed step `step` (the error test switched off by tolerances it
 * always passes; the step may not grow past max_step = step): the advance's status, the
 * steps taken in *steps */
int esdirk_run_fixed_calls(int order, double k, double c, double h, const double *y0,
                           double t_end, double step, int residual, double *y_out, long *steps,
                           long *calls)
{
    oscillator o = {k, c, h, 0, 0};
    const double atol[2] = {1e300, 1e300};
    double tret = 0.0;
    int status;
    ccdyn_esdirk *e = ccdyn_esdirk_create(1, 0.0, y0, t_end, 1e100, atol, step, step, 0,
                                          0, NULL, NULL, oscillator_rhs, oscillator_terms, &o);
    if (e == NULL) return -100;
    if (ccdyn_esdirk_set_order(e, order) != 0 || ccdyn_esdirk_order(e) != order) {
        ccdyn_esdirk_free(e);
        return -101;
    }
    if (residual) ccdyn_esdirk_set_residual(e, oscillator_residual);
    status = ccdyn_esdirk_advance(e, t_end, y_out, &tret);
    *steps = ccdyn_esdirk_current(e, &tret, y_out);
    calls[0] = o.f_calls;
    calls[1] = o.residual_calls;
    ccdyn_esdirk_free(e);
    return status;
}

/* the same, Newton on f, without the counts */
int esdirk_run_fixed(int order, double k, double c, double h, const double *y0,
                     double t_end, double step, double *y_out, long *steps)
{
    long calls[2];
    return esdirk_run_fixed_calls(order, k, c, h, y0, t_end, step, 0, y_out, steps, calls);
}

/* ccdyn_esdirk_set_order's refusals: an order it has not, and any order once started */
int esdirk_set_order_refusals(void)
{
    const double y0[2] = {1.0, 0.0}, atol[2] = {1e-8, 1e-8};
    oscillator o = {1.0, 0.1, 1.0, 0, 0};
    double y[2], tret;
    int bad = 0;
    ccdyn_esdirk *e = ccdyn_esdirk_create(1, 0.0, y0, 1.0, 1e-6, atol, 0.0, 0.0, 0, 0, NULL,
                                          NULL, oscillator_rhs, oscillator_terms, &o);
    if (e == NULL) return -100;
    bad += ccdyn_esdirk_set_order(e, 5) != -1 || ccdyn_esdirk_order(e) != 3;
    bad += ccdyn_esdirk_set_order(e, 4) != 0;
    bad += ccdyn_esdirk_advance(e, 0.5, y, &tret) != 0;
    bad += ccdyn_esdirk_set_order(e, 3) != -1 || ccdyn_esdirk_order(e) != 4;
    ccdyn_esdirk_free(e);
    return bad;
}

/* Two uncoupled oscillators (n = 2), H = I, C = c I, K = k I: the second starts at rest at
 * zero, so Newton's systems leave it out (ccdyn_newton_subspace.h), until a force F on it
 * switches on at t >= kick (kick < 0: never); then the right-hand sides are not zero there
 * and the integrator goes back to both coordinates */
typedef struct { double k, c, force, kick; } pair;

static double pair_force(const pair *p, double t)
{
    return p->kick >= 0 && t >= p->kick ? p->force : 0.0;
}

static int pair_rhs(double t, const double *y, double *ydot, void *data)
{
    const pair *p = data;
    ydot[0] = y[2];
    ydot[1] = y[3];
    ydot[2] = -(p->k * y[0] + p->c * y[2]);
    ydot[3] = -(p->k * y[1] + p->c * y[3]) + pair_force(p, t);
    return 0;
}

static int pair_residual(double t, const double *y, const double *qdd, double *res,
                         void *data)
{
    const pair *p = data;
    res[0] = qdd[0] + p->c * y[2] + p->k * y[0];
    res[1] = qdd[1] + p->c * y[3] + p->k * y[1] - pair_force(p, t);
    return 0;
}

static int pair_terms(double t, const double *y, double *terms, void *data)
{
    const pair *p = data;
    (void)t; (void)y;
    for (int w = 0; w < 12; ++w) terms[w] = 0.0;
    terms[0] = terms[3] = p->k;        /* K */
    terms[4] = terms[7] = p->c;        /* C */
    terms[8] = terms[11] = 1.0;        /* H */
    return 0;
}

/* the pair from y0 = (1, 0, 0.3, 0) to t_end = 2 with the error test at rtol 1e-8: the
 * advance's status, y (4) at the end and the size of Newton's systems then */
int esdirk_run_pair(int order, int residual, double kick, double *y_out,
                    int *newton_coordinates)
{
    pair p = {40.0, 0.4, 5.0, kick};
    const double y0[4] = {1.0, 0.0, 0.3, 0.0}, atol[4] = {1e-10, 1e-10, 1e-10, 1e-10};
    double tret = 0.0;
    ccdyn_esdirk_stats stats;
    int status;
    ccdyn_esdirk *e = ccdyn_esdirk_create(2, 0.0, y0, 2.0, 1e-8, atol, 0.0, 0.0, 0, 0, NULL,
                                          NULL, pair_rhs, pair_terms, &p);
    if (e == NULL) return -100;
    if (ccdyn_esdirk_set_order(e, order) != 0) {
        ccdyn_esdirk_free(e);
        return -101;
    }
    if (residual) ccdyn_esdirk_set_residual(e, pair_residual);
    status = ccdyn_esdirk_advance(e, 2.0, y_out, &tret);
    ccdyn_esdirk_get_stats(e, &stats);
    *newton_coordinates = stats.newton_coordinates;
    ccdyn_esdirk_free(e);
    return status;
}
