/*
 * ccdyn_contact: the robot's contact with obstacles in C (ccdyn_cvode.h: ccdyn_contact_forces,
 * ccdyn_cvode_set_contact), the same model as ccdyn_gen/model/contact/ (docs/contact.md):
 * the four obstacles' gaps and normals (obstacles.py, the same formulas and the same
 * fallbacks where the closest point is not unique), the Hunt-Crossley normal force with the
 * regularized Coulomb friction (law.py), evaluated at the contact stations from their world
 * positions and velocities v_k = J_v(s_k) qd, and the generalized force
 * Q_c = sum_k J_v(s_k)^T f_k (model.py) with its derivatives for the loop's analytic
 * Jacobian (ccdyn_contact_derivatives): dQ_c/dqd = sum_k J_v^T (df/dv) J_v and
 * dQ_c/dq = sum_k J_v^T (df/dx) J_v + J_v^T (df/dv) (dJ_v/dq qd) + (dJ_v/dq)^T f_k, the
 * law's df/dx and df/dv analytic (law.py's, with the obstacles' dn/dx), exact on the active
 * set, and dJ_v/dq from the frames' derivative kernels (ccdyn_kinematics.c). The loop's
 * setter ccdyn_cvode_set_contact is in ccdyn_loop_stations.c; this file needs only the
 * library (ccdyn_kinematics.c's stations), so that the sanitizer driver links it without
 * SUNDIALS. Hand-written, not generated.
 *
 * Per state, one chain of segment frames (ccdyn_stations_positions) gives every station's
 * position and its own Jacobian columns (each station O(its segment)); the whole Jacobians
 * of the near stations only, those of a negative gap, are assembled from the same chain
 * (ccdyn_station_jacobian): their rows J_v give both the velocity J_v qd and J_v^T f (so no
 * backward pass), and a robot clear of every obstacle costs positions only.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ccdyn.h"
#include "ccdyn_cvode.h"
#include "ccdyn_internal.h"
#include "ccdyn_loop.h"

/* the normal where the closest point is not unique (obstacles.py's FALLBACK) */
static const double FALLBACK[3] = {1.0, 0.0, 0.0};

static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static double norm3(const double *a) { return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

static int finite_qd(int n, const double *qd)
{
    for (int c = 0; c < n; ++c)
        if (!isfinite(qd[c])) return 0;
    return 1;
}

/* a fixed unit vector perpendicular to the unit axis (FALLBACK unless they are parallel) */
static void fallback_perpendicular(const double *axis, double *e)
{
    static const double candidates[2][3] = {{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}};
    for (int k = 0; k < 2; ++k) {
        const double along = dot3(axis, candidates[k]);
        double w[3];
        for (int a = 0; a < 3; ++a) w[a] = candidates[k][a] - axis[a] * along;
        const double r = norm3(w);
        if (r > 0.5) {
            for (int a = 0; a < 3; ++a) e[a] = w[a] / r;
            return;
        }
    }
}

/* along-axis coordinate *t, radial distance (returned) and unit radial direction e of the
   point about the line (point c, unit axis a); the fallback where the distance is zero; and,
   when de is not NULL, de/dx = (I - a a^T - e e^T) / r (3 x 3, row-major; zero at r = 0) */
static double radial(const double *c, const double *axis, const double *x, double *t,
                     double *e, double *de)
{
    double rel[3], w[3];
    for (int a = 0; a < 3; ++a) rel[a] = x[a] - c[a];
    *t = dot3(rel, axis);
    for (int a = 0; a < 3; ++a) w[a] = rel[a] - *t * axis[a];
    const double r = norm3(w);
    if (r > 0.0)
        for (int a = 0; a < 3; ++a) e[a] = w[a] / r;
    else
        fallback_perpendicular(axis, e);
    if (de)
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b)
                de[3 * a + b] = r > 0.0 ? ((a == b) - axis[a] * axis[b] - e[a] * e[b]) / r
                                        : 0.0;
    return r;
}

