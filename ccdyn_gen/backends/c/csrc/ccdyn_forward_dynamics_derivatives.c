/*
 * ccdyn derivatives: the forward dynamics' derivatives (Carpentier & Mansard, RSS 2018):
 * H dqdd/dq = d(J_act^T tau)/dq - dID/dq, H dqdd/dqd = -dID/dqd, H dqdd/dtau = J_act^T, the
 * derivatives of the recursion (ccdyn_recursion_derivatives.c) taken at qdd = FD(q, qd, tau),
 * and the terms K, C, H before H^-1 that the loop's block solve takes. One state per call;
 * the entry points of ccdyn_derivatives.h are in ccdyn_batch_derivatives.c. Hand-written.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_derivatives.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

/* tau_load = ID(q, qd, qdd) from the records (value kernels only): the forward dynamics' bias */
static void generalized_forces_from_records(int N, const double *q, const double *qd,
                                            const double *qdd, const double *p,
                                            const double *ext, double *work, double *tau)
{
    const chart_t *chart = chart_of(p);
    double base[9], motion[9], load[12];
    base_start(p, ext, 1, base);
    for (int i = 0; i < N; ++i) {
        double *s = derivative_record(work, i);
        const double *qi = q + 3 * i;
        chart->inertia(qi, qd + 3 * i, qdd + 3 * i, base, s + S_QV, s + S_M, s + S_F);
        if (rotating_slices(p)) {   /* the disks' load (before base moves on) */
            double rot[9];
            chart->disk_inertia(qi, qd + 3 * i, qdd + 3 * i, base, s + S_QV, s + S_M,
                                segment_params(p, i), rot);
            for (int k = 0; k < 9; ++k) s[S_F + k] += rot[k];
        }
        if (i < N - 1 || tip_params(N, p)[0] != 0.0) {
            chart->tip_motion(qi, qd + 3 * i, qdd + 3 * i, base, s + S_QV, motion);
            memcpy(base, motion, sizeof motion);
        }
    }
    backward_pass(N, p, base, ext ? ext + 9 : NULL, work, DERIVATIVE_LAYOUT, tau);
    const int d = damping_offset(p);
    for (int i = 0; i < N; ++i) {   /* + the extension, bending and damping loads, in turn */
        chart->elastic(q + 3 * i, qd + 3 * i, segment_params(p, i), load);
        for (int j = 0; j < 3; ++j)
            tau[3 * i + j] = tau[3 * i + j] + load[j] + load[3 + j] + load[d + j];
    }
}

/* the forward dynamics' part of the H-assembly scratch: H (n x n), then bias, rhs, qdd and
   col (n each) */
typedef struct { double *H, *bias, *rhs, *qdd, *col; } fd_scratch;

static fd_scratch fd_scratch_at(double *scratch, int n)
{
    fd_scratch f;
    f.H = scratch + 21 * n;
    f.bias = f.H + n * n;
    f.rhs = f.bias + n;
    f.qdd = f.rhs + n;
    f.col = f.qdd + n;
    return f;
}

/* One state's forward-dynamics derivatives before H^-1 is applied: with
   qdd = H^-1 (J_act^T tau - ID(q, qd, 0)) (ccdyn_forward_terms_gen: + gen, n more generalized
   forces held constant, their own derivatives not included), K = d(ID(q, qd, qdd) - J_act^T tau)/dq and
   C = dID/dqd at that qdd (dqdd/dq = -H^-1 K, dqdd/dqd = -H^-1 C), into dq and dqd; dtau
   (NULL: skipped) <- J_act^T; dw (NULL: skipped) <- J_tip^T (d tau / d w = -J_tip^T);
   H_out (NULL: skipped) <- H. Leaves qdd in qdd and H's Cholesky factor in H (inverse
   diagonal in col). */
int ccdyn_forward_terms(int N, const double *qb, const double *qdb, const double *taub,
                        const double *eb, const double *p, double *work, double *scratch,
                        double *dq, double *dqd, double *dtau, double *dw, double *H_out)
{
    return ccdyn_forward_terms_gen(N, qb, qdb, taub, eb, NULL, p, work, scratch, dq, dqd, dtau,
                                   dw, H_out);
}

