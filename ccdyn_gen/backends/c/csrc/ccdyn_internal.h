/*
 * ccdyn: what the library's own C files share and its users do not see (not declared to
 * cffi, not in ccdyn.h): the chart table, the input checks, the record layouts and the
 * per-segment steps of the backward pass, Cholesky, and the one-state functions each file
 * of the library offers the others. Hand-written.
 *
 * The library's files, by algorithm family (each algorithm's derivatives beside it):
 *   ccdyn_charts.c              the chart table: valid states, arc length, integrals by range
 *   ccdyn_recursion.c           Algorithm 1: generalized forces, load terms, inverse dynamics,
 *                               the energy
 *   ccdyn_recursion_derivatives.c   the same recursion with tangents
 *   ccdyn_mass_matrix.c         H = sum_i E_i^T K_i E_i, Cholesky
 *   ccdyn_articulated.c         the articulated-body solve H x = rhs in O(N), without H
 *   ccdyn_forward_dynamics.c    qdd by each CCDYN_FD_* method
 *   ccdyn_forward_dynamics_derivatives.c   its derivatives, and the terms before H^-1
 *   ccdyn_kinematics.c          stations: poses, Jacobians, the generalized force of wrenches
 *   ccdyn_batch.c, ccdyn_batch_derivatives.c   the public entry points of ccdyn.h and
 *                               ccdyn_derivatives.h: sizes, checks, batches, status codes
 *   ccdyn_kernels_lanes.c       the derivative kernel on four segments at once (AVX2)
 */
#ifndef CCDYN_INTERNAL_H
#define CCDYN_INTERNAL_H

#include <math.h>
#include <stdint.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_kernels.h"

/* for functions the callers instantiate with small sizes known at compile time (the loops
   then unroll): ALWAYS_INLINE void f_n(int N, ...) plus a switch over the common N.
   CCDYN_PORTABLE (define it on the command line) takes the plain C99 branch with any
   compiler, as a compiler without the GNU extensions would; the tests build the library so
   once (tests/test_c_portability.py). */
#if defined(__GNUC__) && !defined(CCDYN_PORTABLE)
#define ALWAYS_INLINE static inline __attribute__((always_inline))
#else
#define ALWAYS_INLINE static inline
#endif

/* AVX2 builds of a few hand-written loops (the derivatives' tangents and dense solves) beside
   the baseline x86-64 ones, the CPU picking at run time: TARGET_AVX2 marks the AVX2 build of
   a function, cpu_has_avx2() chooses. Both do the same multiplications and additions in the
   same order (no fused multiply-add, no reassociation), so the results are the same bits on
   every CPU; only the width of the vectors differs. Not with CCDYN_PORTABLE, nor where the
   whole build already targets AVX2 (-march=native, CCDYN_NATIVE=1). */
#if defined(__GNUC__) && !defined(CCDYN_PORTABLE) && defined(__x86_64__) && !defined(__AVX2__)
#define CCDYN_AVX2_DISPATCH 1
#define TARGET_AVX2 __attribute__((target("avx2")))
#endif
/* for the tests that compare builds: 0 (the default) the CPU chooses; 1 the dispatch takes the
   baseline builds on any CPU; 2 also no kernels on vectors of segments (ccdyn_lanes.h): the
   scalar kernels one segment at a time. Per loaded module (ccdyn_mass_matrix.c) */
extern int ccdyn_baseline_builds_only;
void ccdyn_use_baseline_builds(int level);
#ifdef CCDYN_AVX2_DISPATCH
static inline int cpu_has_avx2(void)
{
    return !ccdyn_baseline_builds_only && __builtin_cpu_supports("avx2");
}
#endif

#define MAX_INTEGRALS 64   /* room for any chart's integrals array */

/* ---- coordinate charts ------------------------------------------------------------------ */

/* the signatures of the kernels that have in-plane twins (ccdyn_kernels.h) */
typedef void (*forward_kernel)(const double *q, const double *qd, const double *qdd,
                               const double *base, const double *Qv, const double *m,
                               double *force, double *rotation, double *offset,
                               double *jacobian, double *motion);
