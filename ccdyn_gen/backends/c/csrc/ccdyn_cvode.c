/*
 * ccdyn_cvode: the simulation loop in C (SUNDIALS CVODE over ccdyn_forward_dynamics).
 * The entry points and their contract: ccdyn_cvode.h. Hand-written, not generated.
 */
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ccdyn.h"
#include "ccdyn_cvode.h"
#include "ccdyn_derivatives.h"
#include "ccdyn_esdirk.h"

/* ---- SUNDIALS 7 ----------------------------------------------------------------------------
 * The scikit-sundae wheel ships the SUNDIALS shared libraries without their headers, so these
 * are our own minimal prototypes of the few functions this file calls, written from the
 * SUNDIALS 7 documentation (the CVODE, NVECTOR_SERIAL, SUNMATRIX_DENSE, SUNLINSOL_DENSE,
 * SUNNONLINSOL_FIXEDPOINT and SUNContext chapters). Build assumptions, checked at load time
 * by ccdyn_gen/backends/c/integrator.py against the wheel's configuration: sunrealtype is double,
 * sunindextype is int (32-bit indices), SUNComm is int (no MPI), SUNErrCode is int.
 * The SUNDIALS objects are opaque pointers here; only their addresses cross this interface.
 */
typedef double sun_real;
typedef int sun_index;
typedef struct sun_context_s *sun_context;
typedef struct sun_vector_s *sun_vector;
typedef struct sun_matrix_s *sun_matrix;
typedef struct sun_linsol_s *sun_linsol;
typedef struct sun_nonlinsol_s *sun_nonlinsol;
typedef int (*sun_rhs_fn)(sun_real t, sun_vector y, sun_vector ydot, void *user_data);
typedef int (*sun_root_fn)(sun_real t, sun_vector y, sun_real *gout, void *user_data);
typedef int (*sun_jac_fn)(sun_real t, sun_vector y, sun_vector fy, sun_matrix J, void *user_data,
                          sun_vector tmp1, sun_vector tmp2, sun_vector tmp3);
typedef void (*sun_err_fn)(int line, const char *func, const char *file, const char *msg,
                           int err_code, void *err_user_data, sun_context ctx);

#define SUN_COMM_NULL_VALUE 0
#define CV_NORMAL_TASK 1
#define CV_ONE_STEP_TASK 2
#define CV_SUCCESS_FLAG 0
#define CV_TSTOP_RETURN_FLAG 1
#define CV_ROOT_RETURN_FLAG 2
#define CV_TOO_MUCH_WORK_FLAG (-1)

int SUNContext_Create(int comm, sun_context *ctx);
int SUNContext_Free(sun_context *ctx);
int SUNContext_ClearErrHandlers(sun_context ctx);
int SUNContext_PushErrHandler(sun_context ctx, sun_err_fn fn, void *err_user_data);
int SUNDIALSGetVersion(char *version, int len);

sun_vector N_VNew_Serial(sun_index length, sun_context ctx);
sun_real *N_VGetArrayPointer(sun_vector v);
void N_VDestroy(sun_vector v);

sun_matrix SUNDenseMatrix(sun_index rows, sun_index cols, sun_context ctx);
sun_real *SUNDenseMatrix_Data(sun_matrix A);   /* column-major: A(i, j) = data[j * rows + i] */
sun_index SUNDenseMatrix_Rows(sun_matrix A);
void SUNMatDestroy(sun_matrix A);
sun_linsol SUNLinSol_Dense(sun_vector y, sun_matrix A, sun_context ctx);
int SUNLinSolFree(sun_linsol LS);
sun_nonlinsol SUNNonlinSol_FixedPoint(sun_vector y, int m, sun_context ctx);
int SUNNonlinSolFree(sun_nonlinsol NLS);

void *CVodeCreate(int lmm, sun_context ctx);
int CVodeInit(void *mem, sun_rhs_fn f, sun_real t0, sun_vector y0);
int CVodeSVtolerances(void *mem, sun_real reltol, sun_vector abstol);
int CVodeSetUserData(void *mem, void *user_data);
int CVodeSetLinearSolver(void *mem, sun_linsol LS, sun_matrix A);
int CVodeSetJacFn(void *mem, sun_jac_fn jac);
int CVodeSetNonlinearSolver(void *mem, sun_nonlinsol NLS);
int CVodeSetMaxNumSteps(void *mem, long mxsteps);
int CVodeSetInitStep(void *mem, sun_real hin);
int CVodeSetMaxStep(void *mem, sun_real hmax);
int CVodeSetMaxOrd(void *mem, int maxord);
int CVodeSetStopTime(void *mem, sun_real tstop);
int CVodeRootInit(void *mem, int nrtfn, sun_root_fn g);
int CVodeSetRootDirection(void *mem, int *rootdir);
int CVodeSetNoInactiveRootWarn(void *mem);
int CVode(void *mem, sun_real tout, sun_vector yout, sun_real *tret, int itask);
int CVodeGetDky(void *mem, sun_real t, int k, sun_vector dky);
int CVodeGetRootInfo(void *mem, int *rootsfound);
int CVodeGetNumSteps(void *mem, long *n);
int CVodeGetNumRhsEvals(void *mem, long *n);
int CVodeGetNumLinRhsEvals(void *mem, long *n);
int CVodeGetNumErrTestFails(void *mem, long *n);
int CVodeGetNumNonlinSolvIters(void *mem, long *n);
int CVodeGetNumNonlinSolvConvFails(void *mem, long *n);
int CVodeGetNumJacEvals(void *mem, long *n);
int CVodeGetNumLinSolvSetups(void *mem, long *n);
int CVodeGetNumGEvals(void *mem, long *n);
int CVodeGetLastOrder(void *mem, int *q);
int CVodeGetLastStep(void *mem, sun_real *h);
int CVodeGetCurrentTime(void *mem, sun_real *t);
void CVodeFree(void **mem);
/* the dense linear solver's own functions (only their addresses are used, see below) and
 * the empty linear solver of sundials_core */
