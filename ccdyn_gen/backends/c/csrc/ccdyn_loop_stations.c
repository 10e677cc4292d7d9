/*
 * ccdyn_loop_stations: the compiled loop's generalized forces beyond the actuation and the
 * ext loads (ccdyn_cvode.h: ccdyn_cvode_set_station_loads, ccdyn_cvode_set_contact,
 * ccdyn_cvode_set_generalized_force): constant wrenches at stations along the backbone
 * (ccdyn_station_forces, ccdyn_kinematics.c), the contact with obstacles (ccdyn_contact.c)
 * and a callback, their sum added to the right-hand side (ccdyn_forward_dynamics_gen), and
 * the station loads' and the contact's derivatives for the analytic Jacobian. Hand-written,
 * not generated.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ccdyn.h"
#include "ccdyn_cvode.h"
#include "ccdyn_derivatives.h"
#include "ccdyn_loop.h"

/* the station loads' and the contact's generalized force at (q, qd) (n, into out;
   run->gen_scratch's first n doubles are free for the caller) */
static int station_forces(ccdyn_cvode *run, const double *q, const double *qd, double *out)
{
    int status = CCDYN_OK;
    if (run->n_station_loads == 0)
        memset(out, 0, (size_t)run->n * sizeof(double));
    else
        status = ccdyn_station_forces(run->n_segments, 1, run->n_station_loads, q,
                                      run->station_index, run->station_x, run->station_wrench,
                                      run->station_body, run->p, out, run->station_work);
    if (status != CCDYN_OK || run->n_contact == 0) return status;
    status = ccdyn_loop_contact_force(run, q, qd, run->contact_gen, NULL);
    if (status != CCDYN_OK) return status;
    for (int k = 0; k < run->n; ++k) out[k] += run->contact_gen[k];
    return CCDYN_OK;
}

/* gen = the station loads' + the callback's at (t, y): CCDYN_OK, a ccdyn status, or 1 when
   the callback failed (run->status says so) */
int ccdyn_loop_generalized_force(ccdyn_cvode *run, double t, const double *y, double *gen)
{
    const int n = run->n;
    const int status = station_forces(run, y, y + n, gen);
    if (status != CCDYN_OK) return status;
    if (run->generalized_force) {
        if (run->generalized_force(t, y, y + n, run->gen_buf, run->generalized_force_data)
            != 0) {
            run->status = CCDYN_RUN_GENERALIZED_FORCE_FAILED;
            run->t_failure = t;
            return 1;
        }
        for (int k = 0; k < n; ++k) gen[k] += run->gen_buf[k];
    }
    return CCDYN_OK;
}

static ccdyn_contact_spec spec_of(const ccdyn_cvode *run);

/* the station loads' generalized force at q into out (n) */
static int load_forces(ccdyn_cvode *run, const double *q, double *out)
{
    return ccdyn_station_forces(run->n_segments, 1, run->n_station_loads, q, run->station_index,
                                run->station_x, run->station_wrench, run->station_body, run->p,
                                out, run->station_work);
}

/* d (station loads' force) / dq added into dgen (n x n, row-major) at q, by central
   differences (one-sided where a step leaves the chart); scratch: run->gen_scratch's first
   4 n doubles */
static int add_differences(ccdyn_cvode *run, const double *q, double *dgen)
{
    const int n = run->n;
    double *qs = run->gen_scratch, *plus = qs + n, *minus = plus + n, *base = minus + n;
    int status = load_forces(run, q, base);
    if (status != CCDYN_OK) return status;
    memcpy(qs, q, (size_t)n * sizeof(double));
    for (int c = 0; c < n; ++c) {
        const double h = 6.0554544523933395e-06 * (fabs(q[c]) > 1.0 ? fabs(q[c]) : 1.0);
        double *hi = plus, *lo = minus, step = 2.0 * h;
        qs[c] = q[c] + h;
        if (load_forces(run, qs, plus) != CCDYN_OK) {
            hi = base;
            step = h;
        }
        qs[c] = q[c] - h;
        if (load_forces(run, qs, minus) != CCDYN_OK) {
            if (hi == base) return CCDYN_ERR_STATE;
            lo = base;
            step = h;
        }
        qs[c] = q[c];
        for (int r = 0; r < n; ++r) dgen[(size_t)r * n + c] += (hi[r] - lo[r]) / step;
    }
    return CCDYN_OK;
}

/* the station loads' and the contact's stiffness d gen / dq (n x n, row-major, into
   run->gen_scratch + 4 n) at y = [q, qd] (qd held); only these reach the analytic Jacobian:
   the callback refuses it. The station loads' by central differences of their generalized
   force (one-sided where a step leaves the chart); the contact's from ccdyn_contact_stiffness
   (the law's derivatives and the touching stations' Jacobians' derivative analytic) */