/* out = (I - n n^T) M / s (3 x 3, row-major) */
static void project_scaled(const double *n, const double *M, double s, double *out)
{
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) {
            double v = 0.0;
            for (int c = 0; c < 3; ++c) v += ((a == c) - n[a] * n[c]) * M[3 * c + b];
            out[3 * a + b] = v / s;
        }
}

/* a capped peg's signed distance and normal (obstacles.py's Cylinder._surface, length h),
   and dn/dx into dnormal when not NULL */
static double capped(const double *c, const double *axis, double R, double h, const double *x,
                     double *normal, double *dnormal)
{
    double t, e[3], de[9];
    const double r = radial(c, axis, x, &t, e, de);
    const int below = t < 0.0, above = t > h, beyond = below || above;
    if (r > R && beyond) {   /* the closest point is on a rim circle */
        const double ct = t < 0.0 ? 0.0 : (t > h ? h : t);
        double d[3];
        for (int a = 0; a < 3; ++a) d[a] = (r - R) * e[a] + (t - ct) * axis[a];
        const double dist = norm3(d), safe = dist > 0.0 ? dist : 1.0;
        for (int a = 0; a < 3; ++a) normal[a] = d[a] / safe;
        if (dnormal) {   /* (I - n n^T)(I - R de) / |d|: the rim's closest point moves with e */
            double M[9];
            for (int a = 0; a < 9; ++a) M[a] = (a % 4 == 0) - R * de[a];
            project_scaled(normal, M, safe, dnormal);
        }
        return dist;
    }
    const int inside = !beyond && r <= R;
    const double to_bottom = t, to_top = h - t, to_side = R - r;
    const double nearest = to_bottom < to_top ? to_bottom : to_top;
    if (beyond || (inside && nearest < to_side)) {   /* an end face */
        const double sign = (below || (inside && to_bottom < to_top)) ? -1.0 : 1.0;
        for (int a = 0; a < 3; ++a) normal[a] = sign * axis[a];
        if (dnormal) memset(dnormal, 0, 9 * sizeof(double));
        return inside ? -nearest : (below ? -t : t - h);
    }
    memcpy(normal, e, sizeof e);
    if (dnormal) memcpy(dnormal, de, sizeof de);
    return r - R;
}

/* obstacle ob's (CCDYN_OBSTACLE_STRIDE doubles) signed distance of x to its surface
   (negative inside the solid), the unit normal from it into the robot (the distance's
   gradient) and, when dnormal is not NULL, the normal's derivative dn/dx (3 x 3, row-major;
   obstacles.py's dnormal) */
static double surface(const double *ob, const double *x, double *normal, double *dnormal)
{
    const int kind = (int)ob[0];
    const double *c = ob + 1, *axis = ob + 4, R = ob[7], h = ob[8];
    double t, rel[3];
    switch (kind) {
    case CCDYN_OBSTACLE_PLANE:
        for (int a = 0; a < 3; ++a) rel[a] = x[a] - c[a];
        memcpy(normal, axis, 3 * sizeof(double));
        if (dnormal) memset(dnormal, 0, 9 * sizeof(double));
        return dot3(rel, axis);
    case CCDYN_OBSTACLE_SPHERE: {
        for (int a = 0; a < 3; ++a) rel[a] = x[a] - c[a];
        const double r = norm3(rel);
        if (r > 0.0)
            for (int a = 0; a < 3; ++a) normal[a] = rel[a] / r;
        else
            memcpy(normal, FALLBACK, sizeof FALLBACK);
        if (dnormal)   /* (I - n n^T) / r */
            for (int a = 0; a < 9; ++a)
                dnormal[a] = r > 0.0 ? ((a % 4 == 0) - normal[a / 3] * normal[a % 3]) / r : 0.0;
        return r - R;
    }
    case CCDYN_OBSTACLE_CYLINDER:
        if (h > 0.0) return capped(c, axis, R, h, x, normal, dnormal);
        return radial(c, axis, x, &t, normal, dnormal) - R;
    default: {   /* CCDYN_OBSTACLE_TUBE: the normal -e, its derivative -de/dx */
        const double r = radial(c, axis, x, &t, normal, dnormal);
        for (int a = 0; a < 3; ++a) normal[a] = -normal[a];
        if (dnormal)
            for (int a = 0; a < 9; ++a) dnormal[a] = -dnormal[a];
        return R - r;
    }
    }
}

