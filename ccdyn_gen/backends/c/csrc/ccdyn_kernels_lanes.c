/*
 * ccdyn: the derivative recursion's per-segment kernel (forward_d: the extended inertia
 * force, the tip motion and their derivatives) for several segments at once, on the
 * generated copies of ccdyn_kernels_lanes.h (vectors of CCDYN_LANES instances, ccdyn_lanes.h).
 * Each lane computes bit for bit what the scalar kernel computes, so the derivatives are the
 * same bits with or without them. Hand-written; the kernels are derived (derive/codegen.py,
 * LANES_KERNELS).
 */
#include <string.h>
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"
#include "ccdyn_lanes.h"

/* Built where the vectors are AVX2 registers: in an AVX2 copy beside the baseline build on
   x86-64 (CCDYN_AVX2_DISPATCH, taken when the CPU has AVX2), or in a build that targets AVX2
   anyway. Elsewhere the derivative pass calls the scalar kernels (on SSE2 the four-wide
   vectors gained 1.6 times on the kernel, and their build took longer than all the scalar
   kernels' together). */
#if defined(CCDYN_HAVE_LANES) && (defined(CCDYN_AVX2_DISPATCH) || defined(__AVX2__))
#define LANES_BUILT 1
#ifdef CCDYN_AVX2_DISPATCH
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2"))), apply_to = function)
#else
#pragma GCC push_options
#pragma GCC target("avx2")
#endif
#endif
#define CCDYN_LANES_NAME(name) name##_avx2
#include "ccdyn_kernels_lanes.h"
#undef CCDYN_LANES_NAME

typedef void (*lanes_kernel)(const ccdyn_lanes *q, const ccdyn_lanes *qd,
                             const ccdyn_lanes *qdd, const ccdyn_lanes *base,
                             const ccdyn_lanes *Qv, const ccdyn_lanes *dQv,
                             const ccdyn_lanes *m, ccdyn_lanes *force, ccdyn_lanes *dforce_dq,
                             ccdyn_lanes *dforce_dqd, ccdyn_lanes *dforce_dbase,
                             ccdyn_lanes *motion, ccdyn_lanes *dmotion_dq,
                             ccdyn_lanes *dmotion_dqd, ccdyn_lanes *dmotion_dbase);

/* the inputs' sizes in the order of the kernel's arguments (q, qd, qdd, base, Qv, dQv, m),
   Qv and dQv filled in per chart */
enum { IN_FIXED = 3 + 3 + 3 + 9 + 1, IN_MAX = IN_FIXED + 2 * MAX_INTEGRALS };

/* gather the instances' inputs into vectors (lanes past count repeat instance 0), call the
   kernel, scatter its outputs (FORWARD_D_OUTPUTS doubles per instance, in the order of its
   output arguments) */
ALWAYS_INLINE void call_lanes(lanes_kernel kernel, int integrals, int count,
                              const double *const *args, double *const *out)
{
    const int size[7] = {3, 3, 3, 9, integrals, integrals, 1};
    ccdyn_lanes in[IN_MAX], o[FORWARD_D_OUTPUTS], *at[7];
    double lane[CCDYN_LANES];
    int k = 0;
    for (int a = 0; a < 7; ++a) {
        at[a] = in + k;
        for (int c = 0; c < size[a]; ++c, ++k) {
            for (int j = 0; j < CCDYN_LANES; ++j)
                lane[j] = args[7 * (j < count ? j : 0) + a][c];
            memcpy(in + k, lane, sizeof lane);
        }
    }
    kernel(at[0], at[1], at[2], at[3], at[4], at[5], at[6], o, o + 9, o + 36, o + 63, o + 90,
           o + 99, o + 126, o + 153);
    for (int r = 0; r < FORWARD_D_OUTPUTS; ++r) {
        memcpy(lane, o + r, sizeof lane);
        for (int j = 0; j < count; ++j) out[j][r] = lane[j];
    }
}

static int forward_d_avx2(int chart, int count, const double *const *args, double *const *out)
{
    if (chart == CCDYN_CHART_BENDING)
        call_lanes(ccdyn_bending_segment_forward_derivatives_lanes_avx2,
                   CCDYN_BENDING_INTEGRALS, count, args, out);
    else
        call_lanes(ccdyn_segment_forward_derivatives_lanes_avx2, CCDYN_PAPER_INTEGRALS, count,
                   args, out);
    return 1;
}

#ifdef CCDYN_AVX2_DISPATCH
#if defined(__clang__)
#pragma clang attribute pop
#else
#pragma GCC pop_options
#endif
#endif
#endif

int ccdyn_forward_d_lanes(int chart, int count, const double *const *args, double *const *out)
{
#ifdef LANES_BUILT
    if (ccdyn_baseline_builds_only >= 2 || count < 1 || count > CCDYN_LANES) return 0;
#ifdef CCDYN_AVX2_DISPATCH
    if (!cpu_has_avx2()) return 0;
#endif
    return forward_d_avx2(chart, count, args, out);
#else
    (void)chart;
    (void)count;
    (void)args;
    (void)out;
    return 0;
#endif
}
