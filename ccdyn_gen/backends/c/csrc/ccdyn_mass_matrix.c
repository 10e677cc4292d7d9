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
            /* T = K[:, :6] B, then B^T K_bb B: each entry's six products summed from 0 in
               the order k = 0..5, the loops over the contiguous index c innermost so that
               the compiler vectorizes them (the rows of B and T as separate pointers) */
            const double *B0 = B, *B1 = B + n, *B2 = B + 2 * n, *B3 = B + 3 * n,
                         *B4 = B + 4 * n, *B5 = B + 5 * n;
            for (int r = 0; r < 9; ++r) {
                const double *Kr = K + 9 * r;
                double *restrict Tr = T + r * n;
                for (int c = 0; c < own; ++c)
                    Tr[c] = 0.0 + Kr[0] * B0[c] + Kr[1] * B1[c] + Kr[2] * B2[c]
                            + Kr[3] * B3[c] + Kr[4] * B4[c] + Kr[5] * B5[c];
            }
            const double *T0 = T, *T1 = T + n, *T2 = T + 2 * n, *T3 = T + 3 * n,
                         *T4 = T + 4 * n, *T5 = T + 5 * n;
            for (int a = 0; a < own; ++a) {
                const double b0 = B0[a], b1 = B1[a], b2 = B2[a], b3 = B3[a], b4 = B4[a],
                             b5 = B5[a];
                double *restrict Ha = H + a * n;
                for (int c = 0; c <= a; ++c)
                    Ha[c] += 0.0 + b0 * T0[c] + b1 * T1[c] + b2 * T2[c] + b3 * T3[c]
                             + b4 * T4[c] + b5 * T5[c];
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

/* the columns of M a tiled solve holds in local variables (8: four SSE2 registers; the wide
   tile holds twice as many) */
#define SOLVE_TILE 8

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

/* cholesky_solve on the columns c0 .. c0 + w - 1 of M (row-major n x m, w <= SOLVE_TILE),
   the tile of the row being solved held in local variables across the substitution's sum:
   each entry goes through the same operations in the same order as in cholesky_solve (bit
   for bit), but the row is loaded and stored once per row, not once per term of the sum */
static void solve_columns(int n, const double *L, const double *inv_diag, int m, double *M,
                          int c0, int w)
{
    double acc[SOLVE_TILE];
    for (int i = 0; i < n; ++i) {
        double *Mi = M + (size_t)i * m + c0;
        for (int c = 0; c < w; ++c) acc[c] = Mi[c];
        for (int k = 0; k < i; ++k) {
            const double l = L[i * n + k], *Mk = M + (size_t)k * m + c0;
            for (int c = 0; c < w; ++c) acc[c] -= l * Mk[c];
        }
        for (int c = 0; c < w; ++c) Mi[c] = acc[c] * inv_diag[i];
    }
    for (int i = n - 1; i >= 0; --i) {
        double *Mi = M + (size_t)i * m + c0;
        for (int c = 0; c < w; ++c) acc[c] = Mi[c];
        for (int k = i + 1; k < n; ++k) {
            const double l = L[k * n + i], *Mk = M + (size_t)k * m + c0;
            for (int c = 0; c < w; ++c) acc[c] -= l * Mk[c];
        }
        for (int c = 0; c < w; ++c) Mi[c] = acc[c] * inv_diag[i];
    }
}

/* the same on a whole tile of W columns (W = SOLVE_TILE or 2 SOLVE_TILE, even) held in W / 2
   two-double vectors with the GNU extensions (SSE2 registers: the compiler left the scalar
   form scalar in the backward pass), otherwise in W scalars. The W / 2 sums are independent
   chains, so the wider tile keeps more subtractions in flight (the solve is bound by their
   latency, not by the arithmetic) while each entry still sees cholesky_solve's operations in
   its order. */
#if defined(__GNUC__) && !defined(CCDYN_PORTABLE)
typedef double pair_t __attribute__((vector_size(16)));
static inline pair_t pair_load(const double *x)
{
    pair_t v;
    memcpy(&v, x, sizeof v);
    return v;
}
#define LANES 2
typedef pair_t lane_t;
#define LANE_LOAD(x) pair_load(x)
#define LANE_SPLAT(x) ((pair_t){(x), (x)})
#define LANE_STORE(x, v) memcpy((x), &(v), sizeof(pair_t))
#else
#define LANES 1
typedef double lane_t;
#define LANE_LOAD(x) (*(x))
#define LANE_SPLAT(x) (x)
#define LANE_STORE(x, v) (*(x) = (v))
#endif

/* Row i of a tile of W columns from c0: M_i <- (M_i - sum_k l_k M_k) / d_i over k in [k0, k1),
   l_k = coef[k * stride] (a row of L in the forward sweep, a column in the backward one). */
ALWAYS_INLINE void solve_tile_row(int m, double *M, int c0, const int W, int i,
                                  const double *coef, int stride, int k0, int k1,
                                  double inv_diag_i)
{
    lane_t a[2 * SOLVE_TILE / LANES];
    double *Mi = M + (size_t)i * m + c0;
    for (int v = 0; v < W / LANES; ++v) a[v] = LANE_LOAD(Mi + LANES * v);
    for (int k = k0; k < k1; ++k) {
        const lane_t l = LANE_SPLAT(coef[k * stride]);
        const double *Mk = M + (size_t)k * m + c0;
        for (int v = 0; v < W / LANES; ++v) a[v] -= l * LANE_LOAD(Mk + LANES * v);
    }
    const lane_t d = LANE_SPLAT(inv_diag_i);
    for (int v = 0; v < W / LANES; ++v) {
        a[v] *= d;
        LANE_STORE(Mi + LANES * v, a[v]);
    }
}

ALWAYS_INLINE void solve_tile(int n, const double *L, const double *inv_diag, int m, double *M,
                              int c0, const int W)
{
    for (int i = 0; i < n; ++i)   /* L y = b: row i of L */
        solve_tile_row(m, M, c0, W, i, L + i * n, 1, 0, i, inv_diag[i]);
    for (int i = n - 1; i >= 0; --i)   /* L^T x = y: column i of L */
        solve_tile_row(m, M, c0, W, i, L + i, n, i + 1, n, inv_diag[i]);
}

/* M <- scale H^-1 M for many right-hand sides (m >= SOLVE_TILE: the derivatives' n x n),
   tile by tile of SOLVE_TILE columns (each column's system is independent of the others),
   bit for bit cholesky_solve's result */
static void cholesky_solve_tiled(int n, const double *L, const double *inv_diag,
                                 double scale, int m, double *M)
{
    int c0 = 0;
    for (; c0 + 2 * SOLVE_TILE <= m; c0 += 2 * SOLVE_TILE)
        solve_tile(n, L, inv_diag, m, M, c0, 2 * SOLVE_TILE);
    for (; c0 + SOLVE_TILE <= m; c0 += SOLVE_TILE) solve_tile(n, L, inv_diag, m, M, c0, SOLVE_TILE);
    if (c0 < m) solve_columns(n, L, inv_diag, m, M, c0, m - c0);
    if (scale != 1.0)
        for (size_t k = 0; k < (size_t)n * m; ++k) M[k] *= scale;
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
        default: cholesky_solve(n, L, inv_diag, scale, 1, M); return;   /* m known: one column */
        }
    } else if (m == n) {   /* the derivatives' n x n right-hand sides */
        switch (n) {
        case 3: cholesky_solve(3, L, inv_diag, scale, 3, M); return;
        case 6: cholesky_solve(6, L, inv_diag, scale, 6, M); return;
        case 9: cholesky_solve(9, L, inv_diag, scale, 9, M); return;
        case 12: cholesky_solve(12, L, inv_diag, scale, 12, M); return;
        }
    }
    if (m >= SOLVE_TILE) cholesky_solve_tiled(n, L, inv_diag, scale, m, M);
    else cholesky_solve(n, L, inv_diag, scale, m, M);
}