/* the law (law.py's Contact.forces) at one station and obstacle: f (3) and f_n (returned),
   and, when dfdv is not NULL, df/dv (3 x 3, row-major) added to it; when dfdx is not NULL
   (then dnrm = dn/dx, 3 x 3), df/dx added to it */
static double law_force(const double *law, double gap, const double *nrm, const double *dnrm,
                        const double *v, double *f, double *dfdv, double *dfdx)
{
    const double k = law[0], p = law[1], b = law[2], mu = law[3], vs = law[4];
    const double vn = dot3(nrm, v), factor = 1.0 - b * vn;
    if (!(gap < 0.0 && factor > 0.0)) {
        f[0] = f[1] = f[2] = 0.0;
        return 0.0;
    }
    const double d = -gap, elastic = k * pow(d, p), fn = elastic * factor;
    double vt[3], u[3];
    for (int a = 0; a < 3; ++a) vt[a] = v[a] - vn * nrm[a];
    const double slip = sqrt(dot3(vt, vt) + vs * vs);
    for (int a = 0; a < 3; ++a) {
        u[a] = vt[a] / slip;
        f[a] = fn * nrm[a] - mu * fn * u[a];
    }
    if (dfdv) {
        /* dfn/dv = -k b d^p n; du/dv = (I - u u^T)(I - n n^T) / slip */
        const double visc = k * b * pow(d, p);
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) {
                double grad = 0.0;
                for (int s = 0; s < 3; ++s)
                    grad += ((r == s) - u[r] * u[s]) * ((s == c) - nrm[s] * nrm[c]);
                const double dfn = -visc * nrm[c];
                dfdv[3 * r + c] += nrm[r] * dfn - mu * (u[r] * dfn + fn * grad / slip);
            }
    }
    if (dfdx) {
        /* dd/dx = -n^T (the gap's gradient is n); dvn/dx = v^T N; dfn/dx = -k p d^(p-1)
           (1 - b vn) n^T - k b d^p v^T N; dvt/dx = -n (v^T N) - vn N; du/dx = (I - u u^T)
           dvt/dx / slip; df/dx = n dfn/dx + fn N - mu (u dfn/dx + fn du/dx) */
        const double stiff = k * p * pow(d, p - 1.0) * factor, visc = k * b * pow(d, p);
        double dvn[3], dfn[3], dvt[9];
        for (int c = 0; c < 3; ++c)
            dvn[c] = v[0] * dnrm[c] + v[1] * dnrm[3 + c] + v[2] * dnrm[6 + c];
        for (int c = 0; c < 3; ++c) dfn[c] = -stiff * nrm[c] - visc * dvn[c];
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) dvt[3 * r + c] = -nrm[r] * dvn[c] - vn * dnrm[3 * r + c];
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) {
                double du = 0.0;
                for (int s = 0; s < 3; ++s) du += ((r == s) - u[r] * u[s]) * dvt[3 * s + c];
                dfdx[3 * r + c] += nrm[r] * dfn[c] + fn * dnrm[3 * r + c]
                                   - mu * (u[r] * dfn[c] + fn * du / slip);
            }
    }
    return fn;
}

/* the scratch of ccdyn_contact_one, in doubles: positions and rotations of every station
   (3 m, 9 m) and of the near ones (again), the gaps (K m) and normals (3 K m), the near
   stations' Jacobians (6 n m), T (3 n), the chain's scratch, the near stations' x (m), then
   their station and segment numbers (2 m ints, in 2 m doubles' room); ccdyn_contact_stiffness
   adds the near stations' F (3 m), df/dx and df/dv (9 m each), the tip frames' Jacobian
   derivatives (54 N), the near stations' own (54 m) and one dJ_v/dq column (3 n) */
int ccdyn_contact_work_size(int n_segments, int n_obstacles, int n_stations)
{
    if (n_segments < 1 || n_stations < 0 || n_obstacles < 0) return CCDYN_ERR_SIZE;
    const int n = 3 * n_segments, m = n_stations, K = n_obstacles;
    return 102 * m + 4 * K * m + 6 * n * m + 6 * n + 54 * n_segments
           + ccdyn_stations_work_size(n_segments);
}

