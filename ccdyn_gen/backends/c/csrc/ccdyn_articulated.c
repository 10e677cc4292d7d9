/*
 * ccdyn: the forward dynamics by articulated bodies (CCDYN_FD_ABA; CCDYN_FD_DIRECT takes it
 * from CCDYN_FD_ABA_FROM segments on): H qdd = rhs in O(N) from the records of a forward pass,
 * without forming H. Hand-written; ccdyn_forward_dynamics.c calls it (it has no derivatives
 * of its own: the forward dynamics' derivatives are H^-1 times the recursion's,
 * ccdyn_forward_dynamics_derivatives.c).
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

/* ---- forward dynamics by articulated bodies ---------------------------------------------

   H qdd = rhs in O(N), from the records a forward pass with WITH_MASS left (K_i, R_i = R_rel,
   d_i, J_i), without forming H. Segment i is a body whose "joint" is its own three rates: with
   a_i (6) the base-point acceleration and angular acceleration of segment i (frame i) that qdd
   alone produces (velocity terms, gravity, the moving base and the tip wrench are in rhs
   through ID(q, qd, 0)), a_0 = 0 and

       a_{i+1} = X_i a_i + S_i x_i,   X_i = Rt_i T_i,   S_i = Rt_i J_i,
       T_i = [I, -[d_i]; 0, I] (base point -> tip point), Rt_i = diag(R_i^T, R_i^T),

   H = sum_i E_i^T K_i E_i (+ the payload's B_tip^T K_p B_tip) is the Hessian of
   f(x) = 1/2 sum_i [a_i; x_i]^T K_i [a_i; x_i] + 1/2 a_N^T K_p a_N - rhs^T x, and H x = rhs
   is its minimum. Eliminating x_{N-1}, ..., x_0 in turn leaves, as a function of a_i, the
   quadratic 1/2 a^T IA_i a - pA_i^T a of everything from segment i on (IA_i: the 6x6
   articulated inertia at segment i's base, frame i; pA_i: a wrench there). With
   K_i = [Kbb, Kbq; Kqb, Kqq] (base 6, own 3) and, from the child, IA = IA_{i+1} (K_p or 0
   beyond the last segment), pA = pA_{i+1} (0 there):

       M   = Rt^T IA Rt            (the child's inertia in frame i, at segment i's tip point)
       U   = Kbq + T^T M J         (6 x 3)       D = Kqq + J^T M J   (3 x 3, the Schur block)
       u   = rhs_i + J^T Rt^T pA                 y = D^-1 u,  W = D^-1 U^T
       IA_i = Kbb + T^T M T - U W,              pA_i = T^T Rt^T pA - U y

   (minimizing over x_i gives x_i = y - W a_i). Tip to base computes D (Cholesky; not
   positive definite: CCDYN_ERR_NOT_PD, H is positive definite exactly when every D is), W,
   y; base to tip then x_i = y_i - W_i a_i and a_{i+1} = R^T ([a_v + a_w x d; a_w] + J x_i).
   T^T acting on a wrench [f; n] is [f; n + d x f]. scratch: 21 N doubles (W, y). */

/* out = R M R^T, 3x3 blocks of a row-major 6x6 (row stride 6) */
static inline void rotate_block(const double *R, const double *M, double *out)
{
    double RM[9];
    for (int a = 0; a < 3; ++a)
        for (int c = 0; c < 3; ++c)
            RM[3 * a + c] = R[3 * a] * M[c] + R[3 * a + 1] * M[6 + c] + R[3 * a + 2] * M[12 + c];
    for (int a = 0; a < 3; ++a)
        for (int c = 0; c < 3; ++c)
            out[6 * a + c] = RM[3 * a] * R[3 * c] + RM[3 * a + 1] * R[3 * c + 1]
                             + RM[3 * a + 2] * R[3 * c + 2];
}

