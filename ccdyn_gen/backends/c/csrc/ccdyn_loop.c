/*
 * ccdyn_loop: the compiled simulation loop's driver, whatever integrator runs (the entry
 * points and their contract: ccdyn_cvode.h; the integrator interface: ccdyn_loop.h).
 * The run, the right-hand side and derivative terms with the callbacks into Python, the
 * output loop, the events, the statistics, the interrupt flag. Hand-written, not generated.
 */
#if defined(__unix__) || defined(__APPLE__)
#define _POSIX_C_SOURCE 200809L   /* sigaction (ccdyn_cvode_catch_sigint) */
#include <signal.h>
#define CCDYN_HAVE_SIGACTION 1
#endif
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ccdyn.h"
#include "ccdyn_cvode.h"
#include "ccdyn_derivatives.h"
#include "ccdyn_loop.h"

void ccdyn_loop_message(ccdyn_cvode *run, const char *text)
{
    snprintf(run->message, sizeof run->message, "%s", text);
}

int ccdyn_loop_option(ccdyn_cvode *run, int slot, double lo, double hi, int whole,
                      double *value)
{
    const double v = run->options[slot];
    if (v >= lo && v <= hi && (!whole || v == floor(v))) {
        *value = v;
        return 0;
    }
    snprintf(run->message, sizeof run->message, "%s = %g must be %s in [%g, %g]",
             run->integrator->option_names[slot], v, whole ? "a whole number" : "a number",
             lo, hi);
    return -1;
}

/* the integrator of a method, or NULL */
static const ccdyn_integrator *integrator_of(int method)
{
    if (method == CCDYN_CVODE_ADAMS || method == CCDYN_CVODE_BDF) return &ccdyn_cvode_integrator;
    if (method == CCDYN_CVODE_ESDIRK || method == CCDYN_CVODE_ESDIRK4)
        return &ccdyn_esdirk_integrator;
    return NULL;
}

int ccdyn_cvode_options(int method, const char **names, int size)
{
    const ccdyn_integrator *integrator = integrator_of(method);
    if (!integrator) return -1;
    for (int k = 0; k < integrator->n_options && k < size; ++k)
        names[k] = integrator->option_names[k];
    return integrator->n_options;
}

double *ccdyn_loop_doubles(const double *src, int count)
{
    double *dst = (double *)malloc((size_t)(count > 0 ? count : 1) * sizeof(double));
    if (dst && src && count > 0) memcpy(dst, src, (size_t)count * sizeof(double));
    return dst;
}

/* 1 (and the run's status CCDYN_RUN_INTERRUPTED) once the run's interrupt flag is set */
static int interrupted(ccdyn_cvode *run, double t)
{
    if (!run->interrupt || !*run->interrupt) return 0;
    run->status = CCDYN_RUN_INTERRUPTED;
    run->t_failure = t;
    return 1;
}

/* the first failing evaluation's ccdyn status (and time) is kept: -1 */
static int dynamics_failed(ccdyn_cvode *run, double t, int status)
{
    if (run->dynamics_status == 0) {
        run->dynamics_status = status;
        run->t_failure = t;
    }
    return -1;
}

/* the inputs of the dynamics at (t, y): the actuation (*tau), the loads (run->ext_buf and
   the base pose in run->p when run->has_loads) and the generalized forces at stations and
   from the callback (*gen, NULL: none); 0, or -1 with the run's status set */
