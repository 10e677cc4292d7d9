/*
 * ccdyn_cvode: SUNDIALS CVODE (Adams, BDF) as an integrator of the compiled simulation loop
 * (ccdyn_cvode_integrator, the interface in ccdyn_loop.h; the driver is ccdyn_loop.c): the
 * SUNDIALS prototypes, the CVODE wrapper and the block-structured SUNLinearSolver of Newton's
 * systems. Hand-written, not generated.
 */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ccdyn.h"
#include "ccdyn_cvode.h"
#include "ccdyn_esdirk.h"
#include "ccdyn_loop.h"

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
    ls->lu = ccdyn_loop_doubles(NULL, n * n);
    ls->rhs = ccdyn_loop_doubles(NULL, n);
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

/* ---- the options of CVODE's methods ------------------------------------------------------
 * Their entries of ccdyn_cvode_create's options, named as OPTIONS in
 * ccdyn_gen/simulation/solvers/cvode.py, which fills them by these names (its checks and
 * defaults are there; cvode_options checks them again here). A new option: its name here
 * and its use in this file, and its entry in OPTIONS (tests/test_integrator_options.py
 * compares the two lists). */
enum { OPT_NONLINEAR, OPT_MAX_STEPS, OPT_FIRST_STEP, OPT_MAX_STEP, OPT_MAX_ORDER,
       OPT_LINEAR_SOLVER, N_OPTIONS };
static const char *const option_names[N_OPTIONS] = {
    [OPT_NONLINEAR] = "nonlinear",          /* CCDYN_CVODE_NEWTON or _FIXED_POINT */
    [OPT_MAX_STEPS] = "max_steps",          /* budget of steps for the run (0: no limit) */
    [OPT_FIRST_STEP] = "first_step",        /* s (0: CVODE's estimate) */
    [OPT_MAX_STEP] = "max_step",            /* s (0: no limit) */
    [OPT_MAX_ORDER] = "max_order",          /* 0: the method's (12 Adams, 5 BDF) */
    [OPT_LINEAR_SOLVER] = "linear_solver",  /* CCDYN_LINEAR_DENSE or _BLOCK */
};

/* the integrator's state (run->state) */
typedef struct {
    int nonlinear, block_newton, max_order;   /* the options, checked */
    long max_steps;
    double first_step, max_step;
    sun_context ctx;
    sun_vector y, atol;
    sun_matrix A;
    sun_linsol LS;
    sun_nonlinsol NLS;
    void *mem;
    int *roots_found;   /* n_roots */
    int flag;           /* CVODE's flag of the failed call */
} cvode_state;

#define STATE(run) ((cvode_state *)(run)->state)

static void on_sundials_error(int line, const char *func, const char *file, const char *msg,
                              int err_code, void *err_user_data, sun_context ctx)
{
    ccdyn_cvode *run = (ccdyn_cvode *)err_user_data;
    (void)line; (void)file; (void)ctx;
    snprintf(run->message, sizeof run->message, "%s (SUNDIALS error %d in %s)",
             msg ? msg : "", err_code, func ? func : "?");
}

static int rhs(sun_real t, sun_vector yv, sun_vector ydotv, void *user_data)
{
    return ccdyn_loop_rhs(t, N_VGetArrayPointer(yv), N_VGetArrayPointer(ydotv), user_data);
}

/* CVODE's Jacobian callback. Solving by blocks, the run keeps the terms K, C, H of the
   derivatives (ccdyn_loop_terms, no solves with H) in run->dout (column-major), which the
   block solver reads, and J holds only its exact top half [0, I] (the bottom half zero): the
   Newton matrix's gamma is read from there. Otherwise J is the whole Jacobian. */