const char *ccdyn_contact_check(int n_obstacles, const double *obstacles, const double *law,
                                int n_stations, const double *radius)
{
    if (n_obstacles < 0 || n_stations < 0 || (n_obstacles > 0 && !obstacles) || !law
        || (n_stations > 0 && !radius))
        return "bad arguments";
    for (int j = 0; j < n_obstacles; ++j) {
        const double *ob = obstacles + CCDYN_OBSTACLE_STRIDE * j;
        for (int a = 0; a < CCDYN_OBSTACLE_STRIDE; ++a)
            if (!isfinite(ob[a])) return "an obstacle's entry is not finite";
        const int kind = (int)ob[0];
        if (ob[0] != kind || kind < CCDYN_OBSTACLE_PLANE || kind > CCDYN_OBSTACLE_TUBE)
            return "an obstacle's kind is not 0 (plane), 1 (sphere), 2 (cylinder) or 3 (tube)";
        if (kind != CCDYN_OBSTACLE_SPHERE && fabs(norm3(ob + 4) - 1.0) > 1e-9)
            return "an obstacle's normal or axis is not a unit vector";
        if (kind != CCDYN_OBSTACLE_PLANE && !(ob[7] > 0.0))
            return "an obstacle's radius is not > 0";
        if (!(ob[8] >= 0.0)) return "a cylinder's length is negative (0: infinite)";
    }
    for (int a = 0; a < CCDYN_CONTACT_LAW_SIZE; ++a)
        if (!isfinite(law[a])) return "a contact parameter is not finite";
    if (!(law[0] > 0.0) || !(law[1] >= 1.0) || !(law[2] >= 0.0) || !(law[3] >= 0.0)
        || !(law[4] > 0.0))
        return "the contact parameters need stiffness > 0, exponent >= 1, damping >= 0, "
               "friction >= 0 and slip_velocity > 0";
    for (int k = 0; k < n_stations; ++k)
        if (!(radius[k] >= 0.0) || !isfinite(radius[k])) return "a station's radius is not >= 0";
    return NULL;
}

/* gaps (K x m) and normals (K x m x 3) of every station and obstacle from the positions
   (3 m); returns how many stations have a negative gap to some obstacle (near[], in order) */
static int near_stations(const ccdyn_contact_spec *spec, const double *position, double *g,
                         double *normal, int *near)
{
    const int m = spec->n_stations, K = spec->n_obstacles;
    int count = 0;
    for (int k = 0; k < m; ++k) {
        int touching = 0;
        for (int j = 0; j < K; ++j) {
            const size_t at = (size_t)j * m + k;
            g[at] = surface(spec->obstacles + CCDYN_OBSTACLE_STRIDE * j, position + 3 * k,
                            normal + 3 * at, NULL) - spec->radius[k];
            if (g[at] < 0.0) touching = 1;
        }
        if (touching) near[count++] = k;
    }
    return count;
}

