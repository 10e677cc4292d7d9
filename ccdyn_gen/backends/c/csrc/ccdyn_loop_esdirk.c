/*
 * ccdyn_loop_esdirk: the loop's own ESDIRK3(2)4L[2]SA, or ESDIRK4(3)6L[2]SA for
 * CCDYN_CVODE_ESDIRK4 (ccdyn_esdirk.c), as an integrator of
 * the compiled simulation loop (ccdyn_esdirk_integrator, the interface in ccdyn_loop.h; the
 * driver is ccdyn_loop.c). It needs the Newton solver and the analytic Jacobian, and always
 * solves Newton's systems by blocks from the driver's derivative terms (ccdyn_loop_terms).
 * Hand-written, not generated.
 */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ccdyn_cvode.h"
#include "ccdyn_esdirk.h"
#include "ccdyn_loop.h"

/* ---- the ESDIRK's options -------------------------------------------------------------------
 * Their entries of ccdyn_cvode_create's options, named as OPTIONS in
 * ccdyn_gen/simulation/solvers/esdirk.py, which fills them by these names (its checks and
 * defaults are there; esdirk_create checks them again here). A new option: its name here and
 * its use in this file, and its entry in OPTIONS (tests/test_integrator_options.py compares
 * the two lists). */
enum { OPT_NONLINEAR, OPT_MAX_STEPS, OPT_FIRST_STEP, OPT_MAX_STEP, OPT_LINEAR_SOLVER,
       N_OPTIONS };
static const char *const option_names[N_OPTIONS] = {
    [OPT_NONLINEAR] = "nonlinear",          /* CCDYN_CVODE_NEWTON only */
    [OPT_MAX_STEPS] = "max_steps",          /* budget of steps for the run (0: no limit) */
    [OPT_FIRST_STEP] = "first_step",        /* s (0: the integrator's estimate) */
    [OPT_MAX_STEP] = "max_step",            /* s (0: no limit) */
    [OPT_LINEAR_SOLVER] = "linear_solver",  /* CCDYN_LINEAR_BLOCK only */
};

/* the integrator's state (run->state) */
typedef struct {
    ccdyn_esdirk *e;   /* made at the first advance, once the Jacobian is set */
    int flag;          /* ccdyn_esdirk_advance's flag of the failed call */
    long max_steps;    /* the options, checked */
    double first_step, max_step;
} esdirk_state;

#define STATE(run) ((esdirk_state *)(run)->state)

static const char *esdirk_create(ccdyn_cvode *run)
{
    double v[N_OPTIONS];
    esdirk_state *s;
    if (ccdyn_loop_option(run, OPT_NONLINEAR, CCDYN_CVODE_NEWTON, CCDYN_CVODE_NEWTON, 1,
                          v + OPT_NONLINEAR)
        || ccdyn_loop_option(run, OPT_LINEAR_SOLVER, CCDYN_LINEAR_BLOCK, CCDYN_LINEAR_BLOCK, 1,
                             v + OPT_LINEAR_SOLVER))
        return "CCDYN_CVODE_ESDIRK needs the Newton solver by blocks";
    if (ccdyn_loop_option(run, OPT_MAX_STEPS, 0, (double)LONG_MAX / 2, 1, v + OPT_MAX_STEPS)
        || ccdyn_loop_option(run, OPT_FIRST_STEP, 0, DBL_MAX, 0, v + OPT_FIRST_STEP)
        || ccdyn_loop_option(run, OPT_MAX_STEP, 0, DBL_MAX, 0, v + OPT_MAX_STEP))
        return "bad integrator option";
    for (int k = 0; k < 2 * run->n; ++k)
        if (!(run->atol[k] > 0)) return "atol must be > 0";
    s = (esdirk_state *)calloc(1, sizeof *s);
    if (!s) return "out of memory";
    s->max_steps = (long)v[OPT_MAX_STEPS];
    s->first_step = v[OPT_FIRST_STEP];
    s->max_step = v[OPT_MAX_STEP];
    run->state = s;
    return NULL;
}