typedef void (*forward_mass_kernel)(const double *q, const double *qd, const double *qdd,
                                    const double *base, const double *Qv, const double *m,
                                    double *force, double *rotation, double *offset,
                                    double *jacobian, double *motion, double *mass);
typedef void (*disk_inertia_kernel)(const double *q, const double *qd, const double *qdd,
                                    const double *base, const double *Qv, const double *m,
                                    const double *p, double *force);
typedef void (*elastic_kernel)(const double *q, const double *qd, const double *p,
                               double *load);

/* the in-plane twins of a chart's hot kernels (generated, derive/planes.py): the same
   functions at states whose motion stays in one plane of the segment's base frame, with the
   general kernels' arguments (docs/model.md, "Motion in a plane") */
typedef struct {
    forward_kernel forward;
    forward_mass_kernel forward_mass;
    disk_inertia_kernel disk_inertia;
    elastic_kernel elastic;
} plane_kernels;

/* the per-segment kernels of one coordinate chart (generated, ccdyn_kernels.h), for the value
   recursion (ccdyn_recursion.c) and the derivative recursion (ccdyn_recursion_derivatives.c);
   every chart shares
   the recursions: a new chart is new kernels and one row of ccdyn_charts */
typedef struct {
    /* a valid state of one segment (docs/model.md, "Generalized coordinates and charts") */
    int (*state_ok)(const double *qi);
    /* L(q_i), and dL/dq_i (3; the "paper" mass model's m = M / L) */
    double (*arc_length)(const double *qi);
    void (*arc_length_gradient)(const double *qi, double *gradient);
    /* the integrals array by range of the bending angle, and its derivative by theta (paper)
       or sigma (bending) from the derivative kernel of the same range */
    void (*integrals)(const double *qi, double *Qv);
    void (*integrals_derivative)(const double *qi, double *dQv);
    void (*frame)(const double *q, const double *Qv, double *rotation, double *offset,
                  double *jacobian);
    void (*frame_d)(const double *q, const double *Qv, const double *dQv, double *drotation,
                    double *doffset, double *djacobian);
    void (*mass)(const double *q, const double *Qv, const double *m, double *K);
    /* the extended inertia force with the tip frame, the tip motion (and K) */
    forward_kernel forward;
    forward_mass_kernel forward_mass;
    void (*inertia)(const double *q, const double *qd, const double *qdd, const double *base,
                    const double *Qv, const double *m, double *force);
    void (*tip_motion)(const double *q, const double *qd, const double *qdd, const double *base,
                       const double *Qv, double *motion);
    void (*inertia_d)(const double *q, const double *qd, const double *qdd, const double *base,
                      const double *Qv, const double *dQv, const double *m, double *force,
                      double *dforce_dq, double *dforce_dqd, double *dforce_dbase);
    /* inertia_d and the tip motion's derivatives in one kernel */
    void (*forward_d)(const double *q, const double *qd, const double *qdd, const double *base,
                      const double *Qv, const double *dQv, const double *m, double *force,
                      double *dforce_dq, double *dforce_dqd, double *dforce_dbase,
                      double *motion, double *dmotion_dq, double *dmotion_dqd,
                      double *dmotion_dbase);
    /* load: [extension, bending, damping (paper), damping (isotropic)], 3 each */
    elastic_kernel elastic;
    void (*elastic_d)(const double *q, const double *qd, const double *p, double *load,
                      double *dload_dq, double *dload_dqd);
    void (*actuation)(const double *q, const double *p, double *jacobian);
    void (*actuation_d)(const double *q, const double *p, double *jacobian,
                        double *djacobian_dq);
    void (*potential)(const double *q, const double *Qv, const double *m, const double *g,
                      const double *p, double *energy);
    /* the slices' rotation (slice inertia model "disk"): extended force and mass matrix */
    disk_inertia_kernel disk_inertia;
    void (*disk_mass)(const double *q, const double *Qv, const double *m, const double *p,
                      double *K);
    /* the same force and its derivatives by q, qd and the base's angular velocity (9 x 3) */
    void (*disk_inertia_d)(const double *q, const double *qd, const double *qdd,
                           const double *base, const double *Qv, const double *dQv,
                           const double *m, const double *p, double *force,
                           double *dforce_dq, double *dforce_dqd, double *dforce_dbase);
    /* stations (ccdyn_kinematics.c): the sub-arc q'(q_i, x) from the base to slice x, and the
       frame of slice x (rotation 9, offset 3, Jacobian 6 x 3, base frame) from the integrals
       at q' */
    void (*sub_arc)(const double *qi, double x, double *sub);
    void (*station)(const double *q, const double *x, const double *Qv, double *rotation,
                    double *offset, double *jacobian);
    /* the in-plane twins, [0] the y-z plane (tx = 0), [1] the x-z plane (ty = 0), of forward,
       forward_mass, disk_inertia and elastic; NULL: none (the paper chart). plane_of says
       which one a segment may take */
    const plane_kernels *planes;
} chart_t;