int ccdyn_contact_one(const ccdyn_contact_spec *spec, int N, const double *q, const double *qd,
                      const double *p, double *gen, double *dgen_dqd, double *force,
                      double *normal_force, double *gap, double *work)
{
    /* every station's position and own Jacobian columns first, from one chain; then the
       whole Jacobians and velocities of the near stations only, those of a negative gap
       (elsewhere the force is zero), from the same chain */
    const int n = 3 * N, m = spec->n_stations, K = spec->n_obstacles;
    double *position = work, *locals = position + 3 * m;   /* 18 m of the 21 m after it */
    double *g = position + 24 * m, *normal = g + (size_t)K * m;
    double *J = normal + 3 * (size_t)K * m, *T = J + 6 * (size_t)n * m, *chain = T + 3 * n;
    int *near = (int *)(chain + ccdyn_stations_work_size(N) + m);
    memset(gen, 0, (size_t)n * sizeof(double));
    if (dgen_dqd) memset(dgen_dqd, 0, (size_t)n * n * sizeof(double));
    if (force) memset(force, 0, 3 * (size_t)m * sizeof(double));
    if (normal_force) memset(normal_force, 0, (size_t)K * m * sizeof(double));
    if (!finite_qd(n, qd)) return CCDYN_ERR_STATE;
    const int status = ccdyn_stations_positions(N, q, m, spec->index, spec->x, p, position,
                                                locals, chain);
    if (status != CCDYN_OK) return status;
    const int count = near_stations(spec, position, g, normal, near);
    if (gap) memcpy(gap, g, (size_t)K * m * sizeof(double));
    if (count == 0) return CCDYN_OK;
    for (int c = 0; c < count; ++c)
        ccdyn_station_jacobian(N, spec->index[near[c]], position + 3 * near[c],
                               locals + 18 * (size_t)near[c], chain, J + 6 * (size_t)n * c);
    for (int c = 0; c < count; ++c) {
        const int k = near[c];
        const double *Jk = J + 6 * (size_t)n * c;   /* rows 0-2: J_v, row-major 3 x n */
        double v[3] = {0.0, 0.0, 0.0}, total[3] = {0.0, 0.0, 0.0}, dfdv[9] = {0.0};
        int touching = 0;
        for (int a = 0; a < 3; ++a)
            for (int col = 0; col < n; ++col) v[a] += Jk[(size_t)a * n + col] * qd[col];
        for (int j = 0; j < K; ++j) {
            const size_t at = (size_t)j * m + k;
            double f[3];
            const double fn = law_force(spec->law, g[at], normal + 3 * at, NULL, v, f,
                                        dgen_dqd ? dfdv : NULL, NULL);
            if (normal_force) normal_force[at] = fn;
            if (fn > 0.0) touching = 1;
            for (int a = 0; a < 3; ++a) total[a] += f[a];
        }
        if (force) memcpy(force + 3 * k, total, sizeof total);
        if (!touching) continue;
        for (int col = 0; col < n; ++col)
            gen[col] += Jk[col] * total[0] + Jk[n + col] * total[1] + Jk[2 * n + col] * total[2];
        if (!dgen_dqd) continue;
        for (int a = 0; a < 3; ++a)   /* T = (df/dv) J_v, then J_v^T T */
            for (int col = 0; col < n; ++col)
                T[(size_t)a * n + col] = dfdv[3 * a] * Jk[col] + dfdv[3 * a + 1] * Jk[n + col]
                                         + dfdv[3 * a + 2] * Jk[2 * n + col];
        for (int r = 0; r < n; ++r)
            for (int col = 0; col < n; ++col)
                dgen_dqd[(size_t)r * n + col] += Jk[r] * T[col] + Jk[n + r] * T[n + col]
                                                 + Jk[2 * n + r] * T[2 * n + col];
    }
    for (int col = 0; col < n; ++col)
        if (!isfinite(gen[col])) return CCDYN_ERR_RANGE;
    if (dgen_dqd)
        for (size_t c = 0; c < (size_t)n * n; ++c)
            if (!isfinite(dgen_dqd[c])) return CCDYN_ERR_RANGE;
    return CCDYN_OK;
}

/* dQ_c/dq (n x n, row-major) added into dgen_dq at (q, qd), the stations of a negative gap
   only (the others carry no force at q):
       dQ_c/dq = sum_k J_v^T (df/dx) J_v + J_v^T (df/dv) ((dJ_v/dq) qd) + (dJ_v/dq)^T f_k,
   the law's derivatives df/dx (the normal stiffness k p d^(p-1) (1 + b d_dot) n n^T, the
   damping's and the friction's terms, the normal's turning dn/dx on curved obstacles) and
   df/dv analytic, so the stiffness is exact at any penetration, however small; the station
   Jacobians' derivative dJ_v/dq analytic too, from the frames' derivative kernels
   (ccdyn_station_jv_derivative, ccdyn_kinematics.c), in the columns of the segments up to
   the station's own (a station moves with them only). work: ccdyn_contact_work_size. */
