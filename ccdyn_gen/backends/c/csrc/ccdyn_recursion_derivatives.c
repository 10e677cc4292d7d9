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

/* out = A v for A (9 x m) stored by columns (A[9 k + r]): out[r] = A[r] v[0] + A[9 + r] v[1]
   + ..., the terms in the order k = 0..m-1 (bit for bit the row-by-row sum), the nine rows
   side by side */
static inline void matvec9(const double *A, int m, const double *v, double *out)
{
    double acc[9];
    for (int r = 0; r < 9; ++r) acc[r] = A[r] * v[0];
    for (int k = 1; k < m; ++k) {
        const double vk = v[k], *Ak = A + 9 * k;
        for (int r = 0; r < 9; ++r) acc[r] += Ak[r] * vk;
    }
    memcpy(out, acc, sizeof acc);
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

/* G[6 e + k] = d (R_w^T w)[k] / d q_j[c], e = 6 j + c: the tangents of the tip wrench w
   (world frame, force and moment) seen in the tip frame, carried forward along the chain
   (g_{i+1} = R_i^T g_i: rotated for the directions of the segments before, (dR_i/dq_i)^T g_i
   for segment i's own); the qd directions stay 0. tip (6): R_w^T w itself. */
static void tip_wrench_tangents(int N, const double *p, double *work, const double *w,
                                double *G, double *tip)
{
    const int ne = n_directions(N);
    double g[6], next[6];
    memset(G, 0, sizeof(double) * 6 * ne);
    rotate(p + 3, w, 1, g);
    rotate(p + 3, w + 3, 1, g + 3);
    for (int i = 0; i < N; ++i) {
        const double *s = derivative_record(work, i), *R = s + S_R, *Rq = s + S_RQ;
        for (int e = 0; e < 6 * i; ++e) {
            if (e % 6 >= 3) continue;   /* qd directions: 0 */
            double *x = G + 6 * e;
            rotate(R, x, 1, next);
            rotate(R, x + 3, 1, next + 3);
            memcpy(x, next, sizeof next);
        }
        for (int c = 0; c < 3; ++c) {
            double *x = G + 6 * (6 * i + c);
            for (int b = 0; b < 3; ++b) {
                double sf = 0.0, sn = 0.0;
                for (int a = 0; a < 3; ++a) {
                    const double r = Rq[(3 * a + b) * 3 + c];
                    sf += r * g[a];
                    sn += r * g[3 + a];
                }
                x[b] = sf;
                x[3 + b] = sn;
            }
        }
        rotate(R, g, 1, next);
        rotate(R, g + 3, 1, next + 3);
        memcpy(g, next, sizeof next);
    }
    memcpy(tip, g, sizeof g);
}


/* the backward step of segment i for every direction: W (6 x ne, [Df; Dn] beyond segment i)
   in, the same at its base out, the rows 3 i .. 3 i + 2 of dq and dqd (without the elastic
   loads); f, nm: the wrench beyond (frame i+1), fi, ni: the same rotated into frame i */
static void backward_directions(int N, const double *s, const double *DFi, int i,
                                const double *f, const double *nm, const double *fi,
                                const double *ni, double *W, double *dq, double *dqd)
{
    const int n = 3 * N, ne = n_directions(N), own = 6 * i;
    const double *R = s + S_R, *d = s + S_D, *J = s + S_J;
    const double *Rq = s + S_RQ, *dQ = s + S_DQ, *Jq = s + S_JQ;
    double extra[3][12], dt[3];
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
}

/* d tau_load / d q -> dq (n x n), d tau_load / d qd -> dqd (n x n), at (q, qd, qdd) with ext
   (NULL, or the base motion (9) and the tip wrench (6), world frame, as in ccdyn.h); dw (NULL,
   or n x 6): d tau_load / d w = -J_tip^T, w the tip wrench. The records must hold ccdyn_derivatives_prepare()'s
   results. Tangents are stored direction by direction: DF_i[9 e + r], Db[9 e + k],
   W[6 e + k] = [Df; Dn], G[6 e + k] (the tip wrench's). */
void ccdyn_derivative_pass(int N, const double *q, const double *qd, const double *qdd,
                           const double *p, const double *ext, double *work, double *dq,
                           double *dqd, double *dw)
{
    const chart_t *chart = chart_of(p);
    const int n = 3 * N, ne = n_directions(N);
    const double *payload = tip_params(N, p);
    double *DF = work + S_SIZE * N, *Db = DF + 9 * ne * N, *Dbn = Db + 9 * ne;
    double *W = Dbn + 9 * ne, *G = W + 6 * ne;
    double base[9], motion[9], Tq[27], Tqd[27], Tw[27], Fq[27], Fqd[27], Fw[27];
    base_start(p, ext, 1, base);
    /* forward pass */
    for (int i = 0; i < N; ++i) {
        double *s = derivative_record(work, i), *DFi = DF + 9 * ne * i, *F = s + S_F;
        const double *qi = q + 3 * i, *qdi = qd + 3 * i, *qddi = qdd + 3 * i, *K = s + S_K;
        const double *R = s + S_R, *d = s + S_D;
        const int inherited = 6 * i, last = i == N - 1 && payload[0] == 0.0;
        if (last)
            chart->inertia_d(qi, qdi, qddi, base, s + S_QV, s + S_DQV, s + S_M, F, Fq, Fqd, Fw);
        else   /* and the tip motion, used below */
            chart->forward_d(qi, qdi, qddi, base, s + S_QV, s + S_DQV, s + S_M, F, Fq, Fqd, Fw,
                             motion, Tq, Tqd, Tw);
        if (rotating_slices(p))
            add_disk_terms(chart, qi, qdi, qddi, base, s + S_QV, s + S_DQV, s + S_M,
                           segment_params(p, i), F, Fq, Fqd, Fw);
        for (int c = 0; c < 3; ++c)
            for (int r = 0; r < 9; ++r) {
                DFi[9 * (inherited + c) + r] = Fq[3 * r + c] + F[r] * s[S_LOGM + c];
                DFi[9 * (inherited + 3 + c) + r] = Fqd[3 * r + c];
            }
        if (inherited > 0) {
            /* DF_i = A Db for the inherited directions, A = [F_omega, K[:, 3:6], K[:, 0:3]]
               (9 x 9) stored by columns, so that the nine rows of a direction are summed side
               by side (the compiler vectorizes over r); each entry's terms in the order
               k = 0..8, as the row-by-row sum had them */
            double A[81];
            for (int r = 0; r < 9; ++r)
                for (int k = 0; k < 3; ++k) {
                    A[9 * k + r] = Fw[3 * r + k];
                    A[9 * (3 + k) + r] = K[9 * r + 3 + k];
                    A[9 * (6 + k) + r] = K[9 * r + k];
                }
            for (int e = 0; e < inherited; ++e)
                matvec9(A, 9, Db + 9 * e, DFi + 9 * e);
        }
        if (last) break;
        /* the tip motion (omega', alpha', a') by the base motion (omega, alpha, a): the kernel
           gives d/d omega (Tw, 9 x 3); it is linear in alpha and a, d alpha' = R^T d alpha,
           d a' = R^T (d a + d alpha x d) (derive/derivatives.py) */
        double Tcol[27];   /* T_omega by columns, for matvec9 */
        for (int r = 0; r < 9; ++r)
            for (int k = 0; k < 3; ++k) Tcol[9 * k + r] = Tw[3 * r + k];
        for (int e = 0; e < inherited; ++e) {
            const double *v = Db + 9 * e;
            double *out = Dbn + 9 * e, lin[3], axd[3], ra[3], rl[3];
            cross(v + 3, d, axd);
            for (int a = 0; a < 3; ++a) lin[a] = v[6 + a] + axd[a];
            rotate(R, v + 3, 1, ra);
            rotate(R, lin, 1, rl);
            matvec9(Tcol, 3, v, out);
            for (int a = 0; a < 3; ++a) {
                out[3 + a] += ra[a];
                out[6 + a] += rl[a];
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
    /* backward pass, started at the tip by the payload and the tip wrench */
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
    if (ext && !all_zero(6, ext + 9)) {   /* -R_w^T w and its tangents */
        double tip[6];
        tip_wrench_tangents(N, p, work, ext + 9, G, tip);
        for (int a = 0; a < 3; ++a) {
            f[a] -= tip[a];
            nm[a] -= tip[3 + a];
        }
        for (int k = 0; k < 6 * ne; ++k) W[k] -= G[k];
    }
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
            for (int e = 0; e < ne; ++e) {
                const double *DFe = DFi + 9 * e;
                const int j = e / 6, kind = (e % 6) / 3, col = 3 * j + e % 3;
                double *M = kind ? dqd : dq;
                for (int a = 0; a < 3; ++a) {
                    M[(3 * i + a) * n + col] = DFe[6 + a];
                    W[6 * e + a] = DFe[a];
                    W[6 * e + 3 + a] = DFe[3 + a];
                }
            }
            start_empty = 0;
        } else {
            backward_directions(N, s, DFi, i, f, nm, fi, ni, W, dq, dqd);
        }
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
