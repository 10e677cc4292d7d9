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

#define GLOBAL_PARAMS CCDYN_GLOBAL_PARAMS
#define SEGMENT_PARAMS CCDYN_SEGMENT_PARAMS
#define MAX_INTEGRALS 64
/* per-segment scratch: extended force (9), R_rel (9), tip offset (3), tip Jacobian (18),
   integrals (MAX_INTEGRALS): what the forward pass leaves for the mass matrix to reuse; then
   the extended mass matrix K (81) */
#define SEG_R 9
#define SEG_D 18
#define SEG_J 21
#define SEG_QV 39
#define SEG_K (SEG_QV + MAX_INTEGRALS)
#define SEG_WORK (SEG_K + 81)

/* ---- coordinate charts ------------------------------------------------------------------ */

typedef struct {
    int (*state_ok)(const double *qi);
    double (*arc_length)(const double *qi);
    void (*integrals)(const double *qi, double *Qv);
    void (*forward)(const double *q, const double *qd, const double *qdd, const double *base,
                    const double *Qv, const double *m, double *force, double *rotation,
                    double *offset, double *jacobian, double *motion);
    void (*forward_mass)(const double *q, const double *qd, const double *qdd,
                         const double *base, const double *Qv, const double *m, double *force,
                         double *rotation, double *offset, double *jacobian, double *motion,
                         double *mass);
    void (*mass)(const double *q, const double *Qv, const double *m, double *K);
    void (*frame)(const double *q, const double *Qv, double *rotation, double *offset,
                  double *jacobian);
    void (*elastic)(const double *q, const double *qd, const double *p, double *load);
    void (*actuation)(const double *q, const double *p, double *jacobian);
    void (*potential)(const double *q, const double *Qv, const double *m, const double *g,
                      const double *p, double *energy);
    /* the slices' rotation (slice inertia model "disk"): extended force and mass matrix */
    void (*disk_inertia)(const double *q, const double *qd, const double *qdd,
                         const double *base, const double *Qv, const double *m,
                         const double *p, double *force);
    void (*disk_mass)(const double *q, const double *Qv, const double *m, const double *p,
                      double *K);
} chart_t;

static double paper_arc_length(const double *qi) { return qi[0] * qi[1]; }

static void paper_integrals(const double *qi, double *Qv);
static void bending_integrals(const double *qi, double *Qv);

static double bending_arc_length(const double *qi) { return qi[2]; }

/* ---- the integrals by range of the bending angle ------------------------------------------ */

#if CCDYN_PAPER_SERIES_LEVELS != 3 || CCDYN_BENDING_SERIES_LEVELS != 4
#error "the tables below expect 3 (paper) and 4 (bending) series kernels by range"
#endif

static const double PAPER_SWITCHES[] = {CCDYN_PAPER_SERIES_SWITCH_0, CCDYN_PAPER_SERIES_SWITCH_1,
                                        CCDYN_PAPER_SERIES_SWITCH_2};
static const double BENDING_SWITCHES[] = {
    CCDYN_BENDING_SERIES_SWITCH_0, CCDYN_BENDING_SERIES_SWITCH_1, CCDYN_BENDING_SERIES_SWITCH_2,
    CCDYN_BENDING_SERIES_SWITCH_3};

int ccdyn_integrals_range(int chart, const double *qi, double *arg)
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

static const integrals_fn PAPER_INTEGRALS[] = {
    ccdyn_segment_integrals_series_0, ccdyn_segment_integrals_series_1,
    ccdyn_segment_integrals_series_2, ccdyn_segment_integrals_closed};
static const integrals_fn BENDING_INTEGRALS[] = {
    ccdyn_bending_segment_integrals_series_0, ccdyn_bending_segment_integrals_series_1,
    ccdyn_bending_segment_integrals_series_2, ccdyn_bending_segment_integrals_series_3,
    ccdyn_bending_segment_integrals_closed};

static void paper_integrals(const double *qi, double *Qv)
{
    double arg;
    PAPER_INTEGRALS[ccdyn_integrals_range(0, qi, &arg)](&arg, Qv);
}

static void bending_integrals(const double *qi, double *Qv)
{
    double arg;
    BENDING_INTEGRALS[ccdyn_integrals_range(1, qi, &arg)](&arg, Qv);
}

static const chart_t CHARTS[2] = {
    {paper_state_ok, paper_arc_length, paper_integrals, ccdyn_segment_forward,
     ccdyn_segment_forward_mass, ccdyn_segment_mass, ccdyn_segment_frame, ccdyn_segment_elastic,
     ccdyn_segment_actuation, ccdyn_segment_potential, ccdyn_segment_disk_inertia,
     ccdyn_segment_disk_mass},
    {bending_state_ok, bending_arc_length, bending_integrals, ccdyn_bending_segment_forward,
     ccdyn_bending_segment_forward_mass, ccdyn_bending_segment_mass, ccdyn_bending_segment_frame,
     ccdyn_bending_segment_elastic, ccdyn_bending_segment_actuation,
     ccdyn_bending_segment_potential, ccdyn_bending_segment_disk_inertia,
     ccdyn_bending_segment_disk_mass},
};