int ccdyn_forward_terms_gen(int N, const double *qb, const double *qdb, const double *taub,
                            const double *eb, const double *gen, const double *p, double *work,
                            double *scratch, double *dq, double *dqd, double *dtau, double *dw,
                            double *H_out)
{
    const int n = 3 * N;
    const fd_scratch f = fd_scratch_at(scratch, n);
    double *H = f.H, *bias = f.bias, *rhs = f.rhs, *qdd = f.qdd, *col = f.col;
    const chart_t *chart = chart_of(p);
    double Jact[9], dJact[27];
    ccdyn_derivatives_prepare(N, qb, p, eb, work);
    ccdyn_assemble_mass_matrix(N, p, work, DERIVATIVE_LAYOUT, scratch, H);
    if (H_out) memcpy(H_out, H, sizeof(double) * n * n);
    memset(qdd, 0, sizeof(double) * n);
    generalized_forces_from_records(N, qb, qdb, qdd, p, eb, work, bias);
    /* rhs = J_act^T tau - ID(q, qd, 0); dtau <- J_act^T */
    if (dtau) memset(dtau, 0, sizeof(double) * n * n);
    for (int i = 0; i < N; ++i) {
        const double *t = taub + 3 * i;
        chart->actuation_d(qb + 3 * i, segment_params(p, i), Jact, dJact);
        for (int c = 0; c < 3; ++c) {
            rhs[3 * i + c] = Jact[c] * t[0] + Jact[3 + c] * t[1] + Jact[6 + c] * t[2]
                             - bias[3 * i + c];
            if (dtau)
                for (int a = 0; a < 3; ++a) dtau[(3 * i + c) * n + 3 * i + a] = Jact[3 * a + c];
        }
    }
    if (gen)   /* n more generalized forces, held: the qdd of the derivative pass only */
        for (int k = 0; k < n; ++k) rhs[k] += gen[k];
    int status = ccdyn_cholesky(n, H, col);
    if (status != CCDYN_OK) return status;
    memcpy(qdd, rhs, sizeof(double) * n);
    ccdyn_cholesky_solve(n, H, col, 1.0, 1, qdd);
    ccdyn_derivative_pass(N, qb, qdb, qdd, p, eb, work, dq, dqd, dw);
    for (int i = 0; i < N; ++i) {   /* dq -= d(J_act^T tau)/dq */
        const double *t = taub + 3 * i;
        chart->actuation_d(qb + 3 * i, segment_params(p, i), Jact, dJact);
        for (int c = 0; c < 3; ++c)
            for (int k = 0; k < 3; ++k)
                dq[(3 * i + c) * n + 3 * i + k] -= dJact[3 * c + k] * t[0]
                                                   + dJact[3 * (3 + c) + k] * t[1]
                                                   + dJact[3 * (6 + c) + k] * t[2];
    }
    return CCDYN_OK;
}

/* d qdd / d (q, qd, tau) of one state into out (3 x n x n), qdd itself into qdd_out (NULL:
   skipped) and d qdd / d w = H^-1 J_tip^T into dw (NULL: skipped); ext and scratch as for
   ccdyn_forward_terms. CCDYN_ERR_NOT_PD if H is not positive definite. */
int ccdyn_forward_dynamics_derivatives_one(int N, const double *q, const double *qd,
                                           const double *tau, const double *ext,
                                           const double *p, double *work, double *scratch,
                                           double *out, double *qdd_out, double *dw)
{
    const int n = 3 * N;
    const fd_scratch f = fd_scratch_at(scratch, n);   /* forward_terms leaves L, qdd, col */
    const double *L = f.H, *qdd = f.qdd, *col = f.col;
    double *dq = out, *dqd = out + n * n, *dtau = out + 2 * n * n;
    int status = ccdyn_forward_terms(N, q, qd, tau, ext, p, work, scratch, dq, dqd, dtau, dw,
                                     NULL);
    if (status != CCDYN_OK) return status;
    ccdyn_cholesky_solve(n, L, col, -1.0, n, dq);
    ccdyn_cholesky_solve(n, L, col, -1.0, n, dqd);
    ccdyn_cholesky_solve(n, L, col, 1.0, n, dtau);
    if (dw) ccdyn_cholesky_solve(n, L, col, -1.0, 6, dw);   /* H^-1 J_tip^T */
    if (qdd_out) memcpy(qdd_out, qdd, sizeof(double) * n);
    return CCDYN_OK;
}
