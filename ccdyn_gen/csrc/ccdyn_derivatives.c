/*
 * ccdyn derivatives: the recursion of Algorithm 1 with tangents (ccdyn_derivatives.h).
 * Hand-written; the per-segment derivative kernels it calls are generated from the
 * derivation (derive/derivatives.py -> ccdyn_kernels.h).
 *
 * Directions. The columns of d tau / d (q, qd) are the directions e = 6 j + c (q_j[c]) and
 * e = 6 j + 3 + c (qd_j[c]) of segment j, c = 0..2: ne = 2 n in all.
 *
 * Forward pass, segment i, base motion b_i = (omega, alpha, a) in frame-i components: the
 * derivative kernels give the extended inertia force F_i, the tip motion b_{i+1} and their
 * partial derivatives by q_i, qd_i and b_i. The tangent Db_i (9 x ne) is non-zero only for
 * the directions of the segments j < i:
 *     Db_{i+1} = T_b Db_i (j < i),   T_q, T_qd (j = i)
 *     DF_i     = F_omega Domega + K[:, 3:6] Dalpha + K[:, 0:3] Da (j < i),   F_q, F_qd (j = i)
 * (dF/d(a, alpha, qdd) are columns of the extended mass matrix K). The "paper" mass model's
 * m = M / L(q) adds F dlog(m)/dq_i to F_q.
 * Backward pass: the wrench (f, n about the tip point of segment i, frame i+1) and its
 * tangents (Df, Dn: 3 x ne, every direction); with R, d, J the tip rotation, offset and
 * Jacobian of segment i and their q_i-derivatives R_q, d_q, J_q:
 *     Df' = R Df (+ R_q f),  Dn' = R Dn (+ R_q n)                    (+: own q directions)
 *     Dtau_i = DF_i[6:9] + J_v^T Df' + J_w^T Dn' (+ J_q^T [f'; n']) + elastic (own directions)
 *     Dn <- Dn' + d x Df' (+ d_q x f') + DF_i[3:6],  Df <- Df' + DF_i[0:3]
 * The tip payload's wrench starts the backward pass with its derivative by the tip motion.
 * Every direction costs O(1) per segment: O(N) per column, O(N^2) for the matrices.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_derivatives.h"
#include "ccdyn_kernels.h"

#define GLOBAL_PARAMS CCDYN_GLOBAL_PARAMS
#define SEGMENT_PARAMS CCDYN_SEGMENT_PARAMS
#define MAX_INTEGRALS 64

/* ---- per-chart kernels ------------------------------------------------------------------ */

typedef struct {
    int (*state_ok)(const double *qi);
    /* L(q_i) and dL/dq_i (the "paper" mass model's m = M / L) */
    double (*arc_length)(const double *qi, double *gradient);
    void (*integrals)(const double *qi, double *Qv, double *dQv);
    void (*frame)(const double *q, const double *Qv, double *rotation, double *offset,
                  double *jacobian);
    void (*frame_d)(const double *q, const double *Qv, const double *dQv, double *drotation,
                    double *doffset, double *djacobian);
    void (*mass)(const double *q, const double *Qv, const double *m, double *K);
    void (*inertia)(const double *q, const double *qd, const double *qdd, const double *base,
                    const double *Qv, const double *m, double *force);
    void (*inertia_d)(const double *q, const double *qd, const double *qdd, const double *base,
                      const double *Qv, const double *dQv, const double *m, double *force,
                      double *dforce_dq, double *dforce_dqd, double *dforce_dbase);
    void (*tip_motion)(const double *q, const double *qd, const double *qdd, const double *base,
                       const double *Qv, double *motion);
    void (*tip_motion_d)(const double *q, const double *qd, const double *qdd,
                         const double *base, const double *Qv, const double *dQv,
                         double *motion, double *dmotion_dq, double *dmotion_dqd,
                         double *dmotion_dbase);
    void (*elastic)(const double *q, const double *qd, const double *p, double *load);
    void (*elastic_d)(const double *q, const double *qd, const double *p, double *load,
                      double *dload_dq, double *dload_dqd);
    void (*actuation_d)(const double *q, const double *p, double *jacobian,
                        double *djacobian_dq);
} dchart_t;

