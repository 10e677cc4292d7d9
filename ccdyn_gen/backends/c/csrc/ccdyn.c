/*
 * ccdyn: the recursion of Algorithm 1 over any number of segments, the mass matrix, the
 * solvers and the public entry points of ccdyn.h. Hand-written; it calls the per-segment
 * kernels generated from the derivation (ccdyn_kernels.h) through one table per coordinate
 * chart, so every chart shares this code: a new chart is new kernels and one table row.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

/* per-segment scratch: extended force (9), R_rel (9), tip offset (3), tip Jacobian (18),
   integrals (MAX_INTEGRALS): what the forward pass leaves for the mass matrix to reuse; then
   the extended mass matrix K (81) */
#define SEG_F 0
#define SEG_R 9
#define SEG_D 18
#define SEG_J 21
#define SEG_QV 39
#define SEG_K (SEG_QV + MAX_INTEGRALS)
#define SEG_WORK (SEG_K + 81)

static const int LAYOUT[LAYOUT_SIZE] = {SEG_WORK, SEG_K, SEG_R, SEG_D, SEG_J, SEG_F};

/* ---- coordinate charts ------------------------------------------------------------------ */

/* paper chart (theta, r, phi): theta > 0, r > 0; bending chart (tx, ty, L): L > 0 (straight,
   tx = ty = 0, is an ordinary state) */
static int paper_state_ok(const double *qi)
{
    return isfinite(qi[0]) && isfinite(qi[1]) && isfinite(qi[2]) && qi[0] > 0.0 && qi[1] > 0.0;
}

static int bending_state_ok(const double *qi)
{
    return isfinite(qi[0]) && isfinite(qi[1]) && isfinite(qi[2]) && qi[2] > 0.0;
}

static double paper_arc_length(const double *qi) { return qi[0] * qi[1]; }

static void paper_arc_length_gradient(const double *qi, double *gradient)
{
    gradient[0] = qi[1];
    gradient[1] = qi[0];
    gradient[2] = 0.0;
}

static double bending_arc_length(const double *qi) { return qi[2]; }

static void bending_arc_length_gradient(const double *qi, double *gradient)
{
    (void)qi;
    gradient[0] = gradient[1] = 0.0;
    gradient[2] = 1.0;
}

/* ---- the integrals by range of the bending angle ------------------------------------------ */

#if CCDYN_PAPER_SERIES_LEVELS != 3 || CCDYN_BENDING_SERIES_LEVELS != 4
#error "the tables below expect 3 (paper) and 4 (bending) series kernels by range"
#endif

static const double PAPER_SWITCHES[] = {CCDYN_PAPER_SERIES_SWITCH_0, CCDYN_PAPER_SERIES_SWITCH_1,
                                        CCDYN_PAPER_SERIES_SWITCH_2};
static const double BENDING_SWITCHES[] = {
    CCDYN_BENDING_SERIES_SWITCH_0, CCDYN_BENDING_SERIES_SWITCH_1, CCDYN_BENDING_SERIES_SWITCH_2,
    CCDYN_BENDING_SERIES_SWITCH_3};

/* which integrals kernel serves this segment (chart 0 paper, 1 bending): k <
   CCDYN_<CHART>_SERIES_LEVELS the series of range k (theta < CCDYN_<CHART>_SERIES_SWITCH_k),
   or that number for the closed form, the shortest series that reaches the last bit at this
   bending angle (docs/model.md, "Near-straight segments"); arg: the kernel's input (theta, or
   in the bending chart sigma for a series, theta closed) */
static int integrals_range(int chart, const double *qi, double *arg)
{
    if (chart == 0) {
        arg[0] = qi[0];
        for (int k = 0; k < CCDYN_PAPER_SERIES_LEVELS; ++k)
            if (qi[0] < PAPER_SWITCHES[k]) return k;
        return CCDYN_PAPER_SERIES_LEVELS;
    }
    const double sigma = qi[0] * qi[0] + qi[1] * qi[1];
    arg[0] = sigma;
    for (int k = 0; k < CCDYN_BENDING_SERIES_LEVELS; ++k)
        if (sigma < BENDING_SWITCHES[k] * BENDING_SWITCHES[k]) return k;
    arg[0] = sqrt(sigma);
    return CCDYN_BENDING_SERIES_LEVELS;
}

