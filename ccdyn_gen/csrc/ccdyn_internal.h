/*
 * ccdyn: what the library's own C files share and its users do not see (not declared to
 * cffi). Hand-written.
 */
#ifndef CCDYN_INTERNAL_H
#define CCDYN_INTERNAL_H

#include <math.h>
#include "ccdyn.h"

/* for functions the callers instantiate with small sizes known at compile time (the loops
   then unroll): ALWAYS_INLINE void f_n(int N, ...) plus a switch over the common N.
   CCDYN_PORTABLE (define it on the command line) takes the plain C99 branch with any
   compiler, as a compiler without the GNU extensions would; the tests build the library so
   once (tests/test_c_portability.py). */
#if defined(__GNUC__) && !defined(CCDYN_PORTABLE)
#define ALWAYS_INLINE static inline __attribute__((always_inline))
#else
#define ALWAYS_INLINE static inline
#endif

/* H = sum_i E_i^T K_i E_i (+ the tip payload's term), from each segment's extended mass
   matrix K_i (81), tip rotation R_rel (9), tip offset (3) and tip Jacobian (18), read at
   seg + i * layout[0] + layout[1], layout[2], layout[3], layout[4]; H (n x n, n = 3 N) is
   exactly symmetric. scratch: 15 n doubles. */
void ccdyn_assemble_mass_matrix(int n_segments, const double *p, const double *seg,
                                const int *layout, double *scratch, double *H);

/* the integrals array of one segment in a chart (0 paper, 1 bending): the shortest series
   that reaches the last bit at this bending angle, or the closed form */
void ccdyn_chart_integrals(int chart, const double *qi, double *Qv);

/* which integrals kernel serves this segment: k < CCDYN_<CHART>_SERIES_LEVELS the series of
   range k (theta < CCDYN_<CHART>_SERIES_SWITCH_k), or that number for the closed form; arg:
   the kernel's input (theta, or in the bending chart sigma for a series, theta closed) */
int ccdyn_integrals_range(int chart, const double *qi, double *arg);

/* in-place Cholesky H = L L^T of an n x n row-major H (lower triangle), inv_diag (n) = 1 / L_jj;
   CCDYN_ERR_NOT_PD if H is not positive definite to working precision */
int ccdyn_cholesky(int n, double *H, double *inv_diag);

/* M <- scale (L L^T)^-1 M, M row-major n x m, from ccdyn_cholesky's L and inv_diag */
void ccdyn_cholesky_solve(int n, const double *L, const double *inv_diag, double scale, int m,
                          double *M);

/* ---- small helpers both recursions use ------------------------------------------------ */

/* a valid state of one segment: paper chart (theta, r, phi) theta > 0, r > 0; bending chart
   (tx, ty, L) L > 0 (straight, tx = ty = 0, is an ordinary state) */
static inline int paper_state_ok(const double *qi)
{
    return isfinite(qi[0]) && isfinite(qi[1]) && isfinite(qi[2]) && qi[0] > 0.0 && qi[1] > 0.0;
}

static inline int bending_state_ok(const double *qi)
{
    return isfinite(qi[0]) && isfinite(qi[1]) && isfinite(qi[2]) && qi[2] > 0.0;
}

/* the tip payload's parameters [m_p, o_x, o_y, o_z], after the segments' */
static inline const double *tip_params(int N, const double *p)
{
    return p + CCDYN_GLOBAL_PARAMS + CCDYN_SEGMENT_PARAMS * N;
}

static inline int finite_ok(int n, const double *v)
{
    for (int k = 0; k < n; ++k)
        if (!isfinite(v[k])) return 0;
    return 1;
}

static inline int is_flag(double v) { return v == 0.0 || v == 1.0; }

/* where the elastic kernels' damping load of the chosen model starts */
static inline int damping_offset(const double *p)
{
    return p[CCDYN_P_DAMPING_MODEL] != 0.0 ? 9 : 6;
}

/* out = R^T v (transpose = 1) or R v (transpose = 0), R row-major 3x3 */
static inline void rotate(const double *R, const double *v, int transpose, double *out)
{
    for (int a = 0; a < 3; ++a)
        out[a] = transpose ? R[a] * v[0] + R[3 + a] * v[1] + R[6 + a] * v[2]
                           : R[3 * a] * v[0] + R[3 * a + 1] * v[1] + R[3 * a + 2] * v[2];
}

static inline void cross(const double *u, const double *v, double *out)
{
    out[0] = u[1] * v[2] - u[2] * v[1];
    out[1] = u[2] * v[0] - u[0] * v[2];
    out[2] = u[0] * v[1] - u[1] * v[0];
}

#endif
