/*
 * ccdyn_newton_subspace.h: Newton's systems of the ESDIRKs on the coordinates that move, for
 * ccdyn_esdirk.c only (static: it includes this file once, after ccdyn_dense_lu.h).
 * Hand-written (not generated).
 *
 * A motion in a plane (docs/model.md, "Motion in a plane") leaves a third of the
 * coordinates at zero: the bending vector's component normal to the plane, with its rate
 * and acceleration. The Jacobian's terms (K, C, H) do not couple them to the others there
 * (the reflection in the plane maps the motion onto itself), so Newton's matrix is
 * block-diagonal, and while their residuals are zero their corrections are zero too: G is
 * factored and solved on the other coordinates only (two thirds of the size: 0.3 of the
 * factorization's operations, 0.44 of a solve's). The kept blocks of the terms are copied
 * once per evaluation of the terms; each solve gathers its right-hand side, solves at the
 * smaller size with the whole-system routines and scatters. The tests are exact: a
 * coordinate leaves the systems only when it, its rate and its acceleration are zero and
 * every coupling of it to the kept ones is an exact zero, and every solve first checks that
 * the right-hand side is zero outside (ccdyn_esdirk.c goes back to the whole system, for
 * the rest of the terms' life, when it is not).
 */
#ifndef CCDYN_NEWTON_SUBSPACE_H
#define CCDYN_NEWTON_SUBSPACE_H

#include <stddef.h>

/* the kept coordinates into active (ascending), their count returned; outside[j] = 1 for the
 * left-out ones. Left out: y_j = y_{n+j} = 0 and f_{n+j} = 0 (f = dy/dt at y), and K, C and
 * H (terms, column-major n x n each) zero in row and column j against every kept
 * coordinate: a candidate coupled to a kept one is kept, until no more change */
static int subspace_active(int n, const double *y, const double *f, const double *terms,
                           int *active, char *outside)
{
    const size_t nn = (size_t)n * n;
    int changed = 1, count = 0;
    for (int j = 0; j < n; ++j)
        outside[j] = y[j] == 0.0 && y[n + j] == 0.0 && f[n + j] == 0.0;
    while (changed) {
        changed = 0;
        for (int j = 0; j < n; ++j) {
            if (!outside[j]) continue;
            for (int a = 0; a < n && outside[j]; ++a) {
                if (outside[a]) continue;
                for (int w = 0; w < 3; ++w) {
                    const double *M = terms + w * nn;
                    if (M[(size_t)a * n + j] != 0.0 || M[(size_t)j * n + a] != 0.0) {
                        outside[j] = 0;
                        changed = 1;
                        break;
                    }
                }
            }
        }
    }
    for (int j = 0; j < n; ++j)
        if (!outside[j]) active[count++] = j;
    return count;
}

/* the kept block of K, C and H (terms, n x n each) into sub (na x na each, the same layout):
 * Newton's systems on the kept coordinates are then the whole-system routines at size na */
static void subspace_terms(int n, int na, const int *active, const double *terms, double *sub)
{
    const size_t nn = (size_t)n * n, mm = (size_t)na * na;
    for (int w = 0; w < 3; ++w)
        for (int c = 0; c < na; ++c)
            for (int r = 0; r < na; ++r)
                sub[w * mm + (size_t)c * na + r] =
                    terms[w * nn + (size_t)active[c] * n + active[r]];
}

/* whether v (2n) is zero at the left-out coordinates, in both halves */
static int subspace_holds(int n, const char *outside, const double *v)
{
    for (int j = 0; j < n; ++j)
        if (outside[j] && (v[j] != 0.0 || v[n + j] != 0.0)) return 0;
    return 1;
}

/* v (2n) at the kept coordinates into sub (2 na), both halves */
static void subspace_gather(int n, int na, const int *active, const double *v, double *sub)
{
    for (int i = 0; i < na; ++i) {
        sub[i] = v[active[i]];
        sub[na + i] = v[n + active[i]];
    }
}

/* v (2n) from sub (2 na) at the kept coordinates, zero at the others */
static void subspace_scatter(int n, int na, const int *active, const char *outside,
                             const double *sub, double *v)
{
    for (int j = 0; j < n; ++j)
        if (outside[j]) v[j] = v[n + j] = 0.0;
    for (int i = 0; i < na; ++i) {
        v[active[i]] = sub[i];
        v[n + active[i]] = sub[na + i];
    }
}

#endif
