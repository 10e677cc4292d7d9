/*
 * ccdyn: the mass matrix H = sum_i E_i^T K_i E_i (+ the tip payload's term), assembled from
 * the records of a forward pass (ccdyn_recursion.c's, or the derivative recursion's: the same
 * assembly, so d tau / d qdd is H bit for bit), and the Cholesky factorization and solves of
 * the forward dynamics and its derivatives (the kernels themselves are ccdyn_internal.h's
 * cholesky and cholesky_solve, which the articulated bodies share). Hand-written.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

/* H = sum_i E_i^T K_i E_i (+ the payload's B_tip^T K_p B_tip), E_i = [B_i; S_i]: B_i (6 x n)
   maps qd to the base twist of segment i (only its first 3 i columns are nonzero), S_i picks
   segment i's rates. Segment i's extended mass matrix K_i (9 x 9), tip rotation R_rel (9), tip
   offset d (3) and tip Jacobian J (6 x 3) are read from the records (layout). The
   lower triangle is summed and mirrored, so H is exactly symmetric. scratch: 15 n doubles. */
ALWAYS_INLINE void assemble_mass_matrix(int N, const double *p, const double *seg,
                                        const int *layout, double *scratch, double *H)
{
    const int n = 3 * N;
    double *B = scratch, *T = scratch + 6 * n;   /* B: 6 x n, T: 9 x n, row stride n */
    const double *payload = tip_params(N, p);
    memset(H, 0, sizeof(double) * n * n);
    for (int i = 0; i < N; ++i) {
        const double *K = record_at(seg, layout, i, LAYOUT_K);
        const int own = 3 * i;
        for (int a = 0; a < 3; ++a)            /* K_qq */
            for (int c = 0; c <= a; ++c) H[(own + a) * n + own + c] += K[9 * (6 + a) + 6 + c];
        if (own > 0) {
            for (int r = 0; r < 9; ++r)        /* T = K[:, :6] B */
                for (int c = 0; c < own; ++c) {
                    double v = 0.0;
                    for (int k = 0; k < 6; ++k) v += K[9 * r + k] * B[k * n + c];
                    T[r * n + c] = v;
                }
            for (int a = 0; a < own; ++a)      /* B^T K_bb B */
                for (int c = 0; c <= a; ++c) {
                    double v = 0.0;
                    for (int k = 0; k < 6; ++k) v += B[k * n + a] * T[k * n + c];
                    H[a * n + c] += v;
                }
            for (int a = 0; a < 3; ++a)        /* K_qb B */
                for (int c = 0; c < own; ++c) H[(own + a) * n + c] += T[(6 + a) * n + c];
        }
        if (i == N - 1 && payload[0] == 0.0) break;
        /* B_{i+1} = R_rel^T ([dp + dpsi x d; dpsi] + J S_i), column by column in place */
        const double *R = record_at(seg, layout, i, LAYOUT_R);
        const double *d = record_at(seg, layout, i, LAYOUT_D), *J = record_at(seg, layout, i, LAYOUT_J);
        for (int c = 0; c < own + 3; ++c) {
            double dp[3], dpsi[3], rp[3], rpsi[3];
            if (c < own) {
                double pxd[3];
                for (int a = 0; a < 3; ++a) {
                    dp[a] = B[a * n + c];
                    dpsi[a] = B[(3 + a) * n + c];
                }
                cross(dpsi, d, pxd);
                for (int a = 0; a < 3; ++a) dp[a] += pxd[a];
            } else {
                for (int a = 0; a < 3; ++a) {
                    dp[a] = J[3 * a + (c - own)];
                    dpsi[a] = J[3 * (3 + a) + (c - own)];
                }
            }
            rotate(R, dp, 1, rp);
            rotate(R, dpsi, 1, rpsi);
            for (int a = 0; a < 3; ++a) {
                B[a * n + c] = rp[a];
                B[(3 + a) * n + c] = rpsi[a];
            }
        }
    }
    if (payload[0] != 0.0) {   /* B is now B_tip (6 x n), the tip twist */
        double Kp[36];
        ccdyn_payload_mass(payload, Kp);
        for (int r = 0; r < 6; ++r)
            for (int c = 0; c < n; ++c) {
                double v = 0.0;
                for (int k = 0; k < 6; ++k) v += Kp[6 * r + k] * B[k * n + c];
                T[r * n + c] = v;
            }
        for (int a = 0; a < n; ++a)
            for (int c = 0; c <= a; ++c) {
                double v = 0.0;
                for (int k = 0; k < 6; ++k) v += B[k * n + a] * T[k * n + c];
                H[a * n + c] += v;
            }
    }
    for (int a = 0; a < n; ++a)
        for (int c = 0; c < a; ++c) H[c * n + a] = H[a * n + c];
}