int ccdyn_loop_station_stiffness(ccdyn_cvode *run, const double *y, double **out)
{
    const int n = run->n;
    const double *q = y, *qd = y + n;
    double *dgen = run->gen_scratch + 4 * n;
    int status = CCDYN_OK;
    memset(dgen, 0, (size_t)n * n * sizeof(double));
    if (run->n_station_loads > 0) status = add_differences(run, q, dgen);
    if (status == CCDYN_OK && run->n_contact > 0) {
        const ccdyn_contact_spec all = spec_of(run);
        status = ccdyn_contact_stiffness(&all, run->n_segments, q, qd, run->p, dgen,
                                         run->contact_work);
    }
    if (status != CCDYN_OK) return status;
    *out = dgen;
    return CCDYN_OK;
}

/* X <- H^-1 X for H (n x n, row-major, overwritten by its Cholesky factor) and X (n x m,
   row-major): CCDYN_OK, or CCDYN_ERR_NOT_PD */
static int solve_spd(int n, double *H, int m, double *X)
{
    for (int j = 0; j < n; ++j) {
        double d = H[j * n + j];
        for (int k = 0; k < j; ++k) d -= H[j * n + k] * H[j * n + k];
        if (!(d > 0.0)) return CCDYN_ERR_NOT_PD;
        H[j * n + j] = d = sqrt(d);
        for (int i = j + 1; i < n; ++i) {
            double v = H[i * n + j];
            for (int k = 0; k < j; ++k) v -= H[i * n + k] * H[j * n + k];
            H[i * n + j] = v / d;
        }
    }
    for (int c = 0; c < m; ++c) {
        for (int i = 0; i < n; ++i) {
            double v = X[(size_t)i * m + c];
            for (int k = 0; k < i; ++k) v -= H[i * n + k] * X[(size_t)k * m + c];
            X[(size_t)i * m + c] = v / H[i * n + i];
        }
        for (int i = n - 1; i >= 0; --i) {
            double v = X[(size_t)i * m + c];
            for (int k = i + 1; k < n; ++k) v -= H[k * n + i] * X[(size_t)k * m + c];
            X[(size_t)i * m + c] = v / H[i * n + i];
        }
    }
    return CCDYN_OK;
}

/* the scratch after the stiffness' (4 n + n^2): the terms (3 n^2), the solve's right-hand
   sides (2 n^2), then gen (n) */
static double *terms_scratch(ccdyn_cvode *run) { return run->gen_scratch + 4 * run->n
                                                        + (size_t)run->n * run->n; }

/* K, C, H (row-major n x n each, into terms) of the forward dynamics with the station loads
   and the contact (ccdyn_cvode.h's): the terms at the true qdd = FD + H^-1 gen with gen held
   (ccdyn_forward_dynamics_terms_gen), then the loads' derivatives: K -= d gen / dq (the
   station loads' and the contact's, ccdyn_loop_station_stiffness), C -= dQ_c/dqd */
int ccdyn_loop_station_terms(ccdyn_cvode *run, const double *y, double *terms)
{
    const int N = run->n_segments, n = run->n;
    const size_t nn = (size_t)n * n;
    double *gen = terms_scratch(run) + 5 * nn, *dgen;
    int status = CCDYN_OK;
    if (run->n_station_loads == 0)
        memset(gen, 0, (size_t)n * sizeof(double));
    else
        status = load_forces(run, y, gen);
    if (status == CCDYN_OK && run->n_contact > 0) {
        status = ccdyn_loop_contact_force(run, y, y + n, run->contact_gen, run->contact_dqd);
        if (status == CCDYN_OK)
            for (int k = 0; k < n; ++k) gen[k] += run->contact_gen[k];
    }
    if (status == CCDYN_OK)
        status = ccdyn_forward_dynamics_terms_gen(N, 1, y, y + n, run->tau, run->ext, gen,
                                                  run->p, run->dwork, terms);
    if (status == CCDYN_OK) status = ccdyn_loop_station_stiffness(run, y, &dgen);
    if (status != CCDYN_OK) return status;
    for (size_t k = 0; k < nn; ++k) terms[k] -= dgen[k];
    if (run->n_contact > 0)
        for (size_t k = 0; k < nn; ++k) terms[nn + k] -= run->contact_dqd[k];
    return CCDYN_OK;
}

/* with station loads: dqdd/dq and dqdd/dqd into run->dfull, -H^-1 [K, C] from
   ccdyn_loop_station_terms (scratch in run->gen_scratch, never run->dout, which the block
   solve keeps) */