static int paper_state_ok(const double *qi)
{
    return isfinite(qi[0]) && isfinite(qi[1]) && isfinite(qi[2]) && qi[0] > 0.0 && qi[1] > 0.0;
}

static double paper_arc_length(const double *qi, double *gradient)
{
    gradient[0] = qi[1];
    gradient[1] = qi[0];
    gradient[2] = 0.0;
    return qi[0] * qi[1];
}

static void paper_integrals(const double *qi, double *Qv, double *dQv)
{
    if (qi[0] < CCDYN_PAPER_SERIES_SWITCH) {
        ccdyn_segment_integrals_series(qi, Qv);
        ccdyn_segment_integrals_series_derivative(qi, dQv);
    } else {
        ccdyn_segment_integrals_closed(qi, Qv);
        ccdyn_segment_integrals_closed_derivative(qi, dQv);
    }
}

static int bending_state_ok(const double *qi)
{
    return isfinite(qi[0]) && isfinite(qi[1]) && isfinite(qi[2]) && qi[2] > 0.0;
}

static double bending_arc_length(const double *qi, double *gradient)
{
    gradient[0] = gradient[1] = 0.0;
    gradient[2] = 1.0;
    return qi[2];
}

/* the same switch as ccdyn.c, so that Qv (and with it H) is bit for bit the dynamics' */
static void bending_integrals(const double *qi, double *Qv, double *dQv)
{
    double sigma = qi[0] * qi[0] + qi[1] * qi[1];
    if (sigma < CCDYN_BENDING_SERIES_SWITCH * CCDYN_BENDING_SERIES_SWITCH) {
        ccdyn_bending_segment_integrals_series(&sigma, Qv);
        ccdyn_bending_segment_integrals_series_derivative(&sigma, dQv);
    } else {
        double theta = sqrt(sigma);
        ccdyn_bending_segment_integrals_closed(&theta, Qv);
        ccdyn_bending_segment_integrals_closed_derivative(&theta, dQv);
    }
}

static const dchart_t CHARTS[2] = {
    {paper_state_ok, paper_arc_length, paper_integrals, ccdyn_segment_frame,
     ccdyn_segment_frame_derivatives, ccdyn_segment_mass, ccdyn_segment_inertia,
     ccdyn_segment_inertia_derivatives, ccdyn_segment_tip_motion,
     ccdyn_segment_tip_motion_derivatives, ccdyn_segment_elastic,
     ccdyn_segment_elastic_derivatives, ccdyn_segment_actuation_derivatives},
    {bending_state_ok, bending_arc_length, bending_integrals, ccdyn_bending_segment_frame,
     ccdyn_bending_segment_frame_derivatives, ccdyn_bending_segment_mass,
     ccdyn_bending_segment_inertia, ccdyn_bending_segment_inertia_derivatives,
     ccdyn_bending_segment_tip_motion, ccdyn_bending_segment_tip_motion_derivatives,
     ccdyn_bending_segment_elastic, ccdyn_bending_segment_elastic_derivatives,
     ccdyn_bending_segment_actuation_derivatives},
};

static const dchart_t *chart_of(const double *p) { return &CHARTS[p[CCDYN_P_CHART] != 0.0]; }

/* ---- scratch layout --------------------------------------------------------------------- */