/* [CCDYN_CHART_PAPER], [CCDYN_CHART_BENDING] (defined in ccdyn_charts.c) */
extern const chart_t ccdyn_charts[2];

static inline const chart_t *chart_of(const double *p)
{
    return &ccdyn_charts[p[CCDYN_P_CHART] != 0.0];
}

/* which in-plane kernels serve a segment (chart->planes[k]), or -1 for the general ones:
   plane k (0: y-z, 1: x-z) when the bending vector's component k (tx or ty) is zero in
   q_i, qd_i and qdd_i (NULL: not read, the elastic load) and the base frame's motion
   [omega, alpha, a] (base; NULL: not read) is in that plane: omega and alpha along axis k
   only (the plane's normal), a without a component along it. Exact tests: there the twin
   is the same function, and its entries out of the plane are exact zeros, so a motion that
   starts in the plane under loads in the plane stays there on the twins */
static inline int plane_of(const chart_t *chart, const double *qi, const double *qdi,
                           const double *qddi, const double *base)
{
    if (!chart->planes) return -1;
    for (int k = 0; k < 2; ++k) {
        const int o = 1 - k;   /* the in-plane axis other than z */
        if (qi[k] != 0.0 || qdi[k] != 0.0 || (qddi && qddi[k] != 0.0)) continue;
        if (base && (base[o] != 0.0 || base[2] != 0.0 || base[3 + o] != 0.0
                     || base[5] != 0.0 || base[6 + k] != 0.0))
            continue;
        return k;
    }
    return -1;
}

/* ---- parameters and checks -------------------------------------------------------------- */

/* segment i's parameters, and the tip payload's [m_p, o_x, o_y, o_z] after the segments' */
static inline const double *segment_params(const double *p, int i)
{
    return p + CCDYN_GLOBAL_PARAMS + CCDYN_SEGMENT_PARAMS * i;
}

static inline const double *tip_params(int N, const double *p) { return segment_params(p, N); }

/* every v[k] finite: an exponent field of all ones (inf, NaN) carries into the sign bit when
   one is added to it; the bits of all entries are ORed without a branch, so the loop
   vectorizes (it checks whole output matrices) */
static inline int finite_ok(int n, const double *v)
{
    const uint64_t exponent = 0x7ff0000000000000u, one = 0x0010000000000000u;
    uint64_t carried = 0;
    for (int k = 0; k < n; ++k) {
        uint64_t bits;
        memcpy(&bits, v + k, sizeof bits);
        carried |= (bits & exponent) + one;
    }
    return (carried >> 63) == 0;
}

static inline int is_flag(double v) { return v == 0.0 || v == 1.0; }

/* where the elastic kernels' damping load of the chosen model starts */
static inline int damping_offset(const double *p)
{
    return p[CCDYN_P_DAMPING_MODEL] != 0.0 ? 9 : 6;
}

/* the status every entry point starts with: the sizes, finite parameters, the documented
   flags and a payload mass >= 0 (CCDYN_OK if all hold) */