int ccdyn_contact_stiffness(const ccdyn_contact_spec *spec, int N, const double *q,
                            const double *qd, const double *p, double *dgen_dq, double *work)
{
    const int n = 3 * N, m = spec->n_stations, K = spec->n_obstacles;
    /* ccdyn_contact_one's layout, then F, df/dx, df/dv, the derivative kernels, a column */
    double *position = work, *locals = position + 3 * m;   /* 18 m of the 21 m after it */
    double *g = position + 24 * m, *normal = g + (size_t)K * m;
    double *J = normal + 3 * (size_t)K * m, *chain = J + 6 * (size_t)n * m + 3 * n;
    double *near_x = chain + ccdyn_stations_work_size(N);
    int *near = (int *)(near_x + m), *segment = near + m;
    double *F = near_x + 3 * m, *A = F + 3 * m, *B = A + 9 * m, *dtip = B + 9 * m;
    double *down = dtip + 54 * N, *M = down + 54 * m;
    if (!finite_qd(n, qd)) return CCDYN_ERR_STATE;
    int status = ccdyn_stations_positions(N, q, m, spec->index, spec->x, p, position, locals,
                                          chain);
    if (status != CCDYN_OK) return status;
    const int count = near_stations(spec, position, g, normal, near);
    if (count == 0) return CCDYN_OK;
    int last = 0;
    for (int c = 0; c < count; ++c) {
        near_x[c] = spec->x[near[c]];
        segment[c] = spec->index[near[c]];
        if (segment[c] > last) last = segment[c];
        ccdyn_station_jacobian(N, segment[c], position + 3 * near[c],
                               locals + 18 * (size_t)near[c], chain, J + 6 * (size_t)n * c);
    }
    /* per near station: f, df/dx, df/dv summed over the obstacles; then J_v^T (df/dx) J_v */
    for (int c = 0; c < count; ++c) {
        const int k = near[c];
        const double *Jk = J + 6 * (size_t)n * c;   /* rows 0-2: J_v, row-major 3 x n */
        double v[3] = {0.0, 0.0, 0.0}, *Fc = F + 3 * c, *Ac = A + 9 * c, *Bc = B + 9 * c;
        memset(Fc, 0, 3 * sizeof(double));
        memset(Ac, 0, 9 * sizeof(double));
        memset(Bc, 0, 9 * sizeof(double));
        for (int a = 0; a < 3; ++a)
            for (int col = 0; col < n; ++col) v[a] += Jk[(size_t)a * n + col] * qd[col];
        for (int j = 0; j < K; ++j) {
            const size_t at = (size_t)j * m + k;
            double f[3], nrm[3], dn[9];
            if (!(g[at] < 0.0)) continue;
            surface(spec->obstacles + CCDYN_OBSTACLE_STRIDE * j, position + 3 * k, nrm, dn);
            law_force(spec->law, g[at], nrm, dn, v, f, Bc, Ac);
            for (int a = 0; a < 3; ++a) Fc[a] += f[a];
        }
        for (int r = 0; r < n; ++r) {
            double w[3];   /* w = (df/dx)^T J_v[:, r]: row r of J_v^T (df/dx) */
            for (int b = 0; b < 3; ++b)
                w[b] = Jk[r] * Ac[b] + Jk[n + r] * Ac[3 + b] + Jk[2 * n + r] * Ac[6 + b];
            for (int col = 0; col < n; ++col)
                dgen_dq[(size_t)r * n + col] += w[0] * Jk[col] + w[1] * Jk[n + col]
                                                + w[2] * Jk[2 * n + col];
        }
    }
    /* the Jacobians' turning: dJ_v/dq_col from the frames' derivative kernels (the tip
       frames' of the segments up to the last touching one, each touching station's own),
       column by column: J_v^T (df/dv) ((dJ_v/dq_col) qd) + (dJ_v/dq_col)^T f */
    ccdyn_tip_jacobian_derivatives(last + 1, q, p, dtip);
    for (int c = 0; c < count; ++c)
        ccdyn_station_own_derivative(q, segment[c], near_x[c], p, down + 54 * c);
    for (int c = 0; c < count; ++c) {
        const double *Jk = J + 6 * (size_t)n * c, *Fc = F + 3 * c, *Bc = B + 9 * c;
        for (int col = 0; col < 3 * (segment[c] + 1); ++col) {
            double s[3] = {0.0, 0.0, 0.0}, w[3];
            ccdyn_station_jv_derivative(N, segment[c], position + 3 * near[c], Jk, chain, dtip,
                                        down + 54 * c, col, M);
            for (int a = 0; a < 3; ++a)   /* s = (dJ_v/dq_col) qd */
                for (int r = 0; r < n; ++r) s[a] += M[(size_t)a * n + r] * qd[r];
            for (int a = 0; a < 3; ++a) w[a] = Bc[3 * a] * s[0] + Bc[3 * a + 1] * s[1]
                                               + Bc[3 * a + 2] * s[2];
            for (int r = 0; r < n; ++r)
                dgen_dq[(size_t)r * n + col] += Jk[r] * w[0] + Jk[n + r] * w[1]
                                                + Jk[2 * n + r] * w[2] + M[r] * Fc[0]
                                                + M[n + r] * Fc[1] + M[2 * n + r] * Fc[2];
        }
    }
    for (size_t c = 0; c < (size_t)n * n; ++c)
        if (!isfinite(dgen_dq[c])) return CCDYN_ERR_RANGE;
    return CCDYN_OK;
}