/* per-segment record: what the q-dependent kernels leave for the passes */
enum {
    S_QV = 0,                        /* integrals (MAX_INTEGRALS) */
    S_DQV = S_QV + MAX_INTEGRALS,    /* their derivative by theta or sigma */
    S_K = S_DQV + MAX_INTEGRALS,     /* extended mass matrix, 9 x 9 */
    S_R = S_K + 81,                  /* tip rotation R_i^T R_{i+1}, 3 x 3 */
    S_D = S_R + 9,                   /* tip offset, 3 */
    S_J = S_D + 3,                   /* tip Jacobian, 6 x 3 */
    S_RQ = S_J + 18,                 /* d rotation / d q_i, 9 x 3 */
    S_DQ = S_RQ + 27,                /* d offset / d q_i, 3 x 3 */
    S_JQ = S_DQ + 9,                 /* d jacobian / d q_i, 18 x 3 */
    S_M = S_JQ + 54,                 /* slice mass m */
    S_LOGM = S_M + 1,                /* d log(m) / d q_i, 3 */
    S_F = S_LOGM + 3,                /* extended inertia force, 9 */
    SEG_D = S_F + 9
};

static int n_directions(int N) { return 6 * N; }

int ccdyn_derivatives_work_size(int n_segments)
{
    if (n_segments < 1) return CCDYN_ERR_SIZE;
    const int N = n_segments, n = 3 * N, ne = n_directions(N);
    /* records, DF per segment (9 x ne), Db twice (9 x ne), Df and Dn (3 x ne each),
       H assembly (B, Bn: 6 x n; KE: 9 x n), forward dynamics (H, 3 vectors, a column) */
    return SEG_D * N + 9 * ne * N + 18 * ne + 6 * ne + 21 * n + n * n + 4 * n;
}

static double *record(double *work, int i) { return work + SEG_D * i; }

/* ---- small helpers (as in ccdyn.c) ------------------------------------------------------ */

static const double *tip_params(int N, const double *p)
{
    return p + GLOBAL_PARAMS + SEGMENT_PARAMS * N;
}

static const double *segment_params(const double *p, int i)
{
    return p + GLOBAL_PARAMS + SEGMENT_PARAMS * i;
}

static int finite_ok(int n, const double *v)
{
    for (int k = 0; k < n; ++k)
        if (!isfinite(v[k])) return 0;
    return 1;
}

static int is_flag(double v) { return v == 0.0 || v == 1.0; }

static int params_ok(int N, const double *p)
{
    /* the slices' rotation (p[18] = 1, "disk") has no derivative kernels: refused */
    return is_flag(p[CCDYN_P_MASS_MODEL]) && is_flag(p[CCDYN_P_CHART])
           && is_flag(p[CCDYN_P_DAMPING_MODEL]) && p[CCDYN_P_SLICE_INERTIA] == 0.0
           && tip_params(N, p)[0] >= 0.0;
}

static int batch_ok(int N, int n_batch, const double *q, const double *a, const double *b,
                    const double *p)
{
    const int n = 3 * N;
    const dchart_t *chart = chart_of(p);
    for (int k = 0; k < n_batch; ++k) {
        for (int i = 0; i < N; ++i)
            if (!chart->state_ok(q + n * k + 3 * i)) return 0;
        if (!finite_ok(n, a + n * k) || !finite_ok(n, b + n * k)) return 0;
    }
    return 1;
}

static void rotate(const double *R, const double *v, int transpose, double *out)
{
    for (int a = 0; a < 3; ++a)
        out[a] = transpose ? R[a] * v[0] + R[3 + a] * v[1] + R[6 + a] * v[2]
                           : R[3 * a] * v[0] + R[3 * a + 1] * v[1] + R[3 * a + 2] * v[2];
}

static void cross(const double *u, const double *v, double *out)
{
    out[0] = u[1] * v[2] - u[2] * v[1];
    out[1] = u[2] * v[0] - u[0] * v[2];
    out[2] = u[0] * v[1] - u[1] * v[0];
}

static int damping_offset(const double *p) { return p[CCDYN_P_DAMPING_MODEL] != 0.0 ? 9 : 6; }

static void gravity_base(const double *p, double *base)
{
    double minus_g[3] = {-p[0], -p[1], -p[2]};
    memset(base, 0, 9 * sizeof(double));
    rotate(p + 3, minus_g, 1, base + 6);
}

/* ---- the passes --------------------------------------------------------------------------- */

