/*
 * ccdyn: the coordinate charts, one table of kernels per chart (ccdyn_internal.h's chart_t):
 * the valid states, the arc length and the integrals Q_v by range of the bending angle, the
 * stations' sub-arcs, the in-plane twins of the hot kernels.
 * Hand-written; every recursion reaches the generated per-segment kernels (ccdyn_kernels.h)
 * through this table, so a new chart is new kernels and one table row.
 */
#include <math.h>
#include <string.h>
#include "ccdyn.h"
#include "ccdyn_internal.h"
#include "ccdyn_kernels.h"

/* ---- coordinate charts ------------------------------------------------------------------ */

/* paper chart (theta, r, phi): theta > 0, r > 0; bending chart (tx, ty, L): L > 0 (straight,
   tx = ty = 0, is an ordinary state) */
static int paper_state_ok(const double *qi)
{
    return isfinite(qi[0]) && isfinite(qi[1]) && isfinite(qi[2]) && qi[0] > 0.0 && qi[1] > 0.0;
}

static int bending_state_ok(const double *qi)
{
    return isfinite(qi[0]) && isfinite(qi[1]) && isfinite(qi[2]) && qi[2] > 0.0;
}

static double paper_arc_length(const double *qi) { return qi[0] * qi[1]; }

static void paper_arc_length_gradient(const double *qi, double *gradient)
{
    gradient[0] = qi[1];
    gradient[1] = qi[0];
    gradient[2] = 0.0;
}

static double bending_arc_length(const double *qi) { return qi[2]; }

static void bending_arc_length_gradient(const double *qi, double *gradient)
{
    (void)qi;
    gradient[0] = gradient[1] = 0.0;
    gradient[2] = 1.0;
}

/* the sub-arc from the base to slice x: (x theta, r, phi) in the paper chart, x (tx, ty, L)
   in the bending chart (the same curvature over x of the length) */
static void paper_sub_arc(const double *qi, double x, double *sub)
{
    sub[0] = x * qi[0];
    sub[1] = qi[1];
    sub[2] = qi[2];
}

static void bending_sub_arc(const double *qi, double x, double *sub)
{
    for (int a = 0; a < 3; ++a) sub[a] = x * qi[a];
}

/* ---- the integrals by range of the bending angle ------------------------------------------ */

#if CCDYN_PAPER_SERIES_LEVELS != 3 || CCDYN_BENDING_SERIES_LEVELS != 4
#error "the tables below expect 3 (paper) and 4 (bending) series kernels by range"
#endif

static const double PAPER_SWITCHES[] = {CCDYN_PAPER_SERIES_SWITCH_0, CCDYN_PAPER_SERIES_SWITCH_1,
                                        CCDYN_PAPER_SERIES_SWITCH_2};
static const double BENDING_SWITCHES[] = {
    CCDYN_BENDING_SERIES_SWITCH_0, CCDYN_BENDING_SERIES_SWITCH_1, CCDYN_BENDING_SERIES_SWITCH_2,
    CCDYN_BENDING_SERIES_SWITCH_3};

/* which integrals kernel serves this segment (chart 0 paper, 1 bending): k <
   CCDYN_<CHART>_SERIES_LEVELS the series of range k (theta < CCDYN_<CHART>_SERIES_SWITCH_k),
   or that number for the closed form, the shortest series that reaches the last bit at this
   bending angle (docs/model.md, "Near-straight segments"); arg: the kernel's input (theta, or
   in the bending chart sigma for a series, theta closed) */
static int integrals_range(int chart, const double *qi, double *arg)
{
    if (chart == 0) {
        arg[0] = qi[0];
        for (int k = 0; k < CCDYN_PAPER_SERIES_LEVELS; ++k)
            if (qi[0] < PAPER_SWITCHES[k]) return k;
        return CCDYN_PAPER_SERIES_LEVELS;
    }
    const double sigma = qi[0] * qi[0] + qi[1] * qi[1];
    arg[0] = sigma;
    for (int k = 0; k < CCDYN_BENDING_SERIES_LEVELS; ++k)
        if (sigma < BENDING_SWITCHES[k] * BENDING_SWITCHES[k]) return k;
    arg[0] = sqrt(sigma);
    return CCDYN_BENDING_SERIES_LEVELS;
}

typedef void (*integrals_fn)(const double *arg, double *Qv);

/* the integrals and their derivatives by range, closed form last */
static const integrals_fn PAPER_INTEGRALS[] = {
    ccdyn_segment_integrals_series_0, ccdyn_segment_integrals_series_1,
    ccdyn_segment_integrals_series_2, ccdyn_segment_integrals_closed};
static const integrals_fn PAPER_DERIVATIVES[] = {
    ccdyn_segment_integrals_series_0_derivative, ccdyn_segment_integrals_series_1_derivative,
    ccdyn_segment_integrals_series_2_derivative, ccdyn_segment_integrals_closed_derivative};
