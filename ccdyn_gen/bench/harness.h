/* What the C harnesses of the benchmarks share (api_harness.c, fd_harness.c,
 * derivatives_harness.c; compiled by harness.py's run_harness with this folder on the
 * include path): the thread's CPU clock, the comparison for qsort, and a sink the timed
 * results are written to so that the compiler keeps the calls. */
#ifndef CCDYN_BENCH_HARNESS_H
#define CCDYN_BENCH_HARNESS_H

#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "ccdyn.h"

/* seconds of CPU time of the calling thread (CLOCK_THREAD_CPUTIME_ID: time spent descheduled
   on a shared machine is not counted) */
static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* ascending order of doubles, for qsort (the medians) */
static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static volatile double sink;

#endif