/* q-dependent kernels of every segment into the records */
static void prepare(int N, const double *q, const double *p, double *work)
{
    const dchart_t *chart = chart_of(p);
    for (int i = 0; i < N; ++i) {
        double *s = record(work, i), grad[3];
        const double *qi = q + 3 * i;
        const double L = chart->arc_length(qi, grad);
        const int paper_mass = p[CCDYN_P_MASS_MODEL] != 0.0;
        s[S_M] = paper_mass ? segment_params(p, i)[4] / L : segment_params(p, i)[4];
        for (int c = 0; c < 3; ++c) s[S_LOGM + c] = paper_mass ? -grad[c] / L : 0.0;
        chart->integrals(qi, s + S_QV, s + S_DQV);
        chart->frame(qi, s + S_QV, s + S_R, s + S_D, s + S_J);
        chart->frame_d(qi, s + S_QV, s + S_DQV, s + S_RQ, s + S_DQ, s + S_JQ);
        chart->mass(qi, s + S_QV, s + S_M, s + S_K);
    }
}

/* H = sum_i E_i^T K_i E_i (+ the payload). Every entry is summed in the order of ccdyn.c's
   mass_matrix_one, so H is bit for bit ccdyn_mass_matrix's. scratch: 21 n doubles. */
static void assemble_mass_matrix(int N, const double *p, double *work, double *scratch,
                                 double *H)
{
    const int n = 3 * N;
    double *B = scratch, *Bn = B + 6 * n, *KE = Bn + 6 * n;
    const double *payload = tip_params(N, p);
    memset(H, 0, sizeof(double) * n * n);
    memset(B, 0, sizeof(double) * 6 * n);
    for (int i = 0; i < N; ++i) {
        const double *s = record(work, i), *K = s + S_K;
        const double *rotation = s + S_R, *offset = s + S_D, *jac = s + S_J;
        const int cols = 3 * i + 3, own = 3 * i;
        /* KE = K E (9 x cols) */
        for (int r = 0; r < 9; ++r)
            for (int c = 0; c < cols; ++c) {
                double v = c >= own ? K[9 * r + 6 + (c - own)] : 0.0;
                for (int k = 0; k < 6; ++k) v += K[9 * r + k] * B[k * n + c];
                KE[r * n + c] = v;
            }
        /* H += E^T KE */
        for (int a = 0; a < cols; ++a)
            for (int c = 0; c < cols; ++c) {
                double v = a >= own ? KE[(6 + a - own) * n + c] : 0.0;
                for (int k = 0; k < 6; ++k) v += B[k * n + a] * KE[k * n + c];
                H[a * n + c] += v;
            }
        if (i == N - 1 && payload[0] == 0.0) break;
        /* B_{i+1} = R_rel^T ([dp + dpsi x d; dpsi] + J_tip S_i) */
        memset(Bn, 0, sizeof(double) * 6 * n);
        for (int c = 0; c < cols; ++c) {
            double dp[3], dpsi[3], pxd[3];
            for (int a = 0; a < 3; ++a) {
                dp[a] = B[a * n + c];
                dpsi[a] = B[(3 + a) * n + c];
            }
            cross(dpsi, offset, pxd);
            for (int a = 0; a < 3; ++a) {
                dp[a] += pxd[a];
                if (c >= own) {
                    dp[a] += jac[3 * a + (c - own)];
                    dpsi[a] += jac[3 * (3 + a) + (c - own)];
                }
            }
            double rp[3], rpsi[3];
            rotate(rotation, dp, 1, rp);
            rotate(rotation, dpsi, 1, rpsi);
            for (int a = 0; a < 3; ++a) {
                Bn[a * n + c] = rp[a];
                Bn[(3 + a) * n + c] = rpsi[a];
            }
        }
        memcpy(B, Bn, sizeof(double) * 6 * n);
    }
    if (payload[0] != 0.0) {   /* H += B_tip^T K_p B_tip, B_tip (6 x n): the tip twist */
        double Kp[36];
        ccdyn_payload_mass(payload, Kp);
        for (int r = 0; r < 6; ++r)
            for (int c = 0; c < n; ++c) {
                double v = 0.0;
                for (int k = 0; k < 6; ++k) v += Kp[6 * r + k] * B[k * n + c];
                KE[r * n + c] = v;
            }
        for (int a = 0; a < n; ++a)
            for (int c = 0; c < n; ++c) {
                double v = 0.0;
                for (int k = 0; k < 6; ++k) v += B[k * n + a] * KE[k * n + c];
                H[a * n + c] += v;
            }
    }
}

