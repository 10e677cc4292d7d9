/*
 * ccdyn: the public entry points of ccdyn.h: the sizes, the checks every call starts with
 * (the sizes, the parameters, every state of the batch before anything is written), the
 * loops over the batch and the status codes. The algorithms, one state per call, are in
 * ccdyn_recursion.c, ccdyn_mass_matrix.c and ccdyn_forward_dynamics.c. Hand-written.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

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
        ccdyn_generalized_forces_one(n_segments, qb, qdb, qddb, p,
                                     ext ? ext + EXT_SIZE * b : NULL, 0, work, out + n * b);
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
    for (int b = 0; b < n_batch; ++b)
        ccdyn_load_terms_one(n_segments, q + n * b, qd + n * b, qdd + n * b,
                             ext ? ext + EXT_SIZE * b : NULL, terms, p, zero, work,
                             out + terms * n * b);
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
        ccdyn_mass_matrix_one(n_segments, q + n * b, p, work, out + n * n * b, 0);
    }
    return finite_ok(n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_actuator_jacobian(int n_segments, int n_batch, const double *q, const double *p,
                            double *out)
{
    CHECK_SIZES();
    if (!batch_ok(n_segments, n_batch, q, NULL, NULL, NULL, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        ccdyn_actuator_jacobian_one(n_segments, q + n * b, p, out + n * n * b);
    }
    return finite_ok(n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_inverse_dynamics_ext(int n_segments, int n_batch, const double *q, const double *qd,
                               const double *qdd, const double *ext, const double *p,
                               double *work, double *out)
{
    CHECK_SIZES();
    if (!batch_ok(n_segments, n_batch, q, qd, qdd, ext, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b) {
        int status = ccdyn_inverse_dynamics_one(n_segments, q + n * b, qd + n * b, qdd + n * b,
                                                ext ? ext + EXT_SIZE * b : NULL, p, work,
                                                out + n * b);
        if (status != CCDYN_OK) return status;
    }
    return finite_ok(n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_inverse_dynamics(int n_segments, int n_batch, const double *q, const double *qd,
                           const double *qdd, const double *p, double *work, double *out)
{
    return ccdyn_inverse_dynamics_ext(n_segments, n_batch, q, qd, qdd, NULL, p, work, out);
}

int ccdyn_forward_dynamics_gen(int n_segments, int n_batch, int method, const double *q,
                               const double *qd, const double *tau, const double *ext,
                               const double *gen, const double *p, double *work, double *out)
{
    CHECK_SIZES();
    if (method < CCDYN_FD_DIRECT || method > CCDYN_FD_CHOLESKY) return CCDYN_ERR_SIZE;
    double *zero = work + SEG_WORK * n_segments;
    if (!batch_ok(n_segments, n_batch, q, qd, tau, ext, p)
        || (gen && !finite_ok(n * n_batch, gen)))
        return CCDYN_ERR_STATE;
    memset(zero, 0, sizeof(double) * n);
    for (int b = 0; b < n_batch; ++b) {
        int status = ccdyn_forward_dynamics_one(n_segments, method, q + n * b, qd + n * b,
                                                tau + n * b, ext ? ext + EXT_SIZE * b : NULL,
                                                gen ? gen + n * b : NULL, p, zero, work,
                                                out + n * b);
        if (status != CCDYN_OK) return status;
    }
    return finite_ok(n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_forward_dynamics_ext(int n_segments, int n_batch, int method, const double *q,
                               const double *qd, const double *tau, const double *ext,
                               const double *p, double *work, double *out)
{
    return ccdyn_forward_dynamics_gen(n_segments, n_batch, method, q, qd, tau, ext, NULL, p,
                                      work, out);
}

int ccdyn_forward_dynamics(int n_segments, int n_batch, int method, const double *q,
                           const double *qd, const double *tau, const double *p, double *work,
                           double *out)
{
    return ccdyn_forward_dynamics_ext(n_segments, n_batch, method, q, qd, tau, NULL, p, work,
                                      out);
}

int ccdyn_dynamics_residual_gen(int n_segments, int n_batch, const double *q, const double *qd,
                                const double *qdd, const double *tau, const double *ext,
                                const double *gen, const double *p, double *work, double *out)
{
    CHECK_SIZES();
    if (!batch_ok(n_segments, n_batch, q, qd, qdd, ext, p) || !finite_ok(n * n_batch, tau)
        || (gen && !finite_ok(n * n_batch, gen)))
        return CCDYN_ERR_STATE;
    const chart_t *chart = chart_of(p);
    double block[9];
    for (int b = 0; b < n_batch; ++b) {
        const double *qb = q + n * b, *tb = tau + n * b;
        double *ob = out + n * b;
        ccdyn_generalized_forces_one(n_segments, qb, qd + n * b, qdd + n * b, p,
                                     ext ? ext + EXT_SIZE * b : NULL, 0, work, ob);
        for (int i = 0; i < n_segments; ++i) {   /* - J_act^T tau, as the forward dynamics */
            if (tb[3 * i] == 0.0 && tb[3 * i + 1] == 0.0 && tb[3 * i + 2] == 0.0)
                continue;   /* unactuated: nothing to subtract (J_act is finite) */
            chart->actuation(qb + 3 * i, segment_params(p, i), block);
            for (int c = 0; c < 3; ++c)
                ob[3 * i + c] -= block[c] * tb[3 * i] + block[3 + c] * tb[3 * i + 1]
                                 + block[6 + c] * tb[3 * i + 2];
        }
        if (gen)
            for (int k = 0; k < n; ++k) ob[k] -= gen[n * b + k];
    }
    return finite_ok(n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_energy(int n_segments, int n_batch, const double *q, const double *qd,
                 const double *p, double *work, double *out)
{
    CHECK_SIZES();
    (void)work;
    if (!batch_ok(n_segments, n_batch, q, qd, NULL, NULL, p)) return CCDYN_ERR_STATE;
    for (int b = 0; b < n_batch; ++b)
        ccdyn_energy_one(n_segments, q + n * b, qd + n * b, p, out + 2 * b);
    return finite_ok(2 * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}