static const chart_t *chart_of(const double *p) { return &CHARTS[p[CCDYN_P_CHART] != 0.0]; }

void ccdyn_chart_integrals(int chart, const double *qi, double *Qv)
{
    CHARTS[chart != 0].integrals(qi, Qv);
}

/* slice inertia model "disk": the slices' rotational inertia is added */
static int rotating_slices(const double *p) { return p[CCDYN_P_SLICE_INERTIA] != 0.0; }

/* ---- recursion (Algorithm 1) ------------------------------------------------------------ */

int ccdyn_n_dof(int n_segments) { return n_segments < 1 ? CCDYN_ERR_SIZE : 3 * n_segments; }

int ccdyn_param_size(int n_segments)
{
    return n_segments < 1 ? CCDYN_ERR_SIZE
                          : GLOBAL_PARAMS + SEGMENT_PARAMS * n_segments + CCDYN_TIP_PARAMS;
}


int ccdyn_work_size(int n_segments)
{
    int n = 3 * n_segments;
    return n_segments < 1 ? CCDYN_ERR_SIZE : SEG_WORK * n_segments + 27 * n + n * n;
}

static int state_ok(const chart_t *chart, int n_segments, const double *q)
{
    for (int i = 0; i < n_segments; ++i)
        if (!chart->state_ok(q + 3 * i)) return 0;
    return 1;
}


static double slice_mass(const chart_t *chart, const double *p, const double *ps,
                         const double *qi)
{
    return p[CCDYN_P_MASS_MODEL] != 0.0 ? ps[4] / chart->arc_length(qi) : ps[4];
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
    const int with_gravity = flags & WITH_GRAVITY;
    const chart_t *chart = chart_of(p);
    double base[9] = {0.0}, motion[9], Rw[9];
    if (base_motion) {
        for (int k = 0; k < 3; ++k) rotate(p + 3, base_motion + 3 * k, 1, base + 3 * k);
    }
    if (with_gravity) {
        double minus_g[3] = {-p[0], -p[1], -p[2]}, local[3];
        rotate(p + 3, minus_g, 1, local);
        for (int a = 0; a < 3; ++a) base[6 + a] += local[a];
    }
    if (tip_wrench) memcpy(Rw, p + 3, sizeof Rw);
    for (int i = 0; i < N; ++i) {
        double *seg = work + SEG_WORK * i;
        const double *qi = q + 3 * i, *ps = p + GLOBAL_PARAMS + SEGMENT_PARAMS * i;
        double mass = slice_mass(chart, p, ps, qi), *Qv = seg + SEG_QV;
        chart->integrals(qi, Qv);
        if (flags & WITH_MASS)
            chart->forward_mass(qi, qd + 3 * i, qdd + 3 * i, base, Qv, &mass, seg, seg + SEG_R,
                                seg + SEG_D, seg + SEG_J, motion, seg + SEG_K);
        else
            chart->forward(qi, qd + 3 * i, qdd + 3 * i, base, Qv, &mass, seg, seg + SEG_R,
                           seg + SEG_D, seg + SEG_J, motion);
        if (rotating_slices(p)) {   /* the disks' load, and K (before base moves on) */
            double rot[9];
            chart->disk_inertia(qi, qd + 3 * i, qdd + 3 * i, base, Qv, &mass, ps, rot);
            for (int k = 0; k < 9; ++k) seg[k] += rot[k];
            if (flags & WITH_MASS) add_disk_mass(chart, qi, Qv, &mass, ps, seg + SEG_K);
        }
        memcpy(base, motion, sizeof motion);
        if (tip_wrench) {   /* world rotation of the tip frame, R_w R_rel */
            const double *Rr = seg + SEG_R;
            double Rn[9];
            for (int a = 0; a < 3; ++a)
                for (int c = 0; c < 3; ++c)
                    Rn[3 * a + c] = Rw[3 * a] * Rr[c] + Rw[3 * a + 1] * Rr[3 + c]
                                    + Rw[3 * a + 2] * Rr[6 + c];
            memcpy(Rw, Rn, sizeof Rn);
        }
    }
    /* backward pass: wrench (f, n about the tip point) of everything beyond segment i; at
       the tip: the payload's inertia (+ gravity) and the external wrench (tip frame) */
    double f[3] = {0.0}, n[3] = {0.0};
    const double *payload = tip_params(N, p);
    if (payload[0] != 0.0) {
        double wrench[6];
        ccdyn_payload_inertia(base, payload, wrench);
        memcpy(f, wrench, sizeof f);
        memcpy(n, wrench + 3, sizeof n);
    }
    if (tip_wrench) {
        double fl[3], nl[3];
        rotate(Rw, tip_wrench, 1, fl);
        rotate(Rw, tip_wrench + 3, 1, nl);
        for (int a = 0; a < 3; ++a) {
            f[a] -= fl[a];
            n[a] -= nl[a];
        }
    }
    for (int i = N - 1; i >= 0; --i) {
        const double *seg = work + SEG_WORK * i, *R = seg + SEG_R, *d = seg + SEG_D, *J = seg + SEG_J;
        double fi[3], ni[3], dxf[3];
        rotate(R, f, 0, fi);
        rotate(R, n, 0, ni);
        for (int j = 0; j < 3; ++j)
            tau[3 * i + j] = seg[6 + j]
                + J[j] * fi[0] + J[3 + j] * fi[1] + J[6 + j] * fi[2]
                + J[9 + j] * ni[0] + J[12 + j] * ni[1] + J[15 + j] * ni[2];
        cross(d, fi, dxf);
        for (int a = 0; a < 3; ++a) {
            n[a] = ni[a] + dxf[a] + seg[3 + a];
            f[a] = fi[a] + seg[a];
        }
    }
}

