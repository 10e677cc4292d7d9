/*
 * ccdyn_esdirk: a one-step implicit integrator for the compiled simulation loop, the
 * L-stable third-order ESDIRK3(2)4L[2]SA of Kennedy and Carpenter (four stages, the first
 * explicit, the last the solution, an embedded second-order solution for the error estimate),
 * with Newton's systems solved by the mechanical block structure below. Hand-written (not
 * generated); internal to the loop (ccdyn_cvode.c), not part of its cffi interface.
 *
 * For y = [q; qd] (2n) with the Jacobian [[0, I], [A, B]], A = -H^-1 K and B = -H^-1 C (K, C
 * the derivatives of the generalized forces by q and qd, H the mass matrix), the Newton matrix
 * M = I - g J of an implicit stage (g: the step times the method's diagonal) is solved as
 *     G x2 = H r2 - g K r1,   x1 = r1 + g x2,   G = H + g C + g^2 K
 * (an n x n LU instead of a 2n x 2n one). The same two functions serve CVODE's BDF in
 * ccdyn_cvode.c.
 */
#ifndef CCDYN_ESDIRK_H
#define CCDYN_ESDIRK_H

/* ---- Newton's systems by blocks (terms: K, C, H, n x n each, column-major) ---------------- */

/* lu (n^2) = the LU of G = H + g C + g^2 K, pivot (n): 0, or k + 1 when G is singular */
int ccdyn_newton_factor(int n, const double *terms, double g, double *lu, int *pivot);

/* x (2n) = M^-1 r with the factors of ccdyn_newton_factor (same g); x may be r; scratch: n */
void ccdyn_newton_solve(int n, const double *terms, double g, const double *lu,
                        const int *pivot, const double *r, double *x, double *scratch);

/* ---- the integrator -------------------------------------------------------------------- */

/* ydot = f(t, y) (2n): 0, or nonzero (unrecoverable: the run stops) */
typedef int (*ccdyn_esdirk_rhs_fn)(double t, const double *y, double *ydot, void *data);
/* K, C, H at (t, y) into terms (3 n^2, column-major): 0, or nonzero (the run stops) */
typedef int (*ccdyn_esdirk_terms_fn)(double t, const double *y, double *terms, void *data);
/* the residual of the equations of motion at (t, y = [q; qd]) and the acceleration qdd (n):
   res (n) = ID(q, qd, qdd) - the applied forces, i.e. H (qdd - f_qd(t, y)) with f_qd the
   second half of f; 0, or nonzero (unrecoverable, as f's) */
typedef int (*ccdyn_esdirk_residual_fn)(double t, const double *y, const double *qdd,
                                        double *res, void *data);

/* return values of ccdyn_esdirk_advance (CVODE's meaning where CVODE has one) */
#define CCDYN_ESDIRK_SUCCESS 0
#define CCDYN_ESDIRK_ROOT 2            /* a terminal event: the state at the event */
#define CCDYN_ESDIRK_TOO_MUCH_WORK (-1) /* max_steps reached */
#define CCDYN_ESDIRK_STEP_TOO_SMALL (-3) /* error test or Newton failures at the smallest step */
#define CCDYN_ESDIRK_RHS_FAILED (-8)   /* f returned nonzero */
#define CCDYN_ESDIRK_TERMS_FAILED (-6) /* the terms callback returned nonzero */

typedef struct {
    long steps, rhs, error_test_failures, nonlinear_iterations, nonlinear_failures,
         jacobian_evaluations, linear_setups, root_evaluations;
    double last_step, t;
    int newton_coordinates;   /* the coordinates Newton's systems are solved on now: n, or
                                 fewer for a motion in a plane (ccdyn_newton_subspace.h) */
} ccdyn_esdirk_stats;

typedef struct ccdyn_esdirk ccdyn_esdirk;

/*
 * A new integration of y' = f(t, y), y(t0) = y0 (2n), that never steps past t_stop, or NULL
 * (out of memory). rtol and atol (2n): the local error test, as CVODE's (weighted RMS norm
 * of the error with weights 1 / (rtol |y_i| + atol_i) at most 1). first_step, max_step: 0 for
 * the defaults; max_steps <= 0: no limit. The first step is taken as after a jump of the
 * input (ccdyn_esdirk_input_changed: a repeated error test failure cuts it to a fifth), as
 * the initial state may be off the slow manifold. Terminal events: the run stops where
 * y[root_index[k]] falls through root_threshold[k] (k < n_roots; arrays copied).
 */