static int jacobian(sun_real t, sun_vector yv, sun_vector fy, sun_matrix J, void *user_data,
                    sun_vector tmp1, sun_vector tmp2, sun_vector tmp3)
{
    ccdyn_cvode *run = (ccdyn_cvode *)user_data;
    double *a = SUNDenseMatrix_Data(J);
    const int n = run->n, m = 2 * n;
    (void)fy; (void)tmp1; (void)tmp2; (void)tmp3;
    if (!run->block_solver) return ccdyn_loop_jacobian(t, N_VGetArrayPointer(yv), a, run);
    if (ccdyn_loop_terms(t, N_VGetArrayPointer(yv), run->dout, run) != 0) return -1;
    memset(a, 0, (size_t)m * (size_t)m * sizeof(double));
    for (int r = 0; r < n; ++r) a[(size_t)(n + r) * m + r] = 1.0;
    return 0;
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

static void cvode_free(ccdyn_cvode *run)
{
    cvode_state *cv = STATE(run);
    if (!cv) return;
    if (cv->mem) CVodeFree(&cv->mem);
    if (cv->NLS) SUNNonlinSolFree(cv->NLS);
    if (cv->LS) SUNLinSolFree(cv->LS);
    if (cv->A) SUNMatDestroy(cv->A);
    if (cv->y) N_VDestroy(cv->y);
    if (cv->atol) N_VDestroy(cv->atol);
    if (cv->ctx) SUNContext_Free(&cv->ctx);
    free(cv->roots_found);
    free(cv);
    run->state = NULL;
}

/* the options from run->options into the state: 0, or -1 (run->message says which) */
static int cvode_options(ccdyn_cvode *run, cvode_state *cv)
{
    double v[N_OPTIONS];
    if (ccdyn_loop_option(run, OPT_NONLINEAR, CCDYN_CVODE_NEWTON, CCDYN_CVODE_FIXED_POINT, 1,
                          v + OPT_NONLINEAR)
        || ccdyn_loop_option(run, OPT_MAX_STEPS, 0, (double)LONG_MAX / 2, 1, v + OPT_MAX_STEPS)
        || ccdyn_loop_option(run, OPT_FIRST_STEP, 0, DBL_MAX, 0, v + OPT_FIRST_STEP)
        || ccdyn_loop_option(run, OPT_MAX_STEP, 0, DBL_MAX, 0, v + OPT_MAX_STEP)
        || ccdyn_loop_option(run, OPT_MAX_ORDER, 0, run->method == CCDYN_CVODE_BDF ? 5 : 12, 1,
                             v + OPT_MAX_ORDER)
        || ccdyn_loop_option(run, OPT_LINEAR_SOLVER, CCDYN_LINEAR_DENSE, CCDYN_LINEAR_BLOCK, 1,
                             v + OPT_LINEAR_SOLVER))
        return -1;
    cv->nonlinear = (int)v[OPT_NONLINEAR];
    cv->max_steps = (long)v[OPT_MAX_STEPS];
    cv->first_step = v[OPT_FIRST_STEP];
    cv->max_step = v[OPT_MAX_STEP];
    cv->max_order = (int)v[OPT_MAX_ORDER];
    cv->block_newton = v[OPT_LINEAR_SOLVER] == CCDYN_LINEAR_BLOCK;
    return 0;
}

static const char *cvode_create(ccdyn_cvode *run)
{
    const int n = run->n, n_roots = run->n_roots;
    cvode_state *cv = (cvode_state *)calloc(1, sizeof *cv);
    if (!cv) return "out of memory";
    run->state = cv;
    if (cvode_options(run, cv) != 0) return "bad integrator option";
    cv->roots_found = (int *)malloc((size_t)(n_roots > 0 ? n_roots : 1) * sizeof(int));
    if (!cv->roots_found) return "out of memory";
    if (SUNContext_Create(SUN_COMM_NULL_VALUE, &cv->ctx) != 0 || !cv->ctx)
        return "SUNContext_Create failed";
    /* errors go to run->message instead of stderr */
    SUNContext_ClearErrHandlers(cv->ctx);
    SUNContext_PushErrHandler(cv->ctx, on_sundials_error, run);

    cv->y = N_VNew_Serial(2 * n, cv->ctx);
    cv->atol = N_VNew_Serial(2 * n, cv->ctx);
    if (!cv->y || !cv->atol) return "N_VNew_Serial failed";
    memcpy(N_VGetArrayPointer(cv->y), run->y0, (size_t)(2 * n) * sizeof(double));
    memcpy(N_VGetArrayPointer(cv->atol), run->atol, (size_t)(2 * n) * sizeof(double));

    cv->mem = CVodeCreate(run->method, cv->ctx);   /* CCDYN_CVODE_ADAMS, _BDF: CVODE's values */
    if (!cv->mem) return "CVodeCreate failed";
    if (CVodeInit(cv->mem, rhs, run->t0, cv->y) != 0
        || CVodeSetUserData(cv->mem, run) != 0
        || CVodeSVtolerances(cv->mem, run->rtol, cv->atol) != 0
        || CVodeSetStopTime(cv->mem, run->t_stop) != 0
        || CVodeSetMaxNumSteps(cv->mem, LONG_MAX) != 0)
        return "CVODE setup failed";
    if (cv->nonlinear == CCDYN_CVODE_NEWTON) {
        cv->A = SUNDenseMatrix(2 * n, 2 * n, cv->ctx);
        cv->LS = cv->A ? SUNLinSol_Dense(cv->y, cv->A, cv->ctx) : NULL;
        if (!cv->LS || CVodeSetLinearSolver(cv->mem, cv->LS, cv->A) != 0)
            return "dense linear solver setup failed";
    } else {
        cv->NLS = SUNNonlinSol_FixedPoint(cv->y, 0, cv->ctx);
        if (!cv->NLS || CVodeSetNonlinearSolver(cv->mem, cv->NLS) != 0)
            return "fixed-point solver setup failed";
    }
    if ((cv->first_step > 0 && CVodeSetInitStep(cv->mem, cv->first_step) != 0)
        || (cv->max_step > 0 && CVodeSetMaxStep(cv->mem, cv->max_step) != 0)
        || (cv->max_order > 0 && CVodeSetMaxOrd(cv->mem, cv->max_order) != 0))
        return "bad first_step, max_step or max_order";
    if (n_roots > 0) {
        int *direction = cv->roots_found;  /* scratch: CVODE copies the directions */
        for (int k = 0; k < n_roots; ++k) direction[k] = -1;  /* falling through only */
        if (CVodeRootInit(cv->mem, n_roots, roots) != 0
            || CVodeSetRootDirection(cv->mem, direction) != 0
            || CVodeSetNoInactiveRootWarn(cv->mem) != 0)
            return "root finding setup failed";
    }
    return NULL;
}

static int cvode_set_jacobian(ccdyn_cvode *run, int kind)
{
    cvode_state *cv = STATE(run);
    if (kind == CCDYN_JACOBIAN_DIFFERENCE)
        return cv->nonlinear == CCDYN_CVODE_NEWTON && CVodeSetJacFn(cv->mem, NULL) != 0
               ? CCDYN_RUN_BAD_ARGUMENT : 0;
    if (cv->nonlinear != CCDYN_CVODE_NEWTON) {
        ccdyn_loop_message(run, "the analytic Jacobian needs the Newton solver (fixed point "
                           "uses none)");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    if (cv->block_newton && cv->LS && !run->block_solver) {
        /* the analytic Jacobian has the exact [[0, I], [A, B]] structure: solve by blocks
           (when this SUNDIALS build's linear solver table is one schur_linsol knows; else
           the run stays on the dense solver and ccdyn_cvode_block_newton says so) */
        sun_linsol block = schur_linsol(cv->LS, run->n, run->dout, cv->ctx);
        if (block) {
            if (CVodeSetLinearSolver(cv->mem, block, cv->A) != 0) {
                SUNLinSolFree(block);
                if (CVodeSetLinearSolver(cv->mem, cv->LS, cv->A) != 0)
                    return CCDYN_RUN_BAD_ARGUMENT;
            } else {
                SUNLinSolFree(cv->LS);
                cv->LS = block;
                run->block_solver = 1;
            }
        }
    }
    return CVodeSetJacFn(cv->mem, jacobian) != 0 ? CCDYN_RUN_BAD_ARGUMENT : 0;
}

static void stats_long(int (*get)(void *, long *), void *mem, double *out)
{
    long value = 0;
    get(mem, &value);
    *out = (double)value;
}

static void cvode_stats(const ccdyn_cvode *run, double *stats)
{
    int order = 0;
    double h = 0.0, t = run->t0;
    void *mem = STATE(run)->mem;
    stats_long(CVodeGetNumSteps, mem, stats + CCDYN_STAT_STEPS);
    stats_long(CVodeGetNumRhsEvals, mem, stats + CCDYN_STAT_RHS);
    stats_long(CVodeGetNumErrTestFails, mem, stats + CCDYN_STAT_ERR_TEST_FAILS);
    stats_long(CVodeGetNumNonlinSolvIters, mem, stats + CCDYN_STAT_NONLIN_ITERS);
    stats_long(CVodeGetNumNonlinSolvConvFails, mem, stats + CCDYN_STAT_NONLIN_FAILS);
    if (STATE(run)->nonlinear == CCDYN_CVODE_NEWTON) {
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
}

/* Limit the next CVode call (towards tout) to the steps left of the run's budget; 0 when
   none are left and reaching tout would need another step. */
static int budget(ccdyn_cvode *run, double tout)
{
    void *mem = STATE(run)->mem;
    const long max_steps = STATE(run)->max_steps;
    double nst = 0.0, tn = run->t0;
    if (max_steps <= 0) return 1;
    stats_long(CVodeGetNumSteps, mem, &nst);
    if (nst < (double)max_steps) {
        CVodeSetMaxNumSteps(mem, max_steps - (long)nst);
        return 1;
    }
    CVodeSetMaxNumSteps(mem, 1);  /* interpolation within the last step needs none */
    return run->started && CVodeGetCurrentTime(mem, &tn) == 0 && tout <= tn;
}

/* One CVode call towards tout (normal mode); the first call of a run takes one step in
   one-step mode towards t_stop, so that CVODE's initial step size depends on t_stop only,
   not on the first output or chunk time: the result is the same however the run is chunked
   and sampled. */
static int cvode_call(ccdyn_cvode *run, double tout, double *tret)
{
    cvode_state *cv = STATE(run);
    int flag;
    if (!run->started) {
        run->started = 1;
        if (!budget(run, run->t_stop)) return CV_TOO_MUCH_WORK_FLAG;
        flag = CVode(cv->mem, run->t_stop, cv->y, tret, CV_ONE_STEP_TASK);
        if (flag < 0 || flag == CV_ROOT_RETURN_FLAG) return flag;
    }
    if (!budget(run, tout)) return CV_TOO_MUCH_WORK_FLAG;
    return CVode(cv->mem, tout, cv->y, tret, CV_NORMAL_TASK);
}

static int cvode_advance(ccdyn_cvode *run, double tout, double *tret)
{
    cvode_state *cv = STATE(run);
    const int flag = cvode_call(run, tout, tret);
    memcpy(run->y, N_VGetArrayPointer(cv->y), (size_t)(2 * run->n) * sizeof(double));
    if (flag == CV_ROOT_RETURN_FLAG) return CCDYN_STEP_ROOT;
    if (flag < 0) {
        cv->flag = flag;
        return CCDYN_STEP_FAILED;
    }
    return CCDYN_STEP_REACHED;
}

/* after a failure the last accepted step is still CVODE's current state */
static int cvode_current(ccdyn_cvode *run, double *t, double *y)
{
    cvode_state *cv = STATE(run);
    double tn = run->t0, nst = 0.0;
    stats_long(CVodeGetNumSteps, cv->mem, &nst);
    if (nst > 0 && CVodeGetCurrentTime(cv->mem, &tn) == 0
        && CVodeGetDky(cv->mem, tn, 0, cv->y) == 0) {
        *t = tn;
        memcpy(y, N_VGetArrayPointer(cv->y), (size_t)(2 * run->n) * sizeof(double));
        return 1;
    }
    return 0;
}

static int cvode_event(ccdyn_cvode *run)
{
    cvode_state *cv = STATE(run);
    CVodeGetRootInfo(cv->mem, cv->roots_found);
    for (int k = 0; k < run->n_roots; ++k)
        if (cv->roots_found[k] != 0) return k;
    return 0;
}

static int cvode_failed(ccdyn_cvode *run)
{
    cvode_state *cv = STATE(run);
    if (cv->flag == CV_TOO_MUCH_WORK_FLAG && cv->max_steps > 0) {
        double nst = 0.0;
        stats_long(CVodeGetNumSteps, cv->mem, &nst);
        if (nst >= (double)cv->max_steps)
            snprintf(run->message, sizeof run->message,
                     "reached max_steps = %ld steps (CVODE flag %d)", cv->max_steps, cv->flag);
    } else if (!strcmp(run->message, "running")) {
        snprintf(run->message, sizeof run->message, "CVODE returned flag %d", cv->flag);
    }
    return CCDYN_RUN_SOLVER_FAILED;
}

/* the stepper's: CVODE never steps past its stop time (it is cleared once reached, so the
   stepper sets it again before every step) */
static int cvode_set_stop(ccdyn_cvode *run, double t_stop)
{
    cvode_state *cv = STATE(run);
    if (cv->mem && CVodeSetStopTime(cv->mem, t_stop) != 0) {
        ccdyn_loop_message(run, "CVodeSetStopTime refused the stop time");
        return CCDYN_RUN_BAD_ARGUMENT;
    }
    return 0;
}

/* At a jump of the input CVODE continues: no CVodeReInit. The state (q, qd) is continuous
   there, only qdd jumps; the history of the multistep method (its Nordsieck array) still
   holds the derivatives before the jump, so the next step's predictor is off by about
   h^2 times the jump, which the local error test sees (the step and order are cut where it
   matters). A restart would cost a cold start at every step (order 1, the initial step
   estimate), what a simulate call costs; tests/test_stepper.py checks the result against
   simulate with the equivalent actuation function. */
static void cvode_input_changed(ccdyn_cvode *run)
{
    (void)run;
}

const ccdyn_integrator ccdyn_cvode_integrator = {
    "cvode", N_OPTIONS, option_names, cvode_create, cvode_set_jacobian, cvode_advance,
    cvode_current, cvode_event, cvode_failed, cvode_stats, cvode_free, cvode_set_stop,
    cvode_input_changed};

int ccdyn_cvode_sundials_version(char *buffer, int size)
{
    return SUNDIALSGetVersion(buffer, size);
}