/* tau_load = ID(q, qd, qdd) from the records (value kernels only): the forward dynamics' bias */
static void generalized_forces_from_records(int N, const double *q, const double *qd,
                                            const double *qdd, const double *p, double *work,
                                            double *tau)
{
    const dchart_t *chart = chart_of(p);
    double base[9], motion[9];
    gravity_base(p, base);
    for (int i = 0; i < N; ++i) {
        double *s = record(work, i);
        const double *qi = q + 3 * i;
        chart->inertia(qi, qd + 3 * i, qdd + 3 * i, base, s + S_QV, s + S_M, s + S_F);
        if (i < N - 1 || tip_params(N, p)[0] != 0.0) {
            chart->tip_motion(qi, qd + 3 * i, qdd + 3 * i, base, s + S_QV, motion);
            memcpy(base, motion, sizeof motion);
        }
    }
    double f[3] = {0.0}, n[3] = {0.0}, load[12];
    const double *payload = tip_params(N, p);
    if (payload[0] != 0.0) {
        double wrench[6];
        ccdyn_payload_inertia(base, payload, wrench);
        memcpy(f, wrench, sizeof f);
        memcpy(n, wrench + 3, sizeof n);
    }
    const int d = damping_offset(p);
    for (int i = N - 1; i >= 0; --i) {
        const double *s = record(work, i), *R = s + S_R, *J = s + S_J, *F = s + S_F;
        double fi[3], ni[3], dxf[3];
        rotate(R, f, 0, fi);
        rotate(R, n, 0, ni);
        chart->elastic(q + 3 * i, qd + 3 * i, segment_params(p, i), load);
        for (int j = 0; j < 3; ++j)
            tau[3 * i + j] = F[6 + j]
                + J[j] * fi[0] + J[3 + j] * fi[1] + J[6 + j] * fi[2]
                + J[9 + j] * ni[0] + J[12 + j] * ni[1] + J[15 + j] * ni[2]
                + load[j] + load[3 + j] + load[d + j];
        cross(s + S_D, fi, dxf);
        for (int a = 0; a < 3; ++a) {
            n[a] = ni[a] + dxf[a] + F[3 + a];
            f[a] = fi[a] + F[a];
        }
    }
}

/* one direction of the backward pass at segment i: w = [Df; Dn] (frame i+1) in, the
   same at the base of segment i out, dt = d tau_i; DFe (9, NULL: 0) the tangent of F_i, own
   (NULL for other segments' directions) the q_i-direction terms [R_q f, R_q n, J_q^T [f'; n'],
   d_q x f'] */
static void backward_step(const double *R, const double *d, const double *J, const double *DFe,
                          const double *own, double *w, double *dt)
{
    double df[3], dn[3], dxf[3];
    rotate(R, w, 0, df);
    rotate(R, w + 3, 0, dn);
    if (own)
        for (int a = 0; a < 3; ++a) {
            df[a] += own[a];
            dn[a] += own[3 + a];
        }
    for (int a = 0; a < 3; ++a)
        dt[a] = J[a] * df[0] + J[3 + a] * df[1] + J[6 + a] * df[2]
                + J[9 + a] * dn[0] + J[12 + a] * dn[1] + J[15 + a] * dn[2];
    cross(d, df, dxf);
    for (int a = 0; a < 3; ++a) {
        w[a] = df[a];
        w[3 + a] = dn[a] + dxf[a];
    }
    if (own)
        for (int a = 0; a < 3; ++a) {
            dt[a] += own[6 + a];
            w[3 + a] += own[9 + a];
        }
    if (DFe)
        for (int a = 0; a < 3; ++a) {
            dt[a] += DFe[6 + a];
            w[a] += DFe[a];
            w[3 + a] += DFe[3 + a];
        }
}