typedef void (*integrals_fn)(const double *arg, double *Qv);

/* the integrals and their derivatives by range, closed form last */
static const integrals_fn PAPER_INTEGRALS[] = {
    ccdyn_segment_integrals_series_0, ccdyn_segment_integrals_series_1,
    ccdyn_segment_integrals_series_2, ccdyn_segment_integrals_closed};
static const integrals_fn PAPER_DERIVATIVES[] = {
    ccdyn_segment_integrals_series_0_derivative, ccdyn_segment_integrals_series_1_derivative,
    ccdyn_segment_integrals_series_2_derivative, ccdyn_segment_integrals_closed_derivative};
static const integrals_fn BENDING_INTEGRALS[] = {
    ccdyn_bending_segment_integrals_series_0, ccdyn_bending_segment_integrals_series_1,
    ccdyn_bending_segment_integrals_series_2, ccdyn_bending_segment_integrals_series_3,
    ccdyn_bending_segment_integrals_closed};
static const integrals_fn BENDING_DERIVATIVES[] = {
    ccdyn_bending_segment_integrals_series_0_derivative,
    ccdyn_bending_segment_integrals_series_1_derivative,
    ccdyn_bending_segment_integrals_series_2_derivative,
    ccdyn_bending_segment_integrals_series_3_derivative,
    ccdyn_bending_segment_integrals_closed_derivative};

/* the kernel of this segment's range from one of the tables above */
static void by_range(const integrals_fn *kernels, int chart, const double *qi, double *out)
{
    double arg;
    kernels[integrals_range(chart, qi, &arg)](&arg, out);
}

static void paper_integrals(const double *qi, double *Qv) { by_range(PAPER_INTEGRALS, 0, qi, Qv); }

static void paper_integrals_derivative(const double *qi, double *dQv)
{
    by_range(PAPER_DERIVATIVES, 0, qi, dQv);
}

static void bending_integrals(const double *qi, double *Qv)
{
    by_range(BENDING_INTEGRALS, 1, qi, Qv);
}

static void bending_integrals_derivative(const double *qi, double *dQv)
{
    by_range(BENDING_DERIVATIVES, 1, qi, dQv);
}

const chart_t ccdyn_charts[2] = {
    {.state_ok = paper_state_ok, .arc_length = paper_arc_length,
     .arc_length_gradient = paper_arc_length_gradient, .integrals = paper_integrals,
     .integrals_derivative = paper_integrals_derivative, .frame = ccdyn_segment_frame,
     .frame_d = ccdyn_segment_frame_derivatives, .mass = ccdyn_segment_mass,
     .forward = ccdyn_segment_forward, .forward_mass = ccdyn_segment_forward_mass,
     .inertia = ccdyn_segment_inertia, .tip_motion = ccdyn_segment_tip_motion,
     .inertia_d = ccdyn_segment_inertia_derivatives,
     .forward_d = ccdyn_segment_forward_derivatives, .elastic = ccdyn_segment_elastic,
     .elastic_d = ccdyn_segment_elastic_derivatives, .actuation = ccdyn_segment_actuation,
     .actuation_d = ccdyn_segment_actuation_derivatives, .potential = ccdyn_segment_potential,
     .disk_inertia = ccdyn_segment_disk_inertia, .disk_mass = ccdyn_segment_disk_mass},
    {.state_ok = bending_state_ok, .arc_length = bending_arc_length,
     .arc_length_gradient = bending_arc_length_gradient, .integrals = bending_integrals,
     .integrals_derivative = bending_integrals_derivative, .frame = ccdyn_bending_segment_frame,
     .frame_d = ccdyn_bending_segment_frame_derivatives, .mass = ccdyn_bending_segment_mass,
     .forward = ccdyn_bending_segment_forward,
     .forward_mass = ccdyn_bending_segment_forward_mass,
     .inertia = ccdyn_bending_segment_inertia, .tip_motion = ccdyn_bending_segment_tip_motion,
     .inertia_d = ccdyn_bending_segment_inertia_derivatives,
     .forward_d = ccdyn_bending_segment_forward_derivatives,
     .elastic = ccdyn_bending_segment_elastic,
     .elastic_d = ccdyn_bending_segment_elastic_derivatives,
     .actuation = ccdyn_bending_segment_actuation,
     .actuation_d = ccdyn_bending_segment_actuation_derivatives,
     .potential = ccdyn_bending_segment_potential,
     .disk_inertia = ccdyn_bending_segment_disk_inertia,
     .disk_mass = ccdyn_bending_segment_disk_mass},
};