static int esdirk_set_jacobian(ccdyn_cvode *run, int kind)
{
    if (kind != CCDYN_JACOBIAN_ANALYTIC) {
        ccdyn_loop_message(run, "CCDYN_CVODE_ESDIRK needs the analytic Jacobian");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    run->block_solver = 1;   /* solves by blocks, from its own terms */
    return 0;
}

/* One ccdyn_esdirk_advance towards tout into run->y, the integrator made on the first call */
static int esdirk_advance(ccdyn_cvode *run, double tout, double *tret)
{
    esdirk_state *s = STATE(run);
    int flag;
    if (!s->e) {
        if (run->jacobian != CCDYN_JACOBIAN_ANALYTIC) {
            ccdyn_loop_message(run, "CCDYN_CVODE_ESDIRK needs the analytic Jacobian "
                               "(ccdyn_cvode_set_jacobian)");
            s->flag = CCDYN_ESDIRK_STEP_TOO_SMALL;
            return CCDYN_STEP_FAILED;
        }
        run->started = 1;
        s->e = ccdyn_esdirk_create(
            run->n, run->t0, run->y0, run->t_stop, run->rtol, run->atol, s->first_step,
            s->max_step, s->max_steps, run->n_roots, run->root_index, run->root_threshold,
            ccdyn_loop_rhs, ccdyn_loop_terms, run);
        if (!s->e) {
            ccdyn_loop_message(run, "out of memory");
            s->flag = CCDYN_ESDIRK_STEP_TOO_SMALL;
            return CCDYN_STEP_FAILED;
        }
        if (run->method == CCDYN_CVODE_ESDIRK4) ccdyn_esdirk_set_order(s->e, 4);
        if (run->n_contact > 0) ccdyn_esdirk_set_newton_iters(s->e, 8);
        /* Newton on the residual of the equations of motion: inverse dynamics in place of
           forward dynamics at every iteration (ccdyn_esdirk.h). Not in the paper chart,
           whose H is singular at straight: there the forward dynamics' failure (H not
           positive definite) is what stops a run that goes there, which the residual, without
           H, would not see */
        if (run->p[CCDYN_P_CHART] != CCDYN_CHART_PAPER)
            ccdyn_esdirk_set_residual(s->e, ccdyn_loop_residual);
    }
    flag = ccdyn_esdirk_advance(s->e, tout, run->y, tret);
    if (flag == CCDYN_ESDIRK_ROOT) return CCDYN_STEP_ROOT;
    if (flag < 0) {
        s->flag = flag;
        return CCDYN_STEP_FAILED;
    }
    return CCDYN_STEP_REACHED;
}

static int esdirk_current(ccdyn_cvode *run, double *t, double *y)
{
    if (!STATE(run)->e) return 0;
    ccdyn_esdirk_current(STATE(run)->e, t, y);
    return 1;
}

static int esdirk_event(ccdyn_cvode *run)
{
    return ccdyn_esdirk_event(STATE(run)->e);
}

static int esdirk_failed(ccdyn_cvode *run)
{
    esdirk_state *s = STATE(run);
    if (!s->e) return CCDYN_RUN_BAD_ARGUMENT;   /* not made: the message says why */
    if (s->flag == CCDYN_ESDIRK_TOO_MUCH_WORK)
        snprintf(run->message, sizeof run->message, "reached max_steps = %ld steps",
                 s->max_steps);
    else
        snprintf(run->message, sizeof run->message,
                 "the ESDIRK integrator failed at t = %.17g: error test or Newton failures "
                 "at the smallest step (flag %d)", run->t_end, s->flag);
    return CCDYN_RUN_SOLVER_FAILED;
}

static void esdirk_stats(const ccdyn_cvode *run, double *stats)
{
    ccdyn_esdirk_stats e;
    memset(&e, 0, sizeof e);
    e.t = run->t0;
    if (STATE(run)->e) ccdyn_esdirk_get_stats(STATE(run)->e, &e);
    stats[CCDYN_STAT_STEPS] = (double)e.steps;
    stats[CCDYN_STAT_RHS] = (double)e.rhs;
    stats[CCDYN_STAT_ERR_TEST_FAILS] = (double)e.error_test_failures;
    stats[CCDYN_STAT_NONLIN_ITERS] = (double)e.nonlinear_iterations;
    stats[CCDYN_STAT_NONLIN_FAILS] = (double)e.nonlinear_failures;
    stats[CCDYN_STAT_JAC_EVALS] = (double)e.jacobian_evaluations;
    stats[CCDYN_STAT_LIN_SETUPS] = (double)e.linear_setups;
    stats[CCDYN_STAT_ROOT_EVALS] = (double)e.root_evaluations;
    stats[CCDYN_STAT_LAST_ORDER] =
        e.steps > 0 ? (run->method == CCDYN_CVODE_ESDIRK4 ? 4 : 3) : 0;
    stats[CCDYN_STAT_LAST_STEP] = e.last_step;
    stats[CCDYN_STAT_T_CURRENT] = e.t;
    stats[CCDYN_STAT_NEWTON_COORDINATES] = e.newton_coordinates;
}

static void esdirk_free(ccdyn_cvode *run)
{
    if (!run->state) return;
    ccdyn_esdirk_free(STATE(run)->e);
    free(run->state);
    run->state = NULL;
}

/* the stepper's: before the first advance the create's t_stop is run->t_stop (the driver
   sets it) */
static int esdirk_set_stop(ccdyn_cvode *run, double t_stop)
{
    if (STATE(run)->e) ccdyn_esdirk_set_stop(STATE(run)->e, t_stop);
    return 0;
}

/* a one-step method: f at the current state again (the next step's explicit first stage);
   the step size carries over */
static void esdirk_input_changed(ccdyn_cvode *run)
{
    if (STATE(run)->e) ccdyn_esdirk_input_changed(STATE(run)->e);
}

const ccdyn_integrator ccdyn_esdirk_integrator = {
    "esdirk3", N_OPTIONS, option_names, esdirk_create, esdirk_set_jacobian, esdirk_advance,
    esdirk_current, esdirk_event, esdirk_failed, esdirk_stats, esdirk_free, esdirk_set_stop,
    esdirk_input_changed};