static inline int params_status(int n_segments, int n_batch, const double *p)
{
    if (n_segments < 1 || n_batch < 0) return CCDYN_ERR_SIZE;
    if (!finite_ok(ccdyn_param_size(n_segments), p)) return CCDYN_ERR_STATE;
    if (!is_flag(p[CCDYN_P_MASS_MODEL]) || !is_flag(p[CCDYN_P_CHART])
        || !is_flag(p[CCDYN_P_DAMPING_MODEL]) || !is_flag(p[CCDYN_P_SLICE_INERTIA])
        || tip_params(n_segments, p)[0] < 0.0)
        return CCDYN_ERR_PARAM;
    return CCDYN_OK;
}

/* every state of the batch is checked before anything is computed: q valid in the chart,
   a and b (n per state; NULL: not taken) and ext (CCDYN_EXT_SIZE per state; NULL) finite */
static inline int batch_ok(int N, int n_batch, const double *q, const double *a,
                           const double *b, const double *ext, const double *p)
{
    const int n = 3 * N;
    const chart_t *chart = chart_of(p);
    for (int k = 0; k < n_batch; ++k) {
        for (int i = 0; i < N; ++i)
            if (!chart->state_ok(q + n * k + 3 * i)) return 0;
        if (a && !finite_ok(n, a + n * k)) return 0;
        if (b && !finite_ok(n, b + n * k)) return 0;
    }
    return !ext || finite_ok(CCDYN_EXT_SIZE * n_batch, ext);
}

/* the slice mass m of segment i (ps: its parameters): M / L(q) in the "paper" mass model
   (docs/model.md, "Mass models"), else the parameter itself */
static inline double slice_mass(const chart_t *chart, const double *p, const double *ps,
                                const double *qi)
{
    return p[CCDYN_P_MASS_MODEL] != 0.0 ? ps[4] / chart->arc_length(qi) : ps[4];
}

/* slice inertia model "disk": the slices' rotational inertia is added */
static inline int rotating_slices(const double *p) { return p[CCDYN_P_SLICE_INERTIA] != 0.0; }

/* K += the extended mass matrix of the slices' rotation (slice inertia model "disk") */
static inline void add_disk_mass(const chart_t *chart, const double *qi, const double *Qv,
                                 const double *mass, const double *ps, double *K)
{
    double Krot[81];
    chart->disk_mass(qi, Qv, mass, ps, Krot);
    for (int k = 0; k < 81; ++k) K[k] += Krot[k];
}

/* ---- small vector helpers --------------------------------------------------------------- */

/* out = R^T v (transpose = 1) or R v (transpose = 0), R row-major 3x3 */
static inline void rotate(const double *R, const double *v, int transpose, double *out)
{
    for (int a = 0; a < 3; ++a)
        out[a] = transpose ? R[a] * v[0] + R[3 + a] * v[1] + R[6 + a] * v[2]
                           : R[3 * a] * v[0] + R[3 * a + 1] * v[1] + R[3 * a + 2] * v[2];
}

static inline void cross(const double *u, const double *v, double *out)
{
    out[0] = u[1] * v[2] - u[2] * v[1];
    out[1] = u[2] * v[0] - u[0] * v[2];
    out[2] = u[0] * v[1] - u[1] * v[0];
}

/* out = A B, 3x3 row-major */
static inline void mat3_mul(const double *A, const double *B, double *out)
{
    for (int a = 0; a < 3; ++a)
        for (int c = 0; c < 3; ++c)
            out[3 * a + c] = A[3 * a] * B[c] + A[3 * a + 1] * B[3 + c] + A[3 * a + 2] * B[6 + c];
}

/* ---- the per-segment records and the backward pass -------------------------------------- */

/* where a pass keeps segment i's results: seg + i * layout[LAYOUT_STRIDE] + layout[k] for the
   extended mass matrix K (81), tip rotation R_rel (9), tip offset d (3), tip Jacobian J (6 x 3)
   and extended inertia force F (9) */
