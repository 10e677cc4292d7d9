/*
 * ccdyn derivatives: the recursion of Algorithm 1 with tangents, the derivatives of
 * ccdyn_recursion.c's generalized forces by q, qd and the tip wrench (entry points in
 * ccdyn_derivatives.h, ccdyn_batch_derivatives.c; the forward dynamics' derivatives are
 * ccdyn_forward_dynamics_derivatives.c). Hand-written; the per-segment derivative kernels it
 * calls are generated from the derivation (derive/derivatives.py -> ccdyn_kernels.h).
 *
 * Directions. The columns of d tau / d (q, qd) are the directions e = 6 j + c (q_j[c]) and
 * e = 6 j + 3 + c (qd_j[c]) of segment j, c = 0..2: ne = 2 n in all.
 *
 * Forward pass, segment i, base motion b_i = (omega, alpha, a) in frame-i components: the
 * derivative kernels give the extended inertia force F_i, the tip motion b_{i+1} and their
 * partial derivatives by q_i, qd_i and the base's omega. The tangent Db_i (9 x ne) is
 * non-zero only for the directions of the segments j < i:
 *     Db_{i+1} = T_omega Domega + [0; R^T Dalpha; R^T (Da + Dalpha x d)] (j < i),
 *                T_q, T_qd (j = i)
 * (the tip motion is linear in alpha and a, with the tip frame's R and offset d).
 *     DF_i     = F_omega Domega + K[:, 3:6] Dalpha + K[:, 0:3] Da (j < i),   F_q, F_qd (j = i)
 * (dF/d(a, alpha, qdd) are columns of the extended mass matrix K). The "paper" mass model's
 * m = M / L(q) adds F dlog(m)/dq_i to F_q.
 * Backward pass: the wrench (f, n about the tip point of segment i, frame i+1) and its
 * tangents (Df, Dn: 3 x ne, every direction); with R, d, J the tip rotation, offset and
 * Jacobian of segment i and their q_i-derivatives R_q, d_q, J_q:
 *     Df' = R Df (+ R_q f),  Dn' = R Dn (+ R_q n)                    (+: own q directions)
 *     Dtau_i = DF_i[6:9] + J_v^T Df' + J_w^T Dn' (+ J_q^T [f'; n']) + elastic (own directions)
 *     Dn <- Dn' + d x Df' (+ d_q x f') + DF_i[3:6],  Df <- Df' + DF_i[0:3]
 * The tip payload's wrench starts the backward pass with its derivative by the tip motion,
 * and a tip wrench w (world frame) with -R_w^T w, whose tangents by the q directions are
 * carried forward along the chain (tip_wrench_tangents). d tau / d w = -J_tip^T is the
 * backward pass of the 6 unit wrenches (no inertia, no own-direction terms).
 * A moving base only changes b_1 (the base motion is not a function of q).
 * Every direction costs O(1) per segment: O(N) per column, O(N^2) for the matrices.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_derivatives.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

/* ---- the passes --------------------------------------------------------------------------- */

#if defined(__GNUC__) && !defined(__clang__) && !defined(CCDYN_PORTABLE)
#define UNROLL9 _Pragma("GCC unroll 9")
#define IVDEP _Pragma("GCC ivdep")   /* the rows of one array: no entry is read after a write */
#else
#define UNROLL9
#define IVDEP
#endif

/* Y = A X for A (rows x cols, row-major), X (cols x m) and Y (rows x m) stored by rows with
   the stride ld (the tangents' layout: a row holds one component for every direction): each
   entry's terms in the order k = 0..cols-1. rows and cols are constants where it is inlined,
   so the sums unroll and the loop over the m directions vectorizes, a direction's column of
   X loaded once. */
ALWAYS_INLINE void rows_product(const int rows, const int cols, const double *restrict A,
                                const double *restrict X, int ld, int m, double *restrict Y)
{
    const double *restrict xr[9];
    double *restrict yr[9];
    for (int k = 0; k < cols; ++k) xr[k] = X + (size_t)k * ld;
    for (int r = 0; r < rows; ++r) yr[r] = Y + (size_t)r * ld;
    IVDEP
    for (int e = 0; e < m; ++e) {
        double x[9];
        UNROLL9
        for (int k = 0; k < cols; ++k) x[k] = xr[k][e];
        UNROLL9
        for (int r = 0; r < rows; ++r) {
            double acc = A[r * cols] * x[0];
            UNROLL9
            for (int k = 1; k < cols; ++k) acc += A[r * cols + k] * x[k];
            yr[r][e] = acc;
        }
    }
}