/* d tau_load / d q -> dq (n x n), d tau_load / d qd -> dqd (n x n), at (q, qd, qdd);
   the records must hold prepare()'s results. Tangents are stored direction by direction:
   DF_i[9 e + r], Db[9 e + k], W[6 e + k] = [Df; Dn]. */
static void derivative_pass(int N, const double *q, const double *qd, const double *qdd,
                            const double *p, double *work, double *dq, double *dqd)
{
    const dchart_t *chart = chart_of(p);
    const int n = 3 * N, ne = n_directions(N);
    const double *payload = tip_params(N, p);
    double *DF = work + SEG_D * N, *Db = DF + 9 * ne * N, *Dbn = Db + 9 * ne;
    double *W = Dbn + 9 * ne;
    double base[9], motion[9], Tq[27], Tqd[27], Tb[81], Fq[27], Fqd[27], Fw[27];
    gravity_base(p, base);
    /* forward pass */
    for (int i = 0; i < N; ++i) {
        double *s = record(work, i), *DFi = DF + 9 * ne * i, *F = s + S_F;
        const double *qi = q + 3 * i, *qdi = qd + 3 * i, *qddi = qdd + 3 * i, *K = s + S_K;
        const int inherited = 6 * i, last = i == N - 1 && payload[0] == 0.0;
        chart->inertia_d(qi, qdi, qddi, base, s + S_QV, s + S_DQV, s + S_M, F, Fq, Fqd, Fw);
        for (int c = 0; c < 3; ++c)
            for (int r = 0; r < 9; ++r) {
                DFi[9 * (inherited + c) + r] = Fq[3 * r + c] + F[r] * s[S_LOGM + c];
                DFi[9 * (inherited + 3 + c) + r] = Fqd[3 * r + c];
            }
        for (int e = 0; e < inherited; ++e) {
            const double *v = Db + 9 * e;
            double *out = DFi + 9 * e;
            for (int r = 0; r < 9; ++r) {
                const double *Kr = K + 9 * r, *Fr = Fw + 3 * r;
                out[r] = Fr[0] * v[0] + Fr[1] * v[1] + Fr[2] * v[2]
                         + Kr[3] * v[3] + Kr[4] * v[4] + Kr[5] * v[5]
                         + Kr[0] * v[6] + Kr[1] * v[7] + Kr[2] * v[8];
            }
        }
        if (last) break;
        chart->tip_motion_d(qi, qdi, qddi, base, s + S_QV, s + S_DQV, motion, Tq, Tqd, Tb);
        for (int e = 0; e < inherited; ++e) {
            const double *v = Db + 9 * e;
            double *out = Dbn + 9 * e;
            for (int r = 0; r < 9; ++r) {
                const double *Tr = Tb + 9 * r;
                out[r] = Tr[0] * v[0] + Tr[1] * v[1] + Tr[2] * v[2] + Tr[3] * v[3]
                         + Tr[4] * v[4] + Tr[5] * v[5] + Tr[6] * v[6] + Tr[7] * v[7]
                         + Tr[8] * v[8];
            }
        }
        for (int c = 0; c < 3; ++c)
            for (int r = 0; r < 9; ++r) {
                Dbn[9 * (inherited + c) + r] = Tq[3 * r + c];
                Dbn[9 * (inherited + 3 + c) + r] = Tqd[3 * r + c];
            }
        double *t = Db;
        Db = Dbn;
        Dbn = t;
        memcpy(base, motion, sizeof motion);
    }
    /* backward pass */
    double f[3] = {0.0}, nm[3] = {0.0};
    if (payload[0] != 0.0) {   /* Db now holds the tip motion's tangents (all directions) */
        double Wp[6], dW[54];
        ccdyn_payload_inertia_derivatives(base, payload, Wp, dW);
        memcpy(f, Wp, sizeof f);
        memcpy(nm, Wp + 3, sizeof nm);
        for (int e = 0; e < ne; ++e)
            for (int r = 0; r < 6; ++r) {
                double acc = 0.0;
                for (int k = 0; k < 9; ++k) acc += dW[9 * r + k] * Db[9 * e + k];
                W[6 * e + r] = acc;
            }
    } else {
        memset(W, 0, sizeof(double) * 6 * ne);
    }
    const int dmp = damping_offset(p);
    for (int i = N - 1; i >= 0; --i) {
        const double *s = record(work, i), *R = s + S_R, *d = s + S_D, *J = s + S_J;
        const double *Rq = s + S_RQ, *dQ = s + S_DQ, *Jq = s + S_JQ, *F = s + S_F;
        const double *DFi = DF + 9 * ne * i;
        const int own = 6 * i;
        double fi[3], ni[3], load[12], dlq[36], dlqd[36], extra[3][12], dt[3];
        rotate(R, f, 0, fi);
        rotate(R, nm, 0, ni);
        for (int c = 0; c < 3; ++c) {   /* the terms of the q_i[c] direction */
            double *x = extra[c], dd[3] = {dQ[c], dQ[3 + c], dQ[6 + c]};
            for (int a = 0; a < 3; ++a) {
                double sf = 0.0, sn = 0.0, st = 0.0;
                for (int b = 0; b < 3; ++b) {
                    const double r = Rq[(3 * a + b) * 3 + c];
                    sf += r * f[b];
                    sn += r * nm[b];
                    st += Jq[(3 * b + a) * 3 + c] * fi[b] + Jq[(3 * (3 + b) + a) * 3 + c] * ni[b];
                }
                x[a] = sf;
                x[3 + a] = sn;
                x[6 + a] = st;
            }
            cross(dd, fi, x + 9);
        }
        for (int e = 0; e < ne; ++e) {
            const int c = e - own;
            const double *x = c >= 0 && c < 3 ? extra[c] : NULL;
            backward_step(R, d, J, e < own + 6 ? DFi + 9 * e : NULL, x, W + 6 * e, dt);
            /* direction e = 6 j + 3 kind + c -> column 3 j + c of dq (kind 0) or dqd (kind 1) */
            const int j = e / 6, kind = (e % 6) / 3, col = 3 * j + e % 3;
            double *M = kind ? dqd : dq;
            for (int a = 0; a < 3; ++a) M[(3 * i + a) * n + col] = dt[a];
        }
        chart->elastic_d(q + 3 * i, qd + 3 * i, segment_params(p, i), load, dlq, dlqd);
        for (int a = 0; a < 3; ++a)
            for (int c = 0; c < 3; ++c) {
                dq[(3 * i + a) * n + 3 * i + c] += dlq[3 * a + c] + dlq[3 * (3 + a) + c]
                                                   + dlq[3 * (dmp + a) + c];
                dqd[(3 * i + a) * n + 3 * i + c] += dlqd[3 * a + c] + dlqd[3 * (3 + a) + c]
                                                    + dlqd[3 * (dmp + a) + c];
            }
        double dxf[3];
        cross(d, fi, dxf);
        for (int a = 0; a < 3; ++a) {
            nm[a] = ni[a] + dxf[a] + F[3 + a];
            f[a] = fi[a] + F[a];
        }
    }
}