int ccdyn_loop_station_derivatives(ccdyn_cvode *run, const double *y)
{
    const int n = run->n;
    const size_t nn = (size_t)n * n;
    double *terms = terms_scratch(run), *X = terms + 3 * nn;
    int status = ccdyn_loop_station_terms(run, y, terms);
    if (status != CCDYN_OK) return status;
    for (int r = 0; r < n; ++r)     /* X = -[K, C], n x 2n */
        for (int c = 0; c < n; ++c) {
            X[(size_t)r * 2 * n + c] = -terms[(size_t)r * n + c];
            X[(size_t)r * 2 * n + n + c] = -terms[nn + (size_t)r * n + c];
        }
    status = solve_spd(n, terms + 2 * nn, 2 * n, X);
    if (status != CCDYN_OK) return status;
    /* into the layout of the derivatives' output: dq (n x n), then dqd (n x n) */
    for (int r = 0; r < n; ++r) {
        memcpy(run->dfull + (size_t)r * n, X + (size_t)r * 2 * n, (size_t)n * sizeof(double));
        memcpy(run->dfull + nn + (size_t)r * n, X + (size_t)r * 2 * n + n,
               (size_t)n * sizeof(double));
    }
    return CCDYN_OK;
}

void ccdyn_loop_release_gen(ccdyn_cvode *run)
{
    if (run->generalized_force || run->n_station_loads > 0 || run->n_contact > 0) return;
    free(run->gen);
    run->gen = NULL;
}

static int setter_refused(ccdyn_cvode *run, const char *text)
{
    ccdyn_loop_message(run, text);
    return CCDYN_RUN_BAD_ARGUMENT;
}

int ccdyn_loop_gen_buffers(ccdyn_cvode *run)
{
    const int n = run->n;
    if (!run->gen) run->gen = ccdyn_loop_doubles(NULL, n);
    if (!run->gen_buf) run->gen_buf = ccdyn_loop_doubles(NULL, n);
    /* the stiffness' q, plus, minus, base (4 n) and d gen/dq (n^2), then terms_scratch's
       (5 n^2 + n) */
    if (!run->gen_scratch) run->gen_scratch = ccdyn_loop_doubles(NULL, 5 * n + 6 * n * n);
    if (!run->station_work)
        run->station_work = ccdyn_loop_doubles(NULL, ccdyn_stations_work_size(run->n_segments));
    return run->gen && run->gen_buf && run->gen_scratch && run->station_work ? 0 : -1;
}

int ccdyn_cvode_set_station_loads(ccdyn_cvode *run, int n_loads, const int *index,
                                  const double *x, const double *wrench, const int *body)
{
    if (run->started || run->status != CCDYN_RUN_OK)
        return setter_refused(run, "ccdyn_cvode_set_station_loads: call it before the first "
                              "ccdyn_cvode_advance");
    if (n_loads < 0 || (n_loads > 0 && (!index || !x || !wrench)))
        return setter_refused(run, "ccdyn_cvode_set_station_loads: bad arguments");
    for (int k = 0; k < n_loads; ++k) {
        if (index[k] < 0 || index[k] >= run->n_segments)
            return setter_refused(run, "ccdyn_cvode_set_station_loads: a station's segment "
                                  "index is out of range");
        if (!(x[k] >= 0.0 && x[k] <= 1.0))
            return setter_refused(run, "ccdyn_cvode_set_station_loads: a station's slice x "
                                  "is outside [0, 1]");
        for (int a = 0; a < 6; ++a)
            if (!isfinite(wrench[6 * k + a]))
                return setter_refused(run, "ccdyn_cvode_set_station_loads: a wrench is not "
                                      "finite");
    }
    free(run->station_index); free(run->station_body); free(run->station_x);
    free(run->station_wrench);
    run->station_index = run->station_body = NULL;
    run->station_x = run->station_wrench = NULL;
    run->n_station_loads = 0;
    if (n_loads == 0) {
        ccdyn_loop_release_gen(run);
        return 0;
    }
    run->station_index = (int *)malloc((size_t)n_loads * sizeof(int));
    run->station_body = (int *)calloc((size_t)n_loads, sizeof(int));
    run->station_x = ccdyn_loop_doubles(x, n_loads);
    run->station_wrench = ccdyn_loop_doubles(wrench, 6 * n_loads);
    if (!run->station_index || !run->station_body || !run->station_x || !run->station_wrench
        || ccdyn_loop_gen_buffers(run) != 0)
        return setter_refused(run, "out of memory");
    memcpy(run->station_index, index, (size_t)n_loads * sizeof(int));
    if (body)
        for (int k = 0; k < n_loads; ++k) run->station_body[k] = body[k] != 0;
    run->n_station_loads = n_loads;
    return 0;
}

