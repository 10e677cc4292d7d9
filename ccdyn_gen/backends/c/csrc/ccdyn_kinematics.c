/*
 * ccdyn: stations along the backbone (docs/model.md, "Stations along the backbone"): the
 * world poses and geometric Jacobians of the slices (segment i, x), and the generalized force
 * sum_k J(s_k)^T [F_k; M_k] of wrenches at stations. Hand-written; the same composition as
 * ccdyn_gen/backends/numpy/kinematics.py.
 *
 * A station's frame in segment i's base frame is the chart's station kernel (the tip frame of
 * the sub-arc q'(q_i, x), with the integrals at q'); the world pose composes the base pose
 * p[3..14] with the tip frames of the segments before it, so a station costs O(i) segments.
 * The Jacobian (rows [v; w], world frame, base at rest): segment j < i moves the tip frame
 * j+1 with R_j J_tip,j and the rest rigidly, columns [R_j Jv_j + (R_j Jw_j) x (p - p_{j+1});
 * R_j Jw_j]; segment i's columns are R_i J(x); the segments after i do not move it.
 *
 * For the contact (ccdyn_contact.c), one state in two phases from one chain: every station's
 * position with its own columns (ccdyn_stations_positions; a station at a segment's tip,
 * x = 1, is the chain's tip frame and tip Jacobian, no station kernel), then the whole
 * Jacobian of the few that touch (ccdyn_station_jacobian), the chain not built again.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

/* the chain's scratch per segment: world rotation of its base frame (9), its base position
   (3), and R_j Jv_j, R_j Jw_j of its tip Jacobian (9 + 9, row-major 3 x 3); the tip frame
   (12) after them, then the integrals */
#define CHAIN_R 0
#define CHAIN_P 9
#define CHAIN_V 12
#define CHAIN_W 21
#define CHAIN_STRIDE 30

int ccdyn_stations_work_size(int n_segments)
{
    return n_segments < 1 ? CCDYN_ERR_SIZE : CHAIN_STRIDE * (n_segments + 1) + MAX_INTEGRALS;
}

int ccdyn_station_forces_work_size(int n_segments) { return ccdyn_stations_work_size(n_segments); }

/* the world frames of the segments' bases 0..count (count <= N; base count is the tip frame
   of segment count - 1) and, with_jacobian, R_j J_tip,j for j < count */
static void chain(int count, const double *q, const double *p, int with_jacobian, double *work)
{
    const chart_t *chart = chart_of(p);
    double *Qv = work + CHAIN_STRIDE * (count + 1);
    memcpy(work + CHAIN_R, p + 3, 9 * sizeof(double));
    memcpy(work + CHAIN_P, p + 12, 3 * sizeof(double));
    for (int i = 0; i < count; ++i) {
        double *c = work + CHAIN_STRIDE * i, *next = c + CHAIN_STRIDE;
        double rotation[9], offset[3], J[18], d[3];
        chart->integrals(q + 3 * i, Qv);
        chart->frame(q + 3 * i, Qv, rotation, offset, J);
        rotate(c + CHAIN_R, offset, 0, d);
        for (int a = 0; a < 3; ++a) next[CHAIN_P + a] = c[CHAIN_P + a] + d[a];
        mat3_mul(c + CHAIN_R, rotation, next + CHAIN_R);
        if (with_jacobian) {
            mat3_mul(c + CHAIN_R, J, c + CHAIN_V);
            mat3_mul(c + CHAIN_R, J + 9, c + CHAIN_W);
        }
    }
}

/* station (segment i, slice x) from the chain: world position (3), rotation (9) and, when
   local is not NULL, its own Jacobian in the world frame [R_i Jv(x); R_i Jw(x)] (18) */
static void station(const double *q, int i, double x, const double *p, double *work,
                    int count, double *position, double *rotation, double *local)
{
    const chart_t *chart = chart_of(p);
    const double *c = work + CHAIN_STRIDE * i;
    double *Qv = work + CHAIN_STRIDE * (count + 1);
    double sub[3], Rl[9], dl[3], Jl[18], d[3];
    chart->sub_arc(q + 3 * i, x, sub);
    chart->integrals(sub, Qv);
    chart->station(q + 3 * i, &x, Qv, Rl, dl, Jl);
    rotate(c + CHAIN_R, dl, 0, d);
    for (int a = 0; a < 3; ++a) position[a] = c[CHAIN_P + a] + d[a];
    mat3_mul(c + CHAIN_R, Rl, rotation);
    if (local) {
        mat3_mul(c + CHAIN_R, Jl, local);
        mat3_mul(c + CHAIN_R, Jl + 9, local + 9);
    }
}

