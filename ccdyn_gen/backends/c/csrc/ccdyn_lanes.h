/*
 * ccdyn: vectors of CCDYN_LANES doubles for the generated kernels' copies on several
 * instances at once (ccdyn_kernels_lanes.h, printed by derive/printing.py's
 * KernelLanesPrinter): the type, constants in every lane, and libm's functions lane by lane.
 * The GNU vector extension (GCC, Clang); elsewhere (or with CCDYN_PORTABLE) CCDYN_HAVE_LANES
 * stays undefined and the library calls the scalar kernels. Hand-written.
 */
#ifndef CCDYN_LANES_H
#define CCDYN_LANES_H

#include <math.h>

#if defined(__GNUC__) && !defined(CCDYN_PORTABLE)
#define CCDYN_HAVE_LANES 1
#define CCDYN_LANES 4
typedef double ccdyn_lanes __attribute__((vector_size(8 * CCDYN_LANES)));

/* the constant x in every lane */
#define CCDYN_LANES_SPLAT(x) ((ccdyn_lanes){(x), (x), (x), (x)})

/* f applied lane by lane (statement expressions, not functions: a function returning a vector
   would have another ABI in the AVX2 build than in the baseline one) */
#define CCDYN_LANES_MAP1(f, x) __extension__({ \
    const ccdyn_lanes x_ = (x); \
    (ccdyn_lanes){f(x_[0]), f(x_[1]), f(x_[2]), f(x_[3])}; })
#define CCDYN_LANES_MAP2(f, x, y) __extension__({ \
    const ccdyn_lanes x_ = (x), y_ = (y); \
    (ccdyn_lanes){f(x_[0], y_[0]), f(x_[1], y_[1]), f(x_[2], y_[2]), f(x_[3], y_[3])}; })
#define ccdyn_lanes_sin(x) CCDYN_LANES_MAP1(sin, x)
#define ccdyn_lanes_cos(x) CCDYN_LANES_MAP1(cos, x)
#define ccdyn_lanes_tan(x) CCDYN_LANES_MAP1(tan, x)
#define ccdyn_lanes_sqrt(x) CCDYN_LANES_MAP1(sqrt, x)
#define ccdyn_lanes_exp(x) CCDYN_LANES_MAP1(exp, x)
#define ccdyn_lanes_log(x) CCDYN_LANES_MAP1(log, x)
#define ccdyn_lanes_fabs(x) CCDYN_LANES_MAP1(fabs, x)
#define ccdyn_lanes_atan2(y, x) CCDYN_LANES_MAP2(atan2, y, x)
#define ccdyn_lanes_pow(x, y) CCDYN_LANES_MAP2(pow, x, y)
/* the C printer's ((s) > 0.0 ? (t)/sqrt(s) : 0.0), lane by lane */
#define CCDYN_LANES_UNIT1(t, s) ((s) > 0.0 ? (t) / sqrt(s) : 0.0)
#define ccdyn_lanes_unit_direction(t, s) CCDYN_LANES_MAP2(CCDYN_LANES_UNIT1, t, s)
#endif

#endif
