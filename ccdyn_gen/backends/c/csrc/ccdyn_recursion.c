/*
 * ccdyn: the recursion of Algorithm 1 over any number of segments (docs/model.md, "Inverse and
 * forward dynamics"): the forward pass of the frames' motion with each segment's inertia
 * force, the backward pass of the wrenches (ccdyn_internal.h's backward_pass), the elastic
 * and damping loads, the load terms, the inverse dynamics through the actuators, and the
 * energy. One state per call; the entry points of ccdyn.h (ccdyn_batch.c) loop over batches.
 * Hand-written; the derivatives of this recursion are in ccdyn_recursion_derivatives.c.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

/* Inertia (+ gravity if with_gravity) generalized forces of one state, written to tau,
   with the base frame's motion base_motion (NULL: fixed; else world-frame angular velocity,
   angular acceleration and base-point acceleration, 9) and a world-frame wrench
   tip_wrench (NULL: none; else force and moment at the tip point, 6) on the robot, which
   enters as -J_tip^T w. The tip payload (tip_params) rides on the tip frame's motion.
   flags: WITH_GRAVITY, WITH_MASS (ccdyn_internal.h). */
void ccdyn_inertial_forces(int N, const double *q, const double *qd, const double *qdd,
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
        /* a segment moving in a plane of its base frame takes the in-plane kernels */
        const int plane = plane_of(chart, qi, qd + 3 * i, qdd + 3 * i, base);
        const plane_kernels *in_plane = plane >= 0 ? &chart->planes[plane] : NULL;
        chart->integrals(qi, Qv);
        if (flags & WITH_MASS)
            (in_plane ? in_plane->forward_mass : chart->forward_mass)(
                qi, qd + 3 * i, qdd + 3 * i, base, Qv, &mass, seg + SEG_F, seg + SEG_R,
                seg + SEG_D, seg + SEG_J, motion, seg + SEG_K);
        else
            (in_plane ? in_plane->forward : chart->forward)(
                qi, qd + 3 * i, qdd + 3 * i, base, Qv, &mass, seg + SEG_F, seg + SEG_R,
                seg + SEG_D, seg + SEG_J, motion);
        if (rotating_slices(p)) {   /* the disks' load, and K (before base moves on) */
            double rot[9];
            (in_plane ? in_plane->disk_inertia : chart->disk_inertia)(
                qi, qd + 3 * i, qdd + 3 * i, base, Qv, &mass, ps, rot);
            for (int k = 0; k < 9; ++k) seg[SEG_F + k] += rot[k];
            if (flags & WITH_MASS) add_disk_mass(chart, qi, Qv, &mass, ps, seg + SEG_K);
        }
        memcpy(base, motion, sizeof motion);
    }
    /* base is now the tip frame's motion, which the payload rides on */
    backward_pass(N, p, base, tip_wrench, work, VALUE_LAYOUT, tau);
}

/* elastic load of segment i: [extension, bending, damping (paper), damping (isotropic)] */
static void segment_elastic(const double *q, const double *qd, const double *p, int i,
                            double *load)
{
    const chart_t *chart = chart_of(p);
    const int plane = plane_of(chart, q + 3 * i, qd + 3 * i, NULL, NULL);
    (plane >= 0 ? chart->planes[plane].elastic : chart->elastic)(q + 3 * i, qd + 3 * i,
                                                                  segment_params(p, i), load);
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
void ccdyn_generalized_forces_one(int N, const double *q, const double *qd, const double *qdd,
                                  const double *p, const double *ext, int with_mass,
                                  double *work, double *out)
{
    double load[12];
    const int d = damping_offset(p);
    ccdyn_inertial_forces(N, q, qd, qdd, p, WITH_GRAVITY | (with_mass ? WITH_MASS : 0), ext,
                          ext ? ext + 9 : NULL, work, out);
    for (int i = 0; i < N; ++i) {
        segment_elastic(q, qd, p, i, load);
        for (int j = 0; j < 3; ++j) out[3 * i + j] += load[j] + load[3 + j] + load[d + j];
    }
}

/* the load terms of one state: 5 (inertia, gravity, extension, bending, damping) or 6 (and
   external) rows of n; ext: NULL or [base motion (9), tip wrench (6)]; zero: n zeros */
void ccdyn_load_terms_one(int N, const double *q, const double *qd, const double *qdd,
                          const double *ext, int terms, const double *p, const double *zero,
                          double *work, double *out)
{
    const int n = 3 * N;
    ccdyn_inertial_forces(N, q, qd, qdd, p, 0, ext, NULL, work, out);
    ccdyn_inertial_forces(N, q, zero, zero, p, WITH_GRAVITY, NULL, NULL, work, out + n);
    elastic_loads(N, q, qd, p, out + 2 * n, out + 3 * n, out + 4 * n);
    if (terms == 6) {
        if (ext)
            ccdyn_inertial_forces(N, q, zero, zero, p, 0, NULL, ext + 9, work, out + 5 * n);
        else
            memset(out + 5 * n, 0, sizeof(double) * n);
    }
}

void ccdyn_actuator_jacobian_one(int N, const double *q, const double *p, double *J)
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

/* tau_act = J_act^-T ID(q, qd, qdd) of one state, segment by segment; CCDYN_ERR_SINGULAR if
   an actuator block is singular */
int ccdyn_inverse_dynamics_one(int N, const double *q, const double *qd, const double *qdd,
                               const double *ext, const double *p, double *work, double *out)
{
    double block[9], load[3];
    ccdyn_generalized_forces_one(N, q, qd, qdd, p, ext, 0, work, out);
    for (int i = 0; i < N; ++i) {
        chart_of(p)->actuation(q + 3 * i, segment_params(p, i), block);
        memcpy(load, out + 3 * i, sizeof load);
        if (solve3_transposed(block, load, out + 3 * i) != CCDYN_OK) return CCDYN_ERR_SINGULAR;
    }
    return CCDYN_OK;
}

/* [kinetic, potential] of one state (fixed base; payload included): the twists carried
   from the base to the tip, each segment's K and potential kernel on the way */
void ccdyn_energy_one(int N, const double *q, const double *qd, const double *p, double *out)
{
    const chart_t *chart = chart_of(p);
    double v[3] = {0.0}, w[3] = {0.0}, P[3], Rw[9], kinetic = 0.0, potential = 0.0;
    memcpy(P, p + 12, sizeof P);
    memcpy(Rw, p + 3, sizeof Rw);
    for (int i = 0; i < N; ++i) {
        const double *qi = q + 3 * i, *qdi = qd + 3 * i;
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
    const double *payload = tip_params(N, p);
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
    out[0] = kinetic;
    out[1] = potential;
}