/* slice inertia model "disk": the slices' rotational inertia is added */
static int rotating_slices(const double *p) { return p[CCDYN_P_SLICE_INERTIA] != 0.0; }

/* ---- recursion (Algorithm 1) ------------------------------------------------------------ */

int ccdyn_n_dof(int n_segments) { return n_segments < 1 ? CCDYN_ERR_SIZE : 3 * n_segments; }

int ccdyn_param_size(int n_segments)
{
    return n_segments < 1 ? CCDYN_ERR_SIZE
                          : CCDYN_GLOBAL_PARAMS + CCDYN_SEGMENT_PARAMS * n_segments
                                + CCDYN_TIP_PARAMS;
}


int ccdyn_work_size(int n_segments)
{
    int n = 3 * n_segments;
    return n_segments < 1 ? CCDYN_ERR_SIZE : SEG_WORK * n_segments + 27 * n + n * n;
}

/* K += the extended mass matrix of the slices' rotation (slice inertia model "disk") */
static void add_disk_mass(const chart_t *chart, const double *qi, const double *Qv,
                          const double *mass, const double *ps, double *K)
{
    double Krot[81];
    chart->disk_mass(qi, Qv, mass, ps, Krot);
    for (int k = 0; k < 81; ++k) K[k] += Krot[k];
}


/* Inertia (+ gravity if with_gravity) generalized forces of one state, written to tau,
   with the base frame's motion base_motion (NULL: fixed; else world-frame angular velocity,
   angular acceleration and base-point acceleration, 9) and a world-frame wrench
   tip_wrench (NULL: none; else force and moment at the tip point, 6) on the robot, which
   enters as -J_tip^T w. The tip payload (tip_params) rides on the tip frame's motion. */
#define WITH_GRAVITY 1   /* inertial_forces flags */
#define WITH_MASS 2      /* also leave each segment's extended mass matrix K in work */

static void inertial_forces(int N, const double *q, const double *qd, const double *qdd,
                            const double *p, int flags, const double *base_motion,
                            const double *tip_wrench, double *work, double *tau)
{
    const chart_t *chart = chart_of(p);
    double base[9], motion[9];
    base_start(p, base_motion, flags & WITH_GRAVITY, base);
    for (int i = 0; i < N; ++i) {
        double *seg = work + SEG_WORK * i;
        const double *qi = q + 3 * i, *ps = segment_params(p, i);
        double mass = slice_mass(chart, p, ps, qi), *Qv = seg + SEG_QV;
        chart->integrals(qi, Qv);
        if (flags & WITH_MASS)
            chart->forward_mass(qi, qd + 3 * i, qdd + 3 * i, base, Qv, &mass, seg + SEG_F,
                                seg + SEG_R, seg + SEG_D, seg + SEG_J, motion, seg + SEG_K);
        else
            chart->forward(qi, qd + 3 * i, qdd + 3 * i, base, Qv, &mass, seg + SEG_F,
                           seg + SEG_R, seg + SEG_D, seg + SEG_J, motion);
        if (rotating_slices(p)) {   /* the disks' load, and K (before base moves on) */
            double rot[9];
            chart->disk_inertia(qi, qd + 3 * i, qdd + 3 * i, base, Qv, &mass, ps, rot);
            for (int k = 0; k < 9; ++k) seg[SEG_F + k] += rot[k];
            if (flags & WITH_MASS) add_disk_mass(chart, qi, Qv, &mass, ps, seg + SEG_K);
        }
        memcpy(base, motion, sizeof motion);
    }
    /* base is now the tip frame's motion, which the payload rides on */
    backward_pass(N, p, base, tip_wrench, work, LAYOUT, tau);
}

/* elastic load of segment i: [extension, bending, damping (paper), damping (isotropic)] */
static void segment_elastic(const double *q, const double *qd, const double *p, int i,
                            double *load)
{
    chart_of(p)->elastic(q + 3 * i, qd + 3 * i, segment_params(p, i), load);
}