enum { LAYOUT_STRIDE, LAYOUT_K, LAYOUT_R, LAYOUT_D, LAYOUT_J, LAYOUT_F, LAYOUT_SIZE };

static inline const double *record_at(const double *seg, const int *layout, int i, int what)
{
    return seg + layout[LAYOUT_STRIDE] * i + layout[what];
}

/* the value recursion's records (ccdyn_recursion.c; read by ccdyn_mass_matrix.c and
   ccdyn_articulated.c), per segment: extended force (9), R_rel (9), tip offset (3), tip
   Jacobian (18), integrals (MAX_INTEGRALS): what the forward pass leaves for the mass matrix
   to reuse; then the extended mass matrix K (81) */
#define SEG_F 0
#define SEG_R 9
#define SEG_D 18
#define SEG_J 21
#define SEG_QV 39
#define SEG_K (SEG_QV + MAX_INTEGRALS)
#define SEG_WORK (SEG_K + 81)

static const int VALUE_LAYOUT[LAYOUT_SIZE] = {SEG_WORK, SEG_K, SEG_R, SEG_D, SEG_J, SEG_F};

/* the derivative recursion's records (ccdyn_recursion_derivatives.c), one per segment: what
   the q-dependent kernels leave for the passes */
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
    S_SIZE = S_F + 9                 /* the record's size */
};

static const int DERIVATIVE_LAYOUT[LAYOUT_SIZE] = {S_SIZE, S_K, S_R, S_D, S_J, S_F};

/* the derivatives' directions: q_j[c] is e = 6 j + c, qd_j[c] is e = 6 j + 3 + c */
static inline int n_directions(int N) { return 6 * N; }

/* offset of the H-assembly scratch in the derivatives' work (after the tangents) */
static inline int derivatives_scratch_offset(int N)
{
    return S_SIZE * N + 9 * n_directions(N) * N + 30 * n_directions(N);
}

static inline double *derivative_record(double *work, int i) { return work + S_SIZE * i; }

/* ccdyn_kernels_lanes.c: a chart's forward_d for up to FORWARD_D_GROUP segments at once on
   the generated kernels' copies on vectors; args[7 j + a]: instance j's a-th input (q, qd,
   qdd, base, Qv, dQv, m), out[j]: its FORWARD_D_OUTPUTS doubles (force 9, dforce_dq 27,
   dforce_dqd 27, dforce_dbase 27, motion 9, dmotion_dq 27, dmotion_dqd 27, dmotion_dbase 27).
   0 where there are none (no GNU vector extension, CCDYN_PORTABLE, or
   ccdyn_use_baseline_builds(2)): then the caller takes the scalar kernel. */
#define FORWARD_D_GROUP 4
#define FORWARD_D_OUTPUTS 180
int ccdyn_forward_d_lanes(int chart, int count, const double *const *args, double *const *out);

/* where the derivative pass keeps the segments' base motions (9 (N + 1)) and forward_d's
   outputs (FORWARD_D_OUTPUTS N): after the H assembly's scratch */
static inline int derivative_lanes_offset(int N)
{
    const int n = 3 * N;
    return derivatives_scratch_offset(N) + 21 * n + n * n + 4 * n;
}

/* the base motion of segment 1 in its own frame (omega, alpha, a: 9) from base_motion (NULL:
   fixed; else world-frame [omega, alpha, a]); with_gravity: -g joins a (gravity as an
   acceleration of the base) */
static inline void base_start(const double *p, const double *base_motion, int with_gravity,
                              double *base)
{
    memset(base, 0, 9 * sizeof(double));
    if (base_motion)
        for (int k = 0; k < 3; ++k) rotate(p + 3, base_motion + 3 * k, 1, base + 3 * k);
    if (with_gravity) {
        double minus_g[3] = {-p[0], -p[1], -p[2]}, local[3];
        rotate(p + 3, minus_g, 1, local);
        for (int a = 0; a < 3; ++a) base[6 + a] += local[a];
    }
}

