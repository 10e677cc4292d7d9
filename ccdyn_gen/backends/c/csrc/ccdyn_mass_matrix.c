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

#ifdef CCDYN_AVX2_DISPATCH
/* the general N's assembly built for AVX2 (ccdyn_internal.h): its loops over c vectorize four
   wide, the same sums in the same order */
TARGET_AVX2 static void assemble_mass_matrix_avx2(int N, const double *p, const double *seg,
                                                  const int *layout, double *scratch,
                                                  double *H)
{
    assemble_mass_matrix(N, p, seg, layout, scratch, H);
}
#endif

int ccdyn_baseline_builds_only = 0;

void ccdyn_use_baseline_builds(int level)
{
    ccdyn_baseline_builds_only = level;
}

/* the common sizes compiled with N known, so that the small loops unroll */
void ccdyn_assemble_mass_matrix(int N, const double *p, const double *seg, const int *layout,
                                double *scratch, double *H)
{
#ifdef CCDYN_AVX2_DISPATCH
    if (N > 4 && cpu_has_avx2()) {
        assemble_mass_matrix_avx2(N, p, seg, layout, scratch, H);
        return;
    }
#endif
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

/* The tiled solve: a tile of the columns of M is held in vectors of LANES doubles (the GNU
   vector extension) across the substitution's sum. Every entry goes through cholesky_solve's
   operations in its order (bit for bit), but a row of the tile is loaded and stored once per
   row, not once per term, and the tile's vectors are independent chains of subtractions, so
   a wide tile keeps several in flight (the solve is bound by their latency and by the loads,
   not by the arithmetic). The vectors are four doubles: on x86-64 the tiled solve is built
   twice (CCDYN_AVX2_DISPATCH, ccdyn_internal.h), for the baseline (SSE2: each vector two
   registers) and with AVX2 (one register). */
#if defined(__GNUC__) && !defined(CCDYN_PORTABLE)
#define LANES 4
typedef double lane_t __attribute__((vector_size(8 * LANES)));
/* the same vector at any double's address (aligned as a double, aliasing doubles): loads and
   stores of a row's LANES entries, no function returning a vector (whose ABI differs between
   the two builds) */
typedef double lane_at __attribute__((vector_size(8 * LANES), aligned(8), may_alias));
#define LANE_LOAD(x) (*(const lane_at *)(x))
#define LANE_SPLAT(x) ((lane_t){0} + (x))
#define LANE_STORE(x, v) (*(lane_at *)(x) = (v))
#else
#define LANES 1
typedef double lane_t;
#define LANE_LOAD(x) (*(x))
#define LANE_SPLAT(x) (x)
#define LANE_STORE(x, v) (*(x) = (v))
#endif

/* the widest tile, in vectors (the array's size): twelve chains of subtractions, 48 columns,
   n at N = 16. The AVX2 build takes it (twelve of its sixteen registers); the baseline takes
   8 (its vectors are two registers each, and there are sixteen) */
#define MAX_TILE_VECTORS 12

/* Row i of a tile of V vectors from column c0: M_i <- (M_i - sum_k l_k M_k) / d_i over k in
   [k0, k1), l_k = coef[k * stride] (a row of L in the forward sweep, a column in the backward
   one). */
ALWAYS_INLINE void solve_tile_row(int m, double *M, int c0, const int V, int i,
                                  const double *coef, int stride, int k0, int k1,
                                  double inv_diag_i)
{
    lane_t a[MAX_TILE_VECTORS];
    double *Mi = M + (size_t)i * m + c0;
    for (int v = 0; v < V; ++v) a[v] = LANE_LOAD(Mi + LANES * v);
    for (int k = k0; k < k1; ++k) {
        const lane_t l = LANE_SPLAT(coef[k * stride]);
        const double *Mk = M + (size_t)k * m + c0;
        for (int v = 0; v < V; ++v) a[v] -= l * LANE_LOAD(Mk + LANES * v);
    }
    const lane_t d = LANE_SPLAT(inv_diag_i);
    for (int v = 0; v < V; ++v) {
        a[v] *= d;
        LANE_STORE(Mi + LANES * v, a[v]);
    }
}

ALWAYS_INLINE void solve_tile(int n, const double *L, const double *inv_diag, int m, double *M,
                              int c0, const int V)
{
    for (int i = 0; i < n; ++i)   /* L y = b: row i of L */
        solve_tile_row(m, M, c0, V, i, L + i * n, 1, 0, i, inv_diag[i]);
    for (int i = n - 1; i >= 0; --i)   /* L^T x = y: column i of L */
        solve_tile_row(m, M, c0, V, i, L + i, n, i + 1, n, inv_diag[i]);
}

/* cholesky_solve on the columns c0 .. c0 + w - 1 of M (row-major n x m, w <= FEW_COLUMNS),
   the row being solved held in local variables across the substitution's sum: each entry
   goes through the same operations in the same order as in cholesky_solve (bit for bit), but
   the row is loaded and stored once per row, not once per term of the sum, and the w sums
   are independent chains side by side */
#define FEW_COLUMNS 8
ALWAYS_INLINE void solve_few(int n, const double *L, const double *inv_diag, int m, double *M,
                             int c0, const int w)
{
    double acc[FEW_COLUMNS];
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

/* solve_few with w known to the compiler, so that the w sums stay in registers */
static void solve_columns(int n, const double *L, const double *inv_diag, int m, double *M,
                          int c0, int w)
{
    switch (w) {
    case 1: solve_few(n, L, inv_diag, m, M, c0, 1); break;
    case 2: solve_few(n, L, inv_diag, m, M, c0, 2); break;
    case 3: solve_few(n, L, inv_diag, m, M, c0, 3); break;
    case 4: solve_few(n, L, inv_diag, m, M, c0, 4); break;
    case 5: solve_few(n, L, inv_diag, m, M, c0, 5); break;
    case 6: solve_few(n, L, inv_diag, m, M, c0, 6); break;
    case 7: solve_few(n, L, inv_diag, m, M, c0, 7); break;
    default: solve_few(n, L, inv_diag, m, M, c0, FEW_COLUMNS); break;
    }
}

/* M <- scale H^-1 M for many right-hand sides (m >= LANES: the derivatives' n x n), tile by
   tile of up to max_vectors vectors (each column's system is independent of the
   others), bit for bit cholesky_solve's result */
ALWAYS_INLINE void tiled_solve(int n, const double *L, const double *inv_diag, double scale,
                               int m, double *M, const int max_vectors)
{
    int c0 = 0;
    if (m <= FEW_COLUMNS) {   /* a few columns (the tip wrench's 6): all side by side */
        solve_columns(n, L, inv_diag, m, M, 0, m);
        c0 = m;
    }
    while (m - c0 >= LANES) {
        int V = (m - c0) / LANES;
        if (V > max_vectors) V = max_vectors;
        switch (V) {   /* V known to the compiler: the tile's vectors stay in registers */
        case 1: solve_tile(n, L, inv_diag, m, M, c0, 1); break;
        case 2: solve_tile(n, L, inv_diag, m, M, c0, 2); break;
        case 3: solve_tile(n, L, inv_diag, m, M, c0, 3); break;
        case 4: solve_tile(n, L, inv_diag, m, M, c0, 4); break;
        case 5: solve_tile(n, L, inv_diag, m, M, c0, 5); break;
        case 6: solve_tile(n, L, inv_diag, m, M, c0, 6); break;
        case 7: solve_tile(n, L, inv_diag, m, M, c0, 7); break;
        case 8: solve_tile(n, L, inv_diag, m, M, c0, 8); break;
        case 9: solve_tile(n, L, inv_diag, m, M, c0, 9); break;
        case 10: solve_tile(n, L, inv_diag, m, M, c0, 10); break;
        case 11: solve_tile(n, L, inv_diag, m, M, c0, 11); break;
        default: solve_tile(n, L, inv_diag, m, M, c0, MAX_TILE_VECTORS); break;
        }
        c0 += V * LANES;
    }
    if (c0 < m) solve_columns(n, L, inv_diag, m, M, c0, m - c0);
    if (scale != 1.0)
        for (size_t k = 0; k < (size_t)n * m; ++k) M[k] *= scale;
}

static void cholesky_solve_tiled(int n, const double *L, const double *inv_diag, double scale,
                                 int m, double *M)
{
    tiled_solve(n, L, inv_diag, scale, m, M, 8);
}

#ifdef CCDYN_AVX2_DISPATCH
TARGET_AVX2 static void cholesky_solve_tiled_avx2(
    int n, const double *L, const double *inv_diag, double scale, int m, double *M)
{
    tiled_solve(n, L, inv_diag, scale, m, M, MAX_TILE_VECTORS);
}
#endif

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
    if (m >= LANES) {
#ifdef CCDYN_AVX2_DISPATCH
        if (cpu_has_avx2()) {
            cholesky_solve_tiled_avx2(n, L, inv_diag, scale, m, M);
            return;
        }
#endif
        cholesky_solve_tiled(n, L, inv_diag, scale, m, M);
    }
    else cholesky_solve(n, L, inv_diag, scale, m, M);
}