static void elastic_loads(int N, const double *q, const double *qd, const double *p,
                          double *ext, double *bnd, double *dmp)
{
    double load[12];
    const int d = damping_offset(p);
    for (int i = 0; i < N; ++i) {
        segment_elastic(q, qd, p, i, load);
        for (int j = 0; j < 3; ++j) {
            ext[3 * i + j] = load[j];
            bnd[3 * i + j] = load[3 + j];
            dmp[3 * i + j] = load[d + j];
        }
    }
}

/* ext: NULL or [base motion (9), tip wrench (6)], world frame */
static void generalized_forces_one(int N, const double *q, const double *qd, const double *qdd,
                                   const double *p, const double *ext, int with_mass,
                                   double *work, double *out)
{
    double load[12];
    const int d = damping_offset(p);
    inertial_forces(N, q, qd, qdd, p, WITH_GRAVITY | (with_mass ? WITH_MASS : 0), ext,
                    ext ? ext + 9 : NULL, work, out);
    for (int i = 0; i < N; ++i) {
        segment_elastic(q, qd, p, i, load);
        for (int j = 0; j < 3; ++j) out[3 * i + j] += load[j] + load[3 + j] + load[d + j];
    }
}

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

/* reuse: the integrals, tip frames and K are those inertial_forces (WITH_MASS) left in work */
static void mass_matrix_one(int N, const double *q, const double *p, double *work, double *H,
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
    ccdyn_assemble_mass_matrix(N, p, work, LAYOUT, work + SEG_WORK * N + 3 * N, H);
}

static void actuator_jacobian_one(int N, const double *q, const double *p, double *J)
{
    const int n = 3 * N;
    double block[9];
    memset(J, 0, sizeof(double) * n * n);
    for (int i = 0; i < N; ++i) {
        chart_of(p)->actuation(q + 3 * i, segment_params(p, i), block);
        for (int a = 0; a < 3; ++a)
            for (int c = 0; c < 3; ++c) J[(3 * i + a) * n + 3 * i + c] = block[3 * a + c];
    }
}

/* solve the 3x3 system A^T x = b (A row-major) by Gaussian elimination with partial pivoting */
static int solve3_transposed(const double *A, const double *b, double *x)
{
    double M[3][4];
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) M[r][c] = A[3 * c + r];
        M[r][3] = b[r];
    }
    for (int c = 0; c < 3; ++c) {
        int piv = c;
        for (int r = c + 1; r < 3; ++r)
            if (fabs(M[r][c]) > fabs(M[piv][c])) piv = r;
        if (M[piv][c] == 0.0) return CCDYN_ERR_SINGULAR;
        for (int k = 0; k < 4; ++k) {
            double t = M[c][k];
            M[c][k] = M[piv][k];
            M[piv][k] = t;
        }
        for (int r = c + 1; r < 3; ++r) {
            double f = M[r][c] / M[c][c];
            for (int k = c; k < 4; ++k) M[r][k] -= f * M[c][k];
        }
    }
    for (int r = 2; r >= 0; --r) {
        double s = M[r][3];
        for (int k = r + 1; k < 3; ++k) s -= M[r][k] * x[k];
        x[r] = s / M[r][r];
    }
    return CCDYN_OK;
}

/* in-place Cholesky H = L L^T (lower triangle); inv_diag = 1 / L[j][j] (one division and one
   square root per column, multiplications elsewhere) */
ALWAYS_INLINE int cholesky(int n, double *H, double *inv_diag)
{
    for (int j = 0; j < n; ++j) {
        double d = H[j * n + j];
        for (int k = 0; k < j; ++k) d -= H[j * n + k] * H[j * n + k];
        if (!(d > 0.0)) return CCDYN_ERR_NOT_PD;
        d = sqrt(d);
        H[j * n + j] = d;
        inv_diag[j] = 1.0 / d;
        for (int i = j + 1; i < n; ++i) {
            double s = H[i * n + j];
            for (int k = 0; k < j; ++k) s -= H[i * n + k] * H[j * n + k];
            H[i * n + j] = s * inv_diag[j];
        }
    }
    return CCDYN_OK;
}