sun_linsol SUNLinSolNewEmpty(sun_context ctx);
void SUNLinSolFreeEmpty(sun_linsol S);
int SUNLinSolGetType_Dense(sun_linsol S);
int SUNLinSolGetID_Dense(sun_linsol S);
int SUNLinSolInitialize_Dense(sun_linsol S);
int SUNLinSolSetup_Dense(sun_linsol S, sun_matrix A);
int SUNLinSolSolve_Dense(sun_linsol S, sun_matrix A, sun_vector x, sun_vector b, sun_real tol);
sun_index SUNLinSolLastFlag_Dense(sun_linsol S);
int SUNLinSolSpace_Dense(sun_linsol S, long *lenrw, long *leniw);
int SUNLinSolFree_Dense(sun_linsol S);
/* ---- end of the SUNDIALS prototypes -------------------------------------------------------- */

struct ccdyn_cvode {
    int n_segments, n, fd_method, status, dynamics_status, event, started, n_roots, nonlinear;
    int has_loads, jacobian, block_newton, block_solver, lmm;
    long max_steps, dynamics_calls, derivative_calls;
    double t0, t_stop, t_end, t_failure, rtol, first_step, max_step;
    double *p, *work, *tau, *tau_buf, *root_threshold, *y0, *y_end;
    double ext[CCDYN_EXT_SIZE], ext_buf[CCDYN_EXT_SIZE], pose[CCDYN_POSE_SIZE];
    double *dwork, *dout;   /* analytic Jacobian: derivative scratch, 3 n^2 output (the
                               block solver's K, C, H) */
    double *dfull;          /* 3 n^2: dqdd/d(q, qd, tau) for the whole Jacobian */
    int *root_index, *roots_found;
    ccdyn_actuation_fn actuation;
    void *user_data;
    ccdyn_loads_fn loads;
    void *loads_data;
    const volatile int *interrupt;   /* ccdyn_cvode_set_interrupt (NULL: none) */
    sun_context ctx;
    sun_vector y, atol;
    sun_matrix A;
    sun_linsol LS;
    sun_nonlinsol NLS;
    void *mem;              /* CVODE's, or NULL with lmm CCDYN_CVODE_ESDIRK */
    ccdyn_esdirk *esdirk;   /* lmm CCDYN_CVODE_ESDIRK: made at the first ccdyn_cvode_advance */
    char message[512];
};

static void set_message(ccdyn_cvode *run, const char *text)
{
    snprintf(run->message, sizeof run->message, "%s", text);
}

static void on_sundials_error(int line, const char *func, const char *file, const char *msg,
                              int err_code, void *err_user_data, sun_context ctx)
{
    ccdyn_cvode *run = (ccdyn_cvode *)err_user_data;
    (void)line; (void)file; (void)ctx;
    snprintf(run->message, sizeof run->message, "%s (SUNDIALS error %d in %s)",
             msg ? msg : "", err_code, func ? func : "?");
}

/* 1 (and the run's status CCDYN_RUN_INTERRUPTED) once the run's interrupt flag is set */
static int interrupted(ccdyn_cvode *run, double t)
{
    if (!run->interrupt || !*run->interrupt) return 0;
    run->status = CCDYN_RUN_INTERRUPTED;
    run->t_failure = t;
    return 1;
}

/* ydot = [qd, qdd] at (t, y): the right-hand side of both integrators */
static int rhs_arrays(double t, const double *y, double *ydot, void *user_data)
{
    ccdyn_cvode *run = (ccdyn_cvode *)user_data;
    const int n = run->n;
    const double *tau = run->tau;
    int status;
    if (interrupted(run, t)) return -1;
    if (run->actuation) {
        if (run->actuation(t, y, y + n, run->tau_buf, run->user_data) != 0) {
            run->status = CCDYN_RUN_ACTUATION_FAILED;
            run->t_failure = t;
            return -1;
        }
        tau = run->tau_buf;
    }
    memcpy(ydot, y + n, (size_t)n * sizeof(double));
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
        status = ccdyn_forward_dynamics_ext(run->n_segments, 1, run->fd_method, y, y + n, tau,
                                            run->ext_buf, run->p, run->work, ydot + n);
    } else {
        status = ccdyn_forward_dynamics(run->n_segments, 1, run->fd_method, y, y + n, tau,
                                        run->p, run->work, ydot + n);
    }
    run->dynamics_calls++;
    if (status != CCDYN_OK) {
        /* unrecoverable: the first failing evaluation ends the run (CVODE returns at once and
           keeps the last accepted step), as simulate's solve_ivp path does */
        if (run->dynamics_status == 0) {
            run->dynamics_status = status;
            run->t_failure = t;
        }
        return -1;
    }
    return 0;
}