static int loop_inputs(ccdyn_cvode *run, double t, const double *y, const double **tau,
                       const double **gen)
{
    const int n = run->n;
    int status;
    if (interrupted(run, t)) return -1;
    *tau = run->tau;
    if (run->actuation) {
        if (run->actuation(t, y, y + n, run->tau_buf, run->user_data) != 0) {
            run->status = CCDYN_RUN_ACTUATION_FAILED;
            run->t_failure = t;
            return -1;
        }
        *tau = run->tau_buf;
    }
    if (run->has_loads) {
        /* constant values first; the callback overwrites what it changes */
        memcpy(run->ext_buf, run->ext, sizeof run->ext);
        memcpy(run->p + 3, run->pose, sizeof run->pose);
        if (run->loads
            && run->loads(t, y, y + n, run->p + 3, run->ext_buf, run->loads_data) != 0) {
            run->status = CCDYN_RUN_LOADS_FAILED;
            run->t_failure = t;
            return -1;
        }
    }
    *gen = NULL;
    if (run->gen) {   /* after the base pose: the stations move with the base */
        status = ccdyn_loop_generalized_force(run, t, y, run->gen);
        if (status != CCDYN_OK) return status == 1 ? -1 : dynamics_failed(run, t, status);
        *gen = run->gen;
    }
    return 0;
}

/* an evaluation's status: 0, or -1 after the first failing one, which ends the run
   (unrecoverable: the integrator returns at once and keeps the last accepted step), as
   simulate's solve_ivp path does */
static int evaluated(ccdyn_cvode *run, double t, int status)
{
    run->dynamics_calls++;
    if (status == CCDYN_OK) return 0;
    if (run->dynamics_status == 0) {
        run->dynamics_status = status;
        run->t_failure = t;
    }
    return -1;
}

int ccdyn_loop_rhs(double t, const double *y, double *ydot, void *user_data)
{
    ccdyn_cvode *run = (ccdyn_cvode *)user_data;
    const int n = run->n;
    const double *tau, *gen;
    if (loop_inputs(run, t, y, &tau, &gen) != 0) return -1;
    memcpy(ydot, y + n, (size_t)n * sizeof(double));
    return evaluated(run, t, ccdyn_forward_dynamics_gen(
        run->n_segments, 1, run->fd_method, y, y + n, tau,
        run->has_loads ? run->ext_buf : NULL, gen, run->p, run->work, ydot + n));
}

/* the ESDIRK's Newton iteration (ccdyn_esdirk_set_residual): the residual of the equations
   of motion at the acceleration qdd, ID(q, qd, qdd) - J_act^T tau - gen, with the inputs of
   ccdyn_loop_rhs; a failure ends the run as there */
int ccdyn_loop_residual(double t, const double *y, const double *qdd, double *res,
                        void *user_data)
{
    ccdyn_cvode *run = (ccdyn_cvode *)user_data;
    const double *tau, *gen;
    if (loop_inputs(run, t, y, &tau, &gen) != 0) return -1;
    return evaluated(run, t, ccdyn_dynamics_residual_gen(
        run->n_segments, 1, y, y + run->n, qdd, tau, run->has_loads ? run->ext_buf : NULL,
        gen, run->p, run->work, res));
}

static int derivatives_failed(ccdyn_cvode *run, double t, int status)
{
    if (run->dynamics_status == 0) {
        run->dynamics_status = status;
        run->t_failure = t;
    }
    return -1;
}

/* J = d[qd; qdd]/d[q; qd] = [[0, I], [dqdd/dq, dqdd/dqd]] (dense, column-major), from the
   analytic forward-dynamics derivatives at the run's constant tau (fixed base, no wrench) */
int ccdyn_loop_jacobian(double t, const double *y, double *a, ccdyn_cvode *run)
{
    const int n = run->n, m = 2 * n;
    const double *dq = run->dfull, *dqd = run->dfull + (size_t)n * n;
    int status;
    if (interrupted(run, t)) return -1;
    /* exact with constant loads (the Python side allows "analytic" only then): run->ext;
       station loads and contact add their derivatives (station_derivatives) */
    status = ccdyn_loop_has_stations(run)
        ? ccdyn_loop_station_derivatives(run, y)
        : ccdyn_loop_forward_dynamics_derivatives(run->n_segments, y, y + n, run->tau,
                                                  run->ext, run->p, run->dwork, run->dfull);
    run->derivative_calls++;
    if (status != CCDYN_OK) return derivatives_failed(run, t, status);
    memset(a, 0, (size_t)m * (size_t)m * sizeof(double));
    for (int r = 0; r < n; ++r) a[(size_t)(n + r) * m + r] = 1.0;   /* d qdot_r / d qd_r */
    for (int c = 0; c < n; ++c)
        for (int r = 0; r < n; ++r) {
            a[(size_t)c * m + n + r] = dq[(size_t)r * n + c];          /* d qdd_r / d q_c */
            a[(size_t)(n + c) * m + n + r] = dqd[(size_t)r * n + c];   /* d qdd_r / d qd_c */
        }
    return 0;
}

