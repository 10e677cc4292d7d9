/*
 * ccdyn_esdirk_methods.h: the ESDIRKs' tableaux and the stage predictor's weights, for
 * ccdyn_esdirk.c only (static: it includes this file once; tests/c/esdirk_driver.c reads
 * the tableaux through it). Hand-written (not generated).
 */
#ifndef CCDYN_ESDIRK_METHODS_H
#define CCDYN_ESDIRK_METHODS_H

#define MAX_STAGES 6

/* A method's tableau: stage 0 explicit, the others with the diagonal gamma, stiffly accurate
   (b = the last row of a), bhat the embedded method's weights; order: the solution's (the
   error estimate's exponent is 1 / order, the embedded method being one order lower) */
typedef struct {
    int stages, order;
    double gamma, a[MAX_STAGES][MAX_STAGES], bhat[MAX_STAGES], c[MAX_STAGES];
    int from_stages;    /* stages 2 on start Newton from this step's stages (below) */
    double newton_tol;  /* Newton's stopping test, in the error test's norm */
} tableau;

#define G3 (1767732205903.0 / 4055673282236.0)
/* ESDIRK3(2)4L[2]SA: the implicit tableau of ARK3(2)4L[2]SA (Kennedy and Carpenter 2003) */
static const tableau ESDIRK3 = {
    4, 3, G3,
    {{0.0},
     {G3, G3},
     {2746238789719.0 / 10658868560708.0, -640167445237.0 / 6845629431997.0, G3},
     {1471266399579.0 / 7840856788654.0, -4482444167858.0 / 7529755066697.0,
      11266239266428.0 / 11593286722821.0, G3}},
    {2756255671327.0 / 12835298489170.0, -10771552573575.0 / 22201958757719.0,
     9247589265047.0 / 10645013368117.0, 2193209047091.0 / 5459859503100.0},
    {0.0, 2.0 * G3, 0.6, 1.0}, 0, 0.1};
#undef G3

/* ESDIRK4(3)6L[2]SA: the implicit tableau of ARK4(3)6L[2]SA (the same paper): fourth order,
   L-stable, stage order 2, gamma = 1/4, a third-order embedded estimate. Its Newton test is
   looser than ESDIRK3's: its first corrections are 20 to 90 times the error test's norm (its
   steps are long, and a stage value differs from the solution by O(h^3)), at a convergence
   rate near 0.005, so a test at 0.1 takes a second iteration on about half its stages. At 0.3
   the comparison's releases (4, 8 and 16 arcs with disks, rtol 1e-4 to 1e-6) took 9 % fewer
   evaluations with light damping and 3 % fewer with Table 1's, at nearly the same steps
   and tips as close to a tight run, and 120 bent starts all ran through (docs/simulation.md) */
static const tableau ESDIRK4 = {
    6, 4, 0.25,
    {{0.0},
     {0.25, 0.25},
     {8611.0 / 62500.0, -1743.0 / 31250.0, 0.25},
     {5012029.0 / 34652500.0, -654441.0 / 2922500.0, 174375.0 / 388108.0, 0.25},
     {15267082809.0 / 155376265600.0, -71443401.0 / 120774400.0, 730878875.0 / 902184768.0,
      2285395.0 / 8070912.0, 0.25},
     {82889.0 / 524892.0, 0.0, 15625.0 / 83664.0, 69875.0 / 102672.0, -2260.0 / 8211.0,
      0.25}},
    {4586570599.0 / 29645900160.0, 0.0, 178811875.0 / 945068544.0,
     814220225.0 / 1159782912.0, -3700637.0 / 11593932.0, 61727.0 / 225920.0},
    {0.0, 0.5, 83.0 / 250.0, 31.0 / 50.0, 17.0 / 20.0, 1.0}, 1, 0.3};

/* The weights w_j = int_0^{c_i} l_j(s) ds (j < i) of the Lagrange basis l_j over the
 * abscissae c_0 .. c_{i-1} (distinct): z_i ~ y_n + h sum_j w_j k_j integrates the polynomial
 * through the step's known stage derivatives up to stage i's time. ESDIRK4's predictor for
 * stages 2 to 5, in place of the last step's interpolant extrapolated (its steps are about
 * 2.5 times ESDIRK3's, so the extrapolation reaches far): 395 instead of 435 residuals on
 * the 8-arc light release with disks at rtol 1.5e-5, measured with Newton's test at 0.1
 * (docs/simulation.md) */
static void stage_weights(const tableau *T, int i, double *w)
{
    for (int j = 0; j < i; ++j) {
        double poly[MAX_STAGES] = {1.0}, denom = 1.0;   /* l_j's coefficients, lowest first */
        int degree = 0;
        for (int l = 0; l < i; ++l) {
            if (l == j) continue;
            for (int d = degree + 1; d > 0; --d) poly[d] = poly[d - 1] - T->c[l] * poly[d];
            poly[0] *= -T->c[l];
            ++degree;
            denom *= T->c[j] - T->c[l];
        }
        double integral = 0.0;
        for (int d = degree; d >= 0; --d) integral = integral * T->c[i] + poly[d] / (d + 1);
        w[j] = integral * T->c[i] / denom;
    }
}

#endif
