/*
 * ccdyn derivatives: the public entry points of ccdyn_derivatives.h: the work size, the
 * checks (as ccdyn_batch.c's), the loops over the batch and the status codes. The algorithms, one state per call, are in ccdyn_recursion_derivatives.c and
 * ccdyn_forward_dynamics_derivatives.c. Hand-written.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_derivatives.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

int ccdyn_derivatives_work_size(int n_segments)
{
    if (n_segments < 1) return CCDYN_ERR_SIZE;
    const int N = n_segments, n = 3 * N, ne = n_directions(N);
    /* records, DF per segment (9 x ne), Db twice (9 x ne), Df and Dn (3 x ne each), the tip
       wrench's tangents (6 x ne), H assembly (B, Bn: 6 x n; KE: 9 x n), forward dynamics
       (H, 3 vectors, a column), then (at derivative_lanes_offset(N)) the base motions and
       forward_d's outputs of every segment */
    return S_SIZE * N + 9 * ne * N + 18 * ne + 6 * ne + 6 * ne + 21 * n + n * n + 4 * n
           + 9 * (N + 1) + FORWARD_D_OUTPUTS * N;
}

/* params_status (ccdyn_internal.h); the slices' rotation (slice inertia model "disk") is
   taken everywhere, with its derivative kernels (ccdyn_recursion_derivatives.c,
   add_disk_terms) */
#define CHECK_SIZES()                                                           \
    {                                                                           \
        const int params_ = params_status(n_segments, n_batch, p);             \
        if (params_ != CCDYN_OK) return params_;                                \
    }                                                                           \
    const int N = n_segments, n = 3 * n_segments;


int ccdyn_inverse_dynamics_derivatives_ext(int n_segments, int n_batch, const double *q,
                                           const double *qd, const double *qdd,
                                           const double *ext, const double *p, double *work,
                                           double *out, double *out_wrench)
{
    CHECK_SIZES();
    if (!batch_ok(N, n_batch, q, qd, qdd, ext, p)) return CCDYN_ERR_STATE;
    double *scratch = work + derivatives_scratch_offset(N);
    for (int b = 0; b < n_batch; ++b)
        ccdyn_inverse_dynamics_derivatives_one(N, q + n * b, qd + n * b, qdd + n * b,
                                               ext ? ext + CCDYN_EXT_SIZE * b : NULL, p, work,
                                               scratch, out + 3 * n * n * b,
                                               out_wrench ? out_wrench + 6 * n * b : NULL);
    if (out_wrench && !finite_ok(6 * n * n_batch, out_wrench)) return CCDYN_ERR_RANGE;
    return finite_ok(3 * n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_inverse_dynamics_derivatives(int n_segments, int n_batch, const double *q,
                                       const double *qd, const double *qdd, const double *p,
                                       double *work, double *out)
{
    return ccdyn_inverse_dynamics_derivatives_ext(n_segments, n_batch, q, qd, qdd, NULL, p,
                                                  work, out, NULL);
}

/* the forward dynamics' derivatives of a batch (also the loop's iteration matrix) */
static int forward_dynamics_derivatives(int n_segments, int n_batch, const double *q,
                                        const double *qd, const double *tau, const double *ext,
                                        const double *p, double *work, double *out,
                                        double *qdd_out, double *out_wrench)
{
    CHECK_SIZES();
    if (!batch_ok(N, n_batch, q, qd, tau, ext, p)) return CCDYN_ERR_STATE;
    double *scratch = work + derivatives_scratch_offset(N);
    for (int b = 0; b < n_batch; ++b) {
        int status = ccdyn_forward_dynamics_derivatives_one(
            N, q + n * b, qd + n * b, tau + n * b, ext ? ext + CCDYN_EXT_SIZE * b : NULL, p,
            work, scratch, out + 3 * n * n * b, qdd_out ? qdd_out + n * b : NULL,
            out_wrench ? out_wrench + 6 * n * b : NULL);
        if (status != CCDYN_OK) return status;
    }
    if (qdd_out && !finite_ok(n * n_batch, qdd_out)) return CCDYN_ERR_RANGE;
    if (out_wrench && !finite_ok(6 * n * n_batch, out_wrench)) return CCDYN_ERR_RANGE;
    return finite_ok(3 * n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_forward_dynamics_derivatives_ext(int n_segments, int n_batch, const double *q,
                                           const double *qd, const double *tau,
                                           const double *ext, const double *p, double *work,
                                           double *out, double *qdd_out, double *out_wrench)
{
    return forward_dynamics_derivatives(n_segments, n_batch, q, qd, tau, ext, p, work, out,
                                        qdd_out, out_wrench);
}

int ccdyn_loop_forward_dynamics_derivatives(int n_segments, const double *q, const double *qd,
                                            const double *tau, const double *ext,
                                            const double *p, double *work, double *out)
{
    return forward_dynamics_derivatives(n_segments, 1, q, qd, tau, ext, p, work, out, NULL,
                                        NULL);
}

int ccdyn_forward_dynamics_terms_ext(int n_segments, int n_batch, const double *q,
                                     const double *qd, const double *tau, const double *ext,
                                     const double *p, double *work, double *out)
{
    CHECK_SIZES();
    if (!batch_ok(N, n_batch, q, qd, tau, ext, p)) return CCDYN_ERR_STATE;
    double *scratch = work + derivatives_scratch_offset(N);
    for (int b = 0; b < n_batch; ++b) {
        double *o = out + 3 * n * n * b;
        int status = ccdyn_forward_terms(N, q + n * b, qd + n * b, tau + n * b,
                                         ext ? ext + CCDYN_EXT_SIZE * b : NULL, p, work, scratch,
                                         o, o + n * n, NULL, NULL, o + 2 * n * n);
        if (status != CCDYN_OK) return status;
    }
    return finite_ok(3 * n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_forward_dynamics_terms_gen(int n_segments, int n_batch, const double *q,
                                     const double *qd, const double *tau, const double *ext,
                                     const double *gen, const double *p, double *work,
                                     double *out)
{
    CHECK_SIZES();
    if (!batch_ok(N, n_batch, q, qd, tau, ext, p) || !gen || !finite_ok(n * n_batch, gen))
        return CCDYN_ERR_STATE;
    double *scratch = work + derivatives_scratch_offset(N);
    for (int b = 0; b < n_batch; ++b) {
        double *o = out + 3 * n * n * b;
        int status = ccdyn_forward_terms_gen(N, q + n * b, qd + n * b, tau + n * b,
                                             ext ? ext + CCDYN_EXT_SIZE * b : NULL, gen + n * b,
                                             p, work, scratch, o, o + n * n, NULL, NULL,
                                             o + 2 * n * n);
        if (status != CCDYN_OK) return status;
    }
    return finite_ok(3 * n * n * n_batch, out) ? CCDYN_OK : CCDYN_ERR_RANGE;
}

int ccdyn_forward_dynamics_derivatives(int n_segments, int n_batch, const double *q,
                                       const double *qd, const double *tau, const double *p,
                                       double *work, double *out, double *qdd_out)
{
    return ccdyn_forward_dynamics_derivatives_ext(n_segments, n_batch, q, qd, tau, NULL, p,
                                                  work, out, qdd_out, NULL);
}