/* the stations' checks: sizes, an index in [0, N) and a finite x in [0, 1] per station */
static int stations_status(int N, int n_batch, int m, const int *index, const double *x,
                           const double *p)
{
    const int status = params_status(N, n_batch, p);
    if (status != CCDYN_OK) return status;
    if (m < 0) return CCDYN_ERR_SIZE;
    for (int k = 0; k < m; ++k) {
        if (index[k] < 0 || index[k] >= N) return CCDYN_ERR_SIZE;
        if (!(x[k] >= 0.0 && x[k] <= 1.0)) return CCDYN_ERR_STATE;
    }
    return CCDYN_OK;
}

/* how many segments' frames the chain needs: 1 + the largest index */
static int chain_count(int m, const int *index)
{
    int count = 0;
    for (int k = 0; k < m; ++k)
        if (index[k] + 1 > count) count = index[k] + 1;
    return count;
}

/* the station's geometric Jacobian J (6 x n, row-major) from its position, its own columns
   local = [R_i Jv(x); R_i Jw(x)] (18) and the chain (with its Jacobians) */
static void assemble_jacobian(int n, int i, const double *position, const double *local,
                              const double *work, double *J)
{
    memset(J, 0, 6 * (size_t)n * sizeof(double));
    for (int j = 0; j < i; ++j) {
        const double *c = work + CHAIN_STRIDE * j;
        const double *tip = c + CHAIN_STRIDE + CHAIN_P;
        const double lever[3] = {position[0] - tip[0], position[1] - tip[1],
                                 position[2] - tip[2]};
        for (int col = 0; col < 3; ++col) {
            const double w[3] = {c[CHAIN_W + col], c[CHAIN_W + 3 + col], c[CHAIN_W + 6 + col]};
            double wxl[3];
            cross(w, lever, wxl);
            for (int a = 0; a < 3; ++a) {
                J[a * n + 3 * j + col] = c[CHAIN_V + 3 * a + col] + wxl[a];
                J[(3 + a) * n + 3 * j + col] = w[a];
            }
        }
    }
    for (int r = 0; r < 6; ++r)
        for (int col = 0; col < 3; ++col) J[r * n + 3 * i + col] = local[3 * r + col];
}

int ccdyn_stations_positions(int N, const double *q, int m, const int *index, const double *x,
                             const double *p, double *positions, double *locals, double *work)
{
    int status = stations_status(N, 1, m, index, x, p);
    if (status != CCDYN_OK) return status;
    if (!batch_ok(N, 1, q, NULL, NULL, NULL, p)) return CCDYN_ERR_STATE;
    const int count = chain_count(m, index);
    chain(count, q, p, 1, work);
    for (int k = 0; k < m; ++k) {
        double rotation[9], *local = locals + 18 * (size_t)k;
        if (x[k] == 1.0) {   /* the segment's tip: the chain's next frame and tip Jacobian */
            const double *c = work + CHAIN_STRIDE * index[k];
            memcpy(positions + 3 * k, c + CHAIN_STRIDE + CHAIN_P, 3 * sizeof(double));
            memcpy(local, c + CHAIN_V, 9 * sizeof(double));
            memcpy(local + 9, c + CHAIN_W, 9 * sizeof(double));
            continue;
        }
        station(q, index[k], x[k], p, work, count, positions + 3 * k, rotation, local);
    }
    return finite_ok(3 * m, positions) && finite_ok(18 * m, locals) ? CCDYN_OK
                                                                    : CCDYN_ERR_RANGE;
}

void ccdyn_station_jacobian(int N, int i, const double *position, const double *local,
                            const double *work, double *J)
{
    assemble_jacobian(3 * N, i, position, local, work, J);
}

/* the frame kernel's Jacobian derivative at the segment state qs: djac[(3 r + k) 3 + c] =
   d J[r][k] / d qs[c] (6 x 3 x 3, the kernel's order) */
static void frame_jacobian_derivative(const chart_t *chart, const double *qs, double *djac)
{
    double Qv[MAX_INTEGRALS], dQv[MAX_INTEGRALS], drotation[27], doffset[9];
    chart->integrals(qs, Qv);
    chart->integrals_derivative(qs, dQv);
    chart->frame_d(qs, Qv, dQv, drotation, doffset, djac);
}

void ccdyn_tip_jacobian_derivatives(int count, const double *q, const double *p, double *dtip)
{
    const chart_t *chart = chart_of(p);
    for (int a = 0; a < count; ++a) frame_jacobian_derivative(chart, q + 3 * a, dtip + 54 * a);
}

