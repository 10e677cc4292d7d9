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
