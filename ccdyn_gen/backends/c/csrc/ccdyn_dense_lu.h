/*
 * ccdyn_dense_lu.h: the dense LU with partial pivoting of Newton's position-level matrices
 * (column-major m x m) and its solve, for ccdyn_esdirk.c only (static: it includes this file
 * once). Hand-written (not generated).
 */
#ifndef CCDYN_DENSE_LU_H
#define CCDYN_DENSE_LU_H

#include <math.h>
#include <stddef.h>

/* the index of the largest |c[i]| for i in [k, m) */
static int pivot_row(const double *c, int k, int m)
{
    int p = k;
    double big = fabs(c[k]);
    for (int i = k + 1; i < m; ++i)
        if (fabs(c[i]) > big) { big = fabs(c[i]); p = i; }
    return p;
}

static void swap_rows(double *a, int m, int k, int p)
{
    for (int j = 0; j < m; ++j) {
        double t = a[(size_t)j * m + k];
        a[(size_t)j * m + k] = a[(size_t)j * m + p];
        a[(size_t)j * m + p] = t;
    }
}

/* LU with partial pivoting of the column-major m x m matrix a in place, the row swaps in
 * pivot (swap k with pivot[k] at step k): 0, or k + 1 when the pivot of column k is zero.
 * The swaps take whole rows (LAPACK's order: the multipliers move with their rows), so that
 * lu_solve applies them all before the substitutions; the arithmetic is LINPACK's, swap for
 * swap the same operations on the same values.
 * Two elimination steps per sweep over the columns to their right: step k's update of a
 * column j, then step k + 1's, element by element in the same order as one step at a time
 * (a swap of two rows below k commutes with step k's update), each skipped where its
 * multiplier is zero as there */
static int lu_factor(double *a, int m, int *pivot)
{
    int k = 0;
    for (; k + 1 < m; k += 2) {
        double *c0 = a + (size_t)k * m, *c1 = c0 + m;
        int p = pivot_row(c0, k, m);
        pivot[k] = p;
        if (c0[p] == 0.0) return k + 1;
        if (p != k) swap_rows(a, m, k, p);
        {
            const double inv = 1.0 / c0[k], f = c1[k];
            for (int i = k + 1; i < m; ++i) c0[i] *= inv;
            if (f != 0.0)   /* column k + 1 by step k, for its pivot */
                for (int i = k + 1; i < m; ++i) c1[i] -= f * c0[i];
        }
        p = pivot_row(c1, k + 1, m);
        pivot[k + 1] = p;
        if (c1[p] == 0.0) return k + 2;
        if (p != k + 1) swap_rows(a, m, k + 1, p);
        {
            const double inv = 1.0 / c1[k + 1];
            for (int i = k + 2; i < m; ++i) c1[i] *= inv;
        }
        for (int j = k + 2; j < m; ++j) {
            double *cj = a + (size_t)j * m;
            const double f0 = cj[k];
            if (f0 != 0.0) cj[k + 1] -= f0 * c0[k + 1];
            const double f1 = cj[k + 1];
            if (f0 != 0.0 && f1 != 0.0)
                for (int i = k + 2; i < m; ++i) cj[i] = (cj[i] - f0 * c0[i]) - f1 * c1[i];
            else if (f0 != 0.0)
                for (int i = k + 2; i < m; ++i) cj[i] -= f0 * c0[i];
            else if (f1 != 0.0)
                for (int i = k + 2; i < m; ++i) cj[i] -= f1 * c1[i];
        }
    }
    if (k < m) {   /* the last column of an odd m: its pivot only */
        pivot[k] = k;
        if (a[(size_t)k * m + k] == 0.0) return k + 1;
    }
    return 0;
}

/* b = A^-1 b from lu_factor's factors. The substitutions take two columns per sweep over b,
 * each element's updates in the same order as one column at a time (the same result to the
 * bit, half the loads and stores of b) */
static void lu_solve(const double *restrict a, int m, const int *restrict pivot,
                     double *restrict b)
{
    int k;
    for (k = 0; k < m; ++k) {
        const int p = pivot[k];
        if (p != k) { double t = b[k]; b[k] = b[p]; b[p] = t; }
    }
    for (k = 0; k + 1 < m; k += 2) {   /* L y = P b, unit diagonal */
        const double *l0 = a + (size_t)k * m, *l1 = l0 + m;
        const double b0 = b[k], b1 = (b[k + 1] -= l0[k + 1] * b0);
        for (int i = k + 2; i < m; ++i) b[i] = (b[i] - l0[i] * b0) - l1[i] * b1;
    }
    for (k = m - 1; k >= 1; k -= 2) {   /* U x = y */
        const double *u0 = a + (size_t)k * m, *u1 = u0 - m;
        const double x0 = (b[k] /= u0[k]);
        const double x1 = (b[k - 1] = (b[k - 1] - u0[k - 1] * x0) / u1[k - 1]);
        for (int i = 0; i < k - 1; ++i) b[i] = (b[i] - u0[i] * x0) - u1[i] * x1;
    }
    if (k == 0) b[0] /= a[0];
}

#endif