ALWAYS_INLINE int articulated_solve(int N, const double *p, const double *seg,
                                    const int *layout, double *scratch, double *x)
{
    double IA[36], pA[6];
    const double *payload = tip_params(N, p);
    int child = payload[0] != 0.0;   /* IA, pA hold a nonzero child */
    if (child) ccdyn_payload_mass(payload, IA);
    memset(pA, 0, sizeof pA);
    for (int i = N - 1; i >= 0; --i) {
        const double *K = record_at(seg, layout, i, LAYOUT_K);
        const double *R = record_at(seg, layout, i, LAYOUT_R);
        const double *d = record_at(seg, layout, i, LAYOUT_D);
        const double *J = record_at(seg, layout, i, LAYOUT_J);
        double *W = scratch + 21 * i, *y = W + 18;
        double M[36], MJ[18], U[18], D[9], inv_diag[3], u[3], pr[6];
        for (int a = 0; a < 3; ++a) {
            u[a] = x[3 * i + a];
            for (int c = 0; c < 3; ++c) D[3 * a + c] = K[9 * (6 + a) + 6 + c];
            for (int r = 0; r < 6; ++r) U[3 * r + a] = K[9 * r + 6 + a];
        }
        if (child) {
            for (int br = 0; br < 2; ++br)
                for (int bc = 0; bc < 2; ++bc)
                    rotate_block(R, IA + 18 * br + 3 * bc, M + 18 * br + 3 * bc);
            rotate(R, pA, 0, pr);
            rotate(R, pA + 3, 0, pr + 3);
            for (int r = 0; r < 6; ++r)   /* MJ = M J */
                for (int c = 0; c < 3; ++c) {
                    double v = 0.0;
                    for (int k = 0; k < 6; ++k) v += M[6 * r + k] * J[3 * k + c];
                    MJ[3 * r + c] = v;
                }
            for (int a = 0; a < 3; ++a) {
                for (int c = 0; c < 3; ++c) {   /* D += J^T M J */
                    double v = 0.0;
                    for (int k = 0; k < 6; ++k) v += J[3 * k + a] * MJ[3 * k + c];
                    D[3 * a + c] += v;
                }
                for (int k = 0; k < 6; ++k) u[a] += J[3 * k + a] * pr[k];
            }
            for (int c = 0; c < 3; ++c) {   /* U += T^T MJ: rows 3..5 += d x rows 0..2 */
                const double col[3] = {MJ[c], MJ[3 + c], MJ[6 + c]};
                double dx[3];
                cross(d, col, dx);
                for (int a = 0; a < 3; ++a) {
                    U[3 * a + c] += col[a];
                    U[3 * (3 + a) + c] += MJ[3 * (3 + a) + c] + dx[a];
                }
            }
        }
        if (cholesky(3, D, inv_diag) != CCDYN_OK) return CCDYN_ERR_NOT_PD;
        memcpy(y, u, sizeof u);
        cholesky_solve(3, D, inv_diag, 1.0, 1, y);
        if (i == 0) break;   /* a_0 = 0: IA_0, pA_0 and W_0 are not needed */
        for (int r = 0; r < 6; ++r)   /* W = D^-1 U^T, 3 x 6 */
            for (int a = 0; a < 3; ++a) W[6 * a + r] = U[3 * r + a];
        cholesky_solve(3, D, inv_diag, 1.0, 6, W);
        /* IA <- Kbb + T^T M T - U W (lower triangle, then mirrored), pA <- T^T pr - U y */
        if (child) {
            for (int r = 0; r < 6; ++r) {   /* M T: columns 3..5 += d x columns 0..2, by rows */
                double dx[3];
                cross(d, M + 6 * r, dx);
                for (int a = 0; a < 3; ++a) M[6 * r + 3 + a] += dx[a];
            }
            for (int c = 0; c < 6; ++c) {   /* T^T (M T): rows 3..5 += d x rows 0..2 */
                const double col[3] = {M[c], M[6 + c], M[12 + c]};
                double dx[3];
                cross(d, col, dx);
                for (int a = 0; a < 3; ++a) M[6 * (3 + a) + c] += dx[a];
            }
            double dxf[3];
            cross(d, pr, dxf);
            for (int a = 0; a < 3; ++a) pr[3 + a] += dxf[a];
        } else {
            memset(M, 0, sizeof M);
            memset(pr, 0, sizeof pr);
        }
        for (int r = 0; r < 6; ++r) {
            for (int c = 0; c <= r; ++c) {
                double v = K[9 * r + c] + M[6 * r + c];
                for (int a = 0; a < 3; ++a) v -= U[3 * r + a] * W[6 * a + c];
                IA[6 * r + c] = IA[6 * c + r] = v;
            }
            pA[r] = pr[r] - U[3 * r] * y[0] - U[3 * r + 1] * y[1] - U[3 * r + 2] * y[2];
        }
        child = 1;
    }
    double acc[6] = {0.0};   /* a_i */
    for (int i = 0; i < N; ++i) {
        const double *W = scratch + 21 * i, *y = W + 18;
        double *xi = x + 3 * i;
        for (int a = 0; a < 3; ++a) {
            double v = y[a];
            if (i > 0)
                for (int k = 0; k < 6; ++k) v -= W[6 * a + k] * acc[k];
            xi[a] = v;
        }
        if (i == N - 1) break;
        const double *R = record_at(seg, layout, i, LAYOUT_R);
        const double *d = record_at(seg, layout, i, LAYOUT_D);
        const double *J = record_at(seg, layout, i, LAYOUT_J);
        double t[6], wxd[3];
        cross(acc + 3, d, wxd);
        for (int a = 0; a < 3; ++a) {
            t[a] = acc[a] + wxd[a];
            t[3 + a] = acc[3 + a];
            for (int c = 0; c < 3; ++c) {
                t[a] += J[3 * a + c] * xi[c];
                t[3 + a] += J[3 * (3 + a) + c] * xi[c];
            }
        }
        rotate(R, t, 1, acc);
        rotate(R, t + 3, 1, acc + 3);
    }
    return CCDYN_OK;
}

/* H x = x (in place) by articulated_solve; the small N compiled with N known */
int ccdyn_articulated_solve(int N, const double *p, const double *seg, const int *layout,
                            double *scratch, double *x)
{
    switch (N) {
    case 1: return articulated_solve(1, p, seg, layout, scratch, x);
    case 2: return articulated_solve(2, p, seg, layout, scratch, x);
    default: return articulated_solve(N, p, seg, layout, scratch, x);
    }
}