/* R_w = R_base R_1 ... R_N, the world rotation of the tip frame, from the records */
static inline void tip_rotation(int N, const double *p, const double *seg, const int *layout,
                                double *Rw)
{
    double next[9];
    memcpy(Rw, p + 3, sizeof next);
    for (int i = 0; i < N; ++i) {
        mat3_mul(Rw, record_at(seg, layout, i, LAYOUT_R), next);
        memcpy(Rw, next, sizeof next);
    }
}

/* one segment of the backward pass (docs/model.md, "Inverse and forward dynamics"): the
   wrench (f, n about the tip point of segment i, frame i+1) of everything beyond it, seen in
   frame i: fi = R f, ni = R n */
ALWAYS_INLINE void wrench_into_frame(const double *R, const double *f, const double *n,
                                     double *fi, double *ni)
{
    rotate(R, f, 0, fi);
    rotate(R, n, 0, ni);
}

/* ... and moved to the segment's base with its own inertia force F (9):
   n <- ni + d x fi + F[3:6], f <- fi + F[0:3] */
ALWAYS_INLINE void wrench_to_base(const double *d, const double *F, const double *fi,
                                  const double *ni, double *f, double *n)
{
    double dxf[3];
    cross(d, fi, dxf);
    for (int a = 0; a < 3; ++a) {
        n[a] = ni[a] + dxf[a] + F[3 + a];
        f[a] = fi[a] + F[a];
    }
}

/* the backward pass over the records of a forward pass (layout): tau_i = F_i[6:9] + J_i^T
   [fi; ni] (inertia, and gravity if the forward pass had it), started at the tip by the
   payload's inertia at the tip motion tip (9; gravity included as there) and a world-frame
   tip wrench w (NULL: none), which enters as -R_w^T w */
ALWAYS_INLINE void backward_pass(int N, const double *p, const double *tip,
                                 const double *tip_wrench, const double *seg, const int *layout,
                                 double *tau)
{
    double f[3] = {0.0}, n[3] = {0.0};
    const double *payload = tip_params(N, p);
    if (payload[0] != 0.0) {
        double wrench[6];
        ccdyn_payload_inertia(tip, payload, wrench);
        memcpy(f, wrench, sizeof f);
        memcpy(n, wrench + 3, sizeof n);
    }
    if (tip_wrench) {
        double Rw[9], fl[3], nl[3];
        tip_rotation(N, p, seg, layout, Rw);
        rotate(Rw, tip_wrench, 1, fl);
        rotate(Rw, tip_wrench + 3, 1, nl);
        for (int a = 0; a < 3; ++a) {
            f[a] -= fl[a];
            n[a] -= nl[a];
        }
    }
    for (int i = N - 1; i >= 0; --i) {
        const double *F = record_at(seg, layout, i, LAYOUT_F);
        const double *J = record_at(seg, layout, i, LAYOUT_J);
        double fi[3], ni[3];
        wrench_into_frame(record_at(seg, layout, i, LAYOUT_R), f, n, fi, ni);
        for (int j = 0; j < 3; ++j)
            tau[3 * i + j] = F[6 + j]
                + J[j] * fi[0] + J[3 + j] * fi[1] + J[6 + j] * fi[2]
                + J[9 + j] * ni[0] + J[12 + j] * ni[1] + J[15 + j] * ni[2];
        wrench_to_base(record_at(seg, layout, i, LAYOUT_D), F, fi, ni, f, n);
    }
}