int ccdyn_cvode_set_generalized_force(ccdyn_cvode *run, ccdyn_generalized_force_fn gen,
                                      void *user_data)
{
    if (run->started || run->status != CCDYN_RUN_OK)
        return setter_refused(run, "ccdyn_cvode_set_generalized_force: call it before the "
                              "first ccdyn_cvode_advance");
    if (gen && run->jacobian == CCDYN_JACOBIAN_ANALYTIC)
        return setter_refused(run, "ccdyn_cvode_set_generalized_force: the analytic Jacobian "
                              "takes no generalized-force callback");
    if (gen && ccdyn_loop_gen_buffers(run) != 0) return setter_refused(run, "out of memory");
    run->generalized_force = gen;
    run->generalized_force_data = user_data;
    if (!gen) ccdyn_loop_release_gen(run);
    return 0;
}

/* ---- the loop's contact (ccdyn_cvode_set_contact) ------------------------------------------ */

static ccdyn_contact_spec spec_of(const ccdyn_cvode *run)
{
    const ccdyn_contact_spec spec = {run->n_obstacles, run->n_contact, run->contact_obstacles,
                                     run->contact_law, run->contact_index, run->contact_x,
                                     run->contact_radius};
    return spec;
}

int ccdyn_loop_contact_force(ccdyn_cvode *run, const double *q, const double *qd,
                             double *gen, double *dgen_dqd)
{
    const ccdyn_contact_spec spec = spec_of(run);
    return ccdyn_contact_one(&spec, run->n_segments, q, qd, run->p, gen, dgen_dqd, NULL, NULL,
                             NULL, run->contact_work);
}

static void clear_contact(ccdyn_cvode *run)
{
    free(run->contact_obstacles); free(run->contact_index); free(run->contact_x);
    free(run->contact_radius); free(run->contact_work); free(run->contact_gen);
    free(run->contact_dqd);
    run->contact_obstacles = run->contact_x = run->contact_radius = NULL;
    run->contact_work = run->contact_gen = run->contact_dqd = NULL;
    run->contact_index = NULL;
    run->n_contact = run->n_obstacles = 0;
}

void ccdyn_loop_free_contact(ccdyn_cvode *run) { clear_contact(run); }

int ccdyn_cvode_set_contact(ccdyn_cvode *run, int n_obstacles, const double *obstacles,
                            const double *law, int n_stations, const int *index,
                            const double *x, const double *radius)
{
    const int n = run->n;
    const char *why;
    char text[256];
    if (run->started || run->status != CCDYN_RUN_OK) {
        ccdyn_loop_message(run, "ccdyn_cvode_set_contact: call it before the first "
                           "ccdyn_cvode_advance");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    why = ccdyn_contact_check(n_obstacles, obstacles, law, n_stations, radius);
    if (!why && n_stations > 0 && (!index || !x)) why = "bad arguments";
    for (int k = 0; !why && k < n_stations; ++k) {
        if (index[k] < 0 || index[k] >= run->n_segments)
            why = "a station's segment index is out of range";
        else if (!(x[k] >= 0.0 && x[k] <= 1.0))
            why = "a station's slice x is outside [0, 1]";
    }
    if (why) {
        snprintf(text, sizeof text, "ccdyn_cvode_set_contact: %s", why);
        ccdyn_loop_message(run, text);
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    clear_contact(run);
    if (n_obstacles == 0 || n_stations == 0) {
        ccdyn_loop_release_gen(run);
        return 0;
    }
    run->contact_obstacles = ccdyn_loop_doubles(obstacles, CCDYN_OBSTACLE_STRIDE * n_obstacles);
    run->contact_index = (int *)malloc((size_t)n_stations * sizeof(int));
    run->contact_x = ccdyn_loop_doubles(x, n_stations);
    run->contact_radius = ccdyn_loop_doubles(radius, n_stations);
    run->contact_work = ccdyn_loop_doubles(
        NULL, ccdyn_contact_work_size(run->n_segments, n_obstacles, n_stations));
    run->contact_gen = ccdyn_loop_doubles(NULL, n);
    run->contact_dqd = ccdyn_loop_doubles(NULL, n * n);
    if (!run->contact_obstacles || !run->contact_index || !run->contact_x
        || !run->contact_radius || !run->contact_work || !run->contact_gen || !run->contact_dqd
        || ccdyn_loop_gen_buffers(run) != 0) {
        clear_contact(run);
        ccdyn_loop_message(run, "out of memory");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    memcpy(run->contact_index, index, (size_t)n_stations * sizeof(int));
    memcpy(run->contact_law, law, sizeof run->contact_law);
    run->n_obstacles = n_obstacles;
    run->n_contact = n_stations;
    return 0;
}
