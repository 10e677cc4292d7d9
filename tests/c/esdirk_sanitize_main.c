/*
 * The ESDIRK test driver's runs as a program, for a build under AddressSanitizer and
 * UndefinedBehaviorSanitizer (tests/test_esdirk_method.py's slow test): both methods at a
 * fixed step, Newton on f and on the residual, ccdyn_esdirk_set_order's refusals, and the
 * two oscillators of Newton's subspace (left out, then back on all coordinates); it
 * prints "ok" and exits 0 when every run returned 0.
 */
#include <stdio.h>

#include "esdirk_driver.c"

int main(void)
{
    const double y0[2] = {1.0, 0.3};
    double y[2];
    long steps, calls[2];
    int bad = 0;
    for (int order = 3; order <= 4; ++order)
        for (int residual = 0; residual <= 1; ++residual)
            bad += esdirk_run_fixed_calls(order, 40.0, 0.4, 2.0, y0, 1.0, 1.0 / 160, residual,
                                          y, &steps, calls) != 0;
    bad += esdirk_set_order_refusals() != 0;
    for (int order = 3; order <= 4; ++order)   /* Newton's subspace, and the way back */
        for (int residual = 0; residual <= 1; ++residual)
            for (int kick = 0; kick <= 1; ++kick) {
                double yp[4];
                int size;
                bad += esdirk_run_pair(order, residual, kick ? 0.5 : -1.0, yp, &size) != 0
                       || size != (kick ? 2 : 1) || (!kick && yp[1] != 0.0);
            }
    printf(bad ? "failed %d\n" : "ok\n", bad);
    return bad != 0;
}