ccdyn_esdirk *ccdyn_esdirk_create(int n, double t0, const double *y0, double t_stop,
                                  double rtol, const double *atol, double first_step,
                                  double max_step, long max_steps, int n_roots,
                                  const int *root_index, const double *root_threshold,
                                  ccdyn_esdirk_rhs_fn f, ccdyn_esdirk_terms_fn terms,
                                  void *data);

/*
 * Step on until tout is reached (tout <= t_stop, not before the previous call's) and write
 * y(tout), interpolated in the last step, to yout (2n); *tret = tout. The steps do not depend
 * on tout. A terminal event before tout: yout and *tret are the state and time of the event,
 * and the return value CCDYN_ESDIRK_ROOT (later calls return it again). A failure: a negative
 * value, the state of the last accepted step is ccdyn_esdirk_current's.
 */
int ccdyn_esdirk_advance(ccdyn_esdirk *e, double tout, double *yout, double *tret);
/* Newton's iterations per stage at most (>= 1; the default ESDIRK_NEWTON_ITERS, 4, for
 * anything else); call before the first advance */
void ccdyn_esdirk_set_newton_iters(ccdyn_esdirk *e, int iters);

/* The method: order 3, ESDIRK3(2)4L[2]SA (the default), or 4, ESDIRK4(3)6L[2]SA (six stages,
 * five implicit, gamma = 1/4; fewer steps at tight tolerances). Call before the first
 * ccdyn_esdirk_advance; -1 (and no change) after it or for another order. */
int ccdyn_esdirk_set_order(ccdyn_esdirk *e, int order);
int ccdyn_esdirk_order(const ccdyn_esdirk *e);

/* Newton's iteration on the residual of the equations of motion (ccdyn_esdirk_residual_fn)
 * instead of f: for a stage z = [q; qd] with the base b = [b_q; b_qd], the correction solves
 *     G x2 = -h gamma R(q, qd, (qd - b_qd) / (h gamma)) - g K r1,   x1 = r1 + g x2,
 * r1 = b_q + h gamma qd - q, R = residual: the same system as with f, where H r2 =
 * -h gamma R exactly, without f's mass matrix and solve (inverse dynamics costs about half
 * of forward dynamics, and H r2 is not formed). The stages, the error estimate and the
 * output are those of the iteration on f; f itself is still evaluated at the start, after
 * ccdyn_esdirk_input_changed and for the first step's estimate. Call before the first
 * advance; rhs in the statistics counts both. */
void ccdyn_esdirk_set_residual(ccdyn_esdirk *e, ccdyn_esdirk_residual_fn residual);
/* Never step past t_stop from now on (a stepper re-arms it at each of its steps); the step
 * size carries over: a step cut short to land on t_stop does not shrink the next one. */
void ccdyn_esdirk_set_stop(ccdyn_esdirk *e, double t_stop);

/* The right-hand side changed at the current time (a new zero-order-hold input): f at the
 * current state is evaluated again for the next step's first (explicit) stage, which the
 * method otherwise takes from the last stage of the step before; the next step's stages are
 * predicted from that stage alone (not the last step's interpolant, which ends on the old
 * input's slope), and a repeated error test failure before that step is accepted cuts the
 * step to a fifth. A failure there ends the next ccdyn_esdirk_advance
 * (CCDYN_ESDIRK_RHS_FAILED). Nothing before the first advance. */
void ccdyn_esdirk_input_changed(ccdyn_esdirk *e);

/* the last accepted step's time and state (2n); the number of steps taken */
long ccdyn_esdirk_current(const ccdyn_esdirk *e, double *t, double *y);

/* the index (into root_index) of the event that stopped the run, or -1 */
int ccdyn_esdirk_event(const ccdyn_esdirk *e);

void ccdyn_esdirk_get_stats(const ccdyn_esdirk *e, ccdyn_esdirk_stats *stats);

void ccdyn_esdirk_free(ccdyn_esdirk *e);

#endif