static int rhs(sun_real t, sun_vector yv, sun_vector ydotv, void *user_data)
{
    return rhs_arrays(t, N_VGetArrayPointer(yv), N_VGetArrayPointer(ydotv), user_data);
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
static int jacobian_full(sun_real t, sun_vector yv, sun_vector fy, sun_matrix J,
                         void *user_data, sun_vector tmp1, sun_vector tmp2, sun_vector tmp3)
{
    ccdyn_cvode *run = (ccdyn_cvode *)user_data;
    const double *y = N_VGetArrayPointer(yv);
    double *a = SUNDenseMatrix_Data(J);
    const int n = run->n, m = 2 * n;
    const double *dq = run->dfull, *dqd = run->dfull + (size_t)n * n;
    int status;
    (void)fy; (void)tmp1; (void)tmp2; (void)tmp3;
    if (interrupted(run, t)) return -1;
    /* exact with constant loads (the Python side allows "analytic" only then): run->ext */
    status = ccdyn_forward_dynamics_derivatives_ext(run->n_segments, 1, y, y + n, run->tau,
                                                    run->ext, run->p, run->dwork, run->dfull,
                                                    NULL, NULL);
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

/* CVODE's Jacobian callback. Solving by blocks, the run keeps the terms K, C, H of the
   derivatives (ccdyn_forward_dynamics_terms_ext, no solves with H) in run->dout (column-major),
   which the block solver reads, and J holds only its exact top half [0, I] (the bottom half zero):
   the Newton matrix's gamma is read from there. Otherwise J is the whole Jacobian. */
/* K, C, H of the derivatives at (t, y) (ccdyn_forward_dynamics_terms_ext, no solves with
   H) into terms, column-major: the block solve's loops run down columns */
static int terms_arrays(double t, const double *y, double *terms, void *user_data)
{
    ccdyn_cvode *run = (ccdyn_cvode *)user_data;
    const int n = run->n;
    int status;
    if (interrupted(run, t)) return -1;
    status = ccdyn_forward_dynamics_terms_ext(run->n_segments, 1, y, y + n, run->tau,
                                                  run->ext, run->p, run->dwork, run->dfull);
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

static int jacobian(sun_real t, sun_vector yv, sun_vector fy, sun_matrix J, void *user_data,
                    sun_vector tmp1, sun_vector tmp2, sun_vector tmp3)
{
    ccdyn_cvode *run = (ccdyn_cvode *)user_data;
    if (!run->block_solver) return jacobian_full(t, yv, fy, J, user_data, tmp1, tmp2, tmp3);
    double *a = SUNDenseMatrix_Data(J);
    const int n = run->n, m = 2 * n;
    if (terms_arrays(t, N_VGetArrayPointer(yv), run->dout, user_data) != 0) return -1;
    memset(a, 0, (size_t)m * (size_t)m * sizeof(double));
    for (int r = 0; r < n; ++r) a[(size_t)(n + r) * m + r] = 1.0;
    return 0;
}

/* ---- the Newton matrix by its block structure -----------------------------------------------
 * For y = [q; qd] the Jacobian is J = [[0, I], [A, B]] (A = dqdd/dq, B = dqdd/dqd), so CVODE's
 * Newton matrix M = I - gamma J is [[I, -gamma I], [M21, M22]] = [[I, -gamma I],
 * [-gamma A, I - gamma B]]. Eliminating the first half, M [x1; x2] = [r1; r2] becomes
 *     (I - gamma B - gamma^2 A) x2 = r2 + gamma A r1,    x1 = r1 + gamma x2.
 * With A = -H^-1 K and B = -H^-1 C (K, C the derivatives of the generalized forces by q and
 * qd, H the mass matrix), I - gamma B - gamma^2 A = H^-1 G with G = H + gamma C + gamma^2 K,
 * the iteration matrix of implicit methods for mechanical systems, so
 *     G x2 = H r2 - gamma K r1,    x1 = r1 + gamma x2:
 * one n x n LU per setup instead of a 2n x 2n one (8 times fewer operations), n x n solves,
 * and a Jacobian without solves with H (three n x n triangular solves with n right-hand sides
 * each, most of its cost for long chains). The run's Jacobian callback leaves K, C, H
 * (column-major, so that every loop below runs down contiguous columns without a sum to
 * reduce) in `terms` and J's exact top half [0, I]; gamma is read from M's block
 * M12 = -gamma I, and a matrix without that structure (which CVODE never forms from this
 * Jacobian) fails the setup rather than being solved wrongly.
 *
 * CVODE takes a linear solver as a table of functions. The wheel ships no SUNDIALS headers, so
 * the table's layout is not taken on trust: the dense solver's own table is read slot by slot
 * and each slot identified by comparing it with the dense solver's exported functions. The
 * solver below fills the same slots of an empty solver's table. A slot that is not
 * recognised, or a function not found, leaves the run on the dense solver. */
static double *copy_doubles(const double *src, int count);
typedef void (*sun_any_fn)(void);
/* SUNDIALS' linear solver object is a few pointers: its content first, then (after a Python
 * binding's pointer in recent releases) the function table, then the context. Which word holds
 * the table is found from the dense solver (linsol_layout). */
#define MAX_HEAD_WORDS 4
#define LINSOL_CONTENT(S) (((void **)(S))[0])

enum { SLOT_GETTYPE, SLOT_GETID, SLOT_INITIALIZE, SLOT_SETUP, SLOT_SOLVE, SLOT_LASTFLAG,
       SLOT_SPACE, SLOT_FREE, N_SLOTS };
#define MAX_TABLE_SLOTS 32

typedef struct {
    int n, last_flag;
    const double *terms;       /* K, C, H (n x n each, column-major), the Jacobian callback's */
    double gamma;
    double *lu, *rhs;          /* n^2; n */
    int *pivot;                /* n */
} schur_solver;

static int newton_structured(const double *M, int n, double *gamma)
{
    const int m = 2 * n;
    const double g = -M[(size_t)n * m];
    for (int j = 0; j < m; ++j)
        for (int i = 0; i < n; ++i) {
            const double want = j < n ? (i == j ? 1.0 : 0.0) : (i == j - n ? -g : 0.0);
            if (M[(size_t)j * m + i] != want) return 0;
        }
    *gamma = g;
    return 1;
}

static int schur_setup(sun_linsol S, sun_matrix A)
{
    schur_solver *ls = (schur_solver *)LINSOL_CONTENT(S);
    const int n = ls->n;
    if (!newton_structured(SUNDenseMatrix_Data(A), n, &ls->gamma))
        return ls->last_flag = -1;   /* not M = I - gamma J of this Jacobian: unrecoverable */
    ls->last_flag = ccdyn_newton_factor(n, ls->terms, ls->gamma, ls->lu, ls->pivot);
    return ls->last_flag;   /* > 0: a singular matrix, which CVODE recovers from */
}

static int schur_solve(sun_linsol S, sun_matrix A, sun_vector xv, sun_vector bv, sun_real tol)
{
    schur_solver *ls = (schur_solver *)LINSOL_CONTENT(S);
    (void)A; (void)tol;
    ccdyn_newton_solve(ls->n, ls->terms, ls->gamma, ls->lu, ls->pivot, N_VGetArrayPointer(bv),
                       N_VGetArrayPointer(xv), ls->rhs);
    ls->last_flag = 0;
    return 0;
}

static int schur_initialize(sun_linsol S)
{
    ((schur_solver *)LINSOL_CONTENT(S))->last_flag = 0;
    return 0;
}

static sun_index schur_last_flag(sun_linsol S)
{
    return ((schur_solver *)LINSOL_CONTENT(S))->last_flag;
}

static int schur_space(sun_linsol S, long *lenrw, long *leniw)
{
    const int n = ((schur_solver *)LINSOL_CONTENT(S))->n;
    *lenrw = 1L * n * n + 1L * n;
    *leniw = 1L * n + 4;
    return 0;
}

static int schur_free(sun_linsol S)
{
    schur_solver *ls;
    if (!S) return 0;
    ls = (schur_solver *)LINSOL_CONTENT(S);
    if (ls) {
        free(ls->lu);
        free(ls->rhs);
        free(ls->pivot);
        free(ls);
    }
    LINSOL_CONTENT(S) = NULL;
    SUNLinSolFreeEmpty(S);
    return 0;
}

/* The slots of the linear solver table, from the dense solver's (1), or 0 when its layout is
 * not the one this file knows. */
static int linsol_slots(sun_linsol dense, int n_rows, int slot[N_SLOTS], int *ops_word)
{
    const sun_any_fn known[N_SLOTS] = {
        (sun_any_fn)SUNLinSolGetType_Dense, (sun_any_fn)SUNLinSolGetID_Dense,
        (sun_any_fn)SUNLinSolInitialize_Dense, (sun_any_fn)SUNLinSolSetup_Dense,
        (sun_any_fn)SUNLinSolSolve_Dense, (sun_any_fn)SUNLinSolLastFlag_Dense,
        (sun_any_fn)SUNLinSolSpace_Dense, (sun_any_fn)SUNLinSolFree_Dense};
    void **words = (void **)dense;
    const sun_any_fn *ops = NULL;
    int found = 0;
    for (int k = 0; k < N_SLOTS; ++k) slot[k] = -1;
    /* the dense solver's content starts with its size N (sunindextype, an int here) */
    if (!words[0] || *(const sun_index *)words[0] != n_rows) return 0;
    /* the table is the word whose first entry is the dense solver's gettype; stop there so as
     * not to read past a shorter object */
    for (int w = 1; w < MAX_HEAD_WORDS && !ops; ++w)
        if (words[w] && ((const sun_any_fn *)words[w])[0] == known[SLOT_GETTYPE]) {
            ops = (const sun_any_fn *)words[w];
            *ops_word = w;
        }
    if (!ops) return 0;
    /* the free function is the table's last member; stop there so as not to read past it */
    for (int i = 0; i < MAX_TABLE_SLOTS && slot[SLOT_FREE] < 0; ++i) {
        int k;
        if (!ops[i]) continue;
        for (k = 0; k < N_SLOTS && ops[i] != known[k]; ++k) {}
        if (k == N_SLOTS || slot[k] >= 0) return 0;   /* not a dense function, or twice */
        slot[k] = i;
        ++found;
    }
    return found == N_SLOTS;
}

/* A block-structured linear solver for a 2n system, or NULL (then keep the dense one);
   terms: K, C, H, where the Jacobian callback leaves them */
static sun_linsol schur_linsol(sun_linsol dense, int n, const double *terms, sun_context ctx)
{
    int slot[N_SLOTS];
    sun_linsol S;
    schur_solver *ls;
    sun_any_fn *ops;
    int ops_word = -1;
    if (!linsol_slots(dense, 2 * n, slot, &ops_word)) return NULL;
    S = SUNLinSolNewEmpty(ctx);
    if (!S) return NULL;
    ops = (sun_any_fn *)((void **)S)[ops_word];
    ls = (schur_solver *)calloc(1, sizeof *ls);
    if (!ops || !ls) { free(ls); SUNLinSolFreeEmpty(S); return NULL; }
    ls->n = n;
    ls->terms = terms;
    ls->lu = copy_doubles(NULL, n * n);
    ls->rhs = copy_doubles(NULL, n);
    ls->pivot = (int *)calloc((size_t)n, sizeof(int));
    LINSOL_CONTENT(S) = ls;
    if (!ls->lu || !ls->rhs || !ls->pivot) { schur_free(S); return NULL; }
    ops[slot[SLOT_GETTYPE]] = (sun_any_fn)SUNLinSolGetType_Dense;   /* "direct" */
    ops[slot[SLOT_GETID]] = (sun_any_fn)SUNLinSolGetID_Dense;
    ops[slot[SLOT_INITIALIZE]] = (sun_any_fn)schur_initialize;
    ops[slot[SLOT_SETUP]] = (sun_any_fn)schur_setup;
    ops[slot[SLOT_SOLVE]] = (sun_any_fn)schur_solve;
    ops[slot[SLOT_LASTFLAG]] = (sun_any_fn)schur_last_flag;
    ops[slot[SLOT_SPACE]] = (sun_any_fn)schur_space;
    ops[slot[SLOT_FREE]] = (sun_any_fn)schur_free;
    return S;
}

static int roots(sun_real t, sun_vector yv, sun_real *g, void *user_data)
{
    ccdyn_cvode *run = (ccdyn_cvode *)user_data;
    const double *y = N_VGetArrayPointer(yv);
    (void)t;
    for (int k = 0; k < run->n_roots; ++k)
        g[k] = y[run->root_index[k]] - run->root_threshold[k];
    return 0;
}

void ccdyn_cvode_free(ccdyn_cvode *run)
{
    if (!run) return;
    if (run->mem) CVodeFree(&run->mem);
    ccdyn_esdirk_free(run->esdirk);
    if (run->NLS) SUNNonlinSolFree(run->NLS);
    if (run->LS) SUNLinSolFree(run->LS);
    if (run->A) SUNMatDestroy(run->A);
    if (run->y) N_VDestroy(run->y);
    if (run->atol) N_VDestroy(run->atol);
    if (run->ctx) SUNContext_Free(&run->ctx);
    free(run->p); free(run->work); free(run->tau); free(run->tau_buf);
    free(run->root_threshold); free(run->root_index); free(run->roots_found);
    free(run->y0); free(run->y_end); free(run->dwork); free(run->dout); free(run->dfull);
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

static double *copy_doubles(const double *src, int count)
{
    double *dst = (double *)malloc((size_t)(count > 0 ? count : 1) * sizeof(double));
    if (dst && src && count > 0) memcpy(dst, src, (size_t)count * sizeof(double));
    return dst;
}

ccdyn_cvode *ccdyn_cvode_create(int n_segments, int fd_method, const double *p, int p_size,
                                int lmm, int nonlinear, double rtol, const double *atol,
                                long max_steps, double first_step, double max_step,
                                int max_order, int n_roots, const int *root_index,
                                const double *root_threshold, double t0, const double *y0,
                                double t_stop, const double *tau, ccdyn_actuation_fn actuation,
                                void *user_data, char *message, int message_size)
{
    ccdyn_cvode *run;
    int n, work_size;
    if (n_segments < 1 || ccdyn_n_dof(n_segments) <= 0)
        return fail_create(NULL, "n_segments must be >= 1", message, message_size);
    if (p_size != ccdyn_param_size(n_segments))
        return fail_create(NULL, "the parameter vector has the wrong size for this library",
                           message, message_size);
    if (lmm != CCDYN_CVODE_ADAMS && lmm != CCDYN_CVODE_BDF && lmm != CCDYN_CVODE_ESDIRK)
        return fail_create(NULL, "lmm must be CCDYN_CVODE_ADAMS, CCDYN_CVODE_BDF or "
                           "CCDYN_CVODE_ESDIRK", message, message_size);
    if (lmm == CCDYN_CVODE_ESDIRK && nonlinear != CCDYN_CVODE_NEWTON)
        return fail_create(NULL, "CCDYN_CVODE_ESDIRK needs the Newton solver", message,
                           message_size);
    if (!(rtol > 0) || first_step < 0 || max_step < 0)
        return fail_create(NULL, "rtol must be positive, first_step and max_step >= 0",
                           message, message_size);
    if (nonlinear != CCDYN_CVODE_NEWTON && nonlinear != CCDYN_CVODE_FIXED_POINT)
        return fail_create(NULL, "unknown nonlinear solver", message, message_size);
    if (!p || !atol || !y0 || (!tau && !actuation) || n_roots < 0
        || (n_roots > 0 && (!root_index || !root_threshold)) || !(t_stop > t0))
        return fail_create(NULL, "bad arguments", message, message_size);
    n = ccdyn_n_dof(n_segments);
    for (int k = 0; k < n_roots; ++k)
        if (root_index[k] < 0 || root_index[k] >= 2 * n)
            return fail_create(NULL, "root_index out of range", message, message_size);

    run = (ccdyn_cvode *)calloc(1, sizeof *run);
    if (!run) return fail_create(NULL, "out of memory", message, message_size);
    run->n_segments = n_segments;
    run->n = n;
    run->fd_method = fd_method;
    run->nonlinear = nonlinear;
    run->lmm = lmm;
    run->rtol = rtol;
    run->first_step = first_step;
    run->max_step = max_step;
    run->max_steps = max_steps;
    run->t0 = t0;
    run->t_stop = t_stop;
    run->t_end = t0;
    run->event = -1;
    run->n_roots = n_roots;
    run->jacobian = CCDYN_JACOBIAN_DIFFERENCE;
    run->block_newton = 1;
    run->actuation = actuation;
    run->user_data = user_data;
    work_size = ccdyn_work_size(n_segments);
    run->p = copy_doubles(p, p_size);
    run->work = copy_doubles(NULL, work_size);
    run->tau = copy_doubles(tau, tau ? n : 0);
    run->tau_buf = copy_doubles(NULL, n);
    run->y0 = copy_doubles(y0, 2 * n);
    run->y_end = copy_doubles(y0, 2 * n);
    run->root_threshold = copy_doubles(root_threshold, n_roots);
    run->root_index = (int *)malloc((size_t)(n_roots > 0 ? n_roots : 1) * sizeof(int));
    run->roots_found = (int *)malloc((size_t)(n_roots > 0 ? n_roots : 1) * sizeof(int));
    if (!run->p || !run->work || !run->tau || !run->tau_buf || !run->y0 || !run->y_end
        || !run->root_threshold || !run->root_index || !run->roots_found)
        return fail_create(run, "out of memory", message, message_size);
    if (n_roots > 0) memcpy(run->root_index, root_index, (size_t)n_roots * sizeof(int));
    memcpy(run->pose, p + 3, sizeof run->pose);

    if (SUNContext_Create(SUN_COMM_NULL_VALUE, &run->ctx) != 0 || !run->ctx)
        return fail_create(run, "SUNContext_Create failed", message, message_size);
    /* errors go to run->message instead of stderr */
    SUNContext_ClearErrHandlers(run->ctx);
    SUNContext_PushErrHandler(run->ctx, on_sundials_error, run);

    run->y = N_VNew_Serial(2 * n, run->ctx);
    run->atol = N_VNew_Serial(2 * n, run->ctx);
    if (!run->y || !run->atol)
        return fail_create(run, "N_VNew_Serial failed", message, message_size);
    memcpy(N_VGetArrayPointer(run->y), y0, (size_t)(2 * n) * sizeof(double));
    memcpy(N_VGetArrayPointer(run->atol), atol, (size_t)(2 * n) * sizeof(double));
    for (int k = 0; k < 2 * n; ++k)
        if (!(atol[k] >= 0) || (lmm == CCDYN_CVODE_ESDIRK && !(atol[k] > 0)))
            return fail_create(run, lmm == CCDYN_CVODE_ESDIRK ? "atol must be > 0"
                               : "atol must be >= 0", message, message_size);
    if (lmm == CCDYN_CVODE_ESDIRK) {   /* the ESDIRK is made at the first advance */
        set_message(run, "running");
        return run;
    }

    run->mem = CVodeCreate(lmm, run->ctx);
    if (!run->mem) return fail_create(run, "CVodeCreate failed", message, message_size);
    if (CVodeInit(run->mem, rhs, t0, run->y) != 0
        || CVodeSetUserData(run->mem, run) != 0
        || CVodeSVtolerances(run->mem, rtol, run->atol) != 0
        || CVodeSetStopTime(run->mem, t_stop) != 0
        || CVodeSetMaxNumSteps(run->mem, LONG_MAX) != 0)
        return fail_create(run, "CVODE setup failed", message, message_size);
    if (nonlinear == CCDYN_CVODE_NEWTON) {
        run->A = SUNDenseMatrix(2 * n, 2 * n, run->ctx);
        run->LS = run->A ? SUNLinSol_Dense(run->y, run->A, run->ctx) : NULL;
        if (!run->LS || CVodeSetLinearSolver(run->mem, run->LS, run->A) != 0)
            return fail_create(run, "dense linear solver setup failed", message,
                               message_size);
    } else {
        run->NLS = SUNNonlinSol_FixedPoint(run->y, 0, run->ctx);
        if (!run->NLS || CVodeSetNonlinearSolver(run->mem, run->NLS) != 0)
            return fail_create(run, "fixed-point solver setup failed", message, message_size);
    }
    if ((first_step > 0 && CVodeSetInitStep(run->mem, first_step) != 0)
        || (max_step > 0 && CVodeSetMaxStep(run->mem, max_step) != 0)
        || (max_order > 0 && CVodeSetMaxOrd(run->mem, max_order) != 0))
        return fail_create(run, "bad first_step, max_step or max_order", message,
                           message_size);
    if (n_roots > 0) {
        int *direction = run->roots_found;  /* scratch: CVODE copies the directions */
        for (int k = 0; k < n_roots; ++k) direction[k] = -1;  /* falling through only */
        if (CVodeRootInit(run->mem, n_roots, roots) != 0
            || CVodeSetRootDirection(run->mem, direction) != 0
            || CVodeSetNoInactiveRootWarn(run->mem) != 0)
            return fail_create(run, "root finding setup failed", message, message_size);
    }
    set_message(run, "running");
    return run;
}

int ccdyn_cvode_set_loads(ccdyn_cvode *run, const double *ext, ccdyn_loads_fn loads,
                          void *user_data)
{
    if (run->started || run->status != CCDYN_RUN_OK) {
        set_message(run, "ccdyn_cvode_set_loads: call it before the first ccdyn_cvode_advance");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (run->jacobian == CCDYN_JACOBIAN_ANALYTIC) {
        set_message(run, "ccdyn_cvode_set_loads: the analytic Jacobian takes no loads");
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
        set_message(run, "ccdyn_cvode_set_jacobian: call it before the first ccdyn_cvode_advance");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (kind == CCDYN_JACOBIAN_DIFFERENCE) {
        if (run->lmm == CCDYN_CVODE_ESDIRK) {
            set_message(run, "CCDYN_CVODE_ESDIRK needs the analytic Jacobian");
            return CCDYN_RUN_BAD_ARGUMENT;
        }
        if (run->nonlinear == CCDYN_CVODE_NEWTON && CVodeSetJacFn(run->mem, NULL) != 0)
            return CCDYN_RUN_BAD_ARGUMENT;
        run->jacobian = kind;
        return 0;
    }
    if (kind != CCDYN_JACOBIAN_ANALYTIC) {
        set_message(run, "ccdyn_cvode_set_jacobian: unknown kind");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (run->nonlinear != CCDYN_CVODE_NEWTON) {
        set_message(run, "the analytic Jacobian needs the Newton solver (fixed point uses none)");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (run->actuation || run->loads) {
        set_message(run, "the analytic Jacobian needs a constant actuation and constant (or no) "
                    "loads");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (!run->dwork) {
        const int n = run->n;
        run->dwork = copy_doubles(NULL, ccdyn_derivatives_work_size(run->n_segments));
        run->dout = copy_doubles(NULL, 3 * n * n);
        run->dfull = copy_doubles(NULL, 3 * n * n);
        if (!run->dwork || !run->dout || !run->dfull) {
            set_message(run, "out of memory");
            return CCDYN_RUN_BAD_ARGUMENT;
        }
    }
    if (run->lmm == CCDYN_CVODE_ESDIRK) {   /* solves by blocks, from its own terms */
        run->jacobian = kind;
        run->block_solver = 1;
        return 0;
    }
    if (run->block_newton && run->LS && !run->block_solver) {
        /* the analytic Jacobian has the exact [[0, I], [A, B]] structure: solve by blocks */
        sun_linsol block = schur_linsol(run->LS, run->n, run->dout, run->ctx);
        if (block) {
            if (CVodeSetLinearSolver(run->mem, block, run->A) != 0) {
                SUNLinSolFree(block);
                if (CVodeSetLinearSolver(run->mem, run->LS, run->A) != 0)
                    return CCDYN_RUN_BAD_ARGUMENT;
            } else {
                SUNLinSolFree(run->LS);
                run->LS = block;
                run->block_solver = 1;
            }
        }
    }
    if (CVodeSetJacFn(run->mem, jacobian) != 0) return CCDYN_RUN_BAD_ARGUMENT;
    run->jacobian = kind;
    return 0;
}

int ccdyn_cvode_set_interrupt(ccdyn_cvode *run, const volatile int *flag)
{
    run->interrupt = flag;
    return 0;
}

int ccdyn_cvode_set_block_newton(ccdyn_cvode *run, int on)
{
    if (run->started || run->jacobian == CCDYN_JACOBIAN_ANALYTIC) {
        set_message(run, "ccdyn_cvode_set_block_newton: call it before "
                    "ccdyn_cvode_set_jacobian and the first ccdyn_cvode_advance");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    run->block_newton = on != 0;
    return 0;
}

int ccdyn_cvode_block_newton(const ccdyn_cvode *run)
{
    return run->block_solver;
}

int ccdyn_cvode_evaluate(ccdyn_cvode *run, double t, const double *y, double *ydot,
                         double *jac)
{
    const int n = run->n, m = 2 * n;
    const int saved_status = run->status, saved_dynamics = run->dynamics_status;
    const double saved_t_failure = run->t_failure;
    sun_vector yv = NULL, fv = NULL;
    sun_matrix J = NULL;
    int result = 0;
    if (jac && run->jacobian != CCDYN_JACOBIAN_ANALYTIC) {
        set_message(run, "ccdyn_cvode_evaluate: jac needs the analytic Jacobian");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    yv = N_VNew_Serial(m, run->ctx);
    fv = N_VNew_Serial(m, run->ctx);
    J = jac ? SUNDenseMatrix(m, m, run->ctx) : NULL;
    if (!yv || !fv || (jac && !J)) {
        set_message(run, "ccdyn_cvode_evaluate: out of memory");
        result = CCDYN_RUN_BAD_ARGUMENT;
        goto done;
    }
    memcpy(N_VGetArrayPointer(yv), y, (size_t)m * sizeof(double));
    run->status = CCDYN_RUN_OK;
    run->dynamics_status = 0;
    if (rhs(t, yv, fv, run) != 0
        || (jac && jacobian_full(t, yv, fv, J, run, NULL, NULL, NULL) != 0)) {
        result = run->status != CCDYN_RUN_OK ? run->status : CCDYN_RUN_DYNAMICS_FAILED;
        if (result == CCDYN_RUN_DYNAMICS_FAILED)
            snprintf(run->message, sizeof run->message,
                     "the forward dynamics (or its derivatives) returned %d at t = %.17g",
                     run->dynamics_status, t);
        goto done;
    }
    memcpy(ydot, N_VGetArrayPointer(fv), (size_t)m * sizeof(double));
    if (jac) {
        const double *a = SUNDenseMatrix_Data(J);
        for (int r = 0; r < m; ++r)
            for (int col = 0; col < m; ++col) jac[(size_t)r * m + col] = a[(size_t)col * m + r];
    }
done:
    run->status = saved_status;
    run->dynamics_status = saved_dynamics;
    run->t_failure = saved_t_failure;
    if (J) SUNMatDestroy(J);
    if (yv) N_VDestroy(yv);
    if (fv) N_VDestroy(fv);
    return result;
}

static void stats_long(int (*get)(void *, long *), void *mem, double *out)
{
    long value = 0;
    get(mem, &value);
    *out = (double)value;
}

void ccdyn_cvode_stats(const ccdyn_cvode *run, double *stats)
{
    int order = 0;
    double h = 0.0, t = run->t0;
    void *mem = run->mem;
    for (int k = 0; k < CCDYN_STAT_COUNT; ++k) stats[k] = 0.0;
    if (run->lmm == CCDYN_CVODE_ESDIRK) {
        ccdyn_esdirk_stats e;
        memset(&e, 0, sizeof e);
        e.t = run->t0;
        if (run->esdirk) ccdyn_esdirk_get_stats(run->esdirk, &e);
        stats[CCDYN_STAT_STEPS] = (double)e.steps;
        stats[CCDYN_STAT_RHS] = (double)e.rhs;
        stats[CCDYN_STAT_ERR_TEST_FAILS] = (double)e.error_test_failures;
        stats[CCDYN_STAT_NONLIN_ITERS] = (double)e.nonlinear_iterations;
        stats[CCDYN_STAT_NONLIN_FAILS] = (double)e.nonlinear_failures;
        stats[CCDYN_STAT_JAC_EVALS] = (double)e.jacobian_evaluations;
        stats[CCDYN_STAT_LIN_SETUPS] = (double)e.linear_setups;
        stats[CCDYN_STAT_ROOT_EVALS] = (double)e.root_evaluations;
        stats[CCDYN_STAT_LAST_ORDER] = e.steps > 0 ? 3 : 0;
        stats[CCDYN_STAT_LAST_STEP] = e.last_step;
        stats[CCDYN_STAT_T_CURRENT] = e.t;
        stats[CCDYN_STAT_DYNAMICS_CALLS] = (double)run->dynamics_calls;
        stats[CCDYN_STAT_DERIVATIVE_CALLS] = (double)run->derivative_calls;
        return;
    }
    stats_long(CVodeGetNumSteps, mem, stats + CCDYN_STAT_STEPS);
    stats_long(CVodeGetNumRhsEvals, mem, stats + CCDYN_STAT_RHS);
    stats_long(CVodeGetNumErrTestFails, mem, stats + CCDYN_STAT_ERR_TEST_FAILS);
    stats_long(CVodeGetNumNonlinSolvIters, mem, stats + CCDYN_STAT_NONLIN_ITERS);
    stats_long(CVodeGetNumNonlinSolvConvFails, mem, stats + CCDYN_STAT_NONLIN_FAILS);
    if (run->nonlinear == CCDYN_CVODE_NEWTON) {
        stats_long(CVodeGetNumLinRhsEvals, mem, stats + CCDYN_STAT_RHS_JAC);
        stats_long(CVodeGetNumJacEvals, mem, stats + CCDYN_STAT_JAC_EVALS);
        stats_long(CVodeGetNumLinSolvSetups, mem, stats + CCDYN_STAT_LIN_SETUPS);
    }
    if (run->n_roots > 0) stats_long(CVodeGetNumGEvals, mem, stats + CCDYN_STAT_ROOT_EVALS);
    if (run->started) {
        CVodeGetLastOrder(mem, &order);
        CVodeGetLastStep(mem, &h);
        CVodeGetCurrentTime(mem, &t);
    }
    stats[CCDYN_STAT_LAST_ORDER] = order;
    stats[CCDYN_STAT_LAST_STEP] = h;
    stats[CCDYN_STAT_T_CURRENT] = t;
    stats[CCDYN_STAT_DYNAMICS_CALLS] = (double)run->dynamics_calls;
    stats[CCDYN_STAT_DERIVATIVE_CALLS] = (double)run->derivative_calls;
}

/* A failure of the actuation or loads callback or of the dynamics ends a run whatever the
   integrator: 1 (run->status and the message set), or 0 when none failed */
static int callback_failed(ccdyn_cvode *run)
{
    if (run->status == CCDYN_RUN_INTERRUPTED) {
        set_message(run, "interrupted");
        return 1;
    }
    if (run->status == CCDYN_RUN_ACTUATION_FAILED) {
        set_message(run, "the actuation callback failed");
        return 1;
    }
    if (run->status == CCDYN_RUN_LOADS_FAILED) {
        set_message(run, "the loads callback failed");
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

/* Record why the run stopped after CVODE returned flag (root or failure). */
static int stopped(ccdyn_cvode *run, int flag, double tret)
{
    const int m = 2 * run->n;
    if (flag == CV_ROOT_RETURN_FLAG) {
        CVodeGetRootInfo(run->mem, run->roots_found);
        run->event = 0;
        for (int k = 0; k < run->n_roots; ++k)
            if (run->roots_found[k] != 0) { run->event = k; break; }
        run->t_end = tret;
        memcpy(run->y_end, N_VGetArrayPointer(run->y), (size_t)m * sizeof(double));
        set_message(run, "terminal event");
        return run->status = CCDYN_RUN_EVENT;
    }
    /* a failure: the last accepted step is still CVODE's current state */
    {
        double tn = run->t0, nst = 0.0;
        stats_long(CVodeGetNumSteps, run->mem, &nst);
        if (nst > 0 && CVodeGetCurrentTime(run->mem, &tn) == 0
            && CVodeGetDky(run->mem, tn, 0, run->y) == 0) {
            run->t_end = tn;
            memcpy(run->y_end, N_VGetArrayPointer(run->y), (size_t)m * sizeof(double));
        } else {
            run->t_end = run->t0;
            memcpy(run->y_end, run->y0, (size_t)m * sizeof(double));
        }
    }
    if (callback_failed(run)) return run->status;
    if (flag == CV_TOO_MUCH_WORK_FLAG && run->max_steps > 0) {
        double nst = 0.0;
        stats_long(CVodeGetNumSteps, run->mem, &nst);
        if (nst >= (double)run->max_steps)
            snprintf(run->message, sizeof run->message,
                     "reached max_steps = %ld steps (CVODE flag %d)", run->max_steps, flag);
    } else if (!strcmp(run->message, "running")) {
        snprintf(run->message, sizeof run->message, "CVODE returned flag %d", flag);
    }
    return run->status = CCDYN_RUN_SOLVER_FAILED;
}

/* Record why an ESDIRK run stopped after ccdyn_esdirk_advance returned flag */
static int esdirk_stopped(ccdyn_cvode *run, int flag, double tret)
{
    const int m = 2 * run->n;
    if (flag == CCDYN_ESDIRK_ROOT) {   /* run->y holds the state at the event */
        run->event = ccdyn_esdirk_event(run->esdirk);
        run->t_end = tret;
        memcpy(run->y_end, N_VGetArrayPointer(run->y), (size_t)m * sizeof(double));
        set_message(run, "terminal event");
        return run->status = CCDYN_RUN_EVENT;
    }
    if (!run->esdirk) {
        run->t_end = run->t0;
        memcpy(run->y_end, run->y0, (size_t)m * sizeof(double));
        return run->status = CCDYN_RUN_BAD_ARGUMENT;
    }
    ccdyn_esdirk_current(run->esdirk, &run->t_end, run->y_end);
    if (callback_failed(run)) return run->status;
    if (flag == CCDYN_ESDIRK_TOO_MUCH_WORK)
        snprintf(run->message, sizeof run->message, "reached max_steps = %ld steps",
                 run->max_steps);
    else
        snprintf(run->message, sizeof run->message,
                 "the ESDIRK integrator failed at t = %.17g: error test or Newton failures "
                 "at the smallest step (flag %d)", run->t_end, flag);
    return run->status = CCDYN_RUN_SOLVER_FAILED;
}

/* One ccdyn_esdirk_advance towards tout into run->y, the integrator made on the first call */
static int esdirk_to(ccdyn_cvode *run, double tout, double *tret)
{
    if (!run->esdirk) {
        if (run->jacobian != CCDYN_JACOBIAN_ANALYTIC) {
            set_message(run, "CCDYN_CVODE_ESDIRK needs the analytic Jacobian "
                        "(ccdyn_cvode_set_jacobian)");
            return CCDYN_ESDIRK_STEP_TOO_SMALL;
        }
        run->started = 1;
        run->esdirk = ccdyn_esdirk_create(
            run->n, run->t0, run->y0, run->t_stop, run->rtol, N_VGetArrayPointer(run->atol),
            run->first_step, run->max_step, run->max_steps, run->n_roots, run->root_index,
            run->root_threshold, rhs_arrays, terms_arrays, run);
        if (!run->esdirk) {
            set_message(run, "out of memory");
            return CCDYN_ESDIRK_STEP_TOO_SMALL;
        }
    }
    return ccdyn_esdirk_advance(run->esdirk, tout, N_VGetArrayPointer(run->y), tret);
}

/* Limit the next CVode call (towards tout) to the steps left of the run's budget; 0 when
   none are left and reaching tout would need another step. */
static int budget(ccdyn_cvode *run, double tout)
{
    double nst = 0.0, tn = run->t0;
    if (run->max_steps <= 0) return 1;
    stats_long(CVodeGetNumSteps, run->mem, &nst);
    if (nst < (double)run->max_steps) {
        CVodeSetMaxNumSteps(run->mem, run->max_steps - (long)nst);
        return 1;
    }
    CVodeSetMaxNumSteps(run->mem, 1);  /* interpolation within the last step needs none */
    return run->started && CVodeGetCurrentTime(run->mem, &tn) == 0 && tout <= tn;
}

/* One CVode call towards tout (normal mode) into run->y; the first call of a run takes one
   step in one-step mode towards t_stop, so that CVODE's initial step size depends on t_stop
   only, not on the first output or chunk time: the result is the same however the run is
   chunked and sampled. Returns the CVODE flag. */
static int cvode_to(ccdyn_cvode *run, double tout, double *tret)
{
    int flag;
    if (run->lmm == CCDYN_CVODE_ESDIRK) return esdirk_to(run, tout, tret);
    if (!run->started) {
        run->started = 1;
        if (!budget(run, run->t_stop)) return CV_TOO_MUCH_WORK_FLAG;
        flag = CVode(run->mem, run->t_stop, run->y, tret, CV_ONE_STEP_TASK);
        if (flag < 0 || flag == CV_ROOT_RETURN_FLAG) return flag;
    }
    if (!budget(run, tout)) return CV_TOO_MUCH_WORK_FLAG;
    return CVode(run->mem, tout, run->y, tret, CV_NORMAL_TASK);
}

static int run_stopped(ccdyn_cvode *run, int flag, double tret)
{
    return run->lmm == CCDYN_CVODE_ESDIRK ? esdirk_stopped(run, flag, tret)
                                          : stopped(run, flag, tret);
}

int ccdyn_cvode_advance(ccdyn_cvode *run, double t_target, int n_out, const double *t_out,
                        double *y_out, int *n_written)
{
    const int m = 2 * run->n;
    double tret = run->t0;
    int flag, k;
    *n_written = 0;
    if (run->status != CCDYN_RUN_OK) return run->status;
    if (t_target > run->t_stop) t_target = run->t_stop;
    for (k = 0; k < n_out; ++k) {
        const double tk = t_out[k];
        if (tk > t_target || tk < run->t0) {
            set_message(run, "output times must lie in [t0, t_target] and increase");
            return run->status = CCDYN_RUN_BAD_ARGUMENT;
        }
        if (tk == run->t0 && !run->started) {
            memcpy(y_out + (size_t)k * m, run->y0, (size_t)m * sizeof(double));
        } else {
            flag = cvode_to(run, tk, &tret);
            if (flag < 0 || flag == CV_ROOT_RETURN_FLAG) return run_stopped(run, flag, tret);
            memcpy(y_out + (size_t)k * m, N_VGetArrayPointer(run->y), (size_t)m * sizeof(double));
            run->t_end = tret;
        }
        *n_written = k + 1;
    }
    if (n_out == 0 || t_out[n_out - 1] < t_target) {
        flag = cvode_to(run, t_target, &tret);
        if (flag < 0 || flag == CV_ROOT_RETURN_FLAG) return run_stopped(run, flag, tret);
        run->t_end = tret;
    }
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

int ccdyn_cvode_sundials_version(char *buffer, int size)
{
    return SUNDIALSGetVersion(buffer, size);
}