void ccdyn_station_own_derivative(const double *q, int i, double x, const double *p,
                                  double *down)
{
    const chart_t *chart = chart_of(p);
    const double ones[3] = {1.0, 1.0, 1.0};
    double sub[3], D[3];
    chart->sub_arc(q + 3 * i, x, sub);
    chart->sub_arc(ones, x, D);   /* the diagonal of dq'/dq */
    frame_jacobian_derivative(chart, sub, down);
    for (int r = 0; r < 6; ++r)
        for (int k = 0; k < 3; ++k)
            for (int c = 0; c < 3; ++c) down[(3 * r + k) * 3 + c] *= D[k] * D[c];
}

/* a (3) x the column k of the row-major 3 x 3 matrix M */
static void cross_column(const double *M, int k, const double *b, double *out)
{
    const double col[3] = {M[k], M[3 + k], M[6 + k]};
    cross(col, b, out);
}

void ccdyn_station_jv_derivative(int N, int i, const double *position, const double *J,
                                 const double *work, const double *dtip, const double *down,
                                 int col, double *M)
{
    const int n = 3 * N, a = col / 3, c = col % 3;
    double vp[3], t[3];
    memset(M, 0, 3 * (size_t)n * sizeof(double));
    if (a > i) return;   /* the station does not move with the segments beyond its own */
    for (int r = 0; r < 3; ++r) vp[r] = J[r * n + col];
    for (int j = 0; j < a; ++j) {   /* segments before a: their columns turn, W_j x v_p */
        const double *cj = work + CHAIN_STRIDE * j;
        for (int k = 0; k < 3; ++k) {
            cross_column(cj + CHAIN_W, k, vp, t);
            for (int r = 0; r < 3; ++r) M[r * n + 3 * j + k] = t[r];
        }
    }
    const double *ca = work + CHAIN_STRIDE * a;
    if (a == i) {   /* the station's own segment: its kernel's derivative, R_i dJown */
        for (int k = 0; k < 3; ++k) {
            const double d[3] = {down[(3 * 0 + k) * 3 + c], down[(3 * 1 + k) * 3 + c],
                                 down[(3 * 2 + k) * 3 + c]};
            rotate(ca + CHAIN_R, d, 0, t);
            for (int r = 0; r < 3; ++r) M[r * n + 3 * i + k] = t[r];
        }
        return;
    }
    /* segment a before the station's: its columns change with its tip Jacobian and lever,
       dV + dW x (p - p_{a+1}) + W x (v_p - V_a[:, c]); the columns after it turn, w x col */
    const double *tip = ca + CHAIN_STRIDE + CHAIN_P;
    const double *dj = dtip + 54 * a;
    const double lever[3] = {position[0] - tip[0], position[1] - tip[1], position[2] - tip[2]};
    const double dlever[3] = {vp[0] - ca[CHAIN_V + c], vp[1] - ca[CHAIN_V + 3 + c],
                              vp[2] - ca[CHAIN_V + 6 + c]};
    for (int k = 0; k < 3; ++k) {
        const double dv_local[3] = {dj[(3 * 0 + k) * 3 + c], dj[(3 * 1 + k) * 3 + c],
                                    dj[(3 * 2 + k) * 3 + c]};
        const double dw_local[3] = {dj[(3 * 3 + k) * 3 + c], dj[(3 * 4 + k) * 3 + c],
                                    dj[(3 * 5 + k) * 3 + c]};
        double dV[3], dW[3], u[3];
        rotate(ca + CHAIN_R, dv_local, 0, dV);
        rotate(ca + CHAIN_R, dw_local, 0, dW);
        cross(dW, lever, t);
        cross_column(ca + CHAIN_W, k, dlever, u);
        for (int r = 0; r < 3; ++r) M[r * n + 3 * a + k] = dV[r] + t[r] + u[r];
    }
    const double w[3] = {ca[CHAIN_W + c], ca[CHAIN_W + 3 + c], ca[CHAIN_W + 6 + c]};
    for (int j3 = 3 * a + 3; j3 < 3 * (i + 1); ++j3) {
        const double v[3] = {J[j3], J[n + j3], J[2 * n + j3]};
        cross(w, v, t);
        for (int r = 0; r < 3; ++r) M[r * n + j3] = t[r];
    }
}