/* M <- scale (L L^T)^-1 M for M row-major n x m: substitution on whole rows */
ALWAYS_INLINE void cholesky_solve(int n, const double *L, const double *inv_diag, double scale,
                                  int m, double *M)
{
    for (int i = 0; i < n; ++i) {
        double *Mi = M + i * m;
        for (int k = 0; k < i; ++k) {
            const double l = L[i * n + k], *Mk = M + k * m;
            for (int c = 0; c < m; ++c) Mi[c] -= l * Mk[c];
        }
        for (int c = 0; c < m; ++c) Mi[c] *= inv_diag[i];
    }
    for (int i = n - 1; i >= 0; --i) {
        double *Mi = M + i * m;
        for (int k = i + 1; k < n; ++k) {
            const double l = L[k * n + i], *Mk = M + k * m;
            for (int c = 0; c < m; ++c) Mi[c] -= l * Mk[c];
        }
        for (int c = 0; c < m; ++c) Mi[c] *= inv_diag[i];
    }
    if (scale != 1.0)
        for (int k = 0; k < n * m; ++k) M[k] *= scale;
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
static int articulated_solve_n(int N, const double *p, const double *seg, const int *layout,
                               double *scratch, double *x)
{
    switch (N) {
    case 1: return articulated_solve(1, p, seg, layout, scratch, x);
    case 2: return articulated_solve(2, p, seg, layout, scratch, x);
    default: return articulated_solve(N, p, seg, layout, scratch, x);
    }
}

/* the checks of params_status (ccdyn_internal.h); n = 3 n_segments from here on */
#define CHECK_SIZES()                                                   \
    {                                                                   \
        const int params_ = params_status(n_segments, n_batch, p);     \
        if (params_ != CCDYN_OK) return params_;                        \
    }                                                                   \
    const int n = 3 * n_segments;                                       \
    (void)n;

#define EXT_SIZE CCDYN_EXT_SIZE   /* per state: base motion (9), tip wrench (6), world frame */

int ccdyn_generalized_forces_ext(int n_segments, int n_batch, const double *q, const double *qd,
                                 const double *qdd, const double *ext, const double *p,
                                 double *work, double *out)
{
    CHECK_SIZES();
    if (!batch_ok(n_segments, n_batch, q, qd, qdd, ext, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b, *qddb = qdd + n * b;
        generalized_forces_one(n_segments, qb, qdb, qddb, p, ext ? ext + EXT_SIZE * b : NULL,
                               0, work, out + n * b);
    }
    return finite_ok(n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_generalized_forces(int n_segments, int n_batch, const double *q, const double *qd,
                             const double *qdd, const double *p, double *work, double *out)
{
    return ccdyn_generalized_forces_ext(n_segments, n_batch, q, qd, qdd, NULL, p, work, out);
}

/* terms: 5 (inertia, gravity, extension, bending, damping) or 6 (and external) per state */
static int load_terms(int n_segments, int n_batch, const double *q, const double *qd,
                      const double *qdd, const double *ext, int terms, const double *p,
                      double *work, double *out)
{
    CHECK_SIZES();
    double *zero = work + SEG_WORK * n_segments;
    if (!batch_ok(n_segments, n_batch, q, qd, qdd, ext, p)) return CCDYN_ERR_STATE;
    memset(zero, 0, sizeof(double) * n);
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b, *qddb = qdd + n * b;
        const double *eb = ext ? ext + EXT_SIZE * b : NULL;
        double *o = out + terms * n * b;
        inertial_forces(n_segments, qb, qdb, qddb, p, 0, eb, NULL, work, o);
        inertial_forces(n_segments, qb, zero, zero, p, WITH_GRAVITY, NULL, NULL, work, o + n);
        elastic_loads(n_segments, qb, qdb, p, o + 2 * n, o + 3 * n, o + 4 * n);
        if (terms == 6) {
            if (eb)
                inertial_forces(n_segments, qb, zero, zero, p, 0, NULL, eb + 9, work, o + 5 * n);
            else
                memset(o + 5 * n, 0, sizeof(double) * n);
        }
    }
    return finite_ok(terms * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_load_terms(int n_segments, int n_batch, const double *q, const double *qd,
                     const double *qdd, const double *p, double *work, double *out)
{
    return load_terms(n_segments, n_batch, q, qd, qdd, NULL, 5, p, work, out);
}

int ccdyn_load_terms_ext(int n_segments, int n_batch, const double *q, const double *qd,
                         const double *qdd, const double *ext, const double *p, double *work,
                         double *out)
{
    return load_terms(n_segments, n_batch, q, qd, qdd, ext, 6, p, work, out);
}

int ccdyn_mass_matrix(int n_segments, int n_batch, const double *q, const double *p,
                      double *work, double *out)
{
    CHECK_SIZES();
    if (!batch_ok(n_segments, n_batch, q, NULL, NULL, NULL, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        mass_matrix_one(n_segments, q + n * b, p, work, out + n * n * b, 0);
    }
    return finite_ok(n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_actuator_jacobian(int n_segments, int n_batch, const double *q, const double *p,
                            double *out)
{
    CHECK_SIZES();
    if (!batch_ok(n_segments, n_batch, q, NULL, NULL, NULL, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        actuator_jacobian_one(n_segments, q + n * b, p, out + n * n * b);
    }
    return finite_ok(n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_inverse_dynamics_ext(int n_segments, int n_batch, const double *q, const double *qd,
                               const double *qdd, const double *ext, const double *p,
                               double *work, double *out)
{
    CHECK_SIZES();
    double block[9], load[3];
    if (!batch_ok(n_segments, n_batch, q, qd, qdd, ext, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b, *qddb = qdd + n * b;
        double *o = out + n * b;
        generalized_forces_one(n_segments, qb, qdb, qddb, p, ext ? ext + EXT_SIZE * b : NULL,
                               0, work, o);
        for (int i = 0; i < n_segments; ++i) {
            chart_of(p)->actuation(qb + 3 * i, segment_params(p, i), block);
            memcpy(load, o + 3 * i, sizeof load);
            if (solve3_transposed(block, load, o + 3 * i) != CCDYN_OK) return CCDYN_ERR_SINGULAR;
        }
    }
    return finite_ok(n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_inverse_dynamics(int n_segments, int n_batch, const double *q, const double *qd,
                           const double *qdd, const double *p, double *work, double *out)
{
    return ccdyn_inverse_dynamics_ext(n_segments, n_batch, q, qd, qdd, NULL, p, work, out);
}

int ccdyn_forward_dynamics_ext(int n_segments, int n_batch, int method, const double *q,
                               const double *qd, const double *tau, const double *ext,
                               const double *p, double *work, double *out)
{
    CHECK_SIZES();
    if (method < CCDYN_FD_DIRECT || method > CCDYN_FD_CHOLESKY) return CCDYN_ERR_SIZE;
    if (method == CCDYN_FD_DIRECT)
        method = n_segments >= CCDYN_FD_ABA_FROM ? CCDYN_FD_ABA : CCDYN_FD_CHOLESKY;
    double *base = work + SEG_WORK * n_segments;
    double *zero = base, *H = base + 22 * n, *rhs = H + n * n, *bias = rhs + n,
           *col = bias + n, *unit = col + n;
    double block[9];
    if (!batch_ok(n_segments, n_batch, q, qd, tau, ext, p)) return CCDYN_ERR_STATE;
    memset(zero, 0, sizeof(double) * n);
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b, *taub = tau + n * b;
        const double *eb = ext ? ext + EXT_SIZE * b : NULL;
        generalized_forces_one(n_segments, qb, qdb, zero, p, eb, method != CCDYN_FD_PAPER,
                               work, bias);
        /* rhs = J_act^T tau - ID(q, qd, 0) */
        for (int i = 0; i < n_segments; ++i) {
            chart_of(p)->actuation(qb + 3 * i, segment_params(p, i), block);
            for (int c = 0; c < 3; ++c)
                rhs[3 * i + c] = block[c] * taub[3 * i] + block[3 + c] * taub[3 * i + 1]
                                 + block[6 + c] * taub[3 * i + 2] - bias[3 * i + c];
        }
        if (method == CCDYN_FD_ABA) {   /* the records of the bias pass, scratch after zero */
            int status = articulated_solve_n(n_segments, p, work, LAYOUT, zero + n, rhs);
            if (status != CCDYN_OK) return status;
            memcpy(out + n * b, rhs, sizeof(double) * n);
            continue;
        }
        if (method == CCDYN_FD_CHOLESKY) {
            mass_matrix_one(n_segments, qb, p, work, H, 1);   /* after the bias forces */
        } else {
            /* Eq. 40: h_alpha = ID(q, qd, delta_alpha) - ID(q, qd, 0), then symmetrize */
            memset(unit, 0, sizeof(double) * n);
            inertial_forces(n_segments, qb, qdb, zero, p, WITH_GRAVITY, eb, NULL, work, bias);
            for (int a = 0; a < n; ++a) {
                unit[a] = 1.0;
                inertial_forces(n_segments, qb, qdb, unit, p, WITH_GRAVITY, eb, NULL, work, col);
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
        memcpy(out + n * b, rhs, sizeof(double) * n);
    }
    return finite_ok(n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_forward_dynamics(int n_segments, int n_batch, int method, const double *q,
                           const double *qd, const double *tau, const double *p, double *work,
                           double *out)
{
    return ccdyn_forward_dynamics_ext(n_segments, n_batch, method, q, qd, tau, NULL, p, work,
                                      out);
}

int ccdyn_energy(int n_segments, int n_batch, const double *q, const double *qd,
                 const double *p, double *work, double *out)
{
    CHECK_SIZES();
    (void)work;
    const chart_t *chart = chart_of(p);
    if (!batch_ok(n_segments, n_batch, q, qd, NULL, NULL, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b;
        double v[3] = {0.0}, w[3] = {0.0}, P[3], Rw[9], kinetic = 0.0, potential = 0.0;
        memcpy(P, p + 12, sizeof P);
        memcpy(Rw, p + 3, sizeof Rw);
        for (int i = 0; i < n_segments; ++i) {
            const double *qi = qb + 3 * i, *qdi = qdb + 3 * i;
            const double *ps = segment_params(p, i);
            double mass = slice_mass(chart, p, ps, qi), Qv[MAX_INTEGRALS], K[81], xi[9];
            double g_loc[3], pot[3];
            double rotation[9], offset[3], jac[18];
            chart->integrals(qi, Qv);
            chart->mass(qi, Qv, &mass, K);
            if (rotating_slices(p)) add_disk_mass(chart, qi, Qv, &mass, ps, K);
            memcpy(xi, v, sizeof v);
            memcpy(xi + 3, w, sizeof w);
            memcpy(xi + 6, qdi, 3 * sizeof(double));
            for (int r = 0; r < 9; ++r)
                for (int c = 0; c < 9; ++c) kinetic += 0.5 * xi[r] * K[9 * r + c] * xi[c];
            rotate(Rw, p, 1, g_loc);
            chart->potential(qi, Qv, &mass, g_loc, ps, pot);
            potential += pot[0] + pot[1] + pot[2]
                         - mass * (p[0] * P[0] + p[1] * P[1] + p[2] * P[2]);
            chart->frame(qi, Qv, rotation, offset, jac);
            double vt[3], wt[3], wxd[3], dP[3], Rn[9];
            cross(w, offset, wxd);
            for (int a = 0; a < 3; ++a) {
                vt[a] = v[a] + wxd[a];
                wt[a] = w[a];
                for (int c = 0; c < 3; ++c) {
                    vt[a] += jac[3 * a + c] * qdi[c];
                    wt[a] += jac[3 * (3 + a) + c] * qdi[c];
                }
            }
            rotate(rotation, vt, 1, v);
            rotate(rotation, wt, 1, w);
            rotate(Rw, offset, 0, dP);
            for (int a = 0; a < 3; ++a) P[a] += dP[a];
            mat3_mul(Rw, rotation, Rn);
            memcpy(Rw, Rn, sizeof Rn);
        }
        const double *payload = tip_params(n_segments, p);
        if (payload[0] != 0.0) {   /* (v, w), P, Rw: the tip frame's twist and pose now */
            double Kp[36], xi[6], g_tip[3], pot;
            ccdyn_payload_mass(payload, Kp);
            memcpy(xi, v, sizeof v);
            memcpy(xi + 3, w, sizeof w);
            for (int r = 0; r < 6; ++r)
                for (int c = 0; c < 6; ++c) kinetic += 0.5 * xi[r] * Kp[6 * r + c] * xi[c];
            rotate(Rw, p, 1, g_tip);
            ccdyn_payload_potential(payload, g_tip, &pot);
            potential += pot - payload[0] * (p[0] * P[0] + p[1] * P[1] + p[2] * P[2]);
        }
        out[2 * b] = kinetic;
        out[2 * b + 1] = potential;
    }
    return finite_ok(2 * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}