/* K, C, H of the derivatives at (t, y) (ccdyn_forward_dynamics_terms_ext, no solves with
   H) into terms, column-major: the block solve's loops run down columns */
int ccdyn_loop_terms(double t, const double *y, double *terms, void *user_data)
{
    ccdyn_cvode *run = (ccdyn_cvode *)user_data;
    const int n = run->n;
    int status;
    if (interrupted(run, t)) return -1;
    /* with station loads or contact, the terms with them and their derivatives */
    status = ccdyn_loop_has_stations(run)
        ? ccdyn_loop_station_terms(run, y, run->dfull)
        : ccdyn_forward_dynamics_terms_ext(run->n_segments, 1, y, y + n, run->tau, run->ext,
                                           run->p, run->dwork, run->dfull);
    run->derivative_calls++;
    if (status != CCDYN_OK) return derivatives_failed(run, t, status);
    for (int k = 0; k < 3; ++k) {
        const double *src = run->dfull + (size_t)k * n * n;
        double *dst = terms + (size_t)k * n * n;
        for (int r = 0; r < n; ++r)
            for (int c = 0; c < n; ++c) dst[(size_t)c * n + r] = src[(size_t)r * n + c];
    }
    return 0;
}

void ccdyn_cvode_free(ccdyn_cvode *run)
{
    if (!run) return;
    if (run->integrator) run->integrator->free(run);
    free(run->p); free(run->work); free(run->tau); free(run->tau_buf);
    free(run->root_threshold); free(run->root_index); free(run->atol); free(run->y);
    free(run->y0); free(run->y_end); free(run->dwork); free(run->dout); free(run->dfull);
    free(run->options);
    free(run->station_index); free(run->station_body); free(run->station_x);
    free(run->station_wrench); free(run->station_work); free(run->gen); free(run->gen_buf);
    free(run->gen_scratch);
    ccdyn_loop_free_contact(run);
    free(run);
}

static ccdyn_cvode *fail_create(ccdyn_cvode *run, const char *why, char *message, int size)
{
    if (message && size > 0) {
        if (run && run->message[0])
            snprintf(message, (size_t)size, "%s: %s", why, run->message);
        else
            snprintf(message, (size_t)size, "%s", why);
    }
    ccdyn_cvode_free(run);
    return NULL;
}