int ccdyn_stations(int n_segments, int n_batch, int n_stations, const double *q,
                   const int *index, const double *x, const double *p, double *positions,
                   double *rotations, double *jacobians, double *work)
{
    const int N = n_segments, n = 3 * N, m = n_stations;
    int status = stations_status(N, n_batch, m, index, x, p);
    if (status != CCDYN_OK) return status;
    if (!batch_ok(N, n_batch, q, NULL, NULL, NULL, p)) return CCDYN_ERR_STATE;
    const int count = chain_count(m, index);
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + (size_t)n * b;
        chain(count, qb, p, jacobians != NULL, work);
        for (int k = 0; k < m; ++k) {
            const size_t at = (size_t)b * m + k;
            const int i = index[k];
            double *position = positions + 3 * at, *rotation = rotations + 9 * at;
            double local[18];
            station(qb, i, x[k], p, work, count, position, rotation, jacobians ? local : NULL);
            if (!jacobians) continue;
            assemble_jacobian(n, i, position, local, work, jacobians + 6 * (size_t)n * at);
        }
    }
    const size_t count_out = (size_t)n_batch * m;
    if (!finite_ok((int)(3 * count_out), positions) || !finite_ok((int)(9 * count_out), rotations)
        || (jacobians && !finite_ok((int)(6 * n * count_out), jacobians)))
        return CCDYN_ERR_RANGE;
    return CCDYN_OK;
}

/* one state's generalized force of the station wrenches into out (n), by backward
   accumulation (no J formed): the wrench of the loads beyond segment j, summed about the
   tip point p_{j+1} of segment j, enters as J_tip,j^T [R_j^T F; R_j^T M], and each load on
   segment i itself as J_i(x)^T [R_i^T F; R_i^T M] */
void ccdyn_station_forces_one(int N, const double *q, int m, const int *index, const double *x,
                              const double *wrench, const int *body, const double *p,
                              double *work, double *out)
{
    const int count = chain_count(m, index);
    double F[3] = {0.0, 0.0, 0.0}, M[3] = {0.0, 0.0, 0.0};
    memset(out, 0, 3 * (size_t)N * sizeof(double));
    if (m == 0) return;
    chain(count, q, p, 1, work);
    for (int i = count - 1; i >= 0; --i) {
        const double *c = work + CHAIN_STRIDE * i, *tip = c + CHAIN_STRIDE + CHAIN_P;
        double shift[3];
        double *g = out + 3 * i;
        /* the loads beyond: (R_i J_tip,i)^T [F; M] (zero while there are none) */
        for (int col = 0; col < 3; ++col)
            for (int a = 0; a < 3; ++a)
                g[col] += c[CHAIN_V + 3 * a + col] * F[a] + c[CHAIN_W + 3 * a + col] * M[a];
        /* the sum moves from the tip point of segment i to its base point */
        const double arm[3] = {tip[0] - c[CHAIN_P], tip[1] - c[CHAIN_P + 1],
                               tip[2] - c[CHAIN_P + 2]};
        cross(arm, F, shift);
        for (int a = 0; a < 3; ++a) M[a] += shift[a];
        for (int k = 0; k < m; ++k) {   /* the loads on segment i itself */
            if (index[k] != i) continue;
            double position[3], R[9], local[18], Fw[3], Mw[3];
            station(q, i, x[k], p, work, count, position, R, local);
            if (body && body[k]) {
                rotate(R, wrench + 6 * k, 0, Fw);
                rotate(R, wrench + 6 * k + 3, 0, Mw);
            } else {
                memcpy(Fw, wrench + 6 * k, sizeof Fw);
                memcpy(Mw, wrench + 6 * k + 3, sizeof Mw);
            }
            /* local holds R_i J(x): its transpose against the world wrench */
            for (int col = 0; col < 3; ++col)
                for (int a = 0; a < 3; ++a)
                    g[col] += local[3 * a + col] * Fw[a] + local[9 + 3 * a + col] * Mw[a];
            const double lever[3] = {position[0] - c[CHAIN_P], position[1] - c[CHAIN_P + 1],
                                     position[2] - c[CHAIN_P + 2]};
            cross(lever, Fw, shift);
            for (int a = 0; a < 3; ++a) {
                F[a] += Fw[a];
                M[a] += Mw[a] + shift[a];
            }
        }
    }
}

int ccdyn_station_forces(int n_segments, int n_batch, int n_loads, const double *q,
                         const int *index, const double *x, const double *wrench,
                         const int *body, const double *p, double *out, double *work)
{
    const int N = n_segments, n = 3 * N, m = n_loads;
    int status = stations_status(N, n_batch, m, index, x, p);
    if (status != CCDYN_OK) return status;
    if (!batch_ok(N, n_batch, q, NULL, NULL, NULL, p)
        || !finite_ok(6 * m * (n_batch > 0 ? n_batch : 0), wrench))
        return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b)
        ccdyn_station_forces_one(N, q + (size_t)n * b, m, index, x, wrench + 6 * (size_t)m * b,
                                 body, p, work, out + (size_t)n * b);
    return finite_ok(n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}
