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
 * factored and solved on the other coordinates only (a third of the size: 0.3 of the
 * factorization's operations, 0.44 of a solve's). The tests are exact: a coordinate leaves
 * the systems only when it, its rate and its acceleration are zero and every coupling of it
 * to the kept ones is an exact zero, and every solve first checks that the right-hand side
 * is zero outside (ccdyn_esdirk.c goes back to the whole system, for the rest of the terms'
 * life, when it is not).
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

/* LU of G_aa = H_aa + g C_aa + g^2 K_aa (na x na, column-major), the kept block of G */
static int subspace_factor(int n, int na, const int *active, const double *terms, double g,
                           double *lu, int *pivot)
{
    const double g2 = g * g;
    const size_t nn = (size_t)n * n;
    const double *K = terms, *C = K + nn, *H = C + nn;
    for (int c = 0; c < na; ++c)
        for (int r = 0; r < na; ++r) {
            const size_t k = (size_t)active[c] * n + active[r];
            lu[(size_t)c * na + r] = H[k] + g * C[k] + g2 * K[k];
        }
    return lu_factor(lu, na, pivot);
}

/* whether v (2n) is zero at the left-out coordinates, in both halves */
static int subspace_holds(int n, const char *outside, const double *v)
{
    for (int j = 0; j < n; ++j)
        if (outside[j] && (v[j] != 0.0 || v[n + j] != 0.0)) return 0;
    return 1;
}

/* x (2n) = M^-1 [r1; r2] on the kept coordinates, zero at the others (which subspace_holds
 * has checked in r); residual form (hr2 = H r2 given): G_aa x2 = hr2_a - g K_aa r1_a, else
 * G_aa x2 = H_aa r2_a - g K_aa r1_a; x1 = r1 + g x2. x may be r (each entry is read
 * before it is written); t: scratch of na */
static void subspace_solve(int n, int na, const int *active, const char *outside,
                           const double *terms, double g, const double *lu, const int *pivot,
                           int residual_form, const double *r, double *x, double *t)
{
    const size_t nn = (size_t)n * n;
    const double *K = terms, *H = K + 2 * nn;
    for (int i = 0; i < na; ++i) t[i] = residual_form ? r[n + active[i]] : 0.0;
    for (int c = 0; c < na; ++c) {
        const size_t col = (size_t)active[c] * n;
        const double k = -g * r[active[c]], h = residual_form ? 0.0 : r[n + active[c]];
        for (int i = 0; i < na; ++i) {
            const size_t at = col + active[i];
            t[i] += (residual_form ? 0.0 : H[at] * h) + K[at] * k;
        }
    }
    lu_solve(lu, na, pivot, t);
    for (int j = 0; j < n; ++j)   /* the left-out coordinates' corrections: zero */
        if (outside[j]) x[j] = x[n + j] = 0.0;
    for (int i = 0; i < na; ++i) {
        const int j = active[i];
        x[j] = r[j] + g * t[i];
        x[n + j] = t[i];
    }
}

#endif