ccdyn_cvode *ccdyn_cvode_create(int n_segments, int fd_method, const double *p, int p_size,
                                int method, double rtol, const double *atol, int n_options,
                                const double *options, int n_roots, const int *root_index,
                                const double *root_threshold, double t0, const double *y0,
                                double t_stop, const double *tau, ccdyn_actuation_fn actuation,
                                void *user_data, char *message, int message_size)
{
    ccdyn_cvode *run;
    const ccdyn_integrator *integrator;
    const char *why;
    int n, work_size;
    if (n_segments < 1 || ccdyn_n_dof(n_segments) <= 0)
        return fail_create(NULL, "n_segments must be >= 1", message, message_size);
    if (p_size != ccdyn_param_size(n_segments))
        return fail_create(NULL, "the parameter vector has the wrong size for this library",
                           message, message_size);
    integrator = integrator_of(method);
    if (!integrator)
        return fail_create(NULL, "method must be CCDYN_CVODE_ADAMS, CCDYN_CVODE_BDF, "
                           "CCDYN_CVODE_ESDIRK or CCDYN_CVODE_ESDIRK4", message, message_size);
    if (!(rtol > 0) || !(rtol < HUGE_VAL))
        return fail_create(NULL, "rtol must be positive and finite", message, message_size);
    if (n_options != integrator->n_options || (n_options > 0 && !options)) {
        char why[128];
        snprintf(why, sizeof why, "the %s method takes %d options (ccdyn_cvode_options), got %d",
                 integrator->name, integrator->n_options, n_options);
        return fail_create(NULL, why, message, message_size);
    }
    if (!p || !atol || !y0 || (!tau && !actuation) || n_roots < 0
        || (n_roots > 0 && (!root_index || !root_threshold)) || !(t_stop > t0))
        return fail_create(NULL, "bad arguments", message, message_size);
    n = ccdyn_n_dof(n_segments);
    for (int k = 0; k < n_roots; ++k)
        if (root_index[k] < 0 || root_index[k] >= 2 * n)
            return fail_create(NULL, "root_index out of range", message, message_size);
    for (int k = 0; k < 2 * n; ++k)
        if (!(atol[k] >= 0) || !(atol[k] < HUGE_VAL))
            return fail_create(NULL, "atol must be >= 0 and finite", message, message_size);

    run = (ccdyn_cvode *)calloc(1, sizeof *run);
    if (!run) return fail_create(NULL, "out of memory", message, message_size);
    run->n_segments = n_segments;
    run->n = n;
    run->fd_method = fd_method;
    run->method = method;
    run->rtol = rtol;
    run->t0 = t0;
    run->t_stop = t_stop;
    run->t_end = t0;
    run->event = -1;
    run->n_roots = n_roots;
    run->jacobian = CCDYN_JACOBIAN_DIFFERENCE;
    run->actuation = actuation;
    run->user_data = user_data;
    work_size = ccdyn_work_size(n_segments);
    run->p = ccdyn_loop_doubles(p, p_size);
    run->work = ccdyn_loop_doubles(NULL, work_size);
    run->tau = ccdyn_loop_doubles(tau, tau ? n : 0);
    run->tau_buf = ccdyn_loop_doubles(NULL, n);
    run->atol = ccdyn_loop_doubles(atol, 2 * n);
    run->y = ccdyn_loop_doubles(y0, 2 * n);
    run->y0 = ccdyn_loop_doubles(y0, 2 * n);
    run->y_end = ccdyn_loop_doubles(y0, 2 * n);
    run->root_threshold = ccdyn_loop_doubles(root_threshold, n_roots);
    run->root_index = (int *)malloc((size_t)(n_roots > 0 ? n_roots : 1) * sizeof(int));
    run->n_options = n_options;
    run->options = ccdyn_loop_doubles(options, n_options);
    if (!run->options || !run->p || !run->work || !run->tau || !run->tau_buf || !run->atol
        || !run->y || !run->y0 || !run->y_end || !run->root_threshold || !run->root_index)
        return fail_create(run, "out of memory", message, message_size);
    if (n_roots > 0) memcpy(run->root_index, root_index, (size_t)n_roots * sizeof(int));
    memcpy(run->pose, p + 3, sizeof run->pose);
    run->integrator = integrator;
    why = integrator->create(run);
    if (why) return fail_create(run, why, message, message_size);
    ccdyn_loop_message(run, "running");
    return run;
}