/* elastic load of segment i: [extension, bending, damping (paper), damping (isotropic)] */
static void segment_elastic(const double *q, const double *qd, const double *p, int i,
                            double *load)
{
    chart_of(p)->elastic(q + 3 * i, qd + 3 * i, p + GLOBAL_PARAMS + SEGMENT_PARAMS * i, load);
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
   offset d (3) and tip Jacobian J (6 x 3) are read at seg + i * layout[0] + layout[1..4]. The
   lower triangle is summed and mirrored, so H is exactly symmetric. scratch: 15 n doubles. */
ALWAYS_INLINE void assemble_mass_matrix(int N, const double *p, const double *seg,
                                        const int *layout, double *scratch, double *H)
{
    const int n = 3 * N;
    double *B = scratch, *T = scratch + 6 * n;   /* B: 6 x n, T: 9 x n, row stride n */
    const double *payload = tip_params(N, p);
    memset(H, 0, sizeof(double) * n * n);
    for (int i = 0; i < N; ++i) {
        const double *s = seg + layout[0] * i, *K = s + layout[1];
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
        const double *R = s + layout[2], *d = s + layout[3], *J = s + layout[4];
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
    static const int layout[5] = {SEG_WORK, SEG_K, SEG_R, SEG_D, SEG_J};
    const chart_t *chart = chart_of(p);
    for (int i = 0; i < N && !reuse; ++i) {
        const double *qi = q + 3 * i, *ps = p + GLOBAL_PARAMS + SEGMENT_PARAMS * i;
        double mass = slice_mass(chart, p, ps, qi), *seg = work + SEG_WORK * i;
        chart->integrals(qi, seg + SEG_QV);
        chart->frame(qi, seg + SEG_QV, seg + SEG_R, seg + SEG_D, seg + SEG_J);
        chart->mass(qi, seg + SEG_QV, &mass, seg + SEG_K);
        if (rotating_slices(p)) add_disk_mass(chart, qi, seg + SEG_QV, &mass, ps, seg + SEG_K);
    }
    ccdyn_assemble_mass_matrix(N, p, work, layout, work + SEG_WORK * N + 3 * N, H);
}

static void actuator_jacobian_one(int N, const double *q, const double *p, double *J)
{
    const int n = 3 * N;
    double block[9];
    memset(J, 0, sizeof(double) * n * n);
    for (int i = 0; i < N; ++i) {
        chart_of(p)->actuation(q + 3 * i, p + GLOBAL_PARAMS + SEGMENT_PARAMS * i, block);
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


static int flags_ok(const double *p)
{
    return is_flag(p[CCDYN_P_MASS_MODEL]) && is_flag(p[CCDYN_P_CHART])
           && is_flag(p[CCDYN_P_DAMPING_MODEL]) && is_flag(p[CCDYN_P_SLICE_INERTIA]);
}

/* every state of the batch is checked before anything is computed */
static int batch_ok(int n_segments, int n_batch, const double *q, const double *a,
                    const double *b, const double *p)
{
    const int n = 3 * n_segments;
    const chart_t *chart = chart_of(p);
    for (int k = 0; k < n_batch; ++k) {
        if (!state_ok(chart, n_segments, q + n * k)) return 0;
        if (a && !finite_ok(n, a + n * k)) return 0;
        if (b && !finite_ok(n, b + n * k)) return 0;
    }
    return 1;
}

#define CHECK_SIZES()                                                   \
    if (n_segments < 1 || n_batch < 0) return CCDYN_ERR_SIZE;           \
    const int n = 3 * n_segments;                                       \
    (void)n;                                                            \
    if (!finite_ok(ccdyn_param_size(n_segments), p)) return CCDYN_ERR_STATE; \
    if (!flags_ok(p) || tip_params(n_segments, p)[0] < 0.0) return CCDYN_ERR_PARAM;

#define EXT_SIZE CCDYN_EXT_SIZE   /* per state: base motion (9), tip wrench (6), world frame */

int ccdyn_generalized_forces_ext(int n_segments, int n_batch, const double *q, const double *qd,
                                 const double *qdd, const double *ext, const double *p,
                                 double *work, double *out)
{
    CHECK_SIZES();
    if (!batch_ok(n_segments, n_batch, q, qd, qdd, p)) return CCDYN_ERR_STATE;
    if (ext && !finite_ok(EXT_SIZE * n_batch, ext)) return CCDYN_ERR_STATE;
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
    if (!batch_ok(n_segments, n_batch, q, qd, qdd, p)) return CCDYN_ERR_STATE;
    if (ext && !finite_ok(EXT_SIZE * n_batch, ext)) return CCDYN_ERR_STATE;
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
    if (!batch_ok(n_segments, n_batch, q, NULL, NULL, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        mass_matrix_one(n_segments, q + n * b, p, work, out + n * n * b, 0);
    }
    return finite_ok(n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_actuator_jacobian(int n_segments, int n_batch, const double *q, const double *p,
                            double *out)
{
    CHECK_SIZES();
    if (!batch_ok(n_segments, n_batch, q, NULL, NULL, p)) return CCDYN_ERR_STATE;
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
    if (!batch_ok(n_segments, n_batch, q, qd, qdd, p)) return CCDYN_ERR_STATE;
    if (ext && !finite_ok(EXT_SIZE * n_batch, ext)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b, *qddb = qdd + n * b;
        double *o = out + n * b;
        generalized_forces_one(n_segments, qb, qdb, qddb, p, ext ? ext + EXT_SIZE * b : NULL,
                               0, work, o);
        for (int i = 0; i < n_segments; ++i) {
            chart_of(p)->actuation(qb + 3 * i, p + GLOBAL_PARAMS + SEGMENT_PARAMS * i, block);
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
    if (method != CCDYN_FD_DIRECT && method != CCDYN_FD_PAPER) return CCDYN_ERR_SIZE;
    double *base = work + SEG_WORK * n_segments;
    double *zero = base, *H = base + 22 * n, *rhs = H + n * n, *bias = rhs + n,
           *col = bias + n, *unit = col + n;
    double block[9];
    if (!batch_ok(n_segments, n_batch, q, qd, tau, p)) return CCDYN_ERR_STATE;
    if (ext && !finite_ok(EXT_SIZE * n_batch, ext)) return CCDYN_ERR_STATE;
    memset(zero, 0, sizeof(double) * n);
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b, *taub = tau + n * b;
        const double *eb = ext ? ext + EXT_SIZE * b : NULL;
        generalized_forces_one(n_segments, qb, qdb, zero, p, eb, method == CCDYN_FD_DIRECT,
                               work, bias);
        /* rhs = J_act^T tau - ID(q, qd, 0) */
        for (int i = 0; i < n_segments; ++i) {
            chart_of(p)->actuation(qb + 3 * i, p + GLOBAL_PARAMS + SEGMENT_PARAMS * i, block);
            for (int c = 0; c < 3; ++c)
                rhs[3 * i + c] = block[c] * taub[3 * i] + block[3 + c] * taub[3 * i + 1]
                                 + block[6 + c] * taub[3 * i + 2] - bias[3 * i + c];
        }
        if (method == CCDYN_FD_DIRECT) {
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
    if (!batch_ok(n_segments, n_batch, q, qd, NULL, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b;
        double v[3] = {0.0}, w[3] = {0.0}, P[3], Rw[9], kinetic = 0.0, potential = 0.0;
        memcpy(P, p + 12, sizeof P);
        memcpy(Rw, p + 3, sizeof Rw);
        for (int i = 0; i < n_segments; ++i) {
            const double *qi = qb + 3 * i, *qdi = qdb + 3 * i;
            const double *ps = p + GLOBAL_PARAMS + SEGMENT_PARAMS * i;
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
            for (int a = 0; a < 3; ++a) {
                P[a] += dP[a];
                for (int c = 0; c < 3; ++c)
                    Rn[3 * a + c] = Rw[3 * a] * rotation[c] + Rw[3 * a + 1] * rotation[3 + c]
                                    + Rw[3 * a + 2] * rotation[6 + c];
            }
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
