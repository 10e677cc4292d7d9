/*
 * ccdyn: what the library's own C files share and its users do not see (not declared to
 * cffi). Hand-written.
 */
#ifndef CCDYN_INTERNAL_H
#define CCDYN_INTERNAL_H

/* for functions the callers instantiate with small sizes known at compile time (the loops
   then unroll): ALWAYS_INLINE void f_n(int N, ...) plus a switch over the common N */
#if defined(__GNUC__)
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

#endif