static int all_zero(int n, const double *v)
{
    for (int k = 0; k < n; ++k)
        if (v[k] != 0.0) return 0;
    return 1;
}

/* no load beyond the last segment (no payload, no tip wrench): the backward pass starts at 0 */
static int nothing_beyond(int N, const double *p, const double *ext)
{
    return tip_params(N, p)[0] == 0.0 && (!ext || all_zero(6, ext + 9));
}

/* q-dependent kernels of every segment into the records */
void ccdyn_derivatives_prepare(int N, const double *q, const double *p, const double *ext,
                               double *work)
{
    const chart_t *chart = chart_of(p);
    /* the last segment's frame derivatives act only on a wrench from beyond it */
    const int skip_last = nothing_beyond(N, p, ext);
    for (int i = 0; i < N; ++i) {
        double *s = derivative_record(work, i), grad[3];
        const double *qi = q + 3 * i;
        const double L = chart->arc_length(qi);
        const int paper_mass = p[CCDYN_P_MASS_MODEL] != 0.0;
        chart->arc_length_gradient(qi, grad);
        s[S_M] = slice_mass(chart, p, segment_params(p, i), qi);
        for (int c = 0; c < 3; ++c) s[S_LOGM + c] = paper_mass ? -grad[c] / L : 0.0;
        /* the dynamics' own chart table: Qv (and with it H) is bit for bit theirs */
        chart->integrals(qi, s + S_QV);
        chart->integrals_derivative(qi, s + S_DQV);
        chart->frame(qi, s + S_QV, s + S_R, s + S_D, s + S_J);
        if (!(skip_last && i == N - 1))
            chart->frame_d(qi, s + S_QV, s + S_DQV, s + S_RQ, s + S_DQ, s + S_JQ);
        chart->mass(qi, s + S_QV, s + S_M, s + S_K);
        if (rotating_slices(p)) add_disk_mass(chart, qi, s + S_QV, s + S_M,
                                              segment_params(p, i), s + S_K);
    }
}

/* The slices' rotation (slice inertia model "disk") of segment i: its extended force F_rot
   added to F, and its derivatives by q_i, qd_i and the base's angular velocity omega added
   to Fq, Fqd, Fw (9 x 3 each, [3 r + c]), from the generated derivative kernel (exact; by q_i
   the total derivative through the integrals, the slice mass held: its q-dependence is
   F * dlog(m)/dq, added by the caller). Its derivatives by alpha, a and qdd are the columns
   of K_rot, which ccdyn_derivatives_prepare adds to the record's K. */