static const integrals_fn BENDING_INTEGRALS[] = {
    ccdyn_bending_segment_integrals_series_0, ccdyn_bending_segment_integrals_series_1,
    ccdyn_bending_segment_integrals_series_2, ccdyn_bending_segment_integrals_series_3,
    ccdyn_bending_segment_integrals_closed};
static const integrals_fn BENDING_DERIVATIVES[] = {
    ccdyn_bending_segment_integrals_series_0_derivative,
    ccdyn_bending_segment_integrals_series_1_derivative,
    ccdyn_bending_segment_integrals_series_2_derivative,
    ccdyn_bending_segment_integrals_series_3_derivative,
    ccdyn_bending_segment_integrals_closed_derivative};

/* the kernel of this segment's range from one of the tables above */
static void by_range(const integrals_fn *kernels, int chart, const double *qi, double *out)
{
    double arg;
    kernels[integrals_range(chart, qi, &arg)](&arg, out);
}

static void paper_integrals(const double *qi, double *Qv) { by_range(PAPER_INTEGRALS, 0, qi, Qv); }

static void paper_integrals_derivative(const double *qi, double *dQv)
{
    by_range(PAPER_DERIVATIVES, 0, qi, dQv);
}

static void bending_integrals(const double *qi, double *Qv)
{
    by_range(BENDING_INTEGRALS, 1, qi, Qv);
}

static void bending_integrals_derivative(const double *qi, double *dQv)
{
    by_range(BENDING_DERIVATIVES, 1, qi, dQv);
}

/* the bending chart's in-plane twins (derive/planes.py): [0] the y-z plane, [1] the x-z */
static const plane_kernels BENDING_PLANES[2] = {
    {.forward = ccdyn_bending_segment_forward_in_yz,
     .forward_mass = ccdyn_bending_segment_forward_mass_in_yz,
     .disk_inertia = ccdyn_bending_segment_disk_inertia_in_yz,
     .elastic = ccdyn_bending_segment_elastic_in_yz},
    {.forward = ccdyn_bending_segment_forward_in_xz,
     .forward_mass = ccdyn_bending_segment_forward_mass_in_xz,
     .disk_inertia = ccdyn_bending_segment_disk_inertia_in_xz,
     .elastic = ccdyn_bending_segment_elastic_in_xz},
};

const chart_t ccdyn_charts[2] = {
    {.state_ok = paper_state_ok, .arc_length = paper_arc_length,
     .arc_length_gradient = paper_arc_length_gradient, .integrals = paper_integrals,
     .integrals_derivative = paper_integrals_derivative, .frame = ccdyn_segment_frame,
     .frame_d = ccdyn_segment_frame_derivatives, .mass = ccdyn_segment_mass,
     .forward = ccdyn_segment_forward, .forward_mass = ccdyn_segment_forward_mass,
     .inertia = ccdyn_segment_inertia, .tip_motion = ccdyn_segment_tip_motion,
     .inertia_d = ccdyn_segment_inertia_derivatives,
     .forward_d = ccdyn_segment_forward_derivatives, .elastic = ccdyn_segment_elastic,
     .elastic_d = ccdyn_segment_elastic_derivatives, .actuation = ccdyn_segment_actuation,
     .actuation_d = ccdyn_segment_actuation_derivatives, .potential = ccdyn_segment_potential,
     .disk_inertia = ccdyn_segment_disk_inertia, .disk_mass = ccdyn_segment_disk_mass,
     .disk_inertia_d = ccdyn_segment_disk_inertia_derivatives,
     .sub_arc = paper_sub_arc, .station = ccdyn_segment_station},
    {.state_ok = bending_state_ok, .arc_length = bending_arc_length,
     .arc_length_gradient = bending_arc_length_gradient, .integrals = bending_integrals,
     .integrals_derivative = bending_integrals_derivative, .frame = ccdyn_bending_segment_frame,
     .frame_d = ccdyn_bending_segment_frame_derivatives, .mass = ccdyn_bending_segment_mass,
     .forward = ccdyn_bending_segment_forward,
     .forward_mass = ccdyn_bending_segment_forward_mass,
     .inertia = ccdyn_bending_segment_inertia, .tip_motion = ccdyn_bending_segment_tip_motion,
     .inertia_d = ccdyn_bending_segment_inertia_derivatives,
     .forward_d = ccdyn_bending_segment_forward_derivatives,
     .elastic = ccdyn_bending_segment_elastic,
     .elastic_d = ccdyn_bending_segment_elastic_derivatives,
     .actuation = ccdyn_bending_segment_actuation,
     .actuation_d = ccdyn_bending_segment_actuation_derivatives,
     .potential = ccdyn_bending_segment_potential,
     .disk_inertia = ccdyn_bending_segment_disk_inertia,
     .disk_mass = ccdyn_bending_segment_disk_mass,
     .disk_inertia_d = ccdyn_bending_segment_disk_inertia_derivatives,
     .sub_arc = bending_sub_arc,
     .station = ccdyn_bending_segment_station,
     .planes = BENDING_PLANES},
};