int ccdyn_cvode_set_loads(ccdyn_cvode *run, const double *ext, ccdyn_loads_fn loads,
                          void *user_data)
{
    if (run->started || run->status != CCDYN_RUN_OK) {
        ccdyn_loop_message(run, "ccdyn_cvode_set_loads: call it before the first "
                           "ccdyn_cvode_advance");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (run->jacobian == CCDYN_JACOBIAN_ANALYTIC) {
        ccdyn_loop_message(run, "ccdyn_cvode_set_loads: the analytic Jacobian takes no loads");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (ext) memcpy(run->ext, ext, sizeof run->ext);
    else memset(run->ext, 0, sizeof run->ext);
    run->loads = loads;
    run->loads_data = user_data;
    run->has_loads = 1;
    return 0;
}

int ccdyn_cvode_set_jacobian(ccdyn_cvode *run, int kind)
{
    if (run->started || run->status != CCDYN_RUN_OK) {
        ccdyn_loop_message(run, "ccdyn_cvode_set_jacobian: call it before the first "
                           "ccdyn_cvode_advance");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (kind != CCDYN_JACOBIAN_DIFFERENCE && kind != CCDYN_JACOBIAN_ANALYTIC) {
        ccdyn_loop_message(run, "ccdyn_cvode_set_jacobian: unknown kind");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (kind == CCDYN_JACOBIAN_ANALYTIC) {
        if (run->actuation || run->loads || run->generalized_force) {
            ccdyn_loop_message(run, "the analytic Jacobian needs a constant actuation and "
                               "constant (or no) loads, and no generalized-force callback");
            return CCDYN_RUN_BAD_ARGUMENT;
        }
        if (!run->dwork) {
            const int n = run->n;
            run->dwork = ccdyn_loop_doubles(NULL, ccdyn_derivatives_work_size(run->n_segments));
            run->dout = ccdyn_loop_doubles(NULL, 3 * n * n);
            run->dfull = ccdyn_loop_doubles(NULL, 3 * n * n);
            if (!run->dwork || !run->dout || !run->dfull) {
                ccdyn_loop_message(run, "out of memory");
                return CCDYN_RUN_BAD_ARGUMENT;
            }
        }
    }
    if (run->integrator->set_jacobian(run, kind) != 0) return CCDYN_RUN_BAD_ARGUMENT;
    run->jacobian = kind;
    return 0;
}

int ccdyn_cvode_set_interrupt(ccdyn_cvode *run, const volatile int *flag)
{
    run->interrupt = flag;
    return 0;
}

#ifdef CCDYN_HAVE_SIGACTION
/* the flag SIGINT sets while ccdyn_cvode_catch_sigint holds it, and the handler it replaced */
static volatile int *volatile sigint_flag = NULL;
static struct sigaction sigint_previous;

static void sigint_caught(int signal_number)
{
    (void)signal_number;
    if (sigint_flag) *sigint_flag = 1;
}

int ccdyn_cvode_catch_sigint(volatile int *flag)
{
    if (flag) {
        struct sigaction action;
        if (sigint_flag) return 0;   /* held already (a run inside a callback of a run) */
        memset(&action, 0, sizeof action);
        action.sa_handler = sigint_caught;
        sigemptyset(&action.sa_mask);
        action.sa_flags = SA_RESTART;
        sigint_flag = flag;
        if (sigaction(SIGINT, &action, &sigint_previous) != 0) {
            sigint_flag = NULL;
            return 0;
        }
        return 1;
    }
    if (!sigint_flag) return 0;
    sigaction(SIGINT, &sigint_previous, NULL);
    sigint_flag = NULL;
    return 1;
}
#else   /* no sigaction: the caller keeps its helper thread */
int ccdyn_cvode_catch_sigint(volatile int *flag) { (void)flag; return 0; }
#endif

int ccdyn_cvode_block_newton(const ccdyn_cvode *run)
{
    return run->block_solver;
}

int ccdyn_cvode_evaluate(ccdyn_cvode *run, double t, const double *y, double *ydot,
                         double *jac)
{
    const int m = 2 * run->n;
    const int saved_status = run->status, saved_dynamics = run->dynamics_status;
    const double saved_t_failure = run->t_failure;
    double *f = NULL, *a = NULL;
    int result = 0;
    if (jac && run->jacobian != CCDYN_JACOBIAN_ANALYTIC) {
        ccdyn_loop_message(run, "ccdyn_cvode_evaluate: jac needs the analytic Jacobian");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    f = ccdyn_loop_doubles(NULL, m);
    a = jac ? ccdyn_loop_doubles(NULL, m * m) : NULL;
    if (!f || (jac && !a)) {
        ccdyn_loop_message(run, "ccdyn_cvode_evaluate: out of memory");
        result = CCDYN_RUN_BAD_ARGUMENT;
        goto done;
    }
    run->status = CCDYN_RUN_OK;
    run->dynamics_status = 0;
    if (ccdyn_loop_rhs(t, y, f, run) != 0 || (jac && ccdyn_loop_jacobian(t, y, a, run) != 0)) {
        result = run->status != CCDYN_RUN_OK ? run->status : CCDYN_RUN_DYNAMICS_FAILED;
        if (result == CCDYN_RUN_DYNAMICS_FAILED)
            snprintf(run->message, sizeof run->message,
                     "the forward dynamics (or its derivatives) returned %d at t = %.17g",
                     run->dynamics_status, t);
        goto done;
    }
    memcpy(ydot, f, (size_t)m * sizeof(double));
    if (jac)
        for (int r = 0; r < m; ++r)
            for (int col = 0; col < m; ++col) jac[(size_t)r * m + col] = a[(size_t)col * m + r];
done:
    run->status = saved_status;
    run->dynamics_status = saved_dynamics;
    run->t_failure = saved_t_failure;
    free(f);
    free(a);
    return result;
}

void ccdyn_cvode_stats(const ccdyn_cvode *run, double *stats)
{
    for (int k = 0; k < CCDYN_STAT_COUNT; ++k) stats[k] = 0.0;
    stats[CCDYN_STAT_T_CURRENT] = run->t0;
    run->integrator->stats(run, stats);
    stats[CCDYN_STAT_DYNAMICS_CALLS] = (double)run->dynamics_calls;
    stats[CCDYN_STAT_DERIVATIVE_CALLS] = (double)run->derivative_calls;
}

/* A failure of the actuation or loads callback or of the dynamics ends a run whatever the
   integrator: 1 (run->status and the message set), or 0 when none failed */
static int callback_failed(ccdyn_cvode *run)
{
    if (run->status == CCDYN_RUN_INTERRUPTED) {
        ccdyn_loop_message(run, "interrupted");
        return 1;
    }
    if (run->status == CCDYN_RUN_ACTUATION_FAILED) {
        ccdyn_loop_message(run, "the actuation callback failed");
        return 1;
    }
    if (run->status == CCDYN_RUN_LOADS_FAILED) {
        ccdyn_loop_message(run, "the loads callback failed");
        return 1;
    }
    if (run->status == CCDYN_RUN_GENERALIZED_FORCE_FAILED) {
        ccdyn_loop_message(run, "the generalized-force callback failed");
        return 1;
    }
    if (run->dynamics_status != 0) {
        snprintf(run->message, sizeof run->message,
                 "the forward dynamics (or its derivatives) returned %d at t = %.17g",
                 run->dynamics_status, run->t_failure);
        run->status = CCDYN_RUN_DYNAMICS_FAILED;
        return 1;
    }
    return 0;
}

/* Record why the run stopped after the integrator's advance returned step (root or
   failure); returns the run status. */
static int stopped(ccdyn_cvode *run, int step, double tret)
{
    const int m = 2 * run->n;
    if (step == CCDYN_STEP_ROOT) {   /* run->y holds the state at the event */
        run->event = run->integrator->event(run);
        run->t_end = tret;
        memcpy(run->y_end, run->y, (size_t)m * sizeof(double));
        ccdyn_loop_message(run, "terminal event");
        return run->status = CCDYN_RUN_EVENT;
    }
    /* a failure: keep the last accepted step */
    if (!run->integrator->current(run, &run->t_end, run->y_end)) {
        run->t_end = run->t0;
        memcpy(run->y_end, run->y0, (size_t)m * sizeof(double));
    }
    if (callback_failed(run)) return run->status;
    return run->status = run->integrator->failed(run);
}

int ccdyn_cvode_advance(ccdyn_cvode *run, double t_target, int n_out, const double *t_out,
                        double *y_out, int *n_written)
{
    const int m = 2 * run->n;
    double tret = run->t0;
    int step, k;
    *n_written = 0;
    if (run->status != CCDYN_RUN_OK) return run->status;
    if (t_target > run->t_stop) t_target = run->t_stop;
    for (k = 0; k < n_out; ++k) {
        const double tk = t_out[k];
        if (tk > t_target || tk < run->t0) {
            ccdyn_loop_message(run, "output times must lie in [t0, t_target] and increase");
            return run->status = CCDYN_RUN_BAD_ARGUMENT;
        }
        if (tk == run->t0 && !run->started) {
            memcpy(y_out + (size_t)k * m, run->y0, (size_t)m * sizeof(double));
        } else {
            step = run->integrator->advance(run, tk, &tret);
            if (step != CCDYN_STEP_REACHED) return stopped(run, step, tret);
            memcpy(y_out + (size_t)k * m, run->y, (size_t)m * sizeof(double));
            run->t_end = tret;
        }
        *n_written = k + 1;
    }
    if (n_out == 0 || t_out[n_out - 1] < t_target) {
        step = run->integrator->advance(run, t_target, &tret);
        if (step != CCDYN_STEP_REACHED) return stopped(run, step, tret);
        run->t_end = tret;
    }
    return CCDYN_RUN_OK;
}

/* ---- the stepper --------------------------------------------------------------------- */

int ccdyn_cvode_set_stop_time(ccdyn_cvode *run, double t_stop)
{
    if (run->status != CCDYN_RUN_OK) return run->status;
    if (!(t_stop > run->t_end) || !(t_stop < HUGE_VAL)) {
        snprintf(run->message, sizeof run->message,
                 "ccdyn_cvode_set_stop_time: t_stop = %.17g must be finite and after the time "
                 "the run reached, %.17g", t_stop, run->t_end);
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (run->integrator->set_stop(run, t_stop) != 0) return CCDYN_RUN_BAD_ARGUMENT;
    run->t_stop = t_stop;
    return CCDYN_RUN_OK;
}

static int all_finite(const double *v, int count)
{
    for (int k = 0; k < count; ++k)
        if (!(v[k] - v[k] == 0.0)) return 0;
    return 1;
}

int ccdyn_cvode_set_actuation(ccdyn_cvode *run, const double *tau, const double *ext)
{
    const int n = run->n;
    int changed = 0;
    if (run->status != CCDYN_RUN_OK) return run->status;
    if ((tau && run->actuation) || (ext && run->loads)) {
        ccdyn_loop_message(run, "ccdyn_cvode_set_actuation: the run takes its actuation or "
                           "loads from a callback");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if ((tau && !all_finite(tau, n)) || (ext && !all_finite(ext, CCDYN_EXT_SIZE))) {
        ccdyn_loop_message(run, "ccdyn_cvode_set_actuation: tau and ext must be finite");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (tau && memcmp(run->tau, tau, (size_t)n * sizeof(double)) != 0) {
        memcpy(run->tau, tau, (size_t)n * sizeof(double));
        changed = 1;
    }
    if (ext && (!run->has_loads || memcmp(run->ext, ext, sizeof run->ext) != 0)) {
        memcpy(run->ext, ext, sizeof run->ext);
        run->has_loads = 1;
        changed = 1;
    }
    if (changed && run->started) run->integrator->input_changed(run);
    return CCDYN_RUN_OK;
}

int ccdyn_cvode_step_batch(ccdyn_cvode *const *runs, int n_runs, const double *t_target,
                           const double *tau, const double *ext, double *y_out, int *status)
{
    int failed = 0;
    if (n_runs < 0 || (n_runs > 0 && (!runs || !t_target || !y_out || !status))) return -1;
    for (int b = 0; b < n_runs; ++b) {
        ccdyn_cvode *run = runs[b];
        int s, written = 0;
        if (!run || run->n != runs[0]->n) {
            status[b] = CCDYN_RUN_BAD_ARGUMENT;
            ++failed;
            continue;
        }
        {
            const int n = run->n, m = 2 * n;
            double *y = y_out + (size_t)b * m;
            s = ccdyn_cvode_set_actuation(run, tau ? tau + (size_t)b * n : NULL,
                                          ext ? ext + (size_t)b * CCDYN_EXT_SIZE : NULL);
            if (s == CCDYN_RUN_OK) s = ccdyn_cvode_set_stop_time(run, t_target[b]);
            if (s == CCDYN_RUN_OK) s = ccdyn_cvode_advance(run, t_target[b], 1, t_target + b,
                                                           y, &written);
            if (s != CCDYN_RUN_OK) {   /* where it stopped (or its last state) */
                double t_end, t_failure;
                int event, dynamics_status;
                ccdyn_cvode_stop(run, &t_end, y, &event, &dynamics_status, &t_failure);
                ++failed;
            }
            status[b] = s;
        }
    }
    return failed;
}

/* (theta, r, phi) and their rates of bending-chart states (tx, ty, L per segment) */
static void paper_rows(int n, const double *y, double *out)
{
    for (int i = 0; i < n; i += 3) {
        const double tx = y[i], ty = y[i + 1], L = y[i + 2];
        const double dtx = y[n + i], dty = y[n + i + 1], dL = y[n + i + 2];
        const double theta2 = tx * tx + ty * ty;
        double theta, dtheta;
        if (!(theta2 > 0.0)) {   /* straight: no paper-chart state */
            for (int k = 0; k < 2 * n; ++k) out[k] = NAN;
            return;
        }
        theta = sqrt(theta2);
        dtheta = (tx * dtx + ty * dty) / theta;
        out[i] = theta;
        out[i + 1] = L / theta;
        out[i + 2] = atan2(ty, tx);
        out[n + i] = dtheta;
        out[n + i + 1] = (dL * theta - L * dtheta) / theta2;
        out[n + i + 2] = (tx * dty - ty * dtx) / theta2;
    }
}

int ccdyn_cvode_step_one(ccdyn_cvode *run, double t_target, const double *tau, double *y_out,
                         double *paper_out)
{
    int s = ccdyn_cvode_set_actuation(run, tau, NULL), written = 0;
    if (s != CCDYN_RUN_OK) return s;   /* refused (or stopped before): nothing stepped */
    s = ccdyn_cvode_set_stop_time(run, t_target);
    if (s == CCDYN_RUN_OK) s = ccdyn_cvode_advance(run, t_target, 1, &t_target, y_out, &written);
    if (s != CCDYN_RUN_OK) {   /* where it stopped (or its last state) */
        double t_end, t_failure;
        int event, dynamics_status;
        ccdyn_cvode_stop(run, &t_end, y_out, &event, &dynamics_status, &t_failure);
        return s;
    }
    if (paper_out) paper_rows(run->n, y_out, paper_out);
    return CCDYN_RUN_OK;
}

int ccdyn_cvode_stop(const ccdyn_cvode *run, double *t, double *y, int *event,
                     int *dynamics_status, double *t_failure)
{
    *t = run->t_end;
    memcpy(y, run->y_end, (size_t)(2 * run->n) * sizeof(double));
    *event = run->status == CCDYN_RUN_EVENT ? run->event : -1;
    *dynamics_status = run->dynamics_status;
    *t_failure = run->t_failure;
    return run->status;
}

const char *ccdyn_cvode_message(const ccdyn_cvode *run)
{
    return run->message;
}