/* the common sizes compiled with N known, so that the small loops unroll */
void ccdyn_assemble_mass_matrix(int N, const double *p, const double *seg, const int *layout,
                                double *scratch, double *H)
{
    switch (N) {
    case 1: assemble_mass_matrix(1, p, seg, layout, scratch, H); break;
    case 2: assemble_mass_matrix(2, p, seg, layout, scratch, H); break;
    case 3: assemble_mass_matrix(3, p, seg, layout, scratch, H); break;
    case 4: assemble_mass_matrix(4, p, seg, layout, scratch, H); break;
    default: assemble_mass_matrix(N, p, seg, layout, scratch, H); break;
    }
}

/* reuse: the integrals, tip frames and K are those ccdyn_inertial_forces (WITH_MASS) left in
   work */
void ccdyn_mass_matrix_one(int N, const double *q, const double *p, double *work, double *H,
                           int reuse)
{
    const chart_t *chart = chart_of(p);
    for (int i = 0; i < N && !reuse; ++i) {
        const double *qi = q + 3 * i, *ps = segment_params(p, i);
        double mass = slice_mass(chart, p, ps, qi), *seg = work + SEG_WORK * i;
        chart->integrals(qi, seg + SEG_QV);
        chart->frame(qi, seg + SEG_QV, seg + SEG_R, seg + SEG_D, seg + SEG_J);
        chart->mass(qi, seg + SEG_QV, &mass, seg + SEG_K);
        if (rotating_slices(p)) add_disk_mass(chart, qi, seg + SEG_QV, &mass, ps, seg + SEG_K);
    }
    ccdyn_assemble_mass_matrix(N, p, work, VALUE_LAYOUT, work + SEG_WORK * N + 3 * N, H);
}

int ccdyn_cholesky(int n, double *H, double *inv_diag)
{
    switch (n) {
    case 3: return cholesky(3, H, inv_diag);
    case 6: return cholesky(6, H, inv_diag);
    case 9: return cholesky(9, H, inv_diag);
    case 12: return cholesky(12, H, inv_diag);
    default: return cholesky(n, H, inv_diag);
    }
}

void ccdyn_cholesky_solve(int n, const double *L, const double *inv_diag, double scale, int m,
                          double *M)
{
    if (m == 1) {
        switch (n) {
        case 3: cholesky_solve(3, L, inv_diag, scale, 1, M); return;
        case 6: cholesky_solve(6, L, inv_diag, scale, 1, M); return;
        case 9: cholesky_solve(9, L, inv_diag, scale, 1, M); return;
        case 12: cholesky_solve(12, L, inv_diag, scale, 1, M); return;
        }
    } else if (m == n) {   /* the derivatives' n x n right-hand sides */
        switch (n) {
        case 3: cholesky_solve(3, L, inv_diag, scale, 3, M); return;
        case 6: cholesky_solve(6, L, inv_diag, scale, 6, M); return;
        case 9: cholesky_solve(9, L, inv_diag, scale, 9, M); return;
        case 12: cholesky_solve(12, L, inv_diag, scale, 12, M); return;
        }
    }
    cholesky_solve(n, L, inv_diag, scale, m, M);
}