/* in-place Cholesky H = L L^T (lower triangle); inv_diag = 1 / L[j][j] */
static int cholesky(int n, double *H, double *inv_diag)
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
static void cholesky_solve_rows(int n, const double *L, const double *inv_diag, double scale,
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

#define CHECK_SIZES()                                                           \
    if (n_segments < 1 || n_batch < 0) return CCDYN_ERR_SIZE;                   \
    const int N = n_segments, n = 3 * n_segments;                               \
    if (!finite_ok(ccdyn_param_size(N), p)) return CCDYN_ERR_STATE;             \
    if (!params_ok(N, p)) return CCDYN_ERR_PARAM;

int ccdyn_inverse_dynamics_derivatives(int n_segments, int n_batch, const double *q,
                                       const double *qd, const double *qdd, const double *p,
                                       double *work, double *out)
{
    CHECK_SIZES();
    if (!batch_ok(N, n_batch, q, qd, qdd, p)) return CCDYN_ERR_STATE;
    const int ne = n_directions(N);
    double *scratch = work + SEG_D * N + 9 * ne * N + 24 * ne;
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b, *qddb = qdd + n * b;
        double *o = out + 3 * n * n * b;
        prepare(N, qb, p, work);
        assemble_mass_matrix(N, p, work, scratch, o + 2 * n * n);
        derivative_pass(N, qb, qdb, qddb, p, work, o, o + n * n);
    }
    return finite_ok(3 * n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_forward_dynamics_derivatives(int n_segments, int n_batch, const double *q,
                                       const double *qd, const double *tau, const double *p,
                                       double *work, double *out, double *qdd_out)
{
    CHECK_SIZES();
    if (!batch_ok(N, n_batch, q, qd, tau, p)) return CCDYN_ERR_STATE;
    const int ne = n_directions(N);
    double *scratch = work + SEG_D * N + 9 * ne * N + 24 * ne;
    double *H = scratch + 21 * n, *bias = H + n * n, *rhs = bias + n, *qdd = rhs + n,
           *col = qdd + n;
    const dchart_t *chart = chart_of(p);
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *qdb = qd + n * b, *taub = tau + n * b;
        double *o = out + 3 * n * n * b, *dq = o, *dqd = o + n * n, *dtau = o + 2 * n * n;
        prepare(N, qb, p, work);
        assemble_mass_matrix(N, p, work, scratch, H);
        memset(qdd, 0, sizeof(double) * n);
        generalized_forces_from_records(N, qb, qdb, qdd, p, work, bias);
        /* rhs = J_act^T tau - ID(q, qd, 0); dtau <- J_act^T; dq <- -d(J_act^T tau)/dq */
        memset(dtau, 0, sizeof(double) * n * n);
        double Jact[9], dJact[27];
        for (int i = 0; i < N; ++i) {
            const double *t = taub + 3 * i;
            chart->actuation_d(qb + 3 * i, segment_params(p, i), Jact, dJact);
            for (int c = 0; c < 3; ++c) {
                rhs[3 * i + c] = Jact[c] * t[0] + Jact[3 + c] * t[1] + Jact[6 + c] * t[2]
                                 - bias[3 * i + c];
                for (int a = 0; a < 3; ++a) dtau[(3 * i + c) * n + 3 * i + a] = Jact[3 * a + c];
            }
        }
        int status = cholesky(n, H, col);
        if (status != CCDYN_OK) return status;
        memcpy(qdd, rhs, sizeof(double) * n);
        cholesky_solve_rows(n, H, col, 1.0, 1, qdd);
        derivative_pass(N, qb, qdb, qdd, p, work, dq, dqd);
        for (int i = 0; i < N; ++i) {
            const double *t = taub + 3 * i;
            chart->actuation_d(qb + 3 * i, segment_params(p, i), Jact, dJact);
            for (int c = 0; c < 3; ++c)
                for (int k = 0; k < 3; ++k)
                    dq[(3 * i + c) * n + 3 * i + k] -= dJact[3 * c + k] * t[0]
                                                       + dJact[3 * (3 + c) + k] * t[1]
                                                       + dJact[3 * (6 + c) + k] * t[2];
        }
        cholesky_solve_rows(n, H, col, -1.0, n, dq);
        cholesky_solve_rows(n, H, col, -1.0, n, dqd);
        cholesky_solve_rows(n, H, col, 1.0, n, dtau);
        if (qdd_out) memcpy(qdd_out + n * b, qdd, sizeof(double) * n);
    }
    if (qdd_out && !finite_ok(n * n_batch, qdd_out)) return CCDYN_ERR_RANGE;
    return finite_ok(3 * n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}