int ccdyn_contact_derivatives(int n_segments, int n_batch, const double *q, const double *qd,
                              const double *p, int n_obstacles, const double *obstacles,
                              const double *law, int n_stations, const int *index,
                              const double *x, const double *radius, double *gen,
                              double *dgen_dq, double *dgen_dqd, double *work)
{
    const int N = n_segments, n = 3 * N, m = n_stations, K = n_obstacles;
    const size_t nn = (size_t)n * n;
    if (N < 1 || n_batch < 0 || !q || !qd || !p || !gen || !dgen_dq || !dgen_dqd || !work
        || (m > 0 && (!index || !x))) return CCDYN_ERR_SIZE;
    if (ccdyn_contact_check(K, obstacles, law, m, radius)) return CCDYN_ERR_PARAM;
    const ccdyn_contact_spec spec = {K, m, obstacles, law, index, x, radius};
    for (int b = 0; b < n_batch; ++b) {
        int status = ccdyn_contact_one(&spec, N, q + (size_t)n * b, qd + (size_t)n * b, p,
                                       gen + (size_t)n * b, dgen_dqd + nn * b, NULL, NULL, NULL,
                                       work);
        memset(dgen_dq + nn * b, 0, nn * sizeof(double));
        if (status == CCDYN_OK)
            status = ccdyn_contact_stiffness(&spec, N, q + (size_t)n * b, qd + (size_t)n * b, p,
                                             dgen_dq + nn * b, work);
        if (status != CCDYN_OK) return status;
    }
    return CCDYN_OK;
}

int ccdyn_contact_forces(int n_segments, int n_batch, const double *q, const double *qd,
                         const double *p, int n_obstacles, const double *obstacles,
                         const double *law, int n_stations, const int *index, const double *x,
                         const double *radius, double *gen, double *force, double *normal_force,
                         double *gap, double *work)
{
    const int N = n_segments, n = 3 * N, m = n_stations, K = n_obstacles;
    if (N < 1 || n_batch < 0 || !q || !qd || !p || !gen || !work
        || (m > 0 && (!index || !x))) return CCDYN_ERR_SIZE;
    if (ccdyn_contact_check(K, obstacles, law, m, radius)) return CCDYN_ERR_PARAM;
    const ccdyn_contact_spec spec = {K, m, obstacles, law, index, x, radius};
    for (int b = 0; b < n_batch; ++b) {
        const int status = ccdyn_contact_one(
            &spec, N, q + (size_t)n * b, qd + (size_t)n * b, p, gen + (size_t)n * b, NULL,
            force ? force + 3 * (size_t)m * b : NULL,
            normal_force ? normal_force + (size_t)K * m * b : NULL,
            gap ? gap + (size_t)K * m * b : NULL, work);
        if (status != CCDYN_OK) return status;
    }
    return CCDYN_OK;
}