/* ---- Cholesky (ccdyn_mass_matrix.c's solves, and the articulated bodies' 3 x 3 blocks) --- */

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
        int i = j + 1;
        /* four rows at a time: four independent sums (each row's terms in the same order as
           alone, so bit for bit the one-row loop's L), not one chain of dependent subtractions */
        for (; i + 4 <= n; i += 4) {
            const double *Hj = H + j * n, *H0 = H + i * n, *H1 = H0 + n, *H2 = H1 + n,
                         *H3 = H2 + n;
            double s0 = H0[j], s1 = H1[j], s2 = H2[j], s3 = H3[j];
            for (int k = 0; k < j; ++k) {
                const double h = Hj[k];
                s0 -= H0[k] * h;
                s1 -= H1[k] * h;
                s2 -= H2[k] * h;
                s3 -= H3[k] * h;
            }
            H[i * n + j] = s0 * inv_diag[j];
            H[(i + 1) * n + j] = s1 * inv_diag[j];
            H[(i + 2) * n + j] = s2 * inv_diag[j];
            H[(i + 3) * n + j] = s3 * inv_diag[j];
        }
        for (; i < n; ++i) {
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

/* ---- what the library's files offer each other (one state per call) ------------------- */

/* ccdyn_recursion.c. ccdyn_inertial_forces' flags: */
#define WITH_GRAVITY 1   /* gravity joins the inertia forces */
#define WITH_MASS 2      /* also leave each segment's extended mass matrix K in work */

/* the inertia (+ gravity with WITH_GRAVITY) generalized forces of one state into tau (n),
   the records into work; base_motion: NULL or world-frame [omega, alpha, a] (9); tip_wrench:
   NULL or world-frame [force, moment] (6) */
void ccdyn_inertial_forces(int N, const double *q, const double *qd, const double *qdd,
                           const double *p, int flags, const double *base_motion,
                           const double *tip_wrench, double *work, double *tau);
/* tau_load = ID(q, qd, qdd) into out (n); ext: NULL or [base motion (9), tip wrench (6)];
   with_mass: also leave K in the records (for ccdyn_mass_matrix_one's reuse) */
void ccdyn_generalized_forces_one(int N, const double *q, const double *qd, const double *qdd,
                                  const double *p, const double *ext, int with_mass,
                                  double *work, double *out);
void ccdyn_load_terms_one(int N, const double *q, const double *qd, const double *qdd,
                          const double *ext, int terms, const double *p, const double *zero,
                          double *work, double *out);
void ccdyn_actuator_jacobian_one(int N, const double *q, const double *p, double *J);
int ccdyn_inverse_dynamics_one(int N, const double *q, const double *qd, const double *qdd,
                               const double *ext, const double *p, double *work, double *out);
void ccdyn_energy_one(int N, const double *q, const double *qd, const double *p, double *out);

/* ccdyn_mass_matrix.c */

/* H = sum_i E_i^T K_i E_i (+ the tip payload's term), from each segment's K, R_rel, d and J
   in the records (layout; F is not read); H (n x n, n = 3 N) is exactly symmetric.
   scratch: 15 n doubles. */
void ccdyn_assemble_mass_matrix(int n_segments, const double *p, const double *seg,
                                const int *layout, double *scratch, double *H);

/* in-place Cholesky H = L L^T of an n x n row-major H (lower triangle), inv_diag (n) = 1 / L_jj;
   CCDYN_ERR_NOT_PD if H is not positive definite to working precision */
int ccdyn_cholesky(int n, double *H, double *inv_diag);

/* M <- scale (L L^T)^-1 M, M row-major n x m, from ccdyn_cholesky's L and inv_diag */
void ccdyn_cholesky_solve(int n, const double *L, const double *inv_diag, double scale, int m,
                          double *M);

/* H(q) of one state (n x n); reuse: the records ccdyn_inertial_forces (WITH_MASS) left in
   work are taken as they are */
void ccdyn_mass_matrix_one(int N, const double *q, const double *p, double *work, double *H,
                           int reuse);

/* ccdyn_articulated.c: H x = x in place from the records (layout) of a forward pass with
   WITH_MASS; scratch: 21 N doubles. CCDYN_ERR_NOT_PD if a block is not positive definite */
int ccdyn_articulated_solve(int N, const double *p, const double *seg, const int *layout,
                            double *scratch, double *x);

/* ccdyn_forward_dynamics.c; gen: NULL or n more generalized forces on the right-hand side */
int ccdyn_forward_dynamics_one(int N, int method, const double *q, const double *qd,
                               const double *tau, const double *ext, const double *gen,
                               const double *p, double *zero, double *work, double *out);

/* ccdyn_kinematics.c: sum_k J(s_k)^T [F_k; M_k] of m wrenches (m x 6, world frame, or the
   station's frame where body[k]; body NULL: all world) at stations (index, x) of one state,
   into out (n); work: ccdyn_stations_work_size doubles */
void ccdyn_station_forces_one(int N, const double *q, int m, const int *index, const double *x,
                              const double *wrench, const int *body, const double *p,
                              double *work, double *out);

/* ccdyn_kinematics.c, one state's stations in two phases (the contact's): every station's
   position (m x 3) and its own Jacobian columns locals (m x 18, [R_i Jv(x); R_i Jw(x)]) from
   one chain kept in work (ccdyn_stations_work_size doubles), the checks and status of
   ccdyn_stations; then the geometric Jacobian J (6 x n) of station (segment i, position,
   local) from that chain, as ccdyn_stations gives it */
int ccdyn_stations_positions(int N, const double *q, int m, const int *index, const double *x,
                             const double *p, double *positions, double *locals, double *work);
void ccdyn_station_jacobian(int N, int i, const double *position, const double *local,
                            const double *work, double *J);
/* ... and dJ_v/dq: the tip frames' Jacobian derivatives of segments 0..count-1 (54 each,
   dJ_tip[r][k] / dq[c] at (3 r + k) 3 + c), a station's own (segment i, slice x: its
   kernel's, times dq'/dq twice; 54), and from them and the chain the column col of dJ_v/dq
   of station (i, position, J: its 6 x n Jacobian) into M (3 x n, row-major): the
   derivative of its velocity Jacobian by q[col] (zero beyond segment i) */
void ccdyn_tip_jacobian_derivatives(int count, const double *q, const double *p, double *dtip);
void ccdyn_station_own_derivative(const double *q, int i, double x, const double *p,
                                  double *down);
void ccdyn_station_jv_derivative(int N, int i, const double *position, const double *J,
                                 const double *work, const double *dtip, const double *down,
                                 int col, double *M);

/* ccdyn_recursion_derivatives.c: the records of every segment (the q-dependent kernels), the
   tangent passes, and one state's d tau_load / d (q, qd, qdd) */
void ccdyn_derivatives_prepare(int N, const double *q, const double *p, const double *ext,
                               double *work);
void ccdyn_derivative_pass(int N, const double *q, const double *qd, const double *qdd,
                           const double *p, const double *ext, double *work, double *dq,
                           double *dqd, double *dw);
void ccdyn_inverse_dynamics_derivatives_one(int N, const double *q, const double *qd,
                                            const double *qdd, const double *ext,
                                            const double *p, double *work, double *scratch,
                                            double *out, double *dw);

/* ccdyn_batch_derivatives.c: the forward dynamics' derivatives of one state (out: 3 x n x n)
   for the compiled loop's Jacobian: checked as ccdyn_forward_dynamics_derivatives_ext, but
   the slices' rotation taken (its own derivatives by central differences: an iteration
   matrix, not the exact derivatives) */
int ccdyn_loop_forward_dynamics_derivatives(int n_segments, const double *q, const double *qd,
                                            const double *tau, const double *ext,
                                            const double *p, double *work, double *out);
/* ccdyn_forward_dynamics_derivatives.c: one state's terms before H^-1, and its derivatives */
int ccdyn_forward_terms(int N, const double *qb, const double *qdb, const double *taub,
                        const double *eb, const double *p, double *work, double *scratch,
                        double *dq, double *dqd, double *dtau, double *dw, double *H_out);
int ccdyn_forward_terms_gen(int N, const double *qb, const double *qdb, const double *taub,
                            const double *eb, const double *gen, const double *p, double *work,
                            double *scratch, double *dq, double *dqd, double *dtau, double *dw,
                            double *H_out);
int ccdyn_forward_dynamics_derivatives_one(int N, const double *q, const double *qd,
                                           const double *tau, const double *ext,
                                           const double *p, double *work, double *scratch,
                                           double *out, double *qdd_out, double *dw);

#endif