static void add_disk_terms(const chart_t *chart, const double *qi, const double *qdi,
                           const double *qddi, const double *base, const double *Qv,
                           const double *dQv, const double *mass, const double *ps, double *F,
                           double *Fq, double *Fqd, double *Fw)
{
    double rot[9], rq[27], rqd[27], rw[27];
    chart->disk_inertia_d(qi, qdi, qddi, base, Qv, dQv, mass, ps, rot, rq, rqd, rw);
    for (int r = 0; r < 9; ++r) F[r] += rot[r];
    for (int k = 0; k < 27; ++k) {
        Fq[k] += rq[k];
        Fqd[k] += rqd[k];
        Fw[k] += rw[k];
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

/* G[k ne + e] = d (R_w^T w)[k] / d q_j[c], e = 6 j + c: the tangents of the tip wrench w
   (world frame, force and moment) seen in the tip frame, carried forward along the chain
   (g_{i+1} = R_i^T g_i: rotated for the directions of the segments before, (dR_i/dq_i)^T g_i
   for segment i's own); the qd directions stay 0. tip (6): R_w^T w itself. */
ALWAYS_INLINE void tip_wrench_tangents(int N, const double *p, double *work, const double *w,
                                double *restrict G, double *tip)
{
    const int ne = n_directions(N);
    double g[6], next[6];
    memset(G, 0, sizeof(double) * 6 * ne);
    rotate(p + 3, w, 1, g);
    rotate(p + 3, w + 3, 1, g + 3);
    for (int i = 0; i < N; ++i) {
        const double *s = derivative_record(work, i), *R = s + S_R, *Rq = s + S_RQ;
        for (int h = 0; h < 6; h += 3) {   /* force, then moment: rows h..h+2, R^T x */
            double *restrict x0 = G + (size_t)h * ne, *restrict x1 = x0 + ne,
                   *restrict x2 = x1 + ne;
            IVDEP
            for (int e = 0; e < 6 * i; ++e) {   /* the qd directions are 0 and stay 0 */
                const double v0 = x0[e], v1 = x1[e], v2 = x2[e];
                x0[e] = R[0] * v0 + R[3] * v1 + R[6] * v2;
                x1[e] = R[1] * v0 + R[4] * v1 + R[7] * v2;
                x2[e] = R[2] * v0 + R[5] * v1 + R[8] * v2;
            }
        }
        for (int c = 0; c < 3; ++c) {
            const int e = 6 * i + c;
            for (int b = 0; b < 3; ++b) {
                double sf = 0.0, sn = 0.0;
                for (int a = 0; a < 3; ++a) {
                    const double r = Rq[(3 * a + b) * 3 + c];
                    sf += r * g[a];
                    sn += r * g[3 + a];
                }
                G[(size_t)b * ne + e] = sf;
                G[(size_t)(3 + b) * ne + e] = sn;
            }
        }
        rotate(R, g, 1, next);
        rotate(R, g + 3, 1, next + 3);
        memcpy(g, next, sizeof next);
    }
    memcpy(tip, g, sizeof g);
}

/* the tangents' columns into the rows 3 i .. 3 i + 2 of dq and dqd: direction e = 6 j + 3 kind
   + c -> column 3 j + c of dq (kind 0) or dqd (kind 1); DT (3 x ne, stride ne) */
ALWAYS_INLINE void store_rows(int N, int i, const double *DT, double *dq, double *dqd)
{
    const int n = 3 * N, ne = n_directions(N);
    for (int a = 0; a < 3; ++a) {
        const double *t = DT + (size_t)a * ne;
        double *rq = dq + (size_t)(3 * i + a) * n, *rqd = dqd + (size_t)(3 * i + a) * n;
        for (int j = 0; j < N; ++j)
            for (int c = 0; c < 3; ++c) {
                rq[3 * j + c] = t[6 * j + c];
                rqd[3 * j + c] = t[6 * j + 3 + c];
            }
    }
}

/* the backward step of segment i for every direction: W (6 x ne, [Df; Dn] beyond segment i,
   by rows) in, the same at its base out, and DT (3 x ne) <- d tau_i (without the elastic
   loads); f, nm: the wrench beyond (frame i+1), fi, ni: the same rotated into frame i. Every
   direction: Df' = R Df, Dn' = R Dn, d tau_i = J_v^T Df' + J_w^T Dn', Dn <- Dn' + d x Df',
   Df <- Df', vectorized across the directions, then the tangent of F_i added for the
   directions it has (those of segments up to i). The three q_i directions have terms of
   their own inside these sums (backward_step); they are redone one by one from their inputs,
   so every entry rounds as backward_step's. */
ALWAYS_INLINE void backward_directions(int N, const double *s, const double *restrict DFi, int i,
                                       const double *f, const double *nm, const double *fi,
                                       const double *ni, double *restrict W,
                                       double *restrict DT)
{
    const int ne = n_directions(N), own = 6 * i;
    const double *R = s + S_R, *d = s + S_D, *J = s + S_J;
    const double *Rq = s + S_RQ, *dQ = s + S_DQ, *Jq = s + S_JQ;
    double *restrict W0 = W, *restrict W1 = W + ne, *restrict W2 = W + 2 * ne;
    double *restrict W3 = W + 3 * ne, *restrict W4 = W + 4 * ne, *restrict W5 = W + 5 * ne;
    double *restrict T0 = DT, *restrict T1 = DT + ne, *restrict T2 = DT + 2 * ne;
    double *const Wk[6] = {W0, W1, W2, W3, W4, W5}, *const Tk[3] = {T0, T1, T2};
    double extra[3][12], w_own[3][6];
    for (int c = 0; c < 3; ++c) {   /* the terms of the q_i[c] direction, and its input */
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
        for (int k = 0; k < 6; ++k) w_own[c][k] = Wk[k][own + c];
    }
    IVDEP
    for (int e = 0; e < ne; ++e) {
        const double df0 = R[0] * W0[e] + R[1] * W1[e] + R[2] * W2[e];
        const double df1 = R[3] * W0[e] + R[4] * W1[e] + R[5] * W2[e];
        const double df2 = R[6] * W0[e] + R[7] * W1[e] + R[8] * W2[e];
        const double dn0 = R[0] * W3[e] + R[1] * W4[e] + R[2] * W5[e];
        const double dn1 = R[3] * W3[e] + R[4] * W4[e] + R[5] * W5[e];
        const double dn2 = R[6] * W3[e] + R[7] * W4[e] + R[8] * W5[e];
        T0[e] = J[0] * df0 + J[3] * df1 + J[6] * df2 + J[9] * dn0 + J[12] * dn1 + J[15] * dn2;
        T1[e] = J[1] * df0 + J[4] * df1 + J[7] * df2 + J[10] * dn0 + J[13] * dn1 + J[16] * dn2;
        T2[e] = J[2] * df0 + J[5] * df1 + J[8] * df2 + J[11] * dn0 + J[14] * dn1 + J[17] * dn2;
        W0[e] = df0;
        W1[e] = df1;
        W2[e] = df2;
        W3[e] = dn0 + (d[1] * df2 - d[2] * df1);
        W4[e] = dn1 + (d[2] * df0 - d[0] * df2);
        W5[e] = dn2 + (d[0] * df1 - d[1] * df0);
    }
    IVDEP
    for (int e = 0; e < own + 6; ++e) {   /* the tangent of F_i */
        T0[e] += DFi[6 * ne + e];
        T1[e] += DFi[7 * ne + e];
        T2[e] += DFi[8 * ne + e];
        W0[e] += DFi[e];
        W1[e] += DFi[ne + e];
        W2[e] += DFi[2 * ne + e];
        W3[e] += DFi[3 * ne + e];
        W4[e] += DFi[4 * ne + e];
        W5[e] += DFi[5 * ne + e];
    }
    for (int c = 0; c < 3; ++c) {   /* the q_i directions again, with their own terms */
        const int e = own + c;
        double DFe[9], dt[3];
        for (int r = 0; r < 9; ++r) DFe[r] = DFi[(size_t)r * ne + e];
        backward_step(R, d, J, DFe, extra[c], w_own[c], dt);
        for (int k = 0; k < 6; ++k) Wk[k][e] = w_own[c][k];
        for (int a = 0; a < 3; ++a) Tk[a][e] = dt[a];
    }
}

/* forward_d of every segment into Outs (FORWARD_D_OUTPUTS each, in the kernel's output
   order), with the base motions it takes into Bases (9 (N + 1): each segment's, then the
   tip's), from base (the first segment's) by the value kernel tip_motion. The kernels run
   FORWARD_D_GROUP segments per call on their copies on vectors where there are copies
   (ccdyn_kernels_lanes.c), else one segment at a time; each lane is bit for bit the scalar
   kernel, so either way every output is the same. */
static void segment_kernels(int N, const double *q, const double *qd, const double *qdd,
                            const double *p, double *work, const double *base, double *Bases,
                            double *Outs)
{
    const chart_t *chart = chart_of(p);
    const int id = p[CCDYN_P_CHART] != 0.0 ? CCDYN_CHART_BENDING : CCDYN_CHART_PAPER;
    memcpy(Bases, base, 9 * sizeof(double));
    for (int i = 0; i < N; ++i) {
        const double *s = derivative_record(work, i);
        chart->tip_motion(q + 3 * i, qd + 3 * i, qdd + 3 * i, Bases + 9 * i, s + S_QV,
                          Bases + 9 * (i + 1));
    }
    for (int i0 = 0; i0 < N; i0 += FORWARD_D_GROUP) {
        const int count = N - i0 < FORWARD_D_GROUP ? N - i0 : FORWARD_D_GROUP;
        const double *args[7 * FORWARD_D_GROUP];
        double *out[FORWARD_D_GROUP];
        for (int j = 0; j < count; ++j) {
            const int i = i0 + j;
            const double *s = derivative_record(work, i);
            const double *a[7] = {q + 3 * i, qd + 3 * i, qdd + 3 * i, Bases + 9 * i, s + S_QV,
                                  s + S_DQV, s + S_M};
            memcpy(args + 7 * j, a, sizeof a);
            out[j] = Outs + FORWARD_D_OUTPUTS * i;
        }
        if (ccdyn_forward_d_lanes(id, count, args, out)) continue;
        for (int j = 0; j < count; ++j) {
            const double *const *x = args + 7 * j;
            double *o = out[j];
            chart->forward_d(x[0], x[1], x[2], x[3], x[4], x[5], x[6], o, o + 9, o + 36, o + 63,
                             o + 90, o + 99, o + 126, o + 153);
        }
    }
}

/* d tau_load / d q -> dq (n x n), d tau_load / d qd -> dqd (n x n), at (q, qd, qdd) with ext
   (NULL, or the base motion (9) and the tip wrench (6), world frame, as in ccdyn.h); dw (NULL,
   or n x 6): d tau_load / d w = -J_tip^T, w the tip wrench. The records must hold ccdyn_derivatives_prepare()'s
   results. Tangents are stored by rows, a row holding one component for every direction
   (the loops over directions contiguous): DF_i[r ne + e], Db[k ne + e], W[k ne + e] = [Df; Dn],
   G[k ne + e] (the tip wrench's; afterwards the backward pass's d tau_i, 3 x ne). */
ALWAYS_INLINE void derivative_pass(int N, const double *q, const double *qd,
                                   const double *qdd, const double *p, const double *ext,
                                   double *work, double *dq, double *dqd, double *dw)
{
    const chart_t *chart = chart_of(p);
    const int n = 3 * N, ne = n_directions(N);
    const double *payload = tip_params(N, p);
    double *DF = work + S_SIZE * N, *Db = DF + 9 * ne * N, *Dbn = Db + 9 * ne;
    double *W = Dbn + 9 * ne, *G = W + 6 * ne;
    double start[9];
    base_start(p, ext, 1, start);
    /* every segment's kernel first (segment_kernels), then the tangents segment by segment;
       segment i's base motion is Bases[9 i], the tip's Bases[9 N], and its kernel's outputs
       (force, its derivatives by q, qd, omega, the tip motion and its) start at o */
    double *Bases = work + derivative_lanes_offset(N), *Outs = Bases + 9 * (N + 1);
    segment_kernels(N, q, qd, qdd, p, work, start, Bases, Outs);
    /* forward pass */
    for (int i = 0; i < N; ++i) {
        double *s = derivative_record(work, i), *DFi = DF + 9 * ne * i, *F = s + S_F;
        const double *qi = q + 3 * i, *qdi = qd + 3 * i, *qddi = qdd + 3 * i, *K = s + S_K;
        const double *R = s + S_R, *d = s + S_D, *base = Bases + 9 * i;
        double *o = Outs + FORWARD_D_OUTPUTS * i, *Fq = o + 9, *Fqd = o + 36, *Fw = o + 63;
        const double *Tq = o + 99, *Tqd = o + 126, *Tw = o + 153;
        const int inherited = 6 * i, last = i == N - 1 && payload[0] == 0.0;
        memcpy(F, o, 9 * sizeof(double));   /* the record's, for the backward pass */
        if (rotating_slices(p))   /* the disks' terms added in place */
            add_disk_terms(chart, qi, qdi, qddi, base, s + S_QV, s + S_DQV, s + S_M,
                           segment_params(p, i), F, Fq, Fqd, Fw);
        for (int c = 0; c < 3; ++c)
            for (int r = 0; r < 9; ++r) {
                DFi[r * ne + inherited + c] = Fq[3 * r + c] + F[r] * s[S_LOGM + c];
                DFi[r * ne + inherited + 3 + c] = Fqd[3 * r + c];
            }
        if (inherited > 0) {
            /* DF_i = A Db for the inherited directions, A = [F_omega, K[:, 3:6], K[:, 0:3]]
               (9 x 9, row-major) */
            double A[81];
            for (int r = 0; r < 9; ++r)
                for (int k = 0; k < 3; ++k) {
                    A[9 * r + k] = Fw[3 * r + k];
                    A[9 * r + 3 + k] = K[9 * r + 3 + k];
                    A[9 * r + 6 + k] = K[9 * r + k];
                }
            rows_product(9, 9, A, Db, ne, inherited, DFi);
        }
        if (last) break;
        /* the tip motion (omega', alpha', a') by the base motion (omega, alpha, a): the kernel
           gives d/d omega (Tw, 9 x 3); it is linear in alpha and a, d alpha' = R^T d alpha,
           d a' = R^T (d a + d alpha x d) (derive/derivatives.py) */
        rows_product(9, 3, Tw, Db, ne, inherited, Dbn);
        {
            const double *restrict v3 = Db + 3 * ne, *restrict v4 = Db + 4 * ne,
                                   *restrict v5 = Db + 5 * ne, *restrict v6 = Db + 6 * ne,
                                   *restrict v7 = Db + 7 * ne, *restrict v8 = Db + 8 * ne;
            double *restrict o3 = Dbn + 3 * ne, *restrict o4 = Dbn + 4 * ne,
                   *restrict o5 = Dbn + 5 * ne, *restrict o6 = Dbn + 6 * ne,
                   *restrict o7 = Dbn + 7 * ne, *restrict o8 = Dbn + 8 * ne;
            IVDEP
            for (int e = 0; e < inherited; ++e) {
                const double l0 = v6[e] + (v4[e] * d[2] - v5[e] * d[1]);
                const double l1 = v7[e] + (v5[e] * d[0] - v3[e] * d[2]);
                const double l2 = v8[e] + (v3[e] * d[1] - v4[e] * d[0]);
                o3[e] += R[0] * v3[e] + R[3] * v4[e] + R[6] * v5[e];
                o4[e] += R[1] * v3[e] + R[4] * v4[e] + R[7] * v5[e];
                o5[e] += R[2] * v3[e] + R[5] * v4[e] + R[8] * v5[e];
                o6[e] += R[0] * l0 + R[3] * l1 + R[6] * l2;
                o7[e] += R[1] * l0 + R[4] * l1 + R[7] * l2;
                o8[e] += R[2] * l0 + R[5] * l1 + R[8] * l2;
            }
        }
        for (int c = 0; c < 3; ++c)
            for (int r = 0; r < 9; ++r) {
                Dbn[r * ne + inherited + c] = Tq[3 * r + c];
                Dbn[r * ne + inherited + 3 + c] = Tqd[3 * r + c];
            }
        double *t = Db;
        Db = Dbn;
        Dbn = t;
    }
    /* backward pass, started at the tip by the payload and the tip wrench */
    double f[3] = {0.0}, nm[3] = {0.0};
    if (payload[0] != 0.0) {   /* Db now holds the tip motion's tangents (all directions) */
        double Wp[6], dW[54];
        ccdyn_payload_inertia_derivatives(Bases + 9 * N, payload, Wp, dW);
        memcpy(f, Wp, sizeof f);
        memcpy(nm, Wp + 3, sizeof nm);
        rows_product(6, 9, dW, Db, ne, ne, W);
    } else {
        memset(W, 0, sizeof(double) * 6 * ne);
    }
    if (ext && !all_zero(6, ext + 9)) {   /* -R_w^T w and its tangents */
        double tip[6];
        tip_wrench_tangents(N, p, work, ext + 9, G, tip);
        for (int a = 0; a < 3; ++a) {
            f[a] -= tip[a];
            nm[a] -= tip[3 + a];
        }
        for (int k = 0; k < 6 * ne; ++k) W[k] -= G[k];
    }
    double *DT = G;   /* free from here: the backward pass's d tau_i (3 x ne) */
    double unit[36];   /* the backward pass of the 6 unit tip wrenches: d tau / d w */
    if (dw) {
        double Rw[9];
        tip_rotation(N, p, work, DERIVATIVE_LAYOUT, Rw);
        memset(unit, 0, sizeof unit);
        for (int k = 0; k < 3; ++k)
            for (int b = 0; b < 3; ++b) {
                unit[6 * k + b] = -Rw[3 * k + b];
                unit[6 * (3 + k) + 3 + b] = -Rw[3 * k + b];
            }
    }
    const int dmp = damping_offset(p);
    /* nothing beyond the last segment: W = 0, f = n = 0 there (and ccdyn_derivatives_prepare()
       left its frame derivatives out) */
    int start_empty = nothing_beyond(N, p, ext);
    for (int i = N - 1; i >= 0; --i) {
        const double *s = derivative_record(work, i), *R = s + S_R, *d = s + S_D, *J = s + S_J;
        const double *F = s + S_F, *DFi = DF + 9 * ne * i;
        double fi[3], ni[3], load[12], dlq[36], dlqd[36], dt[3];
        wrench_into_frame(R, f, nm, fi, ni);
        if (start_empty) {   /* every direction: just the segment's own inertia tangent */
            memcpy(DT, DFi + 6 * ne, sizeof(double) * 3 * ne);
            memcpy(W, DFi, sizeof(double) * 6 * ne);
            start_empty = 0;
        } else {
            backward_directions(N, s, DFi, i, f, nm, fi, ni, W, DT);
        }
        store_rows(N, i, DT, dq, dqd);
        if (dw)
            for (int k = 0; k < 6; ++k) {
                backward_step(R, d, J, NULL, NULL, unit + 6 * k, dt);
                for (int a = 0; a < 3; ++a) dw[(3 * i + a) * 6 + k] = dt[a];
            }
        chart->elastic_d(q + 3 * i, qd + 3 * i, segment_params(p, i), load, dlq, dlqd);
        for (int a = 0; a < 3; ++a)
            for (int c = 0; c < 3; ++c) {
                dq[(3 * i + a) * n + 3 * i + c] += dlq[3 * a + c] + dlq[3 * (3 + a) + c]
                                                   + dlq[3 * (dmp + a) + c];
                dqd[(3 * i + a) * n + 3 * i + c] += dlqd[3 * a + c] + dlqd[3 * (3 + a) + c]
                                                    + dlqd[3 * (dmp + a) + c];
            }
        wrench_to_base(d, F, fi, ni, f, nm);
    }
}

static void derivative_pass_baseline(int N, const double *q, const double *qd,
                                     const double *qdd, const double *p, const double *ext,
                                     double *work, double *dq, double *dqd, double *dw)
{
    derivative_pass(N, q, qd, qdd, p, ext, work, dq, dqd, dw);
}

#ifdef CCDYN_AVX2_DISPATCH
TARGET_AVX2 static void derivative_pass_avx2(int N, const double *q, const double *qd,
                                             const double *qdd, const double *p,
                                             const double *ext, double *work, double *dq,
                                             double *dqd, double *dw)
{
    derivative_pass(N, q, qd, qdd, p, ext, work, dq, dqd, dw);
}
#endif

void ccdyn_derivative_pass(int N, const double *q, const double *qd, const double *qdd,
                           const double *p, const double *ext, double *work, double *dq,
                           double *dqd, double *dw)
{
#ifdef CCDYN_AVX2_DISPATCH
    if (cpu_has_avx2()) {
        derivative_pass_avx2(N, q, qd, qdd, p, ext, work, dq, dqd, dw);
        return;
    }
#endif
    derivative_pass_baseline(N, q, qd, qdd, p, ext, work, dq, dqd, dw);
}

/* d tau_load / d (q, qd, qdd) of one state into out (3 x n x n: dq, dqd, H) and, unless NULL,
   d tau_load / d w into dw (n x 6); ext: NULL or [base motion (9), tip wrench (6)]; scratch:
   the H assembly's (work + derivatives_scratch_offset(N)) */
void ccdyn_inverse_dynamics_derivatives_one(int N, const double *q, const double *qd,
                                            const double *qdd, const double *ext,
                                            const double *p, double *work, double *scratch,
                                            double *out, double *dw)
{
    const int n = 3 * N;
    ccdyn_derivatives_prepare(N, q, p, ext, work);
    /* H = sum_i E_i^T K_i E_i (+ the payload), by the value recursion's own assembly from the
       records, so H is bit for bit ccdyn_mass_matrix's. scratch: 15 n doubles. */
    ccdyn_assemble_mass_matrix(N, p, work, DERIVATIVE_LAYOUT, scratch, out + 2 * n * n);
    ccdyn_derivative_pass(N, q, qd, qdd, p, ext, work, out, out + n * n, dw);
}
