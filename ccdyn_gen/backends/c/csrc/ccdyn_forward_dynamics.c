/*
 * ccdyn: the forward dynamics of one state, qdd from H qdd = J_act^T tau - ID(q, qd, 0)
 * (Eqs. 39-41): the bias by the recursion (ccdyn_recursion.c), then H from Q_vv and Cholesky
 * (ccdyn_mass_matrix.c), H by Eq. 40, or the articulated bodies without H
 * (ccdyn_articulated.c). Hand-written; its derivatives are in
 * ccdyn_forward_dynamics_derivatives.c.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

/* qdd of one state from H qdd = J_act^T tau - ID(q, qd, 0) [+ gen] (Eq. 41) by `method`
   (CCDYN_FD_*: CCDYN_FD_DIRECT is resolved here), into out (n); ext: NULL or [base motion (9),
   tip wrench (6)]; gen: NULL or n generalized forces added to the right-hand side (loads at
   stations, ccdyn_kinematics.c). zero: the n doubles after the records in work (work +
   SEG_WORK N), all 0 (the entry point clears them once per call); the scratch of H, the
   right-hand side and the articulated bodies follows them. CCDYN_ERR_NOT_PD if H (or an
   articulated block) is not positive definite. */
int ccdyn_forward_dynamics_one(int N, int method, const double *q, const double *qd,
                               const double *tau, const double *ext, const double *gen,
                               const double *p, double *zero, double *work, double *out)
{
    const int n = 3 * N;
    if (method == CCDYN_FD_DIRECT)
        method = N >= CCDYN_FD_ABA_FROM ? CCDYN_FD_ABA : CCDYN_FD_CHOLESKY;
    double *H = zero + 22 * n, *rhs = H + n * n, *bias = rhs + n, *col = bias + n,
           *unit = col + n;
    double block[9];
    ccdyn_generalized_forces_one(N, q, qd, zero, p, ext, method != CCDYN_FD_PAPER, work, bias);
    /* rhs = J_act^T tau - ID(q, qd, 0) */
    for (int i = 0; i < N; ++i) {
        chart_of(p)->actuation(q + 3 * i, segment_params(p, i), block);
        for (int c = 0; c < 3; ++c)
            rhs[3 * i + c] = block[c] * tau[3 * i] + block[3 + c] * tau[3 * i + 1]
                             + block[6 + c] * tau[3 * i + 2] - bias[3 * i + c];
    }
    if (gen)
        for (int k = 0; k < n; ++k) rhs[k] += gen[k];
    if (method == CCDYN_FD_ABA) {   /* the records of the bias pass, scratch after zero */
        int status = ccdyn_articulated_solve(N, p, work, VALUE_LAYOUT, zero + n, rhs);
        if (status != CCDYN_OK) return status;
        memcpy(out, rhs, sizeof(double) * n);
        return CCDYN_OK;
    }
    if (method == CCDYN_FD_CHOLESKY) {
        ccdyn_mass_matrix_one(N, q, p, work, H, 1);   /* after the bias forces */
    } else {
        /* Eq. 40: h_alpha = ID(q, qd, delta_alpha) - ID(q, qd, 0), then symmetrize */
        memset(unit, 0, sizeof(double) * n);
        ccdyn_inertial_forces(N, q, qd, zero, p, WITH_GRAVITY, ext, NULL, work, bias);
        for (int a = 0; a < n; ++a) {
            unit[a] = 1.0;
            ccdyn_inertial_forces(N, q, qd, unit, p, WITH_GRAVITY, ext, NULL, work, col);
            unit[a] = 0.0;
            for (int r = 0; r < n; ++r) H[r * n + a] = col[r] - bias[r];
        }
        for (int r = 0; r < n; ++r)
            for (int c = 0; c < r; ++c) {
                double s = 0.5 * (H[r * n + c] + H[c * n + r]);
                H[r * n + c] = H[c * n + r] = s;
            }
    }
    int status = ccdyn_cholesky(n, H, col);
    if (status != CCDYN_OK) return status;
    ccdyn_cholesky_solve(n, H, col, 1.0, 1, rhs);
    memcpy(out, rhs, sizeof(double) * n);
    return CCDYN_OK;
}
